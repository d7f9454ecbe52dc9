//! The kept frame's regions redrawn on the processor, for adapters that
//! are software rasterizers themselves (Mesa's lavapipe and llvmpipe).
//!
//! A watching frame redraws a few small regions of the kept frame at one
//! sample per pixel. On a software adapter most of that time goes to the
//! device's general machinery (a submission, a render pass over the whole
//! target, a read-back), not to the few thousand pixels drawn. Here the
//! same draw — the same meshes and instances, the same projection, back
//! faces culled, depth tested (less, cleared to the far plane), shaded as
//! `scene.wgsl` shades it and sRGB-encoded — is done in the frame's own
//! memory. The pixels agree with the device's up to rounding: the
//! rasterizers snap edges and round the sRGB encoding each their own way,
//! so an edge pixel may fall on the other side of its edge and a colour
//! may be one level apart (`render::a_region_redrawn_on_the_processor_is_the_region_the_device_redraws`).

use super::gpu::{Batch, DrawList, Instance};
use super::mesh::{self, Vertex};

/// Draws regions of a kept frame on the processor.
pub struct Raster {
    cube: Mesh,
    cylinder: Mesh,
    /// The corners of the instance being drawn, and where those within
    /// the depth range fall in the frame.
    corners: Vec<ClipVertex>,
    on_screen: Vec<Option<ScreenVertex>>,
    /// Depth of the region being drawn, row by row.
    depth: Vec<f32>,
    /// The linear light at which each sRGB level begins (levels 1–255).
    levels: [f32; 255],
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
            cube: Mesh::of(&mesh::cube()),
            cylinder: Mesh::of(&mesh::cylinder()),
            corners: Vec::new(),
            on_screen: Vec::new(),
            depth: Vec::new(),
            levels,
        }
    }

    /// Redraws each batch's region of `rgb` (a `width` × `height` sRGB
    /// frame, 3 bytes a pixel): cleared to the list's background, then its
    /// runs of the instance lists drawn, cylinders first, as the device
    /// draws them. Regions and runs outside the frame or the lists are
    /// clipped to them.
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
        let u = list.uniform;
        let view_proj = u.view_proj;
        let background = [0, 1, 2].map(|k| self.encode(u.background[k]));
        for b in batches {
            let r = &b.region;
            let rect = Rect {
                x0: i64::from(r.x.min(width)),
                y0: i64::from(r.y.min(height)),
                x1: i64::from(r.x.saturating_add(r.width).min(width)),
                y1: i64::from(r.y.saturating_add(r.height).min(height)),
            };
            if rect.x0 >= rect.x1 || rect.y0 >= rect.y1 {
                continue;
            }
            let (rw, rh) = ((rect.x1 - rect.x0) as usize, (rect.y1 - rect.y0) as usize);
            for y in rect.y0 as usize..rect.y1 as usize {
                let row = &mut rgb[(y * w + rect.x0 as usize) * 3..(y * w + rect.x1 as usize) * 3];
                for px in row.chunks_exact_mut(3) {
                    px.copy_from_slice(&background);
                }
            }
            self.depth.clear();
            self.depth.resize(rw * rh, 1.0);
            let (cylinders, cubes) = (run(list.cylinders, &b.cylinders), run(list.cubes, &b.cubes));
            let (cylinder, cube) = (
                std::mem::take(&mut self.cylinder),
                std::mem::take(&mut self.cube),
            );
            for i in cylinders {
                self.draw_instance(&cylinder, i, u, &view_proj, rect, [w, h], rgb);
            }
            for i in cubes {
                self.draw_instance(&cube, i, u, &view_proj, rect, [w, h], rgb);
            }
            self.cylinder = cylinder;
            self.cube = cube;
        }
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

/// A mesh as corners and the triangles between them.
#[derive(Default)]
struct Mesh {
    vertices: Vec<Vertex>,
    triangles: Vec<[u16; 3]>,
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
        let triangles = soup
            .chunks_exact(3)
            .map(|t| [index(&t[0]), index(&t[1]), index(&t[2])])
            .collect();
        Mesh {
            vertices,
            triangles,
        }
    }
}

/// The run `r` of `all`; none where it does not lie in it.
fn run<'a>(all: &'a [Instance], r: &std::ops::Range<u32>) -> &'a [Instance] {
    all.get(r.start as usize..r.end as usize).unwrap_or(&[])
}

