//! The simulated human's hand: a palm and two fingers that lift a piece from
//! where it truly stands, carry it above the others and set it down, with
//! seeded human-like scatter. The hand is in the world: the camera sees it.
//!
//! The hand may read ground truth (a person sees where a piece is); nothing in
//! the control path may.

use rand::Rng;
use rand_pcg::Pcg64;
use rapier3d::prelude::*;

use super::frames::{m, mm};
use super::world::SimPiece;
use crate::scene::Scene;

const PALM_ABOVE_GRASP_MM: f64 = 32.0;
const FINGER_THICKNESS_MM: f64 = 3.0;
/// Around a piece the fingers open to its diameter plus this, mm.
const OPEN_MARGIN_MM: f64 = 8.0;
const GRASP_BELOW_TOP_MM: f64 = 6.0;
const GRIP_PAUSE_S: f64 = 0.15;

/// One queued job for the hand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HandJob {
    /// Move a piece (index into the world's pieces) to a board-frame point, mm.
    /// `scatter`: add the person's placement scatter.
    Transfer {
        piece: usize,
        to_mm: [f64; 2],
        scatter: bool,
    },
    /// Hover over a board-frame point (mm, grasp point height) for a time, seconds.
    Hover { at_mm: [f64; 3], seconds: f64 },
    /// Go back to the rest position.
    Rest,
    /// Stay where the hand is for a time, seconds (a person thinking, or
    /// between the two touches of castling).
    Wait { seconds: f64 },
}

#[derive(Debug, Clone, Copy)]
enum Leg {
    Go {
        from: [f64; 3],
        to: [f64; 3],
        duration: f64,
    },
    Pause(f64),
    /// Set the fingers' opening, mm.
    Open(f64),
    Grip {
        piece: usize,
        yaw_delta: f64,
    },
    Release,
}

/// A person's placement error: (dx, dy) mm, Gaussian of `sigma_mm` per axis
/// capped at `max_mm`, and a turn about the axis (radians, Gaussian of `sigma_deg`).
pub fn scatter(rng: &mut Pcg64, sigma_mm: f64, max_mm: f64, sigma_deg: f64) -> (f64, f64, f64) {
    scatter_draw(rng, sigma_mm, max_mm, sigma_deg)
}

fn scatter_draw(rng: &mut Pcg64, sigma_mm: f64, max_mm: f64, sigma_deg: f64) -> (f64, f64, f64) {
    let mut n = || -> f64 {
        // Box–Muller from two uniforms: deterministic per seed.
        let u1: f64 = rng.random_range(1e-12..1.0);
        let u2: f64 = rng.random_range(0.0..1.0);
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    };
    let mut dx = n() * sigma_mm;
    let mut dy = n() * sigma_mm;
    let r = (dx * dx + dy * dy).sqrt();
    if r > max_mm {
        dx *= max_mm / r;
        dy *= max_mm / r;
    }
    (dx, dy, (n() * sigma_deg).to_radians())
}

/// The hand and its plan.
#[derive(Debug)]
pub struct SimHand {
    /// palm, finger +x, finger −x.
    pub bodies: [RigidBodyHandle; 3],
    pub size_mm: [f64; 3],
    position_mm: [f64; 3],
    opening_mm: f64,
    speed: f64,
    rest: [f64; 3],
    clearance: f64,
    scatter: f64,
    max_scatter: f64,
    scatter_rot: f64,
    tallest: f64,
    jobs: std::collections::VecDeque<HandJob>,
    legs: std::collections::VecDeque<Leg>,
    leg_t: f64,
    /// Held piece: index, offset from the grasp point (mm), yaw now and aimed at (rad).
    held: Option<(usize, [f64; 3], f64, f64)>,
}

impl SimHand {
    pub fn new(scene: &Scene, world: &mut PhysicsWorld) -> SimHand {
        let h = &scene.hand;
        let palm = world
            .insert(
                RigidBodyBuilder::kinematic_position_based(),
                ColliderBuilder::cuboid(
                    m(h.size_mm[0] / 2.0),
                    m(h.size_mm[1] / 2.0),
                    m(h.size_mm[2] / 2.0),
                ),
            )
            .0;
        let finger = || {
            ColliderBuilder::cuboid(
                m(FINGER_THICKNESS_MM / 2.0),
                m(6.0),
                m((PALM_ABOVE_GRASP_MM + 6.0) / 2.0),
            )
        };
        let fa = world
            .insert(RigidBodyBuilder::kinematic_position_based(), finger())
            .0;
        let fb = world
            .insert(RigidBodyBuilder::kinematic_position_based(), finger())
            .0;
        let hand = SimHand {
            bodies: [palm, fa, fb],
            size_mm: h.size_mm,
            position_mm: h.rest_mm,
            opening_mm: 30.0,
            speed: h.speed_mm_s,
            rest: h.rest_mm,
            clearance: h.carry_clearance_mm,
            scatter: h.scatter_mm,
            max_scatter: h.max_scatter_mm,
            scatter_rot: h.scatter_rotation_deg,
            tallest: scene.pieces.tallest_mm(),
            jobs: Default::default(),
            legs: Default::default(),
            leg_t: 0.0,
            held: None,
        };
        for (b, p) in hand.bodies.iter().zip(hand.part_poses()) {
            world.bodies[*b].set_position(p, true);
        }
        hand
    }

