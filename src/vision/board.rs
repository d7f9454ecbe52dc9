//! Layer 2: the board. Finds the dark reference frame's outer corners by
//! searching from the image extremities (the paper), refines each side by a
//! line fit, maps board coordinates to pixels by a homography from the four
//! corners (so rotation and perspective are handled), and reads every
//! square's occupancy from centre-weighted piece-pixel counts.
//!
//! The paper's search holds only while the board's frame is the darkest
//! thing at the image's extremities. Every quadrilateral it finds must show
//! the checker pattern inside; where it does not (a camera that sees past
//! the table to a dark floor, a dark book beside the board), the frame is
//! found by its shape: each connected region of dark pixels on a coarse
//! grid is a candidate, the paper's search runs inside each, and the one
//! whose squares show the checker pattern best is the board.
//!
//! Board coordinates here are in **squares**: the playing area spans 0..8 on
//! both axes (a1 at the origin corner), the frame's outer edge lies at
//! −f and 8+f with f = frame width / square size.

use nalgebra::{Matrix3, Point2, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

use super::classify::{Class, PixelClasses};

/// A projective map from board coordinates (squares) to pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Homography(pub Matrix3<f64>);

impl Homography {
    /// The homography taking `src[i]` to `dst[i]` (DLT, h33 = 1); `None` if degenerate.
    pub fn from_points(src: &[Point2<f64>; 4], dst: &[Point2<f64>; 4]) -> Option<Homography> {
        let mut a = SMatrix::<f64, 8, 8>::zeros();
        let mut b = SVector::<f64, 8>::zeros();
        for i in 0..4 {
            let (x, y) = (src[i].x, src[i].y);
            let (u, v) = (dst[i].x, dst[i].y);
            let r = 2 * i;
            a.set_row(
                r,
                &nalgebra::RowSVector::<f64, 8>::from_row_slice(&[
                    x,
                    y,
                    1.0,
                    0.0,
                    0.0,
                    0.0,
                    -u * x,
                    -u * y,
                ]),
            );
            a.set_row(
                r + 1,
                &nalgebra::RowSVector::<f64, 8>::from_row_slice(&[
                    0.0,
                    0.0,
                    0.0,
                    x,
                    y,
                    1.0,
                    -v * x,
                    -v * y,
                ]),
            );
            b[r] = u;
            b[r + 1] = v;
        }
        let h = a.lu().solve(&b)?;
        if !h.iter().all(|v| v.is_finite()) {
            return None;
        }
        Some(Homography(Matrix3::new(
            h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], 1.0,
        )))
    }

    /// Pixel of a board point.
    #[inline]
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        let v = self.0 * Vector3::new(p[0], p[1], 1.0);
        [v.x / v.z, v.y / v.z]
    }
}

/// Outer corners of the frame in the image: top-left, top-right, bottom-right, bottom-left.
pub type ImageCorners = [Point2<f64>; 4];

/// Why no board was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BoardError {
    #[error("no board in the frame: fewer than {min} solid dark-frame pixels")]
    NoFrame { min: usize },
    #[error("the frame's corners do not form a plausible board (sides {sides:?} px)")]
    Implausible { sides: [f64; 4] },
    #[error(
        "no dark region of the frame shows the board's checker pattern inside (best score {score:.2}, {MIN_CHECKER_SCORE} needed): something covers the board, or the colours need calibrating"
    )]
    NoChecker { score: f64 },
}

/// Buffers reused from frame to frame by [`find_corners`].
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    edge_points: Vec<Point2<f64>>,
    /// Region label of each coarse-grid cell (0: not dark).
    labels: Vec<u32>,
    stack: Vec<usize>,
    /// The corners the shape search found last: the next frame looks
    /// there first (camera and board stand still).
    last_by_shape: Option<ImageCorners>,
}

/// Least [`checker_score`] of a board: well under a clear board's (≈ 0.9),
/// well over anything else dark (≈ 0), and met with an arm or a hand over
/// half the squares.
pub const MIN_CHECKER_SCORE: f64 = 0.3;

