//! Verify and correct: after the robot's move a fresh, stable reading must
//! show the expected occupancy, else the misplaced piece is re-grasped
//! (through the safety guard) up to [`MAX_RETRIES`] times.

use shakmaty::{Chess, Color, Move, Position};

use super::{safety, Game};
use crate::vision::board::Occupancy;

/// Re-grasp attempts after a failed verification.
pub const MAX_RETRIES: u32 = 2;

/// A piece the camera sees farther than this from its square's centre,
/// where the robot set it down, is re-grasped and set down again, mm (the
/// camera locates a piece to a few tenths of a millimetre).
pub const PLACE_TOLERANCE_MM: f64 = 3.0;

/// The transfer that puts right what the camera sees, re-planned from it:
/// - a piece where none should be and one missing of its colour: from the
///   one square to the other;
/// - only a piece where none should be, of the colour the robot's capture
///   took (`victim`: the piece and the graveyard slot it was meant for):
///   the victim was pushed, not taken; it goes to its slot;
/// - only a piece missing: it stands off its square's centre (the camera
///   locates it within reach of its square); it is re-grasped there and set
///   down on its square.
///
/// `None` when the difference is anything else.
fn correction(
    after: &Chess,
    expected: &Occupancy,
    seen: &Occupancy,
    victim: Option<(shakmaty::Piece, usize)>,
) -> Option<crate::robot::planner::Transfer> {
    use crate::robot::planner::{Place, Transfer};
    use crate::vision::board::Cell;
    let mut extra = Vec::new();
    let mut missing = Vec::new();
    for r in 0..8 {
        for f in 0..8 {
            let (e, s) = (expected.0[r][f], seen.0[r][f]);
            if e != s {
                let sq = shakmaty::Square::from_coords(
                    shakmaty::File::new(f as u32),
                    shakmaty::Rank::new(r as u32),
                );
                if e == Cell::Empty {
                    extra.push((sq, s));
                } else {
                    missing.push((sq, e));
                }
            }
        }
    }
    match (extra.as_slice(), missing.as_slice()) {
        ([(from, c1)], [(to, c2)]) if c1 == c2 => {
            let role = after.board().piece_at(*to)?.role;
            Some(Transfer {
                from: Place::Square(*from),
                to: Place::Square(*to),
                role,
            })
        }
        ([(from, c)], []) => {
            let (piece, slot) = victim?;
            (Cell::of(piece.color) == *c).then_some(Transfer {
                from: Place::Square(*from),
                to: Place::Graveyard {
                    color: piece.color,
                    slot,
                },
                role: piece.role,
            })
        }
        ([], [(sq, _)]) => Some(Transfer {
            from: Place::Square(*sq),
            to: Place::Square(*sq),
            role: after.board().piece_at(*sq)?.role,
        }),
        _ => None,
    }
}

