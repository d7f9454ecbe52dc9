//! The game: the paper's application layer. Capture and analyse a frame;
//! when the human has moved (seen by vision only), compute the reply, play it
//! with the arm, verify it with the camera; repeat until the game ends.
//!
//! The loop plays on a [`seams::Table`]: a camera, a controller port, an
//! opponent and a clock. It never chooses the opponent's move: it says
//! "your turn" and watches the board until a stable legal change shows the
//! move; an illegal change that stays gets "redo your move"; a promotion
//! gets the question "which piece?". Ground truth (on the twin) is used only
//! to measure (placement error, the true final board, vision's mistakes).

use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;
use shakmaty::{CastlingMode, Chess, Color, Move, Position, Role};

mod safety;
pub mod seams;

use crate::engine::{Engine, EngineSpec, Limits};
use crate::rig::{self, RobotArm};
use crate::robot::telemetry::{SetPoints, Tracked};
use crate::scene::Scene;
use crate::vision::board::Occupancy;
use crate::vision::position::{self, Debounce, Inference};
use crate::vision::{Reading, Vision, VisionError};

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
            let text = crate::files::read_text_bounded(
                std::path::Path::new(file),
                crate::files::MAX_PGN_BYTES,
            )
            .map_err(|e| format!("human {s:?}: cannot read {file}: {e}"))?;
            let read = crate::pgn::parse_lenient(&text);
            let g = crate::pgn::Game::numbered(&read, n).map_err(|e| format!("{file}: {e}"))?;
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
    /// The opponent's name for the records (the table knows who sits there).
    pub opponent_name: String,
    /// How long the loop waits for the opponent's move before it gives up
    /// (a fault; the game is adjourned, not lost), seconds of table time.
    pub opponent_timeout_s: f64,
    /// Twin only (read where the twin's table is built, never by the loop):
    /// after the robot's move at this ply, the piece it placed is pushed by (dx, dy) mm.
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
            opponent_name: "opponent".into(),
            opponent_timeout_s: 600.0,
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

/// An illegal reading must stand this long before the loop says "redo your
/// move" (castling's two touches, a piece put down and picked up again).
pub const ILLEGAL_PATIENCE_S: f64 = 3.0;
/// After this long with no change the opponent is reminded, seconds.
pub const PATIENCE_S: f64 = 60.0;
/// How long the opponent has to say which piece a pawn becomes, seconds.
pub const PROMOTION_TIMEOUT_S: f64 = 30.0;

/// Frames between vision readings while waiting for the board to settle, seconds of sim time.
const READ_INTERVAL_S: f64 = 0.2;
/// Longest the loop waits for a stable, unoccluded reading, seconds of sim time.
const READ_TIMEOUT_S: f64 = 20.0;

/// A frame the game took, as the game read it.
pub struct Seen<'a> {
    pub frame: &'a image::RgbImage,
    pub reading: Result<&'a Reading, &'a VisionError>,
    /// The classification map of the frame.
    pub classes: &'a crate::vision::classify::ClassMap,
    /// Controller telemetry at that moment: the set-point last sent to each
    /// of servos 1–5, units.
    pub commanded_units: [f64; 5],
}

