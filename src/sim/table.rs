//! The twin behind the loop's seams: the rendered camera, the simulated
//! controller port, the simulated person and sim time — plus what only a
//! twin has (ground truth, fault staging, calibration instruments), which
//! the loop never uses to decide anything.
//!
//! Faults are staged by the twin on its own schedule, as the world would
//! cause them: a hand that reaches in while the robot plays ply N, a knock
//! on the piece the robot has just placed, the person's own mistakes (see
//! [`super::person::PersonPlan`]).

use image::RgbImage;
use shakmaty::{Move, Position, Role, Square};

use super::driver::SimDriver;
use super::hand::HandJob;
use super::instruments::SimBench;
use super::person::SimPerson;
use super::World;
use crate::game::seams::{Clock, ControllerPort, FrameSource, Opponent, Table, Truth, TwinExtras};
use crate::render::Camera;
use crate::robot::calibration::CalibrationBench;
use crate::robot::driver::ServoDriver;

/// Faults the twin stages itself.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TwinFaults {
    /// While the robot plays this ply, a hand reaches over the board for these seconds.
    pub intrude: Option<(usize, f64)>,
    /// Once the robot has placed its piece at this ply, it is knocked by (dx, dy) mm.
    pub bump: Option<(usize, [f64; 2])>,
}

/// The digital twin as a table.
pub struct TwinTable {
    pub world: World,
    pub camera: Camera,
    /// The person across the board (none on a calibration bench).
    pub person: Option<SimPerson>,
    pub faults: TwinFaults,
    /// The robot ply during which the port was last used.
    driven_ply: Option<usize>,
    intruded: bool,
    bumped: bool,
    /// What the twin noticed (the person's trouble), for tests and the GUI.
    pub notes: Vec<String>,
}

impl TwinTable {
    pub fn new(world: World, camera: Camera, person: Option<SimPerson>) -> TwinTable {
        TwinTable {
            world,
            camera,
            person,
            faults: TwinFaults::default(),
            driven_ply: None,
            intruded: false,
            bumped: false,
            notes: Vec::new(),
        }
    }

    /// The ply the robot is playing now, by the person's count.
    fn robot_ply(&self) -> usize {
        self.person.as_ref().map_or(0, |p| p.plies()) + 1
    }

    /// The square the robot's last move put a piece on: where the board
    /// shows a robot piece the person's memory does not have.
    fn robot_placed_square(&self) -> Option<Square> {
        let person = self.person.as_ref()?;
        let robot = !person.color;
        let seen = self.world.true_board();
        let before = person.position().board();
        seen.by_color(robot)
            .into_iter()
            .find(|sq| before.piece_at(*sq) != seen.piece_at(*sq))
    }
}

impl FrameSource for TwinTable {
    fn capture(&mut self, out: &mut RgbImage) -> Result<(), String> {
        self.camera
            .capture_into(&self.world, out)
            .map_err(|e| e.to_string())
    }
    fn watch(&mut self, out: &mut RgbImage) -> Result<(), String> {
        self.camera
            .watch_into(&self.world, out)
            .map_err(|e| e.to_string())
    }
}

impl Clock for TwinTable {
    fn now_s(&self) -> f64 {
        self.world.clock.now_s()
    }
    fn wait(&mut self, seconds: f64) {
        self.world.run_for(seconds);
    }
    fn settle(&mut self) {
        self.world.settle(1.0);
        let ply = self.robot_ply();
        if let Some((p, d)) = self.faults.bump {
            if p == ply && self.driven_ply == Some(p) && !self.bumped {
                if let Some(i) = self
                    .robot_placed_square()
                    .and_then(|sq| self.world.piece_on(sq))
                {
                    self.bumped = true;
                    self.world.nudge_piece(i, d);
                    self.world.settle(1.0);
                }
            }
        }
    }
}

