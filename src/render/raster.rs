//! The camera's frames drawn on the processor, for adapters that are
//! software rasterizers themselves (Mesa's lavapipe and llvmpipe).
//!
//! The twin's scene is boxes and cylinders, Lambert-lit. A general
//! software rasterizer spends most of a frame on machinery this scene
//! does not need: a submission and a render pass over whole targets, four
//! samples cleared, tested and resolved where a flat face covers a pixel
//! whole, a read-back. Here the same draw — the same meshes and instances,
//! the same projection, back faces culled, depth tested (less, cleared to
//! the far plane), shaded as `scene.wgsl` shades it (once a pixel, at its
//! centre), sRGB-encoded, and multisampled at the standard four sample
//! positions and resolved in linear light — is done in the frame's own
//! memory. The pixels agree with the device's up to rounding: the
//! rasterizers snap edges and round the sRGB encoding each their own way,
//! so an edge sample may fall on the other side of its edge and a colour
//! may be a level apart (`render::a_frame_drawn_on_the_processor_is_the_frame_the_device_draws`).

use super::gpu::{Batch, DrawList, FrameUniform, Instance};
use super::mesh::{self, Vertex};

/// Draws frames, and regions of frames, on the processor.
pub struct Raster {
    painter: Painter,
    /// Depth of the rectangle being drawn, row by row (a plane a sample).
    depth: Vec<f32>,
    /// Colour of each sample of a multisampled rectangle (a plane a sample).
    samples: Vec<u8>,
    /// Each sRGB level's linear light.
    linear: [f32; 256],
}

/// What draws a batch into a target: the meshes, scratch for an
/// instance's corners, and the sRGB encoding.
struct Painter {
    meshes: Meshes,
    /// The corners of the instance being drawn, and where those within
    /// the depth range fall in the frame.
    scratch: Corners,
    /// The linear light at which each sRGB level begins (levels 1–255).
    levels: [f32; 255],
}

/// The unit meshes, indexed.
#[derive(Default)]
struct Meshes {
    cube: Mesh,
    cylinder: Mesh,
}

/// Scratch of one instance's corners.
#[derive(Default)]
struct Corners {
    clip: Vec<ClipVertex>,
    on_screen: Vec<Option<ScreenVertex>>,
}

/// Where a pixel's samples lie in it: its centre, or the standard pattern
/// of four (Vulkan's and WebGPU's).
const ONE_SAMPLE: [[f64; 2]; 1] = [[0.5, 0.5]];
const FOUR_SAMPLES: [[f64; 2]; 4] = [
    [0.375, 0.125],
    [0.875, 0.375],
    [0.125, 0.625],
    [0.625, 0.875],
];

/// What triangles are drawn into: a rectangle of the frame, and each
/// pixel's samples one after another: their depths (rows of the
/// rectangle's width) and colours (sRGB, 3 bytes a sample: rows `stride`
/// pixels apart, starting at pixel `origin` of the frame).
struct Target<'a> {
    rect: Rect,
    offsets: &'a [[f64; 2]],
    depth: &'a mut [f32],
    colour: &'a mut [u8],
    stride: usize,
    origin: [i64; 2],
}

/// A corner of a clipped triangle: clip coordinates and the normal.
#[derive(Debug, Clone, Copy)]
struct ClipVertex {
    clip: [f64; 4],
    normal: [f32; 3],
}

/// A corner in the frame: pixels (x right, y down), depth, 1 / w and the
/// normal.
#[derive(Debug, Clone, Copy)]
struct ScreenVertex {
    x: f64,
    y: f64,
    z: f64,
    inv_w: f64,
    normal: [f32; 3],
}

/// The rectangle being drawn: columns `x0..x1`, rows `y0..y1`.
#[derive(Debug, Clone, Copy)]
struct Rect {
    x0: i64,
    y0: i64,
    x1: i64,
    y1: i64,
}

impl Rect {
    /// A region of a `width` × `height` frame, clipped to it; `None` when
    /// nothing of it is left.
    fn of(r: &super::gpu::Region, width: u32, height: u32) -> Option<Rect> {
        let rect = Rect {
            x0: i64::from(r.x.min(width)),
            y0: i64::from(r.y.min(height)),
            x1: i64::from(r.x.saturating_add(r.width).min(width)),
            y1: i64::from(r.y.saturating_add(r.height).min(height)),
        };
        (rect.x0 < rect.x1 && rect.y0 < rect.y1).then_some(rect)
    }

    fn width(&self) -> usize {
        (self.x1 - self.x0) as usize
    }

    fn height(&self) -> usize {
        (self.y1 - self.y0) as usize
    }
}

/// What one instance shades with: its albedo in linear light and the light.
#[derive(Debug, Clone, Copy)]
struct Shading {
    albedo: [f32; 3],
    light: [f32; 4],
    tint: [f32; 4],
}

impl Default for Raster {
    fn default() -> Raster {
        Raster::new()
    }
}

