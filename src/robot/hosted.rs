//! A modern servo controller driven with the Robix motion model on the
//! host ([`super::motion`]): native Robix commands in, the controller's own
//! bytes out ([`super::ssc32`], [`super::maestro`]), motion completion by
//! polling, positions read back.
//!
//! Every exchange is bounded in time (the controller file's reply timeout,
//! the planned end of the move plus its motion timeout); every failure is a
//! [`DriverError::Port`] naming the port and ending with the arm's last
//! known state — what was commanded and what was last read back — so the
//! person at the arm knows where it stopped.

use std::time::{Duration, Instant};

use super::driver::{DriverError, ServoDriver};
use super::link::SerialLink;
use super::motion::{Motion, RobixHost};
use super::robix::parser::{parse_native, Command, Dialect, Servos};
use super::wiring::{Protocol, Wiring};

/// The controller frame the Robix units of `maxspd`/`accel` refer to, s.
pub const ROBIX_FRAME_S: f64 = 0.02;

/// A read-back further than this from the commanded pulse, µs, after the
/// controller says motion is done, is a fault (the SSC-32 reads back in
/// steps of 10 µs).
pub const ARRIVAL_TOLERANCE_US: f64 = 20.0;

/// One servo's part of a move, in the controller's terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireMove {
    pub channel: u8,
    /// Target pulse width, µs.
    pub us: f64,
    /// Peak speed, µs/s (0: no limit).
    pub speed_us_s: f64,
    /// Acceleration, µs/s² (0: no limit).
    pub accel_us_s2: f64,
}

/// A controller's bytes: what each kind of exchange looks like on the wire.
pub trait Wire {
    /// The controller's name, for messages.
    fn protocol(&self) -> &'static str;
    /// Checks the controller answers as it should; returns what it said.
    ///
    /// # Errors
    /// No answer, or one this controller would not give.
    fn hello(&mut self, link: &mut SerialLink, timeout: Duration) -> Result<String, String>;
    /// Starts a move; every servo arrives after `duration_s` (0: a jump).
    ///
    /// # Errors
    /// The write failed.
    fn send_move(
        &mut self,
        link: &mut SerialLink,
        moves: &[WireMove],
        duration_s: f64,
    ) -> Result<(), String>;
    /// Stops the pulses of these channels.
    ///
    /// # Errors
    /// The write failed.
    fn release(&mut self, link: &mut SerialLink, channels: &[u8]) -> Result<(), String>;
    /// Whether any servo is still moving.
    ///
    /// # Errors
    /// No answer in time, or a wrong one.
    fn is_moving(&mut self, link: &mut SerialLink, timeout: Duration) -> Result<bool, String>;
    /// The current (ramped) pulse widths of these channels, µs.
    ///
    /// # Errors
    /// No answer in time.
    fn positions(
        &mut self,
        link: &mut SerialLink,
        channels: &[u8],
        timeout: Duration,
    ) -> Result<Vec<f64>, String>;
}

/// A controller on a serial port, driven with the host's Robix model.
pub struct HostedDriver {
    link: SerialLink,
    wire: Box<dyn Wire>,
    host: RobixHost,
    wiring: Wiring,
    pub dialect: Dialect,
    /// The pulse last commanded per Robix channel, µs (none: released or never).
    commanded: Vec<Option<f64>>,
    /// The pulse last read back per Robix channel, µs.
    read_back: Vec<Option<f64>>,
    /// When the last move was planned to end.
    motion_ends: Instant,
    /// What the controller said at start-up.
    pub greeting: String,
    /// Sleeps between polls and for `pause` (injected so tests can speed up).
    pub sleep: fn(Duration),
}