/// Finds the frame's outer corners: the paper's search over the whole
/// image where what it finds shows the checker pattern inside, else the
/// best of the dark regions by shape (`corners_by_shape`). Once found by
/// shape, the next frame is searched first where the board was.
///
/// `frame_ratio` is the frame's width in squares.
///
/// # Errors
/// No frame, a quadrilateral with wildly unequal sides, or no dark region
/// with the checker pattern inside.
pub fn find_corners<C: PixelClasses>(
    mut map: C,
    frame_ratio: f64,
    scratch: &mut Scratch,
) -> Result<ImageCorners, BoardError> {
    let fast = extreme_corners(&mut map, scratch);
    if let Ok(corners) = &fast {
        if checker_score(&mut map, corners, frame_ratio) >= MIN_CHECKER_SCORE {
            return fast;
        }
    }
    // Where an earlier frame's clear board was found by its shape.
    if let Some(last) = scratch.last_by_shape {
        if let Some((corners, score)) = corners_within(&mut map, &last, frame_ratio, scratch) {
            if score >= MIN_CHECKER_SCORE {
                return Ok(corners);
            }
        }
    }
    match corners_by_shape(&mut map, frame_ratio, scratch) {
        // Nothing dark but the board: what the paper's search found (a
        // hand or the arm over the board), as ever.
        None => fast,
        Some((corners, score)) if score >= MIN_CHECKER_SCORE => {
            if score >= CLEAR_BOARD_SCORE {
                scratch.last_by_shape = Some(corners);
            }
            Ok(corners)
        }
        Some((_, score)) => Err(BoardError::NoChecker { score }),
    }
}

/// A board found by its shape with at least this [`checker_score`] is
/// clear (nothing over its frame's corners): the next frames look there.
const CLEAR_BOARD_SCORE: f64 = 0.8;

/// How plainly the quadrilateral `corners` (the frame's outer corners,
/// clockwise from top-left) holds a board: four points near the corners of
/// each of its 64 squares and 64 points along the middle of the frame,
/// each the class the board shows there or not. (Agreeing − disagreeing) /
/// all points, for the parity that fits better (either corner may be a1),
/// so 1 is a clear board, 0 a dark region of no pattern; pieces, a hand
/// or an arm over a point neither agree nor disagree.
pub fn checker_score<C: PixelClasses>(
    map: &mut C,
    corners: &ImageCorners,
    frame_ratio: f64,
) -> f64 {
    let Some(h) = board_homography(corners, Orientation { a1_corner: 0 }, frame_ratio) else {
        return 0.0;
    };
    let (w, hgt) = (map.width() as f64, map.height() as f64);
    let (light, dark) = (Class::LightSquare as u8, Class::DarkSquare as u8);
    let mut class_at = |p: [f64; 2]| -> Option<u8> {
        let [x, y] = h.apply(p);
        (x >= 0.0 && y >= 0.0 && x < w && y < hgt).then(|| map.class_u8(x as usize, y as usize))
    };
    // Votes for "square (0, 0) is dark" and against.
    let (mut even_dark, mut odd_dark, mut points) = (0i32, 0i32, 0i32);
    for rank in 0..8 {
        for file in 0..8 {
            let even = (file + rank) % 2 == 0;
            for (dx, dy) in [(0.15, 0.15), (0.85, 0.15), (0.15, 0.85), (0.85, 0.85)] {
                points += 1;
                let vote = match class_at([file as f64 + dx, rank as f64 + dy]) {
                    Some(c) if c == dark => 1,
                    Some(c) if c == light => -1,
                    _ => 0,
                };
                if even {
                    even_dark += vote;
                    odd_dark -= vote;
                } else {
                    even_dark -= vote;
                    odd_dark += vote;
                }
            }
        }
    }
    let mut frame = 0i32;
    let mid = -frame_ratio / 2.0;
    for k in 0..16 {
        let s = (k as f64 + 0.5) / 2.0;
        for p in [[s, mid], [s, 8.0 - mid], [mid, s], [8.0 - mid, s]] {
            points += 1;
            frame += match class_at(p) {
                Some(c) if c == dark => 1,
                Some(c) if c == light => -1,
                _ => 0,
            };
        }
    }
    (even_dark.max(odd_dark) + frame) as f64 / points as f64
}

/// Pixels per coarse-grid cell of [`corners_by_shape`]: a frame 10 pixels
/// wide still joins up.
const SHAPE_GRID_PX: usize = 4;

