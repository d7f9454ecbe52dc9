//! The simulated Robix arm: controller box → servos → kinematic rapier bodies,
//! plus the gripper and its grasp.
//!
//! Segments 1–3 turn about vertical axes in the arm plane; segment 4 tilts up
//! by α on segment 3; the gripper hangs perpendicular to segment 4. Every body
//! is kinematic, posed each step from the servos' *true* output angles, so the
//! arm pushes whatever it meets (pieces are dynamic).
//!
//! **Grasp model: attach on contact, with a physically argued capture
//! radius.** While the gripper closes, a piece whose axis lies within
//! its capture radius of the gripper axis (`scene::Gripper::capture_radius_mm`:
//! cup radius + chamfer − head radius, per piece type), with the grasp point
//! between 40 % of its height and its top, is taken once the fingers reach its
//! diameter: the hemispherical cups then centre it over `CENTRING_S` and it
//! hangs plumb from them (the cups hold its head like a ball joint). A piece
//! further off-centre is not taken: the kinematic fingers close on it and push
//! it, as real fingers would — a bad grasp disturbs the piece, never succeeds.

use rapier3d::prelude::*;

use super::controller::ControllerBox;
use super::frames::{m, mm};
use super::servo::ServoModel;
use crate::scene::{self, Scene};

/// Time the cups take to centre a captured piece, seconds.
pub const CENTRING_S: f64 = 0.15;
/// Controller frame period, seconds (Robix updates set-points every 20 ms).
pub const CONTROLLER_FRAME_S: f64 = 0.02;
/// Channels on the RCS-6 box (servo 6 — gripper rotation — is not fitted).
pub const CHANNELS: usize = 6;
/// Thickness of the segments (visual and collision), mm: the drawing's.
pub const SEGMENT_THICKNESS_MM: f64 = 6.0;

/// The arm's geometry as built (true, from the scene).
#[derive(Debug, Clone)]
pub struct ArmGeometry {
    pub base_mm: [f64; 2],
    pub heading_rad: f64,
    pub plane_mm: f64,
    pub l: [f64; 4],
    pub h_mm: f64,
    pub width_mm: f64,
    pub gripper: scene::Gripper,
}

impl ArmGeometry {
    pub fn from_scene(s: &Scene) -> ArmGeometry {
        let a = &s.arm;
        let l = a.true_lengths_mm();
        ArmGeometry {
            base_mm: a.true_base_mm(),
            heading_rad: a.true_base_heading_deg().to_radians(),
            plane_mm: a.true_plane_height_mm(),
            l: [l[0], l[1], l[2], l[3]],
            h_mm: l[4],
            width_mm: a.segment_width_mm,
            gripper: a.gripper.clone(),
        }
    }

    /// Forward kinematics from joint angles (°: base, shoulder, wrist, tilt α).
    pub fn pose(&self, joints_deg: [f64; 4], opening_mm: f64) -> ArmPose {
        let [t1, t2, t3, alpha] = joints_deg.map(f64::to_radians);
        let h1 = self.heading_rad + t1;
        let h2 = h1 + t2;
        let h3 = h2 + t3;
        let b = self.base_mm;
        let j1 = [b[0] + self.l[0] * h1.cos(), b[1] + self.l[0] * h1.sin()];
        let j2 = [j1[0] + self.l[1] * h2.cos(), j1[1] + self.l[1] * h2.sin()];
        let j3 = [j2[0] + self.l[2] * h3.cos(), j2[1] + self.l[2] * h3.sin()];
        let reach = self.l[3] * alpha.cos() + self.h_mm * alpha.sin();
        let grasp = [
            j3[0] + reach * h3.cos(),
            j3[1] + reach * h3.sin(),
            self.plane_mm + self.l[3] * alpha.sin() - self.h_mm * alpha.cos(),
        ];
        ArmPose {
            joints_mm: [b, j1, j2, j3],
            headings_rad: [h1, h2, h3],
            alpha_rad: alpha,
            grasp_mm: grasp,
            opening_mm,
        }
    }
}

