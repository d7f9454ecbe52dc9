//! A UCI client: any UCI engine as a child process (Stockfish: `/usr/games/stockfish`).
//!
//! The handshake `uci`/`uciok`, `setoption name N value V` for every option of
//! the spec, `isready`/`readyok`, `ucinewgame`, then per move
//! `position startpos|fen … moves …` and `go depth|movetime|nodes`, answered
//! by `bestmove` (promotion suffix included). Every wait has a timeout; a
//! crash, a hang or a move that is not legal is an error.

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::Duration;

use shakmaty::fen::Fen;
use shakmaty::{CastlingMode, Chess, EnPassantMode, Move};

use super::{legal_answer, Engine, EngineError, EngineMove, Limits, Score, SearchInfo};

/// A line-based conversation with an engine process (or a test double).
pub trait Transport {
    fn send(&mut self, line: &str) -> Result<(), EngineError>;
    /// The next line, or an error after `timeout`.
    fn recv(&mut self, timeout: Duration, waiting_for: &str) -> Result<String, EngineError>;
    fn name(&self) -> String;
}

/// The longest line an engine may print (Stockfish's longest `info` lines
/// are a few hundred bytes); a longer one is a protocol error, so an engine
/// that prints without newlines cannot fill the memory.
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// A child process speaking on stdin/stdout; a reader thread feeds a
/// channel with its lines (each at most [`MAX_LINE_BYTES`]).
pub struct ChildTransport {
    name: String,
    child: Child,
    stdin: ChildStdin,
    lines: Receiver<Result<String, String>>,
}

/// Reads lines of at most `max` bytes into `tx` until the end, an error or
/// an over-long line (reported, then the reader stops).
fn read_lines(stdout: impl std::io::Read, max: usize, tx: &mpsc::Sender<Result<String, String>>) {
    let mut r = BufReader::new(stdout);
    let mut buf = Vec::new();
    loop {
        buf.clear();
        match std::io::Read::take(&mut r, max as u64 + 1).read_until(b'\n', &mut buf) {
            Ok(0) | Err(_) => return,
            Ok(_) => {}
        }
        if buf.last() != Some(&b'\n') && buf.len() > max {
            let _ = tx.send(Err(format!(
                "printed a line longer than {} KiB",
                max / 1024
            )));
            return;
        }
        while matches!(buf.last(), Some(b'\n' | b'\r')) {
            buf.pop();
        }
        if tx
            .send(Ok(String::from_utf8_lossy(&buf).into_owned()))
            .is_err()
        {
            return;
        }
    }
}

impl ChildTransport {
    /// Starts `path` with `args`.
    ///
    /// # Errors
    /// The program cannot be started.
    pub fn spawn(path: &Path, args: &[&str]) -> Result<ChildTransport, EngineError> {
        let spawn_err = |message: String| EngineError::Spawn {
            path: path.display().to_string(),
            message,
        };
        let mut child = Command::new(path)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| spawn_err(e.to_string()))?;
        let stdin = child
            .stdin
            .take()
            .ok_or_else(|| spawn_err("no stdin".into()))?;
        let stdout = child
            .stdout
            .take()
            .ok_or_else(|| spawn_err("no stdout".into()))?;
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || read_lines(stdout, MAX_LINE_BYTES, &tx));
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        Ok(ChildTransport {
            name,
            child,
            stdin,
            lines: rx,
        })
    }
}

