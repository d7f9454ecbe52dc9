//! Robot calibration, the paper's three parts:
//!
//! 1. **Segment lengths**, as a person measures them with a ruler.
//! 2. **Angle ↔ servo maps**: per servo, joint angles read by a protractor at
//!    several positions, each approached once from below and once from
//!    above, fitted by least squares with a cubic per direction — so the two
//!    maps carry the dead band and the gear backlash of each side, and the
//!    command layer picks the map of the direction it is moving in.
//! 3. **The board by training**: the arm is jogged over the four corner
//!    squares; every square is then mapped by the affine transform that best
//!    fits those four. Then over two marks on the table (the first slot of
//!    each graveyard): the graveyards and the reserve queens stand on the
//!    table, not on the board, so they are mapped by the rigid transform
//!    (the arm's mounting, as trained) that best fits those two.
//!
//! The measurements come through [`CalibrationBench`], which a real session
//! (a person with a ruler, a protractor and an eye) implements as well as the
//! twin's simulated instruments. The result is a TOML file the robot loads.

use std::path::Path;

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use shakmaty::Square;

use super::kinematics::{ArmModel, JointRange};

/// Where the measurements come from.
pub trait CalibrationBench {
    /// l1, l2, l3, l4 and the gripper length h, mm, as measured.
    fn measure_lengths(&mut self) -> [f64; 5];
    /// The height of the segments' plane (servo 2's and 3's axes) above the
    /// board's top, mm, as measured.
    fn measure_plane_height(&mut self) -> f64;
    /// Sends servo `servo` (0-based) to `units`, approached from below
    /// (`from_below`) or from above, and reads its joint angle, degrees.
    fn protractor(&mut self, servo: usize, units: i32, from_below: bool) -> f64;
    /// Jogs the arm until the operator sees the grasp point over the centre of
    /// `square` at grasp height, starting from `start` units; returns the
    /// servo units of that pose (servos 1–4).
    fn jog_over(&mut self, square: Square, start: [i32; 4]) -> [i32; 4];
    /// The same over mark `mark` of the table (index into
    /// [`TABLE_MARKS`]), which the table's drawing puts at `table_mm`.
    fn jog_over_mark(&mut self, mark: usize, table_mm: [f64; 2], start: [i32; 4]) -> [i32; 4];
}

/// The table's marks trained after the corners, by name: the first slot of
/// each graveyard.
pub const TABLE_MARKS: [&str; 2] = ["White's graveyard slot 1", "Black's graveyard slot 1"];

/// units → angle: a + b·u + c·u² + d·u³ with u in units/1400.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ServoMap {
    pub coefficients: [f64; 4],
    /// RMS residual of the fit, degrees.
    pub rms_deg: f64,
}

impl ServoMap {
    pub fn angle_deg(&self, units: f64) -> f64 {
        let u = units / 1400.0;
        let [a, b, c, d] = self.coefficients;
        a + u * (b + u * (c + u * d))
    }

    /// Units that give `angle_deg` (Newton on the monotonic fit), rounded.
    pub fn units_for(&self, angle_deg: f64) -> Option<i32> {
        let [_, b, c, d] = self.coefficients;
        let mut u = (angle_deg - self.coefficients[0]) / b * 1400.0;
        for _ in 0..40 {
            let x = u / 1400.0;
            let f = self.angle_deg(u) - angle_deg;
            let df = (b + 2.0 * c * x + 3.0 * d * x * x) / 1400.0;
            if df == 0.0 || !df.is_finite() {
                return None;
            }
            let step = f / df;
            u -= step;
            if step.abs() < 1e-6 {
                break;
            }
        }
        (u.is_finite() && u.abs() < 1e6).then(|| u.round() as i32)
    }