/// The frame found by its shape: the connected regions of dark-square
/// cells on a coarse grid (8-connected), the largest first; in each
/// region's neighbourhood the paper's search ([`extreme_corners`]) finds
/// its corners, and the region whose corners frame the best checker
/// pattern wins. `None` when nothing else large is dark (the paper's
/// search on the whole image saw the same) or no region gives plausible
/// corners.
fn corners_by_shape<C: PixelClasses>(
    map: &mut C,
    frame_ratio: f64,
    scratch: &mut Scratch,
) -> Option<(ImageCorners, f64)> {
    const G: usize = SHAPE_GRID_PX;
    let (w, h) = (map.width(), map.height());
    let (gw, gh) = (w / G, h / G);
    let dark = Class::DarkSquare as u8;
    let labels = &mut scratch.labels;
    labels.clear();
    labels.extend((0..gw * gh).map(|i| {
        let (gx, gy) = (i % gw, i / gw);
        u32::from(map.class_u8_once(gx * G + G / 2, gy * G + G / 2) == dark)
    }));
    // Each region: its cells' count and extreme cells along the image
    // diagonals (the paper's keys: x + y, y − x, −(x + y), x − y).
    struct Region {
        cells: usize,
        extremes: [(i64, usize, usize); 4],
    }
    let mut regions: Vec<Region> = Vec::new();
    let keys: [fn(i64, i64) -> i64; 4] = CORNER_SCANS.map(|c| c.key);
    for start in 0..labels.len() {
        if labels[start] != 1 {
            continue;
        }
        let id = regions.len() as u32 + 2;
        labels[start] = id;
        scratch.stack.clear();
        scratch.stack.push(start);
        let mut region = Region {
            cells: 0,
            extremes: [(i64::MAX, 0, 0); 4],
        };
        while let Some(i) = scratch.stack.pop() {
            let (gx, gy) = (i % gw, i / gw);
            region.cells += 1;
            for (k, key) in keys.iter().enumerate() {
                let v = key(gx as i64, gy as i64);
                if v < region.extremes[k].0 {
                    region.extremes[k] = (v, gx, gy);
                }
            }
            for (dx, dy) in [
                (-1, -1),
                (0, -1),
                (1, -1),
                (-1, 0),
                (1, 0),
                (-1, 1),
                (0, 1),
                (1, 1),
            ] {
                let (nx, ny) = (gx as i64 + dx, gy as i64 + dy);
                if nx < 0 || ny < 0 || nx >= gw as i64 || ny >= gh as i64 {
                    continue;
                }
                let j = ny as usize * gw + nx as usize;
                if labels[j] == 1 {
                    labels[j] = id;
                    scratch.stack.push(j);
                }
            }
        }
        regions.push(region);
    }
    // A board's frame alone is ≈ 4 × 40 cells at 160 pixels a side.
    regions.retain(|r| r.cells >= 40);
    if regions.len() < 2 {
        // Only the board is dark: the paper's search already saw it all.
        return None;
    }
    regions.sort_by_key(|r| std::cmp::Reverse(r.cells));
    let rough: Vec<[Point2<f64>; 4]> = regions
        .iter()
        .take(8)
        .map(|r| {
            r.extremes
                .map(|(_, gx, gy)| Point2::new((gx * G + G / 2) as f64, (gy * G + G / 2) as f64))
        })
        .collect();
    let mut best: Option<(ImageCorners, f64)> = None;
    for outline in &rough {
        let Some((corners, score)) = corners_within(map, outline, frame_ratio, scratch) else {
            continue;
        };
        if best.is_none_or(|b| score > b.1) {
            best = Some((corners, score));
        }
    }
    best
}

/// The paper's search inside a quadrilateral `outline` (a dark region's
/// extreme points), widened by two grid cells all round (the cells'
/// centres lie up to a cell inside the region's edge): the corners found
/// and their [`checker_score`].
fn corners_within<C: PixelClasses>(
    map: &mut C,
    outline: &[Point2<f64>; 4],
    frame_ratio: f64,
    scratch: &mut Scratch,
) -> Option<(ImageCorners, f64)> {
    let centre = outline
        .iter()
        .fold(nalgebra::Vector2::zeros(), |a, p| a + p.coords)
        / 4.0;
    let widen = (2 * SHAPE_GRID_PX) as f64 * std::f64::consts::SQRT_2;
    let around = outline.map(|p| {
        let out = p.coords - centre;
        Point2::from(p.coords + out / out.norm().max(1.0) * widen)
    });
    let mut inside = Masked {
        inner: &mut *map,
        quad: around,
    };
    let corners = extreme_corners(&mut inside, scratch).ok()?;
    Some((corners, checker_score(map, &corners, frame_ratio)))
}

/// Pixel classes seen through a convex quadrilateral: everything outside it
/// is *other*.
struct Masked<'m, C> {
    inner: &'m mut C,
    /// Corners in order around it.
    quad: [Point2<f64>; 4],
}

impl<C> Masked<'_, C> {
    /// The pixels of row `y` whose centres lie inside the quadrilateral.
    fn row_span(&self, y: usize) -> Option<(usize, usize)> {
        let yc = y as f64 + 0.5;
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for k in 0..4 {
            let (a, b) = (self.quad[k], self.quad[(k + 1) % 4]);
            if (a.y <= yc) != (b.y <= yc) {
                let x = a.x + (yc - a.y) / (b.y - a.y) * (b.x - a.x);
                lo = lo.min(x);
                hi = hi.max(x);
            }
        }
        if lo > hi {
            return None;
        }
        let first = (lo - 0.5).ceil().max(0.0);
        let last = (hi - 0.5).floor();
        (last >= first).then_some((first as usize, last as usize))
    }
}