impl Transport for ChildTransport {
    fn send(&mut self, line: &str) -> Result<(), EngineError> {
        writeln!(self.stdin, "{line}")
            .and_then(|_| self.stdin.flush())
            .map_err(|_| EngineError::Died {
                name: self.name.clone(),
                waiting_for: format!("to accept {line:?}"),
            })
    }
    fn recv(&mut self, timeout: Duration, waiting_for: &str) -> Result<String, EngineError> {
        match self.lines.recv_timeout(timeout) {
            Ok(Ok(l)) => Ok(l),
            Ok(Err(why)) => Err(EngineError::Protocol(format!(
                "engine {} {why} while we waited for {waiting_for:?}",
                self.name
            ))),
            Err(RecvTimeoutError::Timeout) => Err(EngineError::Timeout {
                name: self.name.clone(),
                waiting_for: waiting_for.to_string(),
                seconds: timeout.as_secs_f64(),
            }),
            Err(RecvTimeoutError::Disconnected) => Err(EngineError::Died {
                name: self.name.clone(),
                waiting_for: waiting_for.to_string(),
            }),
        }
    }
    fn name(&self) -> String {
        self.name.clone()
    }
}

impl Drop for ChildTransport {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "quit");
        let _ = self.stdin.flush();
        std::thread::sleep(Duration::from_millis(20));
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// How long the handshake may take.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// A UCI engine.
pub struct UciEngine<T: Transport = ChildTransport> {
    io: T,
    engine_name: String,
    limits: Limits,
}

impl UciEngine<ChildTransport> {
    /// Starts a UCI engine and sets its options.
    ///
    /// # Errors
    /// It cannot be started or fails the handshake.
    pub fn start(
        path: &Path,
        options: &[(String, String)],
        limits: Limits,
    ) -> Result<UciEngine<ChildTransport>, EngineError> {
        UciEngine::handshake(ChildTransport::spawn(path, &[])?, options, limits)
    }
}

impl<T: Transport> UciEngine<T> {
    /// Runs the handshake over a transport.
    ///
    /// # Errors
    /// No `uciok`/`readyok` in time.
    pub fn handshake(
        mut io: T,
        options: &[(String, String)],
        limits: Limits,
    ) -> Result<UciEngine<T>, EngineError> {
        io.send("uci")?;
        let mut engine_name = io.name();
        let deadline = std::time::Instant::now() + HANDSHAKE_TIMEOUT;
        loop {
            let l = recv_before(&mut io, deadline, "uciok")?;
            if let Some(n) = l.strip_prefix("id name ") {
                engine_name = n.trim().to_string();
            }
            if l.trim() == "uciok" {
                break;
            }
        }
        for (k, v) in options {
            io.send(&format!("setoption name {k} value {v}"))?;
        }
        let mut e = UciEngine {
            io,
            engine_name,
            limits,
        };
        e.ready()?;
        Ok(e)
    }

    fn ready(&mut self) -> Result<(), EngineError> {
        self.io.send("isready")?;
        let deadline = std::time::Instant::now() + HANDSHAKE_TIMEOUT;
        loop {
            if recv_before(&mut self.io, deadline, "readyok")?.trim() == "readyok" {
                return Ok(());
            }
        }
    }
}

/// The next line, if it comes before `deadline` (one deadline for a whole
/// exchange, however many lines the engine prints meanwhile).
pub(crate) fn recv_before<T: Transport>(
    io: &mut T,
    deadline: std::time::Instant,
    waiting_for: &str,
) -> Result<String, EngineError> {
    let left = deadline.saturating_duration_since(std::time::Instant::now());
    if left.is_zero() {
        return Err(EngineError::Timeout {
            name: io.name(),
            waiting_for: waiting_for.to_string(),
            seconds: HANDSHAKE_TIMEOUT.as_secs_f64(),
        });
    }
    io.recv(left, waiting_for)
}

/// `position …` for a start position and moves.
pub fn position_command(start: &Chess, moves: &[Move]) -> String {
    let mut s = if *start == Chess::default() {
        "position startpos".to_string()
    } else {
        format!(
            "position fen {}",
            Fen::from_position(start, EnPassantMode::Legal)
        )
    };
    if !moves.is_empty() {
        s.push_str(" moves");
        for m in moves {
            s.push(' ');
            s.push_str(&m.to_uci(CastlingMode::Standard).to_string());
        }
    }
    s
}