impl Raster {
    /// Draws one instance of `mesh` into `rect` of the frame.
    #[allow(clippy::too_many_arguments)]
    fn draw_instance(
        &mut self,
        mesh: &Mesh,
        i: &Instance,
        u: &super::gpu::FrameUniform,
        view_proj: &[[f32; 4]; 4],
        rect: Rect,
        size: [usize; 2],
        rgb: &mut [u8],
    ) {
        let model = i.model;
        // As the vertex shader: view_proj × model × position, in single
        // precision; normals by the model's rotation and inverse scale.
        let mvp = mul_cols(view_proj, &model);
        let inv_scale2 = [0, 1, 2].map(|k| 1.0 / (i.scale[k] * i.scale[k]));
        let shading = Shading {
            albedo: [0, 1, 2].map(|k| srgb_to_linear(f64::from(i.color[k])) as f32),
            light: u.light,
            tint: u.tint,
        };
        let [w, h] = size;
        self.corners.clear();
        self.on_screen.clear();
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
            self.on_screen
                .push(within_depth.then(|| screen(&corner, w, h)));
            self.corners.push(corner);
        }
        for tri in &mesh.triangles {
            let [a, b, c] = tri.map(usize::from);
            if let (Some(s0), Some(s1), Some(s2)) =
                (self.on_screen[a], self.on_screen[b], self.on_screen[c])
            {
                self.fill_triangle([s0, s1, s2], &shading, rect, w, rgb);
                continue;
            }
            let t = [self.corners[a], self.corners[b], self.corners[c]];
            // Wholly outside one plane of the view volume: nothing to draw.
            let outside = |f: &dyn Fn(&[f64; 4]) -> bool| t.iter().all(|v| f(&v.clip));
            if outside(&|c| c[2] < 0.0) || outside(&|c| c[2] > c[3]) {
                continue;
            }
            let mut poly = [t[0]; 9];
            let n = clip_depth(&t, &mut poly);
            if n < 3 {
                continue;
            }
            let s0 = screen(&poly[0], w, h);
            for k in 1..n - 1 {
                let (s1, s2) = (screen(&poly[k], w, h), screen(&poly[k + 1], w, h));
                self.fill_triangle([s0, s1, s2], &shading, rect, w, rgb);
            }
        }
    }

    /// Fills one triangle's pixels (their centres inside it) within
    /// `rect`, where each is nearer than what is there.
    fn fill_triangle(
        &mut self,
        v: [ScreenVertex; 3],
        shading: &Shading,
        rect: Rect,
        frame_width: usize,
        rgb: &mut [u8],
    ) {
        // Front faces turn counter-clockwise as seen (WebGPU's default):
        // their signed area in pixel coordinates (y down) is negative.
        let area = (v[1].x - v[0].x) * (v[2].y - v[0].y) - (v[1].y - v[0].y) * (v[2].x - v[0].x);
        if area.is_nan() || area >= 0.0 {
            return;
        }
        // Reordered to a positive signed area: inside, every edge function
        // is ≥ 0.
        let v = [v[0], v[2], v[1]];
        let area = -area;
        let min = |f: fn(&ScreenVertex) -> f64| v.iter().map(f).fold(f64::INFINITY, f64::min);
        let max = |f: fn(&ScreenVertex) -> f64| v.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
        // Pixels whose centre (x + ½, y + ½) can lie inside.
        let x_lo = ((min(|s| s.x) - 0.5).ceil() as i64).max(rect.x0);
        let x_hi = ((max(|s| s.x) - 0.5).floor() as i64).min(rect.x1 - 1);
        let y_lo = ((min(|s| s.y) - 0.5).ceil() as i64).max(rect.y0);
        let y_hi = ((max(|s| s.y) - 0.5).floor() as i64).min(rect.y1 - 1);
        if x_lo > x_hi || y_lo > y_hi {
            return;
        }
        let edges = [
            Edge::new(&v[0], &v[1]),
            Edge::new(&v[1], &v[2]),
            Edge::new(&v[2], &v[0]),
        ];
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
        let flat = v[0].normal == v[1].normal && v[0].normal == v[2].normal;
        let flat_colour = flat.then(|| shade(&self.levels, v[0].normal, shading));
        let (q, nq) = if flat {
            (None, None)
        } else {
            (
                Some(plane(&|s| s.inv_w)),
                Some([0, 1, 2].map(|k| plane(&|s| f64::from(s.normal[k]) * s.inv_w))),
            )
        };
        let rect_width = (rect.x1 - rect.x0) as usize;
        for y in y_lo..=y_hi {
            let yc = y as f64 + 0.5;
            let Some((a, b)) = span(&edges, yc, x_lo, x_hi) else {
                continue;
            };
            let depth_row = (y - rect.y0) as usize * rect_width;
            let (from, to) = ((a - rect.x0) as usize, (b - rect.x0) as usize);
            let levels = &self.levels;
            let depths = &mut self.depth[depth_row + from..=depth_row + to];
            let pixels = &mut rgb[(y as usize * frame_width + a as usize) * 3
                ..(y as usize * frame_width + b as usize + 1) * 3];
            match flat_colour {
                Some(colour) => {
                    // Depth steps along the row: a plane.
                    let mut z = depth.at(a as f64 + 0.5, yc);
                    for (d, px) in depths.iter_mut().zip(pixels.chunks_exact_mut(3)) {
                        let zf = z as f32;
                        // Less, as the pipeline's depth test (NaN never passes).
                        if zf < *d && zf >= 0.0 {
                            *d = zf;
                            px.copy_from_slice(&colour);
                        }
                        z += depth.dx;
                    }
                }
                None => {
                    let (Some(q), Some(nq)) = (&q, &nq) else {
                        continue;
                    };
                    for (k, (d, px)) in depths.iter_mut().zip(pixels.chunks_exact_mut(3)).enumerate() {
                        let xc = (a + k as i64) as f64 + 0.5;
                        let z = depth.at(xc, yc) as f32;
                        if !(z < *d && z >= 0.0) {
                            continue;
                        }
                        *d = z;
                        let inv = 1.0 / q.at(xc, yc);
                        let n = nq.map(|p| (p.at(xc, yc) * inv) as f32);
                        px.copy_from_slice(&shade(levels, n, shading));
                    }
                }
            }
        }
    }

    /// [`encode`] with this rasterizer's levels.
    fn encode(&self, linear: f32) -> u8 {
        encode(&self.levels, linear)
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
/// triangle of positive signed area in pixel coordinates. A pixel centre exactly on an edge
/// belongs to one of the two triangles that share it: the one the edge's
/// gradient points into when it points right, or down when level.
#[derive(Debug, Clone, Copy)]
struct Edge {
    a: f64,
    b: f64,
    c: f64,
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
            owns_ties: a > 0.0 || (a == 0.0 && b > 0.0),
        }
    }

    fn inside(&self, x: f64, y: f64) -> bool {
        let e = self.a * x + self.b * y + self.c;
        e > 0.0 || (e == 0.0 && self.owns_ties)
    }
}

