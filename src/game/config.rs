//! A game's settings, and who the simulated person is.

use std::path::PathBuf;

use shakmaty::{Chess, Color, Move};

use crate::engine::{EngineSpec, Limits};
use crate::scene::Scene;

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
    /// After this long with no change the opponent is reminded, seconds.
    pub patience_s: f64,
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
            patience_s: super::PATIENCE_S,
            replay: None,
            resume: None,
            bump: None,
            illegal_at: None,
            linger: None,
            intrude: None,
        }
    }
}
