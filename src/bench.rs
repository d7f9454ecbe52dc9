//! Benchmark figures (`marineblue bench --json`). Speed targets are met here,
//! never in timed tests; each figure's workload also checks its own result.

use std::time::Instant;

use serde::Serialize;
use shakmaty::{Board, Role, Square};

use crate::scene::Scene;
use crate::sim::hand::HandJob;
use crate::sim::{frames, scripted, World};

/// Everything `bench` measures.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// Simulated seconds per wall second while 32 pieces stand, the arm plays a
    /// scripted pick-and-place and the hand moves a pawn (one core).
    pub physics_realtime_factor: f64,
    /// Mean wall time of one physics step in that workload, microseconds.
    pub physics_us_per_step: f64,
    pub physics_sim_seconds: f64,
    /// Wall time of one 640×480 frame of the start position, render and
    /// readback and sensor effects included, on `render_adapter`, ms (median of 50).
    pub render_ms_per_frame: Option<f64>,
    /// The adapter the camera used, or why there was none.
    pub render_adapter: String,
    /// Frame → occupancy grid (classification, corners, homography, 64
    /// squares) at 640×480 on one core, ms (median of 200).
    pub vision_ms_per_frame: Option<f64>,
    /// Share of squares read right over every position of every game of the
    /// regression PGN, rendered with the default scene's seeded randomisation
    /// and the hand's placement scatter.
    pub vision_square_accuracy: Option<f64>,
    /// Share of those games' moves recovered from consecutive frames.
    pub vision_move_accuracy: Option<f64>,
    /// Frames read for the accuracy figures.
    pub vision_frames: usize,
}

/// Runs every benchmark.
///
/// # Errors
/// A workload whose result is wrong (e.g. the hand failed to move its pawn).
pub fn run(scene: &Scene) -> Result<BenchReport, String> {
    let (factor, us, sim_s) = physics(scene)?;
    let (render_ms_per_frame, render_adapter) = match render(scene) {
        Ok((ms, adapter)) => (Some(ms), adapter),
        Err(e) => (None, format!("none: {e}")),
    };
    let v = vision(scene).ok();
    Ok(BenchReport {
        physics_realtime_factor: factor,
        physics_us_per_step: us,
        physics_sim_seconds: sim_s,
        render_ms_per_frame,
        render_adapter,
        vision_ms_per_frame: v.as_ref().map(|v| v.0),
        vision_square_accuracy: v.as_ref().map(|v| v.1),
        vision_move_accuracy: v.as_ref().map(|v| v.2),
        vision_frames: v.as_ref().map_or(0, |v| v.3),
    })
}

/// The physics workload: the arm picks the e7 pawn and sets it on e5 and back
/// (ground-truth scripted poses) while the hand moves e2→e4 and back; returns
/// (realtime factor, µs/step, sim seconds).
fn physics(scene: &Scene) -> Result<(f64, f64, f64), String> {
    let mut world = World::new(scene, &Board::default(), scene.seed);
    world.settle(1.0);
    let start_ticks = world.clock.ticks();
    let t0 = Instant::now();
    let sq = |f: u8, r: u8| frames::square_center_mm(scene, f, r);
    for round in 0..2 {
        let (hand_from, hand_to) = if round == 0 {
            (Square::E2, sq(4, 3))
        } else {
            (Square::E4, sq(4, 1))
        };
        let (arm_from, arm_to) = if round == 0 {
            (sq(4, 6), sq(4, 4))
        } else {
            (sq(4, 4), sq(4, 6))
        };
        let piece = world
            .piece_on(hand_from)
            .ok_or_else(|| format!("bench: no piece on {hand_from} in round {round}"))?;
        world.hand.push(HandJob::Transfer {
            piece,
            to_mm: hand_to,
            scatter: true,
        });
        scripted::pick_and_place(&mut world, Role::Pawn, arm_from, arm_to)
            .map_err(|e| e.to_string())?;
        world.run_hand(30.0);
    }
    let wall = t0.elapsed().as_secs_f64();
    let steps = world.clock.ticks() - start_ticks;
    let sim_s = steps as f64 * world.clock.step_s();
    world.settle(2.0);
    if world.true_board() != Board::default() {
        return Err(format!(
            "bench: pieces did not return home: {}",
            world.true_board()
        ));
    }
    Ok((sim_s / wall, wall * 1e6 / steps as f64, sim_s))
}

