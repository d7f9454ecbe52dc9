//! Vision calibration: the class colour domains, the board's orientation and
//! the occupancy threshold, computed from one frame of a known layout and
//! stored as TOML.
//!
//! From pixels only: the central part of the frame is split into light and
//! dark squares by brightness (Otsu), which finds the dark frame; then each
//! of the four orientations is tried, and the one where the squares' parity
//! and the layout's light/dark pieces agree with the pixels wins. Samples
//! then come from empty squares (square classes), occupied squares' centres
//! (piece classes) and the ring outside the frame (*other*). Finally the
//! calibration frame itself must read back exactly as the layout.

// Grid loops index [rank][file] arrays by their chess coordinates on purpose.
#![allow(clippy::needless_range_loop)]

use std::path::Path;

use image::RgbImage;
use nalgebra::{Point2, Vector3};
use serde::{Deserialize, Serialize};
use shakmaty::Board;

use super::board::{self, Cell, Homography, Occupancy, Orientation, Window};
use super::classify::{feature, Class, ClassMap, Classifier, Domain};
use super::pieces::{self, Parallax};

/// The most equal readings a move may need (a few frames; at 10 frames a
/// second this is 5 s).
pub const MAX_DEBOUNCE_FRAMES: usize = 50;

/// Everything vision needs besides the frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisionCalibration {
    /// Frame size this calibration was made for, pixels.
    pub resolution: [u32; 2],
    /// Reference frame width / square size (a ruler measurement of the board).
    pub frame_ratio: f64,
    /// Image corner (0 top-left, clockwise) where the a1 corner of the board lies.
    pub a1_corner: u8,
    /// Mahalanobis radius of a class domain, standard deviations.
    pub max_distance: f64,
    /// Radius of the centre-weighted window, squares.
    pub window_radius: f64,
    /// A square is occupied when its weighted piece share exceeds this.
    pub occupied_threshold: f64,
    /// A frame is occluded when the weighted share of *other* pixels over the
    /// board's squares exceeds this on any square.
    pub occluded_square_share: f64,
    /// Consecutive identical readings before a move is accepted.
    pub debounce_frames: usize,
    pub domains: Vec<Domain>,
    /// Where pieces stand within their squares ([`super::pieces`]); absent
    /// when the calibration was made without the piece set's heights.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parallax: Option<Parallax>,
}

/// Why calibration or loading failed.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("{path}: cannot read the vision calibration: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not a vision calibration: {message}")]
    Parse { path: String, message: String },
    #[error("{path}: invalid vision calibration: {message}")]
    Invalid { path: String, message: String },
    #[error("calibration frame: {0}")]
    Board(#[from] board::BoardError),
    #[error("calibration frame: {0}")]
    Frame(String),
}

impl VisionCalibration {
    /// Loads a calibration file.
    ///
    /// # Errors
    /// Unreadable, not TOML, unknown fields, or nonsense values (named).
    pub fn load(path: &Path) -> Result<VisionCalibration, CalibrationError> {
        let p = path.display().to_string();
        let text = crate::files::read_text_bounded(path, crate::files::MAX_CONFIG_BYTES).map_err(
            |source| CalibrationError::Read {
                path: p.clone(),
                source,
            },
        )?;
        let cal: VisionCalibration =
            toml::from_str(&text).map_err(|e| CalibrationError::Parse {
                path: p.clone(),
                message: e.to_string(),
            })?;
        cal.check()
            .map_err(|message| CalibrationError::Invalid { path: p, message })?;
        Ok(cal)
    }

