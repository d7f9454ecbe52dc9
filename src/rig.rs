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
    let mut camera = Camera::new(scene, seed)?;
    frame_with(&mut camera, scene, board, seed)
}

/// [`frame_of`] with the scene's camera (of that seed) open already: its
/// first frame, as a new camera's.
fn frame_with(
    camera: &mut Camera,
    scene: &Scene,
    board: &Board,
    seed: u64,
) -> Result<RgbImage, RigError> {
    let mut world = World::new(scene, board, seed);
    world.settle(2.0);
    camera.restart();
    Ok(camera.capture(&world)?)
}

/// The vision calibration settings a person takes from the board with a ruler.
pub fn vision_settings(scene: &Scene) -> CalibrationSettings {
    // Role::ALL runs pawn, knight, bishop, rook, queen, king.
    let heights = shakmaty::Role::ALL.map(|r| scene.pieces.shape(r).height_mm);
    CalibrationSettings {
        frame_ratio: scene.board.frame_width_mm / scene.board.square_mm,
        pieces: Some((heights, scene.board.square_mm)),
        ..CalibrationSettings::default()
    }
}

/// Calibrates vision in the twin: a frame of the start position, then the
/// same procedure a user runs on a real camera frame (pixels only).
///
/// # Errors
/// No adapter, or calibration failed on the frame.
pub fn calibrate_vision(scene: &Scene, seed: u64) -> Result<VisionCalibration, RigError> {
    let mut camera = Camera::new(scene, seed)?;
    calibrate_vision_with(&mut camera, scene, seed)
}

/// [`calibrate_vision`] with the scene's camera (of that seed) open
/// already, started afresh after: a game's own camera calibrates, and one
/// graphics device is opened (and its shaders compiled) a game, not two.
///
/// # Errors
/// As [`calibrate_vision`].
pub fn calibrate_vision_with(
    camera: &mut Camera,
    scene: &Scene,
    seed: u64,
) -> Result<VisionCalibration, RigError> {
    let frame = frame_with(camera, scene, &Board::default(), seed)?;
    camera.restart();
    Ok(calibration::calibrate(
        &frame,
        &Board::default(),
        vision_settings(scene),
    )?)
}

// ── Robot control in the twin ───────────────────────────────────────────

use crate::robot::calibration::{self as robot_cal, CalibrationPlan, RobotCalibration};
use crate::robot::clearance::{self, ArmState, BodyDrawing, Carried, Obstacle};
use crate::robot::command::{CommandLayer, Gripper};
use crate::robot::planner::{self, Graveyards, Layout};
use crate::robot::robix::{Dialect, Interpreter, RobixError};
use crate::robot::{kinematics, nominal};
use crate::sim::driver::SimDriver;
use crate::sim::instruments::{SimBench, APPROACH_UNITS};

/// The piece set and board drawing as robot control knows them.
pub fn robot_layout(scene: &Scene) -> Layout {
    let p = &scene.pieces;
    // Pawn, knight, bishop, rook, queen, king: the layout's order.
    let roles = shakmaty::Role::ALL;
    Layout {
        white_slots_mm: scene.graveyard.white.slots_mm(),
        black_slots_mm: scene.graveyard.black.slots_mm(),
        white_reserve_mm: scene.graveyard.white_reserve_queen_mm,
        black_reserve_mm: scene.graveyard.black_reserve_queen_mm,
        square_mm: scene.board.square_mm,
        heights_mm: roles.map(|r| p.shape(r).height_mm),
        diameters_mm: roles.map(|r| p.shape(r).diameter_mm),
        grip_below_top_mm: scene.arm.gripper.grip_below_top_mm,
        carry_clearance_mm: scene.arm.carry_clearance_mm,
        robot_from_table: {
            // The mounting drawing: the base's place and heading on the table.
            let b = scene.arm.base_mm;
            let (s, c) = scene.arm.base_heading_deg.to_radians().sin_cos();
            [c, s, -(b[0] * c + b[1] * s), -s, c, b[0] * s - b[1] * c]
        },
    }
}

