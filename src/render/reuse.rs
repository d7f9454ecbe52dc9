//! Watching frames from a kept frame: the last watching frame, drawn at the
//! camera's nominal pose and light, is redrawn only where a visual moved,
//! then developed into this frame: resampled to its jittered pose and
//! given its light.
//!
//! Nothing the shader draws reaches outside a visual's own outline (no
//! shadows, no reflections), so a visual that moved changes only the pixels
//! of its outline before and after; the table, board and resting pieces
//! keep theirs.

use nalgebra::{Matrix3, Point3, Vector3};

use super::camera::CameraModel;
use super::gpu::Region;
use crate::sim::world::{Visual, VisualShape};

/// A move smaller than this changes no pixel worth redrawing, mm (0.01 px).
const STILL_MM: f64 = 0.01;
/// A turn smaller than this likewise (quaternion components).
const STILL_ROTATION: f32 = 1e-6;
/// Pixels added around an outline: the anti-aliased edge and rounding.
const MARGIN_PX: f64 = 2.0;
/// Region sizes are rounded up to these steps, pixels (the rasterizer's
/// blocks).
const STEP_PX: [u32; 2] = [8, 8];
/// Two regions are drawn as one where that draws at most this many more
/// pixels: a region's own cost (its fill and draw calls, scissored in one
/// pass) is that of a few thousand pixels.
const MERGE_PX: f64 = 4_000.0;
/// Parts of a whole frame are this many pixels in steps (their targets are
/// kept by size, so sizes are few). No multiple of 48 or 40 is a power of
/// two, nor are the frame's 640 × 480: Mesa's software rasterizer compiles
/// the code that resolves a multisampled target once for each kind of
/// size (power of two or not, each side), 20–40 ms of every game's start.
const PART_STEP_PX: [u32; 2] = [48, 40];
/// Two parts of a whole frame are drawn as one where that draws at most
/// this many more pixels: a part's own cost is its pass, its clear and its
/// resolve.
const PART_MERGE_PX: f64 = 16_000.0;
/// Above this share of the frame, parts cost more than one whole draw.
const PARTS_AT_MOST: f64 = 0.85;
/// Above this share of the frame, one whole redraw is cheaper than parts.
const MOST_OF_THE_FRAME: f64 = 0.5;

/// The kept frame: sRGB pixels at the nominal pose and light, and the
/// visuals they show.
pub struct KeptFrame {
    pub rgb: Vec<u8>,
    pub visuals: Vec<Visual>,
    width: u32,
    height: u32,
}

impl KeptFrame {
    /// An empty kept frame: the first watching frame draws it whole.
    pub fn new(width: u32, height: u32) -> KeptFrame {
        KeptFrame {
            rgb: vec![0; width as usize * height as usize * 3],
            visuals: Vec::new(),
            width,
            height,
        }
    }

    /// The regions to redraw so that the kept frame shows `now`; `None`:
    /// redraw it whole (the first frame, visuals added or removed, a
    /// visual behind the camera, or most of the frame changed).
    pub fn stale_regions(&self, model: &CameraModel, now: &[Visual]) -> Option<Vec<Region>> {
        if self.visuals.len() != now.len() {
            return None;
        }
        let mut boxes: Vec<[f64; 4]> = Vec::new();
        let project = model.projector();
        for (was, is) in self.visuals.iter().zip(now) {
            if was.shape != is.shape || was.rgb != is.rgb {
                return None;
            }
            if still(was, is) {
                continue;
            }
            for v in [was, is] {
                if let Some(b) = outline(&project, model, v)? {
                    boxes.push(b);
                }
            }
        }
        let boxes = merged(boxes, MERGE_PX);
        let frame = self.width as f64 * self.height as f64;
        let covered: f64 = boxes.iter().map(area).sum();
        if covered > MOST_OF_THE_FRAME * frame {
            return None;
        }
        Some(
            boxes
                .iter()
                .map(|b| region_of(b, self.width, self.height, STEP_PX))
                .collect(),
        )
    }
}

