//! The Robix motion model, on the host: what the RCS-6 box did inside
//! itself — limits, `p0pos`, `invert`, the coordinated `move` with its
//! `maxspd` / `accel` / `decel` profile, `jump` — computed here, so a modern
//! servo controller that knows only pulse widths, speeds and times (an
//! SSC-32, a Maestro) plays the same scripts with the same results.
//!
//! Units follow `docs/robix-script.md`: positions in Robix units relative
//! to `p0pos`, `maxspd` in units per controller frame, `accel`/`decel` in
//! units per frame², trapezoidal profiles (triangular when short), and a
//! coordinated move stretches every servo's profile to the slowest.
//!
//! The twin's own simulated box runs the same profiles frame by frame;
//! [`resolve`] is the one reading of a native command both use (robot
//! control never imports the twin: the twin imports this).

use crate::robot::robix::parser::{Command, Limit, MoveOp, Param, Pos, Power, Servos};

/// Motion parameters and limits of one controller channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelParams {
    /// Units per frame.
    pub maxspd: f64,
    /// Units per frame².
    pub accel: f64,
    /// Units per frame².
    pub decel: f64,
    pub minpos: f64,
    pub maxpos: f64,
    pub initpos: f64,
    /// Physical zero, absolute units (the servo sees p0pos + position).
    pub p0pos: f64,
    /// Direction reversed (`invert on`).
    pub inverted: bool,
    /// Pulses sent (`power on`); an unpowered servo is not driven.
    pub powered: bool,
}

impl ChannelParams {
    /// Pulse width the servo receives for a set-point, as units relative to 3000.
    pub fn pulse_units(&self, position: f64) -> f64 {
        let p = if self.inverted { -position } else { position };
        p + self.p0pos - 3000.0
    }

    /// The set-point that gives a pulse (units relative to 3000): the
    /// inverse of [`ChannelParams::pulse_units`].
    pub fn position_for_pulse(&self, pulse_units: f64) -> f64 {
        let p = pulse_units - (self.p0pos - 3000.0);
        if self.inverted {
            -p
        } else {
            p
        }
    }
}

impl Default for ChannelParams {
    fn default() -> Self {
        ChannelParams {
            maxspd: 100.0,
            accel: 10.0,
            decel: 10.0,
            minpos: -1400.0,
            maxpos: 1400.0,
            initpos: 0.0,
            p0pos: 3000.0,
            inverted: false,
            powered: true,
        }
    }
}

/// A planned trapezoidal motion from `start` to `end`, in frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Profile {
    pub start: f64,
    pub end: f64,
    /// Peak speed, units/frame.
    pub v: f64,
    pub accel: f64,
    pub decel: f64,
    /// Frames spent accelerating, cruising, decelerating.
    pub t_acc: f64,
    pub t_cruise: f64,
    pub t_dec: f64,
    /// Time scale: profile time = elapsed frames × scale (≤ 1 for coordinated moves).
    pub scale: f64,
}

impl Profile {
    pub fn plan(start: f64, end: f64, p: &ChannelParams) -> Profile {
        let d = (end - start).abs();
        let (a, dc) = (p.accel.max(1e-6), p.decel.max(1e-6));
        let mut v = p.maxspd.max(1e-6);
        // Distance to reach v and stop again.
        let ramp = v * v / (2.0 * a) + v * v / (2.0 * dc);
        if ramp > d {
            v = (2.0 * d * a * dc / (a + dc)).sqrt();
        }
        let t_acc = v / a;
        let t_dec = v / dc;
        let cruise_d = (d - v * v / (2.0 * a) - v * v / (2.0 * dc)).max(0.0);
        let t_cruise = if v > 0.0 { cruise_d / v } else { 0.0 };
        Profile {
            start,
            end,
            v,
            accel: a,
            decel: dc,
            t_acc,
            t_cruise,
            t_dec,
            scale: 1.0,
        }
    }

    pub fn duration(&self) -> f64 {
        (self.t_acc + self.t_cruise + self.t_dec) / self.scale
    }

