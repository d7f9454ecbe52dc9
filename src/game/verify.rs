//! Verify and correct: after the robot's move a fresh, stable reading must
//! show the expected occupancy, else the misplaced piece is re-grasped
//! (through the safety guard) up to [`MAX_RETRIES`] times.

use shakmaty::{Chess, Color, Move, Position};

use super::{safety, Game};
use crate::vision::board::Occupancy;

/// Re-grasp attempts after a failed verification.
pub const MAX_RETRIES: u32 = 2;

/// The transfer that puts right a single misplaced piece: from the square
/// where vision sees a piece that should not be there to the square that
/// should hold it (same colour); `None` when the difference is anything else.
fn correction(
    after: &Chess,
    expected: &Occupancy,
    seen: &Occupancy,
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
        _ => None,
    }
}

impl Game {
    /// Checks the robot's move with the camera; re-grasps and re-places a
    /// misplaced piece up to [`MAX_RETRIES`] times. Returns the retries made.
    pub(super) fn verify(&mut self, ply: usize, after: &Chess, expected: &Occupancy) -> u32 {
        let mut retries = 0;
        loop {
            match self.lp.stable_reading() {
                Ok(o) if o == *expected => {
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
                    let Some(mut t) = correction(after, expected, &o) else {
                        return retries;
                    };
                    // A stand-in is grasped as what it physically is.
                    if let crate::robot::planner::Place::Square(to) = t.to {
                        if let Some(p) = self.arm.graves.physical(after.board(), to) {
                            t.role = p.role;
                        }
                        // Where the stray piece stands now, as the camera sees it.
                        if let (crate::robot::planner::Place::Square(from), Some(piece)) =
                            (t.from, after.board().piece_at(to))
                        {
                            let mut now = after.board().clone();
                            now.discard_piece_at(to);
                            now.set_piece_at(from, piece);
                            let seen = self.lp.locate_pieces(&now);
                            self.arm.aim_at_seen(seen);
                        }
                    }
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
                        return retries;
                    }
                    self.lp.table.settle();
                }
                Ok(o) => {
                    self.vision_mismatches += 1;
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

/// The square where the moved piece ends (the king's for castling).
pub(super) fn placed_square(m: &Move, color: Color) -> Option<shakmaty::Square> {
    match m {
        Move::Castle { king, rook } => {
            Some(shakmaty::CastlingSide::from_king_side(rook > king).king_to(color))
        }
        _ => Some(m.to()),
    }
}
