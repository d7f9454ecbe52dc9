//! The Robix controller box, as simulated: it turns native commands' targets
//! into pulse-width set-points, one update per controller frame.
//!
//! What the box does is defined in `docs/robix-script.md` (ours where the
//! vendor is silent): `maxspd` is units per frame, `accel`/`decel` units per
//! frame², profiles are trapezoidal (triangular when short), a `move` is
//! coordinated — every servo named in it starts and ends together, each
//! profile stretched in time to the slowest — and `jump` sets the target at
//! once. Limits clamp, and a clamped servo is flagged `pinned`.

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
struct Profile {
    start: f64,
    end: f64,
    /// Peak speed, units/frame.
    v: f64,
    accel: f64,
    decel: f64,
    /// Frames spent accelerating, cruising, decelerating.
    t_acc: f64,
    t_cruise: f64,
    t_dec: f64,
    /// Time scale: profile time = elapsed frames × scale (≤ 1 for coordinated moves).
    scale: f64,
}

impl Profile {
    fn plan(start: f64, end: f64, p: &ChannelParams) -> Profile {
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

    fn duration(&self) -> f64 {
        (self.t_acc + self.t_cruise + self.t_dec) / self.scale
    }

    /// Position after `frames` frames.
    fn at(&self, frames: f64) -> f64 {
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

/// One channel of the box.
#[derive(Debug, Clone)]
struct Channel {
    params: ChannelParams,
    /// Set-point being sent now, units.
    position: f64,
    profile: Option<(Profile, f64)>,
    pinned: bool,
}

/// The controller box: channels plus its frame clock.
#[derive(Debug, Clone)]
pub struct ControllerBox {
    channels: Vec<Channel>,
    frame_s: f64,
    /// Time since the last frame update, seconds.
    phase_s: f64,
    /// A jump set a set-point the servos have not been given yet.
    unsent: bool,
}

/// What a caller asked a channel to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// 0-based channel.
    pub channel: usize,
    /// Absolute target, units relative to p0pos.
    pub units: f64,
}

impl ControllerBox {
    /// A box with `n` channels, all at their initpos, updating every `frame_s` seconds.
    pub fn new(n: usize, frame_s: f64) -> ControllerBox {
        ControllerBox {
            channels: (0..n)
                .map(|_| Channel {
                    params: ChannelParams::default(),
                    position: 0.0,
                    profile: None,
                    pinned: false,
                })
                .collect(),
            frame_s,
            phase_s: 0.0,
            unsent: false,
        }
    }

    pub fn channel_count(&self) -> usize {
        self.channels.len()
    }

    pub fn params(&self, channel: usize) -> Option<&ChannelParams> {
        self.channels.get(channel).map(|c| &c.params)
    }

    pub fn params_mut(&mut self, channel: usize) -> Option<&mut ChannelParams> {
        self.channels.get_mut(channel).map(|c| &mut c.params)
    }

    /// Power-on state of a channel: its set-point is `units`, nothing moving.
    pub fn set_position(&mut self, channel: usize, units: f64) {
        if let Some(c) = self.channels.get_mut(channel) {
            c.position = units;
            c.profile = None;
        }
    }

    /// Set-point being sent to a channel now, units.
    pub fn position(&self, channel: usize) -> f64 {
        self.channels.get(channel).map_or(0.0, |c| c.position)
    }

    /// Whether the last target of this channel was clamped to a limit.
    pub fn pinned(&self, channel: usize) -> bool {
        self.channels.get(channel).is_some_and(|c| c.pinned)
    }

    /// The set-point the channel is heading to (its position when idle).
    pub fn target(&self, channel: usize) -> f64 {
        self.channels
            .get(channel)
            .map_or(0.0, |c| c.profile.map_or(c.position, |(p, _)| p.end))
    }

    /// Whether any channel is still running a profile, or a jump's new
    /// set-point has not reached its servo yet.
    pub fn is_moving(&self) -> bool {
        self.unsent || self.channels.iter().any(|c| c.profile.is_some())
    }

    fn clamp(&mut self, t: Target) -> f64 {
        let c = &mut self.channels[t.channel];
        let clamped = t.units.clamp(c.params.minpos, c.params.maxpos);
        c.pinned = clamped != t.units;
        clamped
    }

    /// Starts a coordinated move: all named channels start now and finish together.
    pub fn start_move(&mut self, targets: &[Target]) {
        let mut plans = Vec::with_capacity(targets.len());
        for t in targets {
            if t.channel >= self.channels.len() {
                continue;
            }
            let end = self.clamp(*t);
            let c = &self.channels[t.channel];
            plans.push((t.channel, Profile::plan(c.position, end, &c.params)));
        }
        let longest = plans.iter().map(|(_, p)| p.duration()).fold(0.0, f64::max);
        for (ch, mut p) in plans {
            if longest > 0.0 && p.duration() > 0.0 {
                p.scale = p.duration() / longest;
            }
            self.channels[ch].profile = Some((p, 0.0));
        }
    }

    /// Sets targets at once, no ramp.
    pub fn jump(&mut self, targets: &[Target]) {
        for t in targets {
            if t.channel >= self.channels.len() {
                continue;
            }
            let end = self.clamp(*t);
            let c = &mut self.channels[t.channel];
            c.profile = None;
            c.position = end;
            self.unsent = true;
        }
    }

    /// Stops every profile where it is.
    pub fn halt(&mut self) {
        for c in &mut self.channels {
            c.profile = None;
        }
    }

    /// Advances the box's clock by `dt`; returns true when a frame update happened.
    pub fn step(&mut self, dt: f64) -> bool {
        // The arm hands every set-point to its servo after each step.
        self.unsent = false;
        self.phase_s += dt;
        if self.phase_s + 1e-12 < self.frame_s {
            return false;
        }
        self.phase_s -= self.frame_s;
        for c in &mut self.channels {
            if let Some((p, elapsed)) = &mut c.profile {
                *elapsed += 1.0;
                c.position = p.at(*elapsed);
                if *elapsed >= p.duration() - 1e-9 {
                    c.position = p.end;
                    c.profile = None;
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coordinated_move_finishes_together() {
        let mut b = ControllerBox::new(2, 0.02);
        b.start_move(&[
            Target {
                channel: 0,
                units: 1000.0,
            },
            Target {
                channel: 1,
                units: 100.0,
            },
        ]);
        let mut frames = 0;
        let mut done = [None, None];
        while b.is_moving() && frames < 1000 {
            b.step(0.02);
            frames += 1;
            for (ch, d) in done.iter_mut().enumerate() {
                let end = if ch == 0 { 1000.0 } else { 100.0 };
                if d.is_none() && b.position(ch) == end {
                    *d = Some(frames);
                }
            }
        }
        assert_eq!(done[0], done[1]);
        assert_eq!(b.position(0), 1000.0);
    }

    #[test]
    fn speed_never_exceeds_maxspd() {
        let mut b = ControllerBox::new(1, 0.02);
        b.start_move(&[Target {
            channel: 0,
            units: 2000.0,
        }]);
        assert!(b.pinned(0));
        let mut last = 0.0;
        while b.is_moving() {
            b.step(0.02);
            assert!(b.position(0) - last <= 100.0 + 1e-9);
            last = b.position(0);
        }
        assert_eq!(last, 1400.0);
    }
}