/// Whether a visual stands where it stood (to 0.01 mm, 1e-6 of a turn).
fn still(was: &Visual, is: &Visual) -> bool {
    let (a, b) = (was.pose.translation, is.pose.translation);
    let moved_mm = ((a.x - b.x) as f64)
        .hypot((a.y - b.y) as f64)
        .hypot((a.z - b.z) as f64)
        * 1e3;
    let (p, q) = (was.pose.rotation, is.pose.rotation);
    let turned = [(p.x - q.x), (p.y - q.y), (p.z - q.z), (p.w - q.w)]
        .iter()
        .any(|d| d.abs() > STILL_ROTATION);
    moved_mm < STILL_MM && !turned
}

/// The pixel box [x0, y0, x1, y1] a visual can cover, its margin
/// included and clipped to the frame; `Some(None)` off the frame, `None`
/// when part of it is behind the camera.
fn outline(
    project: &impl Fn([f64; 3]) -> Option<[f64; 2]>,
    model: &CameraModel,
    v: &Visual,
) -> Option<Option<[f64; 4]>> {
    let half = match v.shape {
        VisualShape::Cuboid { half } => [half.x, half.y, half.z],
        VisualShape::Cylinder {
            radius,
            half_height,
        } => [radius, radius, half_height],
    }
    .map(|h| h as f64 * 1e3);
    let pose = super::board_from_visual_mm(v);
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for k in 0..8 {
        let sign = |bit: usize| if k & bit == 0 { -1.0 } else { 1.0 };
        let p = pose * Point3::new(sign(1) * half[0], sign(2) * half[1], sign(4) * half[2]);
        let [x, y] = project([p.x, p.y, p.z])?;
        b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
    }
    let (w, h) = (model.width as f64, model.height as f64);
    let b = [
        (b[0] - MARGIN_PX).floor().max(0.0),
        (b[1] - MARGIN_PX).floor().max(0.0),
        (b[2] + MARGIN_PX).ceil().min(w),
        (b[3] + MARGIN_PX).ceil().min(h),
    ];
    Some((b[0] < b[2] && b[1] < b[3]).then_some(b))
}

/// The pixel box a visual can cover ([`outline`]): `None` when it lies
/// partly behind the camera (it may cover anything), `Some(None)` when
/// it is off the frame.
pub type Outline = Option<Option<[f64; 4]>>;

/// Each visual's [`Outline`] seen by `model`, into `out` (in order).
pub fn outlines_into(model: &CameraModel, visuals: &[Visual], out: &mut Vec<Outline>) {
    let project = model.projector();
    out.clear();
    out.extend(visuals.iter().map(|v| outline(&project, model, v)));
}

/// The regions of a whole frame that visuals of these `outlines` can
/// cover, at most `max`, to draw it in parts (everywhere else shows the
/// background); `None` where one whole draw is cheaper (the parts would
/// cover most of the frame) or a visual lies partly behind the camera.
pub fn content_regions(
    model: &CameraModel,
    outlines: &[Outline],
    max: usize,
) -> Option<Vec<Region>> {
    let mut boxes = Vec::with_capacity(outlines.len());
    for o in outlines {
        if let Some(b) = (*o)? {
            boxes.push(b);
        }
    }
    let mut boxes = merged(boxes, PART_MERGE_PX);
    while boxes.len() > max.max(1) {
        // The two that cost least drawn as one.
        let mut best = (f64::INFINITY, 0, 1);
        for i in 0..boxes.len() {
            for j in i + 1..boxes.len() {
                let (a, b) = (&boxes[i], &boxes[j]);
                let extra = area(&union(a, b)) - area(a) - area(b);
                if extra < best.0 {
                    best = (extra, i, j);
                }
            }
        }
        let (_, i, j) = best;
        let b = boxes.swap_remove(j);
        boxes[i] = union(&boxes[i], &b);
        boxes = merged(boxes, PART_MERGE_PX);
    }
    let regions: Vec<Region> = boxes
        .iter()
        .map(|b| region_of(b, model.width, model.height, PART_STEP_PX))
        .collect();
    let covered: f64 = regions
        .iter()
        .map(|r| r.width as f64 * r.height as f64)
        .sum();
    let frame = model.width as f64 * model.height as f64;
    (covered <= PARTS_AT_MOST * frame).then_some(regions)
}

