//! Robot control: what turns a chess move into Robix script. It knows only its
//! calibration (segment lengths, angle↔servo maps, trained board corners);
//! it never reads the simulator. The only thing that crosses into a driver
//! is native-command text.

pub mod calibration;
pub mod clearance;
pub mod command;
pub mod driver;
pub mod hosted;
pub mod kinematics;
pub mod link;
pub mod maestro;
pub mod motion;
pub mod nominal;
pub mod planner;
pub mod robix;
pub mod serial;
pub mod ssc32;
pub mod telemetry;
pub mod wiring;