impl<C: PixelClasses> PixelClasses for Masked<'_, C> {
    fn width(&self) -> usize {
        self.inner.width()
    }
    fn height(&self) -> usize {
        self.inner.height()
    }
    #[inline]
    fn class_u8(&mut self, x: usize, y: usize) -> u8 {
        match self.row_span(y) {
            Some((a, b)) if (a..=b).contains(&x) => self.inner.class_u8(x, y),
            _ => Class::Other as u8,
        }
    }
    #[inline]
    fn class_u8_once(&mut self, x: usize, y: usize) -> u8 {
        match self.row_span(y) {
            Some((a, b)) if (a..=b).contains(&x) => self.inner.class_u8_once(x, y),
            _ => Class::Other as u8,
        }
    }
    fn find_in_row(
        &mut self,
        y: usize,
        x0: usize,
        x1: usize,
        backwards: bool,
        class: u8,
    ) -> Option<usize> {
        let (a, b) = self.row_span(y)?;
        let (x0, x1) = (x0.max(a), x1.min(b));
        if x0 > x1 {
            return None;
        }
        self.inner.find_in_row(y, x0, x1, backwards, class)
    }
}

/// How the extreme solid pixel of one image corner is searched: its key
/// (smaller is more extreme; ±x ± y), rows from the bottom up or the top
/// down, each row from its right or left end.
struct CornerScan {
    key: fn(i64, i64) -> i64,
    bottom_up: bool,
    from_right: bool,
}

/// Top-left (min x + y), top-right (min y − x), bottom-right (max x + y),
/// bottom-left (min x − y).
const CORNER_SCANS: [CornerScan; 4] = [
    CornerScan {
        key: |x, y| x + y,
        bottom_up: false,
        from_right: false,
    },
    CornerScan {
        key: |x, y| y - x,
        bottom_up: false,
        from_right: true,
    },
    CornerScan {
        key: |x, y| -(x + y),
        bottom_up: true,
        from_right: true,
    },
    CornerScan {
        key: |x, y| x - y,
        bottom_up: true,
        from_right: false,
    },
];

