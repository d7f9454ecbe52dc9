//! Vision: the paper's three layers, from pixels to the human's move.
//!
//! 1. [`classify`]: HSB pixel classes through a lookup table.
//! 2. [`board`]: the frame's corners, a homography, per-square occupancy.
//! 3. [`position`]: the legal move that explains the change; debounce.
//!
//! Vision sees pixels only: an RGB frame plus its own [`calibration`]. It
//! never imports the simulator and never reads ground truth.
//!
//! ```no_run
//! use marineblue::vision::{calibration::VisionCalibration, Vision};
//! let cal = VisionCalibration::load("vision.toml".as_ref())?;
//! let mut vision = Vision::new(cal);
//! let frame = image::open("frame.png")?.to_rgb8();
//! let reading = vision.analyse(&frame)?;
//! println!("{}", reading.occupancy.field());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod board;
pub mod calibration;
pub mod classify;
pub mod overlay;
pub mod pieces;
pub mod position;

use image::RgbImage;

use board::{BoardError, Homography, ImageCorners, Occupancy, SquareEvidence, Window};
use calibration::VisionCalibration;
use classify::{ClassMap, Classifier, LazyClasses};

/// Why a frame could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VisionError {
    #[error("frame is {got:?} pixels but the calibration is for {expected:?}: recalibrate for this camera")]
    WrongSize { expected: [u32; 2], got: [u32; 2] },
    #[error(transparent)]
    Board(#[from] BoardError),
}

/// One frame, read.
#[derive(Debug, Clone)]
pub struct Reading {
    pub corners: ImageCorners,
    pub homography: Homography,
    pub occupancy: Occupancy,
    pub evidence: [[SquareEvidence; 8]; 8],
    /// Something that is neither board nor piece (a hand, the arm) covers a square.
    pub occluded: bool,
}

/// The vision pipeline with its calibration and reused buffers.
pub struct Vision {
    pub calibration: VisionCalibration,
    classifier: Classifier,
    window: Window,
    map: ClassMap,
    scratch: board::Scratch,
}

impl Vision {
    pub fn new(calibration: VisionCalibration) -> Vision {
        let classifier = calibration.classifier();
        let window = Window::new(calibration.window_radius, 16);
        Vision {
            calibration,
            classifier,
            window,
            map: ClassMap::default(),
            scratch: board::Scratch::default(),
        }
    }

    /// The whole class map of `frame`, the frame last analysed (the paper's
    /// Figure 3; `analyse` itself classifies only the pixels it reads).
    pub fn class_map(&mut self, frame: &RgbImage) -> &ClassMap {
        let (w, h) = frame.dimensions();
        if self.map.width != w || self.map.height != h || self.map.classes.len() != (w * h) as usize
        {
            self.map.width = w;
            self.map.height = h;
            self.classifier
                .classify_into(frame.as_raw(), &mut self.map.classes);
        } else {
            self.classifier
                .complete(frame.as_raw(), &mut self.map.classes);
        }
        &self.map
    }

    /// Reads a frame: classes, board, occupancy. The board is found anew in every frame.
    ///
    /// # Errors
    /// Wrong frame size for the calibration, or no board in the frame.
    /// The frame's size, if it is the calibration's.
    fn check_size(&self, frame: &RgbImage) -> Result<(u32, u32), VisionError> {
        let (w, h) = frame.dimensions();
        if [w, h] != self.calibration.resolution {
            return Err(VisionError::WrongSize {
                expected: self.calibration.resolution,
                got: [w, h],
            });
        }
        Ok((w, h))
    }

    /// Each square's evidence in `frame` with the frame corners of an
    /// earlier reading, for a frame whose own corners cannot be found
    /// (something covers a corner of the board's frame — the robot's own
    /// arm, say). Camera and board stand still, so the squares are where
    /// they were; what covers them shows as *other*.
    ///
    /// # Errors
    /// A frame of another size than the calibration's, or corners that give
    /// no homography.
    pub fn evidence_with_corners(
        &mut self,
        frame: &RgbImage,
        corners: &ImageCorners,
    ) -> Result<[[SquareEvidence; 8]; 8], VisionError> {
        let (w, h) = self.check_size(frame)?;
        let homography = homography(&self.calibration, corners)?;
        let mut classes = lazy_classes(frame, (w, h), &self.classifier, &mut self.map);
        Ok(board::occupancy(
            &mut classes,
            &homography,
            &self.window,
            self.calibration.occupied_threshold,
        )
        .1)
    }

    pub fn analyse(&mut self, frame: &RgbImage) -> Result<Reading, VisionError> {
        let (w, h) = self.check_size(frame)?;
        let mut classes = lazy_classes(frame, (w, h), &self.classifier, &mut self.map);
        let corners = board::find_corners(
            &mut classes,
            self.calibration.frame_ratio,
            &mut self.scratch,
        )?;
        let homography = homography(&self.calibration, &corners)?;
        let (occupancy, evidence) = board::occupancy(
            &mut classes,
            &homography,
            &self.window,
            self.calibration.occupied_threshold,
        );
        let occluded = evidence
            .iter()
            .flatten()
            .any(|e| e.other > self.calibration.occluded_square_share);
        Ok(Reading {
            corners,
            homography,
            occupancy,
            evidence,
            occluded,
        })
    }
}

impl Vision {
    /// Where each piece of `board` (the position the frame shows, from the
    /// chessboard layer) stands within its square ([`pieces`]). Empty when
    /// the calibration has no parallax model.
    ///
    /// # Errors
    /// Wrong frame size, or no board in the frame.
    pub fn locate_pieces(
        &mut self,
        frame: &RgbImage,
        board: &shakmaty::Board,
    ) -> Result<Vec<pieces::Spot>, VisionError> {
        let (w, h) = self.check_size(frame)?;
        let Some(parallax) = self.calibration.parallax else {
            return Ok(Vec::new());
        };
        let mut classes = lazy_classes(frame, (w, h), &self.classifier, &mut self.map);
        let corners = board::find_corners(
            &mut classes,
            self.calibration.frame_ratio,
            &mut self.scratch,
        )?;
        let homography = homography(&self.calibration, &corners)?;
        Ok(parallax.locate(&mut &mut classes, &homography, board))
    }
}

/// Board (squares) → pixels for frame corners, in the calibration's
/// orientation.
fn homography(
    calibration: &VisionCalibration,
    corners: &ImageCorners,
) -> Result<Homography, VisionError> {
    board::board_homography(corners, calibration.orientation(), calibration.frame_ratio)
        .ok_or(BoardError::Implausible { sides: [0.0; 4] }.into())
}

/// The frame's classes, computed on demand into `map`'s reused buffer.
fn lazy_classes<'a>(
    frame: &'a RgbImage,
    (w, h): (u32, u32),
    classifier: &'a Classifier,
    map: &'a mut ClassMap,
) -> LazyClasses<'a> {
    map.width = w;
    map.height = h;
    LazyClasses::new(
        frame.as_raw(),
        w as usize,
        h as usize,
        classifier,
        &mut map.classes,
    )
}