    /// Writes the calibration as TOML.
    ///
    /// # Errors
    /// The file cannot be written.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        let text = toml::to_string_pretty(self).map_err(std::io::Error::other)?;
        crate::files::write_atomic(
            path,
            format!("# marineblue vision calibration (written by `marineblue calibrate vision`)\n{text}")
                .as_bytes(),
        )
    }

    fn check(&self) -> Result<(), String> {
        if self.resolution.iter().any(|r| !(16..=4096).contains(r)) {
            return Err(format!(
                "resolution: each side must be 16..4096 pixels, got {:?}",
                self.resolution
            ));
        }
        if !(0.5..=20.0).contains(&self.max_distance) {
            return Err(format!(
                "max_distance: {} is not 0.5..20 standard deviations",
                self.max_distance
            ));
        }
        if !(0.0..=1.0).contains(&self.occluded_square_share) {
            return Err(format!(
                "occluded_square_share: {} is not a share 0..1",
                self.occluded_square_share
            ));
        }
        if !(1..=MAX_DEBOUNCE_FRAMES).contains(&self.debounce_frames) {
            return Err(format!(
                "debounce_frames: {} is not 1..{MAX_DEBOUNCE_FRAMES}",
                self.debounce_frames
            ));
        }
        if self.domains.len() > 64 {
            return Err(format!("domains: {} is more than 64", self.domains.len()));
        }
        if !(0.0..=2.0).contains(&self.frame_ratio) {
            return Err(format!("frame_ratio: {} is not 0..2", self.frame_ratio));
        }
        if let Some(p) = &self.parallax {
            p.check()?;
        }
        if self.a1_corner > 3 {
            return Err(format!("a1_corner: {} is not 0..3", self.a1_corner));
        }
        if !(0.05..=0.5).contains(&self.window_radius) {
            return Err(format!(
                "window_radius: {} is not 0.05..0.5",
                self.window_radius
            ));
        }
        if !(0.0..1.0).contains(&self.occupied_threshold) {
            return Err(format!(
                "occupied_threshold: {} is not 0..1",
                self.occupied_threshold
            ));
        }
        for c in [
            Class::LightSquare,
            Class::DarkSquare,
            Class::LightPiece,
            Class::DarkPiece,
        ] {
            if !self.domains.iter().any(|d| d.class == c) {
                return Err(format!("domains: no domain for {c:?}"));
            }
        }
        for (i, d) in self.domains.iter().enumerate() {
            if d.mean
                .iter()
                .chain(d.inv_cov.iter())
                .any(|v| !v.is_finite())
            {
                return Err(format!("domains[{i}]: non-finite numbers"));
            }
            // An inverse covariance is symmetric positive definite: its
            // diagonal is positive and so are its leading minors.
            let m = nalgebra::Matrix3::from_row_slice(&d.inv_cov);
            let minor2 = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
            if m[(0, 0)] <= 0.0 || minor2 <= 0.0 || m.determinant() <= 0.0 {
                return Err(format!(
                    "domains[{i}].inv_cov: not an inverse covariance (positive definite)"
                ));
            }
            if !(0.0..=1.0).contains(&d.mean[2]) {
                return Err(format!(
                    "domains[{i}].mean: brightness {} is not 0..1",
                    d.mean[2]
                ));
            }
        }
        // Light is lighter than dark: domains swapped between two classes
        // would read every square and piece the wrong way round.
        let brightness = |c: Class| {
            let v: Vec<f64> = self
                .domains
                .iter()
                .filter(|d| d.class == c)
                .map(|d| d.mean[2])
                .collect();
            v.iter().sum::<f64>() / v.len().max(1) as f64
        };
        for (light, dark) in [
            (Class::LightSquare, Class::DarkSquare),
            (Class::LightPiece, Class::DarkPiece),
        ] {
            if brightness(light) <= brightness(dark) {
                return Err(format!(
                    "domains: the {light:?} domain (brightness {:.2}) is not brighter than the {dark:?} one ({:.2}): classes swapped?",
                    brightness(light),
                    brightness(dark)
                ));
            }
        }
        Ok(())
    }

    pub fn orientation(&self) -> Orientation {
        Orientation {
            a1_corner: self.a1_corner,
        }
    }

    pub fn classifier(&self) -> Classifier {
        Classifier::new(&self.domains, self.max_distance)
    }
}

