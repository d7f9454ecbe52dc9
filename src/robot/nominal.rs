//! Robot control's *nominal* knowledge before calibration: the figures a
//! person reads off the scene's drawings (segment lengths, the board's
//! layout) and the Robix datasheet map (±1400 units ≈ ±80°, zero at the
//! horn's design bend). Calibration replaces these with measured ones.

use shakmaty::Square;

use super::kinematics::{ArmModel, JointRange};
use crate::scene::Scene;

/// Datasheet scale: ±1400 units ≈ ±80°.
pub const NOMINAL_DEG_PER_UNIT: f64 = 80.0 / 1400.0;

/// The design bends (joint angle at 0 units) of servos 1–4, degrees: what
/// the mechanical drawing says the horns were mounted at.
pub fn design_bends_deg(scene: &Scene) -> [f64; 4] {
    let b = |i: usize| scene.arm.servos[i].design_bend_deg;
    [b(0), b(1), b(2), b(3)]
}

/// The arm model from nominal figures.
pub fn arm_model(scene: &Scene) -> ArmModel {
    let a = &scene.arm;
    let bends = design_bends_deg(scene);
    let j = |i: usize| JointRange {
        min_deg: bends[i] - 80.0,
        max_deg: bends[i] + 80.0,
        mid_deg: bends[i],
    };
    with_drawing_lengths(a, [j(0), j(1), j(2), j(3)])
}

/// An arm model with the drawing's lengths and the given joint travel.
pub fn with_drawing_lengths(a: &crate::scene::Arm, joints: [JointRange; 4]) -> ArmModel {
    ArmModel::from_lengths(
        [a.l1_mm, a.l2_mm, a.l3_mm, a.l4_mm, a.gripper_length_mm],
        a.plane_height_mm,
        joints,
    )
}

/// Nominal units for joint angles (datasheet scale around the design bends).
pub fn units_for_joints(scene: &Scene, joints_deg: &[f64; 4]) -> [i32; 4] {
    let bends = design_bends_deg(scene);
    let mut u = [0; 4];
    for i in 0..4 {
        u[i] = ((joints_deg[i] - bends[i]) / NOMINAL_DEG_PER_UNIT).round() as i32;
    }
    u
}

/// Nominal joint angles for units (the inverse of [`units_for_joints`]).
pub fn joints_for_units(scene: &Scene, units: &[i32; 4]) -> [f64; 4] {
    let bends = design_bends_deg(scene);
    std::array::from_fn(|i| bends[i] + units[i] as f64 * NOMINAL_DEG_PER_UNIT)
}

/// A square's centre in the board frame from the board's drawing (nominal), mm.
pub fn square_center_board(scene: &Scene, sq: Square) -> [f64; 2] {
    scene.square_center_in_board(u8::from(sq.file()), u8::from(sq.rank()))
}