impl HostedDriver {
    /// Opens the port, checks the controller answers as `wiring.protocol`
    /// should, and reads back where the servos stand.
    ///
    /// # Errors
    /// The port is missing, or the controller does not answer (wrong baud
    /// rate, wrong protocol, switched off).
    pub fn open(path: &str, wiring: Wiring, baud: u32) -> Result<HostedDriver, DriverError> {
        let wire: Box<dyn Wire> = match wiring.protocol {
            Protocol::Ssc32 => Box::new(super::ssc32::Ssc32),
            Protocol::Maestro => Box::new(super::maestro::Maestro::new(wiring.device)),
            Protocol::Line => {
                return Err(DriverError::Port {
                    port: path.to_string(),
                    message: "the line protocol runs Robix on the controller: use the line driver"
                        .into(),
                })
            }
        };
        let mut link = SerialLink::open(path, baud).map_err(|message| DriverError::Port {
            port: path.to_string(),
            message,
        })?;
        let n = usize::from(Dialect::Lpt.max_servo());
        let timeout = Duration::from_millis(wiring.reply_timeout_ms);
        let mut wire = wire;
        let greeting = wire
            .hello(&mut link, timeout)
            .map_err(|m| DriverError::Port {
                port: path.to_string(),
                message: format!("{m} (expected a {} at {baud} baud)", wire.protocol()),
            })?;
        let mut d = HostedDriver {
            link,
            wire,
            host: RobixHost::new(n, ROBIX_FRAME_S),
            wiring,
            dialect: Dialect::Lpt,
            commanded: vec![None; n],
            read_back: vec![None; n],
            motion_ends: Instant::now(),
            greeting,
            sleep: std::thread::sleep,
        };
        d.read_positions()?;
        // Where the controller is already pulsing a servo, the host starts there.
        for ch in 0..n {
            if let (Some(us), Some(w)) = (d.read_back[ch], d.wiring.of(ch)) {
                if us > 0.0 {
                    d.host.set_read_back(ch, w.units_of(us));
                }
            }
        }
        Ok(d)
    }

    fn timeout(&self) -> Duration {
        Duration::from_millis(self.wiring.reply_timeout_ms)
    }

    /// The arm's last known state, for error messages.
    pub fn last_known_state(&self) -> String {
        let parts: Vec<String> = self
            .wiring
            .servo
            .iter()
            .map(|w| {
                let ch = usize::from(w.servo) - 1;
                let f = |x: Option<f64>| x.map_or("?".to_string(), |u| format!("{u:.0}"));
                format!(
                    "servo {} (channel {}) commanded {} µs, read back {} µs",
                    w.servo,
                    w.channel,
                    f(self.commanded[ch]),
                    f(self.read_back[ch])
                )
            })
            .collect();
        parts.join("; ")
    }

    fn fault(&self, message: String) -> DriverError {
        DriverError::Port {
            port: self.link.name().to_string(),
            message: format!(
                "{message}. The arm's last known state: {}",
                self.last_known_state()
            ),
        }
    }

    fn wired_channels(&self) -> Vec<u8> {
        self.wiring.servo.iter().map(|w| w.channel).collect()
    }

    fn read_positions(&mut self) -> Result<(), DriverError> {
        let chs = self.wired_channels();
        let timeout = self.timeout();
        let us = self
            .wire
            .positions(&mut self.link, &chs, timeout)
            .map_err(|m| self.fault(m))?;
        for (w, u) in self.wiring.servo.clone().iter().zip(us) {
            self.read_back[usize::from(w.servo) - 1] = Some(u);
        }
        Ok(())
    }

    /// Servos a command names explicitly that no channel drives.
    fn unwired(&self, cmd: &Command) -> Vec<u8> {
        let lists: Vec<&Servos> = match cmd {
            Command::Move { groups, .. } => groups.iter().map(|g| &g.servos).collect(),
            Command::Param { servos, .. }
            | Command::Limit { servos, .. }
            | Command::Invert { servos, .. }
            | Command::Power { servos, .. } => vec![servos],
            _ => Vec::new(),
        };
        let mut out: Vec<u8> = lists
            .into_iter()
            .filter_map(|s| match s {
                Servos::List(v) => Some(v.clone()),
                Servos::All => None,
            })
            .flatten()
            .filter(|s| self.wiring.of(usize::from(*s) - 1).is_none())
            .collect();
        out.dedup();
        out
    }
}

