//! Records: the report's types, `game.pgn` (after every ply) and
//! `report.json` (when the game ends), both written atomically.

use serde::Serialize;
use shakmaty::{Color, Position};

use super::{contact_sheet, ending, Game};
use crate::rig;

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
    /// A promotion played with a spare of another type: which, from where
    /// (for the person's promotions: the one the house rule says they took).
    pub stand_in: Option<String>,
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
    /// Times the arm paused for something over the board.
    pub safety_pauses: usize,
    /// Of those, the pauses with nothing but the arm and the pieces there,
    /// as the twin measured (`null` off the twin, where nobody knows).
    pub false_safety_pauses: Option<usize>,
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

impl Game {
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

    pub(super) fn write_pgn(&self, result: &str) -> Result<(), GameError> {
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
            safety_pauses: self.safety_pauses,
            false_safety_pauses: lp.table.extras().map(|_| self.false_safety_pauses),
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

pub(super) fn io_error(p: &std::path::Path) -> impl FnOnce(std::io::Error) -> GameError {
    let path = p.display().to_string();
    move |source| GameError::Io { path, source }
}
