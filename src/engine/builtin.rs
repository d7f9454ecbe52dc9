//! The built-in engine: iterative deepening, principal-variation search with
//! a transposition table, quiescence search over captures and promotions,
//! move ordering (hash move, MVV-LVA, two killers per ply, history), check
//! extension, mate scores and draw detection (repetition, fifty moves,
//! insufficient material). Evaluation: material plus piece-square tables,
//! tapered between middlegame and endgame by remaining material.
//!
//! Deterministic for a fixed depth or node limit; `movetime` adds a wall-clock
//! stop (the only way a time limit can work).

use std::time::Instant;

use shakmaty::zobrist::Zobrist64;
use shakmaty::{Chess, Color, EnPassantMode, Move, Position, Role};

use super::{Engine, EngineError, EngineMove, Limits, Score, SearchInfo};

const INF: i32 = 32_000;
const MATE: i32 = 31_000;
const MAX_PLY: usize = 96;

/// Middlegame / endgame material, centipawns.
const MG_VALUE: [i32; 6] = [82, 337, 365, 477, 1025, 0];
const EG_VALUE: [i32; 6] = [94, 281, 297, 512, 936, 0];
const PHASE: [i32; 6] = [0, 1, 1, 2, 4, 0];

// Piece-square tables from White's side, a8..h8 first row (rank 8) down to rank 1.
#[rustfmt::skip]
const PAWN: [i32; 64] = [
     0,  0,  0,  0,  0,  0,  0,  0,
    50, 50, 50, 50, 50, 50, 50, 50,
    10, 10, 20, 30, 30, 20, 10, 10,
     5,  5, 10, 25, 25, 10,  5,  5,
     0,  0,  0, 20, 20,  0,  0,  0,
     5, -5,-10,  0,  0,-10, -5,  5,
     5, 10, 10,-20,-20, 10, 10,  5,
     0,  0,  0,  0,  0,  0,  0,  0,
];
#[rustfmt::skip]
const PAWN_EG: [i32; 64] = [
     0,  0,  0,  0,  0,  0,  0,  0,
    80, 80, 80, 80, 80, 80, 80, 80,
    50, 50, 50, 50, 50, 50, 50, 50,
    30, 30, 30, 30, 30, 30, 30, 30,
    15, 15, 15, 15, 15, 15, 15, 15,
     5,  5,  5,  5,  5,  5,  5,  5,
     0,  0,  0,  0,  0,  0,  0,  0,
     0,  0,  0,  0,  0,  0,  0,  0,
];
#[rustfmt::skip]
const KNIGHT: [i32; 64] = [
    -50,-40,-30,-30,-30,-30,-40,-50,
    -40,-20,  0,  0,  0,  0,-20,-40,
    -30,  0, 10, 15, 15, 10,  0,-30,
    -30,  5, 15, 20, 20, 15,  5,-30,
    -30,  0, 15, 20, 20, 15,  0,-30,
    -30,  5, 10, 15, 15, 10,  5,-30,
    -40,-20,  0,  5,  5,  0,-20,-40,
    -50,-40,-30,-30,-30,-30,-40,-50,
];
#[rustfmt::skip]
const BISHOP: [i32; 64] = [
    -20,-10,-10,-10,-10,-10,-10,-20,
    -10,  0,  0,  0,  0,  0,  0,-10,
    -10,  0,  5, 10, 10,  5,  0,-10,
    -10,  5,  5, 10, 10,  5,  5,-10,
    -10,  0, 10, 10, 10, 10,  0,-10,
    -10, 10, 10, 10, 10, 10, 10,-10,
    -10,  5,  0,  0,  0,  0,  5,-10,
    -20,-10,-10,-10,-10,-10,-10,-20,
];
#[rustfmt::skip]
const ROOK: [i32; 64] = [
      0,  0,  0,  0,  0,  0,  0,  0,
      5, 10, 10, 10, 10, 10, 10,  5,
     -5,  0,  0,  0,  0,  0,  0, -5,
     -5,  0,  0,  0,  0,  0,  0, -5,
     -5,  0,  0,  0,  0,  0,  0, -5,
     -5,  0,  0,  0,  0,  0,  0, -5,
     -5,  0,  0,  0,  0,  0,  0, -5,
      0,  0,  0,  5,  5,  0,  0,  0,
];
#[rustfmt::skip]
const QUEEN: [i32; 64] = [
    -20,-10,-10, -5, -5,-10,-10,-20,
    -10,  0,  0,  0,  0,  0,  0,-10,
    -10,  0,  5,  5,  5,  5,  0,-10,
     -5,  0,  5,  5,  5,  5,  0, -5,
      0,  0,  5,  5,  5,  5,  0, -5,
    -10,  5,  5,  5,  5,  5,  0,-10,
    -10,  0,  5,  0,  0,  0,  0,-10,
    -20,-10,-10, -5, -5,-10,-10,-20,
];
#[rustfmt::skip]
const KING_MG: [i32; 64] = [
    -30,-40,-40,-50,-50,-40,-40,-30,
    -30,-40,-40,-50,-50,-40,-40,-30,
    -30,-40,-40,-50,-50,-40,-40,-30,
    -30,-40,-40,-50,-50,-40,-40,-30,
    -20,-30,-30,-40,-40,-30,-30,-20,
    -10,-20,-20,-20,-20,-20,-20,-10,
     20, 20,  0,  0,  0,  0, 20, 20,
     20, 30, 10,  0,  0, 10, 30, 20,
];
#[rustfmt::skip]
const KING_EG: [i32; 64] = [
    -50,-40,-30,-20,-20,-30,-40,-50,
    -30,-20,-10,  0,  0,-10,-20,-30,
    -30,-10, 20, 30, 30, 20,-10,-30,
    -30,-10, 30, 40, 40, 30,-10,-30,
    -30,-10, 30, 40, 40, 30,-10,-30,
    -30,-10, 20, 30, 30, 20,-10,-30,
    -30,-30,  0,  0,  0,  0,-30,-30,
    -50,-30,-30,-30,-30,-30,-30,-50,
];

