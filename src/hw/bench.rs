//! Robot calibration at a real arm: the paper's three parts with the
//! person's own instruments. The ruler's and protractor's figures come from
//! a measurements file, or are asked for on the terminal as each pose is
//! reached; the corners are trained by jogging the arm over a1, h1, h8 and
//! a8 from the terminal (or their units given in the file). Every motion
//! goes through the controller port, each pose approached from the side
//! the readings need.
//!
//! Measurements file (TOML):
//!
//! ```toml
//! lengths_mm = [130.2, 145.6, 29.9, 79.6, 29.7]   # l1, l2, l3, l4, h (ruler)
//! plane_height_mm = 81.5                           # servo 2's axis above the board (ruler)
//! protractor = [                                   # any readings not here are asked for
//!   { servo = 1, units = -1200, approach = "below", deg = -112.3 },
//! ]
//! corners_units = [[-310, 420, 900, 300], …]       # a1, h1, h8, a8 (else jog)
//! marks_units = [[-520, 610, 980, 240], …]         # the table's marks (else jog)
//! ```

use std::io::{BufRead, Write};
use std::path::Path;

use serde::Deserialize;
use shakmaty::Square;

use crate::robot::calibration::{CalibrationBench, CalibrationPlan};
use crate::robot::driver::ServoDriver;

/// One protractor reading.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reading {
    /// 1–5.
    pub servo: usize,
    pub units: i32,
    /// `below` or `above`: the side the servo came from.
    pub approach: String,
    pub deg: f64,
}

/// What the person measured (any part may be missing: then it is asked for).
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measurements {
    pub lengths_mm: Option<[f64; 5]>,
    pub plane_height_mm: Option<f64>,
    #[serde(default)]
    pub protractor: Vec<Reading>,
    pub corners_units: Option<[[i32; 4]; 4]>,
    /// Servo units over the table's marks (`TABLE_MARKS`: the first slot of
    /// White's and of Black's graveyard).
    pub marks_units: Option<[[i32; 4]; 2]>,
}

impl Measurements {
    /// Loads and checks a measurements file.
    ///
    /// # Errors
    /// Unreadable, not TOML, unknown fields, or values out of range (named).
    pub fn load(path: &Path) -> Result<Measurements, String> {
        let p = path.display();
        let text = crate::files::read_text_bounded(path, crate::files::MAX_CONFIG_BYTES)
            .map_err(|e| format!("{p}: {e}"))?;
        let m: Measurements = toml::from_str(&text).map_err(|e| format!("{p}: {e}"))?;
        if let Some(l) = m.lengths_mm {
            for (i, x) in l.iter().enumerate() {
                if !(x.is_finite() && *x > 0.0 && *x < 2000.0) {
                    return Err(format!(
                        "{p}: lengths_mm[{i}]: {x} is not a length 0..2000 mm"
                    ));
                }
            }
        }
        if let Some(h) = m.plane_height_mm {
            if !(h.is_finite() && h > 0.0 && h < 1000.0) {
                return Err(format!(
                    "{p}: plane_height_mm: {h} is not a height 0..1000 mm"
                ));
            }
        }
        for (i, r) in m.protractor.iter().enumerate() {
            if !(1..=5).contains(&r.servo) {
                return Err(format!(
                    "{p}: protractor[{i}].servo: {} is not 1..5",
                    r.servo
                ));
            }
            if !(-1400..=1400).contains(&r.units) {
                return Err(format!(
                    "{p}: protractor[{i}].units: {} is not -1400..1400",
                    r.units
                ));
            }
            if r.approach != "below" && r.approach != "above" {
                return Err(format!(
                    "{p}: protractor[{i}].approach: {:?} is not \"below\" or \"above\"",
                    r.approach
                ));
            }
            if !(r.deg.is_finite() && r.deg.abs() <= 360.0) {
                return Err(format!(
                    "{p}: protractor[{i}].deg: {} is not an angle",
                    r.deg
                ));
            }
        }
        for (field, poses) in [
            ("corners_units", m.corners_units.map(|c| c.to_vec())),
            ("marks_units", m.marks_units.map(|c| c.to_vec())),
        ] {
            for (k, u) in poses.iter().flatten().enumerate() {
                if u.iter().any(|x| !(-1400..=1400).contains(x)) {
                    return Err(format!("{p}: {field}[{k}]: {u:?} is outside -1400..1400"));
                }
            }
        }
        Ok(m)
    }

