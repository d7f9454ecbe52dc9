//! The twin's calibration instruments: a ruler, a protractor and an
//! operator's eye. They read ground truth (with documented errors), which is
//! why they live in `sim`; robot calibration receives only their readings
//! through [`CalibrationBench`].
//!
//! The arm they measure is the one *as built* (`arm.as_built` in the scene),
//! not its drawing, and they are no better than a person's:
//!
//! - Ruler: a steel rule read to its half-millimetre marks: every length
//!   (l1–l4, h, and the height of the segments' plane above the board) is
//!   off by an error uniform in ±0.5 mm.
//! - Protractor: joint angle ± N(0, 0.5°), read after the servo was driven
//!   there through the controller (Robix text) from the side asked for and
//!   had settled.
//! - Operator: jogs the arm until the grasp point is over the square's centre
//!   as they see it: an eye error uniform in a 1 mm-radius disc per corner.
//!   They steer by the drawing (drawn lengths, the datasheet's °/unit, the
//!   drawn mounting), so each nudge misses a little and they nudge again.

use rand::Rng;
use shakmaty::Square;

use super::driver::SimDriver;
use super::{frames, World};
use crate::robot::calibration::CalibrationBench;
use crate::robot::driver::ServoDriver;
use crate::robot::nominal;

/// Largest error of a ruler reading, mm (uniform within ±).
pub const RULER_ERROR_MM: f64 = 0.5;
/// Standard deviation of the protractor, degrees.
pub const PROTRACTOR_SIGMA_DEG: f64 = 0.5;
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
    fn ruler(&mut self, truth_mm: f64) -> f64 {
        truth_mm
            + self
                .world
                .rng
                .random_range(-RULER_ERROR_MM..=RULER_ERROR_MM)
    }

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
        let truth = self.world.scene.arm.true_lengths_mm();
        truth.map(|l| self.ruler(l))
    }

    fn measure_plane_height(&mut self) -> f64 {
        let truth = self.world.scene.arm.true_plane_height_mm();
        self.ruler(truth)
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
        let target = frames::square_center_mm(
            &self.world.scene,
            u8::from(square.file()),
            u8::from(square.rank()),
        );
        self.jog_to(target, start)
    }

    fn jog_over_mark(&mut self, _mark: usize, table_mm: [f64; 2], start: [i32; 4]) -> [i32; 4] {
        // The marks are where the table's drawing puts them: the table is the
        // frame everything else is drawn in.
        self.jog_to(table_mm, start)
    }
}

impl SimBench<'_> {
    /// The operator's jogging until they see the grasp point over `target`
    /// (table frame, mm, the truth), from `start` units.
    fn jog_to(&mut self, target: [f64; 2], start: [i32; 4]) -> [i32; 4] {
        let scene = self.world.scene.clone();
        let (r, a) = {
            let rng = &mut self.world.rng;
            (
                EYE_ERROR_MM * rng.random_range(0.0f64..1.0).sqrt(),
                rng.random_range(0.0..std::f64::consts::TAU),
            )
        };
        let seen = [target[0] + r * a.cos(), target[1] + r * a.sin()];
        let drawing = nominal::arm_model(&scene);
        let layout = crate::rig::robot_layout(&scene);
        let mut units = start;
        self.go(units);
        for _ in 0..30 {
            let g = self.world.arm.pose().grasp_mm;
            let err = [seen[0] - g[0], seen[1] - g[1]];
            if err[0].hypot(err[1]) < 0.15 {
                break;
            }
            // The operator's skill: which servo to nudge and how much, from the
            // arm's drawing and the datasheet's °/unit (the truth they only see).
            let board_of = |u: [i32; 4]| {
                let joints = nominal::joints_for_units(&scene, &u);
                let r = drawing.forward(joints);
                layout.table_point([r[0], r[1]])
            };
            let base = board_of(units);
            let mut jac = nalgebra::Matrix2x3::zeros();
            for j in 0..3 {
                let mut uu = units;
                uu[j] += 10;
                let p = board_of(uu);
                jac[(0, j)] = (p[0] - base[0]) / 10.0;
                jac[(1, j)] = (p[1] - base[1]) / 10.0;
            }
            let pinv = match jac.pseudo_inverse(1e-9) {
                Ok(p) => p,
                Err(_) => break,
            };
            let d = pinv * nalgebra::Vector2::new(err[0], err[1]);
            for j in 0..3 {
                units[j] += d[j].round() as i32;
            }
            self.go(units);
        }
        units
    }
}