fn pst(role: Role, eg: bool) -> &'static [i32; 64] {
    match (role, eg) {
        (Role::Pawn, false) => &PAWN,
        (Role::Pawn, true) => &PAWN_EG,
        (Role::Knight, _) => &KNIGHT,
        (Role::Bishop, _) => &BISHOP,
        (Role::Rook, _) => &ROOK,
        (Role::Queen, _) => &QUEEN,
        (Role::King, false) => &KING_MG,
        (Role::King, true) => &KING_EG,
    }
}

/// Static evaluation from the side to move's point of view, centipawns.
pub fn evaluate(pos: &Chess) -> i32 {
    let (mut mg, mut eg, mut phase) = (0, 0, 0);
    for (sq, p) in pos.board().iter() {
        let r = p.role as usize - 1;
        // Tables are written rank 8 first from White's side.
        let idx = match p.color {
            Color::White => (7 - u32::from(sq.rank()) as usize) * 8 + u32::from(sq.file()) as usize,
            Color::Black => u32::from(sq.rank()) as usize * 8 + u32::from(sq.file()) as usize,
        };
        let s = if p.color == Color::White { 1 } else { -1 };
        mg += s * (MG_VALUE[r] + pst(p.role, false)[idx]);
        eg += s * (EG_VALUE[r] + pst(p.role, true)[idx]);
        phase += PHASE[r];
    }
    let phase = phase.min(24);
    let score = (mg * phase + eg * (24 - phase)) / 24;
    if pos.turn() == Color::White {
        score
    } else {
        -score
    }
}

#[derive(Clone, Copy, Default)]
struct TtEntry {
    key: u64,
    depth: i8,
    score: i32,
    bound: u8, // 0 exact, 1 lower, 2 upper
    mv: Option<Move>,
}

/// The built-in engine.
pub struct Builtin {
    /// Default limits when a search is asked for without any.
    pub default_limits: Limits,
    tt: Vec<TtEntry>,
    killers: [[Option<Move>; 2]; MAX_PLY],
    history: Vec<i32>,
    nodes: u64,
    stop: bool,
    deadline: Option<Instant>,
    node_limit: Option<u64>,
    path: Vec<u64>,
}

impl Builtin {
    /// An engine with a transposition table of 2^18 entries.
    pub fn new(default_limits: Limits) -> Builtin {
        Builtin {
            default_limits,
            tt: vec![TtEntry::default(); 1 << 18],
            killers: [[None; 2]; MAX_PLY],
            history: vec![0; 64 * 64],
            nodes: 0,
            stop: false,
            deadline: None,
            node_limit: None,
            path: Vec::with_capacity(512),
        }
    }