/// Whether a visual of this outline can cover a pixel of `region`.
pub fn covers(outline: &Outline, region: &Region) -> bool {
    match outline {
        None => true,
        Some(None) => false,
        Some(Some(b)) => {
            b[0] < (region.x + region.width) as f64
                && b[2] > region.x as f64
                && b[1] < (region.y + region.height) as f64
                && b[3] > region.y as f64
        }
    }
}

/// A pixel box's area.
fn area(b: &[f64; 4]) -> f64 {
    (b[2] - b[0]) * (b[3] - b[1])
}

/// The smallest box holding both.
fn union(a: &[f64; 4], b: &[f64; 4]) -> [f64; 4] {
    [
        a[0].min(b[0]),
        a[1].min(b[1]),
        a[2].max(b[2]),
        a[3].max(b[3]),
    ]
}

/// Boxes merged until none overlaps another, or would cost less drawn as
/// one (a union at most `merge_px` larger than the two).
fn merged(mut boxes: Vec<[f64; 4]>, merge_px: f64) -> Vec<[f64; 4]> {
    'again: loop {
        for i in 0..boxes.len() {
            for j in i + 1..boxes.len() {
                let u = union(&boxes[i], &boxes[j]);
                if area(&u) <= area(&boxes[i]) + area(&boxes[j]) + merge_px {
                    boxes[i] = u;
                    boxes.swap_remove(j);
                    continue 'again;
                }
            }
        }
        return boxes;
    }
}

/// The region drawn for a box: its size rounded up to `step`, moved back
/// inside the frame where the rounding took it past an edge.
fn region_of(b: &[f64; 4], width: u32, height: u32, step: [u32; 2]) -> Region {
    let fit = |lo: f64, hi: f64, step: u32, size: u32| {
        let len = ((hi - lo) as u32)
            .div_ceil(step)
            .saturating_mul(step)
            .min(size);
        let start = (lo as u32).min(size - len);
        (start, len)
    };
    let (x, w) = fit(b[0], b[2], step[0], width);
    let (y, h) = fit(b[1], b[3], step[1], height);
    Region {
        x,
        y,
        width: w,
        height: h,
    }
}

/// pixel ← board plane z = 0 (mm) of a camera model, homogeneous.
fn pixel_from_board_plane(model: &CameraModel) -> Matrix3<f64> {
    let m = model.clip_from_board();
    let (w, h) = (model.width as f64, model.height as f64);
    let clip = Matrix3::from_rows(
        &[
            m.fixed_view::<1, 4>(0, 0).into_owned(),
            m.fixed_view::<1, 4>(1, 0).into_owned(),
            m.fixed_view::<1, 4>(3, 0).into_owned(),
        ]
        .map(|r| nalgebra::RowVector3::new(r[0], r[1], r[3])),
    );
    #[rustfmt::skip]
    let to_pixels = Matrix3::new(
        w / 2.0, 0.0, w / 2.0,
        0.0, -h / 2.0, h / 2.0,
        0.0, 0.0, 1.0,
    );
    to_pixels * clip
}

/// The kept frame's pixel ← this frame's pixel: the homography the board
/// plane induces between the nominal and the jittered camera. Exact for
/// the jitter's rotation at any depth; its shift of a fraction of a
/// millimetre moves what stands 50 mm above the board by 0.05 px at most.
pub fn source_from_frame(nominal: &CameraModel, jittered: &CameraModel) -> Matrix3<f64> {
    let frame = pixel_from_board_plane(jittered);
    match frame.try_inverse() {
        Some(inv) => pixel_from_board_plane(nominal) * inv,
        None => Matrix3::identity(),
    }
}

/// Writes this frame into `out` from the kept frame `kept` (both sRGB,
/// `width` × `height` × 3): each pixel bilinearly resampled where
/// `source_from_frame` puts it (edges clamped), each channel's light scaled
/// by `gains` in linear light (see [`level_scale`]).
pub fn develop(
    kept: &[u8],
    width: usize,
    height: usize,
    source_from_frame: &Matrix3<f64>,
    gains: [f64; 3],
    out: &mut [u8],
) {
    develop_rows(kept, width, height, source_from_frame, gains, out, &|_| {
        true
    });
}