/// The paper's search for the frame's outer corners in a class map (the
/// fast path of [`find_corners`], which checks what it finds).
///
/// A pixel counts when it and most of its 5×5 neighbourhood are dark-square
/// class (specks of noise do not). The corners are the extreme such pixels
/// along the image diagonals, refined by fitting a line to each side's outer
/// edge and intersecting neighbouring sides.
///
/// # Errors
/// No frame, or a quadrilateral with wildly unequal sides.
pub fn extreme_corners<C: PixelClasses>(
    map: &mut C,
    scratch: &mut Scratch,
) -> Result<ImageCorners, BoardError> {
    let pts = &mut scratch.edge_points;
    let (w, h) = (map.width(), map.height());
    let dark = Class::DarkSquare as u8;
    // Is there a frame at all? Dark pixels on every eighth pixel of every
    // eighth row (a 64th of the frame) stand for 64 pixels each.
    const S: usize = 8;
    let mut grid_dark: Vec<(i64, i64)> = Vec::new();
    for y in (0..h).step_by(S) {
        for x in (0..w).step_by(S) {
            if map.class_u8_once(x, y) == dark {
                grid_dark.push((x as i64, y as i64));
            }
        }
    }
    let dark_seen = grid_dark.len();
    let min = 200;
    if dark_seen * S * S < min {
        return Err(BoardError::NoFrame { min });
    }
    // A pixel is solid when it and 20 of the 25 pixels of its 5×5 block
    // are dark-square class (specks of noise are not).
    #[inline]
    fn block_solid<C: PixelClasses>(map: &mut C, x: usize, y: usize, dark: u8) -> bool {
        let (w, h) = (map.width(), map.height());
        if x < 2 || y < 2 || x + 3 > w || y + 3 > h || map.class_u8_once(x, y) != dark {
            return false;
        }
        // Stops as soon as the answer is known: a sixth pixel that is not
        // dark, or the twentieth that is.
        let (mut hits, mut misses) = (0u32, 0u32);
        for yy in y - 2..y + 3 {
            for xx in x - 2..x + 3 {
                if map.class_u8(xx, yy) == dark {
                    hits += 1;
                    if hits == 20 {
                        return true;
                    }
                } else {
                    misses += 1;
                    if misses == 6 {
                        return false;
                    }
                }
            }
        }
        false
    }
    // The first solid pixel of row y within x0..=x1 (from x1 down when backwards).
    fn first_solid<C: PixelClasses>(
        map: &mut C,
        y: usize,
        x0: usize,
        x1: usize,
        backwards: bool,
        dark: u8,
    ) -> Option<usize> {
        let (mut lo, mut hi) = (x0, x1);
        while lo <= hi {
            let x = map.find_in_row(y, lo, hi, backwards, dark)?;
            if block_solid(map, x, y, dark) {
                return Some(x);
            }
            if backwards {
                if x == 0 {
                    return None;
                }
                hi = x - 1;
            } else {
                lo = x + 1;
            }
        }
        None
    }
    // The extreme solid pixels along the image diagonals (what a raster
    // scan of every pixel would find, ties to the smaller y): rows scanned
    // from each image corner's side, each row only as far as it could still
    // beat the best so far, so only the pixels outside the frame's corners
    // are looked at, in memory order.
    let (x_lo, x_hi, y_lo, y_hi) = (2i64, w as i64 - 3, 2i64, h as i64 - 3);
    if x_hi < x_lo || y_hi < y_lo {
        return Err(BoardError::NoFrame { min });
    }
    // A bound for each scan: the best-keyed dark grid pixels that are solid
    // (a real solid pixel, so the scans below stay exact; none: no bound).
    let bound = |map: &mut C, key: &dyn Fn(i64, i64) -> i64| -> Option<i64> {
        let mut few: Vec<(i64, i64, i64)> = Vec::with_capacity(17);
        for &(x, y) in &grid_dark {
            let k = key(x, y);
            if few.len() < 16 || k < few[few.len() - 1].0 {
                let at = few.partition_point(|c| c.0 <= k);
                few.insert(at, (k, x, y));
                few.truncate(16);
            }
        }
        few.iter()
            .find(|(_, x, y)| block_solid(map, *x as usize, *y as usize, dark))
            .map(|c| c.0)
    };
    let bounds = [
        bound(map, &CORNER_SCANS[0].key),
        bound(map, &CORNER_SCANS[1].key),
        bound(map, &CORNER_SCANS[2].key),
        bound(map, &CORNER_SCANS[3].key),
    ];
    let mut scan = |c: &CornerScan, bound: Option<i64>| -> Option<(usize, usize)> {
        let mut best: Option<(i64, usize, usize)> = None;
        let rows: Box<dyn Iterator<Item = i64>> = if c.bottom_up {
            Box::new((y_lo..=y_hi).rev())
        } else {
            Box::new(y_lo..=y_hi)
        };
        for y in rows {
            // key(x, y) = ±x + key(0, y): the x range that can still beat
            // the best (tie it, for the bound and for rows scanned upwards).
            let (limit, strict) = match (best, bound) {
                (Some((k, _, _)), _) => (k, !c.bottom_up),
                (None, Some(k)) => (k, false),
                (None, None) => (i64::MAX / 4, false),
            };
            let base = (c.key)(0, y);
            let (x0, x1) = if c.from_right {
                ((base - limit + strict as i64).max(x_lo), x_hi)
            } else {
                (x_lo, (limit - base - strict as i64).min(x_hi))
            };
            if x0 > x1 {
                break;
            }
            if let Some(x) = first_solid(
                map,
                y as usize,
                x0 as usize,
                x1 as usize,
                c.from_right,
                dark,
            ) {
                best = Some(((c.key)(x as i64, y), x, y as usize));
            }
        }
        best.map(|(_, x, y)| (x, y))
    };
    let corners_found = [
        scan(&CORNER_SCANS[0], bounds[0]),
        scan(&CORNER_SCANS[1], bounds[1]),
        scan(&CORNER_SCANS[2], bounds[2]),
        scan(&CORNER_SCANS[3], bounds[3]),
    ];
    let [Some(tl), Some(tr), Some(br), Some(bl)] = corners_found else {
        return Err(BoardError::NoFrame { min });
    };
    let best = [tl, tr, br, bl].map(|(x, y)| (0i64, x, y));
    let rough: [Point2<f64>; 4] = best.map(|(_, x, y)| Point2::new(x as f64 + 0.5, y as f64 + 0.5));
    // Refine: fit a line to each side's outer edge.
    let mut lines = [(Point2::origin(), nalgebra::Vector2::zeros()); 4];
    for side in 0..4 {
        let a = rough[side];
        let b = rough[(side + 1) % 4];
        let along = b - a;
        let len = along.norm();
        if len < 10.0 {
            return Err(BoardError::Implausible { sides: [len; 4] });
        }
        let t = along / len;
        // Outward normal (image y down; corners run clockwise on screen).
        let n = nalgebra::Vector2::new(t.y, -t.x);
        pts.clear();
        // One edge point every other pixel: the line through 150–200
        // points is within 0.05 px of the line through every pixel's.
        let samples = (len as usize / 2).min(200);
        for k in 0..samples {
            let s = 0.1 + 0.8 * k as f64 / samples as f64;
            let base = a + along * s;
            // Walk inward from outside until the first solid dark pixel.
            let mut found = None;
            for step in -12..=12 {
                let p = base - n * step as f64;
                if p.x < 0.0 || p.y < 0.0 {
                    continue;
                }
                // Non-negative: truncation is the floor.
                let (px, py) = (p.x as usize, p.y as usize);
                if px >= w || py >= h {
                    continue;
                }
                if block_solid(map, px, py, dark) {
                    // The first "solid" pixel centre lies 1.5 px inside the edge
                    // (its 5×5 block needs four dark rows).
                    found = Some(Point2::new(px as f64 + 0.5, py as f64 + 0.5) + n * 1.5);
                    break;
                }
            }
            if let Some(p) = found {
                pts.push(p);
            }
        }
        if pts.len() < 10 {
            lines[side] = (a, t);
            continue;
        }
        // Total least squares line through the edge points.
        let c = pts
            .iter()
            .fold(nalgebra::Vector2::zeros(), |acc, p| acc + p.coords)
            / pts.len() as f64;
        let mut m = nalgebra::Matrix2::zeros();
        for p in pts.iter() {
            let d = p.coords - c;
            m += d * d.transpose();
        }
        let eig = m.symmetric_eigen();
        let i = if eig.eigenvalues[0] > eig.eigenvalues[1] {
            0
        } else {
            1
        };
        let dir = eig.eigenvectors.column(i).into_owned();
        lines[side] = (Point2::from(c), dir);
    }
    let mut corners = rough;
    for (k, corner) in corners.iter_mut().enumerate() {
        // Corner k is where side k−1 (ending at k) meets side k (starting at k).
        let (p1, d1) = lines[(k + 3) % 4];
        let (p2, d2) = lines[k];
        let det = d1.x * (-d2.y) - d1.y * (-d2.x);
        if det.abs() > 1e-9 {
            let r = p2 - p1;
            let s = (r.x * (-d2.y) - r.y * (-d2.x)) / det;
            let q = p1 + d1 * s;
            if (q - *corner).norm() < 8.0 {
                *corner = q;
            }
        }
    }
    let sides: [f64; 4] = [0, 1, 2, 3].map(|i| (corners[(i + 1) % 4] - corners[i]).norm());
    let (lo, hi) = (
        sides.iter().cloned().fold(f64::MAX, f64::min),
        sides.iter().cloned().fold(0.0, f64::max),
    );
    if lo < 40.0 || hi / lo > 1.3 {
        return Err(BoardError::Implausible { sides });
    }
    Ok(corners)
}

