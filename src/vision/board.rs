//! Layer 2: the board. Finds the dark reference frame's outer corners by
//! searching from the image extremities (the paper), refines each side by a
//! line fit, maps board coordinates to pixels by a homography from the four
//! corners (so rotation and perspective are handled), and reads every
//! square's occupancy from centre-weighted piece-pixel counts.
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
}

/// Buffers reused from frame to frame by [`find_corners`].
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    edge_points: Vec<Point2<f64>>,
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

/// Finds the frame's outer corners in a class map.
///
/// A pixel counts when it and most of its 5×5 neighbourhood are dark-square
/// class (specks of noise do not). The corners are the extreme such pixels
/// along the image diagonals, refined by fitting a line to each side's outer
/// edge and intersecting neighbouring sides.
///
/// # Errors
/// No frame, or a quadrilateral with wildly unequal sides.
pub fn find_corners<C: PixelClasses>(
    mut map: C,
    scratch: &mut Scratch,
) -> Result<ImageCorners, BoardError> {
    let Scratch { edge_points: pts } = scratch;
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
        bound(&mut map, &CORNER_SCANS[0].key),
        bound(&mut map, &CORNER_SCANS[1].key),
        bound(&mut map, &CORNER_SCANS[2].key),
        bound(&mut map, &CORNER_SCANS[3].key),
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
                &mut map,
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
        let samples = (len as usize).min(400);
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
                if block_solid(&mut map, px, py, dark) {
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
            o.0[u8::from(sq.rank()) as usize][u8::from(sq.file()) as usize] =
                if p.color == shakmaty::Color::White {
                    Cell::Light
                } else {
                    Cell::Dark
                };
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

    #[test]
    fn occupancy_field_and_rows() {
        let o = Occupancy::from_board(&shakmaty::Board::default());
        assert_eq!(o.field(), "DDDDDDDD/DDDDDDDD/8/8/8/8/LLLLLLLL/LLLLLLLL");
        assert_eq!(o.rows()[0], "DDDDDDDD");
        assert_eq!(o.rows()[7], "LLLLLLLL");
    }
}
