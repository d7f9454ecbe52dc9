//! The physical twin: a rapier3d world with the board, the pieces, the Robix
//! arm driven through its servo model, and the simulated human's hand.
//!
//! `sim` implements the hardware seams (the camera's frame source, the servo
//! driver) and owns ground truth. Robot control and vision never import it.

pub mod arm;
pub mod clock;
pub mod controller;
pub mod driver;
pub mod emulate;
pub mod frames;
pub mod hand;
pub mod instruments;
pub mod person;
pub mod reach;
pub mod scripted;
pub mod serve;
pub mod servo;
pub mod table;
pub mod world;

pub use world::{Location, World};
