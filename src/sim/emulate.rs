//! The twin's controller, as a real one behaves on its serial line: bytes
//! in, the servos' pulses set, answers out — only the answers that
//! controller gives (`docs/hardware.md`).
//!
//! - [`Ssc32Box`]: group moves with `T`/`S` (linear, finishing together),
//!   `Q` → `.`/`+`, `QP` → pulse / 10 µs per channel, `VER`, `#nP0`
//!   (release), `STOP n`; anything else is ignored, as the SSC-32 does;
//! - [`MaestroBox`]: the compact and Pololu protocols, per-channel speed
//!   and acceleration ramps, get-position (the ramped position),
//!   get-moving-state, get-errors (a protocol error sets its bit);
//! - [`LineBox`]: our `line` protocol, with the twin's own Robix box.
//!
//! Each drives the twin's servos through the arm's controller set-points,
//! in pulse units (Robix units relative to 3000), mapped by the wiring.

use super::driver::SimDriver;
use super::World;
use crate::robot::driver::{DriverError, ServoDriver};
use crate::robot::wiring::{Protocol, ServoWiring, Wiring};

/// A controller on the twin's end of the line.
pub trait ControllerEmulator: Send {
    /// Bytes from the host; answers are appended to `out`.
    fn feed(&mut self, bytes: &[u8], world: &mut World, out: &mut Vec<u8>);
    /// Advances the controller's own ramps by `dt` (before the world steps);
    /// deferred answers are appended to `out`.
    fn step(&mut self, dt: f64, world: &mut World, out: &mut Vec<u8>);
}

/// The emulator for a protocol, its channels where the twin's servos stand.
pub fn emulator(protocol: Protocol, wiring: &Wiring, world: &World) -> Box<dyn ControllerEmulator> {
    let start: Vec<(u8, f64)> = wiring
        .servo
        .iter()
        .map(|w| {
            let ch = usize::from(w.servo) - 1;
            let units = world
                .arm
                .controller
                .params(ch)
                .map_or(0.0, |p| p.pulse_units(world.arm.controller.position(ch)));
            (w.channel, w.pulse_us(units))
        })
        .collect();
    match protocol {
        Protocol::Ssc32 => Box::new(Ssc32Box::new(wiring.clone(), &start)),
        Protocol::Maestro => Box::new(MaestroBox::new(wiring.clone(), wiring.device, &start)),
        Protocol::Line => Box::new(LineBox::default()),
    }
}

/// Sets the twin servo wired to `channel` to a pulse width (`None`: pulses off).
fn drive(world: &mut World, wiring: &[ServoWiring], channel: u8, us: Option<f64>) {
    let Some(w) = wiring.iter().find(|w| w.channel == channel) else {
        return; // nothing plugged into this channel
    };
    let ch = usize::from(w.servo) - 1;
    let bx = &mut world.arm.controller;
    let Some(p) = bx.params_mut(ch) else { return };
    match us {
        None => p.powered = false,
        Some(us) => {
            p.powered = true;
            let pulse = w.units_of(us);
            let position = p.position_for_pulse(pulse);
            bx.set_position(ch, position);
        }
    }
}

// ── SSC-32 ──────────────────────────────────────────────────────────────

/// One SSC-32 channel.
#[derive(Debug, Clone, Copy, Default)]
struct Ssc32Channel {
    /// Pulse being sent, µs (none: off).
    pulse: Option<f64>,
    target: f64,
    /// µs per second (infinite: full speed).
    speed: f64,
}

/// The version line the twin's SSC-32 gives.
pub const SSC32_VERSION: &str = "SSC32-V2.50USB (marineblue twin)";

/// A Lynxmotion SSC-32U.
pub struct Ssc32Box {
    wiring: Wiring,
    channels: [Ssc32Channel; 32],
    line: Vec<u8>,
    /// Time left of the last timed group move, s (`Q` says `+` until it ends).
    group_left_s: f64,
}

impl Ssc32Box {
    pub fn new(wiring: Wiring, start: &[(u8, f64)]) -> Ssc32Box {
        let mut channels = [Ssc32Channel::default(); 32];
        for (ch, us) in start {
            if let Some(c) = channels.get_mut(usize::from(*ch)) {
                *c = Ssc32Channel {
                    pulse: Some(*us),
                    target: *us,
                    speed: f64::INFINITY,
                };
            }
        }
        Ssc32Box {
            wiring,
            channels,
            line: Vec::new(),
            group_left_s: 0.0,
        }
    }

    fn moving(&self) -> bool {
        self.group_left_s > 0.0
            || self
                .channels
                .iter()
                .any(|c| c.pulse.is_some_and(|p| p != c.target))
    }

