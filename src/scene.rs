//! The scene file: every physical figure of the twin, with its unit, in one
//! TOML document.
//!
//! A scene describes the world the twin builds (board, pieces, graveyard,
//! arm with its servos, camera, lights, hand, physics step) and the hidden
//! truths that calibration must discover (each servo's true units→angle map).
//! Field names carry their unit (`_mm`, `_deg`, `_g`, `_s`, `_units`).
//!
//! A variant scene may start with `base = "marineblue.toml"`: the base file is
//! loaded first (path relative to the variant), then the variant's tables are
//! merged over it key by key. Arrays of tables (`[[arm.servos]]`) merge element
//! by element, so a variant can change servo 2 by giving two entries and
//! filling only what differs; any other array is replaced whole.
//!
//! Coordinates: the **board frame** has its origin at the outer corner of
//! square a1 (the playing area, not the reference frame), x along the files
//! a→h, y along the ranks 1→8, z up from the board's top face; millimetres.
//!
//! ```
//! let scene = marineblue::scene::Scene::default_scene();
//! assert_eq!(scene.board.square_mm, 30.0);
//! assert!(scene.validate().is_empty());
//! ```

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use shakmaty::{Color, Role};

/// The default scene, compiled in so the binary works from any directory.
pub const DEFAULT_SCENE_TOML: &str = include_str!("../scenes/marineblue.toml");

/// Path of the default scene, relative to the repository root.
pub const DEFAULT_SCENE_PATH: &str = "scenes/marineblue.toml";

/// The whole scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Path of a base scene this one overrides (resolved relative to this file).
    /// Consumed while loading; always `None` in a loaded scene.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base: Option<String>,
    /// Human-readable name of the scene.
    #[serde(default)]
    pub name: String,
    /// Default seed for every seeded randomisation (CLI `--seed` overrides).
    #[serde(default = "default_seed")]
    pub seed: u64,
    pub board: Board,
    pub pieces: Pieces,
    pub graveyard: Graveyard,
    pub arm: Arm,
    pub camera: Camera,
    pub lights: Lights,
    pub hand: Hand,
    pub physics: Physics,
    #[serde(default)]
    pub randomization: Randomization,
    /// Things standing on the table beside the board (a book, a phone):
    /// fixed boxes the camera sees and the arm and hand could hit.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub objects: Vec<TableObject>,
}

/// A box standing on the table top.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableObject {
    /// What it is, for messages.
    pub name: String,
    /// Centre of its footprint, board frame, mm [x, y].
    pub centre_mm: [f64; 2],
    /// Length, width and height, mm.
    pub size_mm: [f64; 3],
    /// Turned about its vertical axis, degrees.
    #[serde(default)]
    pub rotation_deg: f64,
    pub rgb: Rgb,
}

fn default_seed() -> u64 {
    1
}

/// sRGB colour, 0..255 per channel.
pub type Rgb = [u8; 3];

/// Board, reference frame and table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Board {
    /// Side of one square, mm. The paper: 30.
    pub square_mm: f64,
    /// Width of the dark reference frame around the 8×8 playing area, mm.
    pub frame_width_mm: f64,
    /// Board thickness, mm (the board's top face is z = 0, the table is at −thickness).
    pub thickness_mm: f64,
    /// Rotation of the board about its centre, degrees (counter-clockwise seen from above).
    #[serde(default)]
    pub rotation_deg: f64,
    /// Shift of the board's centre from its nominal place, mm, board frame [x, y].
    #[serde(default)]
    pub shift_mm: [f64; 2],
    pub light_square_rgb: Rgb,
    pub dark_square_rgb: Rgb,
    pub frame_rgb: Rgb,
    pub table_rgb: Rgb,
    /// Half-size of the table top around the board centre, mm [x, y].
    pub table_half_size_mm: [f64; 2],
    /// The floor past the table's edge, 750 mm below its top, where a
    /// camera sees beyond the table (none: not drawn, black).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor_rgb: Option<Rgb>,
    /// Coulomb friction coefficient of the board surface.
    pub friction: f64,
}

/// Size and mass of one piece type.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PieceShape {
    /// Height of the cylinder, mm.
    pub height_mm: f64,
    /// Diameter of the cylinder, mm.
    pub diameter_mm: f64,
    /// Mass, grams.
    pub mass_g: f64,
}

/// The cylindrical wooden pieces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pieces {
    pub light_rgb: Rgb,
    pub dark_rgb: Rgb,
    /// Coulomb friction coefficient (wood on lacquered board ≈ 0.4–0.6).
    pub friction: f64,
    /// Coefficient of restitution.
    pub restitution: f64,
    pub pawn: PieceShape,
    pub knight: PieceShape,
    pub bishop: PieceShape,
    pub rook: PieceShape,
    pub queen: PieceShape,
    pub king: PieceShape,
}

impl Pieces {
    /// The shape of a piece type.
    pub fn shape(&self, role: Role) -> &PieceShape {
        match role {
            Role::Pawn => &self.pawn,
            Role::Knight => &self.knight,
            Role::Bishop => &self.bishop,
            Role::Rook => &self.rook,
            Role::Queen => &self.queen,
            Role::King => &self.king,
        }
    }

    /// The colour of a side's pieces.
    pub fn rgb(&self, color: Color) -> Rgb {
        match color {
            Color::White => self.light_rgb,
            Color::Black => self.dark_rgb,
        }
    }

    /// The tallest piece, mm.
    pub fn tallest_mm(&self) -> f64 {
        Role::ALL
            .iter()
            .map(|r| self.shape(*r).height_mm)
            .fold(0.0, f64::max)
    }
}

/// A rectangular grid of graveyard slots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlotGrid {
    /// Centre of the first slot, mm, board frame [x, y].
    pub first_slot_mm: [f64; 2],
    /// Step from one slot to the next in a column, mm [dx, dy].
    pub row_step_mm: [f64; 2],
    /// Step from one column to the next, mm [dx, dy].
    pub column_step_mm: [f64; 2],
    pub rows: u32,
    pub columns: u32,
}

impl SlotGrid {
    /// Slot centres in filling order (down the first column, then the next), mm.
    pub fn slots_mm(&self) -> Vec<[f64; 2]> {
        let mut out = Vec::with_capacity((self.rows * self.columns) as usize);
        for c in 0..self.columns {
            for r in 0..self.rows {
                out.push([
                    self.first_slot_mm[0]
                        + r as f64 * self.row_step_mm[0]
                        + c as f64 * self.column_step_mm[0],
                    self.first_slot_mm[1]
                        + r as f64 * self.row_step_mm[1]
                        + c as f64 * self.column_step_mm[1],
                ]);
            }
        }
        out
    }
}

