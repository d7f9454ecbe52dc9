//! The twin's calibration instruments: a ruler, a protractor and an
//! operator's eye. They read ground truth (with documented errors), which is
//! why they live in `sim`; robot calibration receives only their readings
//! through [`CalibrationBench`].
//!
//! - Ruler: lengths ± N(0, 0.3 mm).
//! - Protractor: joint angle ± N(0, 0.05°), read after the servo was driven
//!   there from below through the controller (Robix text) and had settled.
//! - Operator: jogs the arm until the grasp point is over the square's centre
//!   as they see it: an eye error uniform in a 1 mm-radius disc per corner.

use rand::Rng;
use shakmaty::Square;

use super::driver::SimDriver;
use super::{frames, reach, World};
use crate::robot::calibration::CalibrationBench;
use crate::robot::driver::ServoDriver;

/// Standard deviation of the ruler, mm.
pub const RULER_SIGMA_MM: f64 = 0.3;
/// Standard deviation of the protractor, degrees.
pub const PROTRACTOR_SIGMA_DEG: f64 = 0.05;
/// Radius of the operator's eye error, mm.
pub const EYE_ERROR_MM: f64 = 1.0;
/// How far under a target every final approach starts, units.
pub const APPROACH_UNITS: i32 = 40;

/// The instruments on a twin world.
pub struct SimBench<'w> {
    pub world: &'w mut World,
    /// Every native command the session sent (for the record).
    pub commands: usize,
}

fn gauss(rng: &mut rand_pcg::Pcg64) -> f64 {
    let u1: f64 = rng.random_range(1e-12..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl SimBench<'_> {
    fn send(&mut self, text: &str) {
        let mut d = SimDriver::new(self.world);
        // The session's own commands are well-formed; a refusal would be a bug in it.
        let _ = d.send(text);
        let _ = d.wait_motion();
        let _ = d.pause(0.1);
        self.commands += 1;
    }

    /// Drives servos 1–4 to `units`, each approached from below.
    fn go(&mut self, units: [i32; 4]) {
        let pre: Vec<String> = (0..4)
            .map(|i| format!("{} to {}", i + 1, units[i] - APPROACH_UNITS))
            .collect();
        self.send(&format!("move {}", pre.join(", ")));
        let fin: Vec<String> = (0..4)
            .map(|i| format!("{} to {}", i + 1, units[i]))
            .collect();
        self.send(&format!("move {}", fin.join(", ")));
    }
}

impl CalibrationBench for SimBench<'_> {
    fn measure_lengths(&mut self) -> [f64; 5] {
        let a = self.world.scene.arm.clone();
        let rng = &mut self.world.rng;
        [a.l1_mm, a.l2_mm, a.l3_mm, a.l4_mm, a.gripper_length_mm]
            .map(|l| l + gauss(rng) * RULER_SIGMA_MM)
    }

    fn protractor(&mut self, servo: usize, units: i32, from_below: bool) -> f64 {
        let pre = if from_below {
            units - APPROACH_UNITS
        } else {
            units + APPROACH_UNITS
        };
        self.send(&format!("move {} to {}", servo + 1, pre));
        self.send(&format!("move {} to {}", servo + 1, units));
        let truth = self.world.arm.true_joint_deg()[servo];
        truth + gauss(&mut self.world.rng) * PROTRACTOR_SIGMA_DEG
    }

    fn jog_over(&mut self, square: Square, start: [i32; 4]) -> [i32; 4] {
        let scene = self.world.scene.clone();
        let target =
            frames::square_center_mm(&scene, u8::from(square.file()), u8::from(square.rank()));
        let (r, a) = {
            let rng = &mut self.world.rng;
            (
                EYE_ERROR_MM * rng.random_range(0.0f64..1.0).sqrt(),
                rng.random_range(0.0..std::f64::consts::TAU),
            )
        };
        let seen = [target[0] + r * a.cos(), target[1] + r * a.sin()];
        let arm = reach::true_arm_model(&scene);
        let mut units = start;
        self.go(units);
        for _ in 0..30 {
            let g = self.world.arm.pose().grasp_mm;
            let err = [seen[0] - g[0], seen[1] - g[1]];
            if err[0].hypot(err[1]) < 0.15 {
                break;
            }
            // The operator's skill: which servo to nudge and how much, from the
            // arm's true geometry (a person learns it by watching).
            let joints =
                [0, 1, 2, 3].map(|i| scene.arm.servos[i].true_map.angle_deg(units[i] as f64));
            let board_of = |q: [f64; 3]| {
                let h = scene.arm.base_heading_deg.to_radians();
                let (x, y) = (q[0], q[1]);
                [
                    scene.arm.base_mm[0] + x * h.cos() - y * h.sin(),
                    scene.arm.base_mm[1] + x * h.sin() + y * h.cos(),
                ]
            };
            let base = board_of(arm.forward(joints));
            let mut jac = nalgebra::Matrix2x3::zeros();
            for j in 0..3 {
                let mut jj = joints;
                jj[j] += 0.01;
                let p = board_of(arm.forward(jj));
                jac[(0, j)] = (p[0] - base[0]) / 0.01;
                jac[(1, j)] = (p[1] - base[1]) / 0.01;
            }
            let pinv = match jac.pseudo_inverse(1e-9) {
                Ok(p) => p,
                Err(_) => break,
            };
            let d = pinv * nalgebra::Vector2::new(err[0], err[1]);
            for j in 0..3 {
                let per_unit = scene.arm.servos[j].true_map.scale_deg_per_unit;
                units[j] += (d[j] / per_unit).round() as i32;
            }
            self.go(units);
        }
        units
    }
}
