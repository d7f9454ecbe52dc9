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
    /// Wall time of one 640×480 watching frame while the person's hand
    /// moves a piece (what moved redrawn, the kept frame resampled to the
    /// frame's pose and light, sensor effects), ms (median of 50).
    pub render_watch_ms_per_frame: Option<f64>,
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
    /// Built-in engine search speed (fixed depth 7 on three positions), nodes per second.
    pub engine_nodes_per_s: f64,
    /// One inverse-kinematics solve of a square including the γ sweep, µs.
    pub ik_us_per_solve: f64,
    /// Robix native commands parsed and dispatched to the recording driver per second.
    pub robix_commands_per_s: f64,
    /// Pick-and-place moves by the calibrated arm through Robix in the twin.
    pub placement_moves: usize,
    /// Largest / mean distance of a placed piece's centre from its square's centre, mm.
    pub placement_max_mm: Option<f64>,
    pub placement_mean_mm: Option<f64>,
    /// Largest displacement of a piece the arm did not move, mm.
    pub placement_max_neighbour_disturbance_mm: Option<f64>,
    pub placement_knocked_over: usize,
    pub placement_failed_moves: usize,
    /// The robot's moves of every regression game, played twice (the robot
    /// White, then Black) against the hand with its placement scatter:
    /// captures, castling, en passant, promotions (stand-ins included).
    pub real_game_placement_moves: usize,
    /// Largest / mean / 95th-percentile distance of the robot's placed
    /// piece from its square's centre in those games, mm.
    pub real_game_placement_max_mm: Option<f64>,
    pub real_game_placement_mean_mm: Option<f64>,
    pub real_game_placement_p95_mm: Option<f64>,
    /// Largest displacement of a piece on the board the robot's move did
    /// not touch, mm.
    pub real_game_max_neighbour_disturbance_mm: Option<f64>,
    pub real_game_knocked_over: usize,
    /// Robot moves after which the board was not the game's (each ends
    /// that game's run).
    pub real_game_failed_moves: usize,
    /// Games cut short by the person's own slip (their hand knocked or
    /// dropped one of their pieces): not counted as the robot's.
    pub real_game_hand_slips: usize,
    /// The default `play` game (built-in engines, robot Black), wall seconds.
    pub game_wall_s: Option<f64>,
    /// Its simulated seconds per wall second.
    pub game_sim_to_wall: Option<f64>,
    pub game_plies: usize,
    /// Where its wall time went.
    pub game_wall_breakdown: Option<crate::game::WallBreakdown>,
    /// Processor time of that game in this process (on every core it
    /// has, the renderer's worker threads included), s.
    pub game_in_process_cpu_s: Option<f64>,
    /// Processor time of the same game played as a campaign plays it: its
    /// own `play` process kept on one core, the renderer on the game's
    /// thread (`campaign::run::run_game_process`); the median of 3 such
    /// games, s.
    pub game_cpu_s: Option<f64>,
    /// Whether that process played the in-process game's moves.
    pub campaign_game_same_moves: bool,
    /// Default 60-ply games one core plays in an hour: 3600 / `game_cpu_s`.
    pub campaign_games_per_core_hour: Option<f64>,
    /// Share of the game's wall time spent rendering camera frames.
    pub game_render_share: Option<f64>,
    /// The same game software-in-the-loop: `twin serve --protocol ssc32
    /// --speed 10` in one process, `play` over its pseudo-terminal, HTTP
    /// camera and person in another (wall seconds of the `play` process).
    pub sitl_game_wall_s: Option<f64>,
    pub sitl_plies: usize,
    /// The twin's speed factor in that game.
    pub sitl_speed: f64,
    /// Whether it played the in-process game's moves, ply for ply.
    pub sitl_same_moves: bool,
    /// The twin's own measurement of its worst placement, mm.
    pub sitl_max_placement_error_mm: Option<f64>,
}

