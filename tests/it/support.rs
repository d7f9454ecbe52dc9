//! Helpers shared by the integration tests.

use std::path::PathBuf;

use marineblue::scene::Scene;
use marineblue::sim::controller::Target;
use marineblue::sim::{reach, World};

pub fn repo_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

pub fn default_scene() -> Scene {
    Scene::load(&repo_path("scenes/marineblue.toml")).expect("default scene loads")
}

pub fn shipped_scenes() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(repo_path("scenes"))
        .expect("scenes/ exists")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

/// Drives the arm (ground truth: true geometry and maps — a sim test, not
/// robot control) so the grasp point goes to a board-frame point at height z,
/// with the gripper servo at `gripper_units`. Vertical moves go in small steps
/// so the grasp point stays over its target (the paper's compensation).
pub fn arm_to(world: &mut World, p_board: [f64; 2], z_mm: f64, gripper_units: f64) {
    let arm = reach::true_arm_model(&world.scene);
    let p = reach::robot_from_board(&world.scene, p_board);
    let sol = arm
        .solve(p, z_mm)
        .solution()
        .copied()
        .unwrap_or_else(|| panic!("{p_board:?} at {z_mm} mm is unreachable"));
    let mut targets: Vec<Target> = (0..4)
        .map(|i| Target {
            channel: i,
            units: world.scene.arm.servos[i]
                .true_map
                .units_for_angle(sol.joints_deg[i])
                .expect("invertible map"),
        })
        .collect();
    targets.push(Target {
        channel: 4,
        units: gripper_units,
    });
    world.arm.controller.start_move(&targets);
    while world.arm.is_moving() {
        world.step();
    }
}

/// Vertical move over a point from z0 to z1 in 4 mm steps.
pub fn arm_vertical(world: &mut World, p_board: [f64; 2], z0: f64, z1: f64, gripper_units: f64) {
    let n = ((z1 - z0).abs() / 4.0).ceil().max(1.0) as usize;
    for k in 1..=n {
        let z = z0 + (z1 - z0) * k as f64 / n as f64;
        arm_to(world, p_board, z, gripper_units);
    }
}

/// Gripper-servo units for an opening, from the true map (sim-side helper).
pub fn gripper_units_for_opening(scene: &Scene, opening_mm: f64) -> f64 {
    let g = &scene.arm.gripper;
    let angle = (opening_mm - g.opening_at_zero_deg_mm) / g.opening_mm_per_deg;
    scene.arm.servos[4]
        .true_map
        .units_for_angle(angle)
        .expect("invertible")
}
