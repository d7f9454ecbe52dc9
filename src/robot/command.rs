//! The command layer: high-level steps (open, close, go over a point at a
//! height, go down or up, park) → Robix script text with motion parameters,
//! coordinated `move`s and `pause`s (the RCS-6 dialect's wait).
//!
//! Two rules make the arm repeatable: each servo's units come from the
//! calibrated map of the direction it is about to move in (up or down), so
//! dead band and gear backlash are compensated without detours; and vertical
//! moves keep the approach angle and elbow of the pose above, in 5 mm steps,
//! so the grasp point stays over its target while α and with it the
//! effective length change (the paper's Figures 6–7).

use std::fmt::Write;

use serde::{Deserialize, Serialize};

use super::calibration::RobotCalibration;
use super::kinematics::{ArmModel, Elbow, IkResult};

/// Physical figures robot control takes from drawings and datasheets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gripper {
    /// Opening at gripper-servo angle 0°, mm, and its change per degree.
    pub opening_at_zero_deg_mm: f64,
    pub opening_mm_per_deg: f64,
    /// The widest the fingers open to take or release a piece, mm.
    pub open_mm: f64,
    /// Around a piece they open to its diameter plus this, mm (room for its
    /// placement scatter, yet clear of the neighbours).
    pub open_margin_mm: f64,
    /// How much narrower than the piece the fingers are told to close, mm.
    pub squeeze_mm: f64,
}

/// One high-level step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// Open the fingers around a piece of this diameter (or to `open_mm` at most).
    Open {
        diameter_mm: f64,
    },
    Close {
        diameter_mm: f64,
    },
    /// Go over a robot-frame point at a grasp-point height (a final pose).
    Over {
        point_mm: [f64; 2],
        height_mm: f64,
    },
    /// Straight down or up over the current point to a height (final pose at the end).
    Vertical {
        height_mm: f64,
    },
    Park,
}

/// Why a step cannot be written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    #[error("{point_mm:?} at {height_mm:.1} mm: {result}")]
    Unreachable {
        point_mm: [f64; 2],
        height_mm: f64,
        result: String,
    },
    #[error("a vertical move needs a point to be over first")]
    NoPoint,
}

/// Writes Robix script for steps; remembers where the arm was sent.
#[derive(Debug, Clone)]
pub struct CommandLayer {
    pub calibration: RobotCalibration,
    pub gripper: Gripper,
    arm: ArmModel,
    /// Last targets sent, units (servos 1–5).
    pub targets: [i32; 5],
    /// Where robot control believes each servo's joint stands, degrees
    /// (the calibrated maps' play: [`RobotCalibration::joint_after`]).
    believed_deg: [f64; 5],
    over: Option<([f64; 2], f64, f64, Elbow)>,
    /// The last script's targets after each move it sent, with the index of
    /// the step that sent it (for the clearance sweep).
    pub trace: Vec<(usize, [i32; 5])>,
    step: usize,
    /// How much wider than the piece to open at the `Open` step of that
    /// index instead of the gripper's `open_margin_mm`, mm.
    pub open_margins: std::collections::HashMap<usize, f64>,
}

/// Vertical moves go in steps of this size, mm.
pub const VERTICAL_STEP_MM: f64 = 5.0;
/// The last part of a vertical move goes in one move of this size, mm.
pub const FINAL_STEP_MM: f64 = 15.0;
/// In the final move each of servos 1–3 changes by at least this, units
/// (more than a hobby servo's dead band).
pub const MIN_FINAL_CHANGE_UNITS: i32 = 20;

impl CommandLayer {
    pub fn new(
        calibration: RobotCalibration,
        gripper: Gripper,
        start_units: [i32; 5],
    ) -> CommandLayer {
        let arm = calibration.arm_model();
        let believed_deg =
            std::array::from_fn(|i| calibration.maps[i].angle_deg(start_units[i] as f64));
        CommandLayer {
            calibration,
            gripper,
            arm,
            believed_deg,
            targets: start_units,
            over: None,
            trace: Vec::new(),
            step: 0,
            open_margins: Default::default(),
        }
    }

    /// Motion parameters the scripts assume.
    pub fn preamble(&self) -> String {
        "maxspd 1,2,3,4 40\naccdec 1,2,3,4 6\nmaxspd 5 60\naccdec 5 10\n".to_string()
    }

    fn gripper_units(&self, opening_mm: f64) -> i32 {
        let g = &self.gripper;
        let angle = (opening_mm - g.opening_at_zero_deg_mm) / g.opening_mm_per_deg;
        let u = self
            .calibration
            .units_directional(4, angle, self.targets[4], self.believed_deg[4])
            .unwrap_or(0);
        u.clamp(self.calibration.min_units[4], self.calibration.max_units[4])
    }

    /// Servo `i` is sent to `units`: the belief of its joint follows.
    fn moved(&mut self, i: usize, units: i32) {
        self.believed_deg[i] =
            self.calibration
                .joint_after(i, self.targets[i], units, self.believed_deg[i]);
        self.targets[i] = units;
    }