/// Runs every benchmark.
///
/// # Errors
/// Every workload that failed or whose result is wrong (the hand failed to
/// move its pawn, no graphics adapter, a game that ended in a fault), each
/// named: a figure is never a silent null or 0.
pub fn run(scene: &Scene, scene_path: &std::path::Path) -> Result<BenchReport, String> {
    let mut failed: Vec<String> = Vec::new();
    let f = &mut failed;
    let physics = take(f, "physics", physics(scene));
    let render = take(f, "render", render(scene));
    let v = take(f, "vision", vision(scene));
    let ik_us = take(f, "ik", ik_speed(scene));
    let robix_rate = take(f, "robix", robix_speed());
    let engine_rate = take(f, "engine", engine_speed());
    let p = take(
        f,
        "placement",
        placement(scene, 200).and_then(Placement::checked),
    );
    let real = take(
        f,
        "real-game placement",
        placement_in_games(scene).and_then(Placement::checked),
    );
    let cpu0 = cpu_seconds();
    let g = take(f, "game", default_game(scene));
    let game_in_process_cpu_s = cpu_seconds() - cpu0;
    let moves: Vec<String> = g
        .as_ref()
        .map(|g| g.moves.iter().map(|m| m.uci.clone()).collect())
        .unwrap_or_default();
    let campaign_game = g
        .as_ref()
        .and_then(|_| take(f, "campaign game", campaign_games(scene_path, &moves)));
    let sitl = g
        .as_ref()
        .and_then(|_| take(f, "sitl", sitl_game(scene_path, &moves)));
    if !failed.is_empty() {
        return Err(format!(
            "{} benchmark workload(s) failed: {}",
            failed.len(),
            failed.join("; ")
        ));
    }
    let (
        Some((factor, us, sim_s)),
        Some((render_ms, watch_ms, adapter)),
        Some(v),
        Some(ik_us),
        Some(robix_rate),
        Some(engine_rate),
        Some(p),
        Some(real),
        Some(g),
        Some((game_cpu_s, campaign_game_same_moves)),
        Some(sitl),
    ) = (
        physics,
        render,
        v,
        ik_us,
        robix_rate,
        engine_rate,
        p,
        real,
        g,
        campaign_game,
        sitl,
    )
    else {
        return Err("a workload gave no figure".into());
    };
    Ok(BenchReport {
        physics_realtime_factor: factor,
        physics_us_per_step: us,
        physics_sim_seconds: sim_s,
        render_ms_per_frame: Some(render_ms),
        render_watch_ms_per_frame: Some(watch_ms),
        render_adapter: adapter,
        vision_ms_per_frame: Some(v.0),
        vision_square_accuracy: Some(v.1),
        vision_move_accuracy: Some(v.2),
        vision_frames: v.3,
        engine_nodes_per_s: engine_rate,
        ik_us_per_solve: ik_us,
        robix_commands_per_s: robix_rate,
        placement_moves: p.moves,
        placement_max_mm: Some(p.max_mm),
        placement_mean_mm: Some(p.mean_mm),
        placement_max_neighbour_disturbance_mm: Some(p.max_neighbour_mm),
        placement_knocked_over: p.knocked_over,
        placement_failed_moves: p.failed,
        real_game_placement_moves: real.moves,
        real_game_placement_max_mm: Some(real.max_mm),
        real_game_placement_mean_mm: Some(real.mean_mm),
        real_game_placement_p95_mm: Some(real.p95_mm),
        real_game_max_neighbour_disturbance_mm: Some(real.max_neighbour_mm),
        real_game_knocked_over: real.knocked_over,
        real_game_failed_moves: real.failed,
        real_game_hand_slips: real.hand_slips,
        game_wall_s: Some(g.wall_seconds),
        game_sim_to_wall: Some(g.sim_to_wall),
        game_plies: g.plies,
        game_wall_breakdown: Some(g.wall_breakdown),
        game_in_process_cpu_s: Some(game_in_process_cpu_s),
        game_cpu_s: Some(game_cpu_s),
        campaign_game_same_moves,
        campaign_games_per_core_hour: Some(3600.0 / game_cpu_s.max(1e-9)),
        game_render_share: Some(g.wall_breakdown.render_s / g.wall_seconds.max(1e-9)),
        sitl_game_wall_s: Some(sitl.wall_s),
        sitl_plies: sitl.plies,
        sitl_speed: SITL_SPEED,
        sitl_same_moves: sitl.same_moves,
        sitl_max_placement_error_mm: Some(sitl.max_placement_mm),
    })
}

