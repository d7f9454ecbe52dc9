//! The move planner: a chess move → pick-and-place transfers → steps.
//!
//! Normal moves; captures (the captured piece to the next graveyard slot of
//! its colour first); castling (king, then rook); en passant (the pawn beside
//! is removed); promotion (the pawn to the graveyard, then the reserve queen —
//! or a captured piece of the chosen type — to the promotion square); every
//! carry high enough to clear the tallest piece; the arm parks at the end.

use serde::{Deserialize, Serialize};
use shakmaty::{Board, CastlingSide, Color, Move, Piece, Role, Square};

use super::command::Step;

/// Where a piece is picked up or set down.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Place {
    Square(Square),
    Graveyard { color: Color, slot: usize },
    Reserve(Color),
}

/// One pick-and-place.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Transfer {
    pub from: Place,
    pub to: Place,
    pub role: Role,
}

/// The physical figures the planner needs (from the board's drawing and the piece set).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    /// Board-frame centres (mm, drawing) of the graveyard slots, White's then Black's.
    pub white_slots_mm: Vec<[f64; 2]>,
    pub black_slots_mm: Vec<[f64; 2]>,
    pub white_reserve_mm: [f64; 2],
    pub black_reserve_mm: [f64; 2],
    pub square_mm: f64,
    /// Height and diameter per role (pawn, knight, bishop, rook, queen, king), mm.
    pub heights_mm: [f64; 6],
    pub diameters_mm: [f64; 6],
    pub grip_below_top_mm: f64,
    pub carry_clearance_mm: f64,
}

impl Layout {
    pub fn height(&self, role: Role) -> f64 {
        self.heights_mm[role as usize - 1]
    }
    pub fn diameter(&self, role: Role) -> f64 {
        self.diameters_mm[role as usize - 1]
    }
    pub fn grasp_height(&self, role: Role) -> f64 {
        self.height(role) - self.grip_below_top_mm
    }
    pub fn carry_height(&self, role: Role) -> f64 {
        let tallest = self.heights_mm.iter().cloned().fold(0.0, f64::max);
        tallest + self.carry_clearance_mm + self.grasp_height(role)
    }
    /// A place's centre in the board frame of the drawing, mm.
    pub fn board_point(&self, place: Place) -> [f64; 2] {
        match place {
            Place::Square(sq) => [
                (u8::from(sq.file()) as f64 + 0.5) * self.square_mm,
                (u8::from(sq.rank()) as f64 + 0.5) * self.square_mm,
            ],
            Place::Graveyard { color, slot } => {
                let slots = if color == Color::White {
                    &self.white_slots_mm
                } else {
                    &self.black_slots_mm
                };
                slots[slot.min(slots.len().saturating_sub(1))]
            }
            Place::Reserve(Color::White) => self.white_reserve_mm,
            Place::Reserve(Color::Black) => self.black_reserve_mm,
        }
    }
}

/// What lies in the graveyards and whether the reserve queens are used.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Graveyards {
    pub pieces: Vec<(Piece, usize)>,
    pub reserve_used: [bool; 2],
}

impl Graveyards {
    /// The first free slot of a colour (a person fills the graveyard the same way).
    fn next_slot(&self, color: Color) -> usize {
        (0..)
            .find(|k| !self.pieces.iter().any(|(p, s)| p.color == color && s == k))
            .unwrap_or(0)
    }
}

/// Why a move cannot be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("no piece on {0} to move")]
    NoPiece(Square),
    #[error("no {role:?} of {color:?} available to promote to")]
    NoPromotionPiece { color: Color, role: Role },
    #[error("not a move for a physical board: {0}")]
    NotPhysical(String),
}

/// The transfers that play `mv` on `board`; updates the graveyards.
///
/// # Errors
/// A piece the move needs is missing, or no piece to promote to.
pub fn transfers(
    board: &Board,
    mv: &Move,
    graves: &mut Graveyards,
) -> Result<Vec<Transfer>, PlanError> {
    let mut out = Vec::new();
    let capture_to_grave =
        |sq: Square, graves: &mut Graveyards, out: &mut Vec<Transfer>| -> Result<(), PlanError> {
            let victim = board.piece_at(sq).ok_or(PlanError::NoPiece(sq))?;
            let slot = graves.next_slot(victim.color);
            out.push(Transfer {
                from: Place::Square(sq),
                to: Place::Graveyard {
                    color: victim.color,
                    slot,
                },
                role: victim.role,
            });
            graves.pieces.push((victim, slot));
            Ok(())
        };
    match *mv {
        Move::Normal {
            role,
            from,
            capture,
            to,
            promotion,
        } => {
            if board.piece_at(from).is_none() {
                return Err(PlanError::NoPiece(from));
            }
            if capture.is_some() {
                capture_to_grave(to, graves, &mut out)?;
            }
            match promotion {
                None => out.push(Transfer {
                    from: Place::Square(from),
                    to: Place::Square(to),
                    role,
                }),
                Some(new_role) => {
                    let color = board
                        .piece_at(from)
                        .map(|p| p.color)
                        .ok_or(PlanError::NoPiece(from))?;
                    let slot = graves.next_slot(color);
                    out.push(Transfer {
                        from: Place::Square(from),
                        to: Place::Graveyard { color, slot },
                        role: Role::Pawn,
                    });
                    graves.pieces.push((
                        Piece {
                            color,
                            role: Role::Pawn,
                        },
                        slot,
                    ));
                    let k = color as usize;
                    let from_place = if new_role == Role::Queen && !graves.reserve_used[k] {
                        graves.reserve_used[k] = true;
                        Place::Reserve(color)
                    } else {
                        // The one in the lowest-numbered slot (a person's habit too).
                        let wanted = Piece {
                            color,
                            role: new_role,
                        };
                        let i = graves
                            .pieces
                            .iter()
                            .enumerate()
                            .filter(|(_, (p, _))| *p == wanted)
                            .min_by_key(|(_, (_, slot))| *slot)
                            .map(|(i, _)| i)
                            .ok_or(PlanError::NoPromotionPiece {
                                color,
                                role: new_role,
                            })?;
                        let (_, slot) = graves.pieces.remove(i);
                        Place::Graveyard { color, slot }
                    };
                    out.push(Transfer {
                        from: from_place,
                        to: Place::Square(to),
                        role: new_role,
                    });
                }
            }
        }
        Move::EnPassant { from, to } => {
            capture_to_grave(
                Square::from_coords(to.file(), from.rank()),
                graves,
                &mut out,
            )?;
            out.push(Transfer {
                from: Place::Square(from),
                to: Place::Square(to),
                role: Role::Pawn,
            });
        }
        Move::Castle { king, rook } => {
            let color = board
                .piece_at(king)
                .map(|p| p.color)
                .ok_or(PlanError::NoPiece(king))?;
            let side = CastlingSide::from_king_side(rook > king);
            out.push(Transfer {
                from: Place::Square(king),
                to: Place::Square(side.king_to(color)),
                role: Role::King,
            });
            out.push(Transfer {
                from: Place::Square(rook),
                to: Place::Square(side.rook_to(color)),
                role: Role::Rook,
            });
        }
        Move::Put { .. } => return Err(PlanError::NotPhysical(format!("{mv:?}"))),
    }
    Ok(out)
}

