//! `marineblue uci`: the built-in engine as a UCI engine on stdin/stdout, so
//! it works in any chess GUI or match runner.

use std::io::{BufRead, Write};

use shakmaty::fen::Fen;
use shakmaty::{CastlingMode, Chess, Move, Position};

use super::builtin::Builtin;
use super::{Engine, Limits, Score};

/// Serves UCI until `quit` or end of input.
///
/// # Errors
/// Only I/O errors on the output.
pub fn serve(input: impl BufRead, mut out: impl Write) -> std::io::Result<()> {
    let mut engine = Builtin::new(Limits {
        depth: Some(6),
        ..Limits::default()
    });
    let mut start = Chess::default();
    let mut moves: Vec<Move> = Vec::new();
    for line in input.lines() {
        let line = line?;
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.first().copied() {
            Some("uci") => {
                writeln!(out, "id name marineblue builtin")?;
                writeln!(out, "id author the marineblue developers")?;
                writeln!(out, "uciok")?;
            }
            Some("isready") => writeln!(out, "readyok")?,
            Some("ucinewgame") => {
                let _ = engine.new_game();
            }
            Some("position") => match parse_position(&words[1..]) {
                Ok((s, m)) => {
                    start = s;
                    moves = m;
                }
                Err(e) => writeln!(out, "info string bad position: {e}")?,
            },
            Some("go") => {
                let limits = parse_go(&words[1..], &start, &moves);
                match engine.best_move(&start, &moves, &limits) {
                    Ok(r) => {
                        let score = match r.info.score {
                            Score::Cp(c) => format!("cp {c}"),
                            Score::Mate(m) => format!("mate {m}"),
                        };
                        writeln!(
                            out,
                            "info depth {} score {score} nodes {} time {}",
                            r.info.depth, r.info.nodes, r.info.time_ms
                        )?;
                        writeln!(out, "bestmove {}", r.mv.to_uci(CastlingMode::Standard))?;
                    }
                    Err(_) => writeln!(out, "bestmove 0000")?,
                }
            }
            Some("quit") => break,
            _ => {}
        }
        out.flush()?;
    }
    Ok(())
}

fn parse_position(w: &[&str]) -> Result<(Chess, Vec<Move>), String> {
    let (mut pos, rest) = match w.first().copied() {
        Some("startpos") => (Chess::default(), &w[1..]),
        Some("fen") => {
            let n = w.iter().position(|x| *x == "moves").unwrap_or(w.len());
            let fen: Fen = w[1..n].join(" ").parse().map_err(|e| format!("{e}"))?;
            (
                fen.into_position(CastlingMode::Standard)
                    .map_err(|e| format!("{e}"))?,
                &w[n..],
            )
        }
        _ => return Err("expected startpos or fen".into()),
    };
    let start = pos.clone();
    let mut moves = Vec::new();
    if rest.first() == Some(&"moves") {
        for u in &rest[1..] {
            let m = shakmaty::uci::UciMove::from_ascii(u.as_bytes())
                .map_err(|e| format!("{u}: {e}"))?
                .to_move(&pos)
                .map_err(|e| format!("{u}: {e}"))?;
            pos.play_unchecked(m);
            moves.push(m);
        }
    }
    Ok((start, moves))
}

fn parse_go(w: &[&str], start: &Chess, moves: &[Move]) -> Limits {
    let mut l = Limits::default();
    let num = |i: usize| w.get(i + 1).and_then(|v| v.parse::<u64>().ok());
    let mut pos = start.clone();
    for m in moves {
        pos.play_unchecked(*m);
    }
    let (mut time, mut inc) = (None, 0u64);
    for (i, k) in w.iter().enumerate() {
        match *k {
            "depth" => l.depth = num(i).map(|d| d.clamp(1, 64) as u32),
            "movetime" => l.movetime_ms = num(i),
            "nodes" => l.nodes = num(i),
            "wtime" if pos.turn().is_white() => time = num(i),
            "btime" if pos.turn().is_black() => time = num(i),
            "winc" if pos.turn().is_white() => inc = num(i).unwrap_or(0),
            "binc" if pos.turn().is_black() => inc = num(i).unwrap_or(0),
            _ => {}
        }
    }
    if l.is_empty() {
        if let Some(t) = time {
            l.movetime_ms = Some((t / 30 + inc * 3 / 4).clamp(10, t.saturating_sub(50).max(10)));
        }
    }
    l
}
