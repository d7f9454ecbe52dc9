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

use std::time::Instant;

use shakmaty::{Chess, Color, Move, Position};

mod config;
mod observe;
mod pictures;
mod records;
mod robot_ply;
mod safety;
pub mod seams;
mod verify;

pub use config::{GameConfig, HumanSpec};
pub use observe::{FrameObserver, Seen, ILLEGAL_PATIENCE_S, PATIENCE_S, PROMOTION_TIMEOUT_S};
pub use pictures::contact_sheet;
pub use records::{Fault, GameError, PlyRecord, Report, WallBreakdown};
pub use verify::MAX_RETRIES;

use observe::Loop;
use records::io_error;

use crate::engine::Engine;
use crate::rig::RobotArm;
use crate::robot::telemetry::{SetPoints, Tracked};
use crate::vision::position::Debounce;
use crate::vision::Vision;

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
    /// What the camera saw when a robot move's corrections gave up: the
    /// person is asked to restore the board before their move.
    board_to_restore: Option<crate::vision::board::Occupancy>,
    /// Safety pauses, and those the twin measured as false alarms.
    safety_pauses: usize,
    false_safety_pauses: usize,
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
            last_corners: None,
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
            board_to_restore: None,
            safety_pauses: 0,
            false_safety_pauses: 0,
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
        self.lp.thumbnails.push(pictures::thumbnail(&self.lp.frame));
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
