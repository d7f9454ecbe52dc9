//! Ground-truth-driven arm motion, for tests and benchmarks of the *physics*.
//!
//! It poses the arm with the scene's true geometry and true servo maps — what
//! no controller can know — so it must never appear in the control path. Robot
//! control drives the arm through calibration and Robix script instead.

use shakmaty::Role;

use super::controller::Target;
use super::reach;
use super::World;

/// Why a scripted pose could not be reached.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("scripted arm: {point:?} mm at height {z_mm} mm is not reachable")]
pub struct Unreachable {
    pub point: [f64; 2],
    pub z_mm: f64,
}

/// Moves the grasp point to a board-frame point at height `z_mm` in one
/// coordinated move, the gripper servo to `gripper_units`; runs until still.
///
/// # Errors
/// The point is out of the true arm's reach.
pub fn move_to(
    world: &mut World,
    p_board: [f64; 2],
    z_mm: f64,
    gripper_units: f64,
) -> Result<(), Unreachable> {
    let arm = reach::true_arm_model(&world.scene);
    let p = reach::robot_from_board(&world.scene, p_board);
    let err = Unreachable {
        point: p_board,
        z_mm,
    };
    let sol = *arm.solve(p, z_mm).solution().ok_or(err.clone())?;
    let mut targets = [Target {
        channel: 0,
        units: 0.0,
    }; 5];
    for (i, t) in targets.iter_mut().enumerate().take(4) {
        *t = Target {
            channel: i,
            units: world.scene.arm.servos[i]
                .true_map
                .units_for_angle(sol.joints_deg[i])
                .ok_or(err.clone())?,
        };
    }
    targets[4] = Target {
        channel: 4,
        units: gripper_units,
    };
    world.arm.controller.start_move(&targets);
    while world.arm.is_moving() {
        world.step();
    }
    Ok(())
}

/// A vertical move over a point from `z0` to `z1`, in 4 mm steps so the grasp
/// point stays over its target while α (and with it l) changes.
///
/// # Errors
/// A height on the way is out of reach.
pub fn vertical(
    world: &mut World,
    p_board: [f64; 2],
    z0: f64,
    z1: f64,
    gripper_units: f64,
) -> Result<(), Unreachable> {
    let n = ((z1 - z0).abs() / 4.0).ceil().max(1.0) as usize;
    for k in 1..=n {
        let z = z0 + (z1 - z0) * k as f64 / n as f64;
        move_to(world, p_board, z, gripper_units)?;
    }
    Ok(())
}

/// Gripper-servo units that give an opening between the fingers, by the true map.
pub fn gripper_units_for_opening(world: &World, opening_mm: f64) -> f64 {
    let g = &world.scene.arm.gripper;
    let angle = (opening_mm - g.opening_at_zero_deg_mm) / g.opening_mm_per_deg;
    world.scene.arm.servos[4]
        .true_map
        .units_for_angle(angle)
        .unwrap_or(0.0)
}

/// Picks the piece of type `role` standing at `from` and sets it down at `to`
/// (board-frame points, mm), then lifts clear.
///
/// # Errors
/// A pose on the way is out of reach.
pub fn pick_and_place(
    world: &mut World,
    role: Role,
    from: [f64; 2],
    to: [f64; 2],
) -> Result<(), Unreachable> {
    let open = gripper_units_for_opening(world, 30.0);
    let shut = gripper_units_for_opening(world, world.scene.pieces.shape(role).diameter_mm - 4.0);
    let grasp = reach::grasp_height_mm(&world.scene, role);
    let carry = reach::carry_height_mm(&world.scene, role);
    move_to(world, from, carry, open)?;
    vertical(world, from, carry, grasp, open)?;
    move_to(world, from, grasp, shut)?;
    world.run_for(0.2);
    vertical(world, from, grasp, carry, shut)?;
    move_to(world, to, carry, shut)?;
    vertical(world, to, carry, grasp + 0.5, shut)?;
    move_to(world, to, grasp + 0.5, open)?;
    world.run_for(0.2);
    vertical(world, to, grasp + 0.5, carry, open)?;
    Ok(())
}