impl Raster {
    pub fn new() -> Raster {
        let mut levels = [0.0f32; 255];
        for (k, l) in levels.iter_mut().enumerate() {
            *l = srgb_to_linear((k as f64 + 0.5) / 255.0) as f32;
        }
        Raster {
            painter: Painter {
                meshes: Meshes {
                    cube: Mesh::of(&mesh::cube()),
                    cylinder: Mesh::of(&mesh::cylinder()),
                },
                scratch: Corners::default(),
                levels,
            },
            depth: Vec::new(),
            samples: Vec::new(),
            linear: std::array::from_fn(|k| srgb_to_linear(k as f64 / 255.0) as f32),
        }
    }

    /// Redraws each batch's region of `rgb` (a `width` × `height` sRGB
    /// frame, 3 bytes a pixel) at one sample per pixel: cleared to the
    /// list's background, then its runs of the instance lists drawn,
    /// cylinders first, as the device draws them. Regions and runs outside
    /// the frame or the lists are clipped to them.
    pub fn redraw(
        &mut self,
        list: &DrawList<'_>,
        batches: &[Batch],
        width: u32,
        height: u32,
        rgb: &mut [u8],
    ) {
        let (w, h) = (width as usize, height as usize);
        if rgb.len() != w * h * 3 {
            return;
        }
        let background = self.background(list.uniform);
        for b in batches {
            let Some(rect) = Rect::of(&b.region, width, height) else {
                continue;
            };
            for y in rect.y0 as usize..rect.y1 as usize {
                let row = &mut rgb[(y * w + rect.x0 as usize) * 3..(y * w + rect.x1 as usize) * 3];
                fill(row, &background);
            }
            self.depth.clear();
            self.depth.resize(rect.width() * rect.height(), 1.0);
            let mut target = Target {
                rect,
                offsets: &ONE_SAMPLE,
                depth: &mut self.depth,
                colour: rgb,
                stride: w,
                origin: [0, 0],
            };
            self.painter.draw_batch(list, b, [w, h], &mut target);
        }
    }

    /// Draws a whole frame into `rgb` (a `width` × `height` sRGB frame, 3
    /// bytes a pixel) with `samples` samples a pixel (1 or 4; resolved in
    /// linear light): the background everywhere, and each batch's region
    /// drawn from its runs of the instance lists. Batches must cover
    /// every pixel anything but the background covers.
    pub fn draw_frame(
        &mut self,
        list: &DrawList<'_>,
        batches: &[Batch],
        width: u32,
        height: u32,
        samples: u32,
        rgb: &mut [u8],
    ) {
        let (w, h) = (width as usize, height as usize);
        if rgb.len() != w * h * 3 {
            return;
        }
        let background = self.background(list.uniform);
        fill(rgb, &background);
        if samples <= 1 {
            self.redraw(list, batches, width, height, rgb);
            return;
        }
        for b in batches {
            let Some(rect) = Rect::of(&b.region, width, height) else {
                continue;
            };
            let n = rect.width() * rect.height();
            let k = FOUR_SAMPLES.len();
            self.depth.clear();
            self.depth.resize(n * k, 1.0);
            self.samples.resize(n * k * 3, 0);
            fill(&mut self.samples, &background);
            let mut target = Target {
                rect,
                offsets: &FOUR_SAMPLES,
                depth: &mut self.depth,
                colour: &mut self.samples,
                stride: rect.width(),
                origin: [rect.x0, rect.y0],
            };
            self.painter.draw_batch(list, b, [w, h], &mut target);
            self.resolve(rect, w, rgb);
        }
    }

    /// Each pixel of `rect` in `rgb` from its samples: the mean of their
    /// linear light, encoded (a pixel whose samples agree is their colour).
    fn resolve(&self, rect: Rect, frame_width: usize, rgb: &mut [u8]) {
        let k = FOUR_SAMPLES.len();
        for y in 0..rect.height() {
            let out = (rect.y0 as usize + y) * frame_width + rect.x0 as usize;
            let row = &self.samples[y * rect.width() * k * 3..(y + 1) * rect.width() * k * 3];
            for (x, s) in row.chunks_exact(k * 3).enumerate() {
                let o = (out + x) * 3;
                // All samples alike: each equals the next.
                if s[..s.len() - 3] == s[3..] {
                    rgb[o..o + 3].copy_from_slice(&s[..3]);
                    continue;
                }
                for c in 0..3 {
                    let sum: f32 = s.chunks_exact(3).map(|p| self.linear[p[c] as usize]).sum();
                    rgb[o + c] = encode(&self.painter.levels, sum / k as f32);
                }
            }
        }
    }

    /// The clear colour, encoded.
    fn background(&self, u: &FrameUniform) -> [u8; 3] {
        [0, 1, 2].map(|k| encode(&self.painter.levels, u.background[k]))
    }

    /// [`encode`] with this rasterizer's levels.
    #[cfg(test)]
    fn encode(&self, linear: f32) -> u8 {
        encode(&self.painter.levels, linear)
    }
}

/// `out`, 3 bytes a pixel, all `colour`.
fn fill(out: &mut [u8], colour: &[u8; 3]) {
    let len = out.len() - out.len() % 3;
    if len == 0 {
        return;
    }
    out[..3].copy_from_slice(colour);
    // Doubling what is written: copies, not a byte at a time.
    let mut done = 3;
    while done < len {
        let n = done.min(len - done);
        out.copy_within(..n, done);
        done += n;
    }
}