/// The rows of this frame that [`develop`] fills from a pixel of one of
/// `regions` of the kept frame (`true`), and those it fills from
/// elsewhere: those can be developed while the regions are redrawn.
pub fn rows_reading(
    source_from_frame: &Matrix3<f64>,
    width: usize,
    height: usize,
    regions: &[Region],
) -> Vec<bool> {
    (0..height)
        .map(|y| {
            // A row's sources lie on a line (a homography keeps lines), so
            // its ends bound them; the filter reads one row below, and the
            // rounding half a row either way; sources beyond the frame read
            // its edge.
            let source_y = |x: f64| {
                let p = source_from_frame * Vector3::new(x, y as f64 + 0.5, 1.0);
                p.y / p.z
            };
            let (a, b) = (source_y(0.0), source_y(width as f64));
            if !(a.is_finite() && b.is_finite()) {
                return true;
            }
            let last = height.saturating_sub(1) as f64;
            let (lo, hi) = (
                (a.min(b).floor() - 2.0).clamp(0.0, last),
                (a.max(b).ceil() + 2.0).clamp(0.0, last),
            );
            regions
                .iter()
                .any(|r| lo < (r.y + r.height) as f64 && hi >= r.y as f64)
        })
        .collect()
}

/// [`develop`] of the rows `pick` picks; the others of `out` are left
/// as they were.
pub fn develop_rows(
    kept: &[u8],
    width: usize,
    height: usize,
    source_from_frame: &Matrix3<f64>,
    gains: [f64; 3],
    out: &mut [u8],
    pick: &(dyn Fn(usize) -> bool + Sync),
) {
    let row = width * 3;
    // Each byte's scale, repeating every pixel, for a whole segment.
    let scale = gains.map(level_scale);
    let mut scales = [0u16; SEGMENT * 3];
    for (i, m) in scales.iter_mut().enumerate() {
        *m = scale[i % 3];
    }
    // The source of a pixel, in 1/16 px (weights of 1/16: every sum of
    // the filter fits 16 bits; the shift is exact to 1/32 px).
    let at = |x: f64, y: f64| source_sixteenths(source_from_frame, x, y);
    let rows = |first: usize, out: &mut [u8]| {
        for (k, out_row) in out.chunks_exact_mut(row).enumerate() {
            if !pick(first + k) {
                continue;
            }
            develop_row(
                kept,
                width,
                height,
                first + k,
                &at,
                &scale,
                &scales,
                out_row,
            );
        }
    };
    let out = &mut out[..row * height];
    // Half the rows on a second core where the machine has one.
    if height >= 2 && second_core() {
        let (upper, lower) = out.split_at_mut(row * (height / 2));
        std::thread::scope(|s| {
            s.spawn(|| rows(height / 2, lower));
            rows(0, upper);
        });
    } else {
        rows(0, out);
    }
}

/// Whether a second core is there to develop half of each frame.
fn second_core() -> bool {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get())) > 1
}

/// The kept frame's position of pixel (x, y)'s centre, in 1/16 px from
/// the kept frame's pixel centres.
fn source_sixteenths(source_from_frame: &Matrix3<f64>, x: f64, y: f64) -> (i64, i64) {
    let p = source_from_frame * Vector3::new(x + 0.5, y + 0.5, 1.0);
    // Rounded by truncating from above zero (f64::round is a library
    // call here): sources lie within ±2^16 px.
    const OFFSET: f64 = (1u64 << 20) as f64;
    let sixteenths = |v: f64| ((v - 0.5) * 16.0 + OFFSET + 0.5) as i64 - (1 << 20);
    (sixteenths(p.x / p.z), sixteenths(p.y / p.z))
}

