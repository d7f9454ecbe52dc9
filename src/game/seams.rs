//! What the game loop plays on, split by capability (as openrr's arci
//! splits a robot): a [`FrameSource`] (the overhead camera), a
//! [`ControllerPort`] (Robix native text to the controller), an
//! [`Opponent`] (the person across the board: "your turn", "redo your
//! move", "which piece?") and a [`Clock`]. A [`Table`] is one of each; the
//! twin (`sim::table::TwinTable`) and a hardware table (`hw::HardwareTable`)
//! both are one. The loop knows only these.
//!
//! What only a simulated table has — ground truth, fault staging, the
//! calibration instruments — is [`TwinExtras`]: used for reports and by
//! tests and the GUI, never by the loop to decide anything.

use image::RgbImage;
use shakmaty::{Move, Role, Square};

use crate::robot::calibration::CalibrationBench;
use crate::robot::driver::ServoDriver;

/// The overhead camera.
pub trait FrameSource {
    /// Takes the next frame into `out` (of the calibration's resolution).
    fn capture(&mut self, out: &mut RgbImage) -> Result<(), String>;
    /// Takes the next frame for watching (the person's move, the safety
    /// look), which nothing is verified by: a simulated camera may make it
    /// more cheaply (redrawing only what moved). A real camera takes an
    /// ordinary frame.
    fn watch(&mut self, out: &mut RgbImage) -> Result<(), String> {
        self.capture(out)
    }
}

/// The table's time: sim time in the twin, wall time on hardware.
pub trait Clock {
    /// Seconds since the table started.
    fn now_s(&self) -> f64;
    /// Lets time pass (the world goes on meanwhile: the person moves).
    fn wait(&mut self, seconds: f64);
    /// Waits until nothing on the board moves any more (pieces rocking
    /// after a placement); on hardware a short fixed wait.
    fn settle(&mut self);
}

/// The controller port.
pub trait ControllerPort {
    fn port(&mut self) -> Box<dyn ServoDriver + '_>;
}

/// The person across the board. The loop tells them things and asks one
/// question; it learns their moves only from the camera.
pub trait Opponent {
    /// It is their move; `robot_played` is the robot's reply (SAN), if any.
    fn your_turn(&mut self, robot_played: Option<&str>);
    /// The board shows something no rule allows: put it back and move again.
    fn redo_your_move(&mut self, why: &str);
    /// Nothing has changed for a while.
    fn remind(&mut self, waited_s: f64);
    /// After a fault of the robot's the board does not show the game, and
    /// the robot could not put it right: set the pieces up as `board` (a
    /// FEN board field); `wrong` says, square by square, what the camera
    /// sees and what belongs there.
    fn restore_board(&mut self, board: &str, wrong: &[String]);
    /// Which piece the pawn arriving on `square` becomes; `None`: no answer
    /// within `timeout_s` (the loop takes a queen).
    fn promotion(&mut self, square: Square, timeout_s: f64) -> Option<Role>;
    /// The loop has read their move.
    fn move_seen(&mut self, san: &str);
}

/// Measurements only a simulated table can make.
#[derive(Debug, Clone, Default)]
pub struct Truth {
    /// The board rebuilt from the pieces' true poses (FEN board field).
    pub board: String,
    pub knocked_over: Vec<String>,
}

/// Twin-only extras: for reports, tests and the GUI; the loop never decides
/// anything with them.
pub trait TwinExtras {
    /// Ground truth.
    fn truth(&self) -> Truth;
    /// Distance of the piece on `square` from its centre, mm.
    fn placement_error_mm(&self, square: Square) -> Option<f64>;
    /// The move the simulated person meant to make this turn (to count
    /// vision's mistakes; the loop does not see it).
    fn opponent_intended(&self) -> Option<Move>;
    /// The robot-calibration instruments (ruler, protractor, operator's eye).
    fn calibration_bench(&mut self) -> Option<Box<dyn CalibrationBench + '_>>;
    /// Whether anything but the arm and the pieces is over the board's
    /// squares now (the person's hand, a hand reaching in): what a safety
    /// pause is measured against.
    fn something_over_board(&self) -> bool;
    /// The robot's promotion put a piece on `square` that stands for
    /// `role` (what the person would be told when it is a stand-in): the
    /// twin's truth counts it as that role from now on.
    fn promoted_on(&mut self, square: Square, role: Role);
    /// At their next turn the simulated person first makes a move no rule
    /// allows (a rehearsal of "redo your move"); `false` where it cannot.
    fn stage_illegal_move(&mut self) -> bool;
}

/// What the loop plays on: one of each capability.
pub trait Table: FrameSource + Clock + ControllerPort + Opponent {
    /// The twin's extras, where there are any.
    fn extras(&self) -> Option<&dyn TwinExtras> {
        None
    }
    fn extras_mut(&mut self) -> Option<&mut dyn TwinExtras> {
        None
    }
}
