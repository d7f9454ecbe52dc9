//! Pololu Maestro: the compact binary protocol, or the Pololu protocol
//! (`0xAA, device, command & 0x7F, …`) for daisy-chained boards
//! (`docs/hardware.md`).
//!
//! A coordinated Robix `move` becomes, per servo, a speed and an
//! acceleration stretched so every servo arrives together (the Robix
//! profile's own, scaled by the slowest), then one set-multiple-targets
//! when the channels are contiguous (set-target each otherwise). A `jump`
//! sets speed and acceleration to 0 (no limit) first. Completion is
//! get-moving-state; read-back is get-position (the ramped position).
//!
//! Units: targets in quarter-µs; speed in 0.25 µs per 10 ms (25 µs/s);
//! acceleration in 0.25 µs per 10 ms per 80 ms (312.5 µs/s²). The Maestro
//! has one acceleration for speeding up and slowing down: the host gives
//! it the gentler of Robix's `accel` and `decel`.

use std::time::{Duration, Instant};

use super::hosted::{Wire, WireMove};
use super::link::SerialLink;

pub const SET_TARGET: u8 = 0x84;
pub const SET_SPEED: u8 = 0x87;
pub const SET_ACCELERATION: u8 = 0x89;
pub const GET_POSITION: u8 = 0x90;
pub const GET_MOVING_STATE: u8 = 0x93;
pub const SET_MULTIPLE_TARGETS: u8 = 0x9F;
pub const GET_ERRORS: u8 = 0xA1;
pub const GO_HOME: u8 = 0xA2;
/// The Pololu protocol's start byte.
pub const POLOLU_START: u8 = 0xAA;

/// µs per second in one speed unit.
pub const SPEED_UNIT_US_S: f64 = 25.0;
/// µs per second² in one acceleration unit.
pub const ACCEL_UNIT_US_S2: f64 = 312.5;
/// The largest acceleration value.
pub const MAX_ACCEL: u16 = 255;
/// The largest 14-bit value.
pub const MAX_14BIT: u16 = 0x3FFF;

fn with14(cmd: u8, ch: u8, value: u16) -> Vec<u8> {
    let v = value.min(MAX_14BIT);
    vec![cmd, ch, (v & 0x7F) as u8, ((v >> 7) & 0x7F) as u8]
}

/// Set target: quarter-µs.
pub fn set_target(ch: u8, quarter_us: u16) -> Vec<u8> {
    with14(SET_TARGET, ch, quarter_us)
}

/// Set speed: 0.25 µs per 10 ms, 0 = no limit.
pub fn set_speed(ch: u8, speed: u16) -> Vec<u8> {
    with14(SET_SPEED, ch, speed)
}

/// Set acceleration: 0.25 µs per 10 ms per 80 ms, 0 = no limit.
pub fn set_acceleration(ch: u8, accel: u16) -> Vec<u8> {
    with14(SET_ACCELERATION, ch, accel.min(MAX_ACCEL))
}

/// Set multiple targets from channel `first` on.
pub fn set_multiple_targets(first: u8, quarter_us: &[u16]) -> Vec<u8> {
    let mut b = vec![SET_MULTIPLE_TARGETS, quarter_us.len() as u8, first];
    for q in quarter_us {
        let v = (*q).min(MAX_14BIT);
        b.push((v & 0x7F) as u8);
        b.push(((v >> 7) & 0x7F) as u8);
    }
    b
}

/// Get position of a channel: answered by 2 bytes, little-endian quarter-µs.
pub fn get_position(ch: u8) -> Vec<u8> {
    vec![GET_POSITION, ch]
}

/// A compact command in the Pololu protocol for `device`.
pub fn pololu(device: u8, compact: &[u8]) -> Vec<u8> {
    let mut b = vec![POLOLU_START, device & 0x7F];
    if let Some((cmd, rest)) = compact.split_first() {
        b.push(cmd & 0x7F);
        b.extend_from_slice(rest);
    }
    b
}

/// The meaning of the Maestro's error bits.
pub fn describe_errors(bits: u16) -> String {
    const NAMES: [&str; 9] = [
        "serial signal error (wrong baud rate?)",
        "serial overrun error",
        "serial buffer full",
        "serial CRC error",
        "serial protocol error",
        "serial timeout",
        "script stack error",
        "script call stack error",
        "script program counter error",
    ];
    let named: Vec<&str> = NAMES
        .iter()
        .enumerate()
        .filter(|(i, _)| bits & (1 << i) != 0)
        .map(|(_, n)| *n)
        .collect();
    if named.is_empty() {
        "none".into()
    } else {
        named.join(", ")
    }
}

/// The Maestro on the wire.
#[derive(Debug, Default)]
pub struct Maestro {
    /// The Pololu protocol's device number; none: the compact protocol.
    pub device: Option<u8>,
    /// Speed and acceleration last set per channel (not sent again unchanged).
    limits: std::collections::HashMap<u8, (u16, u16)>,
}

impl Maestro {
    pub fn new(device: Option<u8>) -> Maestro {
        Maestro {
            device,
            limits: Default::default(),
        }
    }

    fn frame(&self, compact: Vec<u8>) -> Vec<u8> {
        match self.device {
            Some(d) => pololu(d, &compact),
            None => compact,
        }
    }

    fn errors(&mut self, link: &mut SerialLink, timeout: Duration) -> Result<u16, String> {
        link.discard_input();
        link.write(&self.frame(vec![GET_ERRORS]), "get-errors")?;
        let b = link.read_exact(2, Instant::now() + timeout, "get-errors")?;
        Ok(u16::from(b[0]) | (u16::from(b[1]) << 8))
    }
}

