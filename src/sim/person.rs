//! The simulated person across the board. It lives on the twin's side of
//! the seam: it looks at the board (the twin's ground truth stands in for
//! its eyes), remembers the game, picks its own moves (an engine, random
//! moves, or a PGN game's moves) and makes them with the twin's hand, on
//! its own clock — thinking first, castling in two touches, sometimes
//! resting a hand over the board or trying a move no rule allows. The game
//! loop is told neither what nor when; it sees the person's moves only
//! through the camera, and the person hears only what the loop says
//! ("your turn", "redo your move", "which piece?").

use rand::{Rng, SeedableRng};
use shakmaty::{Chess, Color, Move, Position, Role, Square};

use super::hand::HandJob;
use super::{frames, World};
use crate::engine::{builtin::Builtin, Engine, Limits};
use crate::game::HumanSpec;

/// How the simulated person behaves besides choosing moves.
#[derive(Debug, Clone, PartialEq)]
pub struct PersonPlan {
    /// Thinking time before each move, seconds (uniform in the range).
    pub think_s: [f64; 2],
    /// At this ply (1-based, of the whole game) the person thinks this long.
    pub long_think: Option<(usize, f64)>,
    /// At this ply the person first makes a move no rule allows, and puts it
    /// right only when told "redo your move".
    pub illegal_at: Option<usize>,
    /// At this ply the hand stays over the board this long after moving.
    pub linger: Option<(usize, f64)>,
    /// Castling as two separate touches (king, then rook after a pause, s).
    pub castling_pause_s: f64,
    /// At this ply the person first picks up one of its pieces, holds it a
    /// moment and puts it back (thinking with a piece in hand), then moves.
    pub touch_first: Option<usize>,
}

impl Default for PersonPlan {
    fn default() -> Self {
        PersonPlan {
            think_s: [0.5, 1.5],
            long_think: None,
            illegal_at: None,
            linger: None,
            castling_pause_s: 1.0,
            touch_first: None,
        }
    }
}

/// The person.
pub struct SimPerson {
    spec: HumanSpec,
    engine: Option<Box<dyn Engine>>,
    /// Plays once a PGN's moves stop fitting the game.
    fallback: Option<Box<dyn Engine>>,
    rng: rand_pcg::Pcg64,
    pub color: Color,
    start: Chess,
    /// The game as the person remembers it.
    moves: Vec<Move>,
    pos: Chess,
    pub plan: PersonPlan,
    /// The move it means to make this turn.
    intended: Option<Move>,
    /// After an illegal attempt: the piece moved, where it came from, and
    /// the move it will make once told to redo.
    illegal: Option<(usize, [f64; 2], Move)>,
    /// What the person heard and did, for tests and the GUI's log.
    pub log: Vec<String>,
}

impl SimPerson {
    /// A person playing `color` from `start` after `moves` (a resumed game).
    ///
    /// # Errors
    /// Its engine cannot start.
    pub fn new(
        spec: HumanSpec,
        color: Color,
        start: Chess,
        moves: &[Move],
        plan: PersonPlan,
        seed: u64,
    ) -> Result<SimPerson, crate::engine::EngineError> {
        let mut engine = match &spec {
            HumanSpec::Engine(s) => Some(s.open()?),
            _ => None,
        };
        if let Some(e) = engine.as_mut() {
            e.new_game()?;
        }
        let mut pos = start.clone();
        for m in moves {
            pos.play_unchecked(*m);
        }
        Ok(SimPerson {
            spec,
            engine,
            fallback: None,
            rng: rand_pcg::Pcg64::seed_from_u64(seed ^ 0x0048_554d_414e),
            color,
            start,
            moves: moves.to_vec(),
            pos,
            plan,
            intended: None,
            illegal: None,
            log: Vec::new(),
        })
    }

    /// Plies of the game the person knows of.
    pub fn plies(&self) -> usize {
        self.moves.len()
    }