/// The columns `a..=b` of `lo..=hi` whose centres lie inside all three
/// edges on the row through `yc`; `None` when none do.
fn span(edges: &[Edge; 3], yc: f64, lo: i64, hi: i64) -> Option<(i64, i64)> {
    let (mut from, mut to) = (f64::NEG_INFINITY, f64::INFINITY);
    for e in edges {
        let rest = e.b * yc + e.c;
        if e.a > 0.0 {
            from = from.max(-rest / e.a);
        } else if e.a < 0.0 {
            to = to.min(-rest / e.a);
        } else if rest < 0.0 || (rest == 0.0 && !e.owns_ties) {
            return None;
        }
    }
    if from.is_nan() || to.is_nan() || from > to + 1.0 {
        return None;
    }
    let inside = |x: i64| {
        let xc = x as f64 + 0.5;
        edges.iter().all(|e| e.inside(xc, yc))
    };
    // The bounds in closed form, then checked pixel by pixel at each end
    // (the division rounds).
    let mut a = ((from - 0.5).ceil().max(lo as f64)) as i64;
    let mut b = ((to - 0.5).floor().min(hi as f64)) as i64;
    while a > lo && inside(a - 1) {
        a -= 1;
    }
    while a <= b && !inside(a) {
        a += 1;
    }
    while b < hi && inside(b + 1) {
        b += 1;
    }
    while b >= a && !inside(b) {
        b -= 1;
    }
    (a <= b).then_some((a, b))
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

/// Clips a triangle to the view volume's near (z ≥ 0) and far (z ≤ w)
/// planes; writes the polygon's corners into `out` and returns how many.
fn clip_depth(t: &[ClipVertex; 3], out: &mut [ClipVertex; 9]) -> usize {
    let mut a = [t[0]; 9];
    a[..3].copy_from_slice(t);
    let mut n = 3;
    let planes: [fn(&[f64; 4]) -> f64; 2] = [|c| c[2], |c| c[3] - c[2]];
    for dist in planes {
        if a[..n].iter().all(|v| dist(&v.clip) >= 0.0) {
            continue;
        }
        let mut b = [t[0]; 9];
        let mut m = 0;
        for k in 0..n {
            let (p, q) = (a[k], a[(k + 1) % n]);
            let (dp, dq) = (dist(&p.clip), dist(&q.clip));
            if dp >= 0.0 && m < b.len() {
                b[m] = p;
                m += 1;
            }
            if (dp >= 0.0) != (dq >= 0.0) && m < b.len() {
                let s = dp / (dp - dq);
                let mix = |x: f64, y: f64| x + (y - x) * s;
                b[m] = ClipVertex {
                    clip: [0, 1, 2, 3].map(|i| mix(p.clip[i], q.clip[i])),
                    normal: [0, 1, 2]
                        .map(|i| mix(f64::from(p.normal[i]), f64::from(q.normal[i])) as f32),
                };
                m += 1;
            }
        }
        a = b;
        n = m;
        if n < 3 {
            return 0;
        }
    }
    out[..n].copy_from_slice(&a[..n]);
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
                if let Some((a, b)) = span(&edges, y as f64 + 0.5, 0, w - 1) {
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
        let t = [v(0.0, -1.0, 0.5), v(1.0, 1.0, 2.0), v(-1.0, 1.0, 2.0)];
        let mut out = [t[0]; 9];
        let n = clip_depth(&t, &mut out);
        assert_eq!(n, 4, "one corner cut off leaves a quadrilateral");
        assert!(out[..n]
            .iter()
            .all(|c| c.clip[2] >= -1e-12 && c.clip[2] <= c.clip[3]));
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