/// One row `y` of [`develop`].
#[allow(clippy::too_many_arguments)]
fn develop_row(
    kept: &[u8],
    width: usize,
    height: usize,
    y: usize,
    at: &impl Fn(f64, f64) -> (i64, i64),
    scale: &[u16; 3],
    scales: &[u16; SEGMENT * 3],
    out_row: &mut [u8],
) {
    let row = width * 3;
    {
        for (s, out_seg) in out_row.chunks_mut(SEGMENT * 3).enumerate() {
            let n = out_seg.len() / 3;
            let x = s * SEGMENT;
            // One shift for the segment, taken at its middle: a jitter of
            // 0.1° turns the frame by 0.03 px across half a segment (16 px).
            let (sx, sy) = at((x + n / 2) as f64, y as f64);
            let (ix, iy) = ((sx >> 4) - (n / 2) as i64, sy >> 4);
            let (fx, fy) = ((sx & 15) as u16, (sy & 15) as u16);
            let inside =
                ix >= 0 && iy >= 0 && ix + n as i64 + 1 < width as i64 && iy + 1 < height as i64;
            if inside {
                // A fixed 2 × 2 filter over contiguous bytes, then the
                // light's scale: both vectorise.
                let start = iy as usize * row + ix as usize * 3;
                let top = &kept[start..start + (n + 1) * 3];
                let bottom = &kept[start + row..start + row + (n + 1) * 3];
                filter(top, bottom, [fx, fy], scales, out_seg);
            } else {
                // At the frame's edges: each tap clamped into the frame.
                // The pixels whose taps all lie within a row still take
                // the fixed filter, between the clamped rows.
                let clamp_x = |v: i64| v.clamp(0, width as i64 - 1) as usize;
                let clamp_y = |v: i64| v.clamp(0, height as i64 - 1) as usize;
                let (y0, y1) = (clamp_y(iy), clamp_y(iy + 1));
                let k0 = (-ix).clamp(0, n as i64) as usize;
                let k1 = (width as i64 - 1 - ix).clamp(k0 as i64, n as i64) as usize;
                if k1 > k0 {
                    let from = |r: usize| r * row + (ix + k0 as i64) as usize * 3;
                    let len = (k1 - k0 + 1) * 3;
                    filter(
                        &kept[from(y0)..from(y0) + len],
                        &kept[from(y1)..from(y1) + len],
                        [fx, fy],
                        &scales[k0 * 3..],
                        &mut out_seg[k0 * 3..k1 * 3],
                    );
                }
                for (k, o) in out_seg
                    .chunks_exact_mut(3)
                    .enumerate()
                    .filter(|(k, _)| *k < k0 || *k >= k1)
                {
                    let (x0, x1) = (clamp_x(ix + k as i64), clamp_x(ix + k as i64 + 1));
                    for (c, o) in o.iter_mut().enumerate() {
                        let p = |x: usize, y: usize| kept[y * row + x * 3 + c] as u16;
                        let t = p(x0, y0) * (16 - fx) + p(x1, y0) * fx;
                        let b = p(x0, y1) * (16 - fx) + p(x1, y1) * fx;
                        *o = scaled(t * (16 - fy) + b * fy, scale[c]);
                    }
                }
            }
        }
    }
}