/// Quarter-µs of a pulse width, rounded.
pub fn quarter_us(us: f64) -> u16 {
    (us * 4.0).round().clamp(0.0, f64::from(MAX_14BIT)) as u16
}

/// Speed units for a speed in µs/s: at least 1 when moving at all (0 means
/// no limit).
pub fn speed_units(us_per_s: f64) -> u16 {
    if us_per_s <= 0.0 {
        0
    } else {
        (us_per_s / SPEED_UNIT_US_S)
            .round()
            .clamp(1.0, f64::from(MAX_14BIT)) as u16
    }
}

/// Acceleration units for µs/s² (1..255; 0 when none is asked).
pub fn accel_units(us_per_s2: f64) -> u16 {
    if us_per_s2 <= 0.0 {
        0
    } else {
        (us_per_s2 / ACCEL_UNIT_US_S2)
            .round()
            .clamp(1.0, f64::from(MAX_ACCEL)) as u16
    }
}

impl Wire for Maestro {
    fn protocol(&self) -> &'static str {
        "Maestro"
    }

    fn hello(&mut self, link: &mut SerialLink, timeout: Duration) -> Result<String, String> {
        let bits = self.errors(link, timeout)?;
        Ok(format!(
            "Maestro{} (errors at start: {})",
            self.device.map(|d| format!(" #{d}")).unwrap_or_default(),
            describe_errors(bits)
        ))
    }

    fn send_move(
        &mut self,
        link: &mut SerialLink,
        moves: &[WireMove],
        duration_s: f64,
    ) -> Result<(), String> {
        let mut bytes = Vec::new();
        for m in moves {
            let limits = if duration_s > 0.0 {
                (speed_units(m.speed_us_s), accel_units(m.accel_us_s2))
            } else {
                (0, 0)
            };
            if self.limits.get(&m.channel) != Some(&limits) {
                bytes.extend(self.frame(set_speed(m.channel, limits.0)));
                bytes.extend(self.frame(set_acceleration(m.channel, limits.1)));
                self.limits.insert(m.channel, limits);
            }
        }
        let mut sorted: Vec<&WireMove> = moves.iter().collect();
        sorted.sort_by_key(|m| m.channel);
        let contiguous = sorted.windows(2).all(|w| w[1].channel == w[0].channel + 1);
        if contiguous && sorted.len() > 1 {
            let q: Vec<u16> = sorted.iter().map(|m| quarter_us(m.us)).collect();
            bytes.extend(self.frame(set_multiple_targets(sorted[0].channel, &q)));
        } else {
            for m in &sorted {
                bytes.extend(self.frame(set_target(m.channel, quarter_us(m.us))));
            }
        }
        link.write(&bytes, "a move")
    }

    fn release(&mut self, link: &mut SerialLink, channels: &[u8]) -> Result<(), String> {
        let bytes: Vec<u8> = channels
            .iter()
            .flat_map(|c| self.frame(set_target(*c, 0)))
            .collect();
        link.write(&bytes, "a release")
    }

    fn is_moving(&mut self, link: &mut SerialLink, timeout: Duration) -> Result<bool, String> {
        link.discard_input();
        link.write(&self.frame(vec![GET_MOVING_STATE]), "get-moving-state")?;
        let b = link.read_exact(1, Instant::now() + timeout, "get-moving-state")?;
        match b[0] {
            0 => Ok(false),
            1 => Ok(true),
            other => Err(format!(
                "the answer to get-moving-state is 0x{other:02x}, neither 0 nor 1: wrong baud rate, or not a Maestro?"
            )),
        }
    }

    fn positions(
        &mut self,
        link: &mut SerialLink,
        channels: &[u8],
        timeout: Duration,
    ) -> Result<Vec<f64>, String> {
        link.discard_input();
        let mut out = Vec::with_capacity(channels.len());
        for ch in channels {
            link.write(&self.frame(get_position(*ch)), "get-position")?;
            let b = link.read_exact(2, Instant::now() + timeout, "get-position")?;
            out.push(f64::from(u16::from(b[0]) | (u16::from(b[1]) << 8)) / 4.0);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_are_byte_exact() {
        // The Maestro guide's own example: 1500 µs = 6000 quarter-µs = 0x70, 0x2E.
        assert_eq!(set_target(0, 6000), [0x84, 0x00, 0x70, 0x2E]);
        assert_eq!(set_speed(5, 140), [0x87, 0x05, 0x0C, 0x01]);
        assert_eq!(set_acceleration(4, 300), [0x89, 0x04, 0x7F, 0x01]);
        assert_eq!(
            set_multiple_targets(0, &[6000, 7000]),
            [0x9F, 0x02, 0x00, 0x70, 0x2E, 0x58, 0x36]
        );
        assert_eq!(get_position(2), [0x90, 0x02]);
        assert_eq!(
            pololu(12, &set_target(0, 6000)),
            [0xAA, 0x0C, 0x04, 0x00, 0x70, 0x2E]
        );
        assert_eq!(pololu(12, &[GET_MOVING_STATE]), [0xAA, 0x0C, 0x13]);
        assert_eq!(quarter_us(1500.0), 6000);
        assert_eq!(speed_units(2500.0), 100);
        assert_eq!(speed_units(1.0), 1, "moving at all is never 'no limit'");
        assert_eq!(accel_units(12_500.0), 40);
        assert_eq!(accel_units(1e9), 255);
        assert_eq!(
            describe_errors(0x0011),
            "serial signal error (wrong baud rate?), serial protocol error"
        );
    }
}
