//! The hardware path: a table assembled from a real camera source, a real
//! controller port and a person, with the wall clock — the same seams the
//! twin implements, so the same loop plays on it.
//!
//! - [`camera`]: `file:`, `dir:`, `http://` frame sources, `v4l2` a webcam;
//! - [`port`]: `serial:PATH[:PROTOCOL][:BAUD]`, `record:FILE`, `print`;
//! - [`person`]: the person at the terminal.
//!
//! The wall clock here is the one place below `main` that reads and sleeps
//! on wall time: on hardware the table's time *is* wall time.

pub mod bench;
pub mod camera;
pub mod http;
pub mod person;
pub mod port;
#[cfg(feature = "v4l2")]
pub mod v4l2;

use std::time::{Duration, Instant};

use image::RgbImage;
use shakmaty::{Role, Square};

use crate::game::seams::{Clock, ControllerPort, FrameSource, Opponent, Table};
use crate::robot::driver::ServoDriver;

/// How long pieces may rock after the arm lets go, on a real board, seconds.
pub const SETTLE_S: f64 = 0.5;

/// Wall time.
pub struct WallClock {
    start: Instant,
}

impl Default for WallClock {
    fn default() -> Self {
        WallClock {
            start: Instant::now(),
        }
    }
}

impl Clock for WallClock {
    fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
    fn wait(&mut self, seconds: f64) {
        if seconds > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(seconds));
        }
    }
    fn settle(&mut self) {
        self.wait(SETTLE_S);
    }
}

/// A real table: a camera, a controller port, a person, the wall clock.
pub struct HardwareTable {
    pub camera: Box<dyn FrameSource>,
    pub port: Box<dyn ServoDriver>,
    pub opponent: Box<dyn Opponent>,
    pub clock: Box<dyn Clock>,
}

impl FrameSource for HardwareTable {
    fn capture(&mut self, out: &mut RgbImage) -> Result<(), String> {
        self.camera.capture(out)
    }
}

impl Clock for HardwareTable {
    fn now_s(&self) -> f64 {
        self.clock.now_s()
    }
    fn wait(&mut self, seconds: f64) {
        self.clock.wait(seconds)
    }
    fn settle(&mut self) {
        self.clock.settle()
    }
}

/// Lends the one port to each caller in turn.
struct Lent<'a>(&'a mut dyn ServoDriver);

impl ServoDriver for Lent<'_> {
    fn send(&mut self, native: &str) -> Result<(), crate::robot::driver::DriverError> {
        self.0.send(native)
    }
    fn wait_motion(&mut self) -> Result<(), crate::robot::driver::DriverError> {
        self.0.wait_motion()
    }
    fn pause(&mut self, seconds: f64) -> Result<(), crate::robot::driver::DriverError> {
        self.0.pause(seconds)
    }
}

impl ControllerPort for HardwareTable {
    fn port(&mut self) -> Box<dyn ServoDriver + '_> {
        Box::new(Lent(self.port.as_mut()))
    }
}

impl Opponent for HardwareTable {
    fn your_turn(&mut self, robot_played: Option<&str>) {
        self.opponent.your_turn(robot_played)
    }
    fn redo_your_move(&mut self, why: &str) {
        self.opponent.redo_your_move(why)
    }
    fn remind(&mut self, waited_s: f64) {
        self.opponent.remind(waited_s)
    }
    fn restore_board(&mut self, board: &str, wrong: &[String]) {
        self.opponent.restore_board(board, wrong)
    }
    fn promotion(&mut self, square: Square, timeout_s: f64) -> Option<Role> {
        self.opponent.promotion(square, timeout_s)
    }
    fn move_seen(&mut self, san: &str) {
        self.opponent.move_seen(san)
    }
}

/// No ground truth, no staged faults: a real table.
impl Table for HardwareTable {}