/// Settings of a calibration run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationSettings {
    pub frame_ratio: f64,
    pub max_distance: f64,
    pub window_radius: f64,
    pub debounce_frames: usize,
    /// The piece set's heights (pawn, knight, bishop, rook, queen, king)
    /// and the board's square size, mm, measured with a ruler: with them
    /// vision also learns where pieces stand within their squares.
    pub pieces: Option<([f64; 6], f64)>,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        CalibrationSettings {
            frame_ratio: 0.5,
            max_distance: 4.0,
            window_radius: 0.38,
            debounce_frames: 2,
            pieces: None,
        }
    }
}

/// Otsu's threshold of brightness values 0..=255.
fn otsu(hist: &[u64; 256]) -> u8 {
    let total: u64 = hist.iter().sum();
    let sum: f64 = hist
        .iter()
        .enumerate()
        .map(|(i, c)| i as f64 * *c as f64)
        .sum();
    let (mut w0, mut s0, mut best, mut t) = (0.0, 0.0, -1.0, 0u8);
    for (i, c) in hist.iter().enumerate() {
        w0 += *c as f64;
        if w0 == 0.0 {
            continue;
        }
        let w1 = total as f64 - w0;
        if w1 == 0.0 {
            break;
        }
        s0 += i as f64 * *c as f64;
        let (m0, m1) = (s0 / w0, (sum - s0) / w1);
        let between = w0 * w1 * (m0 - m1).powi(2);
        if between > best {
            best = between;
            t = i as u8;
        }
    }
    t
}

fn pixel(img: &RgbImage, p: [f64; 2]) -> Option<[u8; 3]> {
    let (x, y) = (p[0].floor(), p[1].floor());
    if x < 0.0 || y < 0.0 || x >= img.width() as f64 || y >= img.height() as f64 {
        return None;
    }
    Some(img.get_pixel(x as u32, y as u32).0)
}

/// Feature samples of a disc (radius in squares) around a board point.
fn disc_samples(
    img: &RgbImage,
    h: &Homography,
    centre: [f64; 2],
    radius: f64,
    out: &mut Vec<Vector3<f64>>,
) {
    let n = 9;
    for i in 0..n {
        for j in 0..n {
            let dx = (i as f64 + 0.5) / n as f64 * 2.0 - 1.0;
            let dy = (j as f64 + 0.5) / n as f64 * 2.0 - 1.0;
            if dx * dx + dy * dy > 1.0 {
                continue;
            }
            if let Some(px) = pixel(
                img,
                h.apply([centre[0] + dx * radius, centre[1] + dy * radius]),
            ) {
                out.push(feature(px));
            }
        }
    }
}

/// Samples of the four classes from a frame under a board homography, using
/// only the squares for which `use_square(file, rank)` is true.
///
/// Square classes come from empty squares' windows. Piece classes come from
/// occupied squares' windows too, but only from pixels far from both square
/// domains, so a piece's shaded side counts as well as its top.
pub fn sample_classes(
    img: &RgbImage,
    h: &Homography,
    layout: &Board,
    use_square: impl Fn(usize, usize) -> bool,
) -> [Vec<Vector3<f64>>; 4] {
    let mut s: [Vec<Vector3<f64>>; 4] = Default::default();
    let square = |file: usize, rank: usize| {
        shakmaty::Square::from_coords(
            shakmaty::File::new(file as u32),
            shakmaty::Rank::new(rank as u32),
        )
    };
    let mut occupied = Vec::new();
    for rank in 0..8 {
        for file in 0..8 {
            if !use_square(file, rank) {
                continue;
            }
            let c = [file as f64 + 0.5, rank as f64 + 0.5];
            match layout.piece_at(square(file, rank)) {
                Some(p) => occupied.push((c, p.color)),
                None => {
                    let k = if (file + rank) % 2 == 1 { 0 } else { 1 };
                    disc_samples(img, h, c, 0.38, &mut s[k]);
                }
            }
        }
    }
    let squares: Vec<Domain> = [(Class::LightSquare, 0), (Class::DarkSquare, 1)]
        .iter()
        .filter_map(|(c, k)| Domain::fit(*c, &s[*k]))
        .collect();
    let mut window = Vec::new();
    for (c, color) in occupied {
        let k = if color == shakmaty::Color::White {
            2
        } else {
            3
        };
        window.clear();
        disc_samples(img, h, c, 0.33, &mut window);
        let before = s[k].len();
        s[k].extend(
            window
                .iter()
                .filter(|f| squares.len() < 2 || squares.iter().all(|d| d.distance2(f) > 36.0)),
        );
        if s[k].len() == before {
            // Square domains unknown or the piece looks like the square: take its centre.
            disc_samples(img, h, c, 0.1, &mut s[k]);
        }
    }
    s
}

