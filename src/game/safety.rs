//! Safety: the arm does not go on while something that is neither board,
//! piece nor the arm itself is over the board.
//!
//! A wrapper driver (cross-cutting, not a flag in each backend) around the
//! table's controller port: before it
//! hands the next native command on, it looks with the camera (at most once a
//! second of sim time) and waits, pausing, while a square the arm is not over
//! shows *other* pixels. Which squares the arm is over comes from robot
//! control's own knowledge: the calibrated forward kinematics of the servo
//! set-points the host commanded (host-side telemetry: every pose along the
//! last motion, from where it started to its target), mapped into board
//! squares by the trained board map. No controller read-back is needed.
//! Motion already issued finishes (the controller cannot be stopped mid-move);
//! the command layer's moves are short, so a pause takes effect within a step.

use crate::robot::calibration::RobotCalibration;
use crate::robot::driver::{DriverError, ServoDriver};
use crate::robot::telemetry::Tracked;
use crate::vision::board::SquareEvidence;

use super::Loop;

/// How often the camera looks during robot motion, seconds of sim time.
pub const LOOK_INTERVAL_S: f64 = 1.0;
/// Squares within this distance of the arm's segments count as the arm's, mm.
pub const ARM_MARGIN_MM: f64 = 30.0;
/// Share of *other* pixels on a square that means an intruder.
pub const INTRUDER_SHARE: f64 = 0.25;
/// Longest wait for the board to clear, seconds of sim time.
pub const CLEAR_TIMEOUT_S: f64 = 60.0;
/// A single square this covered by something unknown is an intruder even
/// with no covered neighbour.
pub const SINGLE_SQUARE_SHARE: f64 = 0.5;
/// When at least this share of one square colour's squares (the arm's
/// aside) reads as unknown while at most [`LIGHT_SIGNATURE_OTHER`] of the
/// other colour's does, that colour is off its trained colour in this
/// frame's light, and its unknown pixels are not taken for an intruder.
pub const LIGHT_SIGNATURE_SHARE: f64 = 0.4;
pub const LIGHT_SIGNATURE_OTHER: f64 = 0.15;

/// Whether the evidence shows something over the board beyond the arm's
/// squares: a square with more than [`INTRUDER_SHARE`] of unknown colour
/// beside another such square (sharing an edge: a hand or an arm covers a
/// patch of squares), or one
/// square more than [`SINGLE_SQUARE_SHARE`] covered. Scattered squares a
/// little off their colours — what a change of light or exposure does to
/// the whole board at once — are not an intruder.
pub fn intruder(evidence: &[[SquareEvidence; 8]; 8], arm: &[[bool; 8]; 8]) -> bool {
    // The light's signature: the squares of one colour read as unknown all
    // over the board at once (the frame's light level has moved them off
    // their trained colour) while the other colour's squares do not.
    // Anything that reaches in covers squares of both colours alike.
    let light_square = |r: usize, f: usize| (r + f) % 2 == 1;
    let share_covered = |light: bool| {
        let (mut n, mut covered) = (0usize, 0usize);
        for (r, row) in evidence.iter().enumerate() {
            for (f, e) in row.iter().enumerate() {
                if light_square(r, f) == light && !arm[r][f] {
                    n += 1;
                    covered += (e.other > INTRUDER_SHARE) as usize;
                }
            }
        }
        covered as f64 / n.max(1) as f64
    };
    let (light, dark) = (share_covered(true), share_covered(false));
    let off_colour =
        |c: f64, other: f64| c >= LIGHT_SIGNATURE_SHARE && other <= LIGHT_SIGNATURE_OTHER;
    let ignored = |r: usize, f: usize| {
        if light_square(r, f) {
            off_colour(light, dark)
        } else {
            off_colour(dark, light)
        }
    };
    let over = |r: i32, f: i32, share: f64| {
        (0..8).contains(&r)
            && (0..8).contains(&f)
            && !arm[r as usize][f as usize]
            && !ignored(r as usize, f as usize)
            && evidence[r as usize][f as usize].other > share
    };
    (0..8).any(|r| {
        (0..8).any(|f| {
            over(r, f, SINGLE_SQUARE_SHARE)
                || (over(r, f, INTRUDER_SHARE)
                    && [(0, 1), (1, 0), (0, -1), (-1, 0)]
                        .iter()
                        .any(|(dr, df)| over(r + dr, f + df, INTRUDER_SHARE)))
        })
    })
}