    /// The moves of the game the person knows of.
    pub fn moves(&self) -> &[Move] {
        &self.moves
    }

    /// The position the person believes is on the board.
    pub fn position(&self) -> &Chess {
        &self.pos
    }

    /// The move it means to make this turn.
    pub fn intended(&self) -> Option<Move> {
        self.intended
    }

    /// The piece it promotes to this turn, if its move promotes.
    pub fn promotion(&self) -> Option<Role> {
        self.intended.and_then(|m| m.promotion())
    }

    /// Name for the records.
    pub fn name(&self) -> String {
        match (&self.engine, &self.spec) {
            (Some(e), _) => e.name(),
            (None, HumanSpec::Pgn(_)) => "human (from a PGN)".into(),
            (None, _) => "random mover".into(),
        }
    }

    /// "Your turn": the person looks at the board, works out the robot's
    /// move from what changed, chooses its own and starts making it.
    ///
    /// # Errors
    /// The board shows nothing a legal robot move explains, or the person
    /// has no move (its engine failed): it does not move.
    pub fn your_turn(&mut self, world: &mut World) -> Result<(), String> {
        self.catch_up(world)?;
        if self.pos.turn() != self.color {
            return Err("it is not my move".into());
        }
        let ply = self.moves.len() + 1;
        let mv = self.choose()?;
        self.intended = Some(mv);
        let think = match self.plan.long_think {
            Some((p, s)) if p == ply => s,
            _ => self.rng.random_range(
                self.plan.think_s[0]..=self.plan.think_s[1].max(self.plan.think_s[0]),
            ),
        };
        world.hand.push(HandJob::Wait { seconds: think });
        if self.plan.touch_first == Some(ply) {
            // A piece it will not move: lifted, held over its square, put back.
            let moving = mv.from();
            let touched = self
                .pos
                .board()
                .by_color(self.color)
                .into_iter()
                .find(|sq| Some(*sq) != moving)
                .and_then(|sq| Some((sq, world.piece_on(sq)?)));
            if let Some((sq, piece)) = touched {
                let c = frames::square_center_mm(
                    &world.scene,
                    u8::from(sq.file()),
                    u8::from(sq.rank()),
                );
                set_down(world, piece, c, 1.0);
                self.log.push(format!(
                    "ply {ply}: picked up the piece on {sq} and put it back"
                ));
            }
        }
        if self.plan.illegal_at == Some(ply) {
            if let Some((piece, home)) = illegal_attempt(&self.pos, world) {
                self.log
                    .push(format!("ply {ply}: tried a move no rule allows"));
                self.illegal = Some((piece, home, mv));
                return Ok(());
            }
        }
        self.make(world, mv, ply)
    }

    /// "Redo your move": an illegal attempt is put back and the intended
    /// move made; otherwise the person checks the board against its memory
    /// and, if it shows its move, leaves it (the loop will see it).
    pub fn redo(&mut self, world: &mut World) {
        self.log.push("heard: redo your move".into());
        if let Some((piece, home, mv)) = self.illegal.take() {
            set_down(world, piece, home, 0.5);
            let ply = self.moves.len() + 1;
            if let Err(e) = self.make(world, mv, ply) {
                self.log.push(format!("cannot redo: {e}"));
            }
        }
    }

