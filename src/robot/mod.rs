//! Robot control: what turns a chess move into Robix script. It knows only its
//! calibration (segment lengths, angle↔servo maps, trained board corners);
//! it never reads the simulator.

pub mod kinematics;
