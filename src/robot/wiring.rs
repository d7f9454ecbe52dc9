//! The controller file: which protocol a real controller speaks, at what
//! baud rate, and how each Robix servo is wired to it — channel, µs per
//! Robix unit, the pulse of the centre (`p0pos` 3000), and the pulse range
//! the servo may be given. `controllers/ssc32u.toml` and
//! `controllers/maestro.toml` are documented examples.
//!
//! Checked on load: every error names the file, the field and, where the
//! TOML parser knows it, the line.

use std::path::Path;

use serde::Deserialize;

/// The wire protocol of a controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// Native Robix text, `ok` / `error` replies (ours; `twin serve --protocol line`).
    Line,
    /// Lynxmotion SSC-32 / SSC-32U: ASCII group moves, `Q`, `QP`, `VER`.
    Ssc32,
    /// Pololu Maestro: the compact protocol, or the Pololu protocol with `device`.
    Maestro,
}

impl Protocol {
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Line => "line",
            Protocol::Ssc32 => "ssc32",
            Protocol::Maestro => "maestro",
        }
    }

    /// Channels the controller has (the largest family member).
    pub fn channels(self) -> u8 {
        match self {
            Protocol::Line => 32,
            Protocol::Ssc32 => 32,
            Protocol::Maestro => 24,
        }
    }
}

impl std::str::FromStr for Protocol {
    type Err = String;
    fn from_str(s: &str) -> Result<Protocol, String> {
        match s {
            "line" => Ok(Protocol::Line),
            "ssc32" => Ok(Protocol::Ssc32),
            "maestro" => Ok(Protocol::Maestro),
            other => Err(format!(
                "{other:?} is not a protocol (line, ssc32, maestro)"
            )),
        }
    }
}

/// How one Robix servo is wired.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoWiring {
    /// The Robix servo number, 1-based (1–3 the planar joints, 4 the wrist, 5 the gripper).
    pub servo: u8,
    /// The controller's channel, 0-based.
    pub channel: u8,
    /// Pulse width per Robix unit, µs (Robix: 0.5).
    #[serde(default = "default_us_per_unit")]
    pub us_per_unit: f64,
    /// Pulse width at Robix absolute position 3000 (the default `p0pos`), µs.
    #[serde(default = "default_centre_us")]
    pub centre_us: f64,
    /// The narrowest pulse this servo may be given, µs.
    #[serde(default = "default_min_us")]
    pub min_us: f64,
    /// The widest pulse this servo may be given, µs.
    #[serde(default = "default_max_us")]
    pub max_us: f64,
}

fn default_us_per_unit() -> f64 {
    0.5
}
fn default_centre_us() -> f64 {
    1500.0
}
fn default_min_us() -> f64 {
    800.0
}
fn default_max_us() -> f64 {
    2200.0
}
fn default_poll_ms() -> u64 {
    20
}
fn default_reply_ms() -> u64 {
    500
}
fn default_motion_s() -> f64 {
    30.0
}

/// A whole controller file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wiring {
    pub protocol: Protocol,
    /// Serial speed (8N1).
    #[serde(default)]
    pub baud: Option<u32>,
    /// Maestro only: the device number of the Pololu protocol (0–127);
    /// absent, the compact protocol.
    #[serde(default)]
    pub device: Option<u8>,
    /// How often motion completion is polled, ms.
    #[serde(default = "default_poll_ms")]
    pub poll_ms: u64,
    /// Longest wait for an answer to a query, ms.
    #[serde(default = "default_reply_ms")]
    pub reply_timeout_ms: u64,
    /// Longest a move may take past its planned end before it is a fault, s.
    #[serde(default = "default_motion_s")]
    pub motion_timeout_s: f64,
    /// One entry per wired servo.
    pub servo: Vec<ServoWiring>,
}

