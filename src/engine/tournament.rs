//! Engine matches: two engine specs play each other from varied openings with
//! alternating colours (`marineblue match`). Used to measure the built-in
//! engine's strength; an illegal or missing move forfeits the game and is counted.

use std::collections::HashMap;

use serde::Serialize;
use shakmaty::zobrist::Zobrist64;
use shakmaty::{Chess, Color, EnPassantMode, Move, Position};

use super::{EngineError, EngineSpec, Limits};

/// One game's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct GameResult {
    pub opening: usize,
    pub a_is_white: bool,
    /// "1-0", "0-1" or "1/2-1/2".
    pub result: String,
    pub reason: String,
    pub plies: usize,
}

/// A match's figures, from A's side.
#[derive(Debug, Clone, Serialize)]
pub struct MatchReport {
    pub a: String,
    pub b: String,
    pub games: usize,
    pub a_wins: usize,
    pub draws: usize,
    pub a_losses: usize,
    /// A's score, 0..1.
    pub a_score: f64,
    pub illegal_or_failed_moves: usize,
    pub results: Vec<GameResult>,
}

/// Plays `games` games between `a` and `b`, openings (start positions and
/// their first moves) cycling, colours alternating.
///
/// # Errors
/// An engine cannot be started.
pub fn play_match(
    a: &EngineSpec,
    b: &EngineSpec,
    games: usize,
    openings: &[(Chess, Vec<Move>)],
    max_plies: usize,
) -> Result<MatchReport, EngineError> {
    let mut ea = a.open()?;
    let mut eb = b.open()?;
    let (mut w, mut d, mut l, mut bad) = (0, 0, 0, 0);
    let mut results = Vec::with_capacity(games);
    for g in 0..games {
        let (start, opening) = &openings[(g / 2) % openings.len().max(1)];
        let a_white = g % 2 == 0;
        ea.new_game()?;
        eb.new_game()?;
        let mut pos = start.clone();
        let mut moves: Vec<Move> = Vec::new();
        let mut seen: HashMap<u64, u32> = HashMap::new();
        for m in opening {
            pos.play_unchecked(*m);
            moves.push(*m);
        }
        let (result, reason) = loop {
            let key = pos.zobrist_hash::<Zobrist64>(EnPassantMode::Legal).0;
            let n = seen.entry(key).or_insert(0);
            *n += 1;
            if *n >= 3 {
                break ("1/2-1/2", "threefold repetition".to_string());
            }
            if pos.is_checkmate() {
                break (
                    if pos.turn() == Color::White {
                        "0-1"
                    } else {
                        "1-0"
                    },
                    "checkmate".into(),
                );
            }
            if pos.is_stalemate() || pos.is_insufficient_material() || pos.halfmoves() >= 100 {
                break ("1/2-1/2", "draw".into());
            }
            if moves.len() >= max_plies {
                break ("1/2-1/2", "adjudicated at the ply cap".into());
            }
            let a_to_move = (pos.turn() == Color::White) == a_white;
            let engine = if a_to_move { &mut ea } else { &mut eb };
            match engine.best_move(start, &moves, &Limits::default()) {
                Ok(r) if pos.is_legal(r.mv) => {
                    pos.play_unchecked(r.mv);
                    moves.push(r.mv);
                }
                other => {
                    bad += 1;
                    let loser_white = pos.turn() == Color::White;
                    break (
                        if loser_white { "0-1" } else { "1-0" },
                        format!("forfeit: {:?}", other.map(|r| r.mv)),
                    );
                }
            }
        };
        let a_won = (result == "1-0" && a_white) || (result == "0-1" && !a_white);
        let a_lost = (result == "0-1" && a_white) || (result == "1-0" && !a_white);
        if a_won {
            w += 1;
        } else if a_lost {
            l += 1;
        } else {
            d += 1;
        }
        results.push(GameResult {
            opening: (g / 2) % openings.len().max(1),
            a_is_white: a_white,
            result: result.into(),
            reason,
            plies: moves.len(),
        });
    }
    Ok(MatchReport {
        a: ea.name(),
        b: eb.name(),
        games,
        a_wins: w,
        draws: d,
        a_losses: l,
        a_score: (w as f64 + 0.5 * d as f64) / games.max(1) as f64,
        illegal_or_failed_moves: bad,
        results,
    })
}