    /// Least-squares cubic through (units, angle) pairs.
    pub fn fit(points: &[(f64, f64)]) -> Option<ServoMap> {
        if points.len() < 4 {
            return None;
        }
        let a = DMatrix::from_fn(points.len(), 4, |r, c| {
            (points[r].0 / 1400.0).powi(c as i32)
        });
        let y = DVector::from_iterator(points.len(), points.iter().map(|p| p.1));
        let sol = a.clone().svd(true, true).solve(&y, 1e-12).ok()?;
        let res = &a * &sol - &y;
        let rms = (res.norm_squared() / points.len() as f64).sqrt();
        Some(ServoMap {
            coefficients: [sol[0], sol[1], sol[2], sol[3]],
            rms_deg: rms,
        })
    }
}

/// The up and the down map of one servo from the readings of both sides:
/// one cubic shape (the gears' and the pot's), and an offset per side (the
/// dead band and the backlash shift every position reached from one side by
/// about the same angle). Fitting the shape to both sides' readings halves
/// the protractor's noise in it, and the two maps cannot disagree in shape
/// where nothing physical makes them.
pub fn fit_sides(up: &[(f64, f64)], down: &[(f64, f64)]) -> Option<(ServoMap, ServoMap)> {
    if up.len() < 2 || down.len() < 2 || up.len() + down.len() < 6 {
        return None;
    }
    let rows: Vec<(f64, f64, bool)> = up
        .iter()
        .map(|p| (p.0, p.1, true))
        .chain(down.iter().map(|p| (p.0, p.1, false)))
        .collect();
    let a = DMatrix::from_fn(rows.len(), 5, |r, c| {
        let (u, _, is_up) = rows[r];
        let x = u / 1400.0;
        match c {
            0 => f64::from(u8::from(is_up)),
            1 => f64::from(u8::from(!is_up)),
            k => x.powi(k as i32 - 1),
        }
    });
    let y = DVector::from_iterator(rows.len(), rows.iter().map(|p| p.1));
    let sol = a.clone().svd(true, true).solve(&y, 1e-12).ok()?;
    let res = &a * &sol - &y;
    let rms = |side: bool| {
        let (sum, n) = rows
            .iter()
            .zip(res.iter())
            .filter(|(r, _)| r.2 == side)
            .fold((0.0, 0usize), |(s, n), (_, e)| (s + e * e, n + 1));
        (sum / n.max(1) as f64).sqrt()
    };
    let map = |offset: f64, side: bool| ServoMap {
        coefficients: [offset, sol[2], sol[3], sol[4]],
        rms_deg: rms(side),
    };
    Some((map(sol[0], true), map(sol[1], false)))
}

/// Everything robot control knows about its arm and board.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotCalibration {
    /// l1, l2, l3, l4, h, mm.
    pub lengths_mm: [f64; 5],
    pub plane_height_mm: f64,
    /// Servos 1–5, for positions reached moving up (units increasing).
    pub maps: Vec<ServoMap>,
    /// The same, reached moving down.
    pub maps_down: Vec<ServoMap>,
    /// Controller limits per servo, units.
    pub min_units: Vec<i32>,
    pub max_units: Vec<i32>,
    /// Trained grasp-point positions over a1, h1, h8, a8, robot frame, mm.
    pub corners_mm: [[f64; 2]; 4],
    /// robot ← board affine map (mm, board frame of the drawing), row-major 2×3.
    pub robot_from_board: [f64; 6],
    /// Trained grasp-point positions over the table's marks ([`TABLE_MARKS`]),
    /// robot frame, mm; absent in a calibration that did not train them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marks_mm: Option<[[f64; 2]; 2]>,
    /// robot ← table rigid map from those marks (the arm's mounting as
    /// trained), row-major 2×3; absent: the mounting drawing is used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_from_table: Option<[f64; 6]>,
    /// Where the arm parks, units (servos 1–5): out of the camera's view of the board.
    pub park_units: [i32; 5],
    /// Jogging and protractor readings approach by this many units.
    pub approach_units: i32,
}

