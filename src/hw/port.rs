//! Controller ports for a real table (`--port SPEC`, `robix --driver SPEC`):
//!
//! - `serial:PATH[:PROTOCOL|:FILE.toml][:BAUD]` — the controller on a serial
//!   line: PROTOCOL `ssc32` (Lynxmotion SSC-32/32U), `maestro` (Pololu
//!   Maestro) — both with the standard wiring of [`Wiring::standard`] — or
//!   `line` (native Robix text, `ok` / `error` replies; the default); or a
//!   controller file naming protocol, baud rate and wiring
//!   (`controllers/*.toml`). BAUD overrides the file's; default 9600;
//! - `record:FILE` — every native command written to FILE, one per line,
//!   motion waits and pauses as comments (a dry run, or a test double);
//! - `print` — the same on standard output.

use std::io::Write;
use std::path::PathBuf;

use crate::robot::driver::{DriverError, PrintDriver, ServoDriver};
use crate::robot::hosted::HostedDriver;
use crate::robot::serial::{LineDriver, SerialSettings};
pub use crate::robot::wiring::Protocol;
use crate::robot::wiring::Wiring;

/// Which port: parsed from `--port`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PortSpec {
    Twin,
    Serial {
        path: String,
        protocol: Protocol,
        /// Given in the spec (else the controller file's, else 9600).
        baud: Option<u32>,
        /// The controller file, if one was named.
        wiring: Option<PathBuf>,
    },
    Record(PathBuf),
    Print,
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
        let (mut protocol, mut baud, mut wiring) = (None::<Protocol>, None, None::<PathBuf>);
        for p in parts {
            if let Ok(b) = p.parse::<u32>() {
                if !(300..=4_000_000).contains(&b) {
                    return Err(format!("{s:?}: baud rate {b} is not 300..4000000"));
                }
                baud = Some(b);
            } else if p.ends_with(".toml") {
                wiring = Some(PathBuf::from(p));
            } else {
                protocol = Some(p.parse::<Protocol>().map_err(|e| {
                    format!("{s:?}: {e}, nor a controller file (FILE.toml) or a baud rate")
                })?);
            }
        }
        if protocol.is_some() && wiring.is_some() {
            return Err(format!(
                "{s:?}: give the protocol or a controller file (which names its protocol), not both"
            ));
        }
        Ok(PortSpec::Serial {
            path: path.to_string(),
            protocol: protocol.unwrap_or(Protocol::Line),
            baud,
            wiring,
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
            PortSpec::Serial {
                path,
                protocol,
                baud,
                wiring,
            } => {
                let wiring = match wiring {
                    Some(f) => Wiring::load(f)?,
                    None => Wiring::standard(*protocol),
                };
                let baud = baud.or(wiring.baud).unwrap_or(9600);
                match wiring.protocol {
                    Protocol::Line => Box::new(
                        LineDriver::open(
                            path,
                            SerialSettings {
                                baud,
                                ..SerialSettings::default()
                            },
                        )
                        .and_then(LineDriver::hello)
                        .map_err(|e| e.to_string())?,
                    ),
                    Protocol::Ssc32 | Protocol::Maestro => {
                        Box::new(HostedDriver::open(path, wiring, baud).map_err(|e| e.to_string())?)
                    }
                }
            }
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
                baud: None,
                wiring: None,
            })
        );
        assert_eq!(
            "serial:/dev/pts/3:line:115200".parse::<PortSpec>(),
            Ok(PortSpec::Serial {
                path: "/dev/pts/3".into(),
                protocol: Protocol::Line,
                baud: Some(115200),
                wiring: None,
            })
        );
        assert_eq!(
            "serial:/dev/ttyUSB0:ssc32:115200".parse::<PortSpec>(),
            Ok(PortSpec::Serial {
                path: "/dev/ttyUSB0".into(),
                protocol: Protocol::Ssc32,
                baud: Some(115200),
                wiring: None,
            })
        );
        assert_eq!(
            "serial:/dev/ttyACM0:controllers/maestro.toml".parse::<PortSpec>(),
            Ok(PortSpec::Serial {
                path: "/dev/ttyACM0".into(),
                protocol: Protocol::Line,
                baud: None,
                wiring: Some("controllers/maestro.toml".into()),
            })
        );
        for bad in [
            "serial:",
            "serial:/dev/x:9",
            "serial:/dev/x:rs485",
            "serial:/dev/x:ssc32:c.toml",
            "usb",
            "serial:/dev/x:fast",
        ] {
            assert!(bad.parse::<PortSpec>().is_err(), "{bad}");
        }
    }
}