impl Game {
    /// Checks the robot's move with the camera; re-grasps and re-places a
    /// misplaced piece up to [`MAX_RETRIES`] times. Returns the retries made.
    ///
    /// `victim`: what the robot's move captured and the graveyard slot it
    /// went to (a correction may have to take it there). `placed`: the
    /// square the robot set its piece down on; standing farther than
    /// [`PLACE_TOLERANCE_MM`] off its centre in the camera's frame, the
    /// piece is re-grasped and set down again (a retry too).
    pub(super) fn verify(
        &mut self,
        ply: usize,
        after: &Chess,
        expected: &Occupancy,
        victim: Option<(shakmaty::Piece, usize)>,
        placed: Option<shakmaty::Square>,
    ) -> u32 {
        let mut retries = 0;
        loop {
            match self.lp.stable_reading() {
                Ok(o) if o == *expected => {
                    // Where the frame that confirmed it shows the pieces.
                    let seen = match placed {
                        Some(_) if retries < MAX_RETRIES => self.lp.locate_pieces(after.board()),
                        _ => Vec::new(),
                    };
                    let off = placed
                        .and_then(|sq| {
                            let (_, [x, y]) = seen.iter().find(|(s, _)| *s == sq)?;
                            Some((sq, x.hypot(*y)))
                        })
                        .filter(|(_, off)| *off > PLACE_TOLERANCE_MM);
                    if let Some((sq, off)) = off {
                        retries += 1;
                        let why = format!(
                            "the camera sees the piece on {sq} {off:.1} mm off its square's \
                             centre (more than {PLACE_TOLERANCE_MM} mm); setting it down again"
                        );
                        match self.faults.last_mut() {
                            // One fault a move, as for the other corrections.
                            Some(f) if retries > 1 => f.message = why,
                            _ => self.fault(ply, "verify", why, false),
                        }
                        // A stand-in is grasped as what it physically is.
                        let Some(role) =
                            self.arm.graves.physical(after.board(), sq).map(|p| p.role)
                        else {
                            return retries;
                        };
                        use crate::robot::planner::{Place, Transfer};
                        let t = Transfer {
                            from: Place::Square(sq),
                            to: Place::Square(sq),
                            role,
                        };
                        if !self.correct(t, after.board(), seen) {
                            self.board_to_restore = Some(o);
                            return retries;
                        }
                        continue;
                    }
                    if retries > 0 {
                        if let Some(f) = self.faults.last_mut() {
                            f.recovered = true;
                        }
                    }
                    return retries;
                }
                Ok(o) if retries < MAX_RETRIES => {
                    // Re-grasp and re-place: the piece vision sees where none
                    // should be goes to the square that should hold it.
                    retries += 1;
                    if retries == 1 {
                        self.fault(
                            ply,
                            "verify",
                            format!(
                                "the camera sees {} after the robot's move, expected {}; correcting",
                                o.field(),
                                expected.field()
                            ),
                            false,
                        );
                    }
                    let Some(mut t) = correction(after, expected, &o, victim) else {
                        self.board_to_restore = Some(o);
                        return retries;
                    };
                    use crate::robot::planner::Place;
                    // The board as it stands now: the stray piece where the
                    // camera sees one.
                    let mut now = after.board().clone();
                    match (t.from, t.to) {
                        (Place::Square(from), Place::Square(to)) => {
                            // A stand-in is grasped as what it physically is.
                            if let Some(p) = self.arm.graves.physical(after.board(), to) {
                                t.role = p.role;
                            }
                            if let Some(piece) = now.remove_piece_at(to) {
                                now.set_piece_at(from, piece);
                            }
                        }
                        (Place::Square(from), _) => {
                            if let Some((piece, _)) = victim {
                                now.set_piece_at(from, piece);
                            }
                        }
                        _ => {}
                    }
                    // Where the stray piece stands, as the camera sees it.
                    let seen = self.lp.locate_pieces(&now);
                    if !self.correct(t, &now, seen) {
                        self.board_to_restore = Some(o);
                        return retries;
                    }
                }
                Ok(o) => {
                    self.vision_mismatches += 1;
                    self.board_to_restore = Some(o);
                    if let Some(f) = self.faults.last_mut() {
                        f.message = format!(
                            "after {retries} corrections the camera still sees {}, expected {}",
                            o.field(),
                            expected.field()
                        );
                    }
                    return retries;
                }
                Err(e) => {
                    self.fault(ply, "vision", e, false);
                    return retries;
                }
            }
        }
    }
}

impl Game {
    /// Plays a correcting transfer on the board as it stands now (`now`:
    /// the stray piece where the camera sees one), aimed where the camera
    /// sees the pieces (`seen`, from the last frame), through the safety
    /// guard; waits for the board to settle. `false`: it could not be
    /// planned or run.
    fn correct(
        &mut self,
        t: crate::robot::planner::Transfer,
        now: &shakmaty::Board,
        seen: Vec<(shakmaty::Square, [f64; 2])>,
    ) -> bool {
        self.arm.aim_at_seen(now, seen);
        let script = self
            .arm
            .script_for_transfers(&[t])
            .map_err(|e| e.to_string());
        // Corrections move the arm too: through the guard.
        let cal = self.arm.commands.calibration.clone();
        let square_mm = self.cfg.scene.board.square_mm;
        let ran = script.and_then(|sc| {
            let mut d = safety::GuardedDriver::new(&mut self.lp, &cal, square_mm);
            self.arm
                .interpreter
                .run(&sc, &mut d)
                .map_err(|e| e.to_string())
        });
        if ran.is_err() {
            return false;
        }
        self.lp.table.settle();
        true
    }
}

impl Game {
    /// After the robot's corrections gave up (the camera saw `seen`): asks
    /// the person to set the board up as the game stands, square by square,
    /// and waits for a stable reading of it (asking again every
    /// `patience_s`). The robot's fault counts as recovered then, with the
    /// person's help, on the record. `false`: not restored within the
    /// opponent timeout (the game is adjourned).
    pub(super) fn restore_board(&mut self, ply: usize, seen: &Occupancy) -> bool {
        let board = self.pos.board().clone();
        let expected = Occupancy::from_board(&board);
        let wrong = differences(&board, &expected, seen);
        let fen = board.to_string();
        self.lp.table.restore_board(&fen, &wrong);
        self.fault(
            ply,
            "restore-board",
            format!(
                "the board does not show the game ({}): the person is asked to set it up as {fen}",
                wrong.join("; ")
            ),
            false,
        );
        let k = self.faults.len() - 1;
        let t0 = self.lp.table.now_s();
        let mut asked = t0;
        loop {
            if matches!(self.lp.stable_reading(), Ok(o) if o == expected) {
                self.faults[k].recovered = true;
                if let Some(f) = self.faults[..k]
                    .iter_mut()
                    .rev()
                    .find(|f| f.kind == "verify" && !f.recovered)
                {
                    f.recovered = true;
                    f.message.push_str("; the person restored the board");
                }
                return true;
            }
            let now = self.lp.table.now_s();
            if now - t0 > self.cfg.opponent_timeout_s {
                self.faults[k].message.push_str(&format!(
                    "; not restored in {:.0} s: the game is adjourned",
                    self.cfg.opponent_timeout_s
                ));
                return false;
            }
            if now - asked >= self.cfg.patience_s {
                asked = now;
                self.lp.table.restore_board(&fen, &wrong);
            }
            self.lp.table.wait(super::observe::READ_INTERVAL_S);
        }
    }
}