    fn reading(&self, servo: usize, units: i32, from_below: bool) -> Option<f64> {
        let side = if from_below { "below" } else { "above" };
        self.protractor
            .iter()
            .find(|r| r.servo == servo + 1 && r.units == units && r.approach == side)
            .map(|r| r.deg)
    }
}

/// Where the figures the file lacks come from.
pub trait Ask {
    /// Shows `question`, returns the answer line (`None`: nobody answers).
    fn ask(&mut self, question: &str) -> Option<String>;
}

/// The terminal: questions on standard error, answers on standard input.
pub struct Terminal;

impl Ask for Terminal {
    fn ask(&mut self, question: &str) -> Option<String> {
        eprint!("{question} ");
        let _ = std::io::stderr().flush();
        let mut line = String::new();
        match std::io::stdin().lock().read_line(&mut line) {
            Ok(0) | Err(_) => None,
            Ok(_) => Some(line.chars().take(64).collect::<String>().trim().to_string()),
        }
    }
}

/// The instruments at a real arm.
pub struct OperatorBench<'a> {
    pub port: &'a mut dyn ServoDriver,
    pub measurements: Measurements,
    pub ask: &'a mut dyn Ask,
    pub plan: CalibrationPlan,
    /// Where the servos stand (the host's set-points), units.
    units: [i32; 5],
    /// The first thing that went wrong (a port error, an unanswered question).
    pub error: Option<String>,
}

impl<'a> OperatorBench<'a> {
    pub fn new(
        port: &'a mut dyn ServoDriver,
        measurements: Measurements,
        ask: &'a mut dyn Ask,
        plan: CalibrationPlan,
    ) -> OperatorBench<'a> {
        let units = plan.park_units;
        OperatorBench {
            port,
            measurements,
            ask,
            plan,
            units,
            error: None,
        }
    }

    fn fail(&mut self, e: String) {
        self.error.get_or_insert(e);
    }

    /// Moves servos (0-based, units) and waits for the motion.
    fn go(&mut self, targets: &[(usize, i32)]) {
        if self.error.is_some() || targets.is_empty() {
            return;
        }
        let groups: Vec<String> = targets
            .iter()
            .map(|(s, u)| format!("{} to {u}", s + 1))
            .collect();
        let r = self
            .port
            .send(&format!("move {}", groups.join(", ")))
            .and_then(|_| self.port.wait_motion());
        match r {
            Ok(()) => {
                for (s, u) in targets {
                    self.units[*s] = *u;
                }
            }
            Err(e) => self.fail(format!("controller: {e}")),
        }
    }

    /// Goes to `units` for servos 1–4, each approached from below.
    fn go_from_below(&mut self, units: [i32; 4]) {
        let a = self.plan.approach_units;
        let pre: Vec<(usize, i32)> = (0..4)
            .map(|i| (i, (units[i] - a).max(self.plan.min_units[i])))
            .collect();
        self.go(&pre);
        let fin: Vec<(usize, i32)> = (0..4).map(|i| (i, units[i])).collect();
        self.go(&fin);
    }

    fn number(&mut self, question: &str) -> f64 {
        if self.error.is_some() {
            return f64::NAN;
        }
        loop {
            match self.ask.ask(question) {
                None => {
                    self.fail(format!(
                        "no answer to {question:?} (give it in the measurements file, or run on a terminal)"
                    ));
                    return f64::NAN;
                }
                Some(a) => match a.parse::<f64>() {
                    Ok(x) if x.is_finite() => return x,
                    _ => eprintln!("{a:?} is not a number"),
                },
            }
        }
    }
}

