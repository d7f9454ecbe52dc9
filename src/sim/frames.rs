//! Conversions at the sim boundary: the scene speaks millimetres in the board
//! frame (f64, nalgebra); rapier speaks metres in the world frame (f32, glam).
//! The world frame is the *nominal* board frame in metres, z up; the physical
//! board may be turned and shifted from it (`board.rotation_deg`, `shift_mm`).

use nalgebra::{Isometry2, Point2, Vector2};
use rapier3d::math::{Pose, Rotation, Vector};

use crate::scene::Scene;

/// Millimetres (f64) to metres (f32).
pub fn m(mm: f64) -> f32 {
    (mm * 1e-3) as f32
}

/// Metres (f32) to millimetres (f64).
pub fn mm(m: f32) -> f64 {
    m as f64 * 1e3
}

/// A world point in metres from board-frame millimetres.
pub fn world_point(x_mm: f64, y_mm: f64, z_mm: f64) -> Vector {
    Vector::new(m(x_mm), m(y_mm), m(z_mm))
}

/// A world vector in millimetres (f64) from a rapier vector.
pub fn mm3(v: Vector) -> [f64; 3] {
    [mm(v.x), mm(v.y), mm(v.z)]
}

/// A pose from a world point (metres) and a yaw about z.
pub fn pose_yaw(t: Vector, yaw: f32) -> Pose {
    Pose::from_parts(t, Rotation::from_rotation_z(yaw))
}

/// Where the physical board is: nominal board frame (mm) ← physical board frame (mm).
pub fn nominal_from_physical_board(scene: &Scene) -> Isometry2<f64> {
    let c = 4.0 * scene.board.square_mm;
    let centre = Vector2::new(c, c);
    let shift = Vector2::new(scene.board.shift_mm[0], scene.board.shift_mm[1]);
    let rot = Isometry2::rotation(scene.board.rotation_deg.to_radians());
    Isometry2::translation(centre.x + shift.x, centre.y + shift.y)
        * rot
        * Isometry2::translation(-centre.x, -centre.y)
}

/// Centre of a square (0-based file, rank) in the nominal board frame, mm, on the physical board.
pub fn square_center_mm(scene: &Scene, file: u8, rank: u8) -> [f64; 2] {
    let p = scene.square_center_in_board(file, rank);
    let q = nominal_from_physical_board(scene) * Point2::new(p[0], p[1]);
    [q.x, q.y]
}