    fn hash(pos: &Chess) -> u64 {
        pos.zobrist_hash::<Zobrist64>(EnPassantMode::Legal).0
    }

    fn check_stop(&mut self) {
        if self.nodes & 1023 == 0 {
            if let Some(d) = self.deadline {
                if Instant::now() >= d {
                    self.stop = true;
                }
            }
        }
        if self.node_limit.is_some_and(|n| self.nodes >= n) {
            self.stop = true;
        }
    }

    fn order(&self, moves: &mut [Move], tt_move: Option<Move>, ply: usize) {
        let value = |r: Role| MG_VALUE[r as usize - 1];
        moves.sort_by_cached_key(|m| {
            let mut k = 0i32;
            if Some(*m) == tt_move {
                k -= 1_000_000;
            }
            if let Some(v) = m.capture() {
                k -= 100_000 + 10 * value(v) - value(m.role());
            } else if ply < MAX_PLY && self.killers[ply].contains(&Some(*m)) {
                k -= 50_000;
            } else {
                k -= self.history[from_to(m)];
            }
            if m.promotion() == Some(Role::Queen) {
                k -= 90_000;
            }
            k
        });
    }

    fn quiesce(&mut self, pos: &Chess, mut alpha: i32, beta: i32, ply: usize) -> i32 {
        self.nodes += 1;
        self.check_stop();
        if self.stop {
            return 0;
        }
        let in_check = pos.is_check();
        if !in_check {
            let stand = evaluate(pos);
            if stand >= beta {
                return stand;
            }
            alpha = alpha.max(stand);
        }
        let mut moves = if in_check {
            pos.legal_moves()
        } else {
            pos.capture_moves()
        };
        if !in_check {
            moves.retain(|m| m.is_capture() || m.promotion().is_some());
        }
        if moves.is_empty() && in_check {
            return -MATE + ply as i32;
        }
        self.order(&mut moves, None, MAX_PLY);
        for m in moves {
            let mut next = pos.clone();
            next.play_unchecked(m);
            let s = -self.quiesce(&next, -beta, -alpha, ply + 1);
            if self.stop {
                return 0;
            }
            if s >= beta {
                return s;
            }
            alpha = alpha.max(s);
        }
        alpha
    }

    fn is_repetition(&self, key: u64, halfmoves: u32) -> bool {
        let n = self.path.len();
        let back = (halfmoves as usize).min(n);
        self.path[n - back..]
            .iter()
            .rev()
            .skip(1)
            .step_by(2)
            .any(|k| *k == key)
    }

    fn search(&mut self, pos: &Chess, depth: i32, mut alpha: i32, beta: i32, ply: usize) -> i32 {
        self.nodes += 1;
        self.check_stop();
        if self.stop {
            return 0;
        }
        let key = Self::hash(pos);
        if ply > 0
            && (pos.halfmoves() >= 100
                || pos.is_insufficient_material()
                || self.is_repetition(key, pos.halfmoves()))
        {
            return 0;
        }
        let in_check = pos.is_check();
        let depth = if in_check { depth + 1 } else { depth };
        if depth <= 0 || ply >= MAX_PLY - 1 {
            return self.quiesce(pos, alpha, beta, ply);
        }
        let slot = (key as usize) & (self.tt.len() - 1);
        let e = self.tt[slot];
        let tt_move = (e.key == key).then_some(e.mv).flatten();
        if ply > 0 && e.key == key && e.depth as i32 >= depth {
            let s = from_tt(e.score, ply);
            match e.bound {
                0 => return s,
                1 if s >= beta => return s,
                2 if s <= alpha => return s,
                _ => {}
            }
        }
        let mut moves = pos.legal_moves();
        if moves.is_empty() {
            return if in_check { -MATE + ply as i32 } else { 0 };
        }
        self.order(&mut moves, tt_move, ply);
        let alpha0 = alpha;
        let mut best = -INF;
        let mut best_move = None;
        self.path.push(key);
        for (i, m) in moves.iter().enumerate() {
            let mut next = pos.clone();
            next.play_unchecked(*m);
            let s = if i == 0 {
                -self.search(&next, depth - 1, -beta, -alpha, ply + 1)
            } else {
                let z = -self.search(&next, depth - 1, -alpha - 1, -alpha, ply + 1);
                if z > alpha && z < beta {
                    -self.search(&next, depth - 1, -beta, -alpha, ply + 1)
                } else {
                    z
                }
            };
            if self.stop {
                self.path.pop();
                return 0;
            }
            if s > best {
                best = s;
                best_move = Some(*m);
            }
            if s > alpha {
                alpha = s;
            }
            if alpha >= beta {
                if !m.is_capture() && ply < MAX_PLY {
                    if self.killers[ply][0] != Some(*m) {
                        self.killers[ply][1] = self.killers[ply][0];
                        self.killers[ply][0] = Some(*m);
                    }
                    self.history[from_to(m)] += depth * depth;
                }
                break;
            }
        }
        self.path.pop();
        let bound = if best <= alpha0 {
            2
        } else if best >= beta {
            1
        } else {
            0
        };
        self.tt[slot] = TtEntry {
            key,
            depth: depth.min(127) as i8,
            score: to_tt(best, ply),
            bound,
            mv: best_move,
        };
        best
    }
}