/// What a search with no limits asks for: deterministic, and quick for
/// any real engine (Stockfish answers depth 8 in milliseconds).
pub const DEFAULT_DEPTH: u32 = 8;
/// Time past `movetime` an engine has to answer (process start-up, output).
pub const MOVETIME_MARGIN: Duration = Duration::from_secs(2);
/// The whole search by depth or nodes must end within this.
pub const DEPTH_SEARCH_DEADLINE: Duration = Duration::from_secs(30);
/// After `stop`, how long an engine has to name its move.
pub const STOP_GRACE: Duration = Duration::from_secs(1);

/// `go …` for limits (default: depth 8) and how long the whole search may
/// take before the engine is told `stop`.
pub fn go_command(l: &Limits) -> (String, Duration) {
    if let Some(ms) = l.movetime_ms {
        (
            format!("go movetime {ms}"),
            (Duration::from_millis(ms) + MOVETIME_MARGIN).min(super::SEARCH_TIME_CAP),
        )
    } else if let Some(n) = l.nodes {
        (format!("go nodes {n}"), DEPTH_SEARCH_DEADLINE)
    } else {
        (
            format!("go depth {}", l.depth.unwrap_or(DEFAULT_DEPTH)),
            DEPTH_SEARCH_DEADLINE,
        )
    }
}

impl<T: Transport> Engine for UciEngine<T> {
    fn name(&self) -> String {
        self.engine_name.clone()
    }

    fn new_game(&mut self) -> Result<(), EngineError> {
        self.io.send("ucinewgame")?;
        self.ready()
    }

    fn best_move(
        &mut self,
        start: &Chess,
        moves: &[Move],
        limits: &Limits,
    ) -> Result<EngineMove, EngineError> {
        let pos = super::position_to_move(start, moves)?;
        let limits = limits.or(&self.limits);
        self.io.send(&position_command(start, moves))?;
        let (go, timeout) = go_command(&limits);
        self.io.send(&go)?;
        let mut info = SearchInfo {
            score: Score::Cp(0),
            depth: 0,
            nodes: 0,
            time_ms: 0,
        };
        // One deadline for the whole search, however much the engine prints
        // meanwhile; then `stop`, and a short grace for its `bestmove`.
        let t0 = std::time::Instant::now();
        let mut deadline = t0 + timeout;
        let mut stopped = false;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let l = match self.io.recv(left, "bestmove") {
                Ok(l) => l,
                Err(EngineError::Timeout { .. }) if !stopped => {
                    self.io.send("stop")?;
                    stopped = true;
                    deadline = std::time::Instant::now() + STOP_GRACE;
                    continue;
                }
                Err(e) => return Err(e.after(t0.elapsed().as_secs_f64())),
            };
            let words: Vec<&str> = l.split_whitespace().collect();
            match words.first() {
                Some(&"info") => parse_info(&words, &mut info),
                Some(&"bestmove") => {
                    let answer = words.get(1).ok_or_else(|| {
                        EngineError::Protocol(format!("{l:?}: bestmove without a move"))
                    })?;
                    let mv = legal_answer(&pos, answer, &self.engine_name)?;
                    return Ok(EngineMove { mv, info });
                }
                _ => {}
            }
        }
    }
}

fn parse_info(words: &[&str], info: &mut SearchInfo) {
    let mut i = 1;
    while i + 1 < words.len() {
        match words[i] {
            "depth" => info.depth = words[i + 1].parse().unwrap_or(info.depth),
            "nodes" => info.nodes = words[i + 1].parse().unwrap_or(info.nodes),
            "time" => info.time_ms = words[i + 1].parse().unwrap_or(info.time_ms),
            "score" if i + 2 < words.len() => {
                if let Ok(v) = words[i + 2].parse() {
                    info.score = if words[i + 1] == "mate" {
                        Score::Mate(v)
                    } else {
                        Score::Cp(v)
                    };
                }
                i += 1;
            }
            _ => {}
        }
        i += 1;
    }
}
