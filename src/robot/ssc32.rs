//! Lynxmotion SSC-32 / SSC-32U: the ASCII protocol (`docs/hardware.md`).
//!
//! - a coordinated Robix `move` is one *group* line `#<ch>P<pw>…T<ms>\r`:
//!   every servo in it starts at the `\r` and arrives together after T ms;
//! - a `jump` is the same line without `T` (each servo at full speed);
//! - `Q\r` answers `.` (done) or `+` (moving); `QP <ch>\r` answers one byte
//!   per channel, the pulse width / 10 µs; `VER\r` a version line;
//! - `#<ch>P0\r` stops a channel's pulses (Lynxmotion's release).
//!
//! Moves are not acknowledged.

use std::time::{Duration, Instant};

use super::hosted::{Wire, WireMove};
use super::link::SerialLink;

/// The longest group time the SSC-32 accepts, ms.
pub const MAX_TIME_MS: u32 = 65535;

/// One group line: `#0P1500#1P1620T850\r` (no `T` when `time_ms` is none).
pub fn group(moves: &[(u8, u16)], time_ms: Option<u32>) -> String {
    let mut s = String::new();
    for (ch, pw) in moves {
        s.push_str(&format!("#{ch}P{pw}"));
    }
    if let Some(t) = time_ms {
        s.push_str(&format!("T{}", t.min(MAX_TIME_MS)));
    }
    s.push('\r');
    s
}

/// `#<ch>P0\r` for each channel: pulses off.
pub fn release(channels: &[u8]) -> String {
    let mut s: String = channels.iter().map(|c| format!("#{c}P0")).collect();
    s.push('\r');
    s
}

/// The move-status query.
pub const QUERY_MOVING: &str = "Q\r";
/// The version query.
pub const VERSION: &str = "VER\r";

/// `QP 0 QP 1 …\r`: the pulse widths of several channels, one byte each.
pub fn query_pulses(channels: &[u8]) -> String {
    let q: Vec<String> = channels.iter().map(|c| format!("QP {c}")).collect();
    format!("{}\r", q.join(" "))
}

/// The SSC-32 on the wire.
#[derive(Debug, Default)]
pub struct Ssc32;

impl Wire for Ssc32 {
    fn protocol(&self) -> &'static str {
        "SSC-32"
    }

    fn hello(&mut self, link: &mut SerialLink, timeout: Duration) -> Result<String, String> {
        link.discard_input();
        link.write(VERSION.as_bytes(), "VER")?;
        let v = link.read_line(Instant::now() + timeout, b"\r\n", "VER")?;
        if v.is_empty() || !v.bytes().all(|b| (0x20..0x7f).contains(&b)) {
            return Err(format!(
                "the answer to VER is not a version ({v:?}): wrong baud rate, or not an SSC-32?"
            ));
        }
        Ok(v)
    }

    fn send_move(
        &mut self,
        link: &mut SerialLink,
        moves: &[WireMove],
        duration_s: f64,
    ) -> Result<(), String> {
        let pws: Vec<(u8, u16)> = moves
            .iter()
            .map(|m| (m.channel, m.us.round() as u16))
            .collect();
        let time = (duration_s > 0.0).then(|| (duration_s * 1000.0).ceil() as u32);
        link.write(group(&pws, time).as_bytes(), "a group move")
    }

    fn release(&mut self, link: &mut SerialLink, channels: &[u8]) -> Result<(), String> {
        link.write(release(channels).as_bytes(), "a release")
    }

    fn is_moving(&mut self, link: &mut SerialLink, timeout: Duration) -> Result<bool, String> {
        link.discard_input();
        link.write(QUERY_MOVING.as_bytes(), "Q")?;
        let b = link.read_exact(1, Instant::now() + timeout, "Q")?;
        match b[0] {
            b'.' => Ok(false),
            b'+' => Ok(true),
            other => Err(format!(
                "the answer to Q is 0x{other:02x}, neither '.' nor '+': wrong baud rate, or not an SSC-32?"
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
        link.write(query_pulses(channels).as_bytes(), "QP")?;
        let b = link.read_exact(channels.len(), Instant::now() + timeout, "QP")?;
        Ok(b.iter().map(|x| f64::from(*x) * 10.0).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_are_byte_exact() {
        assert_eq!(
            group(&[(0, 1500), (1, 1620)], Some(850)),
            "#0P1500#1P1620T850\r"
        );
        assert_eq!(group(&[(4, 900)], None), "#4P900\r");
        assert_eq!(group(&[(31, 2500)], Some(100_000)), "#31P2500T65535\r");
        assert_eq!(release(&[2, 3]), "#2P0#3P0\r");
        assert_eq!(query_pulses(&[0, 1, 4]), "QP 0 QP 1 QP 4\r");
        assert_eq!(QUERY_MOVING.as_bytes(), b"Q\r");
        assert_eq!(VERSION.as_bytes(), b"VER\r");
    }
}