/// Where captured pieces go, and the reserve queens for promotions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Graveyard {
    /// Slots for captured white pieces.
    pub white: SlotGrid,
    /// Slots for captured black pieces.
    pub black: SlotGrid,
    /// Where White's reserve queen stands at the start, mm, board frame.
    pub white_reserve_queen_mm: [f64; 2],
    /// Where Black's reserve queen stands at the start, mm, board frame.
    pub black_reserve_queen_mm: [f64; 2],
}

impl Graveyard {
    pub fn grid(&self, color: Color) -> &SlotGrid {
        match color {
            Color::White => &self.white,
            Color::Black => &self.black,
        }
    }

    pub fn reserve_queen_mm(&self, color: Color) -> [f64; 2] {
        match color {
            Color::White => self.white_reserve_queen_mm,
            Color::Black => self.black_reserve_queen_mm,
        }
    }
}

/// The Robix RCS-6 arm.
///
/// Segments 1–3 turn about vertical axes in a plane `plane_height_mm` above the
/// board; segment 4 tilts up by α on segment 3; the gripper hangs from the end
/// of segment 4, perpendicular to it, `gripper_length_mm` (h) to the grasp
/// point. The grasp point's reach along segment 3 is l3 + l4·cos α + h·sin α
/// and its height is plane + l4·sin α − h·cos α (the paper's formula).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arm {
    /// Axis of servo 1, mm, board frame [x, y].
    pub base_mm: [f64; 2],
    /// Heading of the robot's x axis in the board frame, degrees (−90: the
    /// robot looks from beyond rank 8 towards rank 1).
    pub base_heading_deg: f64,
    /// Height of the plane of segments 1–3 above the board, mm.
    pub plane_height_mm: f64,
    pub l1_mm: f64,
    pub l2_mm: f64,
    pub l3_mm: f64,
    pub l4_mm: f64,
    /// h: from the tilt axis (along the gripper) to the grasp point, mm.
    pub gripper_length_mm: f64,
    /// Width of the segments (visual and collision), mm.
    pub segment_width_mm: f64,
    /// While carrying, the carried piece's bottom clears the tallest piece by this, mm.
    pub carry_clearance_mm: f64,
    pub rgb: Rgb,
    pub gripper: Gripper,
    /// Where servos 1..5 stand when the twin starts (the arm was left parked),
    /// Robix units. Default: all at 0 (mid-range).
    #[serde(default)]
    pub start_units: [f64; 5],
    /// Servos 1..5 in order: base, shoulder, wrist, tilt, gripper.
    pub servos: Vec<Servo>,
    /// How this arm as built differs from the figures above, which are its
    /// drawing (hidden truth, like the servos' `true_map`).
    #[serde(default)]
    pub as_built: AsBuilt,
}

/// The arm as built minus its drawing: machining, assembly and mounting
/// tolerances. The twin builds the arm this way; robot control knows only
/// the drawing and what calibration measures. All zero: the drawing is exact.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AsBuilt {
    /// l1, l2, l3, l4 and h, true minus drawn, mm.
    #[serde(default)]
    pub lengths_mm: [f64; 5],
    /// Height of the segments' plane, true minus drawn, mm.
    #[serde(default)]
    pub plane_height_mm: f64,
    /// Where servo 1's axis stands on the table, true minus drawn, mm.
    #[serde(default)]
    pub base_mm: [f64; 2],
    /// The base's heading, true minus drawn, degrees.
    #[serde(default)]
    pub base_heading_deg: f64,
}

/// Largest deviation of a length or height from its drawing that a scene
/// may give (beyond it the drawing is of another arm), mm.
pub const MAX_AS_BUILT_MM: f64 = 20.0;
/// Largest deviation of the base's heading from its drawing, degrees.
pub const MAX_AS_BUILT_DEG: f64 = 10.0;

impl Arm {
    /// l1, l2, l3, l4 and h as built, mm.
    pub fn true_lengths_mm(&self) -> [f64; 5] {
        let d = self.as_built.lengths_mm;
        [
            self.l1_mm + d[0],
            self.l2_mm + d[1],
            self.l3_mm + d[2],
            self.l4_mm + d[3],
            self.gripper_length_mm + d[4],
        ]
    }

    /// Height of the segments' plane above the board as built, mm.
    pub fn true_plane_height_mm(&self) -> f64 {
        self.plane_height_mm + self.as_built.plane_height_mm
    }

    /// Servo 1's axis on the table as built, mm.
    pub fn true_base_mm(&self) -> [f64; 2] {
        [
            self.base_mm[0] + self.as_built.base_mm[0],
            self.base_mm[1] + self.as_built.base_mm[1],
        ]
    }

    /// The base's heading as built, degrees.
    pub fn true_base_heading_deg(&self) -> f64 {
        self.base_heading_deg + self.as_built.base_heading_deg
    }
}

/// The two-finger gripper with its hemispherical, self-centring cups.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gripper {
    /// Opening between the fingers' inner faces at gripper-servo angle 0°, mm.
    pub opening_at_zero_deg_mm: f64,
    /// Change of opening per degree of the gripper servo, mm/° (negative: closes).
    pub opening_mm_per_deg: f64,
    /// Finger length below the grasp point, mm.
    pub finger_length_mm: f64,
    /// Finger thickness, mm.
    pub finger_thickness_mm: f64,
    /// Finger width (across the closing direction), mm.
    pub finger_width_mm: f64,
    /// The grasp point sits this far below a piece's top when it is held, mm.
    pub grip_below_top_mm: f64,
    /// Inner radius of the hemispherical cups, mm.
    pub cup_radius_mm: f64,
    /// Width of the lead-in chamfer round the cups' mouths, mm.
    pub cup_chamfer_mm: f64,
    pub rgb: Rgb,
}

impl Gripper {
    /// Largest offset of a piece's axis from the gripper axis that the
    /// cups still centre, for a head of `head_diameter_mm`: the head's far
    /// edge must come inside the chamfered mouth, so cup radius + chamfer −
    /// head radius (0 for a head the cups cannot enclose). Beyond it a
    /// finger lands on the head and pushes or tips the piece.
    pub fn capture_radius_mm(&self, head_diameter_mm: f64) -> f64 {
        if head_diameter_mm / 2.0 > self.cup_radius_mm {
            return 0.0;
        }
        (self.cup_radius_mm + self.cup_chamfer_mm - head_diameter_mm / 2.0).max(0.0)
    }
}

/// The hidden true map of one servo: joint angle (°) of position units u,
/// `offset_deg + scale_deg_per_unit·u + cubic_deg·(u/1400)³`. The controller
/// does not know it; calibration must fit it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrueMap {
    pub offset_deg: f64,
    pub scale_deg_per_unit: f64,
    pub cubic_deg: f64,
}

