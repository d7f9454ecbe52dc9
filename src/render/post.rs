//! What the sensor and lens add after the render: radial distortion, blur and
//! noise. Buffers and lookup tables are made once; a frame allocates nothing.

use crate::scene::Randomization;

pub struct PostProcess {
    width: usize,
    height: usize,
    noise_sigma: f64,
    /// For each output pixel, the source pixel (x, y) of the distorted lens.
    distortion: Option<Vec<[f32; 2]>>,
    /// Gaussian noise samples of the scene's sigma, in 8-bit levels, read
    /// from a per-frame offset.
    noise_table: Vec<i16>,
    /// Normalised 1-D Gaussian kernel.
    kernel: Vec<f32>,
    scratch: Vec<u8>,
    /// One row's sums of the blur.
    row_acc: Vec<f32>,
}

impl PostProcess {
    pub fn new(width: u32, height: u32, r: &Randomization) -> PostProcess {
        let (w, h) = (width as usize, height as usize);
        let distortion = (r.lens_k1 != 0.0).then(|| {
            let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
            let norm = cx.hypot(cy);
            let mut lut = Vec::with_capacity(w * h);
            for y in 0..h {
                for x in 0..w {
                    let (dx, dy) = ((x as f64 + 0.5 - cx) / norm, (y as f64 + 0.5 - cy) / norm);
                    let f = 1.0 + r.lens_k1 * (dx * dx + dy * dy);
                    lut.push([
                        (cx + dx * f * norm - 0.5) as f32,
                        (cy + dy * f * norm - 0.5) as f32,
                    ]);
                }
            }
            lut
        });
        let kernel = if r.blur_px > 0.0 {
            let radius = (r.blur_px * 3.0).ceil() as i32;
            let k: Vec<f32> = (-radius..=radius)
                .map(|i| (-(i as f64).powi(2) / (2.0 * r.blur_px * r.blur_px)).exp() as f32)
                .collect();
            let s: f32 = k.iter().sum();
            k.into_iter().map(|v| v / s).collect()
        } else {
            Vec::new()
        };
        PostProcess {
            width: w,
            height: h,
            noise_sigma: r.noise_sigma,
            distortion,
            kernel,
            scratch: vec![0; w * h * 3],
            row_acc: vec![0.0; w * 3],
            noise_table: noise_table(r.noise_sigma),
        }
    }

    pub fn apply(&mut self, rgb: &mut [u8], noise_seed: u64) {
        if let Some(lut) = &self.distortion {
            self.scratch.copy_from_slice(rgb);
            let (w, h) = (self.width, self.height);
            for (i, src) in lut.iter().enumerate() {
                let (sx, sy) = (
                    src[0].clamp(0.0, (w - 1) as f32),
                    src[1].clamp(0.0, (h - 1) as f32),
                );
                let (x0, y0) = (sx as usize, sy as usize);
                let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
                let (fx, fy) = (sx - x0 as f32, sy - y0 as f32);
                for c in 0..3 {
                    let p = |x: usize, y: usize| self.scratch[(y * w + x) * 3 + c] as f32;
                    let v = p(x0, y0) * (1.0 - fx) * (1.0 - fy)
                        + p(x1, y0) * fx * (1.0 - fy)
                        + p(x0, y1) * (1.0 - fx) * fy
                        + p(x1, y1) * fx * fy;
                    rgb[i * 3 + c] = v.round() as u8;
                }
            }
        }
        if !self.kernel.is_empty() {
            self.blur(rgb);
        }
        if self.noise_sigma > 0.0 {
            // A fixed table of Gaussian samples read from a per-frame offset
            // (wrapping): a different, deterministic pattern every frame, in
            // contiguous runs the compiler vectorises.
            let table = &self.noise_table;
            let mut at = (noise_seed as usize) & (table.len() - 1);
            let mut rest = &mut rgb[..];
            while !rest.is_empty() {
                let n = rest.len().min(table.len() - at);
                let (run, tail) = rest.split_at_mut(n);
                for (v, d) in run.iter_mut().zip(&table[at..at + n]) {
                    *v = (*v as i16 + *d).clamp(0, 255) as u8;
                }
                rest = tail;
                at = 0;
            }
        }
    }