    /// Position after `frames` frames.
    pub fn at(&self, frames: f64) -> f64 {
        let t = frames * self.scale;
        let total = self.t_acc + self.t_cruise + self.t_dec;
        if t >= total || self.v == 0.0 {
            return self.end;
        }
        let s = if t < self.t_acc {
            0.5 * self.accel * t * t
        } else if t < self.t_acc + self.t_cruise {
            0.5 * self.v * self.t_acc + self.v * (t - self.t_acc)
        } else {
            let td = total - t;
            let d_total =
                0.5 * self.v * self.t_acc + self.v * self.t_cruise + 0.5 * self.v * self.t_dec;
            d_total - 0.5 * self.decel * td * td
        };
        let dir = (self.end - self.start).signum();
        self.start + dir * s
    }
}

/// What a native command asks of the channels, resolved against their
/// state (settings are applied to `params` on the way).
#[derive(Debug, Clone, PartialEq)]
pub enum Resolved {
    /// Absolute targets (units relative to `p0pos`, before clamping), a
    /// coordinated move or a jump.
    Move {
        jump: bool,
        targets: Vec<(usize, f64)>,
    },
    /// Pulses stop (`power … off`) or resume on these channels.
    Power { channels: Vec<usize>, on: bool },
    /// A parameter, limit or `invert` changed; nothing moves.
    Settings,
    /// `forget`, outputs no servo carries.
    Nothing,
}

/// The channels a servo list names (0-based, only those that exist).
pub fn channels_of(servos: &Servos, count: usize) -> Vec<usize> {
    match servos {
        Servos::All => (0..count).collect(),
        Servos::List(v) => v
            .iter()
            .map(|s| usize::from(*s).saturating_sub(1))
            .filter(|c| *c < count)
            .collect(),
    }
}

/// Reads a native command against the channels' parameters; `target(ch)`
/// is where a channel is heading now (for `by`), `None` when unknown.
///
/// # Errors
/// A host-side command (`wait`, macros), or `by` on a servo whose position
/// nobody knows.
pub fn resolve(
    cmd: &Command,
    params: &mut [ChannelParams],
    target: impl Fn(usize) -> Option<f64>,
) -> Result<Resolved, String> {
    let n = params.len();
    Ok(match cmd {
        Command::Move { jump, groups } => {
            let mut targets = Vec::new();
            for g in groups {
                for ch in channels_of(&g.servos, n) {
                    let p = &params[ch];
                    let units = match g.op {
                        MoveOp::To(Pos::Units(u)) => f64::from(u),
                        MoveOp::To(Pos::Minpos) => p.minpos,
                        MoveOp::To(Pos::Maxpos) => p.maxpos,
                        MoveOp::To(Pos::Initpos) => p.initpos,
                        MoveOp::By(d) => {
                            target(ch).ok_or_else(|| {
                                format!(
                                    "servo {}: `by` needs a known position, and none was read back (move it `to` a position first)",
                                    ch + 1
                                )
                            })? + f64::from(d)
                        }
                    };
                    targets.push((ch, units));
                }
            }
            Resolved::Move {
                jump: *jump,
                targets,
            }
        }
        Command::Param {
            param,
            servos,
            value,
        } => {
            let v = f64::from(*value);
            for ch in channels_of(servos, n) {
                let p = &mut params[ch];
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
            Resolved::Settings
        }
        Command::Limit {
            limit,
            servos,
            value,
        } => {
            for ch in channels_of(servos, n) {
                let p = &mut params[ch];
                match limit {
                    Limit::Minpos => p.minpos = value.map_or(-1400.0, f64::from),
                    Limit::Maxpos => p.maxpos = value.map_or(1400.0, f64::from),
                    Limit::Initpos => p.initpos = value.map_or(0.0, f64::from),
                    Limit::P0pos => p.p0pos = value.map_or(3000.0, f64::from),
                }
            }
            Resolved::Settings
        }
        Command::Invert { servos, on } => {
            for ch in channels_of(servos, n) {
                params[ch].inverted = *on;
            }
            Resolved::Settings
        }
        Command::Power { servos, power } => {
            let on = !matches!(power, Power::Off);
            let channels = channels_of(servos, n);
            for ch in &channels {
                params[*ch].powered = on;
            }
            Resolved::Power { channels, on }
        }
        Command::Restart => Resolved::Move {
            jump: true,
            targets: params
                .iter()
                .enumerate()
                .map(|(ch, p)| (ch, p.initpos))
                .collect(),
        },
        Command::Output { .. } | Command::Forget => Resolved::Nothing,
        Command::Wait { .. } | Command::MacroDef { .. } | Command::Call { .. } => {
            return Err("not a native command".into())
        }
    })
}

/// One servo's part in a planned motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoMotion {
    /// 0-based channel of the Robix box (servo − 1).
    pub channel: usize,
    /// Target after clamping, units relative to `p0pos`.
    pub units: f64,
    /// What the servo receives: units relative to 3000 (`p0pos` and `invert` applied).
    pub pulse_units: f64,
    /// Whether the target was clamped to `minpos`/`maxpos`.
    pub pinned: bool,
    /// Peak speed of its (stretched) profile, pulse units per second; 0
    /// for a jump or a servo already there.
    pub speed: f64,
    /// Its acceleration, pulse units per second² (0: none, a jump).
    pub accel: f64,
}