impl Painter {
    /// Draws a batch's runs of the instance lists (cylinders first, as
    /// the device draws them) into `target` of a `size` frame.
    fn draw_batch(
        &mut self,
        list: &DrawList<'_>,
        b: &Batch,
        size: [usize; 2],
        target: &mut Target<'_>,
    ) {
        let (meshes, levels, scratch) = (&self.meshes, &self.levels, &mut self.scratch);
        for i in run(list.cylinders, &b.cylinders) {
            draw_instance(
                &meshes.cylinder,
                i,
                list.uniform,
                size,
                target,
                levels,
                scratch,
            );
        }
        for i in run(list.cubes, &b.cubes) {
            draw_instance(&meshes.cube, i, list.uniform, size, target, levels, scratch);
        }
    }
}

/// Draws one instance of `mesh` into `target` of a `size` frame.
fn draw_instance(
    mesh: &Mesh,
    i: &Instance,
    u: &FrameUniform,
    size: [usize; 2],
    target: &mut Target<'_>,
    levels: &[f32; 255],
    scratch: &mut Corners,
) {
    let model = i.model;
    // As the vertex shader: view_proj × model × position, in single
    // precision; normals by the model's rotation and inverse scale.
    let mvp = mul_cols(&u.view_proj, &model);
    let inv_scale2 = [0, 1, 2].map(|k| 1.0 / (i.scale[k] * i.scale[k]));
    let shading = Shading {
        albedo: [0, 1, 2].map(|k| srgb_to_linear(f64::from(i.color[k])) as f32),
        light: u.light,
        tint: u.tint,
    };
    let [w, h] = size;
    scratch.clip.clear();
    scratch.on_screen.clear();
    for v in &mesh.vertices {
        let p = v.position;
        let c = [0, 1, 2, 3]
            .map(|r| mvp[0][r] * p[0] + mvp[1][r] * p[1] + mvp[2][r] * p[2] + mvp[3][r]);
        let m = [0, 1, 2].map(|k| v.normal[k] * inv_scale2[k]);
        let n = [0, 1, 2].map(|r| model[0][r] * m[0] + model[1][r] * m[1] + model[2][r] * m[2]);
        let corner = ClipVertex {
            clip: c.map(f64::from),
            normal: normalize(n),
        };
        let within_depth = corner.clip[2] >= 0.0 && corner.clip[2] <= corner.clip[3];
        scratch
            .on_screen
            .push(within_depth.then(|| screen(&corner, w, h)));
        scratch.clip.push(corner);
    }
    let mut poly = [ClipVertex {
        clip: [0.0; 4],
        normal: [0.0; 3],
    }; MAX_CORNERS + 4];
    let mut corners = [ScreenVertex {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        inv_w: 0.0,
        normal: [0.0; 3],
    }; MAX_CORNERS + 4];
    for face in &mesh.faces {
        let on = &scratch.on_screen;
        let n = face.len();
        if face.iter().all(|&c| on[c as usize].is_some()) {
            for (k, &c) in face.iter().enumerate() {
                corners[k] = on[c as usize].unwrap_or(corners[k]);
            }
            fill_polygon(&corners[..n], &shading, target, levels);
            continue;
        }
        for (k, &c) in face.iter().enumerate() {
            poly[k] = scratch.clip[c as usize];
        }
        // Wholly outside one plane of the view volume: nothing to draw.
        let outside = |f: &dyn Fn(&[f64; 4]) -> bool| poly[..n].iter().all(|v| f(&v.clip));
        if outside(&|c| c[2] < 0.0) || outside(&|c| c[2] > c[3]) {
            continue;
        }
        let m = clip_depth(&mut poly, n);
        if m < 3 {
            continue;
        }
        for k in 0..m {
            corners[k] = screen(&poly[k], w, h);
        }
        fill_polygon(&corners[..m], &shading, target, levels);
    }
}