/// Why calibration could not be done or loaded.
#[derive(Debug, thiserror::Error)]
pub enum RobotCalibrationError {
    #[error("{path}: cannot read the robot calibration: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not a robot calibration: {message}")]
    Parse { path: String, message: String },
    #[error("servo {servo}: the angle measurements do not fit a map")]
    Fit { servo: usize },
    #[error("corner {square}: not reachable with the fitted maps")]
    Corner { square: String },
}

impl RobotCalibration {
    /// Loads a calibration file.
    ///
    /// # Errors
    /// Unreadable or malformed file (with its path).
    pub fn load(path: &Path) -> Result<RobotCalibration, RobotCalibrationError> {
        let p = path.display().to_string();
        let text = crate::files::read_text_bounded(path, crate::files::MAX_CONFIG_BYTES).map_err(
            |source| RobotCalibrationError::Read {
                path: p.clone(),
                source,
            },
        )?;
        let cal: RobotCalibration =
            toml::from_str(&text).map_err(|e| RobotCalibrationError::Parse {
                path: p.clone(),
                message: e.to_string(),
            })?;
        cal.check()
            .map_err(|message| RobotCalibrationError::Parse { path: p, message })?;
        Ok(cal)
    }

    /// What the file format cannot say: one entry per servo, sensible
    /// lengths and limits, finite maps. The message names the field.
    fn check(&self) -> Result<(), String> {
        for (field, n) in [
            ("maps", self.maps.len()),
            ("maps_down", self.maps_down.len()),
            ("min_units", self.min_units.len()),
            ("max_units", self.max_units.len()),
        ] {
            if n != 5 {
                return Err(format!("{field}: needs one entry per servo (5), has {n}"));
            }
        }
        for (i, l) in self.lengths_mm.iter().enumerate() {
            if !(l.is_finite() && *l > 0.0) {
                return Err(format!(
                    "lengths_mm[{i}]: must be a positive length, got {l}"
                ));
            }
        }
        for i in 0..5 {
            if self.min_units[i] >= self.max_units[i] {
                return Err(format!(
                    "min_units[{i}] / max_units[{i}]: {} is not below {}",
                    self.min_units[i], self.max_units[i]
                ));
            }
            for (field, m) in [("maps", &self.maps[i]), ("maps_down", &self.maps_down[i])] {
                if !m.coefficients.iter().all(|c| c.is_finite()) || m.coefficients[1] == 0.0 {
                    return Err(format!(
                        "{field}[{i}].coefficients: not a usable map (finite, with a non-zero slope)"
                    ));
                }
            }
        }
        if !self.robot_from_board.iter().all(|v| v.is_finite()) {
            return Err("robot_from_board: must be finite".into());
        }
        if let Some(m) = self.robot_from_table {
            let det = m[0] * m[4] - m[1] * m[3];
            if !m.iter().all(|v| v.is_finite()) || (det - 1.0).abs() > 0.05 {
                return Err(
                    "robot_from_table: must be a finite rotation and translation (the arm's mounting)"
                        .into(),
                );
            }
        }
        if !(self.plane_height_mm.is_finite() && (0.0..=1000.0).contains(&self.plane_height_mm)) {
            return Err(format!(
                "plane_height_mm: must be 0..1000 mm, got {}",
                self.plane_height_mm
            ));
        }
        if self.lengths_mm.iter().any(|l| *l > 2000.0) {
            return Err("lengths_mm: a segment longer than 2 m is not this arm".into());
        }
        // Robix positions: ±1400 units around p0pos.
        for i in 0..5 {
            for (field, u) in [
                ("min_units", self.min_units[i]),
                ("max_units", self.max_units[i]),
            ] {
                if !(-1400..=1400).contains(&u) {
                    return Err(format!(
                        "{field}[{i}]: {u} is outside the Robix range -1400..1400"
                    ));
                }
            }
            let p = self.park_units[i];
            if p < self.min_units[i] || p > self.max_units[i] {
                return Err(format!(
                    "park_units[{i}]: {p} is outside servo {}'s limits {}..{}",
                    i + 1,
                    self.min_units[i],
                    self.max_units[i]
                ));
            }
        }
        if !(0..=400).contains(&self.approach_units) {
            return Err(format!(
                "approach_units: must be 0..400, got {}",
                self.approach_units
            ));
        }
        for (k, c) in self.corners_mm.iter().enumerate() {
            if c.iter().any(|v| !v.is_finite() || v.abs() > 2000.0) {
                return Err(format!(
                    "corners_mm[{k}]: {c:?} is not a point within 2 m of the base"
                ));
            }
        }
        Ok(())
    }

