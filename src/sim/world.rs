//! The twin's world: one bundle of rapier state, the board, the pieces, the
//! arm and the hand, stepped with a fixed step on the sim clock.

use rand::SeedableRng;
use rand_pcg::Pcg64;
use rapier3d::prelude::*;
use shakmaty::{Board, Color, Piece, Role, Square};

use super::arm::SimArm;
use super::clock::SimClock;
use super::frames::{self, m};
use super::hand::{HandJob, SimHand};
use crate::scene::{Rgb, Scene, TableObject};

/// Tilt beyond which a piece counts as knocked over, degrees.
pub const KNOCKED_OVER_DEG: f64 = 10.0;

/// Collision groups: everything collides, but the board is in its own group
/// so queries can tell it apart.
const BOARD_THICKNESS_VISUAL_MM: f64 = 0.0;

/// A piece body in the world.
#[derive(Debug, Clone)]
pub struct SimPiece {
    pub piece: Piece,
    pub body: RigidBodyHandle,
    pub height_mm: f64,
    pub diameter_mm: f64,
    /// Held by the gripper or the hand (a kinematic body while held).
    pub held: bool,
    /// A reserve queen, off the board at the start.
    pub reserve: bool,
    /// The type this piece stands for since a promotion put it on the
    /// board in place of one (vision sees colour only; the game knows the
    /// role); `None`: what it is.
    pub acting: Option<Role>,
}

/// Where a piece truly is (ground truth, for measurement only).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Location {
    /// Upright, its centre inside this square of the physical board.
    Square(Square),
    /// Upright, outside the playing area (graveyard, reserve, table).
    OffBoard,
    /// Tilted more than [`KNOCKED_OVER_DEG`].
    KnockedOver,
    /// In a gripper or a hand.
    Held,
}

/// A thing the camera can see.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Visual {
    pub shape: VisualShape,
    /// World pose, metres.
    pub pose: Pose,
    pub rgb: Rgb,
}

/// Shapes the renderer knows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VisualShape {
    /// Half extents, metres.
    Cuboid { half: Vector },
    /// Upright along local z, metres.
    Cylinder { radius: f32, half_height: f32 },
}

/// The whole simulated world.
pub struct World {
    pub scene: Scene,
    pub physics: PhysicsWorld,
    pub clock: SimClock,
    pub pieces: Vec<SimPiece>,
    pub arm: SimArm,
    pub hand: SimHand,
    pub rng: Pcg64,
    graveyard_used: [usize; 2],
}

impl World {
    /// Builds the world with the pieces of `board` on their squares, the
    /// reserve queens beside the board, the arm at 0 units and the hand at rest.
    pub fn new(scene: &Scene, board: &Board, seed: u64) -> World {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -(scene.physics.gravity_m_s2 as f32));
        let ip = &mut physics.integration_parameters;
        ip.dt = scene.physics.step_s as f32;
        ip.length_unit = 0.02;
        ip.num_solver_iterations = scene.physics.solver_iterations as usize;

        let b = &scene.board;
        let half = 4.0 * b.square_mm + b.frame_width_mm;
        let centre = frames::nominal_from_physical_board(scene);

        let c_board = 4.0 * b.square_mm;
        let origin = centre * nalgebra::Point2::new(c_board, c_board);