/// A piece is let go this far above where it stands, mm (it drops onto the board).
pub const RELEASE_ABOVE_MM: f64 = 1.0;

/// Steps for transfers: over the source at carry height, down, close, up,
/// over the target, down, open, up; park at the end. `robot_point` maps a
/// board-frame point (mm) to the robot frame (the calibration's training).
pub fn steps(
    transfers: &[Transfer],
    layout: &Layout,
    robot_point: &dyn Fn([f64; 2]) -> [f64; 2],
) -> Vec<Step> {
    let mut s = Vec::with_capacity(transfers.len() * 9 + 1);
    for t in transfers {
        let carry = layout.carry_height(t.role);
        let grasp = layout.grasp_height(t.role);
        let from = robot_point(layout.board_point(t.from));
        let to = robot_point(layout.board_point(t.to));
        let d = layout.diameter(t.role);
        s.push(Step::Open { diameter_mm: d });
        s.push(Step::Over {
            point_mm: from,
            height_mm: carry,
        });
        s.push(Step::Vertical { height_mm: grasp });
        s.push(Step::Close {
            diameter_mm: layout.diameter(t.role),
        });
        s.push(Step::Vertical { height_mm: carry });
        s.push(Step::Over {
            point_mm: to,
            height_mm: carry,
        });
        s.push(Step::Vertical {
            height_mm: grasp + RELEASE_ABOVE_MM,
        });
        s.push(Step::Open { diameter_mm: d });
        s.push(Step::Vertical { height_mm: carry });
    }
    s.push(Step::Park);
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use shakmaty::{uci::UciMove, Chess, Position};

    fn mv(pos: &Chess, uci: &str) -> Move {
        UciMove::from_ascii(uci.as_bytes())
            .unwrap()
            .to_move(pos)
            .unwrap()
    }

    fn pos(fen: &str) -> Chess {
        fen.parse::<shakmaty::fen::Fen>()
            .unwrap()
            .into_position(shakmaty::CastlingMode::Standard)
            .unwrap()
    }

    #[test]
    fn capture_castling_en_passant_and_promotion() {
        let mut g = Graveyards::default();
        let p = pos("rnbqkbnr/ppp1pppp/8/3p4/4P3/8/PPPP1PPP/RNBQKBNR w KQkq d6 0 2");
        let t = transfers(p.board(), &mv(&p, "e4d5"), &mut g).unwrap();
        assert_eq!(
            t[0].to,
            Place::Graveyard {
                color: Color::Black,
                slot: 0
            }
        );
        assert_eq!(t[1].to, Place::Square(Square::D5));
        let c = pos("r3k2r/8/8/8/8/8/8/R3K2R w KQkq - 0 1");
        let t = transfers(c.board(), &mv(&c, "e1c1"), &mut g).unwrap();
        assert_eq!(
            (t[0].from, t[0].to),
            (Place::Square(Square::E1), Place::Square(Square::C1))
        );
        assert_eq!(
            (t[1].from, t[1].to),
            (Place::Square(Square::A1), Place::Square(Square::D1))
        );
        let e = pos("rnbqkbnr/ppp1p1pp/8/3pPp2/8/8/PPPP1PPP/RNBQKBNR w KQkq f6 0 3");
        let t = transfers(e.board(), &mv(&e, "e5f6"), &mut g).unwrap();
        assert_eq!(t[0].from, Place::Square(Square::F5));
        let q = pos("1n2k3/P7/8/8/8/8/8/4K3 w - - 0 1");
        let t = transfers(q.board(), &mv(&q, "a7b8q"), &mut g).unwrap();
        assert_eq!(t.len(), 3);
        assert_eq!(t[2].from, Place::Reserve(Color::White));
        // A second queen: none in reserve, none captured.
        let q2 = pos("4k3/P7/8/8/8/8/8/4K3 w - - 0 1");
        assert!(matches!(
            transfers(q2.board(), &mv(&q2, "a7a8q"), &mut g),
            Err(PlanError::NoPromotionPiece { .. })
        ));
    }
}
