//! Controller ports for a real table (`--port SPEC`, `robix --driver SPEC`):
//!
//! - `serial:PATH[:PROTOCOL][:BAUD]` — the controller on a serial line;
//!   PROTOCOL `line` (one native command per line, `ok` / `error` replies;
//!   the default), BAUD default 9600;
//! - `record:FILE` — every native command written to FILE, one per line,
//!   motion waits and pauses as comments (a dry run, or a test double);
//! - `print` — the same on standard output.

use std::io::Write;
use std::path::PathBuf;

use crate::robot::driver::{DriverError, PrintDriver, ServoDriver};
use crate::robot::serial::{SerialDriver, SerialSettings};

/// Which port: parsed from `--port`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PortSpec {
    Twin,
    Serial {
        path: String,
        protocol: Protocol,
        baud: u32,
    },
    Record(PathBuf),
    Print,
}

/// The wire protocol on a serial port.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// One native command per line, `ok` / `error CODE MESSAGE` back.
    Line,
}

impl std::str::FromStr for PortSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<PortSpec, String> {
        match s {
            "twin" => return Ok(PortSpec::Twin),
            "print" => return Ok(PortSpec::Print),
            _ => {}
        }
        if let Some(f) = s.strip_prefix("record:") {
            return Ok(PortSpec::Record(f.into()));
        }
        let Some(rest) = s.strip_prefix("serial:") else {
            return Err(format!(
                "{s:?}: expected twin, print, record:FILE or serial:PATH[:PROTOCOL][:BAUD]"
            ));
        };
        let mut parts = rest.split(':');
        let path = parts.next().unwrap_or("");
        if path.is_empty() {
            return Err(format!(
                "{s:?}: serial: needs the port's path (e.g. serial:/dev/ttyUSB0)"
            ));
        }
        let (mut protocol, mut baud) = (Protocol::Line, 9600u32);
        for p in parts {
            if let Ok(b) = p.parse::<u32>() {
                if !(300..=4_000_000).contains(&b) {
                    return Err(format!("{s:?}: baud rate {b} is not 300..4000000"));
                }
                baud = b;
                continue;
            }
            protocol = match p {
                "line" => Protocol::Line,
                "ssc32" | "maestro" => {
                    return Err(format!(
                        "{s:?}: the {p} protocol is not built in this version (only line)"
                    ))
                }
                other => {
                    return Err(format!(
                        "{s:?}: {other:?} is neither a protocol (line) nor a baud rate"
                    ))
                }
            };
        }
        Ok(PortSpec::Serial {
            path: path.to_string(),
            protocol,
            baud,
        })
    }
}

impl PortSpec {
    /// Opens a real port (`twin` is the twin's own, built with the twin).
    ///
    /// # Errors
    /// The serial port or the record file cannot be opened (named).
    pub fn open(&self) -> Result<Box<dyn ServoDriver>, String> {
        Ok(match self {
            PortSpec::Twin => return Err("the twin's port is built with the twin".into()),
            PortSpec::Print => Box::new(PrintDriver),
            PortSpec::Record(f) => Box::new(RecordFile::create(f)?),
            PortSpec::Serial { path, baud, .. } => Box::new(
                SerialDriver::open(
                    path,
                    SerialSettings {
                        baud: *baud,
                        ..SerialSettings::default()
                    },
                )
                .map_err(|e| e.to_string())?,
            ),
        })
    }
}

/// A port opened when first used (a GUI opens a new game's table while
/// the last game still holds the serial port; a serial port is exclusive).
pub struct LazyPort {
    spec: PortSpec,
    inner: Option<Box<dyn ServoDriver>>,
}

impl LazyPort {
    pub fn new(spec: PortSpec) -> LazyPort {
        LazyPort { spec, inner: None }
    }

    fn port(&mut self) -> Result<&mut dyn ServoDriver, DriverError> {
        if self.inner.is_none() {
            let p = self.spec.open().map_err(|message| DriverError::Port {
                port: format!("{:?}", self.spec),
                message,
            })?;
            self.inner = Some(p);
        }
        match self.inner.as_mut() {
            Some(p) => Ok(p.as_mut()),
            None => Err(DriverError::Port {
                port: format!("{:?}", self.spec),
                message: "not open".into(),
            }),
        }
    }
}

impl ServoDriver for LazyPort {
    fn send(&mut self, native: &str) -> Result<(), DriverError> {
        self.port()?.send(native)
    }
    fn wait_motion(&mut self) -> Result<(), DriverError> {
        self.port()?.wait_motion()
    }
    fn pause(&mut self, seconds: f64) -> Result<(), DriverError> {
        self.port()?.pause(seconds)
    }
}

/// `record:FILE`.
pub struct RecordFile {
    path: PathBuf,
    file: std::fs::File,
}

impl RecordFile {
    /// # Errors
    /// The file cannot be created.
    pub fn create(path: &std::path::Path) -> Result<RecordFile, String> {
        let file = std::fs::File::create(path)
            .map_err(|e| format!("--port record:{}: {e}", path.display()))?;
        Ok(RecordFile {
            path: path.to_owned(),
            file,
        })
    }

    fn line(&mut self, text: &str) -> Result<(), DriverError> {
        writeln!(self.file, "{text}")
            .and_then(|_| self.file.flush())
            .map_err(|e| DriverError::Port {
                port: self.path.display().to_string(),
                message: e.to_string(),
            })
    }
}

impl ServoDriver for RecordFile {
    fn send(&mut self, native: &str) -> Result<(), DriverError> {
        self.line(native)
    }
    fn wait_motion(&mut self) -> Result<(), DriverError> {
        self.line("# wait for motion")
    }
    fn pause(&mut self, seconds: f64) -> Result<(), DriverError> {
        self.line(&format!("# pause {seconds:.1} s"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_or_say_why_not() {
        assert_eq!(
            "serial:/dev/ttyUSB0".parse::<PortSpec>(),
            Ok(PortSpec::Serial {
                path: "/dev/ttyUSB0".into(),
                protocol: Protocol::Line,
                baud: 9600
            })
        );
        assert_eq!(
            "serial:/dev/pts/3:line:115200".parse::<PortSpec>(),
            Ok(PortSpec::Serial {
                path: "/dev/pts/3".into(),
                protocol: Protocol::Line,
                baud: 115200
            })
        );
        for bad in [
            "serial:",
            "serial:/dev/x:9",
            "serial:/dev/x:ssc32",
            "usb",
            "serial:/dev/x:fast",
        ] {
            assert!(bad.parse::<PortSpec>().is_err(), "{bad}");
        }
    }
}