        let yaw = b.rotation_deg.to_radians() as f32;
        // Board: a slab whose top face is z = 0.
        physics.insert(
            RigidBodyBuilder::fixed().pose(Pose::from_parts(
                Vector::new(m(origin.x), m(origin.y), -m(b.thickness_mm / 2.0)),
                Rotation::from_rotation_z(yaw),
            )),
            ColliderBuilder::cuboid(m(half), m(half), m(b.thickness_mm / 2.0))
                .friction(b.friction as f32),
        );
        // Table under the board and graveyards.
        let t = b.table_half_size_mm;
        physics.insert(
            RigidBodyBuilder::fixed().translation(Vector::new(
                m(c_board),
                m(c_board),
                -m(b.thickness_mm + 5.0),
            )),
            ColliderBuilder::cuboid(m(t[0]), m(t[1]), m(5.0)).friction(b.friction as f32),
        );
        // Things standing on the table: fixed boxes.
        for o in &scene.objects {
            let [x, y, z] = o.size_mm;
            physics.insert(
                RigidBodyBuilder::fixed().pose(table_object_pose(scene, o)),
                ColliderBuilder::cuboid(m(x / 2.0), m(y / 2.0), m(z / 2.0))
                    .friction(b.friction as f32),
            );
        }
        // The graveyard area is level with the board top: a thin fixed mat.
        let (gmin, gmax) = graveyard_bounds(scene);
        physics.insert(
            RigidBodyBuilder::fixed().translation(Vector::new(
                m((gmin[0] + gmax[0]) / 2.0),
                m((gmin[1] + gmax[1]) / 2.0),
                -m(b.thickness_mm / 2.0),
            )),
            ColliderBuilder::cuboid(
                m((gmax[0] - gmin[0]) / 2.0),
                m((gmax[1] - gmin[1]) / 2.0),
                m(b.thickness_mm / 2.0),
            )
            .friction(b.friction as f32),
        );