/// Fills one convex polygon's samples (those inside it) within the
/// target's rectangle, where each is nearer than what is there. A pixel is
/// shaded once, at its centre, for all its samples the polygon covers.
fn fill_polygon(
    corners: &[ScreenVertex],
    shading: &Shading,
    target: &mut Target<'_>,
    levels: &[f32; 255],
) {
    let n = corners.len();
    if !(3..=MAX_CORNERS + 4).contains(&n) {
        return;
    }
    // Front faces turn counter-clockwise as seen (WebGPU's default):
    // their signed area in pixel coordinates (y down) is negative.
    let signed = |a: &ScreenVertex, b: &ScreenVertex, c: &ScreenVertex| {
        (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
    };
    let total: f64 = (1..n - 1)
        .map(|k| signed(&corners[0], &corners[k], &corners[k + 1]))
        .sum();
    if total.is_nan() || total >= 0.0 {
        return;
    }
    // Reversed to a positive signed area: inside, every edge function is ≥ 0.
    let mut edges = [Edge {
        a: 0.0,
        b: 0.0,
        c: 0.0,
        inv_a: 0.0,
        owns_ties: false,
    }; MAX_CORNERS + 4];
    let mut count = 0;
    for k in 0..n {
        let (from, to) = (&corners[(k + 1) % n], &corners[k]);
        // An edge a rounding long (clipping can leave one) bounds nothing
        // its neighbours do not.
        if (to.x - from.x).abs() + (to.y - from.y).abs() > 1e-9 {
            edges[count] = Edge::new(from, to);
            count += 1;
        }
    }
    if count < 3 {
        return;
    }
    let edges = &edges[..count];
    // The planes through the corner of the largest triangle with the first.
    let (mut best, mut area) = (1, 0.0);
    for k in 1..n - 1 {
        let a = -signed(&corners[0], &corners[k], &corners[k + 1]);
        if a > area {
            (best, area) = (k, a);
        }
    }
    let v = [corners[0], corners[best + 1], corners[best]];
    let min = |f: fn(&ScreenVertex) -> f64| corners.iter().map(f).fold(f64::INFINITY, f64::min);
    let max = |f: fn(&ScreenVertex) -> f64| corners.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
    let (min_x, max_x, min_y, max_y) = (min(|s| s.x), max(|s| s.x), min(|s| s.y), max(|s| s.y));
    let rect = target.rect;
    if max_x < rect.x0 as f64
        || min_x > rect.x1 as f64
        || max_y < rect.y0 as f64
        || min_y > rect.y1 as f64
    {
        return;
    }
    // Depth, and 1/w and normal/w for the normal, are planes in the frame.
    let plane = |f: &dyn Fn(&ScreenVertex) -> f64| {
        let (d1, d2) = (f(&v[1]) - f(&v[0]), f(&v[2]) - f(&v[0]));
        let (ex1, ey1, ex2, ey2) = (
            v[1].x - v[0].x,
            v[1].y - v[0].y,
            v[2].x - v[0].x,
            v[2].y - v[0].y,
        );
        let dx = (d1 * ey2 - d2 * ey1) / area;
        let dy = (d2 * ex1 - d1 * ex2) / area;
        Plane {
            at0: f(&v[0]) - dx * v[0].x - dy * v[0].y,
            dx,
            dy,
        }
    };
    let depth = plane(&|s| s.z);
    let flat = corners.iter().all(|c| c.normal == corners[0].normal);
    let flat_colour = flat.then(|| shade(levels, v[0].normal, shading));
    let normal_planes = (!flat).then(|| {
        (
            plane(&|s| s.inv_w),
            [0, 1, 2].map(|k| plane(&|s| f64::from(s.normal[k]) * s.inv_w)),
        )
    });
    let rect_width = rect.width();
    let n = target.offsets.len();
    // Each sample's span on the row, and its depth at the span's start.
    let mut spans = [(0i64, -1i64, 0.0f64); 4];
    for y in rect.y0.max(floor(min_y - 1.0))..rect.y1.min(ceil(max_y) + 1) {
        let (mut lo, mut hi) = (i64::MAX, i64::MIN);
        for (k, &[ox, oy]) in target.offsets.iter().enumerate() {
            let ys = y as f64 + oy;
            // Pixels whose sample (x + ox, y + oy) can lie inside.
            let x_lo = ceil(min_x - ox).max(rect.x0);
            let x_hi = floor(max_x - ox).min(rect.x1 - 1);
            spans[k] = match (ys >= min_y && ys <= max_y)
                .then(|| span(edges, ys, x_lo, x_hi, ox))
                .flatten()
            {
                Some((a, b)) => {
                    lo = lo.min(a);
                    hi = hi.max(b);
                    (a, b, depth.at(a as f64 + ox, ys))
                }
                None => (0, -1, 0.0),
            };
        }
        if lo > hi {
            continue;
        }
        let depth_row = (y - rect.y0) as usize * rect_width;
        let colour_row = (y - target.origin[1]) as usize * target.stride;
        let yc = y as f64 + 0.5;
        // Where a flat face covers every sample of a pixel (most of it),
        // one run; the pixels at its ends sample by sample.
        let (mut general_to, mut general_from) = (hi, hi + 1);
        if let Some(colour) = flat_colour {
            let inner_a = spans[..n].iter().map(|s| s.0).max().unwrap_or(lo);
            let inner_b = spans[..n].iter().map(|s| s.1).min().unwrap_or(hi);
            if inner_a <= inner_b {
                let at = depth_row + (inner_a - rect.x0) as usize;
                let px = colour_row + (inner_a - target.origin[0]) as usize;
                let len = (inner_b - inner_a + 1) as usize;
                let depths = &mut target.depth[at * n..(at + len) * n];
                let colours = &mut target.colour[px * n * 3..(px + len) * n * 3];
                let z0 = |k: usize| {
                    let (a, _, z) = spans[k];
                    z + depth.dx * (inner_a - a) as f64
                };
                match n {
                    4 => flat_run::<4>(
                        depths,
                        colours,
                        [z0(0), z0(1), z0(2), z0(3)],
                        depth.dx,
                        colour,
                    ),
                    _ => flat_run::<1>(depths, colours, [z0(0)], depth.dx, colour),
                }
                (general_to, general_from) = (inner_a - 1, inner_b + 1);
            }
        }
        for x in (lo..=general_to).chain(general_from..=hi) {
            let at = depth_row + (x - rect.x0) as usize;
            let px = colour_row + (x - target.origin[0]) as usize;
            // Shaded once, at the pixel's centre, where a sample is covered.
            let mut colour = flat_colour;
            for (k, &(a, b, z0)) in spans[..n].iter().enumerate() {
                if x < a || x > b {
                    continue;
                }
                let z = (z0 + depth.dx * (x - a) as f64) as f32;
                let d = &mut target.depth[at * n + k];
                // Less, as the pipeline's depth test (NaN never passes).
                if !(z < *d && z >= 0.0) {
                    continue;
                }
                *d = z;
                let c = match (colour, &normal_planes) {
                    (Some(c), _) => c,
                    (None, Some((q, nq))) => {
                        let xc = x as f64 + 0.5;
                        let inv = 1.0 / q.at(xc, yc);
                        let c = shade(levels, nq.map(|p| (p.at(xc, yc) * inv) as f32), shading);
                        colour = Some(c);
                        c
                    }
                    (None, None) => continue,
                };
                let o = (px * n + k) * 3;
                target.colour[o..o + 3].copy_from_slice(&c);
            }
        }
    }
}

/// A run of pixels a flat face covers at each of their `N` samples:
/// depth tested (less) and written sample by sample, the depth stepping
/// by `dx` a pixel from `z`.
fn flat_run<const N: usize>(
    depths: &mut [f32],
    colours: &mut [u8],
    mut z: [f64; N],
    dx: f64,
    colour: [u8; 3],
) {
    for (d, c) in depths
        .chunks_exact_mut(N)
        .zip(colours.chunks_exact_mut(3 * N))
    {
        for k in 0..N {
            let zf = z[k] as f32;
            if zf < d[k] && zf >= 0.0 {
                d[k] = zf;
                c[3 * k..3 * k + 3].copy_from_slice(&colour);
            }
            z[k] += dx;
        }
    }
}

/// The fragment shader: Lambert lighting of the (interpolated) normal,
/// sRGB-encoded.
fn shade(levels: &[f32; 255], normal: [f32; 3], s: &Shading) -> [u8; 3] {
    let n = normalize(normal);
    let d = n[0] * -s.light[0] + n[1] * -s.light[1] + n[2] * -s.light[2];
    let diffuse = d.max(0.0) * s.light[3];
    [0, 1, 2].map(|k| encode(levels, s.albedo[k] * (s.tint[3] + diffuse) * s.tint[k]))
}

/// Linear light → sRGB level, rounded to the nearest (the target format's
/// encoding, clamped to 0–1), from the linear light at which each level
/// begins.
fn encode(levels: &[f32; 255], linear: f32) -> u8 {
    if linear.is_nan() {
        return 0;
    }
    levels.partition_point(|l| *l <= linear) as u8
}

/// An edge's function `e(x, y) = a·x + b·y + c`: ≥ 0 on the inside of a
/// triangle of positive signed area in pixel coordinates. A sample exactly
/// on an edge belongs to one of the two triangles that share it: the one
/// the edge's gradient points into when it points right, or down when
/// level.
#[derive(Debug, Clone, Copy)]
struct Edge {
    a: f64,
    b: f64,
    c: f64,
    /// 1 / a (where a is not 0).
    inv_a: f64,
    owns_ties: bool,
}

impl Edge {
    fn new(from: &ScreenVertex, to: &ScreenVertex) -> Edge {
        let (dx, dy) = (to.x - from.x, to.y - from.y);
        // e = dx·(y − from.y) − dy·(x − from.x)
        let (a, b) = (-dy, dx);
        Edge {
            a,
            b,
            c: dy * from.x - dx * from.y,
            inv_a: if a != 0.0 { 1.0 / a } else { 0.0 },
            owns_ties: a > 0.0 || (a == 0.0 && b > 0.0),
        }
    }

    fn inside(&self, x: f64, y: f64) -> bool {
        let e = self.a * x + self.b * y + self.c;
        e > 0.0 || (e == 0.0 && self.owns_ties)
    }
}

/// The columns `a..=b` of `lo..=hi` whose samples at `x + ox` lie inside
/// all the edges on the row `ys`; `None` when none do.
fn span(edges: &[Edge], ys: f64, lo: i64, hi: i64, ox: f64) -> Option<(i64, i64)> {
    let (mut from, mut to) = (f64::NEG_INFINITY, f64::INFINITY);
    for e in edges {
        let rest = e.b * ys + e.c;
        if e.a > 0.0 {
            from = from.max(-rest * e.inv_a);
        } else if e.a < 0.0 {
            to = to.min(-rest * e.inv_a);
        } else if rest < 0.0 || (rest == 0.0 && !e.owns_ties) {
            return None;
        }
    }
    if from.is_nan() || to.is_nan() || from > to + 1.0 {
        return None;
    }
    let inside = |x: i64| {
        let xs = x as f64 + ox;
        edges.iter().all(|e| e.inside(xs, ys))
    };
    // The bounds in closed form; where one lies within a rounding of a
    // sample, that sample and its neighbour are tested as the rule says.
    let (from, to) = (from - ox, to - ox);
    let mut a = ceil(from).max(lo);
    let mut b = floor(to).min(hi);
    if near_whole(from) {
        while a > lo && inside(a - 1) {
            a -= 1;
        }
        while a <= b && !inside(a) {
            a += 1;
        }
    }
    if near_whole(to) {
        while b < hi && inside(b + 1) {
            b += 1;
        }
        while b >= a && !inside(b) {
            b -= 1;
        }
    }
    (a <= b).then_some((a, b))
}

/// Whether `v` lies within a rounding (10⁻⁶ px) of a whole number.
fn near_whole(v: f64) -> bool {
    let f = (v - (v as i64) as f64).abs();
    !(1e-6..=1.0 - 1e-6).contains(&f)
}

/// ⌈v⌉, saturating (`f64::ceil` is a library call on baseline x86-64).
fn ceil(v: f64) -> i64 {
    let t = v as i64;
    if (t as f64) < v {
        t + 1
    } else {
        t
    }
}

/// ⌊v⌋, saturating.
fn floor(v: f64) -> i64 {
    let t = v as i64;
    if (t as f64) > v {
        t - 1
    } else {
        t
    }
}

/// A clip-space corner in a `w` × `h` frame.
fn screen(v: &ClipVertex, w: usize, h: usize) -> ScreenVertex {
    let inv_w = 1.0 / v.clip[3];
    ScreenVertex {
        x: (v.clip[0] * inv_w * 0.5 + 0.5) * w as f64,
        y: (0.5 - v.clip[1] * inv_w * 0.5) * h as f64,
        z: v.clip[2] * inv_w,
        inv_w,
        normal: v.normal,
    }
}

/// Most corners of a face (a cylinder's cap has 32).
const MAX_CORNERS: usize = 64;

/// A mesh as corners and the faces between them: each a convex polygon,
/// turned as its triangles are. Triangles of one flat face (one normal at
/// every corner) whose union is convex are one face: a cylinder's cap is
/// one polygon, not 32 slivers, and a box's side one quadrilateral.
#[derive(Default)]
struct Mesh {
    vertices: Vec<Vertex>,
    faces: Vec<Vec<u16>>,
}

impl Mesh {
    /// The mesh of a list of triangles: corners that are the same
    /// (position and normal) are one.
    fn of(soup: &[Vertex]) -> Mesh {
        let key = |v: &Vertex| (v.position.map(f32::to_bits), v.normal.map(f32::to_bits));
        let mut vertices: Vec<Vertex> = Vec::new();
        let mut index = |v: &Vertex| match vertices.iter().position(|u| key(u) == key(v)) {
            Some(i) => i as u16,
            None => {
                vertices.push(*v);
                (vertices.len() - 1) as u16
            }
        };
        let triangles: Vec<[u16; 3]> = soup
            .chunks_exact(3)
            .map(|t| [index(&t[0]), index(&t[1]), index(&t[2])])
            .collect();
        let normal = |i: u16| vertices[i as usize].normal.map(f32::to_bits);
        let mut faces: Vec<Vec<u16>> = Vec::new();
        let mut groups: Vec<([u32; 3], Vec<[u16; 3]>)> = Vec::new();
        for t in &triangles {
            let n = normal(t[0]);
            if normal(t[1]) != n || normal(t[2]) != n {
                faces.push(t.to_vec());
                continue;
            }
            match groups.iter_mut().find(|(m, _)| *m == n) {
                Some((_, g)) => g.push(*t),
                None => groups.push((n, vec![*t])),
            }
        }
        for (_, group) in groups {
            match convex_union(&vertices, &group) {
                Some(face) if face.len() <= MAX_CORNERS => faces.push(face),
                _ => faces.extend(group.iter().map(|t| t.to_vec())),
            }
        }
        Mesh { vertices, faces }
    }
}

/// The corners of the convex polygon that flat triangles (one plane) make
/// together, turned as they are; `None` when their union is not convex.
fn convex_union(vertices: &[Vertex], triangles: &[[u16; 3]]) -> Option<Vec<u16>> {
    let n = vertices[triangles[0][0] as usize].normal.map(f64::from);
    // Axes of the face's plane, u × v = n.
    let helper = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let v = cross(n, helper);
    let u = cross(v, n);
    let at = |i: u16| {
        let p = vertices[i as usize].position.map(f64::from);
        let dot = |a: [f64; 3]| a[0] * p[0] + a[1] * p[1] + a[2] * p[2];
        (dot(u), dot(v))
    };
    let twice_area = |a: (f64, f64), b: (f64, f64), c: (f64, f64)| {
        (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0)
    };
    let mut corners: Vec<u16> = triangles.iter().flatten().copied().collect();
    corners.sort_unstable();
    corners.dedup();
    // Corners a rounding apart are one (a ring's last and first).
    let mut kept: Vec<u16> = Vec::with_capacity(corners.len());
    for c in corners {
        let p = at(c);
        if !kept.iter().any(|&k| {
            let q = at(k);
            (p.0 - q.0).abs() + (p.1 - q.1).abs() < 1e-6
        }) {
            kept.push(c);
        }
    }
    let mut corners = kept;
    // Andrew's monotone chain: counter-clockwise in (u, v).
    corners.sort_by(|&a, &b| {
        let (pa, pb) = (at(a), at(b));
        pa.0.total_cmp(&pb.0).then(pa.1.total_cmp(&pb.1))
    });
    let mut hull: Vec<u16> = Vec::with_capacity(corners.len() + 1);
    for pass in 0..2 {
        let start = hull.len();
        let order: Vec<u16> = if pass == 0 {
            corners.clone()
        } else {
            corners.iter().rev().copied().collect()
        };
        for c in order {
            while hull.len() >= start + 2
                && twice_area(at(hull[hull.len() - 2]), at(hull[hull.len() - 1]), at(c)) <= 1e-12
            {
                hull.pop();
            }
            hull.push(c);
        }
        hull.pop();
    }
    if hull.len() < 3 {
        return None;
    }
    let hull_area: f64 = (1..hull.len() - 1)
        .map(|k| twice_area(at(hull[0]), at(hull[k]), at(hull[k + 1])))
        .sum();
    let mut turned = 0.0;
    let mut tri_area = 0.0;
    for t in triangles {
        let a = twice_area(at(t[0]), at(t[1]), at(t[2]));
        turned += a;
        tri_area += a.abs();
    }
    // (The unit meshes' corners are single precision: a ring's last corner
    // lies a rounding off its first.)
    if (hull_area - tri_area).abs() > 1e-6 * tri_area.max(1e-12) {
        return None;
    }
    // The triangles turn clockwise in (u, v): so does the face.
    if turned < 0.0 {
        hull.reverse();
    }
    Some(hull)
}

/// The run `r` of `all`; none where it does not lie in it.
fn run<'a>(all: &'a [Instance], r: &std::ops::Range<u32>) -> &'a [Instance] {
    all.get(r.start as usize..r.end as usize).unwrap_or(&[])
}