impl TrueMap {
    /// Position units that give a joint angle (inverse of [`TrueMap::angle_deg`]),
    /// by Newton's method on the monotonic map; `None` if no finite answer.
    pub fn units_for_angle(&self, angle_deg: f64) -> Option<f64> {
        let mut u = (angle_deg - self.offset_deg) / self.scale_deg_per_unit;
        for _ in 0..50 {
            let f = self.angle_deg(u) - angle_deg;
            let df = self.scale_deg_per_unit + 3.0 * self.cubic_deg * u * u / 1400f64.powi(3);
            if df == 0.0 || !df.is_finite() {
                return None;
            }
            let step = f / df;
            u -= step;
            if step.abs() < 1e-9 {
                break;
            }
        }
        u.is_finite().then_some(u)
    }

    /// Joint angle in degrees at (fractional) position units.
    pub fn angle_deg(&self, units: f64) -> f64 {
        let n = units / 1400.0;
        self.offset_deg + self.scale_deg_per_unit * units + self.cubic_deg * n * n * n
    }
}

/// One Robix servo.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Servo {
    /// Robix servo number (1-based).
    pub id: u8,
    pub name: String,
    /// Controller limit `minpos`, units relative to p0pos. Default −1400.
    #[serde(default = "default_min_units")]
    pub min_units: i32,
    /// Controller limit `maxpos`, units relative to p0pos. Default +1400.
    #[serde(default = "default_max_units")]
    pub max_units: i32,
    /// Physical zero, absolute units (1 unit = 0.5 µs). Default 3000.
    #[serde(default = "default_p0pos")]
    pub p0pos: i32,
    /// Joint angle at 0 units as the mechanical drawing gives it, degrees:
    /// what robot control knows before calibration (the horn's design bend).
    pub design_bend_deg: f64,
    /// Hidden true map units → joint angle (its offset differs from the
    /// design bend by the mounting error).
    pub true_map: TrueMap,
    /// Mechanical top speed, seconds per 60° (hobby servos ≈ 0.2).
    pub max_speed_s_per_60deg: f64,
    /// Mechanical acceleration limit, °/s².
    pub accel_deg_s2: f64,
    /// The servo's own dead band: it does not correct errors below this, units.
    pub deadband_units: f64,
    /// Gear backlash between motor and output shaft, degrees.
    pub backlash_deg: f64,
}

fn default_min_units() -> i32 {
    -1400
}
fn default_max_units() -> i32 {
    1400
}
fn default_p0pos() -> i32 {
    3000
}

/// The overhead camera (a Sony DFW-VL500 in the paper).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Optical centre, mm, board frame [x, y, z].
    pub position_mm: [f64; 3],
    /// Point the optical axis goes through, mm, board frame.
    pub look_at_mm: [f64; 3],
    /// Direction in the board frame that appears "up" in the image.
    pub up: [f64; 3],
    /// Image size, pixels [width, height].
    pub resolution: [u32; 2],
    /// Vertical field of view, degrees.
    pub vertical_fov_deg: f64,
    /// Multisample anti-aliasing samples per pixel: 1 (off) or 4. Default 4.
    #[serde(default = "default_msaa")]
    pub msaa_samples: u32,
    /// Frames taken to watch (the person's move, the safety look) redraw
    /// only what moved since the last one, at the nominal pose and light,
    /// and are resampled to their own jittered pose and light; frames that
    /// verify a move are always full renders. `false`: every frame is a
    /// full render. Default true.
    #[serde(default = "default_true")]
    pub incremental_watch: bool,
}

fn default_msaa() -> u32 {
    4
}

fn default_true() -> bool {
    true
}

/// Lights: one directional light plus ambient.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lights {
    /// Direction the light travels, board frame (need not be normalised).
    pub direction: [f64; 3],
    /// Directional intensity, 0..~2.
    pub intensity: f64,
    /// Ambient intensity, 0..~1.
    pub ambient: f64,
    /// Light colour, linear RGB multipliers.
    #[serde(default = "default_light_rgb")]
    pub color: [f64; 3],
}

fn default_light_rgb() -> [f64; 3] {
    [1.0, 1.0, 1.0]
}

/// The simulated human's hand.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hand {
    /// Where the hand rests between moves, mm, board frame [x, y, z].
    pub rest_mm: [f64; 3],
    /// Travel speed, mm/s.
    pub speed_mm_s: f64,
    /// Height the hand lifts pieces to while carrying (bottom of piece), mm.
    pub carry_clearance_mm: f64,
    /// Standard deviation of where a set-down piece lands, mm (per axis).
    pub scatter_mm: f64,
    /// Hard cap on scatter, mm (a person aims at the square).
    pub max_scatter_mm: f64,
    /// Standard deviation of the piece's turn about its axis, degrees.
    pub scatter_rotation_deg: f64,
    /// Size of the hand's box, mm [x, y, z].
    pub size_mm: [f64; 3],
    pub rgb: Rgb,
}

/// Physics stepping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Physics {
    /// Fixed step, seconds.
    pub step_s: f64,
    /// Solver iterations per step.
    pub solver_iterations: u32,
    /// Gravity, m/s².
    #[serde(default = "default_gravity")]
    pub gravity_m_s2: f64,
}

fn default_gravity() -> f64 {
    9.81
}

/// Seeded randomisation ranges. Zero disables a knob.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Randomization {
    /// Light intensity is scaled by a factor in 1 ± this.
    #[serde(default)]
    pub light_intensity: f64,
    /// Camera position jitter, mm (per axis, uniform ±).
    #[serde(default)]
    pub camera_jitter_mm: f64,
    /// Camera orientation jitter, degrees (uniform ±).
    #[serde(default)]
    pub camera_jitter_deg: f64,
    /// Sensor noise, standard deviation in 8-bit levels.
    #[serde(default)]
    pub noise_sigma: f64,
    /// Exposure is scaled by a factor in 1 ± this.
    #[serde(default)]
    pub exposure: f64,
    /// Per-channel white-balance gain in 1 ± this.
    #[serde(default)]
    pub white_balance: f64,
    /// Radial lens distortion coefficient k1 (normalised image radius).
    #[serde(default)]
    pub lens_k1: f64,
    /// Gaussian blur radius, pixels.
    #[serde(default)]
    pub blur_px: f64,
}

/// A scene file that failed to load or validate.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: {field}: {message}", field = .field.as_deref().unwrap_or("(document)"))]
    Field {
        path: PathBuf,
        field: Option<String>,
        message: String,
    },
    #[error("{path}: base scene chain is too deep or cyclic (at {base})")]
    BaseCycle { path: PathBuf, base: PathBuf },
    #[error("{path}: invalid scene:\n{}", .problems.iter().map(|p| format!("  {p}")).collect::<Vec<_>>().join("\n"))]
    Invalid {
        path: PathBuf,
        problems: Vec<Problem>,
    },
}

/// One reason a scene is physically impossible.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Problem {
    /// Dotted field path, e.g. `arm.servos[2].max_speed_s_per_60deg`.
    pub field: String,
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

const MAX_BASE_DEPTH: usize = 8;