    /// "Set the board up as the game stands" (`target`): the person looks
    /// at the board and puts each square right with the hand, as a person
    /// would: a piece that belongs on no square goes to a free graveyard
    /// slot of its colour; a square whose piece is missing, fallen or more
    /// than [`RESTORE_OFF_CENTRE_MM`] off its centre gets the nearest piece
    /// of that kind (set down with the person's own scatter).
    pub fn restore(&mut self, world: &mut World, target: &shakmaty::Board) {
        self.log
            .push("heard: set the board up as the game stands".into());
        let n = world.pieces.len();
        let kind = |w: &World, i: usize| {
            let p = w.pieces[i].piece;
            shakmaty::Piece {
                color: p.color,
                role: w.pieces[i].acting.unwrap_or(p.role),
            }
        };
        let centre = |w: &World, sq: Square| {
            frames::square_center_mm(&w.scene, u8::from(sq.file()), u8::from(sq.rank()))
        };
        let mut used = vec![false; n];
        let mut wanted = Vec::new();
        for (sq, p) in target.iter() {
            match world.piece_on(sq) {
                Some(i)
                    if kind(world, i) == p
                        && world.offset_from_square_mm(i, sq) <= RESTORE_OFF_CENTRE_MM =>
                {
                    used[i] = true;
                }
                _ => wanted.push((sq, p)),
            }
        }
        // Each wanted square takes the nearest piece of its kind not in place.
        let mut arrivals = Vec::new();
        for (sq, p) in wanted {
            let at = centre(world, sq);
            let nearest = (0..n)
                .filter(|&i| !used[i] && !world.pieces[i].held && kind(world, i) == p)
                .min_by(|&a, &b| {
                    let d = |i: usize| {
                        let (c, _) = world.piece_pose_mm(i);
                        (c[0] - at[0]).hypot(c[1] - at[1])
                    };
                    d(a).total_cmp(&d(b))
                });
            match nearest {
                Some(i) => {
                    used[i] = true;
                    arrivals.push((i, at));
                }
                None => self.log.push(format!("no {p:?} to put on {sq}")),
            }
        }
        // Pieces left on the board (standing or fallen) go off it first.
        let mut taken_slots: Vec<[f64; 2]> = Vec::new();
        for i in (0..n).filter(|&i| !used[i]) {
            if world.pieces[i].held {
                continue;
            }
            let (c, _) = world.piece_pose_mm(i);
            let on_board = match world.location(i) {
                super::Location::Square(_) => true,
                super::Location::KnockedOver => world.square_at_mm([c[0], c[1]]).is_some(),
                _ => false,
            };
            if !on_board {
                continue;
            }
            let color = world.pieces[i].piece.color;
            let free = world
                .scene
                .graveyard
                .grid(color)
                .slots_mm()
                .into_iter()
                .find(|slot| {
                    let clear = |p: [f64; 2]| (p[0] - slot[0]).hypot(p[1] - slot[1]) > 12.0;
                    (0..n).all(|j| {
                        let (c, _) = world.piece_pose_mm(j);
                        j == i || clear([c[0], c[1]])
                    }) && taken_slots.iter().all(|t| clear(*t))
                });
            match free {
                Some(slot) => {
                    taken_slots.push(slot);
                    set_down(world, i, slot, 0.3);
                }
                None => self
                    .log
                    .push(format!("no free graveyard slot for piece {i}")),
            }
        }
        for (i, at) in arrivals {
            set_down(world, i, at, 0.3);
        }
    }

    /// Starts making `mv` with the hand and remembers it as played.
    fn make(&mut self, world: &mut World, mv: Move, ply: usize) -> Result<(), String> {
        let jobs = world.hand_jobs_for(&mv).ok_or_else(|| {
            format!(
                "the pieces for {} are not where I expect them",
                mv.to_uci(shakmaty::CastlingMode::Standard)
            )
        })?;
        let castling = matches!(mv, Move::Castle { .. });
        for (i, j) in jobs.into_iter().enumerate() {
            if castling && i == 1 {
                // The king first, then the rook: two separate touches.
                world.hand.push(HandJob::Rest);
                world.hand.push(HandJob::Wait {
                    seconds: self.plan.castling_pause_s,
                });
            }
            world.hand.push(j);
        }
        if let Some((p, seconds)) = self.plan.linger {
            if p == ply {
                let c = frames::square_center_mm(&world.scene, 4, 3);
                world.hand.push(HandJob::Hover {
                    at_mm: [c[0], c[1], 70.0],
                    seconds,
                });
            }
        }
        self.pos.play_unchecked(mv);
        self.moves.push(mv);
        Ok(())
    }

