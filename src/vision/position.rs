//! Layer 3: the chessboard. Remembers the previous position and infers the
//! move from the observed occupancy: the legal move whose resulting occupancy
//! matches. The piece a pawn promotes to cannot be seen from above, so it
//! comes from the caller (the opponent interface declares it; queen by default).

use shakmaty::{Chess, Move, Position, Role};

use super::board::Occupancy;

/// What one reading says about the human's move.
#[derive(Debug, Clone, PartialEq)]
pub enum Inference {
    /// The board still shows the previous position.
    NoChange,
    /// Exactly one legal move explains the change.
    Move(Move),
    /// Several legal moves explain it equally (never for a standard position:
    /// kept for completeness).
    Ambiguous(Vec<Move>),
    /// A change no legal move explains: an illegal move, a piece off its square,
    /// or a move in progress. "Redo your move."
    Illegal { changed_squares: usize },
}

/// Infers the move from the previous position and the observed occupancy.
/// `promotion` is the piece the opponent declared for a pawn reaching the last rank.
pub fn infer(previous: &Chess, observed: &Occupancy, promotion: Role) -> Inference {
    let before = Occupancy::from_board(previous.board());
    if *observed == before {
        return Inference::NoChange;
    }
    let mut matches: Vec<Move> = Vec::new();
    for m in previous.legal_moves() {
        let mut after = previous.clone();
        after.play_unchecked(m);
        if Occupancy::from_board(after.board()) == *observed {
            matches.push(m);
        }
    }
    // Promotions to different pieces look the same from above: keep the declared one.
    if matches.len() > 1 && matches.iter().all(|m| m.promotion().is_some()) {
        if let Some(m) = matches.iter().find(|m| m.promotion() == Some(promotion)) {
            return Inference::Move(*m);
        }
    }
    match matches.len() {
        0 => {
            let changed = (0..8)
                .flat_map(|r| (0..8).map(move |f| (r, f)))
                .filter(|(r, f)| before.0[*r][*f] != observed.0[*r][*f])
                .count();
            Inference::Illegal {
                changed_squares: changed,
            }
        }
        1 => Inference::Move(matches[0]),
        _ => Inference::Ambiguous(matches),
    }
}

/// Accepts a reading only after `needed` consecutive identical readings.
#[derive(Debug, Clone)]
pub struct Debounce {
    needed: usize,
    last: Option<Occupancy>,
    streak: usize,
}

impl Debounce {
    pub fn new(needed: usize) -> Debounce {
        Debounce {
            needed: needed.max(1),
            last: None,
            streak: 0,
        }
    }

    /// Feeds one reading (`None` for an occluded frame, which breaks the streak);
    /// returns the occupancy once it has been seen `needed` times in a row.
    pub fn feed(&mut self, reading: Option<Occupancy>) -> Option<Occupancy> {
        match reading {
            None => {
                self.last = None;
                self.streak = 0;
                None
            }
            Some(o) => {
                if self.last == Some(o) {
                    self.streak += 1;
                } else {
                    self.last = Some(o);
                    self.streak = 1;
                }
                (self.streak >= self.needed).then_some(o)
            }
        }
    }

    pub fn reset(&mut self) {
        self.last = None;
        self.streak = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shakmaty::{fen::Fen, CastlingMode};

    fn pos(fen: &str) -> Chess {
        fen.parse::<Fen>()
            .unwrap()
            .into_position(CastlingMode::Standard)
            .unwrap()
    }

    fn after(p: &Chess, uci: &str) -> Occupancy {
        let m = shakmaty::uci::UciMove::from_ascii(uci.as_bytes())
            .unwrap()
            .to_move(p)
            .unwrap();
        Occupancy::from_board(p.clone().play(m).unwrap().board())
    }

    fn inferred(p: &Chess, uci: &str, promo: Role) -> String {
        match infer(p, &after(p, uci), promo) {
            Inference::Move(m) => m.to_uci(CastlingMode::Standard).to_string(),
            other => format!("{other:?}"),
        }
    }

    #[test]
    fn every_kind_of_move_is_recovered() {
        let p = Chess::default();
        assert_eq!(inferred(&p, "e2e4", Role::Queen), "e2e4");
        assert_eq!(inferred(&p, "g1f3", Role::Queen), "g1f3");
        let castle = pos("r3k2r/pppqbppp/2npbn2/4p3/4P3/2NPBN2/PPPQBPPP/R3K2R w KQkq - 0 1");
        assert_eq!(inferred(&castle, "e1g1", Role::Queen), "e1g1");
        assert_eq!(inferred(&castle, "e1c1", Role::Queen), "e1c1");
        let ep = pos("rnbqkbnr/ppp1p1pp/8/3pPp2/8/8/PPPP1PPP/RNBQKBNR w KQkq f6 0 3");
        assert_eq!(inferred(&ep, "e5f6", Role::Queen), "e5f6");
        let promo = pos("1n2k3/P7/8/8/8/8/8/4K3 w - - 0 1");
        assert_eq!(inferred(&promo, "a7a8q", Role::Queen), "a7a8q");
        assert_eq!(inferred(&promo, "a7a8n", Role::Knight), "a7a8n");
        assert_eq!(inferred(&promo, "a7b8r", Role::Rook), "a7b8r");
    }

    #[test]
    fn no_change_and_illegal_are_results() {
        let p = Chess::default();
        assert_eq!(
            infer(&p, &Occupancy::from_board(p.board()), Role::Queen),
            Inference::NoChange
        );
        let mut o = Occupancy::from_board(p.board());
        o.0[1][4] = super::super::board::Cell::Empty;
        o.0[4][4] = super::super::board::Cell::Light; // e2-e5: not legal
        assert!(matches!(
            infer(&p, &o, Role::Queen),
            Inference::Illegal { changed_squares: 2 }
        ));
    }

    #[test]
    fn debounce_needs_consecutive_identical_readings() {
        let mut d = Debounce::new(3);
        let a = Occupancy::empty();
        let b = Occupancy::from_board(&shakmaty::Board::default());
        assert_eq!(d.feed(Some(a)), None);
        assert_eq!(d.feed(Some(a)), None);
        assert_eq!(d.feed(None), None);
        assert_eq!(d.feed(Some(a)), None);
        assert_eq!(d.feed(Some(b)), None);
        assert_eq!(d.feed(Some(b)), None);
        assert_eq!(d.feed(Some(b)), Some(b));
    }
}
