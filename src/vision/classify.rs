//! Layer 1: pixel classification in HSB (the paper moved from RGB to HSB
//! because light squares and light pieces overlapped in RGB).
//!
//! Each class's colour domain is a Gaussian in the HSB cone — feature
//! (s·b·cos h, s·b·sin h, b): hue as an angle, saturation scaled by brightness
//! (chroma), so the hue of near-black pixels, which is noise, carries little
//! weight — fitted from calibration samples. Classification is a lookup in a 32×32×32 RGB table built once
//! from the domains: a pixel takes the class of smallest Mahalanobis distance,
//! or *other* when no domain is within `max_distance`.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// What a pixel shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[repr(u8)]
pub enum Class {
    LightSquare = 0,
    DarkSquare = 1,
    LightPiece = 2,
    DarkPiece = 3,
    /// Arm, hand, table, shadow: anything else.
    Other = 4,
}

impl Class {
    pub const ALL: [Class; 5] = [
        Class::LightSquare,
        Class::DarkSquare,
        Class::LightPiece,
        Class::DarkPiece,
        Class::Other,
    ];

    /// Display colour in the classification map.
    pub fn map_rgb(self) -> [u8; 3] {
        match self {
            Class::LightSquare => [120, 220, 255],
            Class::DarkSquare => [0, 0, 160],
            Class::LightPiece => [255, 255, 0],
            Class::DarkPiece => [255, 0, 0],
            Class::Other => [90, 90, 90],
        }
    }

    fn from_u8(v: u8) -> Class {
        match v {
            0 => Class::LightSquare,
            1 => Class::DarkSquare,
            2 => Class::LightPiece,
            3 => Class::DarkPiece,
            _ => Class::Other,
        }
    }
}

/// The HSB-cone feature of an sRGB pixel: (s·v·cos h, s·v·sin h, v), each in −1..1.
pub fn feature(rgb: [u8; 3]) -> Vector3<f64> {
    let [r, g, b] = rgb.map(|c| c as f64 / 255.0);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let v = max;
    let d = max - min;
    let s = if max > 0.0 { d / max } else { 0.0 };
    let h = if d == 0.0 {
        0.0
    } else if max == r {
        60.0 * (((g - b) / d) % 6.0)
    } else if max == g {
        60.0 * ((b - r) / d + 2.0)
    } else {
        60.0 * ((r - g) / d + 4.0)
    };
    let hr = h.to_radians();
    Vector3::new(s * v * hr.cos(), s * v * hr.sin(), v)
}

/// A class's colour domain: mean and inverse covariance of the feature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Domain {
    pub class: Class,
    pub mean: [f64; 3],
    /// Inverse covariance, row-major.
    pub inv_cov: [f64; 9],
    /// Samples it was fitted from.
    pub samples: usize,
}

impl Domain {
    /// Fits a domain to feature samples; the covariance is regularised so a
    /// noise-free render (a single colour) still gives a usable domain.
    pub fn fit(class: Class, samples: &[Vector3<f64>]) -> Option<Domain> {
        if samples.len() < 8 {
            return None;
        }
        let n = samples.len() as f64;
        let mean = samples.iter().fold(Vector3::zeros(), |a, s| a + s) / n;
        let mut cov = Matrix3::zeros();
        for s in samples {
            let d = s - mean;
            cov += d * d.transpose();
        }
        cov /= n;
        // Floor: ±0.02 in each feature (≈ 5 levels of 255) is always "the same colour".
        cov += Matrix3::identity() * 0.02f64.powi(2);
        let inv = cov.try_inverse()?;
        Some(Domain {
            class,
            mean: [mean.x, mean.y, mean.z],
            inv_cov: [
                inv[(0, 0)],
                inv[(0, 1)],
                inv[(0, 2)],
                inv[(1, 0)],
                inv[(1, 1)],
                inv[(1, 2)],
                inv[(2, 0)],
                inv[(2, 1)],
                inv[(2, 2)],
            ],
            samples: samples.len(),
        })
    }

    /// As [`Domain::fit`], then twice refitted to the 90 % of samples nearest
    /// the domain, so blended edge pixels do not widen it.
    pub fn fit_robust(class: Class, samples: &[Vector3<f64>]) -> Option<Domain> {
        let mut d = Domain::fit(class, samples)?;
        let mut kept: Vec<Vector3<f64>> = samples.to_vec();
        for _ in 0..2 {
            let mut dist: Vec<(f64, usize)> = kept
                .iter()
                .enumerate()
                .map(|(i, f)| (d.distance2(f), i))
                .collect();
            dist.sort_by(|a, b| a.0.total_cmp(&b.0));
            let keep = (dist.len() * 9 / 10).max(8);
            kept = dist[..keep.min(dist.len())]
                .iter()
                .map(|(_, i)| kept[*i])
                .collect();
            d = Domain::fit(class, &kept)?;
        }
        d.samples = samples.len();
        Some(d)
    }

