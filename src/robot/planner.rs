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

impl std::fmt::Display for Place {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Place::Square(sq) => write!(f, "{sq}"),
            Place::Graveyard { color, slot } => {
                write!(f, "{color:?}'s graveyard slot {}", slot + 1)
            }
            Place::Reserve(color) => write!(f, "{color:?}'s reserve"),
        }
    }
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
    /// The robot frame ← the table's frame, from the drawing of where the
    /// arm is mounted on the table (affine `[a, b, c, d, e, f]`: x' = a·x +
    /// b·y + c, y' = d·x + e·y + f). The graveyards and reserve queens stand
    /// on the table, not on the board: a board turned or moved on the table
    /// leaves them where they are, so they are not reached through the
    /// board's trained map.
    pub robot_from_table: [f64; 6],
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
    /// A place's centre in the robot frame, mm: a square through the
    /// board's trained map `board_map` (board frame → robot frame), a
    /// table-fixed place (graveyard slot, reserve) through the table's
    /// drawing.
    pub fn robot_point(&self, place: Place, board_map: &dyn Fn([f64; 2]) -> [f64; 2]) -> [f64; 2] {
        let p = self.board_point(place);
        match place {
            Place::Square(_) => board_map(p),
            Place::Graveyard { .. } | Place::Reserve(_) => self.robot_point_on_table(p),
        }
    }

    /// A point on the table (mm, the table's frame) in the robot frame,
    /// through the drawing of the arm's mounting.
    pub fn robot_point_on_table(&self, table_mm: [f64; 2]) -> [f64; 2] {
        let m = self.robot_from_table;
        let p = table_mm;
        [
            m[0] * p[0] + m[1] * p[1] + m[2],
            m[3] * p[0] + m[4] * p[1] + m[5],
        ]
    }

    /// The inverse of [`Layout::robot_point_on_table`]: a robot-frame point on the table,
    /// mm (the table's frame; the origin of a degenerate map for a
    /// degenerate drawing).
    pub fn table_point(&self, robot_mm: [f64; 2]) -> [f64; 2] {
        let m = self.robot_from_table;
        let det = m[0] * m[4] - m[1] * m[3];
        if det.abs() < 1e-12 || !det.is_finite() {
            return [0.0, 0.0];
        }
        let (x, y) = (robot_mm[0] - m[2], robot_mm[1] - m[5]);
        [(m[4] * x - m[1] * y) / det, (-m[3] * x + m[0] * y) / det]
    }

    /// A place's centre in the board frame of the drawing, mm (a
    /// table-fixed place: where it is on the table, in the frame the board
    /// would have standing where the drawing puts it).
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

/// What lies in the graveyards and whether the reserve queens are used,
/// and which pieces on the board stand in for another type.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Graveyards {
    /// The pieces off the board, as they physically are, and their slots.
    pub pieces: Vec<(Piece, usize)>,
    pub reserve_used: [bool; 2],
    /// Squares whose piece is physically another type than the game's (a
    /// spare that stood in at a promotion): the physical piece.
    pub stand_ins: Vec<(Square, Piece)>,
    /// The stand-in of the last move planned, if it promoted with one.
    pub last_stand_in: Option<StandIn>,
}

/// A promotion played with a piece of another type (vision sees colour
/// only; the game knows the role).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StandIn {
    /// The piece that went onto the square, as it physically is.
    pub physical: Piece,
    /// What it stands for.
    pub role: Role,
    /// Where it came from.
    pub from: Place,
}

impl std::fmt::Display for StandIn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let whence = match self.from {
            Place::Reserve(_) => "the reserve".to_string(),
            Place::Graveyard { slot, .. } => format!("graveyard slot {}", slot + 1),
            square => square.to_string(),
        };
        write!(
            f,
            "a {:?} {:?} from {whence} stands for the {:?}",
            self.physical.color, self.physical.role, self.role
        )
    }
}

impl Graveyards {
    /// The piece on `sq` as it physically is.
    pub fn physical(&self, board: &Board, sq: Square) -> Option<Piece> {
        self.stand_ins
            .iter()
            .find(|(s, _)| *s == sq)
            .map(|(_, p)| *p)
            .or_else(|| board.piece_at(sq))
    }

    /// A piece leaves `from` for `to` (`None`: off the board): its stand-in
    /// note goes with it.
    fn moved(&mut self, from: Square, to: Option<Square>) {
        let note = self
            .stand_ins
            .iter()
            .position(|(s, _)| *s == from)
            .map(|i| self.stand_ins.remove(i).1);
        if let Some(t) = to {
            self.stand_ins.retain(|(s, _)| *s != t);
            if let Some(p) = note {
                self.stand_ins.push((t, p));
            }
        }
    }