/// Fits the four board classes (plus optional *other* samples) to domains.
pub fn fit_domains(
    samples: &[Vec<Vector3<f64>>; 4],
    other: &[Vector3<f64>],
) -> Result<Vec<Domain>, CalibrationError> {
    let classes = [
        Class::LightSquare,
        Class::DarkSquare,
        Class::LightPiece,
        Class::DarkPiece,
    ];
    let mut domains = Vec::with_capacity(5);
    for (k, c) in classes.iter().enumerate() {
        domains.push(Domain::fit(*c, &samples[k]).ok_or_else(|| {
            CalibrationError::Frame(format!("too few {c:?} pixels to fit its colour domain"))
        })?);
    }
    if let Some(d) = Domain::fit_robust(Class::Other, other) {
        domains.push(d);
    }
    Ok(domains)
}

/// Calibrates from one frame showing `layout` (the start position, or any
/// position the user names).
///
/// # Errors
/// No board found, an orientation that matches nothing, or a calibration that
/// cannot read its own frame back.
pub fn calibrate(
    img: &RgbImage,
    layout: &Board,
    settings: CalibrationSettings,
) -> Result<VisionCalibration, CalibrationError> {
    let (w, h) = img.dimensions();
    // 1. Light/dark squares by brightness in the middle quarter of the
    // frame (the start position's empty ranks; all board as long as the
    // board spans more than a third of the view).
    let mut hist = [0u64; 256];
    let (x0, x1, y0, y1) = (w * 3 / 8, w * 5 / 8, h * 3 / 8, h * 5 / 8);
    for y in y0..y1 {
        for x in x0..x1 {
            let p = img.get_pixel(x, y).0;
            hist[*p.iter().max().unwrap_or(&0) as usize] += 1;
        }
    }
    let t = otsu(&hist);
    let (mut light, mut dark) = (Vec::new(), Vec::new());
    for y in (y0..y1).step_by(2) {
        for x in (x0..x1).step_by(2) {
            let p = img.get_pixel(x, y).0;
            let f = feature(p);
            if *p.iter().max().unwrap_or(&0) > t {
                light.push(f);
            } else {
                dark.push(f);
            }
        }
    }
    let boot = [
        Domain::fit(Class::LightSquare, &light).ok_or_else(|| {
            CalibrationError::Frame("no light squares in the middle of the frame".into())
        })?,
        Domain::fit(Class::DarkSquare, &dark).ok_or_else(|| {
            CalibrationError::Frame("no dark squares in the middle of the frame".into())
        })?,
    ];
    let boot_classifier = Classifier::new(&boot, 3.0);
    let mut map = ClassMap {
        width: w,
        height: h,
        classes: Vec::new(),
    };
    boot_classifier.classify_into(img.as_raw(), &mut map.classes);
    let corners = board::find_corners(&map, settings.frame_ratio, &mut board::Scratch::default())?;
    let (a1_corner, hm) = orient(img, &corners, layout, settings.frame_ratio)?;

    // 3. Samples and domains; *other* from the ring just outside the frame.
    let samples = sample_classes(img, &hm, layout, |_, _| true);
    let mut other = Vec::new();
    let f = settings.frame_ratio;
    for i in 0..64 {
        let s = -f + (8.0 + 2.0 * f) * (i as f64 + 0.5) / 64.0;
        for off in [0.4, 0.8] {
            for p in [
                [s, -f - off],
                [s, 8.0 + f + off],
                [-f - off, s],
                [8.0 + f + off, s],
            ] {
                if let Some(px) = pixel(img, hm.apply(p)) {
                    other.push(feature(px));
                }
            }
        }
    }
    let domains = fit_domains(&samples, &other)?;
    finish(img, &hm, a1_corner, layout, domains, settings)
}