impl Wiring {
    /// Five servos on channels 0–4 with Robix's own scale (0.5 µs per unit,
    /// 1500 µs centre, 800–2200 µs): what `serial:PATH:ssc32` assumes.
    pub fn standard(protocol: Protocol) -> Wiring {
        Wiring {
            protocol,
            baud: None,
            device: None,
            poll_ms: default_poll_ms(),
            reply_timeout_ms: default_reply_ms(),
            motion_timeout_s: default_motion_s(),
            servo: (1..=5)
                .map(|servo| ServoWiring {
                    servo,
                    channel: servo - 1,
                    us_per_unit: default_us_per_unit(),
                    centre_us: default_centre_us(),
                    min_us: default_min_us(),
                    max_us: default_max_us(),
                })
                .collect(),
        }
    }

    /// Reads and checks a controller file.
    ///
    /// # Errors
    /// Unreadable, not TOML, an unknown or missing field, a value out of
    /// range: the message names the file, the field and the line.
    pub fn load(path: &Path) -> Result<Wiring, String> {
        let text = crate::files::read_text_bounded(path, crate::files::MAX_CONFIG_BYTES)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Wiring::parse(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Parses and checks controller-file text.
    ///
    /// # Errors
    /// As [`Wiring::load`], without the file name.
    pub fn parse(text: &str) -> Result<Wiring, String> {
        let de = toml::Deserializer::parse(text).map_err(|e| e.to_string().trim().to_string())?;
        let w: Wiring = serde_path_to_error::deserialize(de).map_err(|e| {
            let field = crate::scene::path_string(e.path()).unwrap_or_default();
            let message = e.into_inner().to_string().trim().to_string();
            format!("{field}: {message}")
        })?;
        w.check().map_err(
            |(field, message)| match crate::scene::find_key_line(text, &field) {
                Some(line) => format!("{field} (line {line}): {message}"),
                None => format!("{field}: {message}"),
            },
        )?;
        Ok(w)
    }

    fn check(&self) -> Result<(), (String, String)> {
        let fail = |f: &str, m: String| Err((f.to_string(), m));
        if let Some(b) = self.baud {
            if !(300..=4_000_000).contains(&b) {
                return fail("baud", format!("must be within 300..4000000, got {b}"));
            }
        }
        if let Some(d) = self.device {
            if self.protocol != Protocol::Maestro {
                return fail(
                    "device",
                    format!(
                        "only a Maestro has a device number, not {}",
                        self.protocol.name()
                    ),
                );
            }
            if d > 127 {
                return fail("device", format!("must be within 0..127, got {d}"));
            }
        }
        if !(1..=1000).contains(&self.poll_ms) {
            return fail(
                "poll_ms",
                format!("must be within 1..1000, got {}", self.poll_ms),
            );
        }
        if !(10..=10_000).contains(&self.reply_timeout_ms) {
            return fail(
                "reply_timeout_ms",
                format!("must be within 10..10000, got {}", self.reply_timeout_ms),
            );
        }
        if !(self.motion_timeout_s.is_finite() && (0.5..=600.0).contains(&self.motion_timeout_s)) {
            return fail(
                "motion_timeout_s",
                format!("must be within 0.5..600, got {}", self.motion_timeout_s),
            );
        }
        if self.servo.is_empty() {
            return fail("servo", "no servo is wired".into());
        }
        for (i, s) in self.servo.iter().enumerate() {
            let f = |name: &str| format!("servo[{i}].{name}");
            if !(1..=6).contains(&s.servo) {
                return fail(
                    &f("servo"),
                    format!("must be a Robix servo 1..6, got {}", s.servo),
                );
            }
            if s.channel >= self.protocol.channels() {
                return fail(
                    &f("channel"),
                    format!(
                        "a {} has channels 0..{}, got {}",
                        self.protocol.name(),
                        self.protocol.channels() - 1,
                        s.channel
                    ),
                );
            }
            if let Some(j) = self.servo[..i].iter().position(|o| o.servo == s.servo) {
                return fail(
                    &f("servo"),
                    format!("servo {} is already wired in servo[{j}]", s.servo),
                );
            }
            if let Some(j) = self.servo[..i].iter().position(|o| o.channel == s.channel) {
                return fail(
                    &f("channel"),
                    format!("channel {} already drives servo[{j}]", s.channel),
                );
            }
            if !(s.us_per_unit.is_finite() && s.us_per_unit > 0.0 && s.us_per_unit <= 2.0) {
                return fail(
                    &f("us_per_unit"),
                    format!("must be within (0, 2] µs, got {}", s.us_per_unit),
                );
            }
            for (name, v) in [
                ("centre_us", s.centre_us),
                ("min_us", s.min_us),
                ("max_us", s.max_us),
            ] {
                if !(v.is_finite() && (400.0..=2600.0).contains(&v)) {
                    return fail(&f(name), format!("must be within 400..2600 µs, got {v}"));
                }
            }
            if s.min_us >= s.max_us {
                return fail(
                    &f("min_us"),
                    format!("must be below max_us ({} ≥ {})", s.min_us, s.max_us),
                );
            }
            if !(s.min_us..=s.max_us).contains(&s.centre_us) {
                return fail(
                    &f("centre_us"),
                    format!(
                        "must lie within min_us..max_us ({}..{}), got {}",
                        s.min_us, s.max_us, s.centre_us
                    ),
                );
            }
        }
        Ok(())
    }

    /// The wiring of a Robix channel (0-based servo − 1).
    pub fn of(&self, channel: usize) -> Option<&ServoWiring> {
        self.servo
            .iter()
            .find(|s| usize::from(s.servo) == channel + 1)
    }
}

impl ServoWiring {
    /// Pulse width for a pulse position (Robix units relative to 3000), µs.
    pub fn pulse_us(&self, pulse_units: f64) -> f64 {
        self.centre_us + pulse_units * self.us_per_unit
    }

    /// Pulse position (units relative to 3000) of a pulse width.
    pub fn units_of(&self, us: f64) -> f64 {
        (us - self.centre_us) / self.us_per_unit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_files_load_and_mistakes_are_named() {
        for f in ["controllers/ssc32u.toml", "controllers/maestro.toml"] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(f);
            Wiring::load(&path).unwrap_or_else(|e| panic!("{e}"));
        }
        let base = "protocol = \"ssc32\"\n[[servo]]\nservo = 1\nchannel = 0\n";
        assert!(Wiring::parse(base).is_ok());
        for (text, says) in [
            (
                "protocol = \"rs485\"\n[[servo]]\nservo = 1\nchannel = 0\n",
                "protocol",
            ),
            (
                "protocol = \"ssc32\"\nbaud = 12\n[[servo]]\nservo = 1\nchannel = 0\n",
                "baud",
            ),
            (
                "protocol = \"ssc32\"\n[[servo]]\nservo = 1\nchannel = 40\n",
                "servo[0].channel",
            ),
            (
                "protocol = \"maestro\"\n[[servo]]\nservo = 1\nchannel = 30\n",
                "channels 0..23",
            ),
            (
                &format!("{base}[[servo]]\nservo = 1\nchannel = 1\n"),
                "already wired",
            ),
            (
                &format!("{base}[[servo]]\nservo = 2\nchannel = 0\n"),
                "already drives",
            ),
            (&format!("{base}us_per_unit = 0\n"), "servo[0].us_per_unit"),
            (
                &format!("{base}min_us = 2000\nmax_us = 1000\n"),
                "servo[0].min_us",
            ),
            (&format!("{base}centre = 1500\n"), "unknown field"),
            (
                "protocol = \"ssc32\"\ndevice = 3\n[[servo]]\nservo = 1\nchannel = 0\n",
                "device",
            ),
            ("protocol = \"ssc32\"\n", "servo"),
        ] {
            let e = Wiring::parse(text).unwrap_err();
            assert!(e.contains(says), "{text:?}: {e}");
        }
        let e = Wiring::parse(&format!("{base}max_us = 9000\n")).unwrap_err();
        assert!(e.contains("servo[0].max_us (line 5)"), "{e}");
    }
}