    /// Looks at the board and books the robot's move if it shows one (the
    /// person at a twin served over a real port, who is not told).
    ///
    /// # Errors
    /// The board shows a change no legal robot move explains (yet).
    pub fn look(&mut self, world: &World) -> Result<(), String> {
        if self.pos.turn() == self.color {
            return Ok(());
        }
        self.catch_up(world)
    }

    /// Books the robot's move: the legal move from the remembered position
    /// that gives the board the person sees.
    fn catch_up(&mut self, world: &World) -> Result<(), String> {
        let seen = world.true_board();
        if *self.pos.board() == seen {
            return Ok(());
        }
        let found = self.pos.legal_moves().into_iter().find(|m| {
            let mut p = self.pos.clone();
            p.play_unchecked(*m);
            *p.board() == seen
        });
        match found {
            Some(m) => {
                self.pos.play_unchecked(m);
                self.moves.push(m);
                Ok(())
            }
            None => Err(format!(
                "the board ({seen}) shows no legal move from {} I remember",
                shakmaty::fen::Fen::from_position(&self.pos, shakmaty::EnPassantMode::Legal)
            )),
        }
    }

    fn choose(&mut self) -> Result<Move, String> {
        if let Some(e) = self.engine.as_mut() {
            return e
                .best_move(&self.start, &self.moves, &Limits::default())
                .map(|r| r.mv)
                .map_err(|e| e.to_string());
        }
        match &self.spec {
            HumanSpec::Pgn(pgn) => {
                if let Some(m) = pgn.get(self.moves.len()).filter(|m| self.pos.is_legal(**m)) {
                    return Ok(*m);
                }
                if self.fallback.is_none() {
                    self.log.push(
                        "the PGN's move does not fit this game (or it ended): playing on with the built-in engine".into(),
                    );
                    self.fallback = Some(Box::new(Builtin::new(Limits {
                        depth: Some(2),
                        ..Limits::default()
                    })));
                }
                let e = self.fallback.as_mut().ok_or("no fallback engine")?;
                e.best_move(&self.start, &self.moves, &Limits::default())
                    .map(|r| r.mv)
                    .map_err(|e| e.to_string())
            }
            _ => {
                let legal = self.pos.legal_moves();
                if legal.is_empty() {
                    return Err("no legal move".into());
                }
                Ok(legal[self.rng.random_range(0..legal.len())])
            }
        }
    }
}

/// The hand takes `piece` to `to_mm`, withdraws and waits `pause_s`.
/// A piece further than this from its square's centre is put right when
/// the person restores the board, mm (about where the camera stops seeing
/// it on its square).
pub const RESTORE_OFF_CENTRE_MM: f64 = 5.0;

fn set_down(world: &mut World, piece: usize, to_mm: [f64; 2], pause_s: f64) {
    world.hand.push(HandJob::Transfer {
        piece,
        to_mm,
        scatter: true,
    });
    world.hand.push(HandJob::Rest);
    world.hand.push(HandJob::Wait { seconds: pause_s });
}

/// Starts an illegal move: one of the side to move's pieces to an empty
/// square no legal move reaches. Returns the piece and its home (mm).
fn illegal_attempt(pos: &Chess, world: &mut World) -> Option<(usize, [f64; 2])> {
    let legal = pos.legal_moves();
    let board = pos.board();
    for from in board.by_color(pos.turn()) {
        for to in Square::ALL {
            if board.piece_at(to).is_some()
                || legal.iter().any(|m| m.from() == Some(from) && m.to() == to)
            {
                continue;
            }
            let piece = world.piece_on(from)?;
            let sq = |s: Square| {
                frames::square_center_mm(&world.scene, u8::from(s.file()), u8::from(s.rank()))
            };
            let (home, dest) = (sq(from), sq(to));
            world.hand.push(HandJob::Transfer {
                piece,
                to_mm: dest,
                scatter: true,
            });
            return Some((piece, home));
        }
    }
    None
}