/// Where every part of the arm is, board frame, mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPose {
    /// Base axis, then the ends of segments 1, 2 and 3 (the tilt axis).
    pub joints_mm: [[f64; 2]; 4],
    /// Headings of segments 1–3.
    pub headings_rad: [f64; 3],
    pub alpha_rad: f64,
    /// The grasp point between the fingers.
    pub grasp_mm: [f64; 3],
    /// Opening between the finger faces.
    pub opening_mm: f64,
}

/// A piece held by the gripper.
#[derive(Debug, Clone, Copy)]
pub struct Held {
    pub piece: usize,
    /// Offset of the piece axis from the gripper axis at capture, mm.
    offset_mm: [f64; 2],
    /// Height of the grasp point above the piece's bottom, mm.
    grip_height_mm: f64,
    diameter_mm: f64,
    since_s: f64,
    start_rotation: Rotation,
    yaw: f32,
}

/// The simulated arm.
#[derive(Debug)]
pub struct SimArm {
    pub geometry: ArmGeometry,
    pub controller: ControllerBox,
    servos: Vec<ServoModel>,
    /// base, seg1, seg2, seg3, seg4, palm, finger +n, finger −n.
    pub bodies: [RigidBodyHandle; 8],
    pub held: Option<Held>,
    last_opening_mm: f64,
    clock_s: f64,
}

/// The palm ends this far above the grasp point, mm: above the top of a held
/// piece (held `grip_below_top_mm` under its top), with 6 mm to spare for the
/// palm's tilt.
fn palm_clearance(g: &ArmGeometry) -> f64 {
    palm_clearance_mm(&g.gripper)
}

/// The gripper's drawing: the palm ends this far above the grasp point, mm.
pub fn palm_clearance_mm(g: &scene::Gripper) -> f64 {
    g.grip_below_top_mm + 6.0
}

/// Length of the palm from the end of segment 4 along the gripper, mm.
fn palm_length(g: &ArmGeometry) -> f64 {
    (g.h_mm - palm_clearance(g)).max(1.0)
}

/// Half extents (mm) of the arm's parts, in body order.
fn part_half_extents(g: &ArmGeometry) -> [[f64; 3]; 8] {
    let w = g.width_mm / 2.0;
    let t = SEGMENT_THICKNESS_MM / 2.0;
    let gr = &g.gripper;
    let finger_len = gr.finger_length_mm + palm_clearance(g);
    [
        [w, w, g.plane_mm / 2.0],
        [g.l[0] / 2.0, w, t],
        [g.l[1] / 2.0, w, t],
        [g.l[2] / 2.0, w, t],
        [g.l[3] / 2.0, w, t],
        [t, w, palm_length(g) / 2.0],
        [
            gr.finger_width_mm / 2.0,
            gr.finger_thickness_mm / 2.0,
            finger_len / 2.0,
        ],
        [
            gr.finger_width_mm / 2.0,
            gr.finger_thickness_mm / 2.0,
            finger_len / 2.0,
        ],
    ]
}

impl SimArm {
    /// Builds the arm's bodies in `world`, the servos at the scene's start units.
    pub fn new(scene: &Scene, world: &mut PhysicsWorld) -> SimArm {
        let geometry = ArmGeometry::from_scene(scene);
        let servos: Vec<ServoModel> = scene
            .arm
            .servos
            .iter()
            .zip(scene.arm.start_units)
            .map(|(s, u)| ServoModel::new(s, u))
            .collect();
        let mut controller = ControllerBox::new(CHANNELS, CONTROLLER_FRAME_S);
        for (i, s) in scene.arm.servos.iter().enumerate() {
            if let Some(p) = controller.params_mut(i) {
                p.minpos = s.min_units as f64;
                p.maxpos = s.max_units as f64;
            }
            controller.set_position(i, scene.arm.start_units[i]);
        }
        let halves = part_half_extents(&geometry);
        let bodies = halves.map(|h| {
            world
                .insert(
                    RigidBodyBuilder::kinematic_position_based(),
                    ColliderBuilder::cuboid(m(h[0]), m(h[1]), m(h[2])).friction(0.8),
                )
                .0
        });
        let mut arm = SimArm {
            geometry,
            controller,
            servos,
            bodies,
            held: None,
            last_opening_mm: 0.0,
            clock_s: 0.0,
        };
        arm.last_opening_mm = arm.opening_mm();
        let poses = arm.part_poses();
        for (b, p) in arm.bodies.iter().zip(poses) {
            world.bodies[*b].set_position(p, true);
        }
        arm
    }