/// The gripper's datasheet figures.
pub fn robot_gripper(scene: &Scene) -> Gripper {
    let g = &scene.arm.gripper;
    Gripper {
        opening_at_zero_deg_mm: g.opening_at_zero_deg_mm,
        opening_mm_per_deg: g.opening_mm_per_deg,
        open_mm: 30.0,
        open_margin_mm: 10.0,
        squeeze_mm: 4.0,
    }
}

/// Where the arm starts (parked), units.
pub fn start_units(scene: &Scene) -> [i32; 5] {
    scene.arm.start_units.map(|u| u.round() as i32)
}

/// The calibration plan from the drawings: limits, corner squares, protractor
/// positions, park pose, and nominal IK starts for jogging.
pub fn robot_plan(scene: &Scene) -> CalibrationPlan {
    let nominal_arm = nominal::arm_model(scene);
    let layout = robot_layout(scene);
    let corner_squares_board_mm =
        robot_cal::CORNERS.map(|sq| nominal::square_center_board(scene, sq));
    let z = layout.grasp_height(shakmaty::Role::Pawn);
    // Where the drawings put a point of the table (a corner of the board as
    // drawn, a mark), seen from the base as drawn, and the nominal pose over it.
    let start_over = |p: [f64; 2]| match nominal_arm.solve(layout.robot_point_on_table(p), z) {
        kinematics::IkResult::Reachable(s) => nominal::units_for_joints(scene, &s.joints_deg),
        _ => [0; 4],
    };
    let jog_starts = corner_squares_board_mm.map(start_over);
    let table_marks_mm = [
        scene.graveyard.white.first_slot_mm,
        scene.graveyard.black.first_slot_mm,
    ];
    let mark_jog_starts = table_marks_mm.map(start_over);
    CalibrationPlan {
        plane_height_mm: scene.arm.plane_height_mm,
        min_units: scene.arm.servos.iter().map(|s| s.min_units).collect(),
        max_units: scene.arm.servos.iter().map(|s| s.max_units).collect(),
        corner_squares_board_mm,
        protractor_units: (-4..=4).map(|k| k * 300).collect(),
        park_units: start_units(scene),
        approach_units: APPROACH_UNITS,
        jog_starts,
        table_marks_mm,
        mark_jog_starts,
    }
}

/// Calibrates the robot in the twin (an empty board; the instruments of `sim::instruments`).
///
/// # Errors
/// A fit or a corner failed.
pub fn calibrate_robot(
    scene: &Scene,
    seed: u64,
) -> Result<RobotCalibration, robot_cal::RobotCalibrationError> {
    let mut world = World::new(scene, &Board::empty(), seed);
    let plan = robot_plan(scene);
    let mut bench = SimBench {
        world: &mut world,
        commands: 0,
    };
    robot_cal::calibrate(&mut bench, &plan)
}

