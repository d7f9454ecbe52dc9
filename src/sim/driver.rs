//! The twin's side of the controller port: native-command text in, the
//! simulated controller box and servos moved, the sim clock advanced.
//!
//! It parses each native command exactly as the controller would, so a
//! command the hardware would refuse is refused here too.

use super::controller::Target;
use super::World;
use crate::robot::driver::{DriverError, ServoDriver};
use crate::robot::motion::{self, ChannelParams, Resolved};
use crate::robot::robix::parser;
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
}

impl ServoDriver for SimDriver<'_> {
    fn send(&mut self, native: &str) -> Result<(), DriverError> {
        let cmd = parser::parse_native(native, self.dialect).map_err(|e| DriverError::Refused {
            command: native.to_string(),
            message: e.to_string(),
        })?;
        let bx = &mut self.world.arm.controller;
        let mut params: Vec<ChannelParams> = (0..bx.channel_count())
            .filter_map(|ch| bx.params(ch).copied())
            .collect();
        let resolved =
            motion::resolve(&cmd, &mut params, |ch| Some(bx.target(ch))).map_err(|message| {
                DriverError::Refused {
                    command: native.to_string(),
                    message,
                }
            })?;
        for (ch, p) in params.into_iter().enumerate() {
            if let Some(q) = bx.params_mut(ch) {
                *q = p;
            }
        }
        if let Resolved::Move { jump, targets } = resolved {
            let targets: Vec<Target> = targets
                .into_iter()
                .map(|(channel, units)| Target { channel, units })
                .collect();
            if jump {
                bx.jump(&targets);
            } else {
                bx.start_move(&targets);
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