/// A workload's figure, or its failure noted under its name.
fn take<T>(failed: &mut Vec<String>, name: &str, r: Result<T, String>) -> Option<T> {
    match r {
        Ok(v) => Some(v),
        Err(e) => {
            failed.push(format!("{name}: {e}"));
            None
        }
    }
}

/// The physics workload: the arm picks the e7 pawn and sets it on e5 and back
/// (ground-truth scripted poses) while the hand moves e2→e4 and back; returns
/// (realtime factor, µs/step, sim seconds).
pub fn physics(scene: &Scene) -> Result<(f64, f64, f64), String> {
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

/// Median wall times of a 640×480 full frame and of a watching frame
/// while the hand moves a piece; checks the frames show the board.
fn render(scene: &Scene) -> Result<(f64, f64, String), String> {
    let mut scene = scene.clone();
    scene.camera.resolution = [640, 480];
    scene.camera.incremental_watch = true;
    let mut world = World::new(&scene, &Board::default(), scene.seed);
    world.settle(1.0);
    let mut camera = crate::render::Camera::new(&scene, scene.seed).map_err(|e| e.to_string())?;
    let mut frame = image::RgbImage::new(640, 480);
    let black = |f: &image::RgbImage| f.get_pixel(320, 240).0.iter().all(|c| *c < 5);
    camera
        .capture_into(&world, &mut frame)
        .map_err(|e| e.to_string())?; // warm-up
    let median = |mut t: Vec<f64>| {
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    };
    let mut times = Vec::with_capacity(50);
    for _ in 0..50 {
        let t = Instant::now();
        camera
            .capture_into(&world, &mut frame)
            .map_err(|e| e.to_string())?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    if black(&frame) {
        return Err("the frame is black".into());
    }
    let full_ms = median(times);
    let piece = world
        .piece_on(Square::E2)
        .ok_or("bench: no pawn on e2 to move")?;
    world.hand.push(HandJob::Transfer {
        piece,
        to_mm: frames::square_center_mm(&scene, 4, 3),
        scatter: true,
    });
    camera
        .watch_into(&world, &mut frame)
        .map_err(|e| e.to_string())?; // the kept frame
    let mut times = Vec::with_capacity(50);
    for _ in 0..50 {
        world.run_for(0.1);
        let t = Instant::now();
        camera
            .watch_into(&world, &mut frame)
            .map_err(|e| e.to_string())?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    if black(&frame) {
        return Err("the watching frame is black".into());
    }
    Ok((full_ms, median(times), camera.adapter_name()))
}

/// The regression games, compiled in so the bench runs from any directory.
pub const REGRESSION_PGN: &str = include_str!("../tests/data/regression.pgn");

/// (ms per frame, square accuracy, move accuracy, frames).
pub fn vision(scene: &Scene) -> Result<(f64, f64, f64, usize), String> {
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

fn ik_speed(scene: &Scene) -> Result<f64, String> {
    let arm = crate::robot::nominal::arm_model(scene);
    let t = Instant::now();
    let mut n = 0u32;
    for _ in 0..20 {
        for f in 0..8u8 {
            for r in 0..8u8 {
                let c =
                    crate::sim::reach::robot_from_board(scene, scene.square_center_in_board(f, r));
                let r = std::hint::black_box(arm.solve(std::hint::black_box(c), 30.0));
                if !r.is_reachable() {
                    return Err(format!("square {f},{r:?} is not reachable"));
                }
                n += 1;
            }
        }
    }
    Ok(t.elapsed().as_secs_f64() * 1e6 / n as f64)
}

fn robix_speed() -> Result<f64, String> {
    use crate::robot::driver::RecordingDriver;
    use crate::robot::robix::{Dialect, Interpreter};
    let body =
        "move 1 to 120, 2 to 640, 3 to 300, 4 to 600\nmove 5 by -20\nmaxspd 1,2 40\naccdec all 8\n";
    let script = format!("macro m\n{body}end\nm 25000\n");
    let mut interp = Interpreter::new(Dialect::Lpt);
    let mut driver = RecordingDriver::default();
    driver.commands.reserve(100_000);
    let t = Instant::now();
    interp
        .run(&script, &mut driver)
        .map_err(|e| e.to_string())?;
    let s = t.elapsed().as_secs_f64();
    if driver.commands.len() != 100_000 {
        return Err(format!(
            "{} native commands, expected 100000",
            driver.commands.len()
        ));
    }
    Ok(driver.commands.len() as f64 / s)
}

/// Placement accuracy figures.
#[derive(Debug, Clone)]
pub struct Placement {
    pub moves: usize,
    pub max_mm: f64,
    pub mean_mm: f64,
    pub p95_mm: f64,
    pub max_neighbour_mm: f64,
    /// Pieces knocked over by the robot (the person's own slips not counted).
    pub knocked_over: usize,
    pub failed: usize,
    /// Games cut short by the person's own slip: their hand knocked or
    /// dropped a piece (the rest of that game is not measured).
    pub hand_slips: usize,
}

impl Placement {
    /// The figures, if the workload did what it should: every move placed,
    /// nothing knocked over.
    ///
    /// # Errors
    /// Failed moves or knocked-over pieces (the figures would flatter).
    pub fn checked(self) -> Result<Placement, String> {
        if self.failed > 0 || self.knocked_over > 0 {
            return Err(format!(
                "{} of {} moves failed, {} pieces knocked over",
                self.failed, self.moves, self.knocked_over
            ));
        }
        Ok(self)
    }
}

/// `n` pick-and-place moves by the calibrated arm (planner → command layer →
/// Robix → the twin's driver), four pieces touring all 64 squares.
///
/// # Errors
/// Calibration failed.
pub fn placement(scene: &Scene, n: usize) -> Result<Placement, String> {
    use shakmaty::{Move, Role};
    let cal = crate::rig::calibrate_robot(scene, scene.seed).map_err(|e| e.to_string())?;
    let mut arm = crate::rig::RobotArm::new(scene, cal);
    let mut board: Board = "8/8/8/3k4/8/2N1Q3/8/P7"
        .parse()
        .map_err(|e| format!("{e:?}"))?;
    let mut world = World::new(scene, &board, scene.seed);
    world.settle(1.0);
    let tour: Vec<Square> = (0..64)
        .map(|i| {
            // Boustrophedon over the board, so every square is visited.
            let r = i / 8;
            let f = if r % 2 == 0 { i % 8 } else { 7 - i % 8 };
            Square::from_coords(shakmaty::File::new(f as u32), shakmaty::Rank::new(r as u32))
        })
        .collect();
    let (mut errs, mut failed, mut max_nb) = (Vec::with_capacity(n), 0usize, 0.0f64);
    let mut next = 0usize;
    let mut k = 0usize;
    while errs.len() + failed < n {
        let sources: Vec<Square> = board.occupied().into_iter().collect();
        if sources.is_empty() {
            break;
        }
        let from = sources[k % sources.len()];
        k += 1;
        while board.piece_at(tour[next % 64]).is_some() {
            next += 1;
        }
        let to = tour[next % 64];
        next += 1;
        let role = board.piece_at(from).map_or(Role::Pawn, |p| p.role);
        let mv = Move::Normal {
            role,
            from,
            capture: None,
            to,
            promotion: None,
        };
        let Some(moved) = world.piece_on(from) else {
            failed += 1;
            continue;
        };
        let before: Vec<[f64; 3]> = (0..world.pieces.len())
            .map(|i| world.piece_pose_mm(i).0)
            .collect();
        let script = match arm.script_for(&board, &mv) {
            Ok(s) => s,
            Err(_) => {
                failed += 1;
                continue;
            }
        };
        if arm.run_on(&mut world, &script).is_err() {
            failed += 1;
            continue;
        }
        world.settle(1.0);
        for (i, b) in before.iter().enumerate() {
            if i != moved {
                let a = world.piece_pose_mm(i).0;
                let d = (a[0] - b[0]).hypot(a[1] - b[1]);
                if std::env::var_os("MARINEBLUE_DEBUG").is_some() && d > 1.0 {
                    eprintln!(
                        "move {from}->{to}: neighbour {:?} pushed {d:.2} mm",
                        world.pieces[i].piece
                    );
                }
                max_nb = max_nb.max(d);
            }
        }
        if world.location(moved) == crate::sim::Location::Square(to) {
            let e = world.offset_from_square_mm(moved, to);
            if std::env::var_os("MARINEBLUE_DEBUG").is_some() && e > 2.0 {
                eprintln!("move {from}->{to} ({role:?}): {e:.2} mm");
            }
            errs.push(e);
            let p = board.remove_piece_at(from);
            if let Some(p) = p {
                board.set_piece_at(to, p);
            }
        } else {
            if std::env::var_os("MARINEBLUE_DEBUG").is_some() {
                eprintln!(
                    "move {from}->{to} ({role:?}) failed: piece at {:?}, {:?}",
                    world.piece_pose_mm(moved),
                    world.location(moved)
                );
            }
            failed += 1;
            board = world.true_board();
        }
    }
    let (max, mean, p95) = spread(&mut errs);
    Ok(Placement {
        moves: errs.len() + failed,
        max_mm: max,
        mean_mm: mean,
        p95_mm: p95,
        max_neighbour_mm: max_nb,
        knocked_over: world.knocked_over(),
        failed,
        hand_slips: 0,
    })
}

/// Max, mean and 95th percentile (nearest rank) of some errors.
fn spread(errs: &mut [f64]) -> (f64, f64, f64) {
    errs.sort_by(f64::total_cmp);
    let n = errs.len();
    if n == 0 {
        return (0.0, 0.0, 0.0);
    }
    let p95 = errs[((n as f64 * 0.95).ceil() as usize).clamp(1, n) - 1];
    (errs[n - 1], errs.iter().sum::<f64>() / n as f64, p95)
}

/// The robot's moves of every regression game, the robot playing White and
/// then Black, the other side played by the hand (with its scatter): the
/// calibrated arm through planner, command layer and Robix, no camera
/// (placement is what is measured; vision has its own figures).
///
/// # Errors
/// Calibration failed or the regression games do not parse.
pub fn placement_in_games(scene: &Scene) -> Result<Placement, String> {
    use shakmaty::{Color, Move, Position};
    let cal = crate::rig::calibrate_robot(scene, scene.seed).map_err(|e| e.to_string())?;
    let games = crate::pgn::parse(REGRESSION_PGN).map_err(|e| e.to_string())?;
    let (mut errs, mut failed, mut max_nb, mut knocked) = (Vec::new(), 0usize, 0.0f64, 0usize);
    let mut hand_slips = 0;
    for (g, game) in games.iter().enumerate() {
        for robot in [Color::White, Color::Black] {
            // Knocked over when the person's own slip ended the game.
            let mut knocked_before_slip = None;
            let mut arm = crate::rig::RobotArm::new(scene, cal.clone());
            let mut pos = game.start.clone();
            let seed = scene.seed ^ ((g as u64) << 8 | robot as u64);
            let mut world = World::new(scene, pos.board(), seed);
            world.settle(1.0);
            for mv in &game.moves {
                let board = pos.board().clone();
                if pos.turn() != robot {
                    arm.note_other_move(&board, mv);
                    let knocked_before = world.knocked_over();
                    if !world.hand_play(mv) {
                        failed += 1;
                        break;
                    }
                    world.run_hand(120.0);
                    world.settle(1.0);
                    pos.play_unchecked(*mv);
                    if world.true_board() != *pos.board() {
                        // The hand's own slip: not the robot's figure; this run ends.
                        if std::env::var_os("MARINEBLUE_DEBUG").is_some() {
                            eprintln!(
                                "game {} robot {robot:?}: the hand slipped playing {mv}: board {} expected {}",
                                g + 1,
                                world.true_board(),
                                pos.board()
                            );
                        }
                        hand_slips += 1;
                        knocked_before_slip = Some(knocked_before);
                        break;
                    }
                    continue;
                }
                // The squares the move touches; every other piece on the
                // board is a bystander whose displacement is measured.
                let touched: Vec<Square> = match *mv {
                    Move::Castle { king, rook } => vec![king, rook],
                    Move::EnPassant { from, to } => {
                        vec![from, to, Square::from_coords(to.file(), from.rank())]
                    }
                    _ => vec![mv.from().unwrap_or(mv.to()), mv.to()],
                };
                let bystanders: Vec<(usize, [f64; 3])> = board
                    .occupied()
                    .into_iter()
                    .filter(|sq| !touched.contains(sq))
                    .filter_map(|sq| world.piece_on(sq))
                    .map(|i| (i, world.piece_pose_mm(i).0))
                    .collect();
                let ran = arm
                    .script_for(&board, mv)
                    .map_err(|e| e.to_string())
                    .and_then(|s| arm.run_on(&mut world, &s).map_err(|e| e.to_string()));
                world.settle(1.0);
                pos.play_unchecked(*mv);
                for (i, before) in &bystanders {
                    let a = world.piece_pose_mm(*i).0;
                    max_nb = max_nb.max((a[0] - before[0]).hypot(a[1] - before[1]));
                }
                let placed = match *mv {
                    Move::Castle { king, rook } => {
                        shakmaty::CastlingSide::from_king_side(rook > king).king_to(robot)
                    }
                    _ => mv.to(),
                };
                if ran.is_err() || world.true_board() != *pos.board() {
                    if std::env::var_os("MARINEBLUE_DEBUG").is_some() {
                        eprintln!(
                            "game {} robot {robot:?} {mv}: {:?}; board {} expected {}",
                            g + 1,
                            ran.err(),
                            world.true_board(),
                            pos.board()
                        );
                    }
                    failed += 1;
                    break;
                }
                if let Some(i) = world.piece_on(placed) {
                    errs.push(world.offset_from_square_mm(i, placed));
                }
            }
            knocked += knocked_before_slip.unwrap_or_else(|| world.knocked_over());
        }
    }
    let (max, mean, p95) = spread(&mut errs);
    Ok(Placement {
        moves: errs.len() + failed,
        max_mm: max,
        mean_mm: mean,
        p95_mm: p95,
        max_neighbour_mm: max_nb,
        knocked_over: knocked,
        failed,
        hand_slips,
    })
}

fn engine_speed() -> Result<f64, String> {
    use crate::engine::{builtin::Builtin, Engine, Limits};
    use shakmaty::{fen::Fen, CastlingMode, Chess};
    let fens = [
        "rnbqkbnr/pppppppp/8/8/8/8/PPPPPPPP/RNBQKBNR w KQkq - 0 1",
        "r1bqkbnr/pppp1ppp/2n5/4p3/4P3/5N2/PPPP1PPP/RNBQKB1R w KQkq - 2 3",
        "r3k2r/pppqbppp/2npbn2/4p3/4P3/2NPBN2/PPPQBPPP/R3K2R w KQkq - 0 1",
    ];
    let mut e = Builtin::new(Limits::default());
    let (mut nodes, mut secs) = (0u64, 0.0);
    for f in fens {
        let fen = f.parse::<Fen>().map_err(|e| format!("{f}: {e}"))?;
        let pos = fen
            .into_position::<Chess>(CastlingMode::Standard)
            .map_err(|e| format!("{f}: {e}"))?;
        let t = Instant::now();
        let r = e
            .best_move(
                &pos,
                &[],
                &Limits {
                    depth: Some(7),
                    ..Limits::default()
                },
            )
            .map_err(|e| format!("{f}: {e}"))?;
        nodes += r.info.nodes;
        secs += t.elapsed().as_secs_f64();
    }
    if secs <= 0.0 || nodes == 0 {
        return Err("no nodes searched".into());
    }
    Ok(nodes as f64 / secs)
}

/// The default game, with its records in a temporary folder; its figures
/// count only when it was played to its end with no unrecovered fault.
fn default_game(scene: &Scene) -> Result<crate::game::Report, String> {
    let out = std::env::temp_dir().join(format!("marineblue-bench-game-{}", std::process::id()));
    let cfg = crate::game::GameConfig::new(scene.clone(), out.clone());
    let r = crate::rig::play_twin(&cfg).map_err(|e| e.to_string());
    let _ = std::fs::remove_dir_all(out);
    let r = r?;
    if r.termination == "fault" || r.unrecovered_faults > 0 {
        return Err(format!(
            "the default game ended at ply {} with {} unrecovered fault(s): {}",
            r.plies,
            r.unrecovered_faults,
            r.faults
                .iter()
                .filter(|f| !f.recovered)
                .map(|f| f.message.as_str())
                .collect::<Vec<_>>()
                .join("; ")
        ));
    }
    Ok(r)
}

/// Games played one after another for the one-core figure: its median
/// stands against a machine whose speed varies from minute to minute.
const CAMPAIGN_GAMES: usize = 3;

/// [`campaign_game`] [`CAMPAIGN_GAMES`] times: (the median processor
/// seconds, whether every one played `in_process`).
fn campaign_games(
    scene_path: &std::path::Path,
    in_process: &[String],
) -> Result<(f64, bool), String> {
    let mut cpu = Vec::with_capacity(CAMPAIGN_GAMES);
    let mut same = true;
    for _ in 0..CAMPAIGN_GAMES {
        let (c, s) = campaign_game(scene_path, in_process)?;
        cpu.push(c);
        same &= s;
    }
    cpu.sort_by(f64::total_cmp);
    Ok((cpu[cpu.len() / 2], same))
}

/// The default game as a campaign plays it: `play` in its own process on
/// one core; (its processor seconds, whether it played `in_process`).
fn campaign_game(
    scene_path: &std::path::Path,
    in_process: &[String],
) -> Result<(f64, bool), String> {
    use crate::campaign::run::{allowed_cpus, run_game_process, GAME_TIMEOUT};
    let exe = std::env::current_exe().map_err(|e| format!("cannot find this program: {e}"))?;
    let dir = std::env::temp_dir().join(format!(
        "marineblue-bench-campaign-game-{}",
        std::process::id()
    ));
    let args: Vec<String> = [
        "play",
        "--scene",
        &scene_path.to_string_lossy(),
        "--out",
        &dir.to_string_lossy(),
        "--json",
    ]
    .map(str::to_string)
    .to_vec();
    let cpu = allowed_cpus().first().copied();
    let done = run_game_process(&exe, &args, GAME_TIMEOUT, cpu);
    let _ = std::fs::remove_dir_all(&dir);
    let done = done?;
    if done.code != Some(0) {
        return Err(format!(
            "marineblue {} exited {:?}: {}",
            args.join(" "),
            done.code,
            String::from_utf8_lossy(&done.stderr).trim()
        ));
    }
    let report: serde_json::Value = serde_json::from_slice(&done.stdout)
        .map_err(|e| format!("marineblue play --json printed no report: {e}"))?;
    let moves: Vec<String> = report["moves"]
        .as_array()
        .map(|m| {
            m.iter()
                .filter_map(|p| p["uci"].as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default();
    Ok((done.cpu_seconds, moves == in_process))
}

/// Processor time this process has used, user and system, every thread.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes one plain struct.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: a valid pointer to that struct.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return f64::NAN;
    }
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(u.ru_utime) + t(u.ru_stime)
}

/// The twin's speed factor in the SITL game.
const SITL_SPEED: f64 = 10.0;

struct Sitl {
    wall_s: f64,
    plies: usize,
    same_moves: bool,
    max_placement_mm: f64,
}

/// A child process killed when dropped.
struct Killed(std::process::Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The default game over `twin serve`: calibrations through the served
/// camera and the twin's robot procedure, then `play` as on hardware.
fn sitl_game(scene_path: &std::path::Path, in_process: &[String]) -> Result<Sitl, String> {
    use std::io::BufRead;
    use std::process::{Command, Stdio};
    let exe = std::env::current_exe().map_err(|e| format!("cannot find this program: {e}"))?;
    let dir = std::env::temp_dir().join(format!("marineblue-bench-sitl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let scene = scene_path.to_string_lossy().to_string();
    let mut child = Command::new(&exe)
        .args(["twin", "serve", "--protocol", "ssc32", "--scene", &scene])
        .args(["--speed", &SITL_SPEED.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot start twin serve: {e}"))?;
    let stdout = child.stdout.take();
    let served = Killed(child);
    let mut lines = std::io::BufReader::new(stdout.ok_or("twin serve has no stdout")?).lines();
    let mut field = |name: &str| -> Result<String, String> {
        let l = lines
            .next()
            .ok_or_else(|| format!("twin serve stopped before printing {name}"))?
            .map_err(|e| e.to_string())?;
        l.strip_prefix(&format!("{name}: "))
            .map(str::to_string)
            .ok_or_else(|| format!("twin serve printed {l:?}, not {name}: …"))
    };
    let (port, camera, person) = (field("port")?, field("camera")?, field("person")?);
    let run = |args: &[&str]| -> Result<std::process::Output, String> {
        let o = Command::new(&exe)
            .args(args)
            .stdin(Stdio::null())
            .output()
            .map_err(|e| e.to_string())?;
        if o.status.success() {
            Ok(o)
        } else {
            Err(format!(
                "marineblue {}: {}",
                args.join(" "),
                String::from_utf8_lossy(&o.stderr).trim()
            ))
        }
    };
    let p = |f: &str| dir.join(f).to_string_lossy().to_string();
    run(&[
        "calibrate",
        "vision",
        "--scene",
        &scene,
        "--camera",
        &camera,
        "--out",
        &p("vision.toml"),
    ])?;
    run(&[
        "calibrate",
        "robot",
        "--scene",
        &scene,
        "--out",
        &p("robot.toml"),
    ])?;
    let t0 = Instant::now();
    let o = run(&[
        "play",
        "--scene",
        &scene,
        "--camera",
        &camera,
        "--port",
        &format!("serial:{port}:ssc32"),
        "--opponent",
        &person,
        "--vision",
        &p("vision.toml"),
        "--robot",
        &p("robot.toml"),
        "--out",
        &p("game"),
        "--json",
    ])?;
    let wall_s = t0.elapsed().as_secs_f64();
    let report: serde_json::Value =
        serde_json::from_slice(&o.stdout).map_err(|e| format!("play's report: {e}"))?;
    let moves: Vec<String> = report["moves"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|m| m["uci"].as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default();
    if report["unrecovered_faults"] != 0 {
        return Err(format!(
            "the SITL game had unrecovered faults: {}",
            report["faults"]
        ));
    }
    // The twin books the robot's last move once its arm has rested.
    let status = crate::hw::http::Url::parse(&person.replace("/api/person", "/api/status"))?;
    let t1 = Instant::now();
    let s = loop {
        let body = status.request(
            None,
            "application/json",
            std::time::Duration::from_secs(5),
            1 << 20,
        )?;
        let s: serde_json::Value = serde_json::from_slice(&body).map_err(|e| e.to_string())?;
        if s["person_plies"].as_u64() >= Some(moves.len() as u64) || t1.elapsed().as_secs() > 10 {
            break s;
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    };
    drop(served);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(Sitl {
        wall_s,
        plies: moves.len(),
        same_moves: moves == in_process,
        max_placement_mm: s["max_placement_error_mm"].as_f64().unwrap_or(f64::NAN),
    })
}
