//! The game: the paper's application layer. Capture and analyse a frame;
//! when the human has moved (seen by vision only), compute the reply, play it
//! with the arm, verify it with the camera; repeat until the game ends.
//!
//! The simulated human plays its moves with the twin's hand and declares its
//! promotion piece as a person would. The loop learns the human's move only
//! through vision; ground truth is used only to measure (placement error, the
//! true final board).

use std::path::PathBuf;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use serde::Serialize;
use shakmaty::{CastlingMode, Chess, Color, Move, Position, Role};

mod safety;
pub mod table;

use crate::engine::{Engine, EngineSpec, Limits};
use crate::render::Camera;
use crate::rig::{self, RobotArm};
use crate::scene::Scene;
use crate::sim::World;
use crate::vision::board::Occupancy;
use crate::vision::position::{self, Debounce, Inference};
use crate::vision::Vision;

/// Who the simulated human is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HumanSpec {
    Engine(EngineSpec),
    Random,
    /// The moves of a PGN game, played while they are legal in the game at
    /// hand (then the built-in engine at depth 2 takes over, noted as a fault).
    Pgn(Vec<Move>),
}

impl std::str::FromStr for HumanSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<HumanSpec, String> {
        if s == "random" {
            Ok(HumanSpec::Random)
        } else if let Some(e) = s.strip_prefix("engine:") {
            e.parse()
                .map(HumanSpec::Engine)
                .map_err(|e: crate::engine::EngineError| e.to_string())
        } else if let Some(spec) = s.strip_prefix("pgn:") {
            let (file, n) = match spec.rsplit_once('#') {
                Some((f, n)) => (
                    f,
                    n.parse::<usize>()
                        .map_err(|_| format!("human {s:?}: #{n} is not a game number"))?,
                ),
                None => (spec, 1),
            };
            let text = std::fs::read_to_string(file)
                .map_err(|e| format!("human {s:?}: cannot read {file}: {e}"))?;
            let games = crate::pgn::parse(&text).map_err(|e| format!("{file}: {e}"))?;
            let g = games
                .get(n.wrapping_sub(1))
                .ok_or_else(|| format!("{file}: no game {n} (it has {})", games.len()))?;
            Ok(HumanSpec::Pgn(g.moves.clone()))
        } else {
            Err(format!(
                "human {s:?}: expected engine:SPEC, random or pgn:FILE[#N]"
            ))
        }
    }
}

/// A game's settings.
#[derive(Debug, Clone)]
pub struct GameConfig {
    pub scene: Scene,
    pub scene_path: String,
    pub seed: u64,
    pub robot_color: Color,
    pub robot_engine: EngineSpec,
    pub human: HumanSpec,
    pub max_plies: usize,
    pub out: PathBuf,
    pub save_frames: bool,
    /// Replay: both sides' moves come from this game (start position and moves).
    pub replay: Option<(Chess, Vec<Move>, String)>,
    /// Resume: the game so far (start position and moves), e.g. from `DIR/game.pgn`.
    pub resume: Option<(Chess, Vec<Move>)>,
    /// Fault injection for testing recovery: after the robot's move at this
    /// ply, the piece it placed is pushed by (dx, dy) mm.
    pub bump: Option<(usize, [f64; 2])>,
    /// Fault injection: at this human ply the person first makes an illegal move.
    pub illegal_at: Option<usize>,
    /// Fault injection: at this human ply the hand lingers over the board (seconds).
    pub linger: Option<(usize, f64)>,
    /// Fault injection: during the robot's move at this ply a hand reaches over the board (seconds).
    pub intrude: Option<(usize, f64)>,
}