    fn line(&mut self, text: &str, world: &mut World, out: &mut Vec<u8>) {
        let t: Vec<u8> = text.bytes().filter(|b| !b.is_ascii_whitespace()).collect();
        let up = String::from_utf8_lossy(&t).to_ascii_uppercase();
        if up == "VER" {
            out.extend_from_slice(SSC32_VERSION.as_bytes());
            out.push(b'\r');
            return;
        }
        if up == "Q" {
            out.push(if self.moving() { b'+' } else { b'.' });
            return;
        }
        if let Some(rest) = up.strip_prefix("QP") {
            for n in rest.split("QP") {
                let Ok(ch) = n.parse::<usize>() else { return };
                let pw = self
                    .channels
                    .get(ch)
                    .and_then(|c| c.pulse)
                    .map_or(0, |p| (p / 10.0).round().clamp(0.0, 255.0) as u8);
                out.push(pw);
            }
            return;
        }
        if let Some(n) = up.strip_prefix("STOP") {
            if let Some(c) = n
                .parse::<usize>()
                .ok()
                .and_then(|ch| self.channels.get_mut(ch))
            {
                if let Some(p) = c.pulse {
                    c.target = p;
                }
            }
            return;
        }
        if up.starts_with('#') {
            self.group(&up, world);
        }
        // Anything else: the SSC-32 ignores what it does not understand.
    }

    /// `#<ch>P<pw>[S<spd>]…[T<ms>]`.
    fn group(&mut self, text: &str, world: &mut World) {
        let b = text.as_bytes();
        let mut i = 0;
        let num = |i: &mut usize| -> Option<u32> {
            let s = *i;
            while *i < b.len() && b[*i].is_ascii_digit() {
                *i += 1;
            }
            text[s..*i].parse().ok()
        };
        let mut moves: Vec<(usize, u32, Option<u32>)> = Vec::new();
        let mut time_ms = None;
        while i < b.len() {
            match b[i] {
                b'#' => {
                    i += 1;
                    let Some(ch) = num(&mut i) else { return };
                    let (mut pw, mut spd) = (None, None);
                    while i < b.len() && (b[i] == b'P' || b[i] == b'S') {
                        let which = b[i];
                        i += 1;
                        let v = num(&mut i);
                        if which == b'P' {
                            pw = v;
                        } else {
                            spd = v;
                        }
                    }
                    let Some(pw) = pw else { return };
                    moves.push((ch as usize, pw, spd));
                }
                b'T' => {
                    i += 1;
                    time_ms = num(&mut i);
                }
                _ => return, // a malformed group is ignored whole
            }
        }
        let t_s = time_ms.map(|t| f64::from(t.min(65535)) / 1000.0);
        for (ch, pw, spd) in moves {
            let Some(c) = self.channels.get_mut(ch) else {
                continue;
            };
            if pw == 0 {
                c.pulse = None;
                drive(world, &self.wiring.servo, ch as u8, None);
                continue;
            }
            let target = f64::from(pw.clamp(500, 2500));
            let Some(from) = c.pulse else {
                // The first pulse on a channel goes straight to its position.
                *c = Ssc32Channel {
                    pulse: Some(target),
                    target,
                    speed: f64::INFINITY,
                };
                drive(world, &self.wiring.servo, ch as u8, Some(target));
                continue;
            };
            let d = (target - from).abs();
            let by_time = t_s.filter(|t| *t > 0.0).map_or(f64::INFINITY, |t| d / t);
            let by_speed = spd.filter(|s| *s > 0).map_or(f64::INFINITY, f64::from);
            c.target = target;
            c.speed = by_time.min(by_speed);
        }
        if let Some(t) = t_s {
            self.group_left_s = t;
        }
    }
}

impl ControllerEmulator for Ssc32Box {
    fn feed(&mut self, bytes: &[u8], world: &mut World, out: &mut Vec<u8>) {
        for &b in bytes {
            if b == b'\r' {
                let text = String::from_utf8_lossy(&self.line).into_owned();
                self.line.clear();
                self.line(&text, world, out);
            } else if b != b'\n' {
                if self.line.len() < 512 {
                    self.line.push(b);
                } else {
                    self.line.clear(); // an overlong line is noise
                }
            }
        }
    }

