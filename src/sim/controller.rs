//! The Robix controller box, as simulated: it turns native commands' targets
//! into pulse-width set-points, one update per controller frame.
//!
//! What the box does is defined in `docs/robix-script.md` (ours where the
//! vendor is silent): `maxspd` is units per frame, `accel`/`decel` units per
//! frame², profiles are trapezoidal (triangular when short), a `move` is
//! coordinated — every servo named in it starts and ends together, each
//! profile stretched in time to the slowest — and `jump` sets the target at
//! once. Limits clamp, and a clamped servo is flagged `pinned`.

pub use crate::robot::motion::{ChannelParams, Profile};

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
