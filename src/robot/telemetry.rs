//! Host-side telemetry: what the host has told the controller, kept on the
//! host, so that anything that needs to know where the arm is heading (the
//! safety mask, jogging in the GUI) works over any port — a real controller
//! on a serial line reports nothing back unless asked.
//!
//! [`SetPoints`] follows the native-command stream (`move`/`jump` with
//! `to`/`by`, `minpos`/`maxpos`/`initpos` limits, `restart`) as the
//! controller would apply it, and keeps for each servo where the last
//! motion started and where it ends: while it runs the arm is somewhere on
//! that sweep. [`Tracked`] is a driver wrapper that feeds it every command
//! the controller accepted.

use super::driver::{DriverError, ServoDriver};
use super::robix::parser::{self, Command, Limit, MoveOp, Pos, Servos};
use super::robix::Dialect;

/// Servos the host follows (1–5: base, shoulder, wrist, tilt, gripper).
pub const SERVOS: usize = 5;

/// The set-points the host has sent, per servo (0-based), Robix units.
#[derive(Debug, Clone, PartialEq)]
pub struct SetPoints {
    from: [f64; SERVOS],
    to: [f64; SERVOS],
    min: [f64; SERVOS],
    max: [f64; SERVOS],
    init: [f64; SERVOS],
    dialect: Dialect,
}

impl SetPoints {
    /// Set-points at connection: where the arm stands (the operator leaves
    /// it parked; robot calibration knows the park pose).
    pub fn new(start_units: [f64; SERVOS], dialect: Dialect) -> SetPoints {
        SetPoints {
            from: start_units,
            to: start_units,
            min: [-1400.0; SERVOS],
            max: [1400.0; SERVOS],
            init: [0.0; SERVOS],
            dialect,
        }
    }

    /// The set-point last sent to a servo (0-based), units.
    pub fn target(&self, servo: usize) -> f64 {
        self.to.get(servo).copied().unwrap_or(0.0)
    }

    /// All targets.
    pub fn targets(&self) -> [f64; SERVOS] {
        self.to
    }

    /// `n + 1` poses along the last motion, from where it started to its
    /// target (joint space, evenly): the arm is somewhere on this sweep.
    pub fn sweep(&self, n: usize) -> Vec<[f64; SERVOS]> {
        let n = n.max(1);
        (0..=n)
            .map(|k| {
                let t = k as f64 / n as f64;
                std::array::from_fn(|i| self.from[i] + (self.to[i] - self.from[i]) * t)
            })
            .collect()
    }

    fn channels(servos: &Servos) -> Vec<usize> {
        match servos {
            Servos::All => (0..SERVOS).collect(),
            Servos::List(v) => v
                .iter()
                .map(|s| usize::from(*s).wrapping_sub(1))
                .filter(|c| *c < SERVOS)
                .collect(),
        }
    }

    /// Follows one native command the controller accepted.
    pub fn observe(&mut self, native: &str) {
        let Ok(cmd) = parser::parse_native(native, self.dialect) else {
            return;
        };
        match cmd {
            Command::Move { groups, .. } => {
                let mut moved = [false; SERVOS];
                for g in &groups {
                    for c in SetPoints::channels(&g.servos) {
                        let want = match g.op {
                            MoveOp::To(Pos::Units(u)) => f64::from(u),
                            MoveOp::To(Pos::Minpos) => self.min[c],
                            MoveOp::To(Pos::Maxpos) => self.max[c],
                            MoveOp::To(Pos::Initpos) => self.init[c],
                            MoveOp::By(d) => self.to[c] + f64::from(d),
                        };
                        moved[c] = true;
                        self.from[c] = self.to[c];
                        self.to[c] = want.clamp(self.min[c], self.max[c]);
                    }
                }
                // Servos this command does not name have arrived.
                for ((from, to), moved) in self.from.iter_mut().zip(&self.to).zip(moved) {
                    if !moved {
                        *from = *to;
                    }
                }
            }
            Command::Limit {
                limit,
                servos,
                value,
            } => {
                for c in SetPoints::channels(&servos) {
                    match limit {
                        Limit::Minpos => self.min[c] = value.map_or(-1400.0, f64::from),
                        Limit::Maxpos => self.max[c] = value.map_or(1400.0, f64::from),
                        Limit::Initpos => self.init[c] = value.map_or(0.0, f64::from),
                        Limit::P0pos => {}
                    }
                }
            }
            Command::Restart => {
                self.from = self.to;
                self.to = self.init;
            }
            _ => {}
        }
    }
}

/// A driver that tells [`SetPoints`] every command the controller accepted.
pub struct Tracked<'a> {
    pub inner: &'a mut dyn ServoDriver,
    pub set_points: &'a mut SetPoints,
}

impl ServoDriver for Tracked<'_> {
    fn send(&mut self, native: &str) -> Result<(), DriverError> {
        self.inner.send(native)?;
        self.set_points.observe(native);
        Ok(())
    }
    fn wait_motion(&mut self) -> Result<(), DriverError> {
        self.inner.wait_motion()?;
        // Motion has finished: every servo stands at its target.
        self.set_points.from = self.set_points.to;
        Ok(())
    }
    fn pause(&mut self, seconds: f64) -> Result<(), DriverError> {
        self.inner.pause(seconds)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follows_moves_limits_and_restart() {
        let mut s = SetPoints::new([0.0, 10.0, 20.0, 30.0, 40.0], Dialect::Lpt);
        s.observe("move 1 to 500, 2 by -20");
        assert_eq!(s.targets(), [500.0, -10.0, 20.0, 30.0, 40.0]);
        assert_eq!(s.sweep(2)[1][0], 250.0, "half-way along servo 1's move");
        s.observe("maxpos 3 300");
        s.observe("move 3 to 1000");
        assert_eq!(s.target(2), 300.0, "clamped to the limit the host sent");
        s.observe("initpos all 7");
        s.observe("restart");
        assert_eq!(s.targets(), [7.0; 5]);
        s.observe("nonsense");
        assert_eq!(s.targets(), [7.0; 5]);
    }
}