impl Scene {
    /// The built-in default scene (`scenes/marineblue.toml`).
    ///
    /// # Panics
    /// Never in a released build: a test loads this exact text.
    pub fn default_scene() -> Scene {
        Scene::from_toml_str(DEFAULT_SCENE_TOML, Path::new(DEFAULT_SCENE_PATH))
            .expect("the compiled-in default scene parses")
    }

    /// Loads a scene file (following `base`), without physical validation.
    ///
    /// # Errors
    /// Unreadable file, TOML syntax, unknown or mistyped field (named with its
    /// path), or a cyclic `base` chain.
    pub fn load_unvalidated(path: &Path) -> Result<Scene, SceneError> {
        let text = crate::files::read_text_bounded(path, crate::files::MAX_CONFIG_BYTES).map_err(
            |source| SceneError::Read {
                path: path.to_owned(),
                source,
            },
        )?;
        Scene::from_toml_str(&text, path)
    }

    /// Loads and validates a scene file.
    ///
    /// # Errors
    /// As [`Scene::load_unvalidated`], plus [`SceneError::Invalid`] listing
    /// every physical impossibility.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let scene = Scene::load_unvalidated(path)?;
        let problems = scene.validate();
        if problems.is_empty() {
            Ok(scene)
        } else {
            Err(SceneError::Invalid {
                path: path.to_owned(),
                problems,
            })
        }
    }

    /// Parses scene text; `path` names the file in errors and resolves `base`.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Scene, SceneError> {
        let value: toml::Table = toml::from_str(text).map_err(|e| SceneError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        let merged = if value.contains_key("base") {
            resolve_base(value, path, 0)?
        } else {
            // No base: deserialize from the text so errors carry line and column.
            let de = toml::Deserializer::parse(text).map_err(|e| SceneError::Parse {
                path: path.to_owned(),
                message: e.to_string(),
            })?;
            let scene = serde_path_to_error::deserialize::<_, Scene>(de).map_err(|e| {
                let field = path_string(e.path());
                SceneError::Field {
                    path: path.to_owned(),
                    field,
                    message: e.into_inner().to_string().trim().to_string(),
                }
            })?;
            check_input_shape(&toml::Value::Table(value), &scene, path, text)?;
            return Ok(scene);
        };
        let merged_value = toml::Value::Table(merged.clone());
        let mut scene: Scene = serde_path_to_error::deserialize(toml::Value::Table(merged))
            .map_err(|e| {
                let field = path_string(e.path());
                let mut message = e.into_inner().message().to_string();
                if let Some(line) = field.as_deref().and_then(|f| find_key_line(text, f)) {
                    message = format!("{message} (line {line})");
                }
                SceneError::Field {
                    path: path.to_owned(),
                    field,
                    message,
                }
            })?;
        scene.base = None;
        check_input_shape(&merged_value, &scene, path, text)?;
        Ok(scene)
    }

    /// Every physical impossibility of this scene, as field + reason.
    pub fn validate(&self) -> Vec<Problem> {
        let mut v = Validator::default();
        let b = &self.board;
        v.positive("board.square_mm", b.square_mm);
        v.non_negative("board.frame_width_mm", b.frame_width_mm);
        v.positive("board.thickness_mm", b.thickness_mm);
        v.range("board.rotation_deg", b.rotation_deg, -45.0, 45.0);
        v.range("board.friction", b.friction, 0.0, 2.0);
        v.range("board.square_mm", b.square_mm, 5.0, 200.0);
        v.range("board.frame_width_mm", b.frame_width_mm, 0.0, 200.0);
        for (i, h) in b.table_half_size_mm.iter().enumerate() {
            v.range(&format!("board.table_half_size_mm[{i}]"), *h, 0.0, 5000.0);
        }
        for (i, x) in b.shift_mm.iter().enumerate() {
            v.range(&format!("board.shift_mm[{i}]"), *x, -500.0, 500.0);
        }
        let board_half = 4.0 * b.square_mm + b.frame_width_mm;
        if b.table_half_size_mm.iter().any(|h| *h < board_half) {
            v.fail(
                "board.table_half_size_mm",
                format!("the table must extend past the board (half size ≥ {board_half} mm)"),
            );
        }

        let p = &self.pieces;
        v.range("pieces.friction", p.friction, 0.0, 2.0);
        v.range("pieces.restitution", p.restitution, 0.0, 1.0);
        for role in Role::ALL {
            let name = role_name(role);
            let s = p.shape(role);
            v.positive(&format!("pieces.{name}.height_mm"), s.height_mm);
            v.positive(&format!("pieces.{name}.diameter_mm"), s.diameter_mm);
            v.positive(&format!("pieces.{name}.mass_g"), s.mass_g);
            if s.diameter_mm >= b.square_mm {
                v.fail(
                    &format!("pieces.{name}.diameter_mm"),
                    format!(
                        "a {} mm piece does not fit a {} mm square",
                        s.diameter_mm, b.square_mm
                    ),
                );
            }
            if s.height_mm > 0.0 && s.diameter_mm > 0.0 && s.height_mm / s.diameter_mm > 6.0 {
                v.fail(
                    &format!("pieces.{name}.height_mm"),
                    "taller than 6 diameters: it would not stand".into(),
                );
            }
        }

        self.validate_graveyard(&mut v);
        self.validate_objects(&mut v);
        self.validate_arm(&mut v);
        self.validate_camera(&mut v);

        let l = &self.lights;
        v.range("lights.intensity", l.intensity, 0.0, 10.0);
        v.range("lights.ambient", l.ambient, 0.0, 10.0);
        for (i, c) in l.color.iter().enumerate() {
            v.range(&format!("lights.color[{i}]"), *c, 0.0, 4.0);
        }
        if l.direction.iter().all(|c| *c == 0.0) {
            v.fail("lights.direction", "must not be the zero vector".into());
        }
        if l.intensity + l.ambient <= 0.0 {
            v.fail(
                "lights",
                "no light at all: the camera would see black".into(),
            );
        }

        let h = &self.hand;
        v.range("hand.speed_mm_s", h.speed_mm_s, 1.0, 5000.0);
        v.non_negative("hand.scatter_mm", h.scatter_mm);
        v.non_negative("hand.max_scatter_mm", h.max_scatter_mm);
        v.non_negative("hand.scatter_rotation_deg", h.scatter_rotation_deg);
        v.positive("hand.carry_clearance_mm", h.carry_clearance_mm);
        for (i, s) in h.size_mm.iter().enumerate() {
            v.positive(&format!("hand.size_mm[{i}]"), *s);
        }
        // A piece may stand over its square's line (a clumsy person), but
        // one more than a quarter of a square off shows as much on the
        // neighbour's square as on its own.
        let max_scatter = b.square_mm / 4.0;
        if h.max_scatter_mm > max_scatter {
            v.fail(
                "hand.max_scatter_mm",
                format!(
                    "scatter over {max_scatter:.1} mm (a quarter of a square) would set pieces half on the neighbouring square"
                ),
            );
        }

        let ph = &self.physics;
        v.range("physics.step_s", ph.step_s, 1e-4, 0.02);
        if ph.solver_iterations == 0 || ph.solver_iterations > 64 {
            v.fail("physics.solver_iterations", "must be 1..64".into());
        }
        v.range("physics.gravity_m_s2", ph.gravity_m_s2, 0.0, 100.0);

        let r = &self.randomization;
        v.range("randomization.light_intensity", r.light_intensity, 0.0, 0.9);
        v.range(
            "randomization.camera_jitter_mm",
            r.camera_jitter_mm,
            0.0,
            50.0,
        );
        v.range(
            "randomization.camera_jitter_deg",
            r.camera_jitter_deg,
            0.0,
            5.0,
        );
        v.range("randomization.noise_sigma", r.noise_sigma, 0.0, 64.0);
        v.range("randomization.exposure", r.exposure, 0.0, 0.9);
        v.range("randomization.white_balance", r.white_balance, 0.0, 0.5);
        v.range("randomization.lens_k1", r.lens_k1, -0.5, 0.5);
        v.range("randomization.blur_px", r.blur_px, 0.0, 5.0);
        v.problems
    }

    /// Boxes on the table: a real size, on the table, clear of the board
    /// and the graveyards (the arm and the hand work there).
    fn validate_objects(&self, v: &mut Validator) {
        if self.objects.is_empty() {
            return;
        }
        let b = &self.board;
        let c = 4.0 * b.square_mm;
        let t = b.table_half_size_mm;
        let board_half = c + b.frame_width_mm;
        let board_centre = [c + b.shift_mm[0], c + b.shift_mm[1]];
        // The graveyards' extent, where their grids are of a sane size
        // (validate_graveyard names the others).
        let slots = |g: &SlotGrid| g.rows.saturating_mul(g.columns);
        let sane = slots(&self.graveyard.white) <= 1000 && slots(&self.graveyard.black) <= 1000;
        let (gmin, gmax) = if sane {
            crate::sim::world::graveyard_bounds(self)
        } else {
            ([f64::MAX; 2], [f64::MIN; 2])
        };
        for (i, o) in self.objects.iter().enumerate() {
            let f = |field: &str| format!("objects[{i}].{field}");
            for (k, x) in o.size_mm.iter().enumerate() {
                v.range(&f(&format!("size_mm[{k}]")), *x, 1.0, 1000.0);
            }
            v.range(&f("rotation_deg"), o.rotation_deg, -360.0, 360.0);
            // Half the footprint's diagonal: the box stays within it however turned.
            let r = o.size_mm[0].hypot(o.size_mm[1]) / 2.0;
            let [x, y] = o.centre_mm;
            if (x - c).abs() + r > t[0] || (y - c).abs() + r > t[1] {
                v.fail(
                    &f("centre_mm"),
                    format!("'{}' does not stand on the table", o.name),
                );
            }
            // Its centre in the turned board's own axes.
            let (dx, dy) = (x - board_centre[0], y - board_centre[1]);
            let (sin, cos) = (-b.rotation_deg.to_radians()).sin_cos();
            let (u, w) = (cos * dx - sin * dy, sin * dx + cos * dy);
            let clear_of_board = u.abs().max(w.abs()) > board_half + r;
            let clear_of_graveyards =
                x + r < gmin[0] || x - r > gmax[0] || y + r < gmin[1] || y - r > gmax[1];
            if !clear_of_board || !clear_of_graveyards {
                v.fail(
                    &f("centre_mm"),
                    format!(
                        "'{}' stands on the board or a graveyard, where pieces go",
                        o.name
                    ),
                );
            }
        }
    }

    fn validate_graveyard(&self, v: &mut Validator) {
        let board_lo = -self.board.frame_width_mm;
        let board_hi = 8.0 * self.board.square_mm + self.board.frame_width_mm;
        let widest = Role::ALL
            .iter()
            .map(|r| self.pieces.shape(*r).diameter_mm)
            .fold(0.0, f64::max);
        let mut all: Vec<(String, [f64; 2])> = Vec::new();
        for (name, color) in [("white", Color::White), ("black", Color::Black)] {
            let g = self.graveyard.grid(color);
            if g.rows > 16 || g.columns > 16 {
                v.fail(
                    &format!("graveyard.{name}"),
                    format!(
                        "{}×{} slots: at most 16 rows and 16 columns",
                        g.rows, g.columns
                    ),
                );
                continue;
            }
            if g.rows * g.columns < 15 {
                v.fail(
                    &format!("graveyard.{name}"),
                    format!(
                        "{} slots cannot hold the 15 pieces a side can lose",
                        g.rows * g.columns
                    ),
                );
            }
            for (i, s) in g.slots_mm().into_iter().enumerate() {
                all.push((format!("graveyard.{name} slot {i}"), s));
            }
            all.push((
                format!("graveyard.{name}_reserve_queen_mm"),
                self.graveyard.reserve_queen_mm(color),
            ));
        }
        for (field, p) in &all {
            let r = widest / 2.0;
            let overlaps_board = p[0] + r > board_lo
                && p[0] - r < board_hi
                && p[1] + r > board_lo
                && p[1] - r < board_hi;
            if overlaps_board {
                v.fail(field, format!("at {p:?} mm it overlaps the board"));
            }
        }
        for i in 0..all.len() {
            for j in i + 1..all.len() {
                let d = ((all[i].1[0] - all[j].1[0]).powi(2) + (all[i].1[1] - all[j].1[1]).powi(2))
                    .sqrt();
                if d < widest + 2.0 {
                    v.fail(
                        &all[j].0,
                        format!(
                            "only {d:.1} mm from {}: pieces {widest} mm wide would overlap",
                            all[i].0
                        ),
                    );
                }
            }
        }
    }

    fn validate_arm(&self, v: &mut Validator) {
        let a = &self.arm;
        v.positive("arm.plane_height_mm", a.plane_height_mm);
        v.positive("arm.l1_mm", a.l1_mm);
        v.positive("arm.l2_mm", a.l2_mm);
        v.positive("arm.l3_mm", a.l3_mm);
        v.positive("arm.l4_mm", a.l4_mm);
        v.positive("arm.gripper_length_mm", a.gripper_length_mm);
        v.positive("arm.segment_width_mm", a.segment_width_mm);
        v.positive("arm.carry_clearance_mm", a.carry_clearance_mm);
        v.positive("arm.gripper.grip_below_top_mm", a.gripper.grip_below_top_mm);
        let b = &a.as_built;
        for (i, d) in b.lengths_mm.iter().enumerate() {
            v.range(
                &format!("arm.as_built.lengths_mm[{i}]"),
                *d,
                -MAX_AS_BUILT_MM,
                MAX_AS_BUILT_MM,
            );
        }
        for (field, d) in [
            ("arm.as_built.plane_height_mm", b.plane_height_mm),
            ("arm.as_built.base_mm[0]", b.base_mm[0]),
            ("arm.as_built.base_mm[1]", b.base_mm[1]),
        ] {
            v.range(field, d, -MAX_AS_BUILT_MM, MAX_AS_BUILT_MM);
        }
        v.range(
            "arm.as_built.base_heading_deg",
            b.base_heading_deg,
            -MAX_AS_BUILT_DEG,
            MAX_AS_BUILT_DEG,
        );
        for role in Role::ALL {
            let h = self.pieces.shape(role).height_mm;
            if a.gripper.grip_below_top_mm >= 0.8 * h {
                v.fail(
                    "arm.gripper.grip_below_top_mm",
                    format!(
                        "a {} mm {} cannot be held {} mm below its top",
                        h,
                        role_name(role),
                        a.gripper.grip_below_top_mm
                    ),
                );
            }
        }
        let (lo, hi) = (
            -self.board.frame_width_mm,
            8.0 * self.board.square_mm + self.board.frame_width_mm,
        );
        let r = a.segment_width_mm / 2.0;
        if a.base_mm.iter().all(|c| *c + r > lo && *c - r < hi) {
            v.fail(
                "arm.base_mm",
                format!("the base at {:?} mm overlaps the board", a.base_mm),
            );
        }
        let hr = &self.hand.rest_mm;
        if hr[0] > lo
            && hr[0] < hi
            && hr[1] > lo
            && hr[1] < hi
            && hr[2] < 2.0 * self.pieces.tallest_mm()
        {
            v.fail(
                "hand.rest_mm",
                "the hand would rest among the pieces on the board".into(),
            );
        }
        if a.plane_height_mm <= self.pieces.tallest_mm() {
            v.fail(
                "arm.plane_height_mm",
                format!(
                    "segments at {} mm would sweep through the {} mm tallest piece",
                    a.plane_height_mm,
                    self.pieces.tallest_mm()
                ),
            );
        }
        let g = &a.gripper;
        v.range(
            "arm.gripper.opening_at_zero_deg_mm",
            g.opening_at_zero_deg_mm,
            0.0,
            100.0,
        );
        if !(g.opening_mm_per_deg.is_finite() && (0.01..=5.0).contains(&g.opening_mm_per_deg.abs()))
        {
            v.fail(
                "arm.gripper.opening_mm_per_deg",
                format!(
                    "must be 0.01..5 mm/° in size (the servo must open and close the gripper), got {}",
                    g.opening_mm_per_deg
                ),
            );
        }
        v.positive("arm.gripper.finger_length_mm", g.finger_length_mm);
        v.positive("arm.gripper.finger_thickness_mm", g.finger_thickness_mm);
        v.positive("arm.gripper.finger_width_mm", g.finger_width_mm);
        v.positive("arm.gripper.cup_radius_mm", g.cup_radius_mm);
        if !(g.cup_chamfer_mm >= 0.0 && g.cup_chamfer_mm < g.cup_radius_mm) {
            v.fail(
                "arm.gripper.cup_chamfer_mm",
                format!(
                    "must be at least 0 and less than the cup radius {} mm, got {}",
                    g.cup_radius_mm, g.cup_chamfer_mm
                ),
            );
        }
        for (name, shape) in [
            ("pawn", &self.pieces.pawn),
            ("knight", &self.pieces.knight),
            ("bishop", &self.pieces.bishop),
            ("rook", &self.pieces.rook),
            ("queen", &self.pieces.queen),
            ("king", &self.pieces.king),
        ] {
            if shape.diameter_mm / 2.0 > g.cup_radius_mm {
                v.fail(
                    "arm.gripper.cup_radius_mm",
                    format!(
                        "the cups ({} mm) cannot enclose the {name}'s {} mm head",
                        g.cup_radius_mm, shape.diameter_mm
                    ),
                );
            }
        }
        if a.servos.len() != 5 {
            v.fail(
                "arm.servos",
                format!(
                    "expected 5 servos (base, shoulder, wrist, tilt, gripper), found {}",
                    a.servos.len()
                ),
            );
        }
        for (i, (u, s)) in a.start_units.iter().zip(&a.servos).enumerate() {
            if !(u.is_finite() && *u >= s.min_units as f64 && *u <= s.max_units as f64) {
                v.fail(
                    &format!("arm.start_units[{i}]"),
                    format!("{u} is outside servo {}'s limits", i + 1),
                );
            }
        }
        for (i, s) in a.servos.iter().enumerate() {
            let f = |name: &str| format!("arm.servos[{i}].{name}");
            if s.id as usize != i + 1 {
                v.fail(&f("id"), format!("servo {} must have id {}", i + 1, i + 1));
            }
            if s.min_units >= s.max_units {
                v.fail(&f("min_units"), "must be below max_units".into());
            }
            // In i64: p0pos = 2147483647 must not wrap past the range check.
            let lo = s.p0pos as i64 + s.min_units as i64;
            let hi = s.p0pos as i64 + s.max_units as i64;
            if lo < 800 || hi > 5400 {
                v.fail(
                    &f("min_units"),
                    format!(
                        "p0pos {} with limits {}..{} gives {lo}..{hi}, outside the absolute range 800..5400",
                        s.p0pos, s.min_units, s.max_units
                    ),
                );
            }
            v.range(
                &f("max_speed_s_per_60deg"),
                s.max_speed_s_per_60deg,
                0.01,
                10.0,
            );
            v.range(&f("accel_deg_s2"), s.accel_deg_s2, 1.0, 1e6);
            v.range(&f("deadband_units"), s.deadband_units, 0.0, 200.0);
            v.range(&f("backlash_deg"), s.backlash_deg, 0.0, 10.0);
            if s.true_map.scale_deg_per_unit == 0.0 || !s.true_map.scale_deg_per_unit.is_finite() {
                v.fail(&f("true_map.scale_deg_per_unit"), "must be non-zero".into());
            }
            // The map must be monotonic over the travel, or the servo could not hold a position.
            let m = s.true_map;
            let slope = |u: f64| m.scale_deg_per_unit + 3.0 * m.cubic_deg * u * u / 1400f64.powi(3);
            let (s0, s1) = (slope(0.0), slope(1400.0));
            if s0.signum() != s1.signum() {
                v.fail(
                    &f("true_map.cubic_deg"),
                    "the map is not monotonic over ±1400 units".into(),
                );
            }
        }
    }

    fn validate_camera(&self, v: &mut Validator) {
        let c = &self.camera;
        if c.position_mm[2] <= self.pieces.tallest_mm() {
            v.fail(
                "camera.position_mm",
                format!(
                    "camera at z = {} mm is below the top of the pieces (it must look down on the board)",
                    c.position_mm[2]
                ),
            );
        }
        let axis = [
            c.look_at_mm[0] - c.position_mm[0],
            c.look_at_mm[1] - c.position_mm[1],
            c.look_at_mm[2] - c.position_mm[2],
        ];
        if axis[2] >= 0.0 {
            v.fail("camera.look_at_mm", "the camera must look downwards".into());
        }
        let cross = [
            axis[1] * c.up[2] - axis[2] * c.up[1],
            axis[2] * c.up[0] - axis[0] * c.up[2],
            axis[0] * c.up[1] - axis[1] * c.up[0],
        ];
        if cross.iter().map(|x| x * x).sum::<f64>() < 1e-9 {
            v.fail(
                "camera.up",
                "must not be parallel to the optical axis".into(),
            );
        }
        if c.resolution[0] < 16
            || c.resolution[1] < 16
            || c.resolution[0] > 4096
            || c.resolution[1] > 4096
        {
            v.fail(
                "camera.resolution",
                "each side must be 16..4096 pixels".into(),
            );
        }
        v.range("camera.vertical_fov_deg", c.vertical_fov_deg, 1.0, 120.0);
        for (i, x) in c.position_mm.iter().enumerate() {
            v.range(&format!("camera.position_mm[{i}]"), *x, -10_000.0, 10_000.0);
        }
        if c.msaa_samples != 1 && c.msaa_samples != 4 {
            v.fail(
                "camera.msaa_samples",
                format!("must be 1 or 4, got {}", c.msaa_samples),
            );
        }
    }

    /// Centre of a square in the board frame, mm, before board rotation/shift.
    pub fn square_center_in_board(&self, file: u8, rank: u8) -> [f64; 2] {
        let s = self.board.square_mm;
        [(file as f64 + 0.5) * s, (rank as f64 + 0.5) * s]
    }
}

