//! Can the physical arm reach everything it must? The scene check's answer,
//! from the scene's *true* geometry and servo maps (ground truth: this says
//! what the hardware can do, not what robot control believes).

use serde::Serialize;
use shakmaty::{Color, Role};

use super::frames;
use crate::robot::kinematics::{ArmModel, IkResult, JointRange};
use crate::scene::{role_name, Scene};

/// Reach over every place a piece must be picked up or set down.
#[derive(Debug, Clone, Serialize)]
pub struct ReachReport {
    /// Squares reachable at grasp and carry height for every piece type.
    pub reachable_squares: usize,
    /// Graveyard slots and reserve queens reachable likewise.
    pub reachable_off_board: usize,
    pub off_board_places: usize,
    /// Smallest margin of any joint to its limit over all those poses, degrees.
    pub min_joint_margin_deg: f64,
    /// Every unreachable place, with the reason.
    pub problems: Vec<String>,
}

/// The arm as it truly is: true lengths, joint travel from the true maps.
pub fn true_arm_model(scene: &Scene) -> ArmModel {
    let a = &scene.arm;
    let range = |i: usize| {
        let s = &a.servos[i];
        let lo = s.true_map.angle_deg(s.min_units as f64);
        let hi = s.true_map.angle_deg(s.max_units as f64);
        JointRange {
            min_deg: lo.min(hi),
            max_deg: lo.max(hi),
            mid_deg: s.true_map.angle_deg(0.0),
        }
    };
    ArmModel::from_lengths(
        a.true_lengths_mm(),
        a.true_plane_height_mm(),
        [range(0), range(1), range(2), range(3)],
    )
}

/// A board-frame point (mm) in the robot frame of the scene's true base pose.
pub fn robot_from_board(scene: &Scene, p: [f64; 2]) -> [f64; 2] {
    let b = scene.arm.true_base_mm();
    let h = scene.arm.true_base_heading_deg().to_radians();
    let (dx, dy) = (p[0] - b[0], p[1] - b[1]);
    [dx * h.cos() + dy * h.sin(), -dx * h.sin() + dy * h.cos()]
}

/// Grasp-point height for holding a piece type standing on the board, mm.
pub fn grasp_height_mm(scene: &Scene, role: Role) -> f64 {
    scene.pieces.shape(role).height_mm - scene.arm.gripper.grip_below_top_mm
}

/// Grasp-point height for carrying a piece type over the others, mm.
pub fn carry_height_mm(scene: &Scene, role: Role) -> f64 {
    scene.pieces.tallest_mm() + scene.arm.carry_clearance_mm + grasp_height_mm(scene, role)
}

/// Checks every square, graveyard slot and reserve queen at grasp and carry
/// height for every piece type.
pub fn check(scene: &Scene) -> ReachReport {
    let arm = true_arm_model(scene);
    let mut margin = f64::MAX;
    let mut problems = Vec::new();
    let mut place_ok = |name: &str, p_board: [f64; 2], problems: &mut Vec<String>| -> bool {
        let p = robot_from_board(scene, p_board);
        let mut ok = true;
        for role in Role::ALL {
            for (label, z) in [
                ("grasp", grasp_height_mm(scene, role)),
                ("carry", carry_height_mm(scene, role)),
            ] {
                match arm.solve(p, z) {
                    IkResult::Reachable(s) => {
                        for (j, a) in s.joints_deg.iter().enumerate() {
                            let r = arm.joints[j];
                            margin = margin.min((a - r.min_deg).min(r.max_deg - a));
                        }
                    }
                    other => {
                        ok = false;
                        problems.push(format!(
                            "{name}: {} at {label} height {z:.0} mm: {other:?}",
                            role_name(role)
                        ));
                    }
                }
            }
        }
        ok
    };
    let mut squares = 0;
    for f in 0..8u8 {
        for r in 0..8u8 {
            let name = format!("{}{}", (b'a' + f) as char, r + 1);
            if place_ok(&name, frames::square_center_mm(scene, f, r), &mut problems) {
                squares += 1;
            }
        }
    }
    let mut off = 0;
    let mut total = 0;
    for color in [Color::White, Color::Black] {
        let side = if color == Color::White {
            "white"
        } else {
            "black"
        };
        for (i, s) in scene
            .graveyard
            .grid(color)
            .slots_mm()
            .into_iter()
            .enumerate()
        {
            total += 1;
            off += place_ok(&format!("graveyard.{side} slot {i}"), s, &mut problems) as usize;
        }
        total += 1;
        off += place_ok(
            &format!("graveyard.{side}_reserve_queen_mm"),
            scene.graveyard.reserve_queen_mm(color),
            &mut problems,
        ) as usize;
    }
    ReachReport {
        reachable_squares: squares,
        reachable_off_board: off,
        off_board_places: total,
        min_joint_margin_deg: if margin == f64::MAX { 0.0 } else { margin },
        problems,
    }
}
