//! Unit meshes the camera draws, instanced: a cube of half-size 1 and an
//! upright cylinder of radius 1 and half-height 1 (top cap and side; the
//! bottom never faces an overhead camera).

use bytemuck::{Pod, Zeroable};

/// One vertex: position and normal.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
}

/// Segments around a cylinder: a piece 20 mm across, about 20 px in the
/// default frame, keeps its outline within 0.05 px of a circle.
pub const CYLINDER_SEGMENTS: usize = 32;

/// A cube from −1 to 1, as triangles with face normals.
pub fn cube() -> Vec<Vertex> {
    let mut v = Vec::with_capacity(36);
    let faces: [([f32; 3], [f32; 3], [f32; 3]); 6] = [
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]),
        ([-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]),
        ([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),
        ([0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        ([0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]),
    ];
    for (n, a, b) in faces {
        let corner = |s: f32, t: f32| Vertex {
            position: [0, 1, 2].map(|k| n[k] + s * a[k] + t * b[k]),
            normal: n,
        };
        let q = [
            corner(-1.0, -1.0),
            corner(1.0, -1.0),
            corner(1.0, 1.0),
            corner(-1.0, 1.0),
        ];
        v.extend([q[0], q[1], q[2], q[0], q[2], q[3]]);
    }
    v
}

/// An upright cylinder (axis z), radius 1, z from −1 to 1.
pub fn cylinder() -> Vec<Vertex> {
    let n = CYLINDER_SEGMENTS;
    let mut v = Vec::with_capacity(n * 9);
    let ring = |i: usize| {
        let a = i as f32 / n as f32 * std::f32::consts::TAU;
        (a.cos(), a.sin())
    };
    for i in 0..n {
        let (c0, s0) = ring(i);
        let (c1, s1) = ring(i + 1);
        let up = [0.0, 0.0, 1.0];
        v.extend([
            Vertex {
                position: [0.0, 0.0, 1.0],
                normal: up,
            },
            Vertex {
                position: [c0, s0, 1.0],
                normal: up,
            },
            Vertex {
                position: [c1, s1, 1.0],
                normal: up,
            },
        ]);
        let p = |c: f32, s: f32, z: f32| Vertex {
            position: [c, s, z],
            normal: [c, s, 0.0],
        };
        v.extend([
            p(c0, s0, -1.0),
            p(c1, s1, -1.0),
            p(c1, s1, 1.0),
            p(c0, s0, -1.0),
            p(c1, s1, 1.0),
            p(c0, s0, 1.0),
        ]);
    }
    v
}
