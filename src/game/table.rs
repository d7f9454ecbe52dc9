//! The seam between the game loop and the physical setup: a camera, a
//! controller port, an opponent and a clock. The twin implements it
//! ([`TwinTable`]); a hardware table (a real camera, the `SerialDriver`, a
//! person at the board) implements the same trait, and the loop cannot tell
//! which one it plays on.

use image::RgbImage;
use shakmaty::{Chess, Move, Position, Square};

use crate::render::Camera;
use crate::robot::calibration::CalibrationBench;
use crate::robot::driver::ServoDriver;
use crate::sim::driver::SimDriver;
use crate::sim::hand::HandJob;
use crate::sim::instruments::SimBench;
use crate::sim::{frames, World};

/// Faults a test can stage on a table that supports it (the twin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Injection {
    /// Knock the piece on a square sideways by (dx, dy) mm.
    Bump {
        square: Square,
        d: [f64; 2],
    },
    /// The person makes a change no rule allows (undone by [`Injection::UndoIllegal`]).
    Illegal,
    UndoIllegal,
    /// A hand comes over the board and stays for some seconds.
    Hover {
        at_mm: [f64; 3],
        seconds: f64,
    },
}

/// Measurements only a simulated table can make (ground truth, for reports).
#[derive(Debug, Clone, Default)]
pub struct Truth {
    pub board: String,
    pub knocked_over: Vec<String>,
}

/// What the loop plays on.
pub trait Table {
    /// Takes the next camera frame.
    fn capture(&mut self, out: &mut RgbImage) -> Result<(), String>;
    /// Lets time pass (sim time in the twin, real time on hardware).
    fn wait(&mut self, seconds: f64);
    /// Waits until nothing on the board moves.
    fn settle(&mut self);
    /// The table's clock, seconds.
    fn now_s(&self) -> f64;
    /// The controller port.
    fn driver(&mut self) -> Box<dyn ServoDriver + '_>;
    /// Controller telemetry: the set-point last sent to a servo (0-based), units.
    fn commanded_units(&self, servo: usize) -> f64;
    /// The opponent plays `mv` on the board; returns when they say "done".
    fn opponent_plays(&mut self, mv: &Move) -> Result<(), String>;
    /// Stages a fault; `false` where the table cannot.
    fn inject(&mut self, position: &Chess, injection: Injection) -> bool;
    /// Distance of the piece on `square` from its centre, mm, where measurable.
    fn placement_error_mm(&self, square: Square) -> Option<f64>;
    /// Ground truth, where there is any.
    fn truth(&self) -> Option<Truth>;
    /// The robot-calibration instruments (ruler, protractor, the operator's
    /// eye) at this table, where a program can read them; `None` where a
    /// person reads them and types the figures in.
    fn calibration_bench(&mut self) -> Option<Box<dyn CalibrationBench + '_>> {
        None
    }
}

/// The digital twin as a table.
pub struct TwinTable {
    pub world: World,
    pub camera: Camera,
    illegal: Option<(usize, [f64; 2])>,
}

impl TwinTable {
    pub fn new(world: World, camera: Camera) -> TwinTable {
        TwinTable {
            world,
            camera,
            illegal: None,
        }
    }
}

impl Table for TwinTable {
    fn capture(&mut self, out: &mut RgbImage) -> Result<(), String> {
        self.camera
            .capture_into(&self.world, out)
            .map_err(|e| e.to_string())
    }
    fn wait(&mut self, seconds: f64) {
        self.world.run_for(seconds);
    }
    fn settle(&mut self) {
        self.world.settle(1.0);
    }
    fn now_s(&self) -> f64 {
        self.world.clock.now_s()
    }
    fn driver(&mut self) -> Box<dyn ServoDriver + '_> {
        Box::new(SimDriver::new(&mut self.world))
    }
    fn commanded_units(&self, servo: usize) -> f64 {
        self.world.arm.commanded_units(servo)
    }
    fn opponent_plays(&mut self, mv: &Move) -> Result<(), String> {
        if !self.world.hand_play(mv) {
            return Err(format!(
                "the hand cannot play {}",
                mv.to_uci(shakmaty::CastlingMode::Standard)
            ));
        }
        // The simulated person says "done" when the last piece is let go.
        self.world.run_hand(120.0);
        Ok(())
    }
    fn inject(&mut self, pos: &Chess, injection: Injection) -> bool {
        match injection {
            Injection::Bump { square, d } => match self.world.piece_on(square) {
                Some(i) => {
                    self.world.nudge_piece(i, d);
                    true
                }
                None => false,
            },
            Injection::Illegal => match illegal_attempt(pos, &mut self.world) {
                Some(p) => {
                    self.illegal = Some(p);
                    self.world.run_hand(60.0);
                    true
                }
                None => false,
            },
            Injection::UndoIllegal => match self.illegal.take() {
                Some((piece, home)) => {
                    self.world.hand.push(HandJob::Transfer {
                        piece,
                        to_mm: home,
                        scatter: true,
                    });
                    self.world.run_hand(60.0);
                    true
                }
                None => false,
            },
            Injection::Hover { at_mm, seconds } => {
                self.world.hand.push(HandJob::Hover { at_mm, seconds });
                true
            }
        }
    }
    fn placement_error_mm(&self, square: Square) -> Option<f64> {
        self.world
            .piece_on(square)
            .map(|i| self.world.offset_from_square_mm(i, square))
    }
    fn calibration_bench(&mut self) -> Option<Box<dyn CalibrationBench + '_>> {
        Some(Box::new(SimBench {
            world: &mut self.world,
            commands: 0,
        }))
    }
    fn truth(&self) -> Option<Truth> {
        let w = &self.world;
        Some(Truth {
            board: w.true_board().to_string(),
            knocked_over: (0..w.pieces.len())
                .filter(|i| w.location(*i) == crate::sim::Location::KnockedOver)
                .map(|i| {
                    let (c, tilt) = w.piece_pose_mm(i);
                    format!(
                        "{:?} {:?} at ({:.0}, {:.0}) mm, tilted {tilt:.0}°",
                        w.pieces[i].piece.color, w.pieces[i].piece.role, c[0], c[1]
                    )
                })
                .collect(),
        })
    }
}

/// Starts an illegal human move on the twin: one of the side to move's pieces
/// to an empty square no legal move reaches. Returns the piece and its home (mm).
fn illegal_attempt(pos: &Chess, world: &mut World) -> Option<(usize, [f64; 2])> {
    let legal = pos.legal_moves();
    let board = pos.board();
    for from in board.by_color(pos.turn()) {
        for to in Square::ALL {
            if board.piece_at(to).is_some()
                || legal.iter().any(|m| m.from() == Some(from) && m.to() == to)
            {
                continue;
            }
            let piece = world.piece_on(from)?;
            let home = frames::square_center_mm(
                &world.scene,
                u8::from(from.file()),
                u8::from(from.rank()),
            );
            let dest =
                frames::square_center_mm(&world.scene, u8::from(to.file()), u8::from(to.rank()));
            world.hand.push(HandJob::Transfer {
                piece,
                to_mm: dest,
                scatter: true,
            });
            return Some((piece, home));
        }
    }
    None
}
