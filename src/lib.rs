//! # marineblue
//!
//! A physics-simulated digital twin of the MarineBlue camera-guided chess
//! robot (Urting & Berbers, KU Leuven, 2003).
//!
//! ```
//! use marineblue::{scene::Scene, sim::World};
//! let scene = Scene::default_scene();
//! let mut world = World::new(&scene, &shakmaty::Board::default(), 1);
//! world.run_for(0.5);
//! assert_eq!(world.true_board(), shakmaty::Board::default());
//! ```
//!
//! See `ARCHITECTURE.md` for the module map and the data flow.

pub mod bench;
pub mod campaign;
pub mod engine;
pub mod files;
pub mod game;
pub mod gui;
pub mod hw;
pub mod pgn;
pub mod render;
pub mod rig;
pub mod robot;
pub mod scene;
pub mod sim;
pub mod vision;
