//! The twin rig: wiring that puts the simulated world, the camera and the
//! real pipelines together (calibration sessions in the twin, frames of a
//! position). Lives above `sim`, `render` and `vision`; none of them import it.

use image::RgbImage;
use shakmaty::Board;

use crate::render::{Camera, RenderError};
use crate::scene::Scene;
use crate::sim::World;
use crate::vision::calibration::{self, CalibrationError, CalibrationSettings, VisionCalibration};

/// Why a twin session failed.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
}

/// Sets a board up in the twin, lets it settle, and takes one frame.
///
/// # Errors
/// No graphics adapter.
pub fn frame_of(scene: &Scene, board: &Board, seed: u64) -> Result<RgbImage, RigError> {
    let mut world = World::new(scene, board, seed);
    world.settle(2.0);
    let mut camera = Camera::new(scene, seed)?;
    Ok(camera.capture(&world)?)
}

/// The vision calibration settings a person takes from the board with a ruler.
pub fn vision_settings(scene: &Scene) -> CalibrationSettings {
    CalibrationSettings {
        frame_ratio: scene.board.frame_width_mm / scene.board.square_mm,
        ..CalibrationSettings::default()
    }
}

/// Calibrates vision in the twin: a frame of the start position, then the
/// same procedure a user runs on a real camera frame (pixels only).
///
/// # Errors
/// No adapter, or calibration failed on the frame.
pub fn calibrate_vision(scene: &Scene, seed: u64) -> Result<VisionCalibration, RigError> {
    let frame = frame_of(scene, &Board::default(), seed)?;
    Ok(calibration::calibrate(
        &frame,
        &Board::default(),
        vision_settings(scene),
    )?)
}
