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

use std::io::{Read, Write};
use std::time::{Duration, Instant};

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

/// The longest reply line read; longer is garbage (a wrong baud rate, or
/// not a controller at all).
pub const MAX_REPLY_BYTES: usize = 256;

/// The real controller on a serial port.
pub struct SerialDriver<E: Encoder = LineEncoder> {
    port_name: String,
    writer: Box<dyn serialport::SerialPort>,
    reader: Box<dyn serialport::SerialPort>,
    /// Bytes read past the last reply line.
    pending: Vec<u8>,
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
            reader: r,
            pending: Vec::new(),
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
        let line = self.read_reply(Instant::now() + timeout, what, timeout)?;
        self.encoder
            .reply(&line)
            .map_err(|message| DriverError::Refused {
                command: what.to_string(),
                message,
            })
    }

    /// One reply line, whole, before `deadline`: a peer that trickles bytes
    /// or never sends a newline cannot hold the host past it.
    fn read_reply(
        &mut self,
        deadline: Instant,
        what: &str,
        timeout: Duration,
    ) -> Result<String, DriverError> {
        let mut chunk = [0u8; 64];
        loop {
            if let Some(end) = self.pending.iter().position(|b| *b == b'\n') {
                let line: Vec<u8> = self.pending.drain(..=end).collect();
                return Ok(String::from_utf8_lossy(&line).trim().to_string());
            }
            if self.pending.len() > MAX_REPLY_BYTES {
                let shown = String::from_utf8_lossy(&self.pending[..32]).into_owned();
                self.pending.clear();
                return Err(self.port_err(format!(
                    "the reply to {what:?} is over {MAX_REPLY_BYTES} bytes with no line end ({shown:?}…): wrong baud rate or protocol?"
                )));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(self.port_err(format!(
                    "no whole reply to {what:?} within {:.1} s{}",
                    timeout.as_secs_f64(),
                    if self.pending.is_empty() {
                        String::new()
                    } else {
                        format!(
                            " (got {:?} and no line end)",
                            String::from_utf8_lossy(&self.pending)
                        )
                    }
                )));
            }
            self.reader
                .set_timeout(left)
                .map_err(|e| self.port_err(format!("cannot set timeout: {e}")))?;
            match self.reader.read(&mut chunk) {
                Ok(0) => {
                    return Err(self.port_err(format!("the controller went away during {what:?}")))
                }
                Ok(n) => self.pending.extend_from_slice(&chunk[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(self.port_err(format!("read after {what:?} failed: {e}"))),
            }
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