/// What serde lets through but a scene must not have: a number that is not
/// finite (TOML's `nan`, `inf`), and an array of the wrong length (serde
/// reads the first N values of a longer one and ignores the rest). The
/// input is compared with the scene as read back.
fn check_input_shape(
    input: &toml::Value,
    scene: &Scene,
    path: &Path,
    text: &str,
) -> Result<(), SceneError> {
    let read_back = toml::Value::try_from(scene).map_err(|e| SceneError::Parse {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    let mut problem = None;
    shape_problem(input, Some(&read_back), &mut String::new(), &mut problem);
    match problem {
        None => Ok(()),
        Some((field, mut message)) => {
            if let Some(line) = find_key_line(text, &field) {
                message = format!("{message} (line {line})");
            }
            Err(SceneError::Field {
                path: path.to_owned(),
                field: Some(field),
                message,
            })
        }
    }
}

fn shape_problem(
    v: &toml::Value,
    canonical: Option<&toml::Value>,
    at: &mut String,
    problem: &mut Option<(String, String)>,
) {
    if problem.is_some() {
        return;
    }
    match v {
        toml::Value::Float(x) if !x.is_finite() => {
            *problem = Some((at.clone(), format!("must be a finite number, got {x}")));
        }
        toml::Value::Table(t) => {
            for (k, item) in t {
                let len = at.len();
                if !at.is_empty() {
                    at.push('.');
                }
                at.push_str(k);
                let c = canonical.and_then(|c| c.as_table()).and_then(|c| c.get(k));
                shape_problem(item, c, at, problem);
                at.truncate(len);
            }
        }
        toml::Value::Array(a) => {
            if let Some(c) = canonical.and_then(|c| c.as_array()) {
                if c.len() != a.len() {
                    *problem = Some((
                        at.clone(),
                        format!("expected {} values, got {}", c.len(), a.len()),
                    ));
                    return;
                }
            }
            for (i, item) in a.iter().enumerate() {
                let len = at.len();
                at.push_str(&format!("[{i}]"));
                let c = canonical.and_then(|c| c.as_array()).and_then(|c| c.get(i));
                shape_problem(item, c, at, problem);
                at.truncate(len);
            }
        }
        _ => {}
    }
}

/// Lower-case English name of a piece type, as used in scene fields.
pub fn role_name(role: Role) -> &'static str {
    match role {
        Role::Pawn => "pawn",
        Role::Knight => "knight",
        Role::Bishop => "bishop",
        Role::Rook => "rook",
        Role::Queen => "queen",
        Role::King => "king",
    }
}

#[derive(Default)]
struct Validator {
    problems: Vec<Problem>,
}

impl Validator {
    fn fail(&mut self, field: &str, message: String) {
        self.problems.push(Problem {
            field: field.to_string(),
            message,
        });
    }
    fn positive(&mut self, field: &str, x: f64) {
        if !(x.is_finite() && x > 0.0) {
            self.fail(field, format!("must be a positive number, got {x}"));
        }
    }
    fn non_negative(&mut self, field: &str, x: f64) {
        if !(x.is_finite() && x >= 0.0) {
            self.fail(field, format!("must be zero or positive, got {x}"));
        }
    }
    fn range(&mut self, field: &str, x: f64, lo: f64, hi: f64) {
        if !(x.is_finite() && x >= lo && x <= hi) {
            self.fail(field, format!("must be within {lo}..{hi}, got {x}"));
        }
    }
}

pub(crate) fn path_string(p: &serde_path_to_error::Path) -> Option<String> {
    let mut s = String::new();
    for seg in p.iter() {
        match seg {
            serde_path_to_error::Segment::Seq { index } => s.push_str(&format!("[{index}]")),
            serde_path_to_error::Segment::Map { key } => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(key);
            }
            serde_path_to_error::Segment::Enum { variant } => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(variant);
            }
            serde_path_to_error::Segment::Unknown => {}
        }
    }
    (!s.is_empty()).then_some(s)
}

