//! The GUI's workbench: everything the page can do, without HTTP. One
//! worker thread owns it (the world, the camera and the engines stay on that
//! thread); the server sends it [`Action`]s and reads what it publishes in
//! [`Live`].
//!
//! Two stages, as at a real table:
//! - **Game**: the pieces are set up and a game goes on (stepped, or played
//!   ply after ply while "playing"); vision calibration is done here, on a
//!   frame of a known position.
//! - **Bench**: the board is cleared for robot calibration; the servos are
//!   jogged by hand (the Robix teach mode), the instruments read lengths and
//!   angles, the four corner squares are trained.
//!
//! Boundaries hold as in `play`: vision calibrates from pixels and the
//! person's clicks, robot calibration from its instruments' readings and the
//! trained units; the arm's state shown is what the controller was told
//! (telemetry) and what the calibration makes of it.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use image::RgbImage;
use serde::{Deserialize, Serialize};

use shakmaty::{Board, Color, Position, Square};

use crate::engine::EngineSpec;
use crate::game::seams::{ControllerPort, Table};
use crate::game::{Game, GameConfig};
use crate::render::Camera;
use crate::rig;
use crate::robot::calibration::{
    self as robot_cal, CalibrationPlan, RobotCalibration, ServoMap, CORNERS,
};
use crate::robot::driver::ServoDriver;
use crate::robot::kinematics::IkResult;
use crate::robot::nominal;
use crate::robot::telemetry::{SetPoints, Tracked};
use crate::scene::Scene;
use crate::sim::table::TwinTable;
use crate::sim::World;
use crate::vision::calibration::{self as vision_cal, ClickSample, VisionCalibration};
use crate::vision::classify::{Class, Classifier};
use crate::vision::{overlay, Vision};

/// Jog steps, units: fine and coarse (the teach mode's two speeds).
pub const FINE_STEP_UNITS: i32 = 5;
pub const COARSE_STEP_UNITS: i32 = 50;
/// Plies a GUI game may last.
const MAX_PLIES: usize = 400;

/// What the page asks for. JSON: `{"action": "robot-jog", "servo": 2, "delta": 5}`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "action", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Action {
    /// Sets the pieces up and starts a new game (paused).
    NewGame {
        /// Engine SPEC of the robot (`builtin`, `uci:/usr/games/stockfish`, ...).
        robot_engine: String,
        /// `white` or `black`.
        robot_color: String,
        /// The simulated person: `engine:SPEC`, `random` or `pgn:FILE[#N]`
        /// (default `engine:builtin:depth=2`).
        #[serde(default)]
        human: Option<String>,
    },
    Play,
    Pause,
    /// Plays one ply.
    Step,
    /// At the next human ply the person first makes a move no rule allows.
    StageIllegalMove,
    /// Takes the calibration frame (of the position on the board).
    VisionFrame,
    /// A colour sample: the class the pixel at (x, y) of the calibration frame shows.
    VisionSample {
        class: Class,
        x: u32,
        y: u32,
    },
    VisionUndo,
    VisionClear,
    /// Calibrates from the clicked samples.
    VisionRecompute,
    /// Calibrates from the frame alone (the automatic procedure).
    VisionAuto,
    /// Saves the recomputed calibration (as `name` in the GUI's out folder) and puts it to use.
    VisionSave {
        name: String,
    },
    /// Clears the board for robot calibration.
    RobotClearBoard,
    /// Moves servo 1–5 by `delta` units.
    RobotJog {
        servo: usize,
        delta: i32,
    },
    RobotGripper {
        open: bool,
    },
    RobotPark,
    /// Moves the arm near corner square `corner` (0–3: a1, h1, h8, a8) by the drawings.
    RobotGoNear {
        corner: usize,
    },
    /// Records the arm's pose as over the centre of corner square `corner`.
    RobotRecordCorner {
        corner: usize,
    },
    /// The ruler: segment lengths.
    RobotMeasureLengths,
    /// The protractor: every servo's angle map, up and down.
    RobotMeasureMaps,
    /// Fits the calibration from the parts and shows its reach map.
    RobotCompute,
    /// Saves the computed calibration (as `name` in the GUI's out folder) and puts it to use.
    RobotSave {
        name: String,
    },
    /// The person's answer to "which piece?" (`q`, `r`, `b`, `n`); handled
    /// at once by the server, as the game waits for it.
    Promotion {
        piece: char,
    },
}

/// Something the page should tell the user.
#[derive(Debug, Clone, Serialize)]
pub struct Event {
    pub seq: u64,
    /// `info`, `fault`, `redo` or `error`.
    pub level: &'static str,
    pub message: String,
}