impl GameConfig {
    /// The defaults of `marineblue play` for a scene (robot Black, built-in
    /// engines, the human at depth 2, 200 plies), writing to `out`.
    pub fn new(scene: Scene, out: PathBuf) -> GameConfig {
        GameConfig {
            seed: scene.seed,
            scene,
            scene_path: crate::scene::DEFAULT_SCENE_PATH.into(),
            robot_color: Color::Black,
            robot_engine: EngineSpec::Builtin(Limits::default()),
            human: HumanSpec::Engine(EngineSpec::Builtin(Limits {
                depth: Some(2),
                ..Limits::default()
            })),
            max_plies: 200,
            out,
            save_frames: false,
            replay: None,
            resume: None,
            bump: None,
            illegal_at: None,
            linger: None,
            intrude: None,
        }
    }
}

/// One ply in the report.
#[derive(Debug, Clone, Serialize)]
pub struct PlyRecord {
    pub ply: usize,
    pub by: String,
    pub uci: String,
    pub san: String,
    pub detected_uci: Option<String>,
    pub placement_error_mm: Option<f64>,
    pub retries: u32,
    pub sim_seconds: f64,
    pub wall_ms: u64,
}

/// A fault, recovered or not.
#[derive(Debug, Clone, Serialize)]
pub struct Fault {
    pub ply: usize,
    pub kind: String,
    pub message: String,
    pub recovered: bool,
}

/// Where the wall time of a game went, seconds.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct WallBreakdown {
    /// Rendering camera frames (including readback and sensor effects).
    pub render_s: f64,
    /// Vision: classification, board, occupancy.
    pub vision_s: f64,
    /// Engine searches (both sides).
    pub engine_s: f64,
    /// Calibration of vision and robot in the twin at the start.
    pub calibration_s: f64,
    /// Everything else: physics stepping, Robix, planning, records.
    pub physics_and_control_s: f64,
}

/// `report.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub result: String,
    pub termination: String,
    pub plies: usize,
    pub final_fen: String,
    pub true_final_board: String,
    pub moves: Vec<PlyRecord>,
    pub robot_moves: usize,
    pub max_placement_error_mm: f64,
    pub mean_placement_error_mm: f64,
    pub pieces_knocked_over: usize,
    pub vision_mismatches: usize,
    pub unrecovered_faults: usize,
    pub sim_seconds: f64,
    pub wall_seconds: f64,
    pub faults: Vec<Fault>,
    /// Which pieces lie knocked over, and where (board frame, mm).
    pub knocked_over: Vec<String>,
    /// Simulated seconds per wall second over the whole game.
    pub sim_to_wall: f64,
    pub wall_breakdown: WallBreakdown,
    pub scene: String,
    pub seed: u64,
    pub robot_color: String,
}