    /// Writes it as TOML.
    ///
    /// # Errors
    /// The file cannot be written.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        let text = toml::to_string_pretty(self).map_err(std::io::Error::other)?;
        crate::files::write_atomic(
            path,
            format!(
                "# marineblue robot calibration (written by `marineblue calibrate robot`)\n{text}"
            )
            .as_bytes(),
        )
    }

    /// The arm model: measured lengths, joint travel from the fitted maps.
    pub fn arm_model(&self) -> ArmModel {
        let range = |i: usize| {
            let m = &self.maps[i];
            let lo = m.angle_deg(self.min_units[i] as f64);
            let hi = m.angle_deg(self.max_units[i] as f64);
            JointRange {
                min_deg: lo.min(hi),
                max_deg: lo.max(hi),
                mid_deg: m.angle_deg(0.0),
            }
        };
        ArmModel::from_lengths(
            self.lengths_mm,
            self.plane_height_mm,
            [range(0), range(1), range(2), range(3)],
        )
    }

    /// Units for joint angles (servos 1–4); `None` if a map cannot be inverted.
    pub fn units_for_joints(&self, joints_deg: &[f64; 4]) -> Option<[i32; 4]> {
        let mut u = [0; 4];
        for i in 0..4 {
            u[i] = self.maps[i].units_for(joints_deg[i])?;
        }
        Some(u)
    }

    /// Units for a joint angle of servo `i` standing at `current` units
    /// with its joint believed at `believed_deg`: turning up takes the up
    /// map, turning down the down map (the same units when the joint is
    /// there already).
    ///
    /// The belief is the calibrated maps' play ([`Self::joint_after`]): a
    /// servo that reverses turns its joint only once it has crossed its
    /// dead band and gear play. Choosing by comparing units across the two
    /// maps instead flips maps on every step smaller than that hysteresis
    /// (a vertical step of a few millimetres): the servo then reverses
    /// inside its play at each step and the tip zig-zags.
    pub fn units_directional(
        &self,
        i: usize,
        angle_deg: f64,
        current: i32,
        believed_deg: f64,
    ) -> Option<i32> {
        let up_map = &self.maps[i];
        let down_map = self.maps_down.get(i).unwrap_or(up_map);
        let rising = up_map.angle_deg(current as f64 + 1.0) >= up_map.angle_deg(current as f64);
        if angle_deg == believed_deg {
            return Some(current);
        }
        let units_up = (angle_deg > believed_deg) == rising;
        let u = if units_up { up_map } else { down_map }.units_for(angle_deg)?;
        // Within the play (or rounding): the servo stays where it is.
        Some(if units_up {
            u.max(current)
        } else {
            u.min(current)
        })
    }

    /// Where robot control believes servo `i`'s joint is after a move from
    /// `from` to `to` units, having been at `believed_deg`: the play
    /// between the up and the down map — rising units turn the joint only
    /// once the up map passes it, falling ones once the down map does.
    pub fn joint_after(&self, i: usize, from: i32, to: i32, believed_deg: f64) -> f64 {
        let up_map = &self.maps[i];
        let down_map = self.maps_down.get(i).unwrap_or(up_map);
        let (lo, hi) = {
            let (a, b) = (up_map.angle_deg(to as f64), down_map.angle_deg(to as f64));
            (a.min(b), a.max(b))
        };
        if to == from {
            believed_deg
        } else {
            // The joint ends inside [lo, hi], as near its belief as it can.
            believed_deg.clamp(lo, hi)
        }
    }

    /// A board-frame point (mm, from the board's drawing) in the robot frame.
    pub fn robot_point(&self, board_mm: [f64; 2]) -> [f64; 2] {
        let m = self.robot_from_board;
        [
            m[0] * board_mm[0] + m[1] * board_mm[1] + m[2],
            m[3] * board_mm[0] + m[4] * board_mm[1] + m[5],
        ]
    }

    /// The inverse of [`RobotCalibration::robot_point`]: a robot-frame point
    /// in the board's frame, mm (`None` for a degenerate board map).
    pub fn board_point(&self, robot_mm: [f64; 2]) -> Option<[f64; 2]> {
        let m = self.robot_from_board;
        let det = m[0] * m[4] - m[1] * m[3];
        if det.abs() < 1e-12 || !det.is_finite() {
            return None;
        }
        let (x, y) = (robot_mm[0] - m[2], robot_mm[1] - m[5]);
        Some([(m[4] * x - m[1] * y) / det, (-m[3] * x + m[0] * y) / det])
    }

    /// Where robot control believes the grasp point is for servo units
    /// (servos 1–4, the up maps): board frame x, y and height, mm.
    pub fn grasp_point_of_units(&self, units: [f64; 4]) -> Option<[f64; 3]> {
        let joints: [f64; 4] = std::array::from_fn(|i| self.maps[i].angle_deg(units[i]));
        let p = self.arm_model().forward(joints);
        let b = self.board_point([p[0], p[1]])?;
        Some([b[0], b[1], p[2]])
    }
}