        let mut pieces = Vec::with_capacity(34);
        for (sq, piece) in board.iter() {
            let [x, y] = frames::square_center_mm(scene, u8::from(sq.file()), u8::from(sq.rank()));
            pieces.push(spawn_piece(&mut physics, scene, piece, [x, y], yaw, false));
        }
        for color in [Color::White, Color::Black] {
            let at = scene.graveyard.reserve_queen_mm(color);
            pieces.push(spawn_piece(
                &mut physics,
                scene,
                Piece {
                    color,
                    role: Role::Queen,
                },
                at,
                0.0,
                true,
            ));
        }
        let arm = SimArm::new(scene, &mut physics);
        let hand = SimHand::new(scene, &mut physics);
        World {
            scene: scene.clone(),
            physics,
            clock: SimClock::new(scene.physics.step_s),
            pieces,
            arm,
            hand,
            rng: Pcg64::seed_from_u64(seed),
            graveyard_used: [0, 0],
        }
    }

    /// As [`World::new`], but every piece set down as a person would: off its
    /// square's centre by the hand's seeded scatter and turned about its axis.
    pub fn new_scattered(scene: &Scene, board: &Board, seed: u64) -> World {
        let mut w = World::new(scene, board, seed);
        let h = &scene.hand;
        for i in 0..w.pieces.len() {
            if w.pieces[i].reserve {
                continue;
            }
            let (dx, dy, yaw) = super::hand::scatter(
                &mut w.rng,
                h.scatter_mm,
                h.max_scatter_mm,
                h.scatter_rotation_deg,
            );
            let body = &mut w.physics.bodies[w.pieces[i].body];
            let t = body.translation();
            let q = *body.rotation() * Rotation::from_rotation_z(yaw as f32);
            body.set_position(
                Pose::from_parts(Vector::new(t.x + m(dx), t.y + m(dy), t.z), q),
                true,
            );
        }
        w
    }

    /// One fixed physics step.
    pub fn step(&mut self) {
        let dt = self.clock.step_s();
        self.arm.step(dt, &mut self.physics, &mut self.pieces);
        self.hand
            .step(dt, &mut self.physics, &mut self.pieces, &mut self.rng);
        if !self.is_still() {
            self.physics.step();
        }
        self.clock.advance();
    }

    /// Whether a physics step would change nothing: every dynamic body
    /// sleeps and no kinematic body (arm, hand, a held piece) is told to
    /// move. Most of a game's sim time passes so, while the person thinks
    /// and the loop watches; rapier's step still costs about 5 µs then.
    fn is_still(&self) -> bool {
        self.physics.bodies.iter().all(|(_, b)| {
            if b.is_dynamic() {
                b.is_sleeping()
            } else {
                !b.is_kinematic() || b.position() == b.next_position()
            }
        })
    }

    /// Steps for (at least) `seconds` of sim time.
    pub fn run_for(&mut self, seconds: f64) {
        let n = (seconds / self.clock.step_s()).ceil() as u64;
        for _ in 0..n {
            self.step();
        }
    }

    /// Steps until the hand is idle (or `max_s` passes); returns sim seconds spent.
    pub fn run_hand(&mut self, max_s: f64) -> f64 {
        let t0 = self.clock.now_s();
        while self.hand.is_busy() && self.clock.now_s() - t0 < max_s {
            self.step();
        }
        self.clock.now_s() - t0
    }

    /// Steps until every dynamic body sleeps or slows below 1 mm/s (or `max_s`).
    pub fn settle(&mut self, max_s: f64) -> f64 {
        let t0 = self.clock.now_s();
        loop {
            self.step();
            let moving = self.pieces.iter().any(|p| {
                let b = &self.physics.bodies[p.body];
                !b.is_sleeping() && (b.linvel().length() > 1e-3 || b.angvel().length() > 1e-2)
            });
            if !moving || self.clock.now_s() - t0 >= max_s {
                break;
            }
        }
        self.clock.now_s() - t0
    }

    // ── Ground truth (measurement and the simulated human only) ─────────

    /// True centre of a piece, board frame, mm, and its tilt from upright, degrees.
    pub fn piece_pose_mm(&self, index: usize) -> ([f64; 3], f64) {
        let b = &self.physics.bodies[self.pieces[index].body];
        let up = *b.rotation() * Vector::Z;
        let tilt = (up.z.clamp(-1.0, 1.0) as f64).acos().to_degrees();
        (frames::mm3(b.translation()), tilt)
    }

    /// Where a piece truly is.
    pub fn location(&self, index: usize) -> Location {
        if self.pieces[index].held {
            return Location::Held;
        }
        let (c, tilt) = self.piece_pose_mm(index);
        if tilt > KNOCKED_OVER_DEG {
            return Location::KnockedOver;
        }
        match self.square_at_mm([c[0], c[1]]) {
            Some(sq) => Location::Square(sq),
            None => Location::OffBoard,
        }
    }

    /// The square of the physical board that contains a board-frame point.
    pub fn square_at_mm(&self, p: [f64; 2]) -> Option<Square> {
        let inv = frames::nominal_from_physical_board(&self.scene).inverse();
        let q = inv * nalgebra::Point2::new(p[0], p[1]);
        let s = self.scene.board.square_mm;
        let (f, r) = ((q.x / s).floor(), (q.y / s).floor());
        if (0.0..8.0).contains(&f) && (0.0..8.0).contains(&r) {
            Some(Square::from_coords(
                shakmaty::File::new(f as u32),
                shakmaty::Rank::new(r as u32),
            ))
        } else {
            None
        }
    }

    /// The board as the piece bodies truly stand (upright pieces on squares).
    pub fn true_board(&self) -> Board {
        let mut board = Board::empty();
        for (i, p) in self.pieces.iter().enumerate() {
            if let Location::Square(sq) = self.location(i) {
                let role = p.acting.unwrap_or(p.piece.role);
                board.set_piece_at(sq, Piece { role, ..p.piece });
            }
        }
        board
    }

    /// Number of pieces lying down (tilt > 10°).
    pub fn knocked_over(&self) -> usize {
        (0..self.pieces.len())
            .filter(|i| self.location(*i) == Location::KnockedOver)
            .count()
    }

    /// Index of the upright, unheld piece standing on `sq`, if any.
    pub fn piece_on(&self, sq: Square) -> Option<usize> {
        (0..self.pieces.len()).find(|i| self.location(*i) == Location::Square(sq))
    }

    /// Index of a reserve queen of `color` that is still off the board.
    pub fn reserve_queen(&self, color: Color) -> Option<usize> {
        (0..self.pieces.len()).find(|i| {
            let p = &self.pieces[*i];
            p.reserve && p.piece.color == color && self.location(*i) == Location::OffBoard
        })
    }

    /// Distance of a piece's centre from a square's centre, mm (horizontal).
    pub fn offset_from_square_mm(&self, index: usize, sq: Square) -> f64 {
        let (c, _) = self.piece_pose_mm(index);
        let t = frames::square_center_mm(&self.scene, u8::from(sq.file()), u8::from(sq.rank()));
        ((c[0] - t[0]).powi(2) + (c[1] - t[1]).powi(2)).sqrt()
    }

    /// The first free graveyard slot for a piece of `color` (no piece within
    /// 10 mm of its centre), board frame, mm — as a person would choose.
    pub fn next_graveyard_slot_mm(&mut self, color: Color) -> [f64; 2] {
        let slots = self.scene.graveyard.grid(color).slots_mm();
        let taken = |w: &World, s: [f64; 2]| {
            (0..w.pieces.len()).any(|i| {
                let (c, _) = w.piece_pose_mm(i);
                (c[0] - s[0]).hypot(c[1] - s[1]) < 10.0
            })
        };
        let k = color as usize;
        let free = slots
            .iter()
            .position(|s| !taken(self, *s))
            .unwrap_or(slots.len().saturating_sub(1));
        self.graveyard_used[k] = self.graveyard_used[k].max(free + 1);
        slots[free]
    }

    /// Pushes a piece sideways by (dx, dy) mm (fault injection: a bump).
    pub fn nudge_piece(&mut self, index: usize, d: [f64; 2]) {
        let body = &mut self.physics.bodies[self.pieces[index].body];
        let t = body.translation();
        body.set_translation(Vector::new(t.x + m(d[0]), t.y + m(d[1]), t.z), true);
    }

    // ── The simulated human's hand ───────────────────────────────────────

    /// Queues the hand to play a chess move physically: a captured piece goes
    /// to the graveyard first; castling moves king then rook; en passant
    /// removes the pawn beside; a promotion swaps the pawn for the reserve
    /// queen (or a captured piece of the promoted type, if one lies in the graveyard).
    ///
    /// Returns false (and queues nothing) if a piece the move needs is not
    /// where the move says.
    pub fn hand_play(&mut self, mv: &shakmaty::Move) -> bool {
        let jobs = match self.transfers_for(mv) {
            Some(j) => j,
            None => return false,
        };
        for j in jobs {
            self.hand.push(j);
        }
        true
    }

    /// The hand's jobs for a move (captured piece to the graveyard first,
    /// castling king first), without queueing them; `None` when a piece the
    /// move needs is not where it should be.
    pub fn hand_jobs_for(&mut self, mv: &shakmaty::Move) -> Option<Vec<HandJob>> {
        self.transfers_for(mv)
    }

    fn transfers_for(&mut self, mv: &shakmaty::Move) -> Option<Vec<HandJob>> {
        use shakmaty::Move as M;
        let sqc = |w: &World, sq: Square| {
            frames::square_center_mm(&w.scene, u8::from(sq.file()), u8::from(sq.rank()))
        };
        let mut jobs = Vec::new();
        match *mv {
            M::Normal {
                from,
                capture,
                to,
                promotion,
                ..
            } => {
                let mover = self.piece_on(from)?;
                if capture.is_some() {
                    let victim = self.piece_on(to)?;
                    let slot = self.next_graveyard_slot_mm(self.pieces[victim].piece.color);
                    jobs.push(HandJob::Transfer {
                        piece: victim,
                        to_mm: slot,
                        scatter: true,
                    });
                }
                if let Some(role) = promotion {
                    let color = self.pieces[mover].piece.color;
                    let slot = self.next_graveyard_slot_mm(color);
                    jobs.push(HandJob::Transfer {
                        piece: mover,
                        to_mm: slot,
                        scatter: true,
                    });
                    let new_piece = self.promotion_piece(color, role)?;
                    self.promoted(new_piece, role);
                    jobs.push(HandJob::Transfer {
                        piece: new_piece,
                        to_mm: sqc(self, to),
                        scatter: true,
                    });
                } else {
                    jobs.push(HandJob::Transfer {
                        piece: mover,
                        to_mm: sqc(self, to),
                        scatter: true,
                    });
                }
            }
            M::EnPassant { from, to } => {
                let mover = self.piece_on(from)?;
                let victim_sq = Square::from_coords(to.file(), from.rank());
                let victim = self.piece_on(victim_sq)?;
                let slot = self.next_graveyard_slot_mm(self.pieces[victim].piece.color);
                jobs.push(HandJob::Transfer {
                    piece: victim,
                    to_mm: slot,
                    scatter: true,
                });
                jobs.push(HandJob::Transfer {
                    piece: mover,
                    to_mm: sqc(self, to),
                    scatter: true,
                });
            }
            M::Castle { king, rook } => {
                let k = self.piece_on(king)?;
                let r = self.piece_on(rook)?;
                let side = shakmaty::CastlingSide::from_king_side(rook > king);
                let color = self.pieces[k].piece.color;
                let kt = side.king_to(color);
                let rt = side.rook_to(color);
                jobs.push(HandJob::Transfer {
                    piece: k,
                    to_mm: sqc(self, kt),
                    scatter: true,
                });
                jobs.push(HandJob::Transfer {
                    piece: r,
                    to_mm: sqc(self, rt),
                    scatter: true,
                });
            }
            M::Put { .. } => return None,
        }
        Some(jobs)
    }

    /// The body to put on the board when a pawn of `color` promotes to
    /// `role`, by the house rule robot control follows too
    /// (`robot::planner`): for a queen the reserve queen; else a piece of
    /// that type from the lowest graveyard slot; else the reserve queen;
    /// else the lowest-slot piece of the colour, pawns last.
    fn promotion_piece(&self, color: Color, role: Role) -> Option<usize> {
        let reserve_mm = if color == Color::White {
            self.scene.graveyard.white_reserve_queen_mm
        } else {
            self.scene.graveyard.black_reserve_queen_mm
        };
        let at_reserve = self.reserve_queen(color).filter(|i| {
            let (c, _) = self.piece_pose_mm(*i);
            (c[0] - reserve_mm[0]).hypot(c[1] - reserve_mm[1]) < 10.0
        });
        if role == Role::Queen && at_reserve.is_some() {
            return at_reserve;
        }
        let off_board = |i: usize| {
            self.pieces[i].piece.color == color && self.location(i) == Location::OffBoard
        };
        let in_slots = |ok: &dyn Fn(Role) -> bool| {
            self.scene
                .graveyard
                .grid(color)
                .slots_mm()
                .into_iter()
                .find_map(|slot| {
                    (0..self.pieces.len()).find(|i| {
                        let (c, _) = self.piece_pose_mm(*i);
                        off_board(*i)
                            && ok(self.pieces[*i].piece.role)
                            && (c[0] - slot[0]).hypot(c[1] - slot[1]) < 10.0
                    })
                })
        };
        in_slots(&|r| r == role)
            .or(at_reserve)
            .or_else(|| in_slots(&|r| r != Role::Pawn))
            .or_else(|| in_slots(&|_| true))
            // Somewhere off the board but in no slot (pushed away): still spare.
            .or_else(|| {
                (0..self.pieces.len()).find(|i| off_board(*i) && self.pieces[*i].piece.role == role)
            })
    }

    /// Piece `index` went onto the board for a pawn promoting to `role`:
    /// from now on it counts as that role (itself when it is one).
    pub fn promoted(&mut self, index: usize, role: Role) {
        let p = &mut self.pieces[index];
        p.acting = (p.piece.role != role).then_some(role);
    }

    // ── What the camera sees ─────────────────────────────────────────────

    /// Every visible thing, world frame.
    pub fn visuals(&self) -> Vec<Visual> {
        let mut out = Vec::with_capacity(128);
        self.visuals_into(&mut out);
        out
    }

    /// As [`World::visuals`], into a reused buffer.
    pub fn visuals_into(&self, out: &mut Vec<Visual>) {
        out.clear();
        let s = &self.scene;
        let b = &s.board;
        let yaw = Rotation::from_rotation_z(b.rotation_deg.to_radians() as f32);
        let c_board = 4.0 * b.square_mm;
        let centre =
            frames::nominal_from_physical_board(s) * nalgebra::Point2::new(c_board, c_board);
        let t = b.table_half_size_mm;
        if let Some(rgb) = b.floor_rgb {
            // Far below and wide enough to fill any view past the table.
            out.push(Visual {
                shape: VisualShape::Cuboid {
                    half: Vector::new(m(20_000.0), m(20_000.0), m(0.5)),
                },
                pose: Pose::from_translation(Vector::new(
                    m(c_board),
                    m(c_board),
                    -m(b.thickness_mm + FLOOR_BELOW_TABLE_MM),
                )),
                rgb,
            });
        }
        out.push(Visual {
            shape: VisualShape::Cuboid {
                half: Vector::new(m(t[0]), m(t[1]), m(0.5)),
            },
            pose: Pose::from_translation(Vector::new(
                m(c_board),
                m(c_board),
                -m(b.thickness_mm + 0.5),
            )),
            rgb: b.table_rgb,
        });
        for o in &s.objects {
            let [x, y, z] = o.size_mm;
            out.push(Visual {
                shape: VisualShape::Cuboid {
                    half: Vector::new(m(x / 2.0), m(y / 2.0), m(z / 2.0)),
                },
                pose: table_object_pose(s, o),
                rgb: o.rgb,
            });
        }
        // The graveyard mat is level with the board in the table's colour: the
        // camera sees it as table, so it is not drawn (no overdraw).
        // The board: its frame, four strips around the squares. Under the
        // squares the board's top is never seen (they stand on it, edge to
        // edge), so it is not drawn: a camera would draw the whole playing
        // area twice.
        let fw = b.frame_width_mm;
        let half = c_board + fw;
        let board_part = |x: f64, y: f64, hx: f64, hy: f64| Visual {
            shape: VisualShape::Cuboid {
                half: Vector::new(m(hx), m(hy), m(b.thickness_mm / 2.0)),
            },
            pose: Pose::from_parts(
                Vector::new(m(centre.x), m(centre.y), -m(b.thickness_mm / 2.0)),
                yaw,
            ) * Pose::from_translation(Vector::new(m(x), m(y), 0.0)),
            rgb: b.frame_rgb,
        };
        if fw > 0.0 {
            let mid = c_board + fw / 2.0;
            out.extend([
                board_part(0.0, -mid, half, fw / 2.0),
                board_part(0.0, mid, half, fw / 2.0),
                board_part(-mid, 0.0, fw / 2.0, c_board),
                board_part(mid, 0.0, fw / 2.0, c_board),
            ]);
        } else {
            out.push(board_part(0.0, 0.0, half, half));
        }
        for f in 0..8u8 {
            for r in 0..8u8 {
                let c = frames::square_center_mm(s, f, r);
                let light = (f + r) % 2 == 1;
                out.push(Visual {
                    shape: VisualShape::Cuboid {
                        half: Vector::new(m(b.square_mm / 2.0), m(b.square_mm / 2.0), m(0.05)),
                    },
                    pose: Pose::from_parts(
                        Vector::new(
                            m(c[0]),
                            m(c[1]),
                            m(BOARD_THICKNESS_VISUAL_MM) - m(0.05) + 0.00002,
                        ),
                        yaw,
                    ),
                    rgb: if light {
                        b.light_square_rgb
                    } else {
                        b.dark_square_rgb
                    },
                });
            }
        }
        for p in &self.pieces {
            let body = &self.physics.bodies[p.body];
            out.push(Visual {
                shape: VisualShape::Cylinder {
                    radius: m(p.diameter_mm / 2.0),
                    half_height: m(p.height_mm / 2.0),
                },
                pose: *body.position(),
                rgb: s.pieces.rgb(p.piece.color),
            });
        }
        let arm_halves = self.arm.part_half_extents_mm();
        for (i, h) in self.arm.bodies.iter().enumerate() {
            out.push(Visual {
                shape: VisualShape::Cuboid {
                    half: Vector::new(
                        m(arm_halves[i][0]),
                        m(arm_halves[i][1]),
                        m(arm_halves[i][2]),
                    ),
                },
                pose: *self.physics.bodies[*h].position(),
                rgb: if i >= 5 { s.arm.gripper.rgb } else { s.arm.rgb },
            });
        }
        let hand_halves = self.hand.part_half_extents_mm();
        for (i, h) in self.hand.bodies.iter().enumerate() {
            out.push(Visual {
                shape: VisualShape::Cuboid {
                    half: Vector::new(
                        m(hand_halves[i][0]),
                        m(hand_halves[i][1]),
                        m(hand_halves[i][2]),
                    ),
                },
                pose: *self.physics.bodies[*h].position(),
                rgb: s.hand.rgb,
            });
        }
    }

    /// Bit pattern of every piece pose (for determinism checks).
    pub fn pose_bits(&self) -> Vec<u32> {
        let mut out = Vec::with_capacity(self.pieces.len() * 7);
        for p in &self.pieces {
            let b = &self.physics.bodies[p.body];
            let t = b.translation();
            let r = b.rotation();
            out.extend([t.x, t.y, t.z, r.x, r.y, r.z, r.w].map(f32::to_bits));
        }
        out
    }
}