/// A colour sample a person took by clicking on a frame: the class they
/// say the pixel shows, and where (pixels).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClickSample {
    pub class: Class,
    pub x: u32,
    pub y: u32,
}

/// Radius of the pixel disc one click samples, pixels.
pub const CLICK_RADIUS_PX: i64 = 3;

/// Calibrates from one frame showing `layout` with the colour domains taken
/// from a person's clicks (the paper's GUI procedure): every click samples a
/// small disc of pixels for its class; the board is then found with those
/// domains, oriented, and the occupancy threshold fitted as in [`calibrate`].
/// At least one click per board class is needed (*other* is optional).
///
/// # Errors
/// A class with no clicks, no board found with the clicked colours, or a
/// calibration that cannot read its own frame back.
pub fn calibrate_from_clicks(
    img: &RgbImage,
    layout: &Board,
    clicks: &[ClickSample],
    settings: CalibrationSettings,
) -> Result<VisionCalibration, CalibrationError> {
    let domains = domains_from_clicks(img, clicks)?;
    let (w, h) = img.dimensions();
    let classifier = Classifier::new(&domains, settings.max_distance);
    let mut map = ClassMap {
        width: w,
        height: h,
        classes: Vec::new(),
    };
    classifier.classify_into(img.as_raw(), &mut map.classes);
    let corners = board::find_corners(&map, settings.frame_ratio, &mut board::Scratch::default()).map_err(|e| {
        CalibrationError::Frame(format!(
            "{e} with the clicked colours: the board's dark frame is found as dark-square pixels, so click on the frame as dark-square too"
        ))
    })?;
    let (a1_corner, hm) = orient(img, &corners, layout, settings.frame_ratio)?;
    finish(img, &hm, a1_corner, layout, domains, settings)
}

/// The colour domains of clicked samples (a disc of [`CLICK_RADIUS_PX`]
/// around each click); *other* only where it was clicked.
///
/// # Errors
/// A board class with no clicks.
pub fn domains_from_clicks(
    img: &RgbImage,
    clicks: &[ClickSample],
) -> Result<Vec<Domain>, CalibrationError> {
    let (w, h) = img.dimensions();
    let mut samples: [Vec<Vector3<f64>>; 5] = Default::default();
    for c in clicks {
        for dy in -CLICK_RADIUS_PX..=CLICK_RADIUS_PX {
            for dx in -CLICK_RADIUS_PX..=CLICK_RADIUS_PX {
                let (x, y) = (c.x as i64 + dx, c.y as i64 + dy);
                if dx * dx + dy * dy > CLICK_RADIUS_PX * CLICK_RADIUS_PX
                    || x < 0
                    || y < 0
                    || x >= w as i64
                    || y >= h as i64
                {
                    continue;
                }
                samples[c.class as usize].push(feature(img.get_pixel(x as u32, y as u32).0));
            }
        }
    }
    let mut domains = Vec::with_capacity(5);
    for class in Class::ALL {
        let s = &samples[class as usize];
        let fitted = if class == Class::Other {
            Domain::fit_robust(class, s)
        } else {
            Domain::fit(class, s)
        };
        match fitted {
            Some(d) => domains.push(d),
            None if class == Class::Other => {}
            None => {
                return Err(CalibrationError::Frame(format!(
                    "no samples of {class:?}: click on at least one {} pixel",
                    match class {
                        Class::LightSquare => "light square",
                        Class::DarkSquare => "dark square",
                        Class::LightPiece => "light piece",
                        _ => "dark piece",
                    }
                )))
            }
        }
    }
    Ok(domains)
}

