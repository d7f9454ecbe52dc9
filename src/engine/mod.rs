//! Engines behind one interface, as MarineBlue used GNU Chessterfield through
//! "a generic interface": the built-in engine (no external program needed),
//! any UCI engine (Stockfish) and any CECP/xboard engine (GNU Chess) as child
//! processes, and a UCI server exposing the built-in engine.
//!
//! ```
//! use marineblue::engine::{Engine, EngineSpec, Limits};
//! let mut engine = "builtin:depth=3".parse::<EngineSpec>()?.open()?;
//! let reply = engine.best_move(&shakmaty::Chess::default(), &[], &Limits::default())?;
//! println!("{:?}", reply.mv);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod builtin;
pub mod cecp;
pub mod tournament;
pub mod uci;
pub mod uci_server;

use std::path::PathBuf;
use std::str::FromStr;
use std::time::Duration;

use shakmaty::{Chess, Move};

/// The longest any one search may take, whatever its limits say: the
/// built-in engine stops there with its best move so far; an external
/// engine that has not answered by then is told `stop` and, silent, given up.
pub const SEARCH_TIME_CAP: Duration = Duration::from_secs(60);
/// The largest limits a spec may give.
pub const MAX_DEPTH: u64 = 64;
pub const MAX_MOVETIME_MS: u64 = 600_000;
pub const MAX_NODES: u64 = 10_000_000_000;

/// How long to search. Empty: the engine's own default.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Limits {
    pub depth: Option<u32>,
    pub movetime_ms: Option<u64>,
    pub nodes: Option<u64>,
}

impl Limits {
    pub fn is_empty(&self) -> bool {
        self.depth.is_none() && self.movetime_ms.is_none() && self.nodes.is_none()
    }

    /// These limits, or `fallback` when these are empty.
    pub fn or(&self, fallback: &Limits) -> Limits {
        if self.is_empty() {
            *fallback
        } else {
            *self
        }
    }
}

/// The position after `moves` from `start`, where a move is wanted.
///
/// # Errors
/// [`EngineError::NoMove`] when the game is over there.
pub fn position_to_move(start: &Chess, moves: &[Move]) -> Result<Chess, EngineError> {
    use shakmaty::Position;
    let mut pos = start.clone();
    for m in moves {
        pos.play_unchecked(*m);
    }
    if pos.legal_moves().is_empty() {
        return Err(EngineError::NoMove);
    }
    Ok(pos)
}

/// An evaluation from the side to move's point of view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Score {
    Cp(i32),
    /// Mate in n moves (negative: being mated).
    Mate(i32),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SearchInfo {
    pub score: Score,
    pub depth: u32,
    pub nodes: u64,
    pub time_ms: u64,
}

/// A reply: a legal move and what the search said.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EngineMove {
    pub mv: Move,
    pub info: SearchInfo,
}

/// What can go wrong with an engine.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error("cannot start engine {path}: {message}")]
    Spawn { path: String, message: String },
    #[error("engine {name} did not answer {waiting_for:?} within {seconds:.1} s")]
    Timeout {
        name: String,
        waiting_for: String,
        seconds: f64,
    },
    #[error("engine {name} exited or closed its output while we waited for {waiting_for:?}")]
    Died { name: String, waiting_for: String },
    #[error("engine answered nonsense: {0}")]
    Protocol(String),
    #[error("engine {name} proposed {answer:?}, which is not a legal move here")]
    IllegalMove { name: String, answer: String },
    #[error("no legal move: the game is over")]
    NoMove,
    #[error("bad engine spec {spec:?}: {reason}")]
    Spec { spec: String, reason: String },
}

impl EngineError {
    /// A timeout reported with the whole wait it ended (`seconds`), not the
    /// last read's; any other error unchanged.
    pub fn after(self, seconds: f64) -> EngineError {
        match self {
            EngineError::Timeout {
                name, waiting_for, ..
            } => EngineError::Timeout {
                name,
                waiting_for,
                seconds,
            },
            other => other,
        }
    }
}

/// A chess engine.
pub trait Engine {
    fn name(&self) -> String;
    /// Forget the previous game (hash tables, history).
    fn new_game(&mut self) -> Result<(), EngineError>;
    /// The best move after `moves` from `start` (the history matters for
    /// repetitions); always a legal move or an error.
    fn best_move(
        &mut self,
        start: &Chess,
        moves: &[Move],
        limits: &Limits,
    ) -> Result<EngineMove, EngineError>;
}