    /// Servo telemetry: commanded units of servo `i` (0-based). The only readout.
    pub fn commanded_units(&self, i: usize) -> f64 {
        self.servos.get(i).map_or(0.0, |s| s.commanded_units())
    }

    /// True joint angles, degrees (ground truth: instruments and reports only).
    pub fn true_joint_deg(&self) -> [f64; 5] {
        let mut out = [0.0; 5];
        for (o, s) in out.iter_mut().zip(&self.servos) {
            *o = s.output_deg();
        }
        out
    }

    /// Whether any servo motor is turning or any controller profile is running.
    pub fn is_moving(&self) -> bool {
        self.controller.is_moving() || self.servos.iter().any(|s| s.is_moving())
    }

    /// Opening between the finger faces from the gripper servo, mm.
    pub fn opening_mm(&self) -> f64 {
        let g = &self.geometry.gripper;
        let raw = g.opening_at_zero_deg_mm + g.opening_mm_per_deg * self.servos[4].output_deg();
        let raw = raw.max(0.0);
        match &self.held {
            Some(h) => raw.max(h.diameter_mm),
            None => raw,
        }
    }

    /// True pose of the whole arm.
    pub fn pose(&self) -> ArmPose {
        let j = self.true_joint_deg();
        self.geometry
            .pose([j[0], j[1], j[2], j[3]], self.opening_mm())
    }

    /// Poses of the 8 parts, world frame (m).
    pub fn part_poses(&self) -> [Pose; 8] {
        let g = &self.geometry;
        let p = self.pose();
        let z_plane = g.plane_mm;
        let yaw = |h: f64| Rotation::from_rotation_z(h as f32);
        let seg = |a: [f64; 2], b: [f64; 2], h: f64| {
            Pose::from_parts(
                Vector::new(m((a[0] + b[0]) / 2.0), m((a[1] + b[1]) / 2.0), m(z_plane)),
                yaw(h),
            )
        };
        let [b, j1, j2, j3] = p.joints_mm;
        let [h1, h2, h3] = p.headings_rad;
        let base = Pose::from_parts(Vector::new(m(b[0]), m(b[1]), m(z_plane / 2.0)), yaw(h1));
        let tilt = yaw(h3) * Rotation::from_rotation_y(-(p.alpha_rad as f32));
        let j3v = Vector::new(m(j3[0]), m(j3[1]), m(z_plane));
        let along4 = tilt * Vector::X;
        let down = tilt * Vector::NEG_Z;
        let across = tilt * Vector::Y;
        let seg4 = Pose::from_parts(j3v + along4 * m(g.l[3] / 2.0), tilt);
        let end4 = j3v + along4 * m(g.l[3]);
        let palm = Pose::from_parts(end4 + down * m(palm_length(g) / 2.0), tilt);
        let grasp = end4 + down * m(g.h_mm);
        let gr = &g.gripper;
        let finger_len = gr.finger_length_mm + palm_clearance(g);
        let finger_centre = grasp + down * m(finger_len / 2.0 - palm_clearance(g));
        let off = m(p.opening_mm / 2.0 + gr.finger_thickness_mm / 2.0);
        let fa = Pose::from_parts(finger_centre + across * off, tilt);
        let fb = Pose::from_parts(finger_centre - across * off, tilt);
        [
            base,
            seg(b, j1, h1),
            seg(j1, j2, h2),
            seg(j2, j3, h3),
            seg4,
            palm,
            fa,
            fb,
        ]
    }

    /// Half extents of the parts, mm.
    pub fn part_half_extents_mm(&self) -> [[f64; 3]; 8] {
        part_half_extents(&self.geometry)
    }

