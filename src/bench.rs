//! Benchmark figures (`marineblue bench --json`). Speed targets are met here,
//! never in timed tests; each figure's workload also checks its own result.

use std::time::Instant;

use serde::Serialize;
use shakmaty::{Board, Square};

use crate::scene::Scene;
use crate::sim::controller::Target;
use crate::sim::hand::HandJob;
use crate::sim::{frames, World};

/// Everything `bench` measures.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// Simulated seconds per wall second while 32 pieces stand, the arm sweeps
    /// and the hand plays a pick-and-place (one core).
    pub physics_realtime_factor: f64,
    /// Mean wall time of one physics step in that workload, microseconds.
    pub physics_us_per_step: f64,
    pub physics_sim_seconds: f64,
}

/// Runs every benchmark.
///
/// # Errors
/// A workload whose result is wrong (e.g. the hand failed to move its pawn).
pub fn run(scene: &Scene) -> Result<BenchReport, String> {
    let (factor, us, sim_s) = physics(scene)?;
    Ok(BenchReport {
        physics_realtime_factor: factor,
        physics_us_per_step: us,
        physics_sim_seconds: sim_s,
    })
}

/// The physics workload: scripted arm sweeps over the board while the hand
/// moves e2→e4 and back, repeated; returns (realtime factor, µs/step, sim s).
fn physics(scene: &Scene) -> Result<(f64, f64, f64), String> {
    let mut world = World::new(scene, &Board::default(), scene.seed);
    world.settle(1.0);
    let start_ticks = world.clock.ticks();
    let t0 = Instant::now();
    let sweeps: [[f64; 5]; 4] = [
        [600.0, -300.0, 200.0, 700.0, -1200.0],
        [-600.0, 300.0, -200.0, 700.0, 600.0],
        [200.0, -700.0, 500.0, 700.0, -1200.0],
        [0.0, 0.0, 0.0, 700.0, 0.0],
    ];
    let e2 = frames::square_center_mm(scene, 4, 1);
    let e4 = frames::square_center_mm(scene, 4, 3);
    for round in 0..3 {
        let (from, to) = if round % 2 == 0 {
            (Square::E2, e4)
        } else {
            (Square::E4, e2)
        };
        let piece = world
            .piece_on(from)
            .ok_or_else(|| format!("bench: no piece on {from} in round {round}"))?;
        world.hand.push(HandJob::Transfer {
            piece,
            to_mm: to,
            scatter: true,
        });
        for s in &sweeps {
            let targets: Vec<Target> = s
                .iter()
                .enumerate()
                .map(|(channel, u)| Target { channel, units: *u })
                .collect();
            world.arm.controller.start_move(&targets);
            while world.arm.is_moving() {
                world.step();
            }
        }
        world.run_hand(30.0);
    }
    let wall = t0.elapsed().as_secs_f64();
    let steps = world.clock.ticks() - start_ticks;
    let sim_s = steps as f64 * world.clock.step_s();
    world.settle(2.0);
    if world.piece_on(Square::E4).is_none() {
        return Err("bench: the pawn did not arrive on e4".into());
    }
    Ok((sim_s / wall, wall * 1e6 / steps as f64, sim_s))
}