/// Median wall time of a 640×480 frame; checks the frame shows the board.
fn render(scene: &Scene) -> Result<(f64, String), String> {
    let mut scene = scene.clone();
    scene.camera.resolution = [640, 480];
    let mut world = World::new(&scene, &Board::default(), scene.seed);
    world.settle(1.0);
    let mut camera = crate::render::Camera::new(&scene, scene.seed).map_err(|e| e.to_string())?;
    let mut frame = image::RgbImage::new(640, 480);
    camera
        .capture_into(&world, &mut frame)
        .map_err(|e| e.to_string())?; // warm-up
    let mut times = Vec::with_capacity(50);
    for _ in 0..50 {
        let t = Instant::now();
        camera
            .capture_into(&world, &mut frame)
            .map_err(|e| e.to_string())?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    let centre = frame.get_pixel(320, 240).0;
    if centre.iter().all(|c| *c < 5) {
        return Err("the frame is black".into());
    }
    Ok((times[times.len() / 2], camera.adapter_name()))
}

/// The regression games, compiled in so the bench runs from any directory.
pub const REGRESSION_PGN: &str = include_str!("../tests/data/regression.pgn");

/// (ms per frame, square accuracy, move accuracy, frames).
fn vision(scene: &Scene) -> Result<(f64, f64, f64, usize), String> {
    use crate::vision::{board::Occupancy, position, Vision};
    use shakmaty::{Position, Role};
    let cal = crate::rig::calibrate_vision(scene, scene.seed).map_err(|e| e.to_string())?;
    let mut vision = Vision::new(cal);
    let mut camera = crate::render::Camera::new(scene, scene.seed).map_err(|e| e.to_string())?;
    let games = crate::pgn::parse(REGRESSION_PGN).map_err(|e| e.to_string())?;
    let (mut squares_ok, mut squares, mut moves_ok, mut moves, mut frames) =
        (0usize, 0usize, 0usize, 0usize, 0usize);
    let mut frame = image::RgbImage::new(scene.camera.resolution[0], scene.camera.resolution[1]);
    let mut timing_frame = None;
    for (g, game) in games.iter().enumerate() {
        let mut pos = game.start.clone();
        let mut previous = pos.clone();
        for k in 0..=game.moves.len() {
            let seed = scene.seed ^ ((g as u64) << 32 | k as u64);
            let mut world = World::new_scattered(scene, pos.board(), seed);
            world.settle(1.0);
            camera
                .capture_into(&world, &mut frame)
                .map_err(|e| e.to_string())?;
            frames += 1;
            let reading = vision
                .analyse(&frame)
                .map_err(|e| format!("game {} ply {k}: {e}", g + 1))?;
            let want = Occupancy::from_board(pos.board());
            for r in 0..8 {
                for f in 0..8 {
                    squares += 1;
                    squares_ok += (reading.occupancy.0[r][f] == want.0[r][f]) as usize;
                }
            }
            if k > 0 {
                let played = game.moves[k - 1];
                let declared = played.promotion().unwrap_or(Role::Queen);
                moves += 1;
                moves_ok += (position::infer(&previous, &reading.occupancy, declared)
                    == position::Inference::Move(played)) as usize;
            }
            if timing_frame.is_none() && k == 10 {
                timing_frame = Some(frame.clone());
            }
            if k < game.moves.len() {
                previous = pos.clone();
                pos.play_unchecked(game.moves[k]);
            }
        }
    }
    let tf = timing_frame.unwrap_or(frame);
    let mut times = Vec::with_capacity(200);
    for _ in 0..200 {
        let t = Instant::now();
        let r = vision.analyse(&tf).map_err(|e| e.to_string())?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(r);
    }
    times.sort_by(f64::total_cmp);
    Ok((
        times[100],
        squares_ok as f64 / squares as f64,
        moves_ok as f64 / moves.max(1) as f64,
        frames,
    ))
}