/// Why the arm could not play a move.
#[derive(Debug, thiserror::Error)]
pub enum ArmError {
    #[error(transparent)]
    Plan(#[from] planner::PlanError),
    #[error(transparent)]
    Command(#[from] crate::robot::command::CommandError),
    #[error(transparent)]
    Script(#[from] RobixError),
}

/// Robot control for the twin: planner → command layer → Robix → a driver.
pub struct RobotArm {
    pub commands: CommandLayer,
    pub layout: Layout,
    pub graves: Graveyards,
    pub interpreter: Interpreter,
    /// Script of the last move (for `--driver print` style records).
    pub last_script: String,
    /// Where the camera saw pieces stand before the next script: each
    /// piece's offset from its square's centre (board frame, mm). The next
    /// script's grasps aim there; then it is forgotten (the pieces move).
    pub seen_offsets_mm: std::collections::HashMap<shakmaty::Square, [f64; 2]>,
    /// The drawing's figures of the parts the clearance sweep models.
    pub body: BodyDrawing,
    /// The last move's smallest clearance per step that moves the arm
    /// (robot control's own sweep against the pieces it believes stand).
    pub last_clearances: Vec<StepClearance>,
    /// The steps of the last move given another way down by the clearance
    /// check, described.
    pub last_replanned: Vec<String>,
    /// Where the check looked for another way down: the least clearance of
    /// the last move's first plan, mm.
    pub first_plan_least_clearance_mm: Option<f64>,
}

/// The smallest clearance of one step of a move's plan.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StepClearance {
    /// Index into the move's steps.
    pub step: usize,
    pub purpose: String,
    pub clearance_mm: f64,
    /// The part of the arm nearest a piece, and that piece's square.
    pub part: String,
    pub nearest: String,
}

/// A descent passing a believed piece closer than this gets another
/// approach angle if one passes it wider, mm.
pub const MIN_CLEARANCE_MM: f64 = 3.0;

/// The drawing's figures of segment 4, the palm and the fingers.
pub fn robot_body(scene: &Scene) -> BodyDrawing {
    let g = &scene.arm.gripper;
    BodyDrawing {
        segment_width_mm: scene.arm.segment_width_mm,
        segment_thickness_mm: crate::sim::arm::SEGMENT_THICKNESS_MM,
        finger_length_mm: g.finger_length_mm,
        finger_thickness_mm: g.finger_thickness_mm,
        finger_width_mm: g.finger_width_mm,
        palm_above_grasp_mm: crate::sim::arm::palm_clearance_mm(g),
    }
}

/// The largest offset from its square's centre a grasp aims at, mm: a
/// piece seen further off stands on a line or lies fallen, and an aim there
/// would reach into the neighbour's square.
pub const MAX_AIM_OFFSET_MM: f64 = 10.0;
/// The largest offset a grasp aims at where the squares it reaches into
/// are empty, in squares.
pub const MAX_STRAY_AIM_SQUARES: f64 = 0.7;

/// Room around a stray piece's outline a grasp there needs clear, mm: the
/// fingers closing on it from its sides.
const STRAY_GRASP_MARGIN_MM: f64 = 4.0;

/// Whether a piece of `reach_mm` radius seen `d` mm (files, ranks) off the
/// centre of `sq`, with the grasp's margin around it, overlaps only `sq`
/// and squares empty on `board` (off the board counts as empty).
fn reaches_only_empty_squares(
    board: &Board,
    sq: shakmaty::Square,
    d: [f64; 2],
    square_mm: f64,
    reach_mm: f64,
) -> bool {
    let (f, r) = (u32::from(sq.file()) as f64, u32::from(sq.rank()) as f64);
    let aim = [(f + 0.5) * square_mm + d[0], (r + 0.5) * square_mm + d[1]];
    [[-1.0, -1.0], [1.0, -1.0], [-1.0, 1.0], [1.0, 1.0]]
        .iter()
        .all(|s| {
            let (x, y) = (aim[0] + s[0] * reach_mm, aim[1] + s[1] * reach_mm);
            let (fi, ri) = ((x / square_mm).floor(), (y / square_mm).floor());
            if !(0.0..8.0).contains(&fi) || !(0.0..8.0).contains(&ri) {
                return true;
            }
            let other = shakmaty::Square::from_coords(
                shakmaty::File::new(fi as u32),
                shakmaty::Rank::new(ri as u32),
            );
            other == sq || board.piece_at(other).is_none()
        })
}

impl RobotArm {
    pub fn new(scene: &Scene, calibration: RobotCalibration) -> RobotArm {
        let start = start_units(scene);
        let mut interpreter = Interpreter::new(Dialect::Lpt);
        interpreter.set_targets(&start);
        let mut layout = robot_layout(scene);
        if let Some(m) = calibration.robot_from_table {
            // The mounting as trained over the table's marks, not as drawn.
            layout.robot_from_table = m;
        }
        RobotArm {
            commands: CommandLayer::new(calibration, robot_gripper(scene), start),
            layout,
            graves: Graveyards::default(),
            interpreter,
            last_script: String::new(),
            seen_offsets_mm: Default::default(),
            body: robot_body(scene),
            last_clearances: Vec::new(),
            last_replanned: Vec::new(),
            first_plan_least_clearance_mm: None,
        }
    }

    /// Where the camera saw the pieces of `board` (offsets from their
    /// squares' centres, board frame, mm) for the next script's grasps.
    /// Offsets up to [`MAX_AIM_OFFSET_MM`] are aimed at; larger ones, up to
    /// [`MAX_STRAY_AIM_SQUARES`] of a square (a piece pushed onto a line),
    /// only where every other square the piece and the fingers around it
    /// overlap there is empty on `board`. The rest (and anything not finite) are left out.
    pub fn aim_at_seen(
        &mut self,
        board: &Board,
        offsets: impl IntoIterator<Item = (shakmaty::Square, [f64; 2])>,
    ) {
        let layout = &self.layout;
        let square_mm = layout.square_mm;
        self.seen_offsets_mm = offsets
            .into_iter()
            .filter(|(sq, d)| {
                let off = d[0].hypot(d[1]);
                let reach_mm = board.piece_at(*sq).map_or(square_mm / 2.0, |p| {
                    layout.diameter(p.role) / 2.0 + STRAY_GRASP_MARGIN_MM
                });
                d.iter().all(|v| v.is_finite())
                    && (off <= MAX_AIM_OFFSET_MM
                        || (off <= MAX_STRAY_AIM_SQUARES * square_mm
                            && reaches_only_empty_squares(board, *sq, *d, square_mm, reach_mm)))
            })
            .collect();
    }

    /// The script that plays `mv` on `board` (updates the graveyard bookkeeping).
    ///
    /// # Errors
    /// Planning or an unreachable pose.
    pub fn script_for(&mut self, board: &Board, mv: &shakmaty::Move) -> Result<String, ArmError> {
        let transfers = planner::transfers(board, mv, &mut self.graves)?;
        let seen = self.seen_offsets_mm.clone();
        let before = self.commands.clone();
        let mut script = self.script_for_transfers(&transfers)?;
        let obstacles = self.obstacles(board, &seen, &transfers);
        self.last_clearances = self.clearances(&obstacles, &transfers);
        // Where a grasp's descent passes a believed piece closer than the
        // margin, fingers opened less wide may pass it wider.
        let narrower = self.narrower_openings(&obstacles, &transfers, &seen);
        self.last_replanned.clear();
        self.first_plan_least_clearance_mm = None;
        if !narrower.is_empty() {
            let mut said: Vec<String> = narrower
                .iter()
                .map(|(step, m)| {
                    let t = &transfers[step / planner::STEPS_PER_TRANSFER];
                    format!(
                        "step {step}: fingers opened {m:.0} mm wider than the piece on {}",
                        t.from
                    )
                })
                .collect();
            said.sort();
            let ran = self.commands.clone();
            self.commands = before;
            self.commands.open_margins = narrower;
            self.seen_offsets_mm = seen;
            let again = self.script_for_transfers(&transfers);
            self.commands.open_margins.clear();
            let least =
                |c: &[StepClearance]| c.iter().map(|c| c.clearance_mm).fold(f64::MAX, f64::min);
            let first = std::mem::take(&mut self.last_clearances);
            self.first_plan_least_clearance_mm = Some(least(&first));
            match again {
                // The narrower fingers only where the whole move then clears wider.
                Ok(s) if least(&self.clearances(&obstacles, &transfers)) > least(&first) => {
                    script = s;
                    self.last_clearances = self.clearances(&obstacles, &transfers);
                    self.last_replanned = said;
                }
                _ => {
                    self.commands = ran;
                    self.last_clearances = first;
                }
            }
        }
        Ok(script)
    }

    /// The pieces robot control believes stand on the board during each
    /// transfer: `board` before the move at the seen offsets, updated
    /// transfer by transfer; the piece a transfer moves is in the gripper,
    /// not in the way. Table-fixed places (graveyards, reserve) hold no
    /// obstacles here.
    fn obstacles(
        &self,
        board: &Board,
        seen: &std::collections::HashMap<shakmaty::Square, [f64; 2]>,
        transfers: &[planner::Transfer],
    ) -> Vec<Vec<Obstacle>> {
        let cal = &self.commands.calibration;
        let layout = &self.layout;
        let standing = |sq: shakmaty::Square, role: shakmaty::Role, offset: [f64; 2]| {
            let c = layout.board_point(planner::Place::Square(sq));
            Obstacle {
                centre_mm: cal.robot_point([c[0] + offset[0], c[1] + offset[1]]),
                diameter_mm: layout.diameter(role),
                height_mm: layout.height(role),
                label: sq.to_string(),
            }
        };
        let mut believed: Vec<(shakmaty::Square, Obstacle)> = board
            .iter()
            .map(|(sq, p)| {
                let role = self.graves.physical(board, sq).map_or(p.role, |q| q.role);
                (
                    sq,
                    standing(sq, role, seen.get(&sq).copied().unwrap_or([0.0; 2])),
                )
            })
            .collect();
        let mut out = Vec::with_capacity(transfers.len());
        for t in transfers {
            out.push(
                believed
                    .iter()
                    .filter(|(s, _)| t.from != planner::Place::Square(*s))
                    .map(|(_, o)| o.clone())
                    .collect(),
            );
            if let planner::Place::Square(from) = t.from {
                believed.retain(|(s, _)| *s != from);
            }
            if let planner::Place::Square(to) = t.to {
                believed.push((to, standing(to, t.role, [0.0; 2])));
            }
        }
        out
    }

    /// The arm as robot control believes it stands at servo units reached
    /// from `from` (each servo's map of the direction it moved in), holding
    /// `carried`.
    fn arm_state(&self, units: &[i32; 5], from: &[i32; 5], carried: Option<Carried>) -> ArmState {
        let cal = &self.commands.calibration;
        let map = |i: usize| {
            if units[i] < from[i] {
                cal.maps_down.get(i).unwrap_or(&cal.maps[i])
            } else {
                &cal.maps[i]
            }
        };
        ArmState {
            joints_deg: std::array::from_fn(|i| map(i).angle_deg(units[i] as f64)),
            opening_mm: self.commands.opening_mm(units[4]),
            carried,
        }
    }

    /// The last script's trace as poses: each entry's units, reached from
    /// the entry before.
    fn traced_states(&self) -> Vec<(usize, ArmState)> {
        let trace = &self.commands.trace;
        trace
            .iter()
            .enumerate()
            .map(|(i, (step, units))| {
                let from = if i > 0 { &trace[i - 1].1 } else { units };
                (*step, self.arm_state(units, from, None))
            })
            .collect()
    }

    fn carried(&self, t: &planner::Transfer) -> Carried {
        Carried {
            diameter_mm: self.layout.diameter(t.role),
            height_mm: self.layout.height(t.role),
            grip_below_top_mm: self.layout.grip_below_top_mm,
        }
    }

    /// The smallest clearance of each step of the last script that moves the
    /// arm, swept against `obstacles` (per transfer).
    fn clearances(
        &self,
        obstacles: &[Vec<Obstacle>],
        transfers: &[planner::Transfer],
    ) -> Vec<StepClearance> {
        let arm = self.commands.arm();
        let states = self.traced_states();
        let mut out: Vec<StepClearance> = Vec::new();
        for w in states.windows(2) {
            let step = w[1].0;
            let k = step / planner::STEPS_PER_TRANSFER;
            let (Some(t), Some(obstacles)) = (transfers.get(k), obstacles.get(k)) else {
                break;
            };
            let (purpose, holding) = planner::step_purpose(t, step % planner::STEPS_PER_TRANSFER);
            let carried = holding.then(|| self.carried(t));
            let near = clearance::sweep(
                arm,
                &self.body,
                &ArmState { carried, ..w[0].1 },
                &ArmState { carried, ..w[1].1 },
                obstacles,
            );
            let Some(near) = near else {
                continue;
            };
            match out.last_mut() {
                Some(last) if last.step == step => {
                    if near.clearance_mm < last.clearance_mm {
                        last.clearance_mm = near.clearance_mm;
                        last.part = near.part.to_string();
                        last.nearest = near.obstacle;
                    }
                }
                _ => out.push(StepClearance {
                    step,
                    purpose,
                    clearance_mm: near.clearance_mm,
                    part: near.part.to_string(),
                    nearest: near.obstacle,
                }),
            }
        }
        out
    }

    /// Fingers opened less wide for the grasps whose descent passes a
    /// believed piece closer than [`MIN_CLEARANCE_MM`], around a piece the
    /// camera located (so the aim's error is the arm's, not the person's
    /// scatter): down to 7 mm wider than the piece, 3.5 mm each side, where
    /// the bottom pose then clears the pieces at least 0.5 mm wider. Keyed by
    /// the transfer's `Open` step. (Another approach angle was tried too: in
    /// the twin it knocked pieces the robot's model said it cleared wider —
    /// the model is of the arm as calibrated, not as built — so it is not.)
    fn narrower_openings(
        &self,
        obstacles: &[Vec<Obstacle>],
        transfers: &[planner::Transfer],
        seen: &std::collections::HashMap<shakmaty::Square, [f64; 2]>,
    ) -> std::collections::HashMap<usize, f64> {
        let arm = self.commands.arm();
        let states = self.traced_states();
        let default_margin = self.commands.gripper.open_margin_mm;
        let mut margins = std::collections::HashMap::new();
        for (k, t) in transfers.iter().enumerate() {
            let located = matches!(t.from, planner::Place::Square(sq) if seen.contains_key(&sq));
            let open = k * planner::STEPS_PER_TRANSFER;
            let (descent, closed) = (open + 2, open + 3);
            let tight = self
                .last_clearances
                .iter()
                .any(|c| (descent..=closed).contains(&c.step) && c.clearance_mm < MIN_CLEARANCE_MM);
            if !located || !tight {
                continue;
            }
            // The bottom pose as planned: the descent's last move.
            let Some(&(_, planned)) = states.iter().rev().find(|(s, _)| *s == descent) else {
                continue;
            };
            let d = self.layout.diameter(t.role);
            let score = |margin: f64| {
                let s = ArmState {
                    opening_mm: self.commands.gripper.open_mm.min(d + margin),
                    ..planned
                };
                clearance::clearance(arm, &self.body, &s, &obstacles[k])
                    .map_or(f64::MAX, |n| n.clearance_mm)
            };
            let mut best = (score(default_margin) + 0.5, None);
            for margin in [8.0, 7.0] {
                let c = score(margin);
                if margin < default_margin && c > best.0 {
                    best = (c, Some(margin));
                }
            }
            if let (_, Some(margin)) = best {
                margins.insert(open, margin);
            }
        }
        margins
    }

    /// Books a move somebody else played on the board (the human's, seen by
    /// vision), so the graveyard slots it filled or emptied are known.
    pub fn note_other_move(&mut self, board: &Board, mv: &shakmaty::Move) {
        let _ = planner::transfers(board, mv, &mut self.graves);
    }

    /// The script for explicit transfers.
    ///
    /// # Errors
    /// An unreachable pose.
    pub fn script_for_transfers(
        &mut self,
        transfers: &[planner::Transfer],
    ) -> Result<String, ArmError> {
        let cal = self.commands.calibration.clone();
        let seen = std::mem::take(&mut self.seen_offsets_mm);
        let steps = planner::steps(transfers, &self.layout, &|p| cal.robot_point(p), &|sq| {
            seen.get(&sq).copied()
        });
        let mut script = self.commands.preamble();
        script.push_str(&self.commands.script(&steps)?);
        Ok(script)
    }

    /// Plays `mv` through a driver.
    ///
    /// # Errors
    /// Planning, an unreachable pose, or a script/driver error.
    pub fn play(
        &mut self,
        board: &Board,
        mv: &shakmaty::Move,
        driver: &mut dyn crate::robot::driver::ServoDriver,
    ) -> Result<(), ArmError> {
        let script = self.script_for(board, mv)?;
        self.interpreter.run(&script, driver)?;
        self.last_script = script;
        Ok(())
    }

    /// Runs a script on the twin.
    ///
    /// # Errors
    /// A script or driver error.
    pub fn run_on(&mut self, world: &mut World, script: &str) -> Result<(), ArmError> {
        let mut d = SimDriver::new(world);
        self.interpreter.run(script, &mut d)?;
        Ok(())
    }
}

// ── Games in the twin ───────────────────────────────────────────────────

use crate::game::{GameConfig, GameError, HumanSpec, Report};
use crate::sim::person::{PersonPlan, SimPerson};
use crate::sim::table::{TwinFaults, TwinTable};

/// Where the game starts and what has been played (a replay's start, a
/// resumed game's start and moves, or the standard start).
fn game_so_far(cfg: &GameConfig) -> (shakmaty::Chess, Vec<shakmaty::Move>) {
    match (&cfg.replay, &cfg.resume) {
        (Some((s, _, _)), _) => (s.clone(), Vec::new()),
        (None, Some((s, m))) => (s.clone(), m.clone()),
        (None, None) => (shakmaty::Chess::default(), Vec::new()),
    }
}

/// The twin's table for a game: the world set up as the game stands, its
/// camera, and the simulated person across the board — who plays the
/// `human` spec (a replay's moves when replaying) with the fault plan of
/// the config's `illegal_at` / `linger`; the twin stages `intrude` and
/// `bump` itself. The loop is told none of it.
///
/// # Errors
/// No graphics adapter, or the person's engine cannot start.
pub fn twin_table(cfg: &GameConfig) -> Result<TwinTable, GameError> {
    let camera = Camera::new(&cfg.scene, cfg.seed).map_err(RigError::from)?;
    twin_table_with(cfg, camera)
}

/// [`twin_table`] with the scene's camera (of the game's seed), as a new one.
///
/// # Errors
/// As [`twin_table`].
pub fn twin_table_with(cfg: &GameConfig, camera: Camera) -> Result<TwinTable, GameError> {
    use shakmaty::Position;
    let (start, moves) = game_so_far(cfg);
    let mut now = start.clone();
    for m in &moves {
        now.play_unchecked(*m);
    }
    let spec = match &cfg.replay {
        Some((_, all, _)) => HumanSpec::Pgn(all.clone()),
        None => cfg.human.clone(),
    };
    let plan = PersonPlan {
        illegal_at: cfg.illegal_at,
        linger: cfg.linger,
        ..PersonPlan::default()
    };
    let person = SimPerson::new(spec, !cfg.robot_color, start, &moves, plan, cfg.seed)?;
    let mut table = TwinTable::new(
        World::new(&cfg.scene, now.board(), cfg.seed),
        camera,
        Some(person),
    );
    table.faults = TwinFaults {
        intrude: cfg.intrude,
        bump: cfg.bump,
    };
    Ok(table)
}

/// The name the records give the twin's person.
pub fn person_name(cfg: &GameConfig, table: &TwinTable) -> String {
    if cfg.replay.is_some() {
        return "human (replaying)".into();
    }
    table
        .person
        .as_ref()
        .map_or_else(|| "nobody".into(), |p| p.name())
}

/// Plays one game in the twin: calibrates vision and the robot there,
/// builds the twin's table and plays on it (see [`crate::game::play_on`]).
///
/// # Errors
/// Set-up failures (no graphics adapter, engines that cannot start, an unwritable out dir).
pub fn play_twin(cfg: &GameConfig) -> Result<Report, GameError> {
    let scene = &cfg.scene;
    let t_cal = std::time::Instant::now();
    let mut camera = Camera::new(scene, cfg.seed).map_err(RigError::from)?;
    let vision_cal = calibrate_vision_with(&mut camera, scene, cfg.seed)?;
    let robot_cal = calibrate_robot(scene, cfg.seed)?;
    let calibration_s = t_cal.elapsed().as_secs_f64();
    let table = twin_table_with(cfg, camera)?;
    let mut cfg = cfg.clone();
    cfg.opponent_name = person_name(&cfg, &table);
    crate::game::play_on(&cfg, Box::new(table), vision_cal, robot_cal, calibration_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stray_piece_is_aimed_at_only_where_its_neighbours_are_empty() {
        // A pawn on d5 pushed 15 mm towards d6 (30 mm squares, 18 mm pawn).
        let board: Board = "8/8/2n5/3p4/8/8/8/8".parse().unwrap();
        let d5 = shakmaty::Square::D5;
        assert!(reaches_only_empty_squares(
            &board,
            d5,
            [-1.0, 15.0],
            30.0,
            13.0
        ));
        // Towards the knight on c6: its square would be reached into.
        assert!(!reaches_only_empty_squares(
            &board,
            d5,
            [-12.0, 12.0],
            30.0,
            13.0
        ));
        // Off the board's edge counts as empty.
        let edge: Board = "8/8/8/8/8/8/8/7P".parse().unwrap();
        assert!(reaches_only_empty_squares(
            &edge,
            shakmaty::Square::H1,
            [14.0, -14.0],
            30.0,
            13.0
        ));
    }
}