/// Inputs of a calibration run that are not measurements.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationPlan {
    /// The segments' plane above the board: the drawing's figure in a plan,
    /// the ruler's in the plan [`assemble`] is given by [`calibrate`].
    pub plane_height_mm: f64,
    pub min_units: Vec<i32>,
    pub max_units: Vec<i32>,
    /// The board's drawing: centres of a1, h1, h8, a8 in the board frame, mm.
    pub corner_squares_board_mm: [[f64; 2]; 4],
    /// Protractor positions per servo.
    pub protractor_units: Vec<i32>,
    pub park_units: [i32; 5],
    pub approach_units: i32,
    /// Where to start jogging for each corner (nominal IK), units.
    pub jog_starts: [[i32; 4]; 4],
    /// The table's drawing: where [`TABLE_MARKS`] are, table frame, mm.
    pub table_marks_mm: [[f64; 2]; 2],
    /// Where to start jogging for each mark (nominal IK), units.
    pub mark_jog_starts: [[i32; 4]; 2],
}

/// Corner squares in training order.
pub const CORNERS: [Square; 4] = [Square::A1, Square::H1, Square::H8, Square::A8];

/// Runs the three parts.
///
/// # Errors
/// A servo whose readings do not fit, or a trained corner the fitted model cannot reach.
pub fn calibrate(
    bench: &mut dyn CalibrationBench,
    plan: &CalibrationPlan,
) -> Result<RobotCalibration, RobotCalibrationError> {
    let lengths = bench.measure_lengths();
    let plane_height_mm = bench.measure_plane_height();
    let (maps, maps_down) = measure_maps(bench, plan)?;
    let corner_units: [[i32; 4]; 4] =
        std::array::from_fn(|k| bench.jog_over(CORNERS[k], plan.jog_starts[k]));
    let mark_units: [[i32; 4]; 2] = std::array::from_fn(|k| {
        bench.jog_over_mark(k, plan.table_marks_mm[k], plan.mark_jog_starts[k])
    });
    let measured = CalibrationPlan {
        plane_height_mm,
        ..plan.clone()
    };
    let mut cal = assemble(lengths, maps, maps_down, &corner_units, &measured)?;
    cal.train_table(&mark_units, &plan.table_marks_mm)?;
    Ok(cal)
}