impl ControllerPort for TwinTable {
    fn port(&mut self) -> Box<dyn ServoDriver + '_> {
        let ply = self.robot_ply();
        self.driven_ply = Some(ply);
        if let Some((p, seconds)) = self.faults.intrude {
            if p == ply && !self.intruded {
                self.intruded = true;
                let c = super::frames::square_center_mm(&self.world.scene, 2, 1);
                self.world.hand.push(HandJob::Hover {
                    at_mm: [c[0], c[1], 70.0],
                    seconds,
                });
            }
        }
        Box::new(SimDriver::new(&mut self.world))
    }
}

impl Opponent for TwinTable {
    fn your_turn(&mut self, _robot_played: Option<&str>) {
        if let Some(p) = self.person.as_mut() {
            if let Err(e) = p.your_turn(&mut self.world) {
                self.notes.push(format!("the person does not move: {e}"));
            }
        }
    }
    fn redo_your_move(&mut self, _why: &str) {
        if let Some(p) = self.person.as_mut() {
            p.redo(&mut self.world);
        }
    }
    fn restore_board(&mut self, board: &str, _wrong: &[String]) {
        let Some(p) = self.person.as_mut() else {
            return;
        };
        match board.parse::<shakmaty::Board>() {
            Ok(b) => p.restore(&mut self.world, &b),
            Err(e) => p.log.push(format!("cannot read the board {board}: {e}")),
        }
    }
    fn remind(&mut self, waited_s: f64) {
        if let Some(p) = self.person.as_mut() {
            p.log
                .push(format!("heard a reminder after {waited_s:.0} s"));
        }
    }
    fn promotion(&mut self, _square: Square, _timeout_s: f64) -> Option<Role> {
        self.person.as_ref().and_then(|p| p.promotion())
    }
    fn move_seen(&mut self, _san: &str) {}
}

impl TwinExtras for TwinTable {
    fn truth(&self) -> Truth {
        let w = &self.world;
        Truth {
            board: w.true_board().to_string(),
            knocked_over: (0..w.pieces.len())
                .filter(|i| w.location(*i) == super::Location::KnockedOver)
                .map(|i| {
                    let (c, tilt) = w.piece_pose_mm(i);
                    format!(
                        "{:?} {:?} at ({:.0}, {:.0}) mm, tilted {tilt:.0}°",
                        w.pieces[i].piece.color, w.pieces[i].piece.role, c[0], c[1]
                    )
                })
                .collect(),
        }
    }
    fn placement_error_mm(&self, square: Square) -> Option<f64> {
        self.world
            .piece_on(square)
            .map(|i| self.world.offset_from_square_mm(i, square))
    }
    fn opponent_intended(&self) -> Option<Move> {
        self.person.as_ref().and_then(|p| p.intended())
    }
    fn calibration_bench(&mut self) -> Option<Box<dyn CalibrationBench + '_>> {
        Some(Box::new(SimBench {
            world: &mut self.world,
            commands: 0,
        }))
    }
    fn promoted_on(&mut self, square: Square, role: Role) {
        if let Some(i) = self.world.piece_on(square) {
            self.world.promoted(i, role);
        }
    }
    fn something_over_board(&self) -> bool {
        // The hand is the one thing in the twin that is neither arm nor
        // piece: over the board when any corner or the centre of its
        // footprint is over a square.
        let w = &self.world;
        let c = w.hand.position_mm();
        let [sx, sy, _] = w.hand.size_mm;
        [
            (0.0, 0.0),
            (-0.5, -0.5),
            (0.5, -0.5),
            (0.5, 0.5),
            (-0.5, 0.5),
        ]
        .iter()
        .any(|(fx, fy)| w.square_at_mm([c[0] + fx * sx, c[1] + fy * sy]).is_some())
    }
    fn stage_illegal_move(&mut self) -> bool {
        match self.person.as_mut() {
            Some(p) => {
                let mine = p.position().turn() == p.color;
                p.plan.illegal_at = Some(p.plies() + if mine { 1 } else { 2 });
                true
            }
            None => false,
        }
    }
}

impl Table for TwinTable {
    fn extras(&self) -> Option<&dyn TwinExtras> {
        Some(self)
    }
    fn extras_mut(&mut self) -> Option<&mut dyn TwinExtras> {
        Some(self)
    }
}