    /// Queues a job.
    pub fn push(&mut self, job: HandJob) {
        self.jobs.push_back(job);
    }

    /// Whether the hand has work queued or in progress.
    pub fn is_busy(&self) -> bool {
        !self.jobs.is_empty() || !self.legs.is_empty()
    }

    /// The grasp point between the fingertips, board frame, mm.
    pub fn position_mm(&self) -> [f64; 3] {
        self.position_mm
    }

    /// Part poses: palm above the grasp point, fingers either side of it.
    pub fn part_poses(&self) -> [Pose; 3] {
        let p = self.position_mm;
        let palm = Vector::new(
            m(p[0]),
            m(p[1]),
            m(p[2] + PALM_ABOVE_GRASP_MM + self.size_mm[2] / 2.0),
        );
        let fz = m(p[2] + (PALM_ABOVE_GRASP_MM - 6.0) / 2.0);
        let off = m(self.opening_mm / 2.0 + FINGER_THICKNESS_MM / 2.0);
        [
            Pose::from_translation(palm),
            Pose::from_translation(Vector::new(m(p[0]) + off, m(p[1]), fz)),
            Pose::from_translation(Vector::new(m(p[0]) - off, m(p[1]), fz)),
        ]
    }

    /// Half extents of the parts, mm.
    pub fn part_half_extents_mm(&self) -> [[f64; 3]; 3] {
        let f = [
            FINGER_THICKNESS_MM / 2.0,
            6.0,
            (PALM_ABOVE_GRASP_MM + 6.0) / 2.0,
        ];
        [
            [
                self.size_mm[0] / 2.0,
                self.size_mm[1] / 2.0,
                self.size_mm[2] / 2.0,
            ],
            f,
            f,
        ]
    }

    fn go(&mut self, from: [f64; 3], to: [f64; 3]) -> [f64; 3] {
        let d = ((to[0] - from[0]).powi(2) + (to[1] - from[1]).powi(2) + (to[2] - from[2]).powi(2))
            .sqrt();
        // Human reach: minimum-jerk-like, at least 0.15 s per leg.
        let duration = (1.5 * d / self.speed).max(0.15);
        self.legs.push_back(Leg::Go { from, to, duration });
        to
    }

    fn plan(&mut self, job: HandJob, pieces: &[SimPiece], world: &PhysicsWorld, rng: &mut Pcg64) {
        let start = self.position_mm;
        match job {
            HandJob::Transfer {
                piece,
                to_mm,
                scatter,
            } => {
                let p = &pieces[piece];
                let c = world.bodies[p.body].translation();
                let (cx, cy, cz) = (mm(c.x), mm(c.y), mm(c.z));
                let grasp_z = cz + p.height_mm / 2.0 - GRASP_BELOW_TOP_MM;
                let grip_height = p.height_mm - GRASP_BELOW_TOP_MM;
                let carry_z = self.tallest + self.clearance + grip_height;
                let (dx, dy, yaw) = if scatter {
                    scatter_draw(rng, self.scatter, self.max_scatter, self.scatter_rot)
                } else {
                    (0.0, 0.0, 0.0)
                };
                let above_src = [cx, cy, carry_z];
                let at_src = [cx, cy, grasp_z];
                let dst = [to_mm[0] + dx, to_mm[1] + dy];
                // Set down with the bottom 0.5 mm above the board.
                let place_z = 0.5 + grip_height;
                let above_dst = [dst[0], dst[1], carry_z];
                let at_dst = [dst[0], dst[1], place_z];
                self.legs
                    .push_back(Leg::Open(p.diameter_mm + OPEN_MARGIN_MM));
                let mut cur = self.go(start, above_src);
                cur = self.go(cur, at_src);
                self.legs.push_back(Leg::Grip {
                    piece,
                    yaw_delta: yaw,
                });
                self.legs.push_back(Leg::Pause(GRIP_PAUSE_S));
                cur = self.go(cur, above_src);
                cur = self.go(cur, above_dst);
                cur = self.go(cur, at_dst);
                self.legs.push_back(Leg::Release);
                self.legs
                    .push_back(Leg::Open(p.diameter_mm + OPEN_MARGIN_MM));
                self.legs.push_back(Leg::Pause(GRIP_PAUSE_S));
                let up = [at_dst[0], at_dst[1], carry_z];
                self.go(cur, up);
            }
            HandJob::Hover { at_mm, seconds } => {
                self.go(start, at_mm);
                self.legs.push_back(Leg::Pause(seconds));
            }
            HandJob::Wait { seconds } => {
                self.legs.push_back(Leg::Pause(seconds));
            }
            HandJob::Rest => {
                let rest = self.rest;
                let above = [start[0], start[1], start[2].max(rest[2])];
                let cur = self.go(start, above);
                self.go(cur, rest);
            }
        }
    }