    /// Separable Gaussian blur, edges clamped. Each output is the kernel's
    /// weighted sum in kernel order, so the inner loops run along whole rows
    /// (vectorised) and give the same bytes as a pixel-by-pixel loop.
    fn blur(&mut self, rgb: &mut [u8]) {
        let (w, h) = (self.width, self.height);
        let r = self.kernel.len() / 2;
        let row_len = w * 3;
        let acc = &mut self.row_acc;
        // Horizontal into scratch.
        let kernel = &self.kernel;
        // One pixel's sum, its neighbours clamped at the row's ends.
        let clamped = |src: &[u8], dst: &mut [u8], x: usize| {
            for c in 0..3 {
                let mut a = 0.0f32;
                for (k, wgt) in kernel.iter().enumerate() {
                    let xx = (x + k).saturating_sub(r).min(w - 1);
                    a += wgt * src[xx * 3 + c] as f32;
                }
                dst[x * 3 + c] = a.round() as u8;
            }
        };
        for (src, dst) in rgb
            .chunks_exact(row_len)
            .zip(self.scratch.chunks_exact_mut(row_len))
        {
            if w <= 2 * r {
                (0..w).for_each(|x| clamped(src, dst, x));
                continue;
            }
            // Interior: output i (x·3 + c, x in r..w−r) reads src[i + 3(k − r)].
            let inner = (w - 2 * r) * 3;
            acc[..inner].fill(0.0);
            for (k, wgt) in kernel.iter().enumerate() {
                for (a, v) in acc[..inner].iter_mut().zip(&src[k * 3..k * 3 + inner]) {
                    *a += wgt * *v as f32;
                }
            }
            for (d, a) in dst[r * 3..r * 3 + inner].iter_mut().zip(&acc[..inner]) {
                *d = a.round() as u8;
            }
            // The r pixels at each end.
            (0..r).chain(w - r..w).for_each(|x| clamped(src, dst, x));
        }
        // Vertical back into rgb: whole rows at a time.
        for y in 0..h {
            acc[..row_len].fill(0.0);
            for (k, wgt) in kernel.iter().enumerate() {
                let yy = (y + k).saturating_sub(r).min(h - 1);
                let src = &self.scratch[yy * row_len..(yy + 1) * row_len];
                for (a, v) in acc[..row_len].iter_mut().zip(src) {
                    *a += wgt * *v as f32;
                }
            }
            for (d, a) in rgb[y * row_len..(y + 1) * row_len]
                .iter_mut()
                .zip(&acc[..row_len])
            {
                *d = a.round() as u8;
            }
        }
    }
}

/// 2^16 Gaussian samples of standard deviation `sigma`, rounded to whole
/// levels, from a fixed seed (Box–Muller).
fn noise_table(sigma: f64) -> Vec<i16> {
    let n = 1 << 16;
    let mut out = Vec::with_capacity(n);
    let mut state: u64 = 0x2545_F491_4F6C_DD1D;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    while out.len() < n {
        let (u1, u2) = (next(), next());
        let r = (-2.0 * u1.ln()).sqrt();
        let a = std::f64::consts::TAU * u2;
        out.push((r * a.cos() * sigma).round().clamp(-255.0, 255.0) as i16);
        out.push((r * a.sin() * sigma).round().clamp(-255.0, 255.0) as i16);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The blur pixel by pixel, each edge clamped: what `blur` must equal.
    fn blur_by_pixel(kernel: &[f32], w: usize, h: usize, rgb: &[u8]) -> Vec<u8> {
        let r = (kernel.len() / 2) as isize;
        let at = |img: &[u8], x: isize, y: isize, c: usize| {
            let (x, y) = (x.clamp(0, w as isize - 1), y.clamp(0, h as isize - 1));
            img[(y as usize * w + x as usize) * 3 + c] as f32
        };
        let pass = |img: &[u8], horizontal: bool| -> Vec<u8> {
            let mut out = vec![0u8; img.len()];
            for y in 0..h as isize {
                for x in 0..w as isize {
                    for c in 0..3 {
                        let mut a = 0.0f32;
                        for (k, wgt) in kernel.iter().enumerate() {
                            let d = k as isize - r;
                            a += wgt
                                * if horizontal {
                                    at(img, x + d, y, c)
                                } else {
                                    at(img, x, y + d, c)
                                };
                        }
                        out[(y as usize * w + x as usize) * 3 + c] = a.round() as u8;
                    }
                }
            }
            out
        };
        pass(&pass(rgb, true), false)
    }

    #[test]
    fn the_row_blur_equals_the_pixel_blur() {
        let r = Randomization {
            blur_px: 0.8,
            ..Randomization::default()
        };
        for (w, h) in [(37usize, 11usize), (5, 9)] {
            let mut post = PostProcess::new(w as u32, h as u32, &r);
            let img: Vec<u8> = (0..w * h * 3).map(|i| (i * 7919 % 251) as u8).collect();
            let want = blur_by_pixel(&post.kernel, w, h, &img);
            let mut got = img.clone();
            post.blur(&mut got);
            assert_eq!(got, want, "{w}×{h}");
        }
    }
}