/// Sees every frame a game takes (and reads).
pub type FrameObserver = Box<dyn FnMut(&Seen<'_>) + Send>;

pub(crate) struct Loop {
    timing: WallBreakdown,
    /// A small copy of the last verified frame of every ply.
    thumbnails: Vec<image::RgbImage>,
    table: Box<dyn seams::Table>,
    /// What the host has told the controller (the safety mask and the GUI use it).
    set_points: SetPoints,
    vision: Vision,
    debounce: Debounce,
    frame: image::RgbImage,
    frames_saved: usize,
    save_frames: bool,
    out: PathBuf,
    /// Sees every frame taken (the GUI's live view).
    observer: Option<FrameObserver>,
}

impl Loop {
    /// Takes a frame into `self.frame` and reads it (both timed); the
    /// observer sees the frame with that reading.
    fn look(&mut self) -> Result<Result<Reading, VisionError>, String> {
        let t = Instant::now();
        self.table.capture(&mut self.frame)?;
        self.timing.render_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let reading = self.vision.analyse(&self.frame);
        self.timing.vision_s += t.elapsed().as_secs_f64();
        if let Some(see) = self.observer.as_mut() {
            see(&Seen {
                frame: &self.frame,
                reading: reading.as_ref(),
                classes: self.vision.class_map(),
                commanded_units: self.set_points.targets(),
            });
        }
        Ok(reading)
    }

    /// Stores the last frame under `OUT/frames/` when asked to (`--frames`).
    fn save_frame(&mut self) {
        if self.save_frames {
            let p = self
                .out
                .join(format!("frames/{:05}.png", self.frames_saved));
            let _ = self.frame.save(p);
            self.frames_saved += 1;
        }
    }

    /// Takes frames until `debounce` accepts an unoccluded reading.
    fn stable_reading(&mut self) -> Result<Occupancy, String> {
        self.debounce.reset();
        let t0 = self.table.now_s();
        loop {
            let reading = self.look()?;
            self.save_frame();
            let reading = match reading {
                Ok(r) if !r.occluded => Some(r.occupancy),
                _ => None,
            };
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

/// Plays one game on any table (the twin, or a real camera, controller port
/// and person) with the given calibrations, and writes `game.pgn` (after
/// every ply), `report.json` and the contact sheet.
///
/// # Errors
/// Set-up failures (engines that cannot start, an unwritable out dir).
pub fn play_on(
    cfg: &GameConfig,
    table: Box<dyn seams::Table>,
    vision_cal: crate::vision::calibration::VisionCalibration,
    robot_cal: crate::robot::calibration::RobotCalibration,
    calibration_s: f64,
) -> Result<Report, GameError> {
    let mut game = Game::new(cfg.clone(), table, vision_cal, robot_cal, calibration_s)?;
    let planned = if game.replaying() {
        cfg.replay.as_ref().map_or(0, |(_, m, _)| m.len())
    } else {
        cfg.max_plies.min(400)
    };
    let progress = indicatif::ProgressBar::new(planned as u64);
    progress.set_style(
        indicatif::ProgressStyle::with_template("{spinner} ply {pos}/{len} {wide_bar} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    progress.set_position(game.moves().len() as u64);
    while game.step()?.is_some() {
        progress.set_position(game.moves().len() as u64);
    }
    progress.finish_and_clear();
    game.finish()
}

/// A game in progress on a table, one ply at a time: [`Game::step`] plays
/// the next ply (the robot's, or the human's seen by vision), [`Game::finish`]
/// writes the report. `play_on` steps it to the end; the GUI steps it when
/// told to.
pub struct Game {
    cfg: GameConfig,
    lp: Loop,
    arm: RobotArm,
    robot_engine: Option<Box<dyn Engine>>,
    start: Chess,
    /// Both sides' moves when replaying.
    script: Vec<Move>,
    pos: Chess,
    moves: Vec<Move>,
    records: Vec<PlyRecord>,
    faults: Vec<Fault>,
    placement_errors: Vec<f64>,
    vision_mismatches: usize,
    /// Set when the game has ended (`checkmate`, `fault`, `max-plies`, ...).
    termination: Option<String>,
    white: String,
    black: String,
    t_wall: Instant,
    calibration_s: f64,
}

impl Game {
    /// Sets a game up on `table`: opens the engines, books a resumed game's
    /// moves, writes the empty `game.pgn`.
    ///
    /// # Errors
    /// Engines that cannot start, an unwritable out dir.
    pub fn new(
        cfg: GameConfig,
        table: Box<dyn seams::Table>,
        vision_cal: crate::vision::calibration::VisionCalibration,
        robot_cal: crate::robot::calibration::RobotCalibration,
        calibration_s: f64,
    ) -> Result<Game, GameError> {
        let t_wall = Instant::now() - std::time::Duration::from_secs_f64(calibration_s);
        std::fs::create_dir_all(&cfg.out).map_err(io_error(&cfg.out))?;
        if cfg.save_frames {
            let f = cfg.out.join("frames");
            std::fs::create_dir_all(&f).map_err(io_error(&f))?;
        }
        let debounce = Debounce::new(vision_cal.debounce_frames);
        let [frame_w, frame_h] = vision_cal.resolution;
        // The operator leaves the arm parked: the host starts from there.
        let park = robot_cal.park_units.map(f64::from);
        let mut lp = Loop {
            timing: WallBreakdown::default(),
            thumbnails: Vec::new(),
            table,
            set_points: SetPoints::new(park, crate::robot::robix::Dialect::Lpt),
            vision: Vision::new(vision_cal),
            debounce,
            frame: image::RgbImage::new(frame_w, frame_h),
            frames_saved: 0,
            save_frames: cfg.save_frames,
            out: cfg.out.clone(),
            observer: None,
        };
        lp.table.settle();
        let mut arm = RobotArm::new(&cfg.scene, robot_cal);
        let replaying = cfg.replay.is_some();
        let mut robot_engine: Option<Box<dyn Engine>> = if replaying {
            None
        } else {
            Some(cfg.robot_engine.open()?)
        };
        if let Some(e) = robot_engine.as_mut() {
            e.new_game()?;
        }
        let (start, script) = match (&cfg.replay, &cfg.resume) {
            (Some((s, m, _)), _) => (s.clone(), m.clone()),
            // A resumed game keeps its own start (a FEN game's SetUp/FEN).
            (None, Some((s, _))) => (s.clone(), Vec::new()),
            (None, None) => (Chess::default(), Vec::new()),
        };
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
        let robot_name = robot_engine
            .as_ref()
            .map_or_else(|| "robot (replaying)".to_string(), |e| e.name());
        let human_name = cfg.opponent_name.clone();
        let (white, black) = if cfg.robot_color == Color::White {
            (robot_name, human_name)
        } else {
            (human_name, robot_name)
        };
        let game = Game {
            cfg,
            lp,
            arm,
            robot_engine,
            start,
            script,
            pos,
            moves,
            records: Vec::new(),
            faults: Vec::new(),
            placement_errors: Vec::new(),
            vision_mismatches: 0,
            termination: None,
            white,
            black,
            t_wall,
            calibration_s,
        };
        game.write_pgn("*")?;
        Ok(game)
    }

    fn replaying(&self) -> bool {
        self.cfg.replay.is_some()
    }

    /// The position as the system believes it.
    pub fn position(&self) -> &Chess {
        &self.pos
    }

    /// The game's moves so far (a resumed game's included).
    pub fn moves(&self) -> &[Move] {
        &self.moves
    }

    /// The plies this session played.
    pub fn records(&self) -> &[PlyRecord] {
        &self.records
    }

    /// Faults so far, recovered or not.
    pub fn faults(&self) -> &[Fault] {
        &self.faults
    }

    /// Why the game ended, once it has.
    pub fn termination(&self) -> Option<&str> {
        self.termination.as_deref()
    }

    /// White's and Black's names.
    pub fn players(&self) -> (&str, &str) {
        (&self.white, &self.black)
    }

    /// The table the game plays on (between plies: e.g. to jog the arm or take a frame).
    pub fn table(&mut self) -> &mut dyn seams::Table {
        self.lp.table.as_mut()
    }

    /// What the host has told the controller.
    pub fn set_points(&self) -> &SetPoints {
        &self.lp.set_points
    }

    /// Runs `f` with the controller port, every command it sends followed
    /// by the host's telemetry (the GUI jogs the arm between plies this way).
    pub fn with_port<R>(
        &mut self,
        f: impl FnOnce(&mut dyn crate::robot::driver::ServoDriver) -> R,
    ) -> R {
        let lp = &mut self.lp;
        let mut port = lp.table.port();
        let mut tracked = Tracked {
            inner: port.as_mut(),
            set_points: &mut lp.set_points,
        };
        f(&mut tracked)
    }

    /// The robot control of this game (its calibration, the last script).
    pub fn arm(&self) -> &RobotArm {
        &self.arm
    }

    /// Vision as the game uses it.
    pub fn vision(&self) -> &Vision {
        &self.lp.vision
    }

    /// Replaces vision's calibration (a GUI recalibrated it between plies).
    pub fn set_vision_calibration(&mut self, cal: crate::vision::calibration::VisionCalibration) {
        self.lp.debounce = Debounce::new(cal.debounce_frames);
        self.lp.vision = Vision::new(cal);
    }

    /// Replaces robot control's calibration (keeps the graveyard bookkeeping).
    pub fn set_robot_calibration(&mut self, cal: crate::robot::calibration::RobotCalibration) {
        self.arm.commands.calibration = cal;
    }

    /// At the next human ply the (simulated) person first makes a move no
    /// rule allows: a rehearsal of "redo your move". Returns that ply, or
    /// `None` on a table with no simulated person.
    pub fn stage_illegal_human_move(&mut self) -> Option<usize> {
        let mut ply = self.moves.len() + 1;
        if self.pos.turn() == self.cfg.robot_color {
            ply += 1;
        }
        self.lp
            .table
            .extras_mut()
            .is_some_and(|x| x.stage_illegal_move())
            .then_some(ply)
    }

    /// Called with every frame the game takes (a GUI shows them live).
    pub fn set_frame_observer(&mut self, observer: FrameObserver) {
        self.lp.observer = Some(observer);
    }

    /// Plays the next ply; `None` once the game has ended (see [`Game::termination`]).
    ///
    /// # Errors
    /// `game.pgn` could not be written.
    pub fn step(&mut self) -> Result<Option<&PlyRecord>, GameError> {
        if self.termination.is_some() {
            return Ok(None);
        }
        if self.moves.len() >= self.cfg.max_plies {
            self.termination = Some("max-plies".into());
            return Ok(None);
        }
        if self.replaying() && self.moves.len() >= self.script.len() {
            self.termination = Some(ending(&self.pos).unwrap_or("end-of-pgn").into());
            return Ok(None);
        }
        if self.pos.is_game_over() {
            self.termination = Some(ending(&self.pos).unwrap_or("draw").into());
            return Ok(None);
        }
        let ply = self.moves.len() + 1;
        let t_ply = Instant::now();
        let sim0 = self.lp.table.now_s();
        let played = if self.pos.turn() == self.cfg.robot_color {
            self.robot_ply(ply)
        } else {
            self.opponent_ply(ply)
        };
        let Some(mut record) = played else {
            self.termination = Some("fault".into());
            return Ok(None);
        };
        record.sim_seconds = self.lp.table.now_s() - sim0;
        record.wall_ms = t_ply.elapsed().as_millis() as u64;
        self.lp
            .thumbnails
            .push(image::imageops::thumbnail(&self.lp.frame, THUMB_W, THUMB_H));
        self.records.push(record);
        self.write_pgn("*")?;
        Ok(self.records.last())
    }

    fn fault(&mut self, ply: usize, kind: &str, message: String, recovered: bool) {
        self.faults.push(Fault {
            ply,
            kind: kind.into(),
            message,
            recovered,
        });
    }

    /// The robot's ply: choose, play with the arm, verify with the camera and
    /// correct. `None` on a fault that ends the game.
    fn robot_ply(&mut self, ply: usize) -> Option<PlyRecord> {
        // The robot's search counts as engine time, failover included.
        let t_engine = Instant::now();
        let reply = match self.robot_engine.as_mut() {
            Some(e) => match e.best_move(&self.start, &self.moves, &Limits::default()) {
                Ok(r) => Some(r.mv),
                Err(first) => self.engine_failover(ply, first),
            },
            None => Some(self.script[self.moves.len()]),
        };
        if self.robot_engine.is_some() {
            self.lp.timing.engine_s += t_engine.elapsed().as_secs_f64();
        }
        let reply = reply?;
        let cal = self.arm.commands.calibration.clone();
        let square_mm = self.cfg.scene.board.square_mm;
        let (played, paused_s) = {
            let mut d = safety::GuardedDriver::new(&mut self.lp, &cal, square_mm);
            let r = self.arm.play(self.pos.board(), &reply, &mut d);
            (r, d.paused_s)
        };
        if paused_s > 0.0 {
            self.fault(
                ply,
                "safety",
                format!("something was over the board: the arm waited {paused_s:.1} s"),
                true,
            );
        }
        if let Err(e) = played {
            self.fault(ply, "robot", e.to_string(), false);
            return None;
        }
        self.lp.table.settle();
        let after = {
            let mut p = self.pos.clone();
            p.play_unchecked(reply);
            p
        };
        let expected = Occupancy::from_board(after.board());
        let retries = self.verify(ply, &after, &expected);
        // Twin only, for the report: how far from its square's centre the piece stands.
        let placement = self.lp.table.extras().and_then(|x| {
            placed_square(&reply, self.pos.turn())
                .and_then(|sq| x.placement_error_mm(sq))
                .or_else(|| x.placement_error_mm(reply.to()))
        });
        if let Some(e) = placement {
            self.placement_errors.push(e);
        }
        let san = shakmaty::san::San::from_move(&self.pos, reply).to_string();
        self.pos = after;
        self.moves.push(reply);
        Some(PlyRecord {
            ply,
            by: "robot".into(),
            uci: reply.to_uci(CastlingMode::Standard).to_string(),
            san,
            detected_uci: None,
            placement_error_mm: placement,
            retries,
            sim_seconds: 0.0,
            wall_ms: 0,
        })
    }

    /// An engine that crashed, hung or answered nonsense: restart it once,
    /// then fall back to the built-in engine. `None` when nothing answers.
    fn engine_failover(&mut self, ply: usize, first: crate::engine::EngineError) -> Option<Move> {
        let (start, moves) = (&self.start, &self.moves);
        let retry = self.cfg.robot_engine.open().and_then(|mut e| {
            e.new_game()?;
            let r = e.best_move(start, moves, &Limits::default())?;
            Ok((e, r.mv))
        });
        let (engine, m, how) = match retry {
            Ok((e, m)) => (e, m, "restarted it".to_string()),
            Err(second) => {
                let mut b: Box<dyn Engine> =
                    Box::new(crate::engine::builtin::Builtin::new(Limits::default()));
                match b.best_move(start, moves, &Limits::default()) {
                    Ok(r) => (
                        b,
                        r.mv,
                        format!(
                            "the restart failed too ({second}); fell back to the built-in engine"
                        ),
                    ),
                    Err(e) => {
                        self.fault(ply, "engine", format!("{first}; {second}; {e}"), false);
                        return None;
                    }
                }
            }
        };
        self.fault(ply, "engine", format!("{first}: {how}"), true);
        self.robot_engine = Some(engine);
        Some(m)
    }

    /// Checks the robot's move with the camera; re-grasps and re-places a
    /// misplaced piece up to [`MAX_RETRIES`] times. Returns the retries made.
    fn verify(&mut self, ply: usize, after: &Chess, expected: &Occupancy) -> u32 {
        let mut retries = 0;
        loop {
            match self.lp.stable_reading() {
                Ok(o) if o == *expected => {
                    if retries > 0 {
                        if let Some(f) = self.faults.last_mut() {
                            f.recovered = true;
                        }
                    }
                    return retries;
                }
                Ok(o) if retries < MAX_RETRIES => {
                    // Re-grasp and re-place: the piece vision sees where none
                    // should be goes to the square that should hold it.
                    retries += 1;
                    if retries == 1 {
                        self.fault(
                            ply,
                            "verify",
                            format!(
                                "the camera sees {} after the robot's move, expected {}; correcting",
                                o.field(),
                                expected.field()
                            ),
                            false,
                        );
                    }
                    let Some(t) = correction(after, expected, &o) else {
                        return retries;
                    };
                    let script = self
                        .arm
                        .script_for_transfers(&[t])
                        .map_err(|e| e.to_string());
                    // Corrections move the arm too: through the guard.
                    let cal = self.arm.commands.calibration.clone();
                    let square_mm = self.cfg.scene.board.square_mm;
                    let ran = script.and_then(|sc| {
                        let mut d = safety::GuardedDriver::new(&mut self.lp, &cal, square_mm);
                        self.arm
                            .interpreter
                            .run(&sc, &mut d)
                            .map_err(|e| e.to_string())
                    });
                    if ran.is_err() {
                        return retries;
                    }
                    self.lp.table.settle();
                }
                Ok(o) => {
                    self.vision_mismatches += 1;
                    if let Some(f) = self.faults.last_mut() {
                        f.message = format!(
                            "after {retries} corrections the camera still sees {}, expected {}",
                            o.field(),
                            expected.field()
                        );
                    }
                    return retries;
                }
                Err(e) => {
                    self.fault(ply, "vision", e, false);
                    return retries;
                }
            }
        }
    }

    /// The opponent's ply: "your turn", then watch the board until a
    /// stable legal change shows their move. An illegal change that stays
    /// [`ILLEGAL_PATIENCE_S`] gets "redo your move" (the state unchanged;
    /// the loop then accepts the position before or a legal successor);
    /// no change gets a reminder every [`PATIENCE_S`]; a promotion gets
    /// "which piece?". `None` on a fault that ends the game: no move within
    /// the opponent timeout, or no camera.
    fn opponent_ply(&mut self, ply: usize) -> Option<PlyRecord> {
        let robot_played = self
            .records
            .last()
            .filter(|r| r.by == "robot")
            .map(|r| r.san.clone());
        self.lp.table.your_turn(robot_played.as_deref());
        let t0 = self.lp.table.now_s();
        let mut reminded = t0;
        // The illegal reading being watched, and since when; the one told about.
        let mut illegal: Option<(Occupancy, f64)> = None;
        let mut told: Option<Occupancy> = None;
        let mut redo_fault: Option<usize> = None;
        self.lp.debounce.reset();
        let seen = loop {
            let reading = match self.lp.look() {
                Ok(r) => r,
                Err(e) => {
                    self.fault(ply, "camera", e, false);
                    return None;
                }
            };
            self.lp.save_frame();
            let now = self.lp.table.now_s();
            let unoccluded = match reading {
                Ok(r) if !r.occluded => Some(r.occupancy),
                _ => None,
            };
            if let Some(o) = self.lp.debounce.feed(unoccluded) {
                match position::infer(&self.pos, &o, Role::Queen) {
                    Inference::Move(m) => break self.with_promotion_piece(m),
                    Inference::NoChange => illegal = None,
                    Inference::Illegal { .. } | Inference::Ambiguous(_) => match illegal {
                        Some((prev, since)) if prev == o => {
                            if now - since >= ILLEGAL_PATIENCE_S && told != Some(o) {
                                told = Some(o);
                                let why = format!(
                                    "the board shows {}, which no legal move from {} gives",
                                    o.field(),
                                    Occupancy::from_board(self.pos.board()).field()
                                );
                                self.lp.table.redo_your_move(&why);
                                self.fault(
                                    ply,
                                    "redo-your-move",
                                    format!("{why}: redo your move; the game state is unchanged"),
                                    false,
                                );
                                redo_fault = Some(self.faults.len() - 1);
                            }
                        }
                        _ => illegal = Some((o, now)),
                    },
                }
            }
            if now - t0 > self.cfg.opponent_timeout_s {
                self.fault(
                    ply,
                    "opponent",
                    format!(
                        "no move seen in {:.0} s: the game is adjourned",
                        self.cfg.opponent_timeout_s
                    ),
                    false,
                );
                return None;
            }
            if now - reminded >= PATIENCE_S {
                reminded = now;
                self.lp.table.remind(now - t0);
            }
            self.lp.table.wait(READ_INTERVAL_S);
        };
        if let Some(k) = redo_fault {
            self.faults[k].recovered = true;
        }
        // Twin only, for the report: what the person meant to play.
        let intended = self.lp.table.extras().and_then(|x| x.opponent_intended());
        if intended.is_some_and(|m| m != seen) {
            self.vision_mismatches += 1;
        }
        let san = shakmaty::san::San::from_move(&self.pos, seen).to_string();
        self.lp.table.move_seen(&san);
        self.arm.note_other_move(self.pos.board(), &seen);
        self.pos.play_unchecked(seen);
        self.moves.push(seen);
        Some(PlyRecord {
            ply,
            by: "human".into(),
            uci: intended
                .unwrap_or(seen)
                .to_uci(CastlingMode::Standard)
                .to_string(),
            san,
            detected_uci: Some(seen.to_uci(CastlingMode::Standard).to_string()),
            placement_error_mm: None,
            retries: 0,
            sim_seconds: 0.0,
            wall_ms: 0,
        })
    }

    /// A promotion seen on the board: vision sees a pawn's colour, not the
    /// piece, so the opponent is asked (a queen when they do not answer).
    fn with_promotion_piece(&mut self, m: Move) -> Move {
        let Move::Normal {
            role,
            from,
            capture,
            to,
            promotion: Some(_),
        } = m
        else {
            return m;
        };
        let piece = self
            .lp
            .table
            .promotion(to, PROMOTION_TIMEOUT_S)
            .filter(|r| matches!(r, Role::Queen | Role::Rook | Role::Bishop | Role::Knight))
            .unwrap_or(Role::Queen);
        Move::Normal {
            role,
            from,
            capture,
            to,
            promotion: Some(piece),
        }
    }

    /// The game's result as PGN writes it (`*` while it goes on).
    pub fn result(&self) -> String {
        match self.termination.as_deref() {
            Some("checkmate") => {
                if self.pos.turn() == Color::White {
                    "0-1"
                } else {
                    "1-0"
                }
            }
            Some("stalemate" | "draw") => "1/2-1/2",
            Some("end-of-pgn") => self.cfg.replay.as_ref().map_or("*", |(_, _, r)| r.as_str()),
            _ => "*",
        }
        .to_string()
    }

    fn write_pgn(&self, result: &str) -> Result<(), GameError> {
        let cfg = &self.cfg;
        let mut tags = vec![
            ("Event".to_string(), "MarineBlue twin game".to_string()),
            ("Site".to_string(), "marineblue twin".to_string()),
            ("Date".to_string(), "????.??.??".to_string()),
            ("White".to_string(), self.white.clone()),
            ("Black".to_string(), self.black.clone()),
            ("Result".to_string(), result.to_string()),
            ("Scene".to_string(), cfg.scene_path.clone()),
            ("Seed".to_string(), cfg.seed.to_string()),
            (
                "RobotColor".to_string(),
                if cfg.robot_color == Color::White {
                    "white"
                } else {
                    "black"
                }
                .to_string(),
            ),
        ];
        tags.extend(crate::pgn::start_tags(&self.start));
        let text = crate::pgn::write(&tags, &self.start, &self.moves, result);
        // Atomic: a kill while writing leaves the previous ply's record.
        crate::files::write_atomic(&cfg.out.join("game.pgn"), text.as_bytes())
            .map_err(io_error(&cfg.out))
    }

    /// Ends the game where it stands and writes `game.pgn`, `report.json`
    /// and the contact sheet.
    ///
    /// # Errors
    /// An unwritable out dir.
    pub fn finish(&mut self) -> Result<Report, GameError> {
        let mut termination = self.termination.take().unwrap_or("max-plies".into());
        if termination == "max-plies" && self.pos.is_game_over() {
            termination = ending(&self.pos).unwrap_or("draw").into();
        }
        self.termination = Some(termination.clone());
        let result = self.result();
        self.write_pgn(&result)?;
        let cfg = &self.cfg;
        let lp = &self.lp;
        let truth = lp.table.extras().map(|x| x.truth()).unwrap_or_default();
        let errors = &self.placement_errors;
        let robot_moves = self.records.iter().filter(|r| r.by == "robot").count();
        let wall_seconds = self.t_wall.elapsed().as_secs_f64();
        let mut timing = lp.timing;
        timing.calibration_s = self.calibration_s;
        timing.physics_and_control_s = (wall_seconds
            - timing.render_s
            - timing.vision_s
            - timing.engine_s
            - timing.calibration_s)
            .max(0.0);
        let report = Report {
            result,
            termination,
            plies: self.moves.len(),
            final_fen: shakmaty::fen::Fen::from_position(&self.pos, shakmaty::EnPassantMode::Legal)
                .to_string(),
            true_final_board: truth.board.clone(),
            moves: self.records.clone(),
            robot_moves,
            max_placement_error_mm: errors.iter().cloned().fold(0.0, f64::max),
            mean_placement_error_mm: if errors.is_empty() {
                0.0
            } else {
                errors.iter().sum::<f64>() / errors.len() as f64
            },
            pieces_knocked_over: truth.knocked_over.len(),
            vision_mismatches: self.vision_mismatches,
            unrecovered_faults: self.faults.iter().filter(|f| !f.recovered).count(),
            sim_seconds: lp.table.now_s(),
            wall_seconds,
            faults: self.faults.clone(),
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
        let mut png = Vec::new();
        contact_sheet(&lp.thumbnails)
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| GameError::Io {
                path: sheet.display().to_string(),
                source: std::io::Error::other(e),
            })?;
        crate::files::write_atomic(&sheet, &png).map_err(io_error(&sheet))?;
        let json = serde_json::to_string_pretty(&report).unwrap_or_default();
        crate::files::write_atomic(&cfg.out.join("report.json"), json.as_bytes())
            .map_err(io_error(&cfg.out))?;
        Ok(report)
    }
}

fn io_error(p: &std::path::Path) -> impl FnOnce(std::io::Error) -> GameError {
    let path = p.display().to_string();
    move |source| GameError::Io { path, source }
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