    /// Squared Mahalanobis distance of a feature to this domain.
    pub fn distance2(&self, f: &Vector3<f64>) -> f64 {
        let d = f - Vector3::new(self.mean[0], self.mean[1], self.mean[2]);
        let m = Matrix3::from_row_slice(&self.inv_cov);
        (d.transpose() * m * d)[(0, 0)]
    }
}

/// Bits per channel of the lookup table.
const LUT_BITS: u32 = 5;
const LUT_SIZE: usize = 1 << (3 * LUT_BITS);

/// The fast classifier: a quantised RGB → class table.
#[derive(Clone)]
pub struct Classifier {
    lut: Vec<u8>,
}

impl std::fmt::Debug for Classifier {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Classifier")
            .field("entries", &self.lut.len())
            .finish()
    }
}

impl Classifier {
    /// Builds the table: each RGB bin centre takes the nearest domain within
    /// `max_distance` (Mahalanobis, in standard deviations), else `Other`.
    pub fn new(domains: &[Domain], max_distance: f64) -> Classifier {
        let mut lut = vec![Class::Other as u8; LUT_SIZE];
        let step = 1u32 << (8 - LUT_BITS);
        let limit = max_distance * max_distance;
        for (i, entry) in lut.iter_mut().enumerate() {
            let i = i as u32;
            let r = (i >> (2 * LUT_BITS)) & ((1 << LUT_BITS) - 1);
            let g = (i >> LUT_BITS) & ((1 << LUT_BITS) - 1);
            let b = i & ((1 << LUT_BITS) - 1);
            let c = [r, g, b].map(|q| (q * step + step / 2) as u8);
            let f = feature(c);
            let mut best = (limit, Class::Other);
            for d in domains {
                let d2 = d.distance2(&f);
                if d2 < best.0 {
                    best = (d2, d.class);
                }
            }
            *entry = best.1 as u8;
        }
        Classifier { lut }
    }

    /// Class of one pixel.
    #[inline]
    pub fn classify(&self, rgb: [u8; 3]) -> Class {
        Class::from_u8(self.lut[lut_index(rgb)])
    }

    /// Classifies the pixels of `out` not classified yet (a [`LazyClasses`]
    /// cache) from their RGB8 buffer.
    pub fn complete(&self, rgb: &[u8], out: &mut [u8]) {
        for (c, p) in out.iter_mut().zip(rgb.chunks_exact(3)) {
            if *c == UNKNOWN {
                *c = self.lut[lut_index([p[0], p[1], p[2]])];
            }
        }
    }

    /// Classifies a whole RGB8 buffer into `out` (one class byte per pixel).
    pub fn classify_into(&self, rgb: &[u8], out: &mut Vec<u8>) {
        out.clear();
        out.extend(
            rgb.chunks_exact(3)
                .map(|p| self.lut[lut_index([p[0], p[1], p[2]])]),
        );
    }
}

#[inline]
fn lut_index(rgb: [u8; 3]) -> usize {
    let s = 8 - LUT_BITS;
    ((rgb[0] as usize >> s) << (2 * LUT_BITS))
        | ((rgb[1] as usize >> s) << LUT_BITS)
        | (rgb[2] as usize >> s)
}

/// Where a layer reads pixel classes from: a whole [`ClassMap`], or
/// [`LazyClasses`] that classify a pixel only when a layer asks for it.
pub trait PixelClasses {
    fn width(&self) -> usize;
    fn height(&self) -> usize;
    /// The class byte of pixel (x, y) (inside the image).
    fn class_u8(&mut self, x: usize, y: usize) -> u8;
    #[inline]
    fn class_at(&mut self, x: usize, y: usize) -> Class {
        Class::from_u8(self.class_u8(x, y))
    }
    /// The class byte of a pixel read once (not worth remembering).
    #[inline]
    fn class_u8_once(&mut self, x: usize, y: usize) -> u8 {
        self.class_u8(x, y)
    }
    /// The first x in `x0..=x1` of row `y` (from `x1` down when `backwards`)
    /// whose class is `class`.
    fn find_in_row(
        &mut self,
        y: usize,
        x0: usize,
        x1: usize,
        backwards: bool,
        class: u8,
    ) -> Option<usize> {
        if backwards {
            (x0..=x1).rev().find(|x| self.class_u8_once(*x, y) == class)
        } else {
            (x0..=x1).find(|x| self.class_u8_once(*x, y) == class)
        }
    }
}