/// Part 2: every servo read by the protractor at the plan's positions, from
/// below and from above, and fitted by [`fit_sides`]. Returns the up and the
/// down maps.
///
/// # Errors
/// A servo whose readings do not fit.
pub fn measure_maps(
    bench: &mut dyn CalibrationBench,
    plan: &CalibrationPlan,
) -> Result<(Vec<ServoMap>, Vec<ServoMap>), RobotCalibrationError> {
    let mut maps = Vec::with_capacity(5);
    let mut maps_down = Vec::with_capacity(5);
    for servo in 0..5 {
        let mut read = |from_below: bool| -> Vec<(f64, f64)> {
            plan.protractor_units
                .iter()
                .map(|u| (*u as f64, bench.protractor(servo, *u, from_below)))
                .collect()
        };
        let up = read(true);
        let down = read(false);
        let (m_up, m_down) =
            fit_sides(&up, &down).ok_or(RobotCalibrationError::Fit { servo: servo + 1 })?;
        maps.push(m_up);
        maps_down.push(m_down);
    }
    Ok((maps, maps_down))
}

/// The calibration from the three parts' results: lengths, the fitted maps,
/// and the servo units (1–4) of the arm trained over a1, h1, h8 and a8.
///
/// # Errors
/// A trained corner the fitted model cannot reach.
pub fn assemble(
    lengths_mm: [f64; 5],
    maps: Vec<ServoMap>,
    maps_down: Vec<ServoMap>,
    corner_units: &[[i32; 4]; 4],
    plan: &CalibrationPlan,
) -> Result<RobotCalibration, RobotCalibrationError> {
    let mut cal = RobotCalibration {
        lengths_mm,
        plane_height_mm: plan.plane_height_mm,
        maps,
        maps_down,
        min_units: plan.min_units.clone(),
        max_units: plan.max_units.clone(),
        corners_mm: [[0.0; 2]; 4],
        robot_from_board: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        marks_mm: None,
        robot_from_table: None,
        park_units: plan.park_units,
        approach_units: plan.approach_units,
    };
    for (k, (sq, u)) in CORNERS.iter().zip(corner_units).enumerate() {
        cal.corners_mm[k] = cal.trained_point(u).ok_or(RobotCalibrationError::Corner {
            square: sq.to_string(),
        })?;
    }
    cal.robot_from_board = fit_affine(&plan.corner_squares_board_mm, &cal.corners_mm);
    Ok(cal)
}

impl RobotCalibration {
    /// Where the grasp point stands, robot frame, mm, for trained servo units
    /// (servos 1–4, reached from below: the up maps).
    fn trained_point(&self, units: &[i32; 4]) -> Option<[f64; 2]> {
        let joints: [f64; 4] = std::array::from_fn(|i| self.maps[i].angle_deg(units[i] as f64));
        let p = self.arm_model().forward(joints);
        p.iter().all(|v| v.is_finite()).then_some([p[0], p[1]])
    }

    /// Trains the table's frame: the servo units of the arm jogged over the
    /// [`TABLE_MARKS`], which the table's drawing puts at `table_marks_mm`.
    ///
    /// # Errors
    /// A mark the fitted model cannot reach.
    pub fn train_table(
        &mut self,
        mark_units: &[[i32; 4]; 2],
        table_marks_mm: &[[f64; 2]; 2],
    ) -> Result<(), RobotCalibrationError> {
        let mut marks = [[0.0; 2]; 2];
        for (k, u) in mark_units.iter().enumerate() {
            marks[k] = self
                .trained_point(u)
                .ok_or_else(|| RobotCalibrationError::Corner {
                    square: TABLE_MARKS[k].to_string(),
                })?;
        }
        self.marks_mm = Some(marks);
        self.robot_from_table = Some(fit_rigid(table_marks_mm, &marks));
        Ok(())
    }
}