/// Square by square, where the camera's `seen` differs from `expected`
/// (the occupancy of `board`): what belongs there and what it sees.
fn differences(board: &shakmaty::Board, expected: &Occupancy, seen: &Occupancy) -> Vec<String> {
    use crate::vision::board::Cell;
    let mut out = Vec::new();
    for sq in shakmaty::Square::ALL {
        let (f, r) = (u8::from(sq.file()) as usize, u8::from(sq.rank()) as usize);
        let (e, s) = (expected.0[r][f], seen.0[r][f]);
        if e == s {
            continue;
        }
        let belongs = match board.piece_at(sq) {
            Some(p) => format!(
                "the {} {} belongs here",
                if p.color == Color::White {
                    "white"
                } else {
                    "black"
                },
                format!("{:?}", p.role).to_lowercase()
            ),
            None => "nothing belongs here".into(),
        };
        let sees = match s {
            Cell::Empty => "the camera sees nothing",
            Cell::Light => "the camera sees a light piece",
            Cell::Dark => "the camera sees a dark piece",
        };
        out.push(format!("{sq}: {belongs}, {sees}"));
    }
    out
}

/// The square where the moved piece ends (the king's for castling).
pub(super) fn placed_square(m: &Move, color: Color) -> Option<shakmaty::Square> {
    match m {
        Move::Castle { king, rook } => {
            Some(shakmaty::CastlingSide::from_king_side(rook > king).king_to(color))
        }
        _ => Some(m.to()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::planner::Place;
    use shakmaty::{fen::Fen, CastlingMode, Piece, Role, Square};

    fn position(fen: &str) -> Chess {
        let f: Fen = fen.parse().unwrap();
        f.into_position(CastlingMode::Standard).unwrap()
    }

    /// The occupancy of `board` with pieces moved (`None`: taken off) or
    /// added.
    fn seen_with(board: &shakmaty::Board, changes: &[(Square, Option<Square>)]) -> Occupancy {
        let mut b = board.clone();
        for (from, to) in changes {
            if let Some(p) = b.remove_piece_at(*from) {
                if let Some(t) = to {
                    b.set_piece_at(*t, p);
                }
            }
        }
        Occupancy::from_board(&b)
    }

    #[test]
    fn corrections_are_planned_from_what_the_camera_sees() {
        // After Nxc6 (the robot's knight took a pawn on c6).
        let after = position("4k3/2p5/2N5/8/8/8/8/4K3 b - - 0 1");
        let expected = Occupancy::from_board(after.board());
        let pawn = Piece {
            color: Color::Black,
            role: Role::Pawn,
        };
        // The knight on c5 instead of c6: from c5 to c6.
        let seen = seen_with(after.board(), &[(Square::C6, Some(Square::C5))]);
        let t = correction(&after, &expected, &seen, Some((pawn, 3))).unwrap();
        assert_eq!(
            (t.from, t.to, t.role),
            (
                Place::Square(Square::C5),
                Place::Square(Square::C6),
                Role::Knight
            )
        );
        // The taken pawn pushed onto b7, never lifted: to its graveyard slot.
        let mut stray = expected;
        stray.0[6][1] = crate::vision::board::Cell::Dark;
        let t = correction(&after, &expected, &stray, Some((pawn, 3))).unwrap();
        assert_eq!(
            (t.from, t.to, t.role),
            (
                Place::Square(Square::B7),
                Place::Graveyard {
                    color: Color::Black,
                    slot: 3
                },
                Role::Pawn
            )
        );
        // A stray of the robot's own colour is no victim: nothing to plan.
        let mut own = expected;
        own.0[4][3] = crate::vision::board::Cell::Light;
        assert!(correction(&after, &expected, &own, Some((pawn, 3))).is_none());
        assert!(correction(&after, &expected, &stray, None).is_none());
        // The knight not seen anywhere (set down between squares): re-grasped
        // where the camera locates it, set down on c6.
        let seen = seen_with(after.board(), &[(Square::C6, None)]);
        let t = correction(&after, &expected, &seen, None).unwrap();
        assert_eq!(
            (t.from, t.to, t.role),
            (
                Place::Square(Square::C6),
                Place::Square(Square::C6),
                Role::Knight
            )
        );
    }
}