/// Which image corner (0 = top-left, clockwise) holds the a1 corner of the board.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Orientation {
    pub a1_corner: u8,
}

/// The homography board (squares) → pixels for found corners.
pub fn board_homography(
    corners: &ImageCorners,
    orientation: Orientation,
    frame_ratio: f64,
) -> Option<Homography> {
    let f = frame_ratio;
    // Board corners clockwise as seen from above, starting at a1: a1, a8, h8, h1.
    let board = [
        Point2::new(-f, -f),
        Point2::new(-f, 8.0 + f),
        Point2::new(8.0 + f, 8.0 + f),
        Point2::new(8.0 + f, -f),
    ];
    let mut dst = [Point2::origin(); 4];
    for (i, d) in dst.iter_mut().enumerate() {
        *d = corners[(orientation.a1_corner as usize + i) % 4];
    }
    Homography::from_points(&board, &dst)
}

/// What a square shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Cell {
    Empty,
    Light,
    Dark,
}

impl Cell {
    /// What a piece of `color` shows: White's pieces are light, Black's dark.
    pub fn of(color: shakmaty::Color) -> Cell {
        match color {
            shakmaty::Color::White => Cell::Light,
            shakmaty::Color::Black => Cell::Dark,
        }
    }

    pub fn to_char(self) -> char {
        match self {
            Cell::Empty => '.',
            Cell::Light => 'L',
            Cell::Dark => 'D',
        }
    }
}

/// An 8×8 occupancy grid, indexed `[rank][file]` from rank 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Occupancy(pub [[Cell; 8]; 8]);

impl Occupancy {
    pub fn empty() -> Occupancy {
        Occupancy([[Cell::Empty; 8]; 8])
    }

    /// From a chess board: White's pieces are light, Black's dark.
    pub fn from_board(board: &shakmaty::Board) -> Occupancy {
        let mut o = Occupancy::empty();
        for (sq, p) in board.iter() {
            o.0[u8::from(sq.rank()) as usize][u8::from(sq.file()) as usize] = Cell::of(p.color);
        }
        o
    }

    /// Rows from rank 8 to rank 1, files a→h, as `.`/`L`/`D` strings.
    pub fn rows(&self) -> Vec<String> {
        (0..8)
            .rev()
            .map(|r| self.0[r].iter().map(|c| c.to_char()).collect())
            .collect()
    }