fn spawn_piece(
    physics: &mut PhysicsWorld,
    scene: &Scene,
    piece: Piece,
    at_mm: [f64; 2],
    yaw: f32,
    reserve: bool,
) -> SimPiece {
    let shape = scene.pieces.shape(piece.role);
    let hh = shape.height_mm / 2.0;
    let r = shape.diameter_mm / 2.0;
    let body = RigidBodyBuilder::dynamic()
        .pose(Pose::from_parts(
            Vector::new(m(at_mm[0]), m(at_mm[1]), m(hh)),
            Rotation::from_rotation_z(yaw),
        ))
        .linear_damping(0.2)
        .angular_damping(0.5);
    // rapier cylinders stand along local y; turn them to stand along z.
    let collider = ColliderBuilder::cylinder(m(hh), m(r))
        .rotation(Vector::X * std::f32::consts::FRAC_PI_2)
        .mass((shape.mass_g * 1e-3) as f32)
        .friction(scene.pieces.friction as f32)
        .restitution(scene.pieces.restitution as f32);
    let (handle, _) = physics.insert(body, collider);
    SimPiece {
        piece,
        body: handle,
        height_mm: shape.height_mm,
        diameter_mm: shape.diameter_mm,
        held: false,
        reserve,
        acting: None,
    }
}