const SEGMENTS: [&str; 5] = [
    "l1 (servo 1 axis to servo 2 axis)",
    "l2 (servo 2 axis to servo 3 axis)",
    "l3 (servo 3 axis to the tilt axis)",
    "l4 (tilt axis along segment 4)",
    "h (tilt axis to the grasp point, along the gripper)",
];

impl CalibrationBench for OperatorBench<'_> {
    fn measure_lengths(&mut self) -> [f64; 5] {
        if let Some(l) = self.measurements.lengths_mm {
            return l;
        }
        std::array::from_fn(|i| self.number(&format!("Ruler: {}, mm?", SEGMENTS[i])))
    }

    fn measure_plane_height(&mut self) -> f64 {
        if let Some(h) = self.measurements.plane_height_mm {
            return h;
        }
        self.number("Ruler: servo 2's axis (the plane of segments 1-3) above the board's top, mm?")
    }

    fn protractor(&mut self, servo: usize, units: i32, from_below: bool) -> f64 {
        let a = self.plan.approach_units;
        let pre = if from_below { units - a } else { units + a };
        self.go(&[(servo, pre)]);
        self.go(&[(servo, units)]);
        if let Some(deg) = self.measurements.reading(servo, units, from_below) {
            return deg;
        }
        self.number(&format!(
            "Protractor: servo {} at {units} units (came from {}), degrees?",
            servo + 1,
            if from_below { "below" } else { "above" }
        ))
    }

    fn jog_over(&mut self, square: Square, start: [i32; 4]) -> [i32; 4] {
        let k = crate::robot::calibration::CORNERS
            .iter()
            .position(|s| *s == square)
            .unwrap_or(0);
        let given = self.measurements.corners_units.map(|c| c[k]);
        self.jog(
            &format!("the centre of {square}"),
            "corners_units",
            given,
            start,
        )
    }

    fn jog_over_mark(&mut self, mark: usize, _table_mm: [f64; 2], start: [i32; 4]) -> [i32; 4] {
        let name = crate::robot::calibration::TABLE_MARKS[mark.min(1)];
        let given = self.measurements.marks_units.map(|m| m[mark.min(1)]);
        self.jog(&format!("the mark of {name}"), "marks_units", given, start)
    }
}

impl OperatorBench<'_> {
    /// Trains one pose: the units from the file (`given`, its `field`) or
    /// jogged on the terminal over `what`, from `start`.
    fn jog(
        &mut self,
        what: &str,
        field: &str,
        given: Option<[i32; 4]>,
        start: [i32; 4],
    ) -> [i32; 4] {
        if let Some(u) = given {
            self.go_from_below(u);
            return u;
        }
        self.go_from_below(start);
        let mut at = start;
        loop {
            if self.error.is_some() {
                return at;
            }
            let Some(line) = self.ask.ask(&format!(
                "Jog the grasp point over {what} (servo 1-4 units {at:?}): `SERVO ±UNITS`, or `done`:"
            )) else {
                self.fail(format!("no answer while training {what} (run on a terminal, or give {field})"));
                return at;
            };
            if line == "done" {
                return at;
            }
            let parsed = line.split_once(' ').and_then(|(s, d)| {
                Some((
                    s.trim().parse::<usize>().ok()?,
                    d.trim().parse::<i32>().ok()?,
                ))
            });
            match parsed {
                Some((s, d)) if (1..=4).contains(&s) => {
                    let i = s - 1;
                    let want = at[i].saturating_add(d);
                    if want < self.plan.min_units[i] || want > self.plan.max_units[i] {
                        eprintln!(
                            "servo {s}: {want} is past its limits {}..{}; not moved",
                            self.plan.min_units[i], self.plan.max_units[i]
                        );
                        continue;
                    }
                    at[i] = want;
                    self.go_from_below(at);
                }
                _ => eprintln!("{line:?}: expected e.g. `2 +5`, `3 -50` or `done`"),
            }
        }
    }
}