impl ServoDriver for HostedDriver {
    fn send(&mut self, native: &str) -> Result<(), DriverError> {
        let refused = |message: String| DriverError::Refused {
            command: native.to_string(),
            message,
        };
        let cmd = parse_native(native, self.dialect).map_err(|e| refused(e.to_string()))?;
        let unwired = self.unwired(&cmd);
        if !unwired.is_empty() {
            let names: Vec<String> = unwired.iter().map(u8::to_string).collect();
            return Err(refused(format!(
                "servo {} is wired to no channel of the {} (see the controller file)",
                names.join(", "),
                self.wire.protocol()
            )));
        }
        // Plan on a copy: a refused command leaves the host's state as it was.
        let mut host = self.host.clone();
        let motion = host.plan(&cmd).map_err(refused)?;
        match motion {
            Motion::None => {}
            Motion::Move { servos, duration_s } => {
                let mut moves = Vec::new();
                for s in &servos {
                    let Some(w) = self.wiring.of(s.channel) else {
                        continue; // `all` names servos nobody wired
                    };
                    let us = w.pulse_us(s.pulse_units);
                    if !(w.min_us..=w.max_us).contains(&us) {
                        return Err(refused(format!(
                            "servo {} would get {us:.0} µs, outside its {:.0}..{:.0} µs (controller file)",
                            s.channel + 1,
                            w.min_us,
                            w.max_us
                        )));
                    }
                    moves.push(WireMove {
                        channel: w.channel,
                        us,
                        speed_us_s: s.speed * w.us_per_unit,
                        accel_us_s2: s.accel * w.us_per_unit,
                    });
                }
                if !moves.is_empty() {
                    self.wire
                        .send_move(&mut self.link, &moves, duration_s)
                        .map_err(|m| self.fault(m))?;
                }
                for (s, m) in servos
                    .iter()
                    .filter(|s| self.wiring.of(s.channel).is_some())
                    .zip(&moves)
                {
                    self.commanded[s.channel] = Some(m.us);
                }
                let ends = Instant::now() + Duration::from_secs_f64(duration_s);
                self.motion_ends = self.motion_ends.max(ends);
            }
            Motion::Power { servos, on } => {
                let wired: Vec<(usize, u8, f64)> = servos
                    .iter()
                    .filter_map(|s| {
                        let w = self.wiring.of(s.channel)?;
                        Some((s.channel, w.channel, w.pulse_us(s.pulse_units)))
                    })
                    .collect();
                if on {
                    let moves: Vec<WireMove> = wired
                        .iter()
                        .map(|(_, ch, us)| WireMove {
                            channel: *ch,
                            us: *us,
                            speed_us_s: 0.0,
                            accel_us_s2: 0.0,
                        })
                        .collect();
                    if !moves.is_empty() {
                        self.wire
                            .send_move(&mut self.link, &moves, 0.0)
                            .map_err(|m| self.fault(m))?;
                    }
                    for (c, _, us) in &wired {
                        self.commanded[*c] = Some(*us);
                    }
                } else {
                    let chs: Vec<u8> = wired.iter().map(|(_, ch, _)| *ch).collect();
                    if !chs.is_empty() {
                        self.wire
                            .release(&mut self.link, &chs)
                            .map_err(|m| self.fault(m))?;
                    }
                    for (c, _, _) in &wired {
                        self.commanded[*c] = None;
                    }
                }
            }
        }
        self.host = host;
        Ok(())
    }

    fn wait_motion(&mut self) -> Result<(), DriverError> {
        let limit = Duration::from_secs_f64(self.wiring.motion_timeout_s);
        let give_up = self.motion_ends.max(Instant::now()) + limit;
        let poll = Duration::from_millis(self.wiring.poll_ms);
        let timeout = self.timeout();
        loop {
            let moving = self
                .wire
                .is_moving(&mut self.link, timeout)
                .map_err(|m| self.fault(m))?;
            if !moving {
                break;
            }
            if Instant::now() >= give_up {
                return Err(self.fault(format!(
                    "the {} still reports motion {:.1} s after the move should have ended",
                    self.wire.protocol(),
                    limit.as_secs_f64()
                )));
            }
            (self.sleep)(poll);
        }
        self.read_positions()?;
        for w in &self.wiring.servo {
            let ch = usize::from(w.servo) - 1;
            if let (Some(c), Some(r)) = (self.commanded[ch], self.read_back[ch]) {
                if (c - r).abs() > ARRIVAL_TOLERANCE_US {
                    return Err(self.fault(format!(
                        "servo {} stopped at {r:.0} µs, not at its target {c:.0} µs",
                        w.servo
                    )));
                }
            }
        }
        Ok(())
    }

    fn pause(&mut self, seconds: f64) -> Result<(), DriverError> {
        if seconds > 0.0 {
            (self.sleep)(Duration::from_secs_f64(seconds));
        }
        Ok(())
    }
}