/// What the controller must do for one native command.
#[derive(Debug, Clone, PartialEq)]
pub enum Motion {
    /// Every servo starts now and arrives after `duration_s` (0: a jump).
    Move {
        servos: Vec<ServoMotion>,
        duration_s: f64,
    },
    /// Pulses stop (`on` false) or resume at the last target.
    Power { servos: Vec<ServoMotion>, on: bool },
    /// Nothing for the wire.
    None,
}

/// The host's Robix box: channel parameters and where each servo is heading.
#[derive(Debug, Clone)]
pub struct RobixHost {
    params: Vec<ChannelParams>,
    /// Last target, units relative to `p0pos`; `None` until known.
    targets: Vec<Option<f64>>,
    /// Controller frame, seconds (the unit of `maxspd`).
    pub frame_s: f64,
}

impl RobixHost {
    /// A box of `channels` servos with the default parameters, positions unknown.
    pub fn new(channels: usize, frame_s: f64) -> RobixHost {
        RobixHost {
            params: vec![ChannelParams::default(); channels],
            targets: vec![None; channels],
            frame_s,
        }
    }

    pub fn channel_count(&self) -> usize {
        self.params.len()
    }

    pub fn params(&self, channel: usize) -> Option<&ChannelParams> {
        self.params.get(channel)
    }

    /// Where a servo is heading, units relative to `p0pos` (`None`: unknown).
    pub fn target(&self, channel: usize) -> Option<f64> {
        self.targets.get(channel).copied().flatten()
    }

    /// Takes a read-back position (pulse units relative to 3000) as the
    /// servo's current one.
    pub fn set_read_back(&mut self, channel: usize, pulse_units: f64) {
        if let (Some(p), Some(t)) = (self.params.get(channel), self.targets.get_mut(channel)) {
            let rel = pulse_units - (p.p0pos - 3000.0);
            *t = Some(if p.inverted { -rel } else { rel });
        }
    }

    /// Plans one native command.
    ///
    /// # Errors
    /// A host-side command, or `by` from an unknown position.
    pub fn plan(&mut self, cmd: &Command) -> Result<Motion, String> {
        let targets = self.targets.clone();
        let resolved = resolve(cmd, &mut self.params, |ch| targets[ch])?;
        Ok(match resolved {
            Resolved::Move { jump, targets } => self.plan_move(jump, &targets),
            Resolved::Power { channels, on } => Motion::Power {
                servos: channels
                    .iter()
                    .filter_map(|ch| {
                        let units = self.targets[*ch]?;
                        let p = &self.params[*ch];
                        Some(ServoMotion {
                            channel: *ch,
                            units,
                            pulse_units: p.pulse_units(units),
                            pinned: false,
                            speed: 0.0,
                            accel: 0.0,
                        })
                    })
                    .collect(),
                on,
            },
            Resolved::Settings | Resolved::Nothing => Motion::None,
        })
    }