/// The orientation whose squares' parity and pieces' lightness agree with
/// the layout: the a1 corner and the board homography.
fn orient(
    img: &RgbImage,
    corners: &board::ImageCorners,
    layout: &Board,
    frame_ratio: f64,
) -> Result<(u8, Homography), CalibrationError> {
    let mut best: Option<(f64, u8, Homography)> = None;
    for k in 0..4u8 {
        let Some(hm) = board::board_homography(corners, Orientation { a1_corner: k }, frame_ratio)
        else {
            continue;
        };
        let s = sample_classes(img, &hm, layout, |_, _| true);
        let mean_v = |v: &Vec<Vector3<f64>>| {
            if v.is_empty() {
                0.0
            } else {
                v.iter().map(|f| f.z).sum::<f64>() / v.len() as f64
            }
        };
        let score = (mean_v(&s[0]) - mean_v(&s[1])) + (mean_v(&s[2]) - mean_v(&s[3]));
        if best.as_ref().is_none_or(|b| score > b.0) {
            best = Some((score, k, hm));
        }
    }
    let (_, a1_corner, hm) =
        best.ok_or_else(|| CalibrationError::Frame("degenerate board corners".into()))?;
    Ok((a1_corner, hm))
}

/// The calibration from its domains: the occupancy threshold between the
/// emptiest occupied and the fullest empty square, then the read-back check.
fn finish(
    img: &RgbImage,
    hm: &Homography,
    a1_corner: u8,
    layout: &Board,
    domains: Vec<Domain>,
    settings: CalibrationSettings,
) -> Result<VisionCalibration, CalibrationError> {
    let (w, h) = img.dimensions();
    let mut cal = VisionCalibration {
        resolution: [w, h],
        frame_ratio: settings.frame_ratio,
        a1_corner,
        max_distance: settings.max_distance,
        window_radius: settings.window_radius,
        occupied_threshold: 0.0,
        occluded_square_share: 0.25,
        debounce_frames: settings.debounce_frames,
        domains,
        parallax: None,
    };
    let mut map = ClassMap {
        width: w,
        height: h,
        classes: Vec::new(),
    };
    cal.classifier()
        .classify_into(img.as_raw(), &mut map.classes);
    let window = Window::new(cal.window_radius, 16);
    let (_, evidence) = board::occupancy(&map, hm, &window, 0.5);
    let want = Occupancy::from_board(layout);
    let (mut max_empty, mut min_full) = (0.0f64, 1.0f64);
    for r in 0..8 {
        for fl in 0..8 {
            let share = evidence[r][fl].light + evidence[r][fl].dark;
            if want.0[r][fl] == Cell::Empty {
                max_empty = max_empty.max(share);
            } else {
                min_full = min_full.min(share);
            }
        }
    }
    if min_full <= max_empty {
        return Err(CalibrationError::Frame(format!(
            "occupied and empty squares overlap (fullest empty {max_empty:.2}, emptiest occupied {min_full:.2})"
        )));
    }
    cal.occupied_threshold = (max_empty + min_full) / 2.0;
    let (read, _) = board::occupancy(&map, hm, &window, cal.occupied_threshold);
    if read != want {
        return Err(CalibrationError::Frame(format!(
            "the calibration frame reads {} instead of {}",
            read.field(),
            want.field()
        )));
    }
    // Without a parallax model vision still reads the board; the robot then
    // aims at the squares' centres (a set whose pieces show no clean blobs).
    if let Some((heights_mm, square_mm)) = settings.pieces {
        cal.parallax = fit_parallax(&map, hm, layout, heights_mm, square_mm).ok();
    }
    Ok(cal)
}

