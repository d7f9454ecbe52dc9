//! The twin's side of the controller port: native-command text in, the
//! simulated controller box and servos moved, the sim clock advanced.
//!
//! It parses each native command exactly as the controller would, so a
//! command the hardware would refuse is refused here too.

use super::controller::Target;
use super::World;
use crate::robot::driver::{DriverError, ServoDriver};
use crate::robot::robix::parser::{self, Command, Limit, MoveOp, Param, Pos, Power, Servos};
use crate::robot::robix::Dialect;

/// Longest a `wait` for motion may take before it is a fault, seconds of sim time.
pub const MOTION_TIMEOUT_S: f64 = 30.0;

/// Drives the twin's arm.
pub struct SimDriver<'w> {
    pub world: &'w mut World,
    pub dialect: Dialect,
    /// Called after every physics step while the driver advances time (the
    /// game uses it to take frames or pause for an intruding hand).
    pub on_step: Option<&'w mut dyn FnMut(&mut World)>,
}

impl<'w> SimDriver<'w> {
    pub fn new(world: &'w mut World) -> SimDriver<'w> {
        SimDriver {
            world,
            dialect: Dialect::Lpt,
            on_step: None,
        }
    }

    fn step(&mut self) {
        self.world.step();
        if let Some(f) = self.on_step.as_mut() {
            f(self.world);
        }
    }

    fn channels(&self, servos: &Servos) -> Vec<usize> {
        let n = self.world.arm.controller.channel_count();
        match servos {
            Servos::All => (0..n).collect(),
            Servos::List(v) => v
                .iter()
                .map(|s| *s as usize - 1)
                .filter(|c| *c < n)
                .collect(),
        }
    }
}

impl ServoDriver for SimDriver<'_> {
    fn send(&mut self, native: &str) -> Result<(), DriverError> {
        let cmd = parser::parse_native(native, self.dialect).map_err(|e| DriverError::Refused {
            command: native.to_string(),
            message: e.to_string(),
        })?;
        let bx = &mut self.world.arm.controller;
        match cmd {
            Command::Move { jump, groups } => {
                let mut targets = Vec::new();
                for g in &groups {
                    for ch in self.channels(&g.servos) {
                        let bx = &self.world.arm.controller;
                        let Some(p) = bx.params(ch) else { continue };
                        let units = match g.op {
                            MoveOp::To(Pos::Units(u)) => u as f64,
                            MoveOp::To(Pos::Minpos) => p.minpos,
                            MoveOp::To(Pos::Maxpos) => p.maxpos,
                            MoveOp::To(Pos::Initpos) => p.initpos,
                            MoveOp::By(d) => bx.target(ch) + d as f64,
                        };
                        targets.push(Target { channel: ch, units });
                    }
                }
                let bx = &mut self.world.arm.controller;
                if jump {
                    bx.jump(&targets);
                } else {
                    bx.start_move(&targets);
                }
            }
            Command::Param {
                param,
                servos,
                value,
            } => {
                for ch in self.channels(&servos) {
                    if let Some(p) = self.world.arm.controller.params_mut(ch) {
                        let v = value as f64;
                        match param {
                            Param::Maxspd => p.maxspd = v,
                            Param::Accel => p.accel = v,
                            Param::Decel => p.decel = v,
                            Param::Accdec => {
                                p.accel = v;
                                p.decel = v;
                            }
                        }
                    }
                }
            }
            Command::Limit {
                limit,
                servos,
                value,
            } => {
                for ch in self.channels(&servos) {
                    if let Some(p) = self.world.arm.controller.params_mut(ch) {
                        match limit {
                            Limit::Minpos => p.minpos = value.map_or(-1400.0, f64::from),
                            Limit::Maxpos => p.maxpos = value.map_or(1400.0, f64::from),
                            Limit::Initpos => p.initpos = value.map_or(0.0, f64::from),
                            Limit::P0pos => p.p0pos = value.map_or(3000.0, f64::from),
                        }
                    }
                }
            }
            Command::Invert { servos, on } => {
                for ch in self.channels(&servos) {
                    if let Some(p) = self.world.arm.controller.params_mut(ch) {
                        p.inverted = on;
                    }
                }
            }
            Command::Power { servos, power } => {
                for ch in self.channels(&servos) {
                    if let Some(p) = self.world.arm.controller.params_mut(ch) {
                        p.powered = !matches!(power, Power::Off);
                    }
                }
            }
            Command::Restart => {
                let targets: Vec<Target> = (0..bx.channel_count())
                    .filter_map(|ch| {
                        bx.params(ch).map(|p| Target {
                            channel: ch,
                            units: p.initpos,
                        })
                    })
                    .collect();
                bx.jump(&targets);
            }
            // No auxiliary outputs are wired in the twin; `forget` has no effect.
            Command::Output { .. } | Command::Forget => {}
            Command::Wait { .. } | Command::MacroDef { .. } | Command::Call { .. } => {
                return Err(DriverError::Refused {
                    command: native.to_string(),
                    message: "not a native command".into(),
                })
            }
        }
        Ok(())
    }

    fn wait_motion(&mut self) -> Result<(), DriverError> {
        let t0 = self.world.clock.now_s();
        while self.world.arm.is_moving() {
            if self.world.clock.now_s() - t0 > MOTION_TIMEOUT_S {
                return Err(DriverError::Timeout {
                    seconds: MOTION_TIMEOUT_S,
                });
            }
            self.step();
        }
        Ok(())
    }

    fn pause(&mut self, seconds: f64) -> Result<(), DriverError> {
        let n = (seconds / self.world.clock.step_s()).round() as u64;
        for _ in 0..n {
            self.step();
        }
        Ok(())
    }
}