    fn step(&mut self, dt: f64, world: &mut World, _out: &mut Vec<u8>) {
        self.group_left_s = (self.group_left_s - dt).max(0.0);
        for ch in 0..self.channels.len() {
            let c = &mut self.channels[ch];
            let Some(p) = c.pulse else { continue };
            if p == c.target {
                continue;
            }
            let step = c.speed * dt;
            let next = if step.is_infinite() || (c.target - p).abs() <= step {
                c.target
            } else {
                p + step * (c.target - p).signum()
            };
            c.pulse = Some(next);
            drive(world, &self.wiring.servo, ch as u8, Some(next));
        }
    }
}

// ── Maestro ─────────────────────────────────────────────────────────────

#[derive(Debug, Clone, Copy, Default)]
struct MaestroChannel {
    /// Target, quarter-µs (0: no pulses).
    target: u16,
    /// Ramped position, quarter-µs.
    position: f64,
    /// Current speed, quarter-µs per second.
    velocity: f64,
    speed: u16,
    accel: u16,
}

/// A Pololu Maestro (24 channels).
pub struct MaestroBox {
    wiring: Wiring,
    device: Option<u8>,
    channels: [MaestroChannel; 24],
    packet: Vec<u8>,
    errors: u16,
}

const ERR_PROTOCOL: u16 = 1 << 4;

impl MaestroBox {
    pub fn new(wiring: Wiring, device: Option<u8>, start: &[(u8, f64)]) -> MaestroBox {
        let mut channels = [MaestroChannel::default(); 24];
        for (ch, us) in start {
            if let Some(c) = channels.get_mut(usize::from(*ch)) {
                let q = (us * 4.0).round();
                c.target = q as u16;
                c.position = q;
            }
        }
        MaestroBox {
            wiring,
            device,
            channels,
            packet: Vec::new(),
            errors: 0,
        }
    }

    /// Data bytes a command takes after its command byte (`None`: unknown).
    fn data_len(cmd: u8) -> Option<usize> {
        match cmd {
            0x84 | 0x87 | 0x89 => Some(3),
            0x90 => Some(1),
            0x93 | 0xA1 | 0xA2 => Some(0),
            _ => None,
        }
    }

    fn run(&mut self, cmd: u8, data: &[u8], world: &mut World, out: &mut Vec<u8>) {
        let v14 = |lo: u8, hi: u8| u16::from(lo) | (u16::from(hi) << 7);
        match cmd {
            0x84 => self.set_target(data[0], v14(data[1], data[2]), world),
            0x87 => {
                if let Some(c) = self.channels.get_mut(usize::from(data[0])) {
                    c.speed = v14(data[1], data[2]);
                }
            }
            0x89 => {
                if let Some(c) = self.channels.get_mut(usize::from(data[0])) {
                    c.accel = v14(data[1], data[2]).min(255);
                }
            }
            0x9F => {
                let first = data[1];
                for (i, pair) in data[2..].chunks(2).enumerate() {
                    self.set_target(first.wrapping_add(i as u8), v14(pair[0], pair[1]), world);
                }
            }
            0x90 => {
                let p = self
                    .channels
                    .get(usize::from(data[0]))
                    .map_or(0, |c| c.position.round() as u16);
                out.extend_from_slice(&p.to_le_bytes());
            }
            0x93 => out.push(u8::from(self.channels.iter().any(|c| {
                c.target != 0 && (c.position - f64::from(c.target)).abs() > 1e-6
            }))),
            0xA1 => {
                out.extend_from_slice(&self.errors.to_le_bytes());
                self.errors = 0;
            }
            0xA2 => {
                for ch in 0..self.channels.len() {
                    self.set_target(ch as u8, 0, world);
                }
            }
            _ => {}
        }
    }

    fn set_target(&mut self, ch: u8, target: u16, world: &mut World) {
        let Some(c) = self.channels.get_mut(usize::from(ch)) else {
            return;
        };
        if target == 0 {
            c.target = 0;
            c.velocity = 0.0;
            drive(world, &self.wiring.servo, ch, None);
            return;
        }
        // The Maestro clamps each target to the channel's configured range:
        // 992..2000 µs out of the box; the wired channels as the controller
        // file says (the README: set them in the Maestro Control Center).
        let (lo, hi) =
            self.wiring
                .servo
                .iter()
                .find(|w| w.channel == ch)
                .map_or((3968, 8000), |w| {
                    (
                        (w.min_us * 4.0).round() as u16,
                        (w.max_us * 4.0).round() as u16,
                    )
                });
        let t = target.clamp(lo, hi);
        if c.target == 0 || (c.speed == 0 && c.accel == 0) {
            c.position = f64::from(t);
            c.velocity = 0.0;
            drive(world, &self.wiring.servo, ch, Some(f64::from(t) / 4.0));
        }
        c.target = t;
    }
}