/// The parallax model from the calibration frame's pieces, which stand on
/// their squares' centres.
///
/// # Errors
/// A piece whose blob is not found, or centroids no camera explains.
fn fit_parallax(
    map: &ClassMap,
    hm: &Homography,
    layout: &Board,
    heights_mm: [f64; 6],
    square_mm: f64,
) -> Result<Parallax, CalibrationError> {
    let inv =
        hm.0.try_inverse()
            .ok_or_else(|| CalibrationError::Frame("the board's homography is singular".into()))?;
    let mut classes = map;
    let mut seen = Vec::new();
    for (sq, piece) in layout.iter() {
        let class = if piece.color == shakmaty::Color::White {
            Class::LightPiece
        } else {
            Class::DarkPiece
        };
        let centre = [
            u8::from(sq.file()) as f64 + 0.5,
            u8::from(sq.rank()) as f64 + 0.5,
        ];
        let (m, _) =
            pieces::blob_centroid(&mut classes, hm, &inv, centre, class, &[]).ok_or_else(|| {
                CalibrationError::Frame(format!("the piece on {sq} shows no blob of its colour"))
            })?;
        seen.push((sq, piece.role, m));
    }
    Parallax::fit(&seen, heights_mm, square_mm).ok_or_else(|| {
        CalibrationError::Frame(
            "the pieces' positions fit no camera's parallax (heights given for another set?)"
                .into(),
        )
    })
}

/// Domains and occupancy threshold fitted on the chosen squares of a frame
/// whose board region is already known (no corner finding): the classification
/// and occupancy layers alone, e.g. for a rectified real frame.
///
/// # Errors
/// Too few pixels of a class, or occupied and empty squares that overlap.
pub fn fit_on_region(
    img: &RgbImage,
    h: &Homography,
    layout: &Board,
    use_square: impl Fn(usize, usize) -> bool + Copy,
    max_distance: f64,
    window_radius: f64,
) -> Result<(Classifier, f64), CalibrationError> {
    let samples = sample_classes(img, h, layout, use_square);
    let domains = fit_domains(&samples, &[])?;
    let classifier = Classifier::new(&domains, max_distance);
    let mut map = ClassMap {
        width: img.width(),
        height: img.height(),
        classes: Vec::new(),
    };
    classifier.classify_into(img.as_raw(), &mut map.classes);
    let window = Window::new(window_radius, 16);
    let (_, evidence) = board::occupancy(&map, h, &window, 0.5);
    let (mut max_empty, mut min_full) = (0.0f64, 1.0f64);
    for rank in 0..8 {
        for file in 0..8 {
            if !use_square(file, rank) {
                continue;
            }
            let share = evidence[rank][file].light + evidence[rank][file].dark;
            let sq = shakmaty::Square::from_coords(
                shakmaty::File::new(file as u32),
                shakmaty::Rank::new(rank as u32),
            );
            if layout.piece_at(sq).is_some() {
                min_full = min_full.min(share);
            } else {
                max_empty = max_empty.max(share);
            }
        }
    }
    if min_full <= max_empty {
        return Err(CalibrationError::Frame(format!(
            "occupied and empty squares overlap (fullest empty {max_empty:.2}, emptiest occupied {min_full:.2})"
        )));
    }
    Ok((classifier, (max_empty + min_full) / 2.0))
}

/// The board homography of a rectified frame whose squares are `square_px`
/// wide with rank 8 at the top (e.g. the Raspberry Turk frame).
pub fn rectified_homography(square_px: f64) -> Homography {
    let src = [
        Point2::new(0.0, 0.0),
        Point2::new(8.0, 0.0),
        Point2::new(8.0, 8.0),
        Point2::new(0.0, 8.0),
    ];
    let s = 8.0 * square_px;
    let dst = [
        Point2::new(0.0, s),
        Point2::new(s, s),
        Point2::new(s, 0.0),
        Point2::new(0.0, 0.0),
    ];
    Homography::from_points(&src, &dst).expect("a square maps to a square")
}