    fn emit_move(&mut self, out: &mut String, units: [i32; 4]) {
        let _ = writeln!(
            out,
            "move 1 to {}, 2 to {}, 3 to {}, 4 to {}",
            units[0], units[1], units[2], units[3]
        );
        let _ = writeln!(out, "pause 0");
        for (i, u) in units.into_iter().enumerate() {
            self.moved(i, u);
        }
        self.trace.push((self.step, self.targets));
    }

    /// The opening between the finger faces the robot believes gripper
    /// units give, mm.
    pub fn opening_mm(&self, units: i32) -> f64 {
        let g = &self.gripper;
        let angle = self.calibration.maps[4].angle_deg(units as f64);
        (g.opening_at_zero_deg_mm + g.opening_mm_per_deg * angle).max(0.0)
    }

    /// The arm model robot control plans with (the calibration's).
    pub fn arm(&self) -> &ArmModel {
        &self.arm
    }

    fn units_for(
        &self,
        r: &IkResult,
        point_mm: [f64; 2],
        height_mm: f64,
    ) -> Result<[i32; 4], CommandError> {
        let fail = |result: String| CommandError::Unreachable {
            point_mm,
            height_mm,
            result,
        };
        let s = r.solution().ok_or_else(|| fail(format!("{r:?}")))?;
        let mut u = [0; 4];
        for (i, slot) in u.iter_mut().enumerate() {
            *slot = self
                .calibration
                .units_directional(i, s.joints_deg[i], self.targets[i], self.believed_deg[i])
                .ok_or_else(|| fail("servo map not invertible".into()))?;
        }
        Ok(u)
    }

    /// Script text for the steps.
    ///
    /// # Errors
    /// A pose out of reach for the calibrated arm.
    pub fn script(&mut self, steps: &[Step]) -> Result<String, CommandError> {
        let mut out = String::new();
        self.trace.clear();
        self.trace.push((0, self.targets));
        for (index, step) in steps.iter().enumerate() {
            self.step = index;
            match *step {
                Step::Open { diameter_mm } => {
                    let margin = self
                        .open_margins
                        .get(&index)
                        .copied()
                        .unwrap_or(self.gripper.open_margin_mm);
                    let u = self.gripper_units(self.gripper.open_mm.min(diameter_mm + margin));
                    let _ = writeln!(out, "move 5 to {u}\npause 2");
                    self.moved(4, u);
                    self.trace.push((index, self.targets));
                }
                Step::Close { diameter_mm } => {
                    let u = self.gripper_units((diameter_mm - self.gripper.squeeze_mm).max(0.0));
                    let _ = writeln!(out, "move 5 to {u}\npause 2");
                    self.moved(4, u);
                    self.trace.push((index, self.targets));
                }
                Step::Over {
                    point_mm,
                    height_mm,
                } => {
                    let r = self.arm.solve(point_mm, height_mm);
                    let units = self.units_for(&r, point_mm, height_mm)?;
                    let s = *r.solution().expect("checked by units_for");
                    self.emit_move(&mut out, units);
                    self.over = Some((point_mm, height_mm, s.gamma_deg, s.elbow));
                }
                Step::Vertical { height_mm } => {
                    let (p, z0, gamma, elbow) = self.over.ok_or(CommandError::NoPoint)?;
                    // Small steps keep the grasp point over its target; the last
                    // FINAL_STEP_MM go in one move, large enough for every servo
                    // to leave its dead band in one direction.
                    let span = height_mm - z0;
                    let head = (span.abs() - FINAL_STEP_MM).max(0.0);
                    let n = (head / VERTICAL_STEP_MM).ceil() as usize;
                    let mut heights: Vec<f64> = (1..=n)
                        .map(|k| z0 + span.signum() * head * k as f64 / n as f64)
                        .collect();
                    heights.push(height_mm);
                    let last = heights.len() - 1;
                    for (k, z) in heights.into_iter().enumerate() {
                        let r = self.arm.solve_keeping(p, z, gamma, elbow);
                        let mut units = self.units_for(&r, p, z)?;
                        if k == last {
                            // A servo that would move less than its dead band might not
                            // move at all: step it back first, so the final move takes
                            // it there from a known side.
                            let before = [
                                self.targets[0],
                                self.targets[1],
                                self.targets[2],
                                self.targets[3],
                            ];
                            let mut pre = before;
                            let mut needed = false;
                            for i in 0..3 {
                                if (units[i] - before[i]).abs() < MIN_FINAL_CHANGE_UNITS {
                                    let dir = if units[i] >= before[i] { 1 } else { -1 };
                                    pre[i] = units[i] - dir * MIN_FINAL_CHANGE_UNITS;
                                    needed = true;
                                }
                            }
                            if needed {
                                self.emit_move(&mut out, pre);
                                // Re-derive the final units: the direction may have changed.
                                units = self.units_for(&r, p, z)?;
                            }
                        }
                        self.emit_move(&mut out, units);
                    }
                    self.over = Some((p, height_mm, gamma, elbow));
                }
                Step::Park => {
                    let p = self.calibration.park_units;
                    self.emit_move(&mut out, [p[0], p[1], p[2], p[3]]);
                    self.over = None;
                }
            }
        }
        Ok(out)
    }
}