/// Bounding box of graveyard slots and reserve queens, with a margin, mm.
/// How far the floor lies below the table top, mm (a table's height).
pub const FLOOR_BELOW_TABLE_MM: f64 = 750.0;

/// Where a box on the table stands: its centre, world frame.
fn table_object_pose(scene: &Scene, o: &TableObject) -> Pose {
    let top = -scene.board.thickness_mm;
    Pose::from_parts(
        Vector::new(
            m(o.centre_mm[0]),
            m(o.centre_mm[1]),
            m(top + o.size_mm[2] / 2.0),
        ),
        Rotation::from_rotation_z(o.rotation_deg.to_radians() as f32),
    )
}

pub fn graveyard_bounds(scene: &Scene) -> ([f64; 2], [f64; 2]) {
    let mut lo = [f64::MAX; 2];
    let mut hi = [f64::MIN; 2];
    let mut add = |p: [f64; 2]| {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    };
    for c in [Color::White, Color::Black] {
        for s in scene.graveyard.grid(c).slots_mm() {
            add(s);
        }
        add(scene.graveyard.reserve_queen_mm(c));
    }
    let margin = 20.0;
    (
        [lo[0] - margin, lo[1] - margin],
        [hi[0] + margin, hi[1] + margin],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_still_world_stays_put_and_a_woken_piece_still_falls() {
        let scene = Scene::default_scene();
        let mut w = World::new(&scene, &Board::default(), 1);
        w.run_for(3.0); // long enough for rapier to put them to sleep
        assert!(
            w.is_still(),
            "pieces on their squares sleep and the arm rests"
        );
        let before: Vec<[f64; 3]> = (0..w.pieces.len()).map(|i| w.piece_pose_mm(i).0).collect();
        w.run_for(2.0);
        let after: Vec<[f64; 3]> = (0..w.pieces.len()).map(|i| w.piece_pose_mm(i).0).collect();
        assert_eq!(before, after);

        let body = &mut w.physics.bodies[w.pieces[0].body];
        let t = body.translation();
        body.set_translation(Vector::new(t.x, t.y, t.z + m(5.0)), true);
        assert!(!w.is_still());
        w.run_for(1.0);
        let z = w.piece_pose_mm(0).0[2];
        assert!(
            (z - before[0][2]).abs() < 0.2,
            "fell back to {z} from {}",
            before[0][2] + 5.0
        );
    }
}