/// Why a game could not even start.
#[derive(Debug, thiserror::Error)]
pub enum GameError {
    #[error(transparent)]
    Rig(#[from] rig::RigError),
    #[error(transparent)]
    RobotCalibration(#[from] crate::robot::calibration::RobotCalibrationError),
    #[error(transparent)]
    Engine(#[from] crate::engine::EngineError),
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

/// Size of one frame on the contact sheet, pixels.
const THUMB_W: u32 = 160;
const THUMB_H: u32 = 120;
/// Frames per row of the contact sheet.
const SHEET_COLUMNS: u32 = 8;

/// All plies' frames on one sheet, left to right, top to bottom.
pub fn contact_sheet(thumbs: &[image::RgbImage]) -> image::RgbImage {
    let n = thumbs.len().max(1) as u32;
    let rows = n.div_ceil(SHEET_COLUMNS);
    let mut sheet = image::RgbImage::from_pixel(
        SHEET_COLUMNS * (THUMB_W + 4) + 4,
        rows * (THUMB_H + 4) + 4,
        image::Rgb([30, 30, 30]),
    );
    for (i, t) in thumbs.iter().enumerate() {
        let (c, r) = (i as u32 % SHEET_COLUMNS, i as u32 / SHEET_COLUMNS);
        image::imageops::overlay(
            &mut sheet,
            t,
            (4 + c * (THUMB_W + 4)) as i64,
            (4 + r * (THUMB_H + 4)) as i64,
        );
    }
    sheet
}

/// Re-grasp attempts after a failed verification.
pub const MAX_RETRIES: u32 = 2;

/// The transfer that puts right a single misplaced piece: from the square
/// where vision sees a piece that should not be there to the square that
/// should hold it (same colour); `None` when the difference is anything else.
fn correction(
    after: &Chess,
    expected: &Occupancy,
    seen: &Occupancy,
) -> Option<crate::robot::planner::Transfer> {
    use crate::robot::planner::{Place, Transfer};
    use crate::vision::board::Cell;
    let mut extra = Vec::new();
    let mut missing = Vec::new();
    for r in 0..8 {
        for f in 0..8 {
            let (e, s) = (expected.0[r][f], seen.0[r][f]);
            if e != s {
                let sq = shakmaty::Square::from_coords(
                    shakmaty::File::new(f as u32),
                    shakmaty::Rank::new(r as u32),
                );
                if e == Cell::Empty {
                    extra.push((sq, s));
                } else {
                    missing.push((sq, e));
                }
            }
        }
    }
    match (extra.as_slice(), missing.as_slice()) {
        ([(from, c1)], [(to, c2)]) if c1 == c2 => {
            let role = after.board().piece_at(*to)?.role;
            Some(Transfer {
                from: Place::Square(*from),
                to: Place::Square(*to),
                role,
            })
        }
        _ => None,
    }
}

/// Frames between vision readings while waiting for the board to settle, seconds of sim time.
const READ_INTERVAL_S: f64 = 0.2;
/// Longest the loop waits for a stable, unoccluded reading, seconds of sim time.
const READ_TIMEOUT_S: f64 = 20.0;

pub(crate) struct Loop {
    timing: WallBreakdown,
    /// A small copy of the last verified frame of every ply.
    thumbnails: Vec<image::RgbImage>,
    table: Box<dyn table::Table>,
    vision: Vision,
    debounce: Debounce,
    frame: image::RgbImage,
    frames_saved: usize,
    save_frames: bool,
    out: PathBuf,
}

impl Loop {
    /// Takes frames until `debounce` accepts an unoccluded reading.
    fn stable_reading(&mut self) -> Result<Occupancy, String> {
        self.debounce.reset();
        let t0 = self.table.now_s();
        loop {
            let t = Instant::now();
            self.table.capture(&mut self.frame)?;
            self.timing.render_s += t.elapsed().as_secs_f64();
            if self.save_frames {
                let p = self
                    .out
                    .join(format!("frames/{:05}.png", self.frames_saved));
                let _ = self.frame.save(p);
                self.frames_saved += 1;
            }
            let t = Instant::now();
            let reading = match self.vision.analyse(&self.frame) {
                Ok(r) if !r.occluded => Some(r.occupancy),
                _ => None,
            };
            self.timing.vision_s += t.elapsed().as_secs_f64();
            if let Some(o) = self.debounce.feed(reading) {
                return Ok(o);
            }
            if self.table.now_s() - t0 > READ_TIMEOUT_S {
                return Err("no stable reading of the board".into());
            }
            self.table.wait(READ_INTERVAL_S);
        }
    }
}

/// Plays one game in the twin: calibrates vision and the robot there, builds
/// the twin's table and plays on it (see [`play_on`]).
///
/// # Errors
/// Set-up failures (no graphics adapter, engines that cannot start, an unwritable out dir).
pub fn play(cfg: &GameConfig) -> Result<Report, GameError> {
    let scene = &cfg.scene;
    let t_cal = Instant::now();
    let vision_cal = rig::calibrate_vision(scene, cfg.seed)?;
    let robot_cal = rig::calibrate_robot(scene, cfg.seed)?;
    let calibration_s = t_cal.elapsed().as_secs_f64();
    let twin = table::TwinTable::new(
        World::new(scene, &initial_board(cfg), cfg.seed),
        Camera::new(scene, cfg.seed).map_err(rig::RigError::from)?,
    );
    play_on(cfg, Box::new(twin), vision_cal, robot_cal, calibration_s)
}

/// Plays one game on any table (the twin, or a real camera, controller port
/// and person) with the given calibrations, and writes `game.pgn` (after
/// every ply), `report.json` and the contact sheet.
///
/// # Errors
/// Set-up failures (engines that cannot start, an unwritable out dir).
pub fn play_on(
    cfg: &GameConfig,
    table: Box<dyn table::Table>,
    vision_cal: crate::vision::calibration::VisionCalibration,
    robot_cal: crate::robot::calibration::RobotCalibration,
    calibration_s: f64,
) -> Result<Report, GameError> {
    let t_wall = Instant::now() - std::time::Duration::from_secs_f64(calibration_s);
    let io = |p: &std::path::Path| {
        let path = p.display().to_string();
        move |source| GameError::Io { path, source }
    };
    std::fs::create_dir_all(&cfg.out).map_err(io(&cfg.out))?;
    if cfg.save_frames {
        let f = cfg.out.join("frames");
        std::fs::create_dir_all(&f).map_err(io(&f))?;
    }
    let scene = &cfg.scene;
    let debounce = Debounce::new(vision_cal.debounce_frames);
    let [frame_w, frame_h] = vision_cal.resolution;
    let mut lp = Loop {
        timing: WallBreakdown::default(),
        thumbnails: Vec::new(),
        table,
        vision: Vision::new(vision_cal),
        debounce,
        frame: image::RgbImage::new(frame_w, frame_h),
        frames_saved: 0,
        save_frames: cfg.save_frames,
        out: cfg.out.clone(),
    };
    lp.table.settle();
    let mut arm = RobotArm::new(scene, robot_cal);
    let replaying = cfg.replay.is_some();
    let mut robot_engine: Option<Box<dyn Engine>> = if replaying {
        None
    } else {
        Some(cfg.robot_engine.open()?)
    };
    if let Some(e) = robot_engine.as_mut() {
        e.new_game()?;
    }
    let mut human_engine: Option<Box<dyn Engine>> = match (&cfg.human, replaying) {
        (_, true) => None,
        (HumanSpec::Engine(s), false) => Some(s.open()?),
        (HumanSpec::Random, false) => None,
        (HumanSpec::Pgn(_), false) => None,
    };
    let human_pgn: Option<&Vec<Move>> = match &cfg.human {
        HumanSpec::Pgn(m) => Some(m),
        _ => None,
    };
    let mut pgn_fallback: Option<Box<dyn Engine>> = None;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(cfg.seed ^ 0x0048_554d_414e);
    let start = cfg
        .replay
        .as_ref()
        .map_or_else(Chess::default, |(s, _, _)| s.clone());
    let script: Vec<Move> = cfg
        .replay
        .as_ref()
        .map_or_else(Vec::new, |(_, m, _)| m.clone());
    let mut pos = start.clone();
    let mut moves: Vec<Move> = Vec::new();
    if let Some((_, played)) = &cfg.resume {
        // The board already shows these moves: book them and go on from there.
        for m in played {
            arm.note_other_move(pos.board(), m);
            pos.play_unchecked(*m);
            moves.push(*m);
        }
    }
    let mut records = Vec::new();
    let mut faults: Vec<Fault> = Vec::new();
    let mut errors = Vec::new();
    let mut vision_mismatches = 0;
    let mut termination = String::from("max-plies");
    let robot_name = robot_engine
        .as_ref()
        .map_or_else(|| "robot (replaying)".to_string(), |e| e.name());
    let human_name = match (&human_engine, replaying) {
        (_, true) => "human (replaying)".to_string(),
        (Some(e), _) => e.name(),
        (None, _) => "random mover".into(),
    };
    let (white, black) = if cfg.robot_color == Color::White {
        (robot_name, human_name)
    } else {
        (human_name, robot_name)
    };
    let write_pgn = |moves: &[Move], result: &str| {
        let tags = vec![
            ("Event".to_string(), "MarineBlue twin game".to_string()),
            ("Site".to_string(), "marineblue twin".to_string()),
            ("Date".to_string(), "????.??.??".to_string()),
            ("White".to_string(), white.clone()),
            ("Black".to_string(), black.clone()),
            ("Result".to_string(), result.to_string()),
            ("Scene".to_string(), cfg.scene_path.clone()),
            ("Seed".to_string(), cfg.seed.to_string()),
        ];
        let text = crate::pgn::write(&tags, &start, moves, result);
        std::fs::write(cfg.out.join("game.pgn"), text)
    };
    write_pgn(&moves, "*").map_err(io(&cfg.out))?;
    let planned = if replaying {
        script.len()
    } else {
        cfg.max_plies.min(400)
    };
    let progress = indicatif::ProgressBar::new(planned as u64);
    progress.set_style(
        indicatif::ProgressStyle::with_template("{spinner} ply {pos}/{len} {wide_bar} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    progress.set_position(moves.len() as u64);
    while moves.len() < cfg.max_plies {
        if replaying && moves.len() >= script.len() {
            termination = ending(&pos).unwrap_or("end-of-pgn").into();
            break;
        }
        if pos.is_game_over() {
            termination = ending(&pos).unwrap_or("draw").into();
            break;
        }
        let ply = moves.len() + 1;
        let t_ply = Instant::now();
        let sim0 = lp.table.now_s();
        let robot_turn = pos.turn() == cfg.robot_color;
        let record = if robot_turn {
            let chosen = match robot_engine.as_mut() {
                Some(e) => e
                    .best_move(&start, &moves, &Limits::default())
                    .map(|r| r.mv),
                None => Ok(script[moves.len()]),
            };
            let reply = match chosen {
                Ok(m) => m,
                Err(first) => {
                    // An engine that crashed, hung or answered nonsense: restart
                    // it once, then fall back to the built-in engine.
                    let retry = cfg.robot_engine.open().and_then(|mut e| {
                        e.new_game()?;
                        let r = e.best_move(&start, &moves, &Limits::default())?;
                        Ok((e, r.mv))
                    });
                    let (engine, m, how) = match retry {
                        Ok((e, m)) => (e, m, "restarted it".to_string()),
                        Err(second) => {
                            let mut b: Box<dyn Engine> =
                                Box::new(crate::engine::builtin::Builtin::new(Limits::default()));
                            match b.best_move(&start, &moves, &Limits::default()) {
                                Ok(r) => (b, r.mv, format!("the restart failed too ({second}); fell back to the built-in engine")),
                                Err(e) => {
                                    faults.push(Fault { ply, kind: "engine".into(), message: format!("{first}; {second}; {e}"), recovered: false });
                                    termination = "fault".into();
                                    break;
                                }
                            }
                        }
                    };
                    faults.push(Fault {
                        ply,
                        kind: "engine".into(),
                        message: format!("{first}: {how}"),
                        recovered: true,
                    });
                    robot_engine = Some(engine);
                    m
                }
            };
            if let Some((intrude_ply, seconds)) = cfg.intrude {
                if intrude_ply == ply {
                    // Fault injection: a hand reaches over the human's side of the board.
                    lp.table.inject(
                        &pos,
                        table::Injection::Hover {
                            at_mm: [75.0, 45.0, 70.0],
                            seconds,
                        },
                    );
                }
            }
            let cal = arm.commands.calibration.clone();
            let (played, paused_s) = {
                let mut d = safety::GuardedDriver::new(&mut lp, &cal);
                let r = arm.play(pos.board(), &reply, &mut d);
                (r, d.paused_s)
            };
            if paused_s > 0.0 {
                faults.push(Fault {
                    ply,
                    kind: "safety".into(),
                    message: format!(
                        "something was over the board: the arm waited {paused_s:.1} s"
                    ),
                    recovered: true,
                });
            }
            if let Err(e) = played {
                faults.push(Fault {
                    ply,
                    kind: "robot".into(),
                    message: e.to_string(),
                    recovered: false,
                });
                termination = "fault".into();
                break;
            }
            lp.table.settle();
            let after = {
                let mut p = pos.clone();
                p.play_unchecked(reply);
                p
            };
            let expected = Occupancy::from_board(after.board());
            if let Some((bump_ply, d)) = cfg.bump {
                // Fault injection: something knocks the piece just placed.
                if bump_ply == ply {
                    if let Some(square) = placed_square(&reply, pos.turn()) {
                        lp.table.inject(&pos, table::Injection::Bump { square, d });
                        lp.table.settle();
                    }
                }
            }
            let mut retries = 0;
            loop {
                match lp.stable_reading() {
                    Ok(o) if o == expected => {
                        if retries > 0 {
                            if let Some(f) = faults.last_mut() {
                                f.recovered = true;
                            }
                        }
                        break;
                    }
                    Ok(o) if retries < MAX_RETRIES => {
                        // Re-grasp and re-place: the piece vision sees where none
                        // should be goes to the square that should hold it.
                        retries += 1;
                        let fix = correction(&after, &expected, &o);
                        if retries == 1 {
                            faults.push(Fault { ply, kind: "verify".into(), message: format!("the camera sees {} after the robot's move, expected {}; correcting", o.field(), expected.field()), recovered: false });
                        }
                        let Some(t) = fix else { break };
                        let script = arm.script_for_transfers(&[t]).map_err(|e| e.to_string());
                        let ran = script.and_then(|sc| {
                            let mut d = lp.table.driver();
                            arm.interpreter
                                .run(&sc, d.as_mut())
                                .map_err(|e| e.to_string())
                        });
                        if ran.is_err() {
                            break;
                        }
                        lp.table.settle();
                    }
                    Ok(o) => {
                        vision_mismatches += 1;
                        if let Some(f) = faults.last_mut() {
                            f.message = format!(
                                "after {retries} corrections the camera still sees {}, expected {}",
                                o.field(),
                                expected.field()
                            );
                        }
                        break;
                    }
                    Err(e) => {
                        faults.push(Fault {
                            ply,
                            kind: "vision".into(),
                            message: e,
                            recovered: false,
                        });
                        break;
                    }
                }
            }
            let target = reply.to();
            let placement = placed_square(&reply, pos.turn())
                .and_then(|sq| lp.table.placement_error_mm(sq))
                .or_else(|| lp.table.placement_error_mm(target));
            if let Some(e) = placement {
                errors.push(e);
            }
            let san = shakmaty::san::San::from_move(&pos, reply).to_string();
            pos = after;
            moves.push(reply);
            PlyRecord {
                ply,
                by: "robot".into(),
                uci: reply.to_uci(CastlingMode::Standard).to_string(),
                san,
                detected_uci: None,
                placement_error_mm: placement,
                retries,
                sim_seconds: lp.table.now_s() - sim0,
                wall_ms: t_ply.elapsed().as_millis() as u64,
            }
        } else {
            let t_engine = Instant::now();
            let human_choice = human_engine
                .as_mut()
                .map(|e| e.best_move(&start, &moves, &Limits::default()));
            lp.timing.engine_s += t_engine.elapsed().as_secs_f64();
            let mv = match human_choice {
                _ if replaying => script[moves.len()],
                Some(choice) => match choice {
                    Ok(r) => r.mv,
                    Err(err) => {
                        faults.push(Fault {
                            ply,
                            kind: "human".into(),
                            message: err.to_string(),
                            recovered: false,
                        });
                        termination = "fault".into();
                        break;
                    }
                },
                None => match human_pgn {
                    Some(pgn) => match pgn.get(moves.len()).filter(|m| pos.is_legal(**m)) {
                        Some(m) => *m,
                        None => {
                            if pgn_fallback.is_none() {
                                faults.push(Fault { ply, kind: "human".into(), message: "the PGN's move does not fit this game (or it ended): the built-in engine plays the human from here".into(), recovered: true });
                                pgn_fallback =
                                    Some(Box::new(crate::engine::builtin::Builtin::new(Limits {
                                        depth: Some(2),
                                        ..Limits::default()
                                    })));
                            }
                            match pgn_fallback
                                .as_mut()
                                .map(|e| e.best_move(&start, &moves, &Limits::default()))
                            {
                                Some(Ok(r)) => r.mv,
                                _ => {
                                    termination = "fault".into();
                                    break;
                                }
                            }
                        }
                    },
                    None => {
                        let legal = pos.legal_moves();
                        legal[rng.random_range(0..legal.len())]
                    }
                },
            };
            if cfg.illegal_at == Some(ply) {
                // Fault injection: the person first makes a move no rule allows.
                match lp.table.inject(&pos, table::Injection::Illegal) {
                    true => {
                        lp.table.settle();
                        let verdict = lp
                            .stable_reading()
                            .map(|o| position::infer(&pos, &o, Role::Queen));
                        let redo = matches!(verdict, Ok(Inference::Illegal { .. }));
                        faults.push(Fault {
                            ply,
                            kind: "redo-your-move".into(),
                            message: format!("an illegal change was seen ({verdict:?}): redo your move; the game state is unchanged"),
                            recovered: redo,
                        });
                        // The person puts the piece back, then plays a proper move.
                        lp.table.inject(&pos, table::Injection::UndoIllegal);
                        lp.table.settle();
                    }
                    false => faults.push(Fault {
                        ply,
                        kind: "inject".into(),
                        message: "no illegal move to make here".into(),
                        recovered: true,
                    }),
                }
            }
            // The opponent says "done" when the last piece is let go; from
            // here on only vision decides.
            if let Err(message) = lp.table.opponent_plays(&mv) {
                faults.push(Fault {
                    ply,
                    kind: "hand".into(),
                    message,
                    recovered: false,
                });
                termination = "fault".into();
                break;
            }
            if let Some((linger_ply, seconds)) = cfg.linger {
                if linger_ply == ply {
                    // Fault injection: the hand comes back over the board and stays.
                    lp.table.inject(
                        &pos,
                        table::Injection::Hover {
                            at_mm: [120.0, 120.0, 70.0],
                            seconds,
                        },
                    );
                    lp.table.wait(1.0);
                }
            }
            lp.table.settle();
            let declared = mv.promotion().unwrap_or(Role::Queen);
            let detected = match lp.stable_reading() {
                Ok(o) => match position::infer(&pos, &o, declared) {
                    Inference::Move(m) => Some(m),
                    other => {
                        vision_mismatches += 1;
                        faults.push(Fault {
                            ply,
                            kind: "vision".into(),
                            message: format!("human move not recognised: {other:?}"),
                            recovered: false,
                        });
                        None
                    }
                },
                Err(e) => {
                    faults.push(Fault {
                        ply,
                        kind: "vision".into(),
                        message: e,
                        recovered: false,
                    });
                    None
                }
            };
            let Some(seen) = detected else {
                termination = "fault".into();
                break;
            };
            if seen != mv {
                vision_mismatches += 1;
            }
            let san = shakmaty::san::San::from_move(&pos, seen).to_string();
            arm.note_other_move(pos.board(), &seen);
            pos.play_unchecked(seen);
            moves.push(seen);
            PlyRecord {
                ply,
                by: "human".into(),
                uci: mv.to_uci(CastlingMode::Standard).to_string(),
                san,
                detected_uci: Some(seen.to_uci(CastlingMode::Standard).to_string()),
                placement_error_mm: None,
                retries: 0,
                sim_seconds: lp.table.now_s() - sim0,
                wall_ms: t_ply.elapsed().as_millis() as u64,
            }
        };
        lp.thumbnails
            .push(image::imageops::thumbnail(&lp.frame, THUMB_W, THUMB_H));
        records.push(record);
        write_pgn(&moves, "*").map_err(io(&cfg.out))?;
    }
    if termination == "max-plies" && pos.is_game_over() {
        termination = ending(&pos).unwrap_or("draw").into();
    }
    let result = match termination.as_str() {
        "checkmate" => {
            if pos.turn() == Color::White {
                "0-1"
            } else {
                "1-0"
            }
        }
        "stalemate" | "draw" => "1/2-1/2",
        "end-of-pgn" => cfg.replay.as_ref().map_or("*", |(_, _, r)| r.as_str()),
        _ => "*",
    }
    .to_string();
    write_pgn(&moves, &result).map_err(io(&cfg.out))?;
    progress.finish_and_clear();
    let truth = lp.table.truth().unwrap_or_default();
    let robot_moves = records.iter().filter(|r| r.by == "robot").count();
    let wall_seconds = t_wall.elapsed().as_secs_f64();
    let mut timing = lp.timing;
    timing.calibration_s = calibration_s;
    timing.physics_and_control_s =
        (wall_seconds - timing.render_s - timing.vision_s - timing.engine_s - timing.calibration_s)
            .max(0.0);
    let report = Report {
        result,
        termination,
        plies: moves.len(),
        final_fen: shakmaty::fen::Fen::from_position(&pos, shakmaty::EnPassantMode::Legal)
            .to_string(),
        true_final_board: truth.board.clone(),
        moves: records,
        robot_moves,
        max_placement_error_mm: errors.iter().cloned().fold(0.0, f64::max),
        mean_placement_error_mm: if errors.is_empty() {
            0.0
        } else {
            errors.iter().sum::<f64>() / errors.len() as f64
        },
        pieces_knocked_over: truth.knocked_over.len(),
        vision_mismatches,
        unrecovered_faults: faults.iter().filter(|f| !f.recovered).count(),
        sim_seconds: lp.table.now_s(),
        wall_seconds,
        faults,
        knocked_over: truth.knocked_over.clone(),
        sim_to_wall: lp.table.now_s() / wall_seconds.max(1e-9),
        wall_breakdown: timing,
        scene: cfg.scene_path.clone(),
        seed: cfg.seed,
        robot_color: if cfg.robot_color == Color::White {
            "white".into()
        } else {
            "black".into()
        },
    };
    let sheet = cfg.out.join("contact-sheet.png");
    contact_sheet(&lp.thumbnails)
        .save(&sheet)
        .map_err(|e| GameError::Io {
            path: sheet.display().to_string(),
            source: std::io::Error::other(e),
        })?;
    let json = serde_json::to_string_pretty(&report).unwrap_or_default();
    std::fs::write(cfg.out.join("report.json"), json).map_err(io(&cfg.out))?;
    Ok(report)
}

/// The square where the moved piece ends (the king's for castling).
fn placed_square(m: &Move, color: Color) -> Option<shakmaty::Square> {
    match m {
        Move::Castle { king, rook } => {
            Some(shakmaty::CastlingSide::from_king_side(rook > king).king_to(color))
        }
        _ => Some(m.to()),
    }
}

/// The board the twin starts with: the replay's start, the resumed game's
/// current position, or the standard start.
fn initial_board(cfg: &GameConfig) -> shakmaty::Board {
    if let Some((s, _, _)) = &cfg.replay {
        return s.board().clone();
    }
    if let Some((s, moves)) = &cfg.resume {
        let mut p = s.clone();
        for m in moves {
            p.play_unchecked(*m);
        }
        return p.board().clone();
    }
    shakmaty::Board::default()
}

/// How a finished position ended: checkmate or stalemate (`None` otherwise).
fn ending(pos: &Chess) -> Option<&'static str> {
    if pos.is_checkmate() {
        Some("checkmate")
    } else if pos.is_stalemate() {
        Some("stalemate")
    } else {
        None
    }
}