/// The guarded driver: the twin's driver, with eyes.
pub(crate) struct GuardedDriver<'a> {
    pub lp: &'a mut Loop,
    pub calibration: &'a RobotCalibration,
    /// The board drawing's square size, mm (the squares of the mask).
    square_mm: f64,
    last_look_s: f64,
    /// Seconds of sim time spent paused.
    pub paused_s: f64,
    /// Pauses made; of them, those the twin measured nothing over the
    /// board for (false alarms; none counted off the twin).
    pub pauses: usize,
    pub false_pauses: usize,
}

impl<'a> GuardedDriver<'a> {
    pub fn new(
        lp: &'a mut Loop,
        calibration: &'a RobotCalibration,
        square_mm: f64,
    ) -> GuardedDriver<'a> {
        GuardedDriver {
            lp,
            calibration,
            square_mm,
            last_look_s: f64::MIN,
            paused_s: 0.0,
            pauses: 0,
            false_pauses: 0,
        }
    }

    /// Squares (file, rank) the arm may be over: along the last motion the
    /// host commanded.
    fn arm_squares(&self) -> [[bool; 8]; 8] {
        let mut mask = [[false; 8]; 8];
        for units in self.lp.set_points.sweep(4) {
            let m = self.arm_squares_at(&units);
            for r in 0..8 {
                for f in 0..8 {
                    mask[r][f] |= m[r][f];
                }
            }
        }
        mask
    }

    /// Squares (file, rank) the arm is over at these set-points.
    fn arm_squares_at(&self, units: &[f64; 5]) -> [[bool; 8]; 8] {
        let cal = self.calibration;
        let arm = cal.arm_model();
        let j: Vec<f64> = (0..4).map(|i| cal.maps[i].angle_deg(units[i])).collect();
        let [l1, l2, l3] = [arm.l1_mm, arm.l2_mm, arm.effective_length_mm(j[3])];
        let (h1, h2, h3) = (
            j[0].to_radians(),
            (j[0] + j[1]).to_radians(),
            (j[0] + j[1] + j[2]).to_radians(),
        );
        let p1 = [l1 * h1.cos(), l1 * h1.sin()];
        let p2 = [p1[0] + l2 * h2.cos(), p1[1] + l2 * h2.sin()];
        let p3 = [p2[0] + l3 * h3.cos(), p2[1] + l3 * h3.sin()];
        let board = |p: [f64; 2]| cal.board_point(p).unwrap_or(p);
        let mut samples = Vec::with_capacity(64);
        for (s, e) in [([0.0, 0.0], p1), (p1, p2), (p2, p3)] {
            for k in 0..=16 {
                let t = k as f64 / 16.0;
                samples.push(board([s[0] + (e[0] - s[0]) * t, s[1] + (e[1] - s[1]) * t]));
            }
        }
        let mut mask = [[false; 8]; 8];
        for (r, row) in mask.iter_mut().enumerate() {
            for (f, cell) in row.iter_mut().enumerate() {
                let c = [
                    (f as f64 + 0.5) * self.square_mm,
                    (r as f64 + 0.5) * self.square_mm,
                ];
                *cell = samples
                    .iter()
                    .any(|p| (p[0] - c[0]).hypot(p[1] - c[1]) < ARM_MARGIN_MM);
            }
        }
        mask
    }

    /// Whether the board is clear of intruders now (takes a frame). Fails
    /// closed: with no frame the arm does not move.
    fn clear(&mut self) -> Result<bool, DriverError> {
        let analysed = self.lp.watch().map_err(|e| DriverError::Port {
            port: "camera".into(),
            message: format!("no frame to check the board is clear ({e}): the arm stops"),
        })?;
        let arm = self.arm_squares();
        let evidence = match analysed {
            Ok(reading) => reading.evidence,
            // The frame's corners not found: read the squares where the last
            // reading found them (the arm over a corner of the frame does
            // this); with no reading yet, something large covers the frame.
            Err(_) => match self.lp.last_corners {
                Some(corners) => match self
                    .lp
                    .vision
                    .evidence_with_corners(&self.lp.frame, &corners)
                {
                    Ok(e) => e,
                    Err(_) => return Ok(false),
                },
                None => return Ok(false),
            },
        };
        Ok(!intruder(&evidence, &arm))
    }

    fn wait_until_clear(&mut self) -> Result<(), DriverError> {
        let now = self.lp.table.now_s();
        if now - self.last_look_s < LOOK_INTERVAL_S {
            return Ok(());
        }
        self.last_look_s = now;
        let t0 = now;
        let mut first = true;
        while !self.clear()? {
            if first {
                first = false;
                self.pauses += 1;
                // Twin only, for the report: was anything really there?
                let truth = self.lp.table.extras().map(|x| x.something_over_board());
                self.false_pauses += (truth == Some(false)) as usize;
            }
            if self.lp.table.now_s() - t0 > CLEAR_TIMEOUT_S {
                return Err(DriverError::Blocked {
                    seconds: CLEAR_TIMEOUT_S,
                });
            }
            self.lp.table.port().pause(0.25)?;
            self.paused_s += 0.25;
        }
        Ok(())
    }
}