/// What the worker publishes for the server: the latest images (live frame
/// and its vision layers, the calibration frame and its layers) and the state.
pub struct Live {
    /// Reads the frames the workbench takes itself (a game hands its frames
    /// over already read); same calibration as the game's.
    vision: Vision,
    images: Vec<(&'static str, u64, RgbImage)>,
    png: Vec<(&'static str, u64, Arc<Vec<u8>>)>,
    /// What vision made of the last live frame.
    reading: Option<ReadingView>,
    /// Telemetry taken with the last live frame during a ply, and the up
    /// maps that turn it into angles (the calibration in use).
    units: Option<[f64; 5]>,
    maps: Vec<crate::robot::calibration::ServoMap>,
    state: Option<PageState>,
    version: u64,
    /// What the person at a real board is told (`--opponent gui`).
    pub(super) desk: super::person::DeskView,
    /// Where the page's answer to the promotion question goes.
    pub(super) answer: Option<std::sync::mpsc::Sender<shakmaty::Role>>,
}

impl Live {
    fn new(vision: Vision) -> Live {
        Live {
            vision,
            images: Vec::new(),
            png: Vec::new(),
            reading: None,
            units: None,
            maps: Vec::new(),
            state: None,
            version: 0,
            desk: Default::default(),
            answer: None,
        }
    }

    /// The page's answer to the promotion question.
    ///
    /// # Errors
    /// No question is waiting.
    pub fn answer_promotion(&mut self, piece: char) -> Result<String, String> {
        let role = match piece.to_ascii_lowercase() {
            'q' => shakmaty::Role::Queen,
            'r' => shakmaty::Role::Rook,
            'b' => shakmaty::Role::Bishop,
            'n' => shakmaty::Role::Knight,
            other => return Err(format!("piece {other:?}: expected q, r, b or n")),
        };
        if self.desk.question.is_none() {
            return Err("no question is waiting for an answer".into());
        }
        let tx = self.answer.as_ref().ok_or("no person at a real board")?;
        tx.send(role)
            .map_err(|_| "the game is no longer waiting".to_string())?;
        Ok(format!("{role:?} it is"))
    }

    fn put(&mut self, name: &'static str, img: RgbImage) {
        self.version += 1;
        let v = self.version;
        match self.images.iter_mut().find(|e| e.0 == name) {
            Some(e) => {
                e.1 = v;
                e.2 = img;
            }
            None => self.images.push((name, v, img)),
        }
    }

    /// A new live frame, read with the workbench's own vision: stored with
    /// its classification map (the paper's Figure 3) and the detected grid
    /// and occupancy (Figure 4).
    pub fn show_frame(&mut self, frame: &RgbImage) {
        let reading = self.vision.analyse(frame);
        let classes = self.vision.class_map(frame).to_image();
        self.show_read(frame, reading.as_ref(), classes);
    }

    /// A frame a game took, as the game read it (not read again), with the
    /// controller's telemetry of that moment.
    pub fn show_seen(&mut self, seen: &crate::game::Seen<'_>) {
        self.show_read(seen.frame, seen.reading, seen.classes.to_image());
        self.units = Some(seen.commanded_units);
    }

    fn show_read(
        &mut self,
        frame: &RgbImage,
        reading: Result<&crate::vision::Reading, &crate::vision::VisionError>,
        classes: RgbImage,
    ) {
        match reading {
            Ok(r) => {
                let corners: Vec<[f64; 2]> = r.corners.iter().map(|p| [p.x, p.y]).collect();
                let grid: Vec<[f64; 2]> = [[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [0.0, 8.0]]
                    .iter()
                    .map(|p| r.homography.apply(*p))
                    .collect();
                self.reading = Some(ReadingView {
                    ok: true,
                    frame_corners_px: corners,
                    grid_corners_px: grid,
                    occupancy: Some(r.occupancy.field()),
                    occluded: r.occluded,
                    error: None,
                });
                let annotated = overlay::annotate(frame, r, self.vision.calibration.frame_ratio);
                self.put("overlay", annotated);
            }
            Err(e) => {
                self.reading = Some(ReadingView {
                    ok: false,
                    frame_corners_px: Vec::new(),
                    grid_corners_px: Vec::new(),
                    occupancy: None,
                    occluded: false,
                    error: Some(e.to_string()),
                });
                self.put("overlay", frame.clone());
            }
        }
        self.put("classes", classes);
        self.put("frame", frame.clone());
    }

    /// The PNG of an image (encoded once per version).
    pub fn png(&mut self, name: &str) -> Option<Arc<Vec<u8>>> {
        let (n, v, img) = self.images.iter().find(|e| e.0 == name)?;
        if let Some(p) = self.png.iter().find(|p| p.0 == *n && p.1 == *v) {
            return Some(p.2.clone());
        }
        let mut bytes = Vec::new();
        img.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .ok()?;
        let bytes = Arc::new(bytes);
        self.png.retain(|p| p.0 != *n);
        self.png.push((n, *v, bytes.clone()));
        Some(bytes)
    }

    /// The state the page polls: the worker's last state plus the images'
    /// versions and the live reading (both change during a ply); `None`
    /// before the workbench first published.
    pub fn state(&self) -> Option<PageState> {
        let mut s = self.state.clone()?;
        s.images = self.images.iter().map(|(n, v, _)| (*n, *v)).collect();
        s.reading = self.reading.clone();
        s.desk = self.desk.clone();
        if let Some(units) = self.units {
            for (i, servo) in s.arm.servos.iter_mut().enumerate().take(5) {
                servo.units = units[i].round() as i32;
                if let Some(map) = self.maps.get(i) {
                    servo.angle_deg = map.angle_deg(units[i]);
                }
            }
        }
        Some(s)
    }
}

/// Everything the page shows (`GET /api/state`).
#[derive(Debug, Clone, Serialize)]
pub struct PageState {
    pub scene: String,
    /// The folder saves go to.
    pub out: String,
    /// Engine programs the page may name (`--engine-allow`).
    pub engines_allowed: Vec<String>,
    /// `game` (pieces set up) or `bench` (board cleared).
    pub stage: &'static str,
    pub game: Option<GameView>,
    pub arm: ArmView,
    pub vision: VisionView,
    pub robot: RobotView,
    pub events: Vec<Event>,
    /// Image name → version (changes when the image does).
    pub images: BTreeMap<&'static str, u64>,
    /// What vision made of the last live frame.
    pub reading: Option<ReadingView>,
    /// What the person at a real board is told, and the question waiting.
    pub desk: super::person::DeskView,
}

#[derive(Debug, Clone, Serialize)]
pub struct GameView {
    pub fen: String,
    /// a1, b1, …, h8: the piece letter (FEN) or null.
    pub board: Vec<Option<String>>,
    pub turn: &'static str,
    pub robot_color: &'static str,
    pub robot_engine: String,
    pub human: String,
    pub white: String,
    pub black: String,
    pub moves: Vec<crate::game::PlyRecord>,
    pub last_move: Option<LastMove>,
    pub termination: Option<String>,
    pub result: String,
    pub playing: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct LastMove {
    pub from: Option<String>,
    pub to: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct ArmView {
    pub servos: Vec<ServoView>,
    pub grasp_point: Option<GraspView>,
    pub fine_step_units: i32,
    pub coarse_step_units: i32,
}

#[derive(Debug, Clone, Serialize)]
pub struct ServoView {
    pub servo: usize,
    /// Commanded set-point, Robix units.
    pub units: i32,
    /// The calibration's angle for it.
    pub angle_deg: f64,
    pub min_units: i32,
    pub max_units: i32,
}

/// Where the calibration in use puts the grasp point.
#[derive(Debug, Clone, Serialize)]
pub struct GraspView {
    /// Board frame x, y and height above the board, mm.
    pub board_mm: [f64; 3],
    pub square: Option<String>,
    pub from_centre_mm: Option<[f64; 2]>,
}

#[derive(Debug, Clone, Serialize)]
pub struct VisionView {
    pub has_frame: bool,
    pub samples: Vec<ClickSample>,
    pub candidate: bool,
    pub classes: Vec<ClassView>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ClassView {
    pub class: Class,
    pub rgb: [u8; 3],
}

#[derive(Debug, Clone, Serialize)]
pub struct RobotView {
    pub lengths_mm: Option<[f64; 5]>,
    pub maps_measured: bool,
    pub corners: Vec<CornerView>,
    pub candidate: bool,
    pub reach_of: &'static str,
    pub reach: Vec<SquareReach>,
}

#[derive(Debug, Clone, Serialize)]
pub struct CornerView {
    pub square: String,
    pub units: Option<[i32; 4]>,
}

/// What vision made of a live frame.
#[derive(Debug, Clone, Serialize)]
pub struct ReadingView {
    pub ok: bool,
    pub frame_corners_px: Vec<[f64; 2]>,
    pub grid_corners_px: Vec<[f64; 2]>,
    pub occupancy: Option<String>,
    pub occluded: bool,
    pub error: Option<String>,
}

enum Stage {
    Game(Box<Game>),
    /// The board cleared for robot calibration.
    Bench(Box<TwinTable>, Box<SetPoints>),
}

#[derive(Default)]
struct VisionSession {
    frame: Option<RgbImage>,
    layout: Board,
    clicks: Vec<ClickSample>,
    candidate: Option<VisionCalibration>,
}

#[derive(Default)]
struct RobotSession {
    lengths_mm: Option<[f64; 5]>,
    maps: Option<(Vec<ServoMap>, Vec<ServoMap>)>,
    corners: [Option<[i32; 4]>; 4],
    candidate: Option<RobotCalibration>,
}

/// Settings of a GUI session.
#[derive(Debug, Clone)]
pub struct WorkbenchConfig {
    pub scene: Scene,
    pub scene_path: String,
    pub seed: u64,
    /// Where games write `game.pgn` and `report.json`.
    pub out: PathBuf,
    /// Calibrations to start with (else calibrated in the twin at start).
    pub vision: Option<VisionCalibration>,
    pub robot: Option<RobotCalibration>,
    /// The engine programs and PGN files the page may name.
    pub allowed: Allowed,
    /// A real table (camera and port) with the person playing through the
    /// page; `None`: the twin with its simulated person.
    pub real: Option<RealTable>,
}

/// The real table the GUI plays on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RealTable {
    pub camera: crate::hw::camera::CameraSpec,
    pub port: crate::hw::port::PortSpec,
}

/// What the page may make this process run or read, given on the command
/// line (`--engine-allow PATH…`, `--pgn-allow PATH…`): a page names an
/// engine program or a PGN file only from these lists (the built-in engine
/// and the random person need none).
#[derive(Debug, Clone, Default)]
pub struct Allowed {
    engines: Vec<PathBuf>,
    pgn_files: Vec<PathBuf>,
}

impl Allowed {
    /// The lists, each path resolved (links followed) so a page cannot name
    /// another program through a link or `..`.
    ///
    /// # Errors
    /// A path that does not exist.
    pub fn new(engines: &[PathBuf], pgn_files: &[PathBuf]) -> Result<Allowed, String> {
        let resolve = |flag: &str, ps: &[PathBuf]| -> Result<Vec<PathBuf>, String> {
            ps.iter()
                .map(|p| {
                    p.canonicalize()
                        .map_err(|e| format!("{flag} {}: {e}", p.display()))
                })
                .collect()
        };
        Ok(Allowed {
            engines: resolve("--engine-allow", engines)?,
            pgn_files: resolve("--pgn-allow", pgn_files)?,
        })
    }

    fn listed(list: &[PathBuf], p: &std::path::Path) -> bool {
        p.canonicalize().is_ok_and(|c| list.contains(&c))
    }

    /// Refuses an engine program not on the list.
    fn engine(&self, spec: &EngineSpec) -> Result<(), String> {
        let path = match spec {
            EngineSpec::Builtin(_) => return Ok(()),
            EngineSpec::Uci { path, .. } | EngineSpec::Cecp { path, .. } => path,
        };
        if Allowed::listed(&self.engines, path) {
            return Ok(());
        }
        Err(format!(
            "engine {} is not allowed: start the GUI with --engine-allow {} to offer it",
            path.display(),
            path.display()
        ))
    }

    /// Refuses a simulated person whose engine or PGN file is not on the lists.
    fn human(&self, human: &str) -> Result<(), String> {
        if let Some(e) = human.strip_prefix("engine:") {
            let spec: EngineSpec = e
                .parse()
                .map_err(|e: crate::engine::EngineError| e.to_string())?;
            return self.engine(&spec);
        }
        if let Some(spec) = human.strip_prefix("pgn:") {
            let file = spec.rsplit_once('#').map_or(spec, |(f, _)| f);
            if !Allowed::listed(&self.pgn_files, std::path::Path::new(file)) {
                return Err(format!(
                    "PGN file {file} is not allowed: start the GUI with --pgn-allow {file} to offer it"
                ));
            }
        }
        Ok(())
    }

    /// The engine programs offered (for the page).
    pub fn engines(&self) -> &[PathBuf] {
        &self.engines
    }
}

/// The file a save action names: a plain file name (letters, digits, `-`,
/// `_`, `.`; ending in `.toml`; no folders) inside the GUI's out folder.
fn save_target(out: &std::path::Path, name: &str) -> Result<PathBuf, String> {
    let name = name.trim();
    let plain = !name.is_empty()
        && name.len() <= 64
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if !plain || !name.ends_with(".toml") || name == ".toml" {
        return Err(format!(
            "save as {name:?}: give a plain file name ending in .toml (letters, digits, - _ .; no folders); it is saved in {}",
            out.display()
        ));
    }
    Ok(out.join(name))
}

/// The GUI's state and everything it can do.
pub struct Workbench {
    cfg: WorkbenchConfig,
    plan: CalibrationPlan,
    stage: Stage,
    vision_cal: VisionCalibration,
    robot_cal: RobotCalibration,
    vision: VisionSession,
    robot: RobotSession,
    playing: bool,
    robot_engine: String,
    robot_color: Color,
    human: String,
    faults_seen: usize,
    events: Vec<Event>,
    seq: u64,
    live: Arc<Mutex<Live>>,
}

/// Why the workbench could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error(transparent)]
    Rig(#[from] rig::RigError),
    #[error(transparent)]
    Robot(#[from] robot_cal::RobotCalibrationError),
    /// The first game could not be set up (an engine that cannot start, an unwritable out dir).
    #[error("{0}")]
    Setup(String),
}

/// The simulated person of a new game unless the page says otherwise.
pub const DEFAULT_HUMAN: &str = "engine:builtin:depth=2";

pub(super) fn lock(live: &Mutex<Live>) -> std::sync::MutexGuard<'_, Live> {
    // A panic while holding the lock leaves images, never broken invariants.
    live.lock().unwrap_or_else(|e| e.into_inner())
}

impl Workbench {
    /// Calibrates what was not given (in the twin, as `play` does) and sets a game up.
    ///
    /// # Errors
    /// No graphics adapter, a calibration that failed, engines that cannot start.
    pub fn new(cfg: WorkbenchConfig) -> Result<Workbench, StartError> {
        let scene = &cfg.scene;
        let mut events = Vec::new();
        let vision_cal = match &cfg.vision {
            Some(v) => v.clone(),
            None => {
                events.push("vision calibrated automatically on a twin frame of the start position (the Vision tab redoes it by hand)");
                rig::calibrate_vision(scene, cfg.seed)?
            }
        };
        let robot_cal = match &cfg.robot {
            Some(r) => r.clone(),
            None => {
                events.push("robot calibrated automatically with the twin's instruments (the Robot tab redoes it by hand)");
                rig::calibrate_robot(scene, cfg.seed)?
            }
        };
        let live = Arc::new(Mutex::new(Live::new(Vision::new(vision_cal.clone()))));
        let game = game_for(
            &cfg,
            &vision_cal,
            &robot_cal,
            &live,
            "builtin",
            Color::Black,
            DEFAULT_HUMAN,
        )
        .map_err(StartError::Setup)?;
        let mut wb = Workbench {
            plan: rig::robot_plan(&cfg.scene),
            stage: Stage::Game(Box::new(game)),
            vision_cal,
            robot_cal,
            vision: VisionSession::default(),
            robot: RobotSession::default(),
            playing: false,
            robot_engine: "builtin".into(),
            robot_color: Color::Black,
            human: DEFAULT_HUMAN.into(),
            faults_seen: 0,
            events: Vec::new(),
            seq: 0,
            live,
            cfg,
        };
        for e in events {
            wb.event("info", e.to_string());
        }
        wb.look();
        wb.publish();
        Ok(wb)
    }

    /// Where the worker publishes images and state.
    pub fn live(&self) -> Arc<Mutex<Live>> {
        self.live.clone()
    }

    /// Whether the worker should play the next ply without being asked.
    pub fn wants_to_play(&self) -> bool {
        self.playing
    }

    fn event(&mut self, level: &'static str, message: String) {
        self.seq += 1;
        self.events.push(Event {
            seq: self.seq,
            level,
            message,
        });
        if self.events.len() > 200 {
            self.events.remove(0);
        }
    }

    fn table(&mut self) -> &mut dyn Table {
        match &mut self.stage {
            Stage::Game(g) => g.table(),
            Stage::Bench(t, _) => t.as_mut(),
        }
    }

    /// The set-point the host last sent to a servo (0-based): host-side
    /// telemetry, as over any controller port.
    fn set_point(&self, servo: usize) -> f64 {
        match &self.stage {
            Stage::Game(g) => g.set_points().target(servo),
            Stage::Bench(_, sp) => sp.target(servo),
        }
    }

    /// Runs `f` with the controller port, the host's telemetry following.
    fn with_port<R>(&mut self, f: impl FnOnce(&mut dyn ServoDriver) -> R) -> R {
        match &mut self.stage {
            Stage::Game(g) => g.with_port(f),
            Stage::Bench(t, sp) => {
                let mut port = t.port();
                let mut tracked = Tracked {
                    inner: port.as_mut(),
                    set_points: sp,
                };
                f(&mut tracked)
            }
        }
    }

    /// Takes a live frame and publishes it.
    fn look(&mut self) {
        let [w, h] = self.cfg.scene.camera.resolution;
        let mut frame = RgbImage::new(w, h);
        match self.table().capture(&mut frame) {
            Ok(()) => lock(&self.live).show_frame(&frame),
            Err(e) => self.event("error", format!("camera: {e}")),
        }
    }

    fn new_game(&mut self, engine: &str, color: Color, human: &str) -> Result<(), String> {
        let game = game_for(
            &self.cfg,
            &self.vision_cal,
            &self.robot_cal,
            &self.live,
            engine,
            color,
            human,
        )?;
        self.stage = Stage::Game(Box::new(game));
        self.robot_engine = engine.to_string();
        self.robot_color = color;
        self.human = human.to_string();
        self.playing = false;
        self.faults_seen = 0;
        self.look();
        Ok(())
    }

    /// Does what the page asked; `Err` is a message for the page.
    pub fn act(&mut self, action: Action) -> Result<String, String> {
        let r = self.dispatch(action);
        match &r {
            Ok(m) if !m.is_empty() => self.event("info", m.clone()),
            Err(e) => self.event("error", e.clone()),
            _ => {}
        }
        self.publish();
        r
    }

    fn dispatch(&mut self, action: Action) -> Result<String, String> {
        match action {
            Action::NewGame {
                robot_engine,
                robot_color,
                human,
            } => {
                let color = match robot_color.as_str() {
                    "white" => Color::White,
                    "black" => Color::Black,
                    other => {
                        return Err(format!("robot colour {other:?}: expected white or black"))
                    }
                };
                let human = human
                    .filter(|h| !h.trim().is_empty())
                    .unwrap_or_else(|| DEFAULT_HUMAN.into());
                let engine: EngineSpec =
                    robot_engine
                        .trim()
                        .parse()
                        .map_err(|e: crate::engine::EngineError| {
                            format!("new game: robot engine: {e}")
                        })?;
                self.cfg
                    .allowed
                    .engine(&engine)
                    .map_err(|e| format!("new game: robot engine: {e}"))?;
                self.cfg
                    .allowed
                    .human(human.trim())
                    .map_err(|e| format!("new game: the person: {e}"))?;
                self.new_game(robot_engine.trim(), color, human.trim())
                    .map_err(|e| format!("new game: {e}"))?;
                Ok(format!(
                    "new game: the robot ({robot_engine}) plays {robot_color} against {human}"
                ))
            }
            Action::Play => {
                self.game()?;
                self.playing = true;
                Ok(String::new())
            }
            Action::Pause => {
                self.playing = false;
                Ok(String::new())
            }
            Action::Step => {
                self.game()?;
                self.playing = false;
                self.step();
                Ok(String::new())
            }
            Action::StageIllegalMove => {
                let g = self.game()?;
                let ply = g
                    .stage_illegal_human_move()
                    .ok_or("this table has no simulated person to rehearse with")?;
                Ok(format!(
                    "at ply {ply} the person will first make an illegal move"
                ))
            }
            Action::VisionFrame => self.vision_frame(),
            Action::VisionSample { class, x, y } => {
                let frame = self
                    .vision
                    .frame
                    .as_ref()
                    .ok_or("take a calibration frame first")?;
                if x >= frame.width() || y >= frame.height() {
                    return Err(format!(
                        "sample ({x}, {y}) is outside the {}×{} frame",
                        frame.width(),
                        frame.height()
                    ));
                }
                self.vision.clicks.push(ClickSample { class, x, y });
                self.vision.candidate = None;
                Ok(String::new())
            }
            Action::VisionUndo => {
                self.vision.clicks.pop();
                Ok(String::new())
            }
            Action::VisionClear => {
                self.vision.clicks.clear();
                self.vision.candidate = None;
                Ok(String::new())
            }
            Action::VisionRecompute => self.vision_recompute(false),
            Action::VisionAuto => self.vision_recompute(true),
            Action::VisionSave { name } => {
                let cal = self
                    .vision
                    .candidate
                    .clone()
                    .ok_or("recompute the calibration before saving it")?;
                let path = save_target(&self.cfg.out, &name)?;
                save_toml(&path, |p| cal.save(p))?;
                self.vision_cal = cal.clone();
                lock(&self.live).vision = Vision::new(cal.clone());
                if let Stage::Game(g) = &mut self.stage {
                    g.set_vision_calibration(cal);
                }
                self.look();
                Ok(format!(
                    "vision calibration saved to {} and in use",
                    path.display()
                ))
            }
            Action::RobotClearBoard if self.cfg.real.is_some() => Err(
                "on a real table, calibrate the arm with `marineblue calibrate robot --port …` (the page's bench is the twin's)".into(),
            ),
            Action::Promotion { piece } => lock(&self.live).answer_promotion(piece),
            Action::RobotClearBoard => {
                let scene = &self.cfg.scene;
                // The arm stays where it is: the host keeps its set-points.
                let here: [f64; 5] = std::array::from_fn(|i| self.set_point(i));
                let mut world = World::new(scene, &Board::empty(), self.cfg.seed);
                for (i, u) in here.iter().enumerate() {
                    world.arm.controller.set_position(i, *u);
                }
                let table = TwinTable::new(
                    world,
                    Camera::new(scene, self.cfg.seed).map_err(|e| e.to_string())?,
                    None,
                );
                self.stage = Stage::Bench(
                    Box::new(table),
                    Box::new(SetPoints::new(here, crate::robot::robix::Dialect::Lpt)),
                );
                self.playing = false;
                self.look();
                Ok("the board is cleared for robot calibration (New game sets the pieces up again)".into())
            }
            Action::RobotJog { servo, delta } => {
                self.bench()?;
                if !(1..=5).contains(&servo) {
                    return Err(format!("servo {servo}: the arm has servos 1 to 5"));
                }
                let now = self.set_point(servo - 1).round() as i32;
                let target = now.saturating_add(delta);
                self.move_servos(&[(servo, target)])?;
                Ok(String::new())
            }
            Action::RobotGripper { open } => {
                self.bench()?;
                let g = rig::robot_gripper(&self.cfg.scene);
                let opening = if open { g.open_mm } else { 0.0 };
                let angle = (opening - g.opening_at_zero_deg_mm) / g.opening_mm_per_deg;
                let cal = &self.robot_cal;
                let units = cal.maps[4]
                    .units_for(angle)
                    .ok_or("the gripper's map has no units for that opening")?
                    .clamp(cal.min_units[4], cal.max_units[4]);
                self.move_servos(&[(5, units)])?;
                Ok(String::new())
            }
            Action::RobotPark => {
                self.bench()?;
                let park = self.plan.park_units;
                let targets: Vec<(usize, i32)> = (0..5).map(|i| (i + 1, park[i])).collect();
                self.move_servos(&targets)?;
                Ok(String::new())
            }
            Action::RobotGoNear { corner } => {
                self.bench()?;
                let start =
                    *self.plan.jog_starts.get(corner).ok_or_else(|| {
                        format!("corner {corner}: expected 0 to 3 (a1, h1, h8, a8)")
                    })?;
                let targets: Vec<(usize, i32)> = (0..4).map(|i| (i + 1, start[i])).collect();
                self.move_servos(&targets)?;
                Ok(format!(
                    "near {} by the drawings: jog until the grasp point is over its centre, then record it",
                    CORNERS[corner]
                ))
            }
            Action::RobotRecordCorner { corner } => {
                self.bench()?;
                if corner >= 4 {
                    return Err(format!("corner {corner}: expected 0 to 3 (a1, h1, h8, a8)"));
                }
                let units: [i32; 4] = std::array::from_fn(|i| self.set_point(i).round() as i32);
                self.robot.corners[corner] = Some(units);
                self.robot.candidate = None;
                Ok(format!("{} recorded at units {units:?}", CORNERS[corner]))
            }
            Action::RobotMeasureLengths => {
                self.bench()?;
                let l = self
                    .table()
                    .extras_mut()
                    .and_then(|x| x.calibration_bench())
                    .ok_or("this table has no ruler")?
                    .measure_lengths();
                self.robot.lengths_mm = Some(l);
                self.robot.candidate = None;
                Ok(format!(
                    "lengths measured: l1 {:.1}, l2 {:.1}, l3 {:.1}, l4 {:.1}, gripper {:.1} mm",
                    l[0], l[1], l[2], l[3], l[4]
                ))
            }
            Action::RobotMeasureMaps => {
                self.bench()?;
                let plan = self.plan.clone();
                let measured = {
                    let mut bench = self
                        .table()
                        .extras_mut()
                        .and_then(|x| x.calibration_bench())
                        .ok_or("this table has no protractor")?;
                    robot_cal::measure_maps(bench.as_mut(), &plan)
                };
                let maps = measured.map_err(|e| e.to_string())?;
                let rms: Vec<String> = maps
                    .0
                    .iter()
                    .zip(&maps.1)
                    .map(|(u, d)| format!("{:.2}/{:.2}", u.rms_deg, d.rms_deg))
                    .collect();
                self.robot.maps = Some(maps);
                self.robot.candidate = None;
                self.look();
                Ok(format!(
                    "angle maps measured; fit residuals up/down per servo, degrees: {}",
                    rms.join(", ")
                ))
            }
            Action::RobotCompute => {
                let cal = self.robot_compute()?;
                let reach = reach_map(&self.cfg.scene, &cal);
                let n = reach.iter().filter(|r| r.reachable).count();
                self.robot.candidate = Some(cal);
                Ok(format!(
                    "robot calibration computed: {n} of 64 squares reachable"
                ))
            }
            Action::RobotSave { name } => {
                let path = save_target(&self.cfg.out, &name)?;
                let cal = match self.robot.candidate.clone() {
                    Some(c) => c,
                    None => self.robot_compute()?,
                };
                save_toml(&path, |p| cal.save(p))?;
                self.robot_cal = cal.clone();
                self.robot.candidate = Some(cal.clone());
                if let Stage::Game(g) = &mut self.stage {
                    g.set_robot_calibration(cal);
                }
                Ok(format!(
                    "robot calibration saved to {} and in use from the next game",
                    path.display()
                ))
            }
        }
    }

    fn game(&mut self) -> Result<&mut Game, String> {
        match &mut self.stage {
            Stage::Game(g) => Ok(g),
            Stage::Bench(..) => {
                Err("the board is cleared for robot calibration: start a new game first".into())
            }
        }
    }

    fn bench(&self) -> Result<(), String> {
        match self.stage {
            Stage::Bench(..) => Ok(()),
            Stage::Game(_) => Err(
                "the arm is jogged with the board cleared: press \"Clear the board\" in the Robot tab first"
                    .into(),
            ),
        }
    }

    /// Sends servos (1-based) to units through the controller port, checking
    /// the controller's limits first. Downward moves overshoot by the
    /// approach distance and come back up, so every pose is reached from
    /// below, as the angle maps and corner training assume.
    fn move_servos(&mut self, targets: &[(usize, i32)]) -> Result<(), String> {
        for &(servo, units) in targets {
            let (lo, hi) = (
                self.plan.min_units[servo - 1],
                self.plan.max_units[servo - 1],
            );
            if units < lo || units > hi {
                return Err(format!(
                    "servo {servo}: {units} units is past its limits {lo}..{hi}; the arm did not move"
                ));
            }
        }
        let approach = self.plan.approach_units;
        let mut pre = Vec::new();
        let mut fin = Vec::new();
        for &(servo, units) in targets {
            let now = self.set_point(servo - 1).round() as i32;
            let lo = self.plan.min_units[servo - 1];
            if units < now && servo <= 4 {
                pre.push(format!("{servo} to {}", (units - approach).max(lo)));
            }
            fin.push(format!("{servo} to {units}"));
        }
        self.with_port(|d| {
            for cmd in [pre, fin] {
                if cmd.is_empty() {
                    continue;
                }
                d.send(&format!("move {}", cmd.join(", ")))
                    .and_then(|_| d.wait_motion())
                    .map_err(|e| format!("controller: {e}"))?;
            }
            Ok::<(), String>(())
        })?;
        self.table().settle();
        self.look();
        Ok(())
    }

    fn robot_compute(&self) -> Result<RobotCalibration, String> {
        let lengths = self
            .robot
            .lengths_mm
            .ok_or("measure the segment lengths first (Measure lengths)")?;
        let (up, down) = self
            .robot
            .maps
            .clone()
            .ok_or("measure the angle maps first (Measure angle maps)")?;
        let missing: Vec<String> = CORNERS
            .iter()
            .zip(&self.robot.corners)
            .filter(|(_, c)| c.is_none())
            .map(|(s, _)| s.to_string())
            .collect();
        if !missing.is_empty() {
            return Err(format!(
                "record the corner square{} {} first",
                if missing.len() > 1 { "s" } else { "" },
                missing.join(", ")
            ));
        }
        let corners: [[i32; 4]; 4] =
            std::array::from_fn(|k| self.robot.corners[k].unwrap_or_default());
        robot_cal::assemble(lengths, up, down, &corners, &self.plan).map_err(|e| e.to_string())
    }

    fn vision_frame(&mut self) -> Result<String, String> {
        let [w, h] = self.cfg.scene.camera.resolution;
        let mut frame = RgbImage::new(w, h);
        self.table().capture(&mut frame)?;
        let layout = match &self.stage {
            Stage::Game(g) => g.position().board().clone(),
            Stage::Bench(..) => Board::empty(),
        };
        lock(&self.live).put("calibration-frame", frame.clone());
        self.vision = VisionSession {
            frame: Some(frame),
            layout,
            clicks: Vec::new(),
            candidate: None,
        };
        Ok("calibration frame taken: pick a class, click on its pixels, then Recompute".into())
    }

    fn vision_recompute(&mut self, automatic: bool) -> Result<String, String> {
        let frame = self
            .vision
            .frame
            .clone()
            .ok_or("take a calibration frame first")?;
        let settings = rig::vision_settings(&self.cfg.scene);
        self.vision.candidate = None;
        if !automatic {
            // Show what the clicked colours classify as, even if the board is not found.
            if let Ok(domains) = vision_cal::domains_from_clicks(&frame, &self.vision.clicks) {
                let classes = Classifier::new(&domains, settings.max_distance);
                let mut map = crate::vision::classify::ClassMap {
                    width: frame.width(),
                    height: frame.height(),
                    classes: Vec::new(),
                };
                classes.classify_into(frame.as_raw(), &mut map.classes);
                lock(&self.live).put("calibration-classes", map.to_image());
            }
        }
        let result = if automatic {
            vision_cal::calibrate(&frame, &self.vision.layout, settings)
        } else {
            vision_cal::calibrate_from_clicks(
                &frame,
                &self.vision.layout,
                &self.vision.clicks,
                settings,
            )
        };
        let cal = result.map_err(|e| format!("vision calibration: {e}"))?;
        let mut v = Vision::new(cal.clone());
        let reading = v.analyse(&frame).map_err(|e| e.to_string())?;
        {
            let mut live = lock(&self.live);
            live.put("calibration-classes", v.class_map(&frame).to_image());
            live.put(
                "calibration-overlay",
                overlay::annotate(&frame, &reading, cal.frame_ratio),
            );
        }
        let how = if automatic {
            "automatically".to_string()
        } else {
            format!("from {} clicks", self.vision.clicks.len())
        };
        // How close the frame came to looking occluded: the share of
        // unclassified pixels on the worst square, against the limit.
        let (worst, at) = (0..64)
            .map(|i| (reading.evidence[i / 8][i % 8].other, i))
            .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a });
        let at = Square::new(at as u32);
        let limit = cal.occluded_square_share;
        let advice = if worst > limit / 2.0 {
            ": close to the limit, click more samples of what that square shows"
        } else {
            ""
        };
        self.vision.candidate = Some(cal);
        Ok(format!(
            "vision recomputed {how}: the frame reads back as the position on the board; \
             at most {:.0} % of a square's pixels are unclassified ({at}; {:.0} % would read as a hand){advice}; Save to use it",
            worst * 100.0,
            limit * 100.0
        ))
    }

    /// Plays one ply and reports what happened.
    pub fn step(&mut self) {
        let Stage::Game(g) = &mut self.stage else {
            self.playing = false;
            return;
        };
        let stepped = g.step().map(|r| r.cloned());
        let mut notes = Vec::new();
        for f in &g.faults()[self.faults_seen..] {
            let level = match f.kind.as_str() {
                "redo-your-move" => "redo",
                _ => "fault",
            };
            notes.push((level, format!("ply {}: {}: {}", f.ply, f.kind, f.message)));
        }
        self.faults_seen = g.faults().len();
        match stepped {
            Ok(Some(r)) => notes.push((
                "info",
                format!(
                    "ply {}: {} played {}{}",
                    r.ply,
                    r.by,
                    r.san,
                    r.placement_error_mm
                        .map(|e| format!(" (placed within {e:.1} mm)"))
                        .unwrap_or_default()
                ),
            )),
            Ok(None) => {
                self.playing = false;
                let ended = g.termination().unwrap_or("").to_string();
                let report = g.finish();
                notes.push(match report {
                    Ok(r) => (
                        "info",
                        format!(
                            "game over: {} ({}); report in {}",
                            r.result,
                            ended,
                            self.cfg.out.join("report.json").display()
                        ),
                    ),
                    Err(e) => ("error", format!("game over ({ended}), but: {e}")),
                });
            }
            Err(e) => {
                self.playing = false;
                notes.push(("error", e.to_string()));
            }
        }
        for (level, m) in notes {
            self.event(level, m);
        }
        self.publish();
    }

    /// Builds the state the page shows and hands it to [`Live`].
    pub fn publish(&mut self) {
        let servos: Vec<ServoView> = (0..5)
            .map(|i| {
                let units = self.set_point(i);
                ServoView {
                    servo: i + 1,
                    units: units.round() as i32,
                    angle_deg: self.robot_cal.maps[i].angle_deg(units),
                    min_units: self.plan.min_units[i],
                    max_units: self.plan.max_units[i],
                }
            })
            .collect();
        let units: [f64; 4] = std::array::from_fn(|i| self.set_point(i));
        let grasp = self.robot_cal.grasp_point_of_units(units).map(|p| {
            let sq_mm = self.cfg.scene.board.square_mm;
            let (f, r) = ((p[0] / sq_mm).floor(), (p[1] / sq_mm).floor());
            let over = (0.0..8.0).contains(&f) && (0.0..8.0).contains(&r);
            GraspView {
                board_mm: p,
                square: over.then(|| {
                    Square::from_coords(
                        shakmaty::File::new(f as u32),
                        shakmaty::Rank::new(r as u32),
                    )
                    .to_string()
                }),
                from_centre_mm: over.then(|| [p[0] - (f + 0.5) * sq_mm, p[1] - (r + 0.5) * sq_mm]),
            }
        });
        let color_name = |c: Color| if c == Color::White { "white" } else { "black" };
        let game = match &self.stage {
            Stage::Game(g) => {
                let pos = g.position();
                let (white, black) = g.players();
                Some(GameView {
                    fen: shakmaty::fen::Fen::from_position(pos, shakmaty::EnPassantMode::Legal)
                        .to_string(),
                    board: Square::ALL
                        .iter()
                        .map(|sq| pos.board().piece_at(*sq).map(|p| p.char().to_string()))
                        .collect(),
                    turn: color_name(pos.turn()),
                    robot_color: color_name(self.robot_color),
                    robot_engine: self.robot_engine.clone(),
                    human: self.human.clone(),
                    white: white.to_string(),
                    black: black.to_string(),
                    moves: g.records().to_vec(),
                    last_move: g.moves().last().map(|m| LastMove {
                        from: m.from().map(|s| s.to_string()),
                        to: m.to().to_string(),
                    }),
                    termination: g.termination().map(str::to_string),
                    result: g.result(),
                    playing: self.playing,
                })
            }
            Stage::Bench(..) => None,
        };
        let reach = reach_map(
            &self.cfg.scene,
            self.robot.candidate.as_ref().unwrap_or(&self.robot_cal),
        );
        let state = PageState {
            scene: self.cfg.scene_path.clone(),
            out: self.cfg.out.display().to_string(),
            engines_allowed: self
                .cfg
                .allowed
                .engines()
                .iter()
                .map(|p| p.display().to_string())
                .collect(),
            stage: match self.stage {
                Stage::Game(_) => "game",
                Stage::Bench(..) => "bench",
            },
            game,
            arm: ArmView {
                servos,
                grasp_point: grasp,
                fine_step_units: FINE_STEP_UNITS,
                coarse_step_units: COARSE_STEP_UNITS,
            },
            vision: VisionView {
                has_frame: self.vision.frame.is_some(),
                samples: self.vision.clicks.clone(),
                candidate: self.vision.candidate.is_some(),
                classes: Class::ALL
                    .iter()
                    .map(|c| ClassView {
                        class: *c,
                        rgb: c.map_rgb(),
                    })
                    .collect(),
            },
            robot: RobotView {
                lengths_mm: self.robot.lengths_mm,
                maps_measured: self.robot.maps.is_some(),
                corners: CORNERS
                    .iter()
                    .zip(&self.robot.corners)
                    .map(|(s, u)| CornerView {
                        square: s.to_string(),
                        units: *u,
                    })
                    .collect(),
                candidate: self.robot.candidate.is_some(),
                reach_of: if self.robot.candidate.is_some() {
                    "computed calibration"
                } else {
                    "calibration in use"
                },
                reach,
            },
            events: self.events.clone(),
            images: BTreeMap::new(),
            reading: None,
            desk: Default::default(),
        };
        let mut live = lock(&self.live);
        live.state = Some(state);
        // The state is current again: telemetry from frames comes after it.
        live.units = None;
        live.maps = self.robot_cal.maps.clone();
    }
}

/// A new game on a freshly set-up twin table, its frames shown live.
fn game_for(
    wb: &WorkbenchConfig,
    vision: &VisionCalibration,
    robot: &RobotCalibration,
    live: &Arc<Mutex<Live>>,
    engine: &str,
    color: Color,
    human: &str,
) -> Result<Game, String> {
    let spec: EngineSpec = engine
        .parse()
        .map_err(|e: crate::engine::EngineError| format!("robot engine: {e}"))?;
    let mut cfg = GameConfig::new(wb.scene.clone(), wb.out.clone());
    cfg.scene_path = wb.scene_path.clone();
    cfg.seed = wb.seed;
    cfg.robot_engine = spec;
    cfg.robot_color = color;
    cfg.max_plies = MAX_PLIES;
    let table: Box<dyn Table> = match &wb.real {
        // A real table: the person plays through the page, on the wall clock.
        Some(real) => {
            cfg.opponent_name = "person".into();
            Box::new(crate::hw::HardwareTable {
                camera: real.camera.open(Some(vision.resolution))?,
                port: Box::new(crate::hw::port::LazyPort::new(real.port.clone())),
                opponent: Box::new(super::person::GuiPerson::new(live.clone())),
                clock: Box::new(crate::hw::WallClock::default()),
            })
        }
        None => {
            cfg.human = human.parse()?;
            let table = crate::rig::twin_table(&cfg).map_err(|e| e.to_string())?;
            cfg.opponent_name = crate::rig::person_name(&cfg, &table);
            Box::new(table)
        }
    };
    let mut game =
        Game::new(cfg, table, vision.clone(), robot.clone(), 0.0).map_err(|e| e.to_string())?;
    let live = live.clone();
    game.set_frame_observer(Box::new(move |seen| lock(&live).show_seen(seen)));
    Ok(game)
}

/// One square of the reach map.
#[derive(Debug, Clone, Serialize)]
pub struct SquareReach {
    pub square: String,
    pub reachable: bool,
    /// Approach angle of the chosen pose, degrees.
    pub gamma_deg: Option<f64>,
    pub why: Option<String>,
}

/// Whether the arm, as a calibration knows it, reaches a pawn's grasp point
/// on each of the 64 squares (a1, b1, …, h8).
pub fn reach_map(scene: &Scene, cal: &RobotCalibration) -> Vec<SquareReach> {
    let arm = cal.arm_model();
    let z = rig::robot_layout(scene).grasp_height(shakmaty::Role::Pawn);
    Square::ALL
        .iter()
        .map(|sq| {
            let target = cal.robot_point(nominal::square_center_board(scene, *sq));
            let r = arm.solve(target, z);
            let units = r
                .solution()
                .and_then(|s| cal.units_for_joints(&s.joints_deg));
            SquareReach {
                square: sq.to_string(),
                reachable: units.is_some(),
                gamma_deg: r.solution().map(|s| s.gamma_deg),
                why: match r {
                    IkResult::Reachable(_) if units.is_none() => {
                        Some("no servo units for the pose".into())
                    }
                    IkResult::Reachable(_) => None,
                    IkResult::JointLimited { joint, excess_deg } => {
                        Some(format!("joint {joint} past its limit by {excess_deg:.1}°"))
                    }
                    IkResult::Unreachable { distance_mm, .. } => {
                        Some(format!("out of reach ({distance_mm:.0} mm)"))
                    }
                },
            }
        })
        .collect()
}

/// Saves through `save` (atomically), creating the out folder; errors name the file.
fn save_toml(
    path: &std::path::Path,
    save: impl FnOnce(&std::path::Path) -> std::io::Result<()>,
) -> Result<(), String> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    save(path).map_err(|e| format!("cannot write {}: {e}", path.display()))
}