/// A quantity linear in the frame's pixels.
#[derive(Debug, Clone, Copy)]
struct Plane {
    at0: f64,
    dx: f64,
    dy: f64,
}

impl Plane {
    fn at(&self, x: f64, y: f64) -> f64 {
        self.at0 + self.dx * x + self.dy * y
    }
}

/// Clips the convex polygon `poly[..n]` to the view volume's near (z ≥ 0)
/// and far (z ≤ w) planes, in place; returns how many corners are left
/// (each plane adds at most one).
fn clip_depth(poly: &mut [ClipVertex; MAX_CORNERS + 4], mut n: usize) -> usize {
    let planes: [fn(&[f64; 4]) -> f64; 2] = [|c| c[2], |c| c[3] - c[2]];
    for dist in planes {
        if poly[..n].iter().all(|v| dist(&v.clip) >= 0.0) {
            continue;
        }
        let a = *poly;
        let mut m = 0;
        for k in 0..n {
            let (p, q) = (a[k], a[(k + 1) % n]);
            let (dp, dq) = (dist(&p.clip), dist(&q.clip));
            if dp >= 0.0 && m < poly.len() {
                poly[m] = p;
                m += 1;
            }
            if (dp >= 0.0) != (dq >= 0.0) && m < poly.len() {
                let s = dp / (dp - dq);
                let mix = |x: f64, y: f64| x + (y - x) * s;
                poly[m] = ClipVertex {
                    clip: [0, 1, 2, 3].map(|i| mix(p.clip[i], q.clip[i])),
                    normal: [0, 1, 2]
                        .map(|i| mix(f64::from(p.normal[i]), f64::from(q.normal[i])) as f32),
                };
                m += 1;
            }
        }
        n = m;
        if n < 3 {
            return 0;
        }
    }
    n
}