impl PixelClasses for &ClassMap {
    fn width(&self) -> usize {
        self.width as usize
    }
    fn height(&self) -> usize {
        self.height as usize
    }
    #[inline]
    fn class_u8(&mut self, x: usize, y: usize) -> u8 {
        self.classes[y * self.width as usize + x]
    }
}

/// Not classified yet (in a [`LazyClasses`] cache).
const UNKNOWN: u8 = 0xFF;

/// A frame's classes computed on demand, each pixel at most once: the
/// board layer looks at a sparse grid and along the frame's edges, the
/// occupancy layer at 64 small windows — a few percent of the pixels.
pub struct LazyClasses<'a> {
    rgb: &'a [u8],
    width: usize,
    height: usize,
    classifier: &'a Classifier,
    cache: &'a mut Vec<u8>,
}

impl<'a> LazyClasses<'a> {
    /// Classes of an RGB8 frame of `width` × `height`; `cache` is reused
    /// from frame to frame.
    pub fn new(
        rgb: &'a [u8],
        width: usize,
        height: usize,
        classifier: &'a Classifier,
        cache: &'a mut Vec<u8>,
    ) -> LazyClasses<'a> {
        cache.clear();
        cache.resize(width * height, UNKNOWN);
        LazyClasses {
            rgb,
            width,
            height,
            classifier,
            cache,
        }
    }
}

impl PixelClasses for &mut LazyClasses<'_> {
    fn width(&self) -> usize {
        self.width
    }
    fn height(&self) -> usize {
        self.height
    }
    #[inline]
    fn class_u8(&mut self, x: usize, y: usize) -> u8 {
        let i = y * self.width + x;
        let c = self.cache[i];
        if c != UNKNOWN {
            return c;
        }
        let p = &self.rgb[i * 3..i * 3 + 3];
        let c = self.classifier.lut[lut_index([p[0], p[1], p[2]])];
        self.cache[i] = c;
        c
    }
    #[inline]
    fn class_u8_once(&mut self, x: usize, y: usize) -> u8 {
        let i = (y * self.width + x) * 3;
        let p = &self.rgb[i..i + 3];
        self.classifier.lut[lut_index([p[0], p[1], p[2]])]
    }
    fn find_in_row(
        &mut self,
        y: usize,
        x0: usize,
        x1: usize,
        backwards: bool,
        class: u8,
    ) -> Option<usize> {
        if x0 > x1 || x1 >= self.width {
            return None;
        }
        let row = &self.rgb[(y * self.width + x0) * 3..(y * self.width + x1 + 1) * 3];
        let lut = &self.classifier.lut;
        let hit = |p: &[u8]| lut[lut_index([p[0], p[1], p[2]])] == class;
        if backwards {
            row.chunks_exact(3).rposition(hit).map(|i| x0 + i)
        } else {
            row.chunks_exact(3).position(hit).map(|i| x0 + i)
        }
    }
}

/// A classified frame: one class per pixel.
#[derive(Debug, Clone, Default)]
pub struct ClassMap {
    pub width: u32,
    pub height: u32,
    pub classes: Vec<u8>,
}

impl ClassMap {
    #[inline]
    pub fn at(&self, x: u32, y: u32) -> Class {
        Class::from_u8(self.classes[(y * self.width + x) as usize])
    }

    /// The map as an image, one display colour per class.
    pub fn to_image(&self) -> image::RgbImage {
        image::RgbImage::from_fn(self.width, self.height, |x, y| {
            image::Rgb(self.at(x, y).map_rgb())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hue_separates_cream_from_pale_cyan() {
        let cream = feature([238, 222, 182]);
        let cyan = feature([178, 228, 236]);
        assert!((cream - cyan).norm() > 0.3);
    }

    #[test]
    fn nearest_domain_wins_and_far_colours_are_other() {
        let jitter = |c: [u8; 3]| -> Vec<Vector3<f64>> {
            (0..20)
                .map(|i| feature([c[0].saturating_add(i % 3), c[1], c[2].saturating_sub(i % 2)]))
                .collect()
        };
        let domains = vec![
            Domain::fit(Class::LightSquare, &jitter([178, 228, 236])).unwrap(),
            Domain::fit(Class::DarkPiece, &jitter([140, 24, 30])).unwrap(),
        ];
        let c = Classifier::new(&domains, 4.0);
        assert_eq!(c.classify([180, 226, 236]), Class::LightSquare);
        assert_eq!(c.classify([138, 26, 32]), Class::DarkPiece);
        assert_eq!(c.classify([20, 200, 20]), Class::Other);
    }
}