impl ControllerEmulator for MaestroBox {
    fn feed(&mut self, bytes: &[u8], world: &mut World, out: &mut Vec<u8>) {
        for &b in bytes {
            if b & 0x80 != 0 {
                if !self.packet.is_empty() {
                    self.errors |= ERR_PROTOCOL; // a command byte cut a packet short
                }
                self.packet.clear();
                self.packet.push(b);
            } else if self.packet.is_empty() {
                self.errors |= ERR_PROTOCOL; // a data byte with no command
                continue;
            } else {
                self.packet.push(b);
            }
            // The compact command and its data, whichever protocol framed it.
            let (addressed, body) = if self.packet[0] == 0xAA {
                if self.packet.len() < 3 {
                    continue;
                }
                (
                    self.device.is_none_or(|d| d == self.packet[1]),
                    &self.packet[2..],
                )
            } else {
                (true, &self.packet[..])
            };
            let cmd = body[0] | 0x80;
            let need = match (cmd, MaestroBox::data_len(cmd)) {
                (0x9F, _) => match body.get(1) {
                    Some(n) => 2 + 2 * usize::from(*n),
                    None => continue, // its count has not arrived yet
                },
                (_, Some(n)) => n,
                (_, None) => {
                    self.errors |= ERR_PROTOCOL;
                    self.packet.clear();
                    continue;
                }
            };
            if body.len() - 1 < need {
                continue;
            }
            let data: Vec<u8> = body[1..].to_vec();
            self.packet.clear();
            if addressed {
                self.run(cmd, &data, world, out);
            }
        }
    }

    fn step(&mut self, dt: f64, world: &mut World, _out: &mut Vec<u8>) {
        for ch in 0..self.channels.len() {
            let c = &mut self.channels[ch];
            if c.target == 0 {
                continue;
            }
            let target = f64::from(c.target);
            let d = target - c.position;
            if d == 0.0 {
                continue;
            }
            // Speed: 0.25 µs per 10 ms = 100 quarter-µs per s; acceleration:
            // 0.25 µs per 10 ms per 80 ms = 1250 quarter-µs per s².
            let vmax = if c.speed == 0 {
                f64::INFINITY
            } else {
                f64::from(c.speed) * 100.0
            };
            let a = if c.accel == 0 {
                f64::INFINITY
            } else {
                f64::from(c.accel) * 1250.0
            };
            let v_stop = (2.0 * a * d.abs()).sqrt();
            let v = vmax.min(c.velocity + a * dt).min(v_stop);
            let step = v * dt;
            if !step.is_finite() || step >= d.abs() {
                c.position = target;
                c.velocity = 0.0;
            } else {
                c.position += step * d.signum();
                c.velocity = v;
            }
            let us = c.position / 4.0;
            drive(world, &self.wiring.servo, ch as u8, Some(us));
        }
    }
}

// ── line ────────────────────────────────────────────────────────────────

/// Our `line` protocol with the twin's own Robix box.
#[derive(Default)]
pub struct LineBox {
    line: Vec<u8>,
    /// Lines received and not yet run (a `sync` holds the queue until motion ends).
    queue: std::collections::VecDeque<String>,
}

impl LineBox {
    fn drain(&mut self, world: &mut World, out: &mut Vec<u8>) {
        while let Some(l) = self.queue.front() {
            if l.eq_ignore_ascii_case("sync") {
                if world.arm.is_moving() {
                    return;
                }
                out.extend_from_slice(b"ok\n");
            } else {
                let mut d = SimDriver::new(world);
                match d.send(l) {
                    Ok(()) => out.extend_from_slice(b"ok\n"),
                    Err(DriverError::Refused { message, .. }) => {
                        out.extend_from_slice(format!("error {message}\n").as_bytes());
                    }
                    Err(e) => out.extend_from_slice(format!("error 130 {e}\n").as_bytes()),
                }
            }
            self.queue.pop_front();
        }
    }
}

impl ControllerEmulator for LineBox {
    fn feed(&mut self, bytes: &[u8], world: &mut World, out: &mut Vec<u8>) {
        for &b in bytes {
            if b == b'\n' {
                let l = String::from_utf8_lossy(&self.line).trim().to_string();
                self.line.clear();
                if !l.is_empty() && self.queue.len() < 1024 {
                    self.queue.push_back(l);
                }
            } else if self.line.len() < 4096 {
                self.line.push(b);
            }
        }
        self.drain(world, out);
    }

    fn step(&mut self, _dt: f64, world: &mut World, out: &mut Vec<u8>) {
        self.drain(world, out);
    }
}