    /// Advances the hand by `dt`.
    pub(crate) fn step(
        &mut self,
        dt: f64,
        world: &mut PhysicsWorld,
        pieces: &mut [SimPiece],
        rng: &mut Pcg64,
    ) {
        if self.legs.is_empty() {
            if let Some(job) = self.jobs.pop_front() {
                self.plan(job, pieces, world, rng);
                if self.jobs.is_empty() && !matches!(job, HandJob::Rest | HandJob::Wait { .. }) {
                    self.jobs.push_back(HandJob::Rest);
                }
            }
        }
        let mut remaining = dt;
        while remaining > 0.0 {
            let Some(leg) = self.legs.front().copied() else {
                break;
            };
            match leg {
                Leg::Go { from, to, duration } => {
                    let t = (self.leg_t + remaining).min(duration);
                    remaining -= t - self.leg_t;
                    self.leg_t = t;
                    let s = t / duration;
                    let s = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s); // minimum jerk
                    self.position_mm = [0, 1, 2].map(|i| from[i] + (to[i] - from[i]) * s);
                    if t >= duration {
                        self.legs.pop_front();
                        self.leg_t = 0.0;
                    } else {
                        break;
                    }
                }
                Leg::Pause(d) => {
                    let t = (self.leg_t + remaining).min(d);
                    remaining -= t - self.leg_t;
                    self.leg_t = t;
                    if t >= d {
                        self.legs.pop_front();
                        self.leg_t = 0.0;
                    } else {
                        break;
                    }
                }
                Leg::Grip { piece, yaw_delta } => {
                    let p = &mut pieces[piece];
                    let body = &mut world.bodies[p.body];
                    let c = body.translation();
                    let (yaw, _, _) = body.rotation().to_euler(rapier3d::glamx::EulerRot::ZYX);
                    body.set_body_type(RigidBodyType::KinematicPositionBased, true);
                    p.held = true;
                    let off = [
                        mm(c.x) - self.position_mm[0],
                        mm(c.y) - self.position_mm[1],
                        mm(c.z) - self.position_mm[2],
                    ];
                    self.held = Some((piece, off, yaw as f64, yaw as f64 + yaw_delta));
                    self.opening_mm = p.diameter_mm;
                    self.legs.pop_front();
                }
                Leg::Open(w) => {
                    self.opening_mm = w;
                    self.legs.pop_front();
                }
                Leg::Release => {
                    if let Some((piece, ..)) = self.held.take() {
                        let p = &mut pieces[piece];
                        let body = &mut world.bodies[p.body];
                        body.set_body_type(RigidBodyType::Dynamic, true);
                        body.set_linvel(Vector::ZERO, true);
                        body.set_angvel(Vector::ZERO, true);
                        p.held = false;
                    }
                    self.legs.pop_front();
                }
            }
        }
        for (b, p) in self.bodies.iter().zip(self.part_poses()) {
            world.bodies[*b].set_next_kinematic_position(p);
        }
        if let Some((piece, off, yaw, aim)) = &mut self.held {
            // The fingers turn the piece gradually, never in one jump.
            let turn = (*aim - *yaw).clamp(-1.5 * dt, 1.5 * dt);
            *yaw += turn;
            let c = Vector::new(
                m(self.position_mm[0] + off[0]),
                m(self.position_mm[1] + off[1]),
                m(self.position_mm[2] + off[2]),
            );
            world.bodies[pieces[*piece].body].set_next_kinematic_position(Pose::from_parts(
                c,
                Rotation::from_rotation_z(*yaw as f32),
            ));
        }
    }
}