    /// A FEN-like board field of the occupancy (`L`/`D` for pieces).
    pub fn field(&self) -> String {
        let mut s = String::new();
        for r in (0..8).rev() {
            let mut gap = 0;
            for f in 0..8 {
                match self.0[r][f] {
                    Cell::Empty => gap += 1,
                    c => {
                        if gap > 0 {
                            s.push_str(&gap.to_string());
                            gap = 0;
                        }
                        s.push(c.to_char());
                    }
                }
            }
            if gap > 0 {
                s.push_str(&gap.to_string());
            }
            if r > 0 {
                s.push('/');
            }
        }
        s
    }
}

/// Per-square evidence: weighted shares of light-piece, dark-piece and other pixels.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SquareEvidence {
    pub light: f64,
    pub dark: f64,
    pub other: f64,
}

/// Sample points of the centre-weighted window, in square units around the
/// square's centre, with their weights (1 − (r/R)²).
#[derive(Debug, Clone)]
pub struct Window {
    points: Vec<([f64; 2], f64)>,
    total: f64,
}

impl Window {
    /// A window of radius `radius` squares sampled on an n×n grid.
    pub fn new(radius: f64, n: usize) -> Window {
        let mut points = Vec::with_capacity(n * n);
        for i in 0..n {
            for j in 0..n {
                let dx = (i as f64 + 0.5) / n as f64 * 2.0 - 1.0;
                let dy = (j as f64 + 0.5) / n as f64 * 2.0 - 1.0;
                let r2 = dx * dx + dy * dy;
                if r2 < 1.0 {
                    points.push(([dx * radius, dy * radius], 1.0 - r2));
                }
            }
        }
        let total = points.iter().map(|p| p.1).sum();
        Window { points, total }
    }

    /// Evidence of the square at (file, rank) under a homography.
    pub fn evidence<C: PixelClasses>(
        &self,
        map: &mut C,
        h: &Homography,
        file: usize,
        rank: usize,
    ) -> SquareEvidence {
        self.evidence_with(map, h, &self.offsets(h), file, rank)
    }

    /// The window's points through the linear part of `h`: the image of a
    /// point is then `h(centre) + offset` in projective coordinates, exact.
    fn offsets(&self, h: &Homography) -> Vec<[f64; 3]> {
        let m = &h.0;
        self.points
            .iter()
            .map(|(p, _)| {
                [
                    m[(0, 0)] * p[0] + m[(0, 1)] * p[1],
                    m[(1, 0)] * p[0] + m[(1, 1)] * p[1],
                    m[(2, 0)] * p[0] + m[(2, 1)] * p[1],
                ]
            })
            .collect()
    }

    fn evidence_with<C: PixelClasses>(
        &self,
        map: &mut C,
        h: &Homography,
        offsets: &[[f64; 3]],
        file: usize,
        rank: usize,
    ) -> SquareEvidence {
        let (cx, cy) = (file as f64 + 0.5, rank as f64 + 0.5);
        let base = h.0 * Vector3::new(cx, cy, 1.0);
        let (w, hgt) = (map.width() as f64, map.height() as f64);
        // Weight seen of each class, indexed by its byte (classes the
        // classifier does not give land in the spare last slot).
        let mut by_class = [0.0f64; Class::ALL.len() + 1];
        for ((_, wgt), o) in self.points.iter().zip(offsets) {
            let inv_z = 1.0 / (base.z + o[2]);
            let (x, y) = ((base.x + o[0]) * inv_z, (base.y + o[1]) * inv_z);
            if x < 0.0 || y < 0.0 || x >= w || y >= hgt {
                continue;
            }
            let c = (map.class_u8_once(x as usize, y as usize) as usize).min(Class::ALL.len());
            by_class[c] += wgt;
        }
        let seen: f64 = by_class.iter().sum();
        let t = if seen > 0.0 { seen } else { self.total };
        SquareEvidence {
            light: by_class[Class::LightPiece as usize] / t,
            dark: by_class[Class::DarkPiece as usize] / t,
            other: by_class[Class::Other as usize] / t,
        }
    }
}

