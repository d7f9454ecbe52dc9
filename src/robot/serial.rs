//! The real controller port: native commands over a serial line.
//!
//! The RCS-6 parallel-port box's byte protocol is not documented anywhere we
//! found, so the wire format is behind [`Encoder`]; the default,
//! [`LineEncoder`], is ours (design D in the script docs):
//!
//! - host → controller: one native command per line, `\n`-terminated;
//! - controller → host: `ok` when a command is accepted, `error CODE MESSAGE`
//!   when refused;
//! - `sync` (host → controller) is a barrier: the reply `ok` comes once all
//!   queued motion has finished — that is how `wait` knows motion ended.
//!
//! A byte-level encoder for the parallel-port box slots in by implementing
//! [`Encoder`]. Every read has a timeout; a port that is missing, times out or
//! drops mid-move is a [`DriverError::Port`] naming the port.

use std::io::{BufRead, BufReader, Write};
use std::time::Duration;

use super::driver::{DriverError, ServoDriver};

/// How commands become bytes and replies become results.
pub trait Encoder {
    /// Bytes for one native command.
    fn command(&self, native: &str) -> Vec<u8>;
    /// Bytes of the motion barrier.
    fn sync(&self) -> Vec<u8>;
    /// Interprets one reply line: `Ok(())` accepted, `Err(message)` refused.
    fn reply(&self, line: &str) -> Result<(), String>;
}

/// Text lines (the default wire format).
#[derive(Debug, Clone, Copy, Default)]
pub struct LineEncoder;

impl Encoder for LineEncoder {
    fn command(&self, native: &str) -> Vec<u8> {
        format!("{native}\n").into_bytes()
    }
    fn sync(&self) -> Vec<u8> {
        b"sync\n".to_vec()
    }
    fn reply(&self, line: &str) -> Result<(), String> {
        let l = line.trim();
        if l.eq_ignore_ascii_case("ok") {
            Ok(())
        } else if let Some(rest) = l.strip_prefix("error") {
            Err(rest.trim().to_string())
        } else {
            Err(format!("unexpected reply {l:?}"))
        }
    }
}

/// Settings of the port.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialSettings {
    pub baud: u32,
    /// Longest wait for a command's reply.
    pub reply_timeout: Duration,
    /// Longest wait for motion to finish (the `sync` reply).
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

/// The real controller on a serial port.
pub struct SerialDriver<E: Encoder = LineEncoder> {
    port_name: String,
    writer: Box<dyn serialport::SerialPort>,
    reader: BufReader<Box<dyn serialport::SerialPort>>,
    encoder: E,
    settings: SerialSettings,
    /// Sleeps for `pause` (injected so tests need not wait in real time).
    pub sleep: fn(Duration),
}

impl SerialDriver<LineEncoder> {
    /// Opens a port with the line protocol.
    ///
    /// # Errors
    /// The port is missing or cannot be configured.
    pub fn open(
        port: &str,
        settings: SerialSettings,
    ) -> Result<SerialDriver<LineEncoder>, DriverError> {
        SerialDriver::open_with(port, settings, LineEncoder)
    }
}

impl<E: Encoder> SerialDriver<E> {
    /// Opens a port with a given wire format.
    ///
    /// # Errors
    /// The port is missing or cannot be configured.
    pub fn open_with(
        port: &str,
        settings: SerialSettings,
        encoder: E,
    ) -> Result<SerialDriver<E>, DriverError> {
        let err = |message: String| DriverError::Port {
            port: port.to_string(),
            message,
        };
        let p = serialport::new(port, settings.baud)
            .timeout(settings.reply_timeout)
            .open()
            .map_err(|e| err(format!("cannot open: {e}")))?;
        let r = p
            .try_clone()
            .map_err(|e| err(format!("cannot share the port: {e}")))?;
        Ok(SerialDriver {
            port_name: port.to_string(),
            writer: p,
            reader: BufReader::new(r),
            encoder,
            settings,
            sleep: std::thread::sleep,
        })
    }

    fn port_err(&self, message: String) -> DriverError {
        DriverError::Port {
            port: self.port_name.clone(),
            message,
        }
    }

    fn exchange(&mut self, bytes: &[u8], what: &str, timeout: Duration) -> Result<(), DriverError> {
        self.writer
            .write_all(bytes)
            .and_then(|_| self.writer.flush())
            .map_err(|e| self.port_err(format!("write of {what:?} failed: {e}")))?;
        self.reader
            .get_mut()
            .set_timeout(timeout)
            .map_err(|e| self.port_err(format!("cannot set timeout: {e}")))?;
        let mut line = String::new();
        match self.reader.read_line(&mut line) {
            Ok(0) => Err(self.port_err(format!("the controller went away during {what:?}"))),
            Ok(_) => self
                .encoder
                .reply(&line)
                .map_err(|message| DriverError::Refused {
                    command: what.to_string(),
                    message,
                }),
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => Err(self.port_err(format!(
                "no reply to {what:?} within {:.1} s",
                timeout.as_secs_f64()
            ))),
            Err(e) => Err(self.port_err(format!("read after {what:?} failed: {e}"))),
        }
    }
}

impl<E: Encoder> ServoDriver for SerialDriver<E> {
    fn send(&mut self, native: &str) -> Result<(), DriverError> {
        let bytes = self.encoder.command(native);
        self.exchange(&bytes, native, self.settings.reply_timeout)
    }

    fn wait_motion(&mut self) -> Result<(), DriverError> {
        let bytes = self.encoder.sync();
        self.exchange(&bytes, "sync", self.settings.motion_timeout)
    }

    fn pause(&mut self, seconds: f64) -> Result<(), DriverError> {
        if seconds > 0.0 {
            (self.sleep)(Duration::from_secs_f64(seconds));
        }
        Ok(())
    }
}
