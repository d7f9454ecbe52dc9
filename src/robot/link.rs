//! A serial line to a controller, with every read bounded in time and
//! size: a peer that trickles bytes, never answers, floods garbage or
//! hangs up cannot hold the host past a deadline.

use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// The longest reply line read; longer is garbage (a wrong baud rate, or
/// not a controller at all).
pub const MAX_REPLY_BYTES: usize = 256;

/// One open serial line.
pub struct SerialLink {
    name: String,
    writer: Box<dyn serialport::SerialPort>,
    reader: Box<dyn serialport::SerialPort>,
    /// Bytes read past the last reply.
    pending: Vec<u8>,
}

impl SerialLink {
    /// Opens `path` at `baud`, 8N1, raw.
    ///
    /// # Errors
    /// The port is missing or cannot be configured (the message says which).
    pub fn open(path: &str, baud: u32) -> Result<SerialLink, String> {
        let p = serialport::new(path, baud)
            .timeout(Duration::from_millis(100))
            .open()
            .map_err(|e| format!("cannot open: {e}"))?;
        let r = p
            .try_clone()
            .map_err(|e| format!("cannot share the port: {e}"))?;
        Ok(SerialLink {
            name: path.to_string(),
            writer: p,
            reader: r,
            pending: Vec::new(),
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Writes all of `bytes` (`what` names them in errors).
    ///
    /// # Errors
    /// The write failed (cable pulled, port gone).
    pub fn write(&mut self, bytes: &[u8], what: &str) -> Result<(), String> {
        self.writer
            .write_all(bytes)
            .and_then(|_| self.writer.flush())
            .map_err(|e| format!("write of {what} failed: {e}"))
    }

    /// Throws away whatever the peer sent unasked (stale bytes before a query).
    pub fn discard_input(&mut self) {
        self.pending.clear();
        let _ = self.reader.clear(serialport::ClearBuffer::Input);
    }

    /// Reads more bytes into `pending`, waiting at most until `deadline`.
    /// Returns false when the deadline passed with nothing read.
    fn fill(&mut self, deadline: Instant, what: &str) -> Result<bool, String> {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(false);
        }
        self.reader
            .set_timeout(left)
            .map_err(|e| format!("cannot set a timeout: {e}"))?;
        let mut chunk = [0u8; 64];
        match self.reader.read(&mut chunk) {
            Ok(0) => Err(format!("the controller went away during {what}")),
            Ok(n) => {
                self.pending.extend_from_slice(&chunk[..n]);
                Ok(true)
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                        | std::io::ErrorKind::WouldBlock
                ) =>
            {
                Ok(true)
            }
            Err(e) => Err(format!("read after {what} failed: {e}")),
        }
    }

    /// Exactly `n` bytes of reply before `deadline`.
    ///
    /// # Errors
    /// Fewer arrived in time, or the port failed.
    pub fn read_exact(
        &mut self,
        n: usize,
        deadline: Instant,
        what: &str,
    ) -> Result<Vec<u8>, String> {
        let start = Instant::now();
        while self.pending.len() < n {
            if !self.fill(deadline, what)? {
                return Err(format!(
                    "no answer to {what} within {:.2} s (got {} of {n} bytes{}): is the controller on, at this baud rate, speaking this protocol?",
                    start.elapsed().as_secs_f64(),
                    self.pending.len(),
                    if self.pending.is_empty() {
                        String::new()
                    } else {
                        format!(": {:02x?}", self.pending)
                    }
                ));
            }
        }
        Ok(self.pending.drain(..n).collect())
    }

    /// One reply line ended by any of `ends`, whole, before `deadline`.
    ///
    /// # Errors
    /// No line end in time or within [`MAX_REPLY_BYTES`], or the port failed.
    pub fn read_line(
        &mut self,
        deadline: Instant,
        ends: &[u8],
        what: &str,
    ) -> Result<String, String> {
        let start = Instant::now();
        loop {
            if let Some(end) = self.pending.iter().position(|b| ends.contains(b)) {
                let line: Vec<u8> = self.pending.drain(..=end).collect();
                return Ok(String::from_utf8_lossy(&line).trim().to_string());
            }
            if self.pending.len() > MAX_REPLY_BYTES {
                let shown = String::from_utf8_lossy(&self.pending[..32]).into_owned();
                self.pending.clear();
                return Err(format!(
                    "the reply to {what} is over {MAX_REPLY_BYTES} bytes with no line end ({shown:?}…): wrong baud rate or protocol?"
                ));
            }
            if !self.fill(deadline, what)? {
                return Err(format!(
                    "no whole reply to {what} within {:.1} s{}",
                    start.elapsed().as_secs_f64(),
                    if self.pending.is_empty() {
                        String::new()
                    } else {
                        format!(
                            " (got {:?} and no line end)",
                            String::from_utf8_lossy(&self.pending)
                        )
                    }
                ));
            }
        }
    }
}
