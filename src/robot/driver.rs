//! The seam between robot control and a controller: native-command text in.
//!
//! Implementations: [`RecordingDriver`] (the test double: records the
//! stream), [`PrintDriver`] (writes it to stdout), the twin's
//! `sim::driver::SimDriver`, and the real controller port (to come). The game
//! loop cannot tell which one it drives.

/// A controller or port failure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DriverError {
    #[error("controller port {port}: {message}")]
    Port { port: String, message: String },
    #[error("controller refused {command:?}: {message}")]
    Refused { command: String, message: String },
    #[error("motion did not finish within {seconds} s")]
    Timeout { seconds: f64 },
    /// The guarded port held the next command back for too long.
    #[error(
        "something stayed over the board for {seconds} s: the arm stopped before its next command"
    )]
    Blocked { seconds: f64 },
}

/// A Robix controller as robot control sees it.
pub trait ServoDriver {
    /// Hands one native command (canonical text, e.g. `move 1,2 to 300`) to the controller.
    fn send(&mut self, native: &str) -> Result<(), DriverError>;
    /// Blocks (in the driver's time) until all issued motion has finished.
    fn wait_motion(&mut self) -> Result<(), DriverError>;
    /// Lets `seconds` pass (the host side of `wait n`).
    fn pause(&mut self, seconds: f64) -> Result<(), DriverError>;
}

/// Records every call: the test double for golden command traces.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordingDriver {
    pub commands: Vec<String>,
    /// Every call in order: commands, `wait-motion`, `pause S`.
    pub trace: Vec<String>,
}

impl ServoDriver for RecordingDriver {
    fn send(&mut self, native: &str) -> Result<(), DriverError> {
        self.commands.push(native.to_string());
        self.trace.push(native.to_string());
        Ok(())
    }
    fn wait_motion(&mut self) -> Result<(), DriverError> {
        self.trace.push("wait-motion".into());
        Ok(())
    }
    fn pause(&mut self, seconds: f64) -> Result<(), DriverError> {
        self.trace.push(format!("pause {seconds:.1}"));
        Ok(())
    }
}

/// Prints the native command stream, one command per line. A closed
/// standard output (`| head -1`) is a port error, not a panic.
#[derive(Debug, Default)]
pub struct PrintDriver;

impl PrintDriver {
    fn line(text: &str) -> Result<(), DriverError> {
        use std::io::Write;
        let mut out = std::io::stdout().lock();
        writeln!(out, "{text}")
            .and_then(|_| out.flush())
            .map_err(|e| DriverError::Port {
                port: "standard output".into(),
                message: e.to_string(),
            })
    }
}

impl ServoDriver for PrintDriver {
    fn send(&mut self, native: &str) -> Result<(), DriverError> {
        PrintDriver::line(native)
    }
    fn wait_motion(&mut self) -> Result<(), DriverError> {
        PrintDriver::line("# (wait for motion)")
    }
    fn pause(&mut self, seconds: f64) -> Result<(), DriverError> {
        if seconds > 0.0 {
            PrintDriver::line(&format!("# (pause {seconds:.1} s)"))?;
        }
        Ok(())
    }
}