/// `a × b` of column-major 4 × 4 matrices.
fn mul_cols(a: &[[f32; 4]; 4], b: &[[f32; 4]; 4]) -> [[f32; 4]; 4] {
    let mut out = [[0.0f32; 4]; 4];
    for (c, col) in out.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[k][r] * b[c][k]).sum();
        }
    }
    out
}

fn normalize(v: [f32; 3]) -> [f32; 3] {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if l > 0.0 {
        v.map(|c| c / l)
    } else {
        v
    }
}

fn srgb_to_linear(c: f64) -> f64 {
    super::srgb_to_linear(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vertex(x: f64, y: f64) -> ScreenVertex {
        ScreenVertex {
            x,
            y,
            z: 0.5,
            inv_w: 1.0,
            normal: [0.0, 0.0, 1.0],
        }
    }

    /// How many times each pixel of a `w` × `h` frame lies inside the
    /// triangles (front faces: counter-clockwise as seen, y up).
    fn coverage(tris: &[[ScreenVertex; 3]], w: i64, h: i64) -> Vec<u32> {
        let mut count = vec![0u32; (w * h) as usize];
        for t in tris {
            let area =
                (t[1].x - t[0].x) * (t[2].y - t[0].y) - (t[1].y - t[0].y) * (t[2].x - t[0].x);
            assert!(area < 0.0, "a front face");
            let v = [t[0], t[2], t[1]];
            let edges = [
                Edge::new(&v[0], &v[1]),
                Edge::new(&v[1], &v[2]),
                Edge::new(&v[2], &v[0]),
            ];
            for y in 0..h {
                if let Some((a, b)) = span(&edges, y as f64 + 0.5, 0, w - 1, 0.5) {
                    for x in a..=b {
                        count[(y * w + x) as usize] += 1;
                    }
                }
            }
        }
        count
    }

    #[test]
    fn triangles_that_share_edges_cover_each_pixel_once() {
        // A fan of triangles around a point, their edges through pixel
        // centres and between them: every pixel of the square is drawn
        // exactly once.
        let c = vertex(8.5, 8.5);
        let ring = [
            vertex(0.0, 0.0),
            vertex(8.5, 0.0),
            vertex(16.0, 0.0),
            vertex(16.0, 8.5),
            vertex(16.0, 16.0),
            vertex(8.5, 16.0),
            vertex(0.0, 16.0),
            vertex(0.0, 8.5),
        ];
        // The ring goes right along the top: each triangle is turned the
        // other way, counter-clockwise as seen (front faces).
        let tris: Vec<[ScreenVertex; 3]> =
            (0..8).map(|k| [c, ring[(k + 1) % 8], ring[k]]).collect();
        let count = coverage(&tris, 16, 16);
        assert!(count.iter().all(|&n| n == 1), "{count:?}");
    }

    #[test]
    fn a_region_is_cleared_and_a_box_drawn_over_it_at_its_depth() {
        use super::super::gpu::{FrameUniform, Region};
        let mut raster = Raster::new();
        // The camera looks down the z axis: clip = orthographic, depth 0.5
        // at z = 0, nearer for larger z.
        let view_proj = [
            [1.0 / 8.0, 0.0, 0.0, 0.0],
            [0.0, 1.0 / 8.0, 0.0, 0.0],
            [0.0, 0.0, -0.01, 0.0],
            [0.0, 0.0, 0.5, 1.0],
        ];
        let uniform = FrameUniform {
            view_proj,
            light: [0.0, 0.0, -1.0, 0.5],
            tint: [1.0, 1.0, 1.0, 0.5],
            background: [0.0, 0.0, 0.0, 1.0],
        };
        let unit_box = |x: f32, z: f32, grey: f32| Instance {
            model: [
                [2.0, 0.0, 0.0, 0.0],
                [0.0, 2.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
                [x, 0.0, z, 1.0],
            ],
            color: [grey, grey, grey, 1.0],
            scale: [2.0, 2.0, 1.0, 0.0],
        };
        // A white box behind a grey one that overlaps it, drawn first.
        let cubes = [unit_box(-1.0, 0.0, 1.0), unit_box(1.0, 5.0, 102.0 / 255.0)];
        let list = DrawList {
            uniform: &uniform,
            cubes: &cubes,
            cylinders: &[],
            background: [0.0; 3],
        };
        let (w, h) = (16u32, 16u32);
        let mut rgb = vec![7u8; (w * h * 3) as usize];
        let batch = Batch {
            region: Region {
                x: 2,
                y: 2,
                width: 12,
                height: 12,
            },
            cubes: 0..2,
            cylinders: 0..0,
        };
        raster.redraw(&list, &[batch], w, h, &mut rgb);
        let px = |x: usize, y: usize| rgb[(y * w as usize + x) * 3];
        // Outside the region nothing changed.
        assert_eq!(px(0, 0), 7);
        assert_eq!(px(15, 15), 7);
        // Cleared to the background where no box is.
        assert_eq!(px(8, 2), 0);
        // Boxes span x from −3 to 1 (white) and −1 to 3 (grey): pixels
        // 5–8 and 7–10; rows 6–9.
        assert_eq!(px(6, 8), 255, "the white box, lit fully");
        assert_eq!(px(9, 8), 102, "the grey box");
        assert_eq!(
            px(7, 8),
            102,
            "the grey box is nearer: it covers the white one"
        );
        assert_eq!(px(7, 4), 0, "above the boxes");
        assert_eq!(px(11, 8), 0, "right of them");
    }

    #[test]
    fn triangles_behind_the_camera_are_clipped_at_the_near_plane() {
        let v = |x: f64, z: f64, w: f64| ClipVertex {
            clip: [x, 0.0, z, w],
            normal: [0.0, 0.0, 1.0],
        };
        let mut out = [v(0.0, 0.0, 0.0); MAX_CORNERS + 4];
        out[..3].copy_from_slice(&[v(0.0, -1.0, 0.5), v(1.0, 1.0, 2.0), v(-1.0, 1.0, 2.0)]);
        let n = clip_depth(&mut out, 3);
        assert_eq!(n, 4, "one corner cut off leaves a quadrilateral");
        assert!(out[..n]
            .iter()
            .all(|c| c.clip[2] >= -1e-12 && c.clip[2] <= c.clip[3]));
    }

    #[test]
    fn a_flat_face_of_many_triangles_is_one_polygon() {
        let cube = Mesh::of(&mesh::cube());
        assert_eq!(cube.faces.len(), 6);
        assert!(cube.faces.iter().all(|f| f.len() == 4));
        let cylinder = Mesh::of(&mesh::cylinder());
        let cap = mesh::CYLINDER_SEGMENTS;
        // The cap, and each side quadrilateral's two triangles (their
        // normals differ from corner to corner).
        assert_eq!(cylinder.faces.len(), 1 + 2 * cap);
        assert!(cylinder.faces.iter().any(|f| f.len() == cap), "the cap");
    }

    #[test]
    fn encoding_rounds_to_the_nearest_srgb_level() {
        let r = Raster::new();
        for k in 0..=255u32 {
            let linear = srgb_to_linear(k as f64 / 255.0) as f32;
            assert_eq!(u32::from(r.encode(linear)), k);
        }
        assert_eq!(r.encode(-1.0), 0);
        assert_eq!(r.encode(2.0), 255);
        assert_eq!(r.encode(f32::NAN), 0);
    }
}