/// Reads the 8×8 occupancy: a square is occupied when its piece share exceeds
/// `occupied_threshold`; the colour is the larger share.
pub fn occupancy<C: PixelClasses>(
    mut map: C,
    h: &Homography,
    window: &Window,
    occupied_threshold: f64,
) -> (Occupancy, [[SquareEvidence; 8]; 8]) {
    let mut o = Occupancy::empty();
    let mut ev = [[SquareEvidence::default(); 8]; 8];
    let offsets = window.offsets(h);
    for (rank, row) in ev.iter_mut().enumerate() {
        for (file, cell) in row.iter_mut().enumerate() {
            let e = window.evidence_with(&mut map, h, &offsets, file, rank);
            *cell = e;
            if e.light + e.dark > occupied_threshold {
                o.0[rank][file] = if e.light >= e.dark {
                    Cell::Light
                } else {
                    Cell::Dark
                };
            }
        }
    }
    (o, ev)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::classify::ClassMap;

    #[test]
    fn homography_maps_its_four_points() {
        let src = [
            Point2::new(0.0, 0.0),
            Point2::new(8.0, 0.0),
            Point2::new(8.0, 8.0),
            Point2::new(0.0, 8.0),
        ];
        let dst = [
            Point2::new(10.0, 300.0),
            Point2::new(310.0, 290.0),
            Point2::new(300.0, 5.0),
            Point2::new(20.0, 12.0),
        ];
        let h = Homography::from_points(&src, &dst).unwrap();
        for i in 0..4 {
            let p = h.apply([src[i].x, src[i].y]);
            assert!((p[0] - dst[i].x).abs() < 1e-9 && (p[1] - dst[i].y).abs() < 1e-9);
        }
    }

    /// A class map of a board (frame 12 px, squares 24 px, its outer
    /// corner at `origin`) on a table, with dark-square pixels in `dark`
    /// rectangles (x0, y0, x1, y1) besides.
    fn board_map(origin: (usize, usize), dark: &[(usize, usize, usize, usize)]) -> ClassMap {
        let (w, h) = (640usize, 480usize);
        let (frame, square) = (12usize, 24usize);
        let side = 2 * frame + 8 * square;
        let mut classes = vec![Class::Other as u8; w * h];
        for y in 0..h {
            for x in 0..w {
                let c = &mut classes[y * w + x];
                if dark
                    .iter()
                    .any(|r| x >= r.0 && x < r.2 && y >= r.1 && y < r.3)
                {
                    *c = Class::DarkSquare as u8;
                }
                let (Some(u), Some(v)) = (x.checked_sub(origin.0), y.checked_sub(origin.1)) else {
                    continue;
                };
                if u >= side || v >= side {
                    continue;
                }
                *c = if u < frame || v < frame || u >= side - frame || v >= side - frame {
                    Class::DarkSquare as u8
                } else if ((u - frame) / square + (v - frame) / square) % 2 == 0 {
                    Class::LightSquare as u8
                } else {
                    Class::DarkSquare as u8
                };
            }
        }
        ClassMap {
            width: w as u32,
            height: h as u32,
            classes,
        }
    }

    #[test]
    fn the_frame_is_found_by_its_shape_among_dark_things() {
        let origin = (210, 130);
        let side = 24.0 * 8.0 + 24.0;
        let want = [(0.0, 0.0), (side, 0.0), (side, side), (0.0, side)]
            .map(|(x, y)| Point2::new(origin.0 as f64 + x, origin.1 as f64 + y));
        let ratio = 0.5;
        // Alone on the table, the paper's search finds it.
        let alone = board_map(origin, &[]);
        let fast = extreme_corners(&mut &alone, &mut Scratch::default()).unwrap();
        assert!(checker_score(&mut &alone, &fast, ratio) > 0.9);
        // A dark floor past the table's left and right edges and a dark
        // book beside the board: the image's extreme dark pixels are theirs.
        let cluttered = board_map(
            origin,
            &[(0, 0, 60, 480), (580, 0, 640, 480), (90, 370, 180, 440)],
        );
        let paper = extreme_corners(&mut &cluttered, &mut Scratch::default());
        let fooled = match &paper {
            Ok(corners) => checker_score(&mut &cluttered, corners, ratio) < MIN_CHECKER_SCORE,
            Err(_) => true,
        };
        assert!(fooled, "the paper's search is not fooled: {paper:?}");
        let found = find_corners(&cluttered, ratio, &mut Scratch::default()).unwrap();
        for (f, w) in found.iter().zip(&want) {
            assert!((f - w).norm() < 1.5, "corner {f:?}, want {w:?}");
        }
        // Only dark things, no board: no checker pattern.
        let no_board = board_map((700, 700), &[(0, 0, 60, 480), (200, 100, 400, 300)]);
        assert!(matches!(
            find_corners(&no_board, ratio, &mut Scratch::default()),
            Err(BoardError::NoChecker { .. } | BoardError::Implausible { .. })
        ));
    }

    #[test]
    fn occupancy_field_and_rows() {
        let o = Occupancy::from_board(&shakmaty::Board::default());
        assert_eq!(o.field(), "DDDDDDDD/DDDDDDDD/8/8/8/8/LLLLLLLL/LLLLLLLL");
        assert_eq!(o.rows()[0], "DDDDDDDD");
        assert_eq!(o.rows()[7], "LLLLLLLL");
    }
}