    /// The spare a pawn of `color` promoting to `role` becomes, by the
    /// house rule a person follows too: for a queen the reserve queen;
    /// else a piece of that type from the lowest graveyard slot; else the
    /// unused reserve queen; else the lowest-slot piece, pawns last, the
    /// promoting pawn (`skip`) never. Taken out of the bookkeeping.
    fn take_spare(&mut self, color: Color, role: Role, skip: usize) -> Option<(Piece, Place)> {
        let k = color as usize;
        let reserve = |g: &mut Graveyards| {
            (!g.reserve_used[k]).then(|| {
                g.reserve_used[k] = true;
                (
                    Piece {
                        color,
                        role: Role::Queen,
                    },
                    Place::Reserve(color),
                )
            })
        };
        let lowest = |g: &mut Graveyards, ok: &dyn Fn(Role) -> bool| {
            let i = g
                .pieces
                .iter()
                .enumerate()
                .filter(|(_, (p, slot))| p.color == color && ok(p.role) && *slot != skip)
                .min_by_key(|(_, (_, slot))| *slot)
                .map(|(i, _)| i)?;
            let (p, slot) = g.pieces.remove(i);
            Some((p, Place::Graveyard { color, slot }))
        };
        if role == Role::Queen {
            if let Some(r) = reserve(self) {
                return Some(r);
            }
        }
        lowest(self, &|r| r == role)
            .or_else(|| reserve(self))
            .or_else(|| lowest(self, &|r| r != Role::Pawn))
            .or_else(|| lowest(self, &|_| true))
    }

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
    #[error("no spare piece of {color:?} (graveyard or reserve) to stand for the {role:?}")]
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
    graves.last_stand_in = None;
    let capture_to_grave =
        |sq: Square, graves: &mut Graveyards, out: &mut Vec<Transfer>| -> Result<(), PlanError> {
            let victim = graves.physical(board, sq).ok_or(PlanError::NoPiece(sq))?;
            graves.moved(sq, None);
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
                None => {
                    // A stand-in is carried as what it physically is.
                    let role = graves.physical(board, from).map_or(role, |p| p.role);
                    graves.moved(from, Some(to));
                    out.push(Transfer {
                        from: Place::Square(from),
                        to: Place::Square(to),
                        role,
                    });
                }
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
                    let (physical, from_place) = graves.take_spare(color, new_role, slot).ok_or(
                        PlanError::NoPromotionPiece {
                            color,
                            role: new_role,
                        },
                    )?;
                    graves.moved(from, None);
                    graves.stand_ins.retain(|(s, _)| *s != to);
                    if physical.role != new_role {
                        graves.stand_ins.push((to, physical));
                        graves.last_stand_in = Some(StandIn {
                            physical,
                            role: new_role,
                            from: from_place,
                        });
                    }
                    out.push(Transfer {
                        from: from_place,
                        to: Place::Square(to),
                        role: physical.role,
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

/// Steps [`steps`] writes per transfer (then one park).
pub const STEPS_PER_TRANSFER: usize = 9;

/// What step `k` (0-based, within its transfer) of a transfer does, and
/// whether the piece is in the gripper while the arm makes it.
pub fn step_purpose(t: &Transfer, k: usize) -> (String, bool) {
    let (from, to) = (t.from.to_string(), t.to.to_string());
    match k {
        0 => (format!("open over {from}"), false),
        1 => (format!("over {from} at carry height"), false),
        2 => (format!("down to the piece on {from}"), false),
        3 => (format!("close on the piece on {from}"), false),
        4 => (format!("lift it from {from}"), true),
        5 => (format!("carry it over {to}"), true),
        6 => (format!("down to {to}"), true),
        7 => (format!("let it go on {to}"), false),
        _ => (format!("up from {to}"), false),
    }
}

/// Steps for transfers: over the source at carry height, down, close, up,
/// over the target, down, open, up; park at the end. `robot_point` maps a
/// board-frame point (mm) to the robot frame (the calibration's training);
/// table-fixed places go through the layout's table drawing. `seen` gives
/// where the camera saw the piece standing on a square (its offset from
/// the square's centre, board frame, mm), if it did: the grasp aims there.
pub fn steps(
    transfers: &[Transfer],
    layout: &Layout,
    robot_point: &dyn Fn([f64; 2]) -> [f64; 2],
    seen: &dyn Fn(Square) -> Option<[f64; 2]>,
) -> Vec<Step> {
    let mut s = Vec::with_capacity(transfers.len() * 9 + 1);
    for t in transfers {
        let carry = layout.carry_height(t.role);
        let grasp = layout.grasp_height(t.role);
        let from = match t.from {
            Place::Square(sq) => match seen(sq) {
                Some(d) => {
                    let c = layout.board_point(t.from);
                    robot_point([c[0] + d[0], c[1] + d[1]])
                }
                None => layout.robot_point(t.from, robot_point),
            },
            _ => layout.robot_point(t.from, robot_point),
        };
        let to = layout.robot_point(t.to, robot_point);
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
        assert_eq!(g.last_stand_in, None, "the reserve queen is a queen");
        // A second queen: none in reserve, none captured: the first
        // promoted pawn (graveyard slot 0) stands in, the promoting pawn
        // (slot 1) does not.
        let q2 = pos("4k3/P7/8/8/8/8/8/4K3 w - - 0 1");
        let t = transfers(q2.board(), &mv(&q2, "a7a8q"), &mut g).unwrap();
        assert_eq!(
            t[0].to,
            Place::Graveyard {
                color: Color::White,
                slot: 1
            }
        );
        assert_eq!(
            t[1].from,
            Place::Graveyard {
                color: Color::White,
                slot: 0
            }
        );
        assert_eq!(t[1].role, Role::Pawn, "carried as the pawn it is");
        let s = g.last_stand_in.unwrap();
        assert_eq!((s.physical.role, s.role), (Role::Pawn, Role::Queen));
        assert_eq!(
            s.to_string(),
            "a White Pawn from graveyard slot 1 stands for the Queen"
        );
        // Nothing spare at all: a clear error.
        let mut none = Graveyards {
            reserve_used: [true, true],
            ..Graveyards::default()
        };
        assert_eq!(
            transfers(q2.board(), &mv(&q2, "a7a8r"), &mut none)
                .unwrap_err()
                .to_string(),
            "no spare piece of White (graveyard or reserve) to stand for the Rook"
        );
    }

    #[test]
    fn table_places_go_through_the_table_drawing_squares_through_the_board_map() {
        let layout = Layout {
            white_slots_mm: vec![[-37.0, 230.0]],
            black_slots_mm: vec![[277.0, 230.0]],
            white_reserve_mm: [-37.0, 262.0],
            black_reserve_mm: [277.0, 262.0],
            square_mm: 30.0,
            heights_mm: [24.0; 6],
            diameters_mm: [16.0; 6],
            grip_below_top_mm: 7.0,
            carry_clearance_mm: 12.0,
            // Robot frame = table frame shifted by (−100, −300).
            robot_from_table: [1.0, 0.0, -100.0, 0.0, 1.0, -300.0],
        };
        // A board map that turns everything (a board turned on the table).
        let turned = |p: [f64; 2]| [-p[1], p[0]];
        assert_eq!(
            layout.robot_point(Place::Reserve(Color::White), &turned),
            [-137.0, -38.0]
        );
        assert_eq!(
            layout.robot_point(
                Place::Graveyard {
                    color: Color::Black,
                    slot: 0
                },
                &turned
            ),
            [177.0, -70.0]
        );
        assert_eq!(
            layout.robot_point(Place::Square(Square::A1), &turned),
            [-15.0, 15.0]
        );
    }

    #[test]
    fn a_stand_in_moves_and_is_captured_as_what_it_physically_is() {
        // No white rook captured: the reserve queen stands in for one.
        let mut g = Graveyards::default();
        let p = pos("4k3/P7/8/8/8/8/8/4K3 w - - 0 1");
        let t = transfers(p.board(), &mv(&p, "a7a8r"), &mut g).unwrap();
        assert_eq!(t[1].from, Place::Reserve(Color::White));
        assert_eq!(t[1].role, Role::Queen);
        assert_eq!(
            g.stand_ins,
            vec![(
                Square::A8,
                Piece {
                    color: Color::White,
                    role: Role::Queen
                }
            )]
        );
        // The "rook" moves: carried as a queen, its note goes along.
        let r = pos("R7/8/7k/8/8/8/8/4K3 w - - 0 1");
        let t = transfers(r.board(), &mv(&r, "a8a5"), &mut g).unwrap();
        assert_eq!(t[0].role, Role::Queen);
        assert_eq!(g.stand_ins[0].0, Square::A5);
        // Captured: the graveyard holds a queen, the board no stand-in.
        let c = pos("8/8/7k/R7/8/8/7K/r7 b - - 0 1");
        let t = transfers(c.board(), &mv(&c, "a1a5"), &mut g).unwrap();
        assert_eq!(t[0].role, Role::Queen);
        assert!(g.stand_ins.is_empty());
        assert!(g.pieces.iter().any(|(p, _)| *p
            == Piece {
                color: Color::White,
                role: Role::Queen
            }));
    }
}