/// The 2 × 2 filter of a segment: `out[i]` from `top[i]`, `top[i + 3]`,
/// `bottom[i]`, `bottom[i + 3]` with weights in 1/16, then each byte's
/// light scale. With AVX2 where the processor has it (twice the lanes).
fn filter(top: &[u8], bottom: &[u8], f: [u16; 2], scales: &[u16], out: &mut [u8]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2 (checked just above).
        unsafe { filter_avx2(top, bottom, f, scales, out) };
        return;
    }
    filter_any(top, bottom, f, scales, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn filter_avx2(top: &[u8], bottom: &[u8], f: [u16; 2], scales: &[u16], out: &mut [u8]) {
    filter_any(top, bottom, f, scales, out);
}

#[inline(always)]
fn filter_any(top: &[u8], bottom: &[u8], [fx, fy]: [u16; 2], scales: &[u16], out: &mut [u8]) {
    let n = out.len();
    let (top, top_next) = (&top[..n], &top[3..n + 3]);
    let (bottom, bottom_next) = (&bottom[..n], &bottom[3..n + 3]);
    let scales = &scales[..n];
    for i in 0..n {
        let t = top[i] as u16 * (16 - fx) + top_next[i] as u16 * fx;
        let b = bottom[i] as u16 * (16 - fx) + bottom_next[i] as u16 * fx;
        out[i] = scaled(t * (16 - fy) + b * fy, scales[i]);
    }
}

/// Pixels that share one sub-pixel shift in [`develop`].
const SEGMENT: usize = 32;

/// An sRGB level × 256 (the filter's sum), scaled by a [`level_scale`].
#[inline]
fn scaled(level_x256: u16, scale: u16) -> u8 {
    // (level × 256 × scale / 2^16 = level × gain × 128) / 128, rounded.
    let v = ((level_x256 as u32 * scale as u32) >> 16) as u16;
    ((v + 64) >> 7).min(255) as u8
}

/// The factor on sRGB levels (in 1/2^15) that scales their linear light
/// by `gain`: sRGB is a power law of 2.2 to within a level (its linear toe
/// below level 10 aside), so the factor is `gain^(1/2.2)`. For the gains
/// of a frame's light (±20 %) the result is within 2 levels of the exact
/// transfer everywhere and within 1 above level 50
/// (`tests::the_light_scale_follows_srgb`).
fn level_scale(gain: f64) -> u16 {
    (gain.max(0.0).powf(1.0 / 2.2) * 32768.0)
        .round()
        .min(u16::MAX as f64) as u16
}

/// sRGB → linear light, and back.
#[cfg(test)]
fn linear_to_srgb(c: f64) -> f64 {
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nominal_light_keeps_every_level() {
        let one = level_scale(1.0);
        assert!((0..=255u16).all(|v| scaled(v * 256, one) as u16 == v));
    }

    #[test]
    fn the_light_scale_follows_srgb() {
        for gain in [0.8, 0.9, 0.95, 1.05, 1.1, 1.2] {
            let m = level_scale(gain);
            for v in 0..=255u16 {
                let linear = crate::render::srgb_to_linear(v as f64 / 255.0) * gain;
                let exact = (linear_to_srgb(linear.min(1.0)) * 255.0).round() as i32;
                let got = scaled(v * 256, m) as i32;
                let allowed = if v > 50 { 1 } else { 2 };
                assert!(
                    (got - exact).abs() <= allowed,
                    "gain {gain}, level {v}: {got}, exact {exact}"
                );
            }
        }
    }

    #[test]
    fn a_shift_of_whole_pixels_moves_the_kept_frame_and_clamps_its_edge() {
        let (w, h) = (40usize, 6usize);
        let kept: Vec<u8> = (0..w * h * 3).map(|i| (i * 37 % 251) as u8).collect();
        let mut out = vec![0u8; kept.len()];
        #[rustfmt::skip]
        let shift = Matrix3::new(
            1.0, 0.0, 2.0,
            0.0, 1.0, 1.0,
            0.0, 0.0, 1.0,
        );
        develop(&kept, w, h, &shift, [1.0; 3], &mut out);
        for y in 0..h {
            for x in 0..w {
                let (sx, sy) = ((x + 2).min(w - 1), (y + 1).min(h - 1));
                for c in 0..3 {
                    assert_eq!(
                        out[(y * w + x) * 3 + c],
                        kept[(sy * w + sx) * 3 + c],
                        "({x}, {y}) channel {c}"
                    );
                }
            }
        }
        // Half a pixel: the mean of the two neighbours; a gain brightens.
        let flat: Vec<u8> = (0..w * h)
            .flat_map(|i| [(i % w * 4) as u8, 100, 100])
            .collect();
        let half = Matrix3::new(1.0, 0.0, 0.5, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        develop(&flat, w, h, &half, [1.0, 1.2, 1.0], &mut out);
        assert_eq!(out[10 * 3], 42, "between 40 and 44");
        assert!(out[10 * 3 + 1] > 100 && out[10 * 3 + 2] == 100);
    }

    #[test]
    fn regions_are_rounded_to_their_steps_inside_the_frame() {
        let r = region_of(&[603.0, 461.0, 640.0, 480.0], 640, 480, STEP_PX);
        assert_eq!((r.width, r.height), (40, 24));
        assert_eq!((r.x + r.width, r.y + r.height), (640, 480));
        assert_eq!((r.width % STEP_PX[0], r.height % STEP_PX[1]), (0, 0));
        let r = region_of(&[0.0, 0.0, 639.0, 479.0], 640, 480, STEP_PX);
        assert_eq!((r.x, r.y, r.width, r.height), (0, 0, 640, 480));
    }

    #[test]
    fn rows_that_read_no_redrawn_region_develop_the_same_before_it() {
        let (w, h) = (96usize, 64usize);
        let old: Vec<u8> = (0..w * h * 3).map(|i| (i * 37 % 251) as u8).collect();
        let regions = [
            Region {
                x: 8,
                y: 56,
                width: 40,
                height: 8,
            },
            Region {
                x: 40,
                y: 0,
                width: 16,
                height: 8,
            },
            Region {
                x: 16,
                y: 24,
                width: 24,
                height: 16,
            },
        ];
        let mut new = old.clone();
        for r in &regions {
            let (x0, y0) = (r.x as usize, r.y as usize);
            for y in y0..y0 + r.height as usize {
                for x in x0..x0 + r.width as usize {
                    for c in 0..3 {
                        new[(y * w + x) * 3 + c] ^= 0xa5;
                    }
                }
            }
        }
        // Shifts past the frame's edges both ways, and a slight turn.
        for (dy, turn) in [(2.6, 0.0), (-2.6, 0.0), (0.4, 0.02), (-0.3, -0.03)] {
            #[rustfmt::skip]
            let source = Matrix3::new(
                1.0, -turn, 0.7,
                turn, 1.0, dy,
                0.0, 0.0, 1.0,
            );
            let stale = rows_reading(&source, w, h, &regions);
            assert!(stale.iter().any(|s| !s) && stale.iter().any(|s| *s));
            let mut split = vec![0u8; w * h * 3];
            develop_rows(&old, w, h, &source, [1.1, 0.9, 1.0], &mut split, &|y| {
                !stale[y]
            });
            develop_rows(&new, w, h, &source, [1.1, 0.9, 1.0], &mut split, &|y| {
                stale[y]
            });
            let mut whole = vec![0u8; w * h * 3];
            develop(&new, w, h, &source, [1.1, 0.9, 1.0], &mut whole);
            assert!(split == whole, "shift {dy}, turn {turn}");
        }
    }

    #[test]
    fn develop_is_the_clamped_filter_of_every_pixel() {
        let (w, h) = (100usize, 40usize);
        let kept: Vec<u8> = (0..w * h * 3).map(|i| (i * 53 % 249) as u8).collect();
        let gains = [1.2, 0.8, 1.0];
        let scale = gains.map(level_scale);
        // Shifts that put segments partly or wholly past each edge.
        for (dx, dy) in [
            (0.3, 0.2),
            (-1.7, 0.9),
            (2.45, -1.3),
            (-40.0, 3.1),
            (37.5, -2.2),
        ] {
            #[rustfmt::skip]
            let source = Matrix3::new(
                1.0, 0.001, dx,
                -0.001, 1.0, dy,
                0.0, 0.0, 1.0,
            );
            let mut out = vec![0u8; w * h * 3];
            develop(&kept, w, h, &source, gains, &mut out);
            for y in 0..h {
                for x in 0..w {
                    // The segment's one shift, then each tap clamped.
                    let s0 = x / SEGMENT * SEGMENT;
                    let n = SEGMENT.min(w - s0);
                    let (sx, sy) = source_sixteenths(&source, (s0 + n / 2) as f64, y as f64);
                    let (fx, fy) = ((sx & 15) as u16, (sy & 15) as u16);
                    let ix = (sx >> 4) - (n / 2) as i64 + (x - s0) as i64;
                    let cx = |v: i64| v.clamp(0, w as i64 - 1) as usize;
                    let cy = |v: i64| v.clamp(0, h as i64 - 1) as usize;
                    for c in 0..3 {
                        let p = |px: usize, py: usize| kept[(py * w + px) * 3 + c] as u16;
                        let (y0, y1) = (cy(sy >> 4), cy((sy >> 4) + 1));
                        let t = p(cx(ix), y0) * (16 - fx) + p(cx(ix + 1), y0) * fx;
                        let b = p(cx(ix), y1) * (16 - fx) + p(cx(ix + 1), y1) * fx;
                        let want = scaled(t * (16 - fy) + b * fy, scale[c]);
                        assert_eq!(
                            out[(y * w + x) * 3 + c],
                            want,
                            "({x}, {y}) shift {dx}, {dy}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn boxes_that_overlap_are_drawn_as_one() {
        let m = merged(
            vec![
                [0.0, 0.0, 50.0, 50.0],
                [40.0, 40.0, 90.0, 90.0],
                [400.0, 300.0, 500.0, 400.0],
            ],
            MERGE_PX,
        );
        assert_eq!(m.len(), 2);
        assert!(m.contains(&[0.0, 0.0, 90.0, 90.0]));
    }
}