    /// Advances controller, servos, bodies and grasp by `dt`.
    pub(crate) fn step(
        &mut self,
        dt: f64,
        world: &mut PhysicsWorld,
        pieces: &mut [super::world::SimPiece],
    ) {
        self.clock_s += dt;
        self.controller.step(dt);
        for (i, s) in self.servos.iter_mut().enumerate() {
            if let Some(p) = self.controller.params(i) {
                if p.powered {
                    s.command(p.pulse_units(self.controller.position(i)));
                }
            }
            s.step(dt);
        }
        let poses = self.part_poses();
        for (b, p) in self.bodies.iter().zip(poses) {
            world.bodies[*b].set_next_kinematic_position(p);
        }
        self.update_grasp(world, pieces);
    }

    fn update_grasp(&mut self, world: &mut PhysicsWorld, pieces: &mut [super::world::SimPiece]) {
        let raw_opening = {
            let g = &self.geometry.gripper;
            (g.opening_at_zero_deg_mm + g.opening_mm_per_deg * self.servos[4].output_deg()).max(0.0)
        };
        let closing = raw_opening < self.last_opening_mm - 1e-9;
        self.last_opening_mm = raw_opening;
        let pose = self.pose();
        let gp = pose.grasp_mm;
        if let Some(h) = self.held {
            if raw_opening > h.diameter_mm + 1.0 {
                // Release: the piece is dynamic again, at rest where it is.
                let body = &mut world.bodies[pieces[h.piece].body];
                body.set_body_type(RigidBodyType::Dynamic, true);
                body.set_linvel(Vector::ZERO, true);
                body.set_angvel(Vector::ZERO, true);
                pieces[h.piece].held = false;
                self.held = None;
            } else {
                let t = ((self.clock_s - h.since_s) / CENTRING_S).clamp(0.0, 1.0);
                let k = 1.0 - t;
                let shape_h = pieces[h.piece].height_mm;
                let centre = Vector::new(
                    m(gp[0] + h.offset_mm[0] * k),
                    m(gp[1] + h.offset_mm[1] * k),
                    m(gp[2] - h.grip_height_mm + shape_h / 2.0),
                );
                let plumb = Rotation::from_rotation_z(h.yaw);
                let rot = h.start_rotation.slerp(plumb, t as f32);
                world.bodies[pieces[h.piece].body]
                    .set_next_kinematic_position(Pose::from_parts(centre, rot));
            }
            return;
        }
        if !closing {
            return;
        }
        let gripper = &self.geometry.gripper;
        let mut best: Option<(usize, f64)> = None;
        for (i, p) in pieces.iter().enumerate() {
            if p.held {
                continue;
            }
            let cap = gripper.capture_radius_mm(p.diameter_mm);
            let body = &world.bodies[p.body];
            let c = body.translation();
            let up = *body.rotation() * Vector::Z;
            if up.z < 0.9 {
                continue; // lying on its side: the cups cannot enclose it
            }
            let bottom = mm(c.z) - p.height_mm / 2.0;
            let dx = gp[0] - mm(c.x);
            let dy = gp[1] - mm(c.y);
            let d = (dx * dx + dy * dy).sqrt();
            let rel = gp[2] - bottom;
            if d <= cap
                && rel >= 0.4 * p.height_mm
                && rel <= p.height_mm + 1.0
                && raw_opening <= p.diameter_mm + 0.5
                && best.is_none_or(|(_, bd)| d < bd)
            {
                best = Some((i, d));
            }
        }
        if let Some((i, _)) = best {
            let body = &mut world.bodies[pieces[i].body];
            let c = body.translation();
            let rot = *body.rotation();
            let (yaw, _, _) = rot.to_euler(rapier3d::glamx::EulerRot::ZYX);
            body.set_body_type(RigidBodyType::KinematicPositionBased, true);
            pieces[i].held = true;
            self.held = Some(Held {
                piece: i,
                offset_mm: [mm(c.x) - gp[0], mm(c.y) - gp[1]],
                grip_height_mm: gp[2] - (mm(c.z) - pieces[i].height_mm / 2.0),
                diameter_mm: pieces[i].diameter_mm,
                since_s: self.clock_s,
                start_rotation: rot,
                yaw,
            });
        }
    }
}