fn from_to(m: &Move) -> usize {
    let f = m.from().map_or(0, |s| u32::from(s) as usize);
    f * 64 + u32::from(m.to()) as usize
}

fn to_tt(s: i32, ply: usize) -> i32 {
    if s > MATE - 1000 {
        s + ply as i32
    } else if s < -MATE + 1000 {
        s - ply as i32
    } else {
        s
    }
}

fn from_tt(s: i32, ply: usize) -> i32 {
    if s > MATE - 1000 {
        s - ply as i32
    } else if s < -MATE + 1000 {
        s + ply as i32
    } else {
        s
    }
}

impl Engine for Builtin {
    fn name(&self) -> String {
        "marineblue builtin".into()
    }

    fn new_game(&mut self) -> Result<(), EngineError> {
        self.tt.iter_mut().for_each(|e| *e = TtEntry::default());
        self.history.iter_mut().for_each(|h| *h = 0);
        Ok(())
    }

    fn best_move(
        &mut self,
        start: &Chess,
        moves: &[Move],
        limits: &Limits,
    ) -> Result<EngineMove, EngineError> {
        let t0 = Instant::now();
        let limits = limits.or(&self.default_limits);
        let mut pos = start.clone();
        self.path.clear();
        for m in moves {
            if !pos.is_legal(*m) {
                return Err(EngineError::Protocol(format!(
                    "illegal move in the game history: {m:?}"
                )));
            }
            self.path.push(Self::hash(&pos));
            pos.play_unchecked(*m);
        }
        let legal = pos.legal_moves();
        let Some(first) = legal.first().copied() else {
            return Err(EngineError::NoMove);
        };
        self.nodes = 0;
        self.stop = false;
        // A search given by depth or nodes is deterministic; the hard cap
        // only stops one that would otherwise run for minutes.
        let cap = t0 + super::SEARCH_TIME_CAP;
        self.deadline = Some(limits.movetime_ms.map_or(cap, |ms| {
            (t0 + std::time::Duration::from_millis(ms)).min(cap)
        }));
        self.node_limit = limits.nodes;
        self.killers = [[None; 2]; MAX_PLY];
        let max_depth =
            limits
                .depth
                .unwrap_or(if limits.movetime_ms.is_some() || limits.nodes.is_some() {
                    64
                } else {
                    4
                });
        let mut best = (first, 0, 0);
        for d in 1..=max_depth as i32 {
            let s = self.search(&pos, d, -INF, INF, 0);
            if self.stop && d > 1 {
                break;
            }
            let key = Self::hash(&pos);
            let e = self.tt[(key as usize) & (self.tt.len() - 1)];
            if let Some(m) = (e.key == key).then_some(e.mv).flatten() {
                if legal.contains(&m) {
                    best = (m, s, d as u32);
                }
            }
            if self.stop || s.abs() > MATE - 1000 {
                break;
            }
        }
        let (mv, s, depth) = best;
        let score = if s > MATE - 1000 {
            Score::Mate((MATE - s + 1) / 2)
        } else if s < -MATE + 1000 {
            Score::Mate(-(MATE + s + 1) / 2)
        } else {
            Score::Cp(s)
        };
        Ok(EngineMove {
            mv,
            info: SearchInfo {
                score,
                depth,
                nodes: self.nodes,
                time_ms: t0.elapsed().as_millis() as u64,
            },
        })
    }
}