/// Which engine to use: `builtin[:depth=N][:movetime=MS][:nodes=N]`,
/// `uci:PATH[:Name=Value…]`, `cecp:PATH`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EngineSpec {
    Builtin(Limits),
    Uci {
        path: PathBuf,
        options: Vec<(String, String)>,
        limits: Limits,
    },
    Cecp {
        path: PathBuf,
        limits: Limits,
    },
}

impl FromStr for EngineSpec {
    type Err = EngineError;
    fn from_str(spec: &str) -> Result<EngineSpec, EngineError> {
        let bad = |reason: String| EngineError::Spec {
            spec: spec.to_string(),
            reason,
        };
        let mut parts = spec.split(':');
        let kind = parts.next().unwrap_or("");
        let mut limits = Limits::default();
        let take_limit = |k: &str, v: &str, limits: &mut Limits| -> Result<bool, EngineError> {
            let n = |max: u64| {
                let x = v
                    .parse::<u64>()
                    .map_err(|_| bad(format!("{k}={v:?} is not a whole number")))?;
                if x == 0 || x > max {
                    return Err(bad(format!("{k}={x}: must be from 1 to {max}")));
                }
                Ok(x)
            };
            match k {
                "depth" => limits.depth = Some(n(MAX_DEPTH)? as u32),
                "movetime" => limits.movetime_ms = Some(n(MAX_MOVETIME_MS)?),
                "nodes" => limits.nodes = Some(n(MAX_NODES)?),
                _ => return Ok(false),
            }
            Ok(true)
        };
        match kind {
            "builtin" => {
                for p in parts {
                    let (k, v) = p
                        .split_once('=')
                        .ok_or_else(|| bad(format!("{p:?}: expected key=value")))?;
                    if !take_limit(k, v, &mut limits)? {
                        return Err(bad(format!(
                            "unknown option {k:?} (depth, movetime, nodes)"
                        )));
                    }
                }
                Ok(EngineSpec::Builtin(limits))
            }
            "uci" | "cecp" => {
                let path = parts
                    .next()
                    .filter(|p| !p.is_empty())
                    .ok_or_else(|| bad("missing the engine's path".into()))?;
                if path.chars().any(char::is_control) {
                    return Err(bad("the engine's path has a control character".into()));
                }
                let mut options = Vec::new();
                for p in parts {
                    let (k, v) = p
                        .split_once('=')
                        .ok_or_else(|| bad(format!("{p:?}: expected Name=Value")))?;
                    // An option goes into one `setoption name K value V` line:
                    // a newline would start another command.
                    if let Some(c) = p.chars().find(|c| c.is_control()) {
                        return Err(bad(format!(
                            "option {k:?}: control character {c:?} is not allowed in an option"
                        )));
                    }
                    if k.trim().is_empty()
                        || k.split_whitespace().any(|w| w == "value" || w == "name")
                    {
                        return Err(bad(format!(
                            "option {k:?}: a name must not be empty or contain the words name or value"
                        )));
                    }
                    if !take_limit(k, v, &mut limits)? {
                        if kind == "cecp" {
                            return Err(bad(format!(
                                "unknown option {k:?} for cecp (depth, movetime)"
                            )));
                        }
                        options.push((k.to_string(), v.to_string()));
                    }
                }
                if kind == "uci" {
                    Ok(EngineSpec::Uci {
                        path: path.into(),
                        options,
                        limits,
                    })
                } else {
                    Ok(EngineSpec::Cecp {
                        path: path.into(),
                        limits,
                    })
                }
            }
            _ => Err(bad(
                "expected builtin[:depth=N][:movetime=MS], uci:PATH[:Name=Value…] or cecp:PATH"
                    .into(),
            )),
        }
    }
}

impl EngineSpec {
    /// Starts the engine.
    ///
    /// # Errors
    /// The program cannot be started or fails its handshake.
    pub fn open(&self) -> Result<Box<dyn Engine>, EngineError> {
        Ok(match self {
            EngineSpec::Builtin(l) => Box::new(builtin::Builtin::new(*l)),
            EngineSpec::Uci {
                path,
                options,
                limits,
            } => Box::new(uci::UciEngine::start(path, options, *limits)?),
            EngineSpec::Cecp { path, limits } => Box::new(cecp::CecpEngine::start(path, *limits)?),
        })
    }
}

/// Checks an engine's answer against the position: the legal move it names.
pub fn legal_answer(pos: &Chess, uci: &str, name: &str) -> Result<Move, EngineError> {
    let illegal = || EngineError::IllegalMove {
        name: name.to_string(),
        answer: uci.to_string(),
    };
    let m = shakmaty::uci::UciMove::from_ascii(uci.as_bytes()).map_err(|_| illegal())?;
    m.to_move(pos).map_err(|_| illegal())
}