impl ServoDriver for GuardedDriver<'_> {
    fn send(&mut self, native: &str) -> Result<(), DriverError> {
        self.wait_until_clear()?;
        let lp = &mut *self.lp;
        let mut port = lp.table.port();
        Tracked {
            inner: port.as_mut(),
            set_points: &mut lp.set_points,
        }
        .send(native)
    }
    fn wait_motion(&mut self) -> Result<(), DriverError> {
        let lp = &mut *self.lp;
        let mut port = lp.table.port();
        Tracked {
            inner: port.as_mut(),
            set_points: &mut lp.set_points,
        }
        .wait_motion()
    }
    fn pause(&mut self, seconds: f64) -> Result<(), DriverError> {
        self.lp.table.port().pause(seconds)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn board(covered: &[(usize, usize, f64)]) -> [[SquareEvidence; 8]; 8] {
        let mut e = [[SquareEvidence::default(); 8]; 8];
        for (f, r, share) in covered {
            e[*r][*f].other = *share;
        }
        e
    }

    #[test]
    fn a_patch_of_covered_squares_is_an_intruder_scattered_ones_are_light() {
        let no_arm = [[false; 8]; 8];
        // What a hand reaching in at 70 mm looks like (measured in the twin).
        let hand = board(&[
            (1, 0, 0.87),
            (2, 0, 0.98),
            (1, 1, 0.87),
            (2, 1, 1.0),
            (1, 2, 0.48),
        ]);
        assert!(intruder(&hand, &no_arm));
        // What a dim frame's exposure did to seven empty squares (measured):
        // none beside another, none much covered.
        let dim = board(&[
            (1, 0, 0.31),
            (4, 1, 0.25),
            (7, 2, 0.30),
            (0, 3, 0.28),
            (6, 5, 0.31),
            (3, 6, 0.32),
            (2, 7, 0.26),
        ]);
        assert!(!intruder(&dim, &no_arm));
        // A frame whose light moved the empty light squares off their
        // colour (measured in `dim.toml`, seed 7): unknown on 16 light
        // squares, none on the dark ones — the light, not an intruder.
        let mut lit = [[SquareEvidence::default(); 8]; 8];
        for (r, row) in lit.iter_mut().enumerate().take(6).skip(2) {
            for (f, e) in row.iter_mut().enumerate() {
                if (r + f) % 2 == 1 {
                    e.other = 0.85;
                }
            }
        }
        assert!(!intruder(&lit, &no_arm));
        // The same frame with the hand over b1–c2 (both colours): an intruder.
        let mut lit_hand = lit;
        for (f, r, share) in [(1, 0, 0.87), (2, 0, 0.98), (1, 1, 0.87), (2, 1, 1.0)] {
            lit_hand[r][f].other = share;
        }
        assert!(intruder(&lit_hand, &no_arm));
        // One square mostly covered, or two side by side a little.
        assert!(intruder(&board(&[(4, 4, 0.7)]), &no_arm));
        assert!(intruder(&board(&[(4, 4, 0.3), (4, 5, 0.3)]), &no_arm));
        // The arm's own squares never count.
        let mut arm = [[false; 8]; 8];
        arm[4][4] = true;
        assert!(!intruder(&board(&[(4, 4, 0.9)]), &arm));
    }
}