    fn plan_move(&mut self, jump: bool, targets: &[(usize, f64)]) -> Motion {
        let mut plans = Vec::with_capacity(targets.len());
        for &(ch, wanted) in targets {
            let p = self.params[ch];
            let units = wanted.clamp(p.minpos, p.maxpos);
            let profile = match (jump, self.targets[ch]) {
                (false, Some(from)) => Some(Profile::plan(from, units, &p)),
                _ => None,
            };
            plans.push((ch, units, units != wanted, profile));
            self.targets[ch] = Some(units);
        }
        let longest = plans
            .iter()
            .filter_map(|(_, _, _, pr)| pr.map(|pr| pr.duration()))
            .fold(0.0, f64::max);
        let f = self.frame_s;
        let servos = plans
            .into_iter()
            .map(|(ch, units, pinned, profile)| {
                let p = &self.params[ch];
                let (speed, accel) = match profile {
                    Some(pr) if longest > 0.0 && pr.duration() > 0.0 => {
                        // Stretched to the slowest: speed × s, acceleration × s².
                        let s = pr.duration() / longest;
                        (pr.v * s / f, pr.accel.min(pr.decel) * s * s / (f * f))
                    }
                    _ => (0.0, 0.0),
                };
                ServoMotion {
                    channel: ch,
                    units,
                    pulse_units: p.pulse_units(units),
                    pinned,
                    speed,
                    accel,
                }
            })
            .collect();
        Motion::Move {
            servos,
            duration_s: longest * f,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::robix::{parser::parse_native, Dialect};

    fn plan(host: &mut RobixHost, text: &str) -> Motion {
        host.plan(&parse_native(text, Dialect::Lpt).unwrap())
            .unwrap()
    }

    #[test]
    fn a_coordinated_move_takes_the_slowest_profile_and_stretches_the_rest() {
        let mut host = RobixHost::new(6, 0.02);
        for ch in 0..6 {
            host.set_read_back(ch, 0.0);
        }
        // 1000 units at maxspd 100, accel 10: 10 frames up, 0 cruise... (1000
        // = 500 + 500): triangular, 20 frames = 0.4 s.
        let Motion::Move { servos, duration_s } = plan(&mut host, "move 1 to 1000, 2 to 100")
        else {
            panic!("a move")
        };
        assert!((duration_s - 0.4).abs() < 1e-9, "{duration_s}");
        assert_eq!(servos[0].pulse_units, 1000.0);
        assert!((servos[0].speed - 100.0 / 0.02).abs() < 1e-6);
        // Servo 2 covers a tenth of the way in the same time.
        assert!(servos[1].speed < servos[0].speed / 2.0);
        // Limits clamp and pin; p0pos and invert shape the pulse.
        plan(&mut host, "p0pos 3 3200");
        plan(&mut host, "invert 3 on");
        let Motion::Move { servos, .. } = plan(&mut host, "move 3 to 2000") else {
            panic!("a move")
        };
        assert!(servos[0].pinned);
        assert_eq!(servos[0].units, 1400.0);
        assert_eq!(servos[0].pulse_units, -1400.0 + 200.0);
        // `by` is relative to the target.
        let Motion::Move { servos, .. } = plan(&mut host, "move 1 by -250") else {
            panic!("a move")
        };
        assert_eq!(servos[0].units, 750.0);
        // A jump has no duration.
        let Motion::Move { duration_s, .. } = plan(&mut host, "jump 1 to 0") else {
            panic!("a move")
        };
        assert_eq!(duration_s, 0.0);
    }

    #[test]
    fn by_from_an_unknown_position_is_refused() {
        let mut host = RobixHost::new(6, 0.02);
        let e = host
            .plan(&parse_native("move 2 by 10", Dialect::Lpt).unwrap())
            .unwrap_err();
        assert!(e.contains("servo 2"), "{e}");
    }
}