/// Best-effort line of the last key of a dotted field path in a TOML text.
pub(crate) fn find_key_line(text: &str, field: &str) -> Option<usize> {
    let key = field.rsplit('.').next()?.split('[').next()?;
    text.lines()
        .position(|l| {
            let t = l.trim_start();
            t.starts_with(key) && t[key.len()..].trim_start().starts_with('=')
        })
        .map(|i| i + 1)
}

fn resolve_base(
    mut value: toml::Table,
    path: &Path,
    depth: usize,
) -> Result<toml::Table, SceneError> {
    let Some(base) = value.remove("base") else {
        return Ok(value);
    };
    let toml::Value::String(base) = base else {
        return Err(SceneError::Field {
            path: path.to_owned(),
            field: Some("base".into()),
            message: "must be a path string".into(),
        });
    };
    let base_path = path.parent().unwrap_or(Path::new(".")).join(&base);
    if depth >= MAX_BASE_DEPTH {
        return Err(SceneError::BaseCycle {
            path: path.to_owned(),
            base: base_path,
        });
    }
    let base_text = crate::files::read_text_bounded(&base_path, crate::files::MAX_CONFIG_BYTES)
        .map_err(|source| SceneError::Read {
            path: base_path.clone(),
            source,
        })?;
    let base_value: toml::Table = toml::from_str(&base_text).map_err(|e| SceneError::Parse {
        path: base_path.clone(),
        message: e.to_string(),
    })?;
    let mut merged = resolve_base(base_value, &base_path, depth + 1)?;
    merge_tables(&mut merged, value);
    Ok(merged)
}

