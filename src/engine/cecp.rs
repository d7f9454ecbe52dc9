//! A CECP (xboard) client, the protocol GNU Chessterfield spoke; tested
//! against GNU Chess (`gnuchess --xboard`).
//!
//! `xboard`, `protover 2` (features read until `done=1`), then per move
//! `new`, `force`, the game's moves (`usermove` when the engine asked for it;
//! `setboard` for a non-standard start), `sd N` or `st S`, `go`, answered by
//! `move …` (coordinate or SAN), and `force` again so it stops thinking.

use std::path::Path;
use std::time::Duration;

use shakmaty::fen::Fen;
use shakmaty::{CastlingMode, Chess, EnPassantMode, Move};

use super::uci::{ChildTransport, Transport, HANDSHAKE_TIMEOUT};
use super::{legal_answer, Engine, EngineError, EngineMove, Limits, Score, SearchInfo};

/// A CECP engine.
pub struct CecpEngine<T: Transport = ChildTransport> {
    io: T,
    engine_name: String,
    usermove: bool,
    setboard: bool,
    limits: Limits,
}

impl CecpEngine<ChildTransport> {
    /// Starts `path --xboard` (GNU Chess) and runs the handshake.
    ///
    /// # Errors
    /// It cannot be started or fails the handshake.
    pub fn start(path: &Path, limits: Limits) -> Result<CecpEngine<ChildTransport>, EngineError> {
        let args: &[&str] = if path
            .file_name()
            .is_some_and(|n| n.to_string_lossy().contains("gnuchess"))
        {
            &["--xboard"]
        } else {
            &[]
        };
        CecpEngine::handshake(ChildTransport::spawn(path, args)?, limits)
    }
}

impl<T: Transport> CecpEngine<T> {
    /// Runs the handshake over a transport.
    ///
    /// # Errors
    /// No `feature … done=1` in time.
    pub fn handshake(mut io: T, limits: Limits) -> Result<CecpEngine<T>, EngineError> {
        io.send("xboard")?;
        io.send("protover 2")?;
        let (mut usermove, mut setboard, mut engine_name) = (false, false, io.name());
        let deadline = std::time::Instant::now() + HANDSHAKE_TIMEOUT;
        let mut pings = 0u32;
        loop {
            let l = recv_kicking(&mut io, deadline, "feature done=1", &mut pings)?;
            if !l.starts_with("feature") {
                continue;
            }
            for (k, v) in features(&l) {
                match k.as_str() {
                    "usermove" => usermove = v == "1",
                    "setboard" => setboard = v == "1",
                    "myname" => engine_name = v.clone(),
                    _ => {}
                }
                if k != "done" {
                    io.send(&format!("accepted {k}"))?;
                }
            }
            if l.contains("done=1") {
                break;
            }
        }
        Ok(CecpEngine {
            io,
            engine_name,
            usermove,
            setboard,
            limits,
        })
    }
}

/// The next line before `deadline`, sending `ping` every 200 ms of silence:
/// some engines (GNU Chess on a pipe) flush their output only when they read.
fn recv_kicking<T: Transport>(
    io: &mut T,
    deadline: std::time::Instant,
    waiting_for: &str,
    pings: &mut u32,
) -> Result<String, EngineError> {
    loop {
        // The deadline holds however much the engine prints meanwhile.
        if std::time::Instant::now() >= deadline {
            return Err(EngineError::Timeout {
                name: io.name(),
                waiting_for: waiting_for.to_string(),
                seconds: HANDSHAKE_TIMEOUT.as_secs_f64(),
            });
        }
        match io.recv(Duration::from_millis(200), waiting_for) {
            Ok(l) => return Ok(l),
            Err(EngineError::Timeout { .. }) if std::time::Instant::now() < deadline => {
                *pings += 1;
                io.send(&format!("ping {pings}"))?;
            }
            Err(e) => return Err(e.after(HANDSHAKE_TIMEOUT.as_secs_f64())),
        }
    }
}

/// `feature a=1 b="x y"` → pairs.
fn features(line: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut rest = line.trim_start_matches("feature").trim();
    while let Some(eq) = rest.find('=') {
        let key = rest[..eq].trim().to_string();
        let after = &rest[eq + 1..];
        let (value, tail) = if let Some(q) = after.strip_prefix('"') {
            let end = q.find('"').unwrap_or(q.len());
            (q[..end].to_string(), q.get(end + 1..).unwrap_or(""))
        } else {
            let end = after.find(' ').unwrap_or(after.len());
            (after[..end].to_string(), &after[end..])
        };
        out.push((key, value));
        rest = tail.trim();
    }
    out
}