/// Least-squares rotation and translation from `src` to `dst` (row-major
/// 2×3): the best rigid map (no scale, no shear: a mounting).
pub fn fit_rigid(src: &[[f64; 2]], dst: &[[f64; 2]]) -> [f64; 6] {
    let n = src.len().min(dst.len()).max(1) as f64;
    let mean = |p: &[[f64; 2]]| {
        let s = p.iter().fold([0.0, 0.0], |a, q| [a[0] + q[0], a[1] + q[1]]);
        [s[0] / n, s[1] / n]
    };
    let (ms, md) = (mean(src), mean(dst));
    let (mut dot, mut cross) = (0.0, 0.0);
    for (s, d) in src.iter().zip(dst) {
        let (sx, sy) = (s[0] - ms[0], s[1] - ms[1]);
        let (dx, dy) = (d[0] - md[0], d[1] - md[1]);
        dot += sx * dx + sy * dy;
        cross += sx * dy - sy * dx;
    }
    let th = cross.atan2(dot);
    let (sn, c) = th.sin_cos();
    [
        c,
        -sn,
        md[0] - (c * ms[0] - sn * ms[1]),
        sn,
        c,
        md[1] - (sn * ms[0] + c * ms[1]),
    ]
}

/// Least-squares affine map from `src` to `dst` (row-major 2×3).
pub fn fit_affine(src: &[[f64; 2]; 4], dst: &[[f64; 2]; 4]) -> [f64; 6] {
    let mut ata = Matrix3::zeros();
    let mut atx = Vector3::zeros();
    let mut aty = Vector3::zeros();
    for (s, d) in src.iter().zip(dst) {
        let a = Vector3::new(s[0], s[1], 1.0);
        ata += a * a.transpose();
        atx += a * d[0];
        aty += a * d[1];
    }
    let inv = ata.try_inverse().unwrap_or_else(Matrix3::identity);
    let x = inv * atx;
    let y = inv * aty;
    [x[0], x[1], x[2], y[0], y[1], y[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn board_point_inverts_robot_point() {
        let mut cal = sample_calibration();
        cal.robot_from_board = [0.6, -0.8, 120.0, 0.8, 0.6, -40.0];
        let b = [37.5, 201.0];
        let back = cal.board_point(cal.robot_point(b)).unwrap();
        assert!((back[0] - b[0]).abs() < 1e-9 && (back[1] - b[1]).abs() < 1e-9);
        cal.robot_from_board = [1.0, 2.0, 0.0, 2.0, 4.0, 0.0];
        assert_eq!(cal.board_point([1.0, 1.0]), None);
    }

    /// Servo 1 with 2° of play: from below it reaches 1° less than the
    /// datasheet's 80° per 1400 units, from above 1° more.
    fn calibration_with_play() -> RobotCalibration {
        let mut cal = sample_calibration();
        cal.maps[0].coefficients[0] = -1.0;
        cal.maps_down[0].coefficients[0] = 1.0;
        cal
    }

    #[test]
    fn a_small_step_on_down_takes_the_down_map() {
        let cal = calibration_with_play();
        // Came down to 700 units: the joint stands at 41°.
        let (u, believed) = (700, 41.0);
        // 0.5° lower (less than the 2° of play): on down, by the down map
        // (comparing units across the maps would have chosen the up map,
        // a move up inside the play that leaves the joint where it is).
        let target = 40.5;
        let v = cal.units_directional(0, target, u, believed).unwrap();
        assert!(v < u, "{v} units: not a move down");
        assert!((cal.maps_down[0].angle_deg(v as f64) - target).abs() < 0.06);
        assert!((cal.joint_after(0, u, v, believed) - target).abs() < 0.06);
        // 0.5° higher: the servo must cross its play, up by the up map.
        let v = cal.units_directional(0, 41.5, u, believed).unwrap();
        assert!((cal.maps[0].angle_deg(v as f64) - 41.5).abs() < 0.06);
        assert!(
            v as f64 - u as f64 > 1.9 / 80.0 * 1400.0,
            "{v}: not across the play"
        );
        // A move up smaller than the play leaves the joint where it was.
        assert_eq!(cal.joint_after(0, u, u + 10, believed), believed);
    }

    fn sample_calibration() -> RobotCalibration {
        let map = ServoMap {
            coefficients: [0.0, 80.0, 0.0, 0.0],
            rms_deg: 0.0,
        };
        RobotCalibration {
            lengths_mm: [130.0, 145.0, 30.0, 80.0, 30.0],
            plane_height_mm: 90.0,
            maps: vec![map; 5],
            maps_down: vec![map; 5],
            min_units: vec![-1400; 5],
            max_units: vec![1400; 5],
            corners_mm: [[0.0; 2]; 4],
            robot_from_board: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            marks_mm: None,
            robot_from_table: None,
            park_units: [0; 5],
            approach_units: 40,
        }
    }

    #[test]
    fn a_calibration_file_short_of_a_servo_is_refused_by_field() {
        let mut cal = sample_calibration();
        cal.maps.pop();
        let path = std::env::temp_dir().join(format!("mb-short-{}.toml", std::process::id()));
        cal.save(&path).unwrap();
        let e = RobotCalibration::load(&path).unwrap_err().to_string();
        let _ = std::fs::remove_file(&path);
        assert!(
            e.contains("maps: needs one entry per servo (5), has 4"),
            "{e}"
        );
        assert!(e.contains(&path.display().to_string()), "{e}");
    }

    #[test]
    fn cubic_fit_recovers_a_cubic_and_inverts() {
        let truth = |u: f64| -44.2 + 0.059 * u + 1.2 * (u / 1400.0).powi(3);
        let pts: Vec<(f64, f64)> = (-6..=6)
            .map(|k| k as f64 * 200.0)
            .map(|u| (u, truth(u)))
            .collect();
        let m = ServoMap::fit(&pts).unwrap();
        assert!(m.rms_deg < 1e-9);
        assert_eq!(m.units_for(truth(777.0)), Some(777));
    }

    #[test]
    fn rigid_fit_recovers_a_mounting_from_two_marks() {
        let (sn, c) = 0.4f64.to_radians().sin_cos();
        let mount = |p: [f64; 2]| [c * p[0] - sn * p[1] + 101.2, sn * p[0] + c * p[1] - 40.8];
        let src = [[-37.0, 230.0], [277.0, 230.0]];
        let m = fit_rigid(&src, &src.map(mount));
        let q = [120.0, 262.0];
        let want = mount(q);
        let got = [
            m[0] * q[0] + m[1] * q[1] + m[2],
            m[3] * q[0] + m[4] * q[1] + m[5],
        ];
        assert!((got[0] - want[0]).abs() < 1e-9 && (got[1] - want[1]).abs() < 1e-9);
    }

    #[test]
    fn both_sides_share_one_shape_and_differ_by_an_offset() {
        let shape = |u: f64| 0.059 * u + 1.2 * (u / 1400.0).powi(3);
        let us: Vec<f64> = (-4..=4).map(|k| k as f64 * 300.0).collect();
        let up: Vec<(f64, f64)> = us.iter().map(|u| (*u, -44.0 + shape(*u))).collect();
        let down: Vec<(f64, f64)> = us.iter().map(|u| (*u, -43.5 + shape(*u))).collect();
        let (mu, md) = fit_sides(&up, &down).unwrap();
        assert!((mu.angle_deg(700.0) - (-44.0 + shape(700.0))).abs() < 1e-9);
        assert!((md.angle_deg(700.0) - (-43.5 + shape(700.0))).abs() < 1e-9);
        assert!(mu.rms_deg < 1e-9 && md.rms_deg < 1e-9);
        assert!(fit_sides(&up[..1], &down).is_none());
    }

    #[test]
    fn affine_fit_of_a_rotation() {
        let src = [[15.0, 15.0], [225.0, 15.0], [225.0, 225.0], [15.0, 225.0]];
        let dst = src.map(|p| [340.0 - p[1], p[0] - 120.0]);
        let m = fit_affine(&src, &dst);
        for (a, b) in [m[0], m[1], m[2], m[3], m[4], m[5]]
            .iter()
            .zip([0.0, -1.0, 340.0, 1.0, 0.0, -120.0])
        {
            assert!((a - b).abs() < 1e-9);
        }
    }
}