fn merge_tables(into: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (into.get_mut(&k), v) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge_tables(a, b),
            (Some(toml::Value::Array(a)), toml::Value::Array(b))
                if b.iter().all(|x| x.is_table()) && a.iter().all(|x| x.is_table()) =>
            {
                for (i, item) in b.into_iter().enumerate() {
                    match (a.get_mut(i), item) {
                        (Some(toml::Value::Table(at)), toml::Value::Table(bt)) => {
                            merge_tables(at, bt)
                        }
                        (_, item) => a.push(item),
                    }
                }
            }
            (_, v) => {
                into.insert(k, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_scene_is_valid() {
        let s = Scene::default_scene();
        assert_eq!(s.validate(), vec![]);
    }

    #[test]
    fn unknown_field_is_named() {
        let text =
            DEFAULT_SCENE_TOML.replace("square_mm = 30.0", "square_mm = 30.0\nsquare_size = 3");
        let err = Scene::from_toml_str(&text, Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("x.toml"), "{err}");
        assert!(err.contains("board"), "{err}");
        assert!(err.contains("square_size"), "{err}");
    }

    #[test]
    fn negative_square_is_refused() {
        let mut s = Scene::default_scene();
        s.board.square_mm = -30.0;
        let p = s.validate();
        assert!(p.iter().any(|p| p.field == "board.square_mm"), "{p:?}");
    }

    #[test]
    fn servo_limits_outside_absolute_range_are_refused() {
        let mut s = Scene::default_scene();
        s.arm.servos[2].p0pos = 4500;
        let p = s.validate();
        assert!(
            p.iter().any(|p| p.field == "arm.servos[2].min_units"),
            "{p:?}"
        );
    }

    #[test]
    fn wide_piece_and_low_camera_are_refused() {
        let mut s = Scene::default_scene();
        s.pieces.king.diameter_mm = 31.0;
        s.camera.position_mm[2] = -10.0;
        let p = s.validate();
        assert!(
            p.iter().any(|p| p.field == "pieces.king.diameter_mm"),
            "{p:?}"
        );
        assert!(p.iter().any(|p| p.field == "camera.position_mm"), "{p:?}");
    }

    #[test]
    fn overlapping_bodies_are_refused() {
        let mut s = Scene::default_scene();
        s.arm.base_mm = [120.0, 120.0];
        s.graveyard.black_reserve_queen_mm = s.graveyard.black.slots_mm()[3];
        s.hand.rest_mm = [100.0, 100.0, 20.0];
        let p = s.validate();
        for f in [
            "arm.base_mm",
            "graveyard.black_reserve_queen_mm",
            "hand.rest_mm",
        ] {
            assert!(p.iter().any(|p| p.field == f), "{f}: {p:?}");
        }
    }

    #[test]
    fn objects_on_the_board_or_off_the_table_are_refused() {
        let mut s = Scene::default_scene();
        let book = |centre_mm: [f64; 2], size_mm: [f64; 3]| TableObject {
            name: "book".into(),
            centre_mm,
            size_mm,
            rotation_deg: 10.0,
            rgb: [20, 40, 100],
        };
        s.objects = vec![
            book([-110.0, -70.0], [100.0, 70.0, 20.0]),
            book([120.0, 10.0], [100.0, 70.0, 20.0]),
            book([-60.0, 150.0], [40.0, 40.0, 20.0]),
            book([2000.0, 0.0], [40.0, 40.0, 20.0]),
            book([-110.0, -70.0], [0.0, 70.0, 20.0]),
        ];
        let p = s.validate();
        let fields: Vec<&str> = p.iter().map(|p| p.field.as_str()).collect();
        assert_eq!(
            fields,
            [
                "objects[1].centre_mm",
                "objects[2].centre_mm",
                "objects[3].centre_mm",
                "objects[4].size_mm[0]"
            ],
            "{p:?}"
        );
    }

    #[test]
    fn merge_overrides_array_elements() {
        let mut a: toml::Table = toml::from_str("[[s]]\nx=1\ny=2\n[[s]]\nx=3\ny=4").unwrap();
        let b: toml::Table = toml::from_str("[[s]]\n[[s]]\ny=9").unwrap();
        merge_tables(&mut a, b);
        let s = a["s"].as_array().unwrap();
        assert_eq!(s[0]["y"].as_integer(), Some(2));
        assert_eq!(s[1]["y"].as_integer(), Some(9));
        assert_eq!(s[1]["x"].as_integer(), Some(3));
    }
}

/// What `scene check` reports.
#[derive(Debug, Clone, Serialize)]
pub struct CheckReport {
    pub ok: bool,
    pub path: String,
    pub name: String,
    pub errors: Vec<String>,
    /// Squares the true arm reaches at grasp and carry height for every piece type.
    pub reachable_squares: usize,
    /// Graveyard slots and reserve queens reached likewise, of `off_board_places`.
    pub reachable_off_board: usize,
    pub off_board_places: usize,
    /// Smallest joint margin to a servo limit over all those poses, degrees.
    pub min_joint_margin_deg: f64,
}

/// Loads and validates a scene file for `scene check`: every error as a line
/// naming the file and the field.
pub fn check(path: &Path) -> CheckReport {
    match Scene::load_unvalidated(path) {
        Err(e) => CheckReport {
            ok: false,
            path: path.display().to_string(),
            name: String::new(),
            errors: vec![e.to_string()],
            reachable_squares: 0,
            reachable_off_board: 0,
            off_board_places: 0,
            min_joint_margin_deg: 0.0,
        },
        Ok(scene) => {
            let mut errors: Vec<String> = scene
                .validate()
                .iter()
                .map(|p| format!("{}: {p}", path.display()))
                .collect();
            // Reach needs a sane arm and graveyard; only judge it when they are valid.
            let arm_ok = !errors
                .iter()
                .any(|e| e.contains(": arm.") || e.contains(": graveyard."));
            let reach = arm_ok.then(|| crate::sim::reach::check(&scene));
            if let Some(r) = &reach {
                for p in &r.problems {
                    errors.push(format!("{}: unreachable: {p}", path.display()));
                }
            }
            CheckReport {
                ok: errors.is_empty(),
                path: path.display().to_string(),
                name: scene.name,
                errors,
                reachable_squares: reach.as_ref().map_or(0, |r| r.reachable_squares),
                reachable_off_board: reach.as_ref().map_or(0, |r| r.reachable_off_board),
                off_board_places: reach.as_ref().map_or(0, |r| r.off_board_places),
                min_joint_margin_deg: reach.as_ref().map_or(0.0, |r| r.min_joint_margin_deg),
            }
        }
    }
}