impl<T: Transport> Engine for CecpEngine<T> {
    fn name(&self) -> String {
        self.engine_name.clone()
    }

    fn new_game(&mut self) -> Result<(), EngineError> {
        self.io.send("new")?;
        self.io.send("force")
    }

    fn best_move(
        &mut self,
        start: &Chess,
        moves: &[Move],
        limits: &Limits,
    ) -> Result<EngineMove, EngineError> {
        let pos = super::position_to_move(start, moves)?;
        let limits = limits.or(&self.limits);
        self.io.send("new")?;
        self.io.send("force")?;
        if *start != Chess::default() {
            if !self.setboard {
                return Err(EngineError::Protocol(format!(
                    "{} cannot set up a position (no setboard feature)",
                    self.engine_name
                )));
            }
            self.io.send(&format!(
                "setboard {}",
                Fen::from_position(start, EnPassantMode::Legal)
            ))?;
        }
        for m in moves {
            let u = m.to_uci(CastlingMode::Standard).to_string();
            self.io.send(&if self.usermove {
                format!("usermove {u}")
            } else {
                u
            })?;
        }
        // Time per move through the clock (GNU Chess ignores `st`): 40 moves
        // in a clock of 40 move-times; a depth limit through `sd` and GNU
        // Chess's `depth`, with a short clock for engines that ignore both.
        let timeout = match (limits.movetime_ms, limits.depth) {
            (Some(ms), _) => {
                let cs = (ms / 10).max(1) * 40;
                self.io.send("level 40 5 0")?;
                self.io.send(&format!("time {cs}"))?;
                self.io.send(&format!("otim {cs}"))?;
                (Duration::from_millis(ms) + Duration::from_secs(10)).min(super::SEARCH_TIME_CAP)
            }
            (None, d) => {
                let d = d.unwrap_or(4);
                self.io.send(&format!("sd {d}"))?;
                self.io.send(&format!("depth {d}"))?;
                // A short clock too, for engines that ignore depth commands.
                self.io.send("level 40 5 0")?;
                self.io.send("time 3000")?;
                self.io.send("otim 3000")?;
                super::uci::DEPTH_SEARCH_DEADLINE
            }
        };
        self.io.send("go")?;
        let deadline = std::time::Instant::now() + timeout;
        let mut pings = 0u32;
        loop {
            // Some engines (GNU Chess) flush their output only when they read:
            // a `ping` every 200 ms keeps the answer coming.
            let l = match self.io.recv(Duration::from_millis(200), "move") {
                Ok(l) => l,
                Err(EngineError::Timeout { .. }) if std::time::Instant::now() < deadline => {
                    pings += 1;
                    self.io.send(&format!("ping {pings}"))?;
                    continue;
                }
                Err(e) => return Err(e.after(timeout.as_secs_f64())),
            };
            if std::time::Instant::now() >= deadline {
                return Err(EngineError::Timeout {
                    name: self.engine_name.clone(),
                    waiting_for: "move".into(),
                    seconds: timeout.as_secs_f64(),
                });
            }
            let words: Vec<&str> = l.split_whitespace().collect();
            // `move e7e5` (CECP) or GNU Chess's `My move is : e7e5`.
            let answer = match words.as_slice() {
                ["move", m, ..] => Some(*m),
                ["My", "move", "is", ":", m, ..] => Some(*m),
                _ => None,
            };
            if let Some(a) = answer {
                self.io.send("force")?;
                let mv = legal_answer(&pos, a, &self.engine_name).or_else(|e| {
                    a.parse::<shakmaty::san::San>()
                        .ok()
                        .and_then(|s| s.to_move(&pos).ok())
                        .ok_or(e)
                })?;
                return Ok(EngineMove {
                    mv,
                    info: SearchInfo {
                        score: Score::Cp(0),
                        depth: limits.depth.unwrap_or(0),
                        nodes: 0,
                        time_ms: 0,
                    },
                });
            }
            if l.starts_with("Illegal move") || l.starts_with("Error") {
                return Err(EngineError::Protocol(format!(
                    "{} said {l:?}",
                    self.engine_name
                )));
            }
        }
    }
}
