//! The `line` protocol: native Robix commands as text over a serial line.
//! No controller on the market speaks it; it is ours (design D in the
//! script docs), for a controller that runs Robix itself — a
//! microcontroller sketch, or `marineblue twin serve --protocol line`:
//!
//! - host → controller: one native command per line, `\n`-terminated;
//! - controller → host: `ok` when a command is accepted, `error CODE MESSAGE`
//!   when refused;
//! - `sync` (host → controller) is a barrier: the reply `ok` comes once all
//!   queued motion has finished — that is how `wait` knows motion ended.
//!
//! The SSC-32 and Maestro drivers ([`super::hosted`]) run the Robix motion
//! model on the host instead. Every read has a deadline; a port that is
//! missing, times out or drops mid-move is a [`DriverError::Port`] naming
//! the port.

use std::time::{Duration, Instant};

use super::driver::{DriverError, ServoDriver};
use super::link::SerialLink;

/// Settings of a controller port, whatever its protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialSettings {
    pub baud: u32,
    /// Longest wait for a command's reply.
    pub reply_timeout: Duration,
    /// Longest wait for motion to finish.
    pub motion_timeout: Duration,
}

impl Default for SerialSettings {
    fn default() -> Self {
        SerialSettings {
            baud: 9600,
            reply_timeout: Duration::from_secs(2),
            motion_timeout: Duration::from_secs(30),
        }
    }
}

/// A controller speaking the `line` protocol.
pub struct LineDriver {
    link: SerialLink,
    settings: SerialSettings,
    /// Sleeps for `pause` (injected so tests need not wait in real time).
    pub sleep: fn(Duration),
}

impl LineDriver {
    /// Opens the port.
    ///
    /// # Errors
    /// The port is missing or cannot be configured.
    pub fn open(port: &str, settings: SerialSettings) -> Result<LineDriver, DriverError> {
        let link = SerialLink::open(port, settings.baud).map_err(|message| DriverError::Port {
            port: port.to_string(),
            message,
        })?;
        Ok(LineDriver {
            link,
            settings,
            sleep: std::thread::sleep,
        })
    }

    /// Checks the controller is there: a `sync` answered `ok`.
    ///
    /// # Errors
    /// No answer, or not `ok`.
    pub fn hello(mut self) -> Result<LineDriver, DriverError> {
        self.wait_motion().map_err(|e| match e {
            DriverError::Port { port, message } => DriverError::Port {
                port,
                message: format!(
                    "{message} (expected a line-protocol controller at {} baud)",
                    self.settings.baud
                ),
            },
            other => other,
        })?;
        Ok(self)
    }

    fn port_err(&self, message: String) -> DriverError {
        DriverError::Port {
            port: self.link.name().to_string(),
            message,
        }
    }

    fn exchange(&mut self, text: &str, timeout: Duration) -> Result<(), DriverError> {
        let what = format!("{text:?}");
        self.link
            .write(format!("{text}\n").as_bytes(), &what)
            .map_err(|m| self.port_err(m))?;
        let line = self
            .link
            .read_line(Instant::now() + timeout, b"\n", &what)
            .map_err(|m| self.port_err(m))?;
        let l = line.trim();
        if l.eq_ignore_ascii_case("ok") {
            Ok(())
        } else {
            Err(DriverError::Refused {
                command: text.to_string(),
                message: match l.strip_prefix("error") {
                    Some(rest) => rest.trim().to_string(),
                    None => format!("unexpected reply {l:?}"),
                },
            })
        }
    }
}

impl ServoDriver for LineDriver {
    fn send(&mut self, native: &str) -> Result<(), DriverError> {
        self.exchange(native, self.settings.reply_timeout)
    }

    fn wait_motion(&mut self) -> Result<(), DriverError> {
        self.exchange("sync", self.settings.motion_timeout)
    }

    fn pause(&mut self, seconds: f64) -> Result<(), DriverError> {
        if seconds > 0.0 {
            (self.sleep)(Duration::from_secs_f64(seconds));
        }
        Ok(())
    }
}
