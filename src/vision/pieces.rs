//! Where each piece stands within its square: the centre of its base, from
//! the blob of its colour's pixels and the parallax of its height.
//!
//! A camera at height C sees a point at height h where the board plane
//! shows the point h/(C − h)·(X − F) further out, F being the camera's foot
//! on the board (for any tilt). A piece's silhouette — its top face and the
//! side turned to the camera — lies between its base and its top's image,
//! so the centroid `m` of its blob, mapped onto the board plane, is
//! `m = X + h·(c·X + w)` for two constants of the camera, `c` (1/mm) and
//! `w` (squares/mm; it also takes the light's constant share of shaded side
//! pixels). Calibration fits both from the 32 pieces of the start position,
//! which stand on their centres; a reading inverts the model:
//! `X = (m − h·w) / (1 + h·c)`.
//!
//! Vision sees the piece's colour only; the height comes from the role the
//! chessboard layer knows is on the square, and the heights from the piece
//! set's own measurements (calibration settings).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use shakmaty::{Board, Color, Role, Square};

use super::board::Homography;
use super::classify::{Class, PixelClasses};

/// The camera's parallax model and the piece set it applies to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Parallax {
    /// c: the centroid's outward shift per mm of height per square from the
    /// board's a1 corner, 1/mm.
    pub per_mm: f64,
    /// w: the centroid's shift per mm of height, squares/mm.
    pub lean_per_mm: [f64; 2],
    /// Heights of pawn, knight, bishop, rook, queen, king, mm.
    pub heights_mm: [f64; 6],
    /// The board's square size, mm (offsets are reported in mm).
    pub square_mm: f64,
    /// RMS of the fit over the calibration frame's pieces, mm.
    pub rms_mm: f64,
}

/// Where a piece was seen: its base's centre, as offset from its square's
/// centre in the board's frame (x along files, y along ranks), mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spot {
    pub square: Square,
    pub offset_mm: [f64; 2],
    /// Pixels in the piece's blob.
    pub pixels: usize,
}

/// The largest shift of a blob's centroid from its square's centre searched,
/// squares (a piece 6 mm off its centre with 8 mm of parallax: 0.47).
const REACH_SQUARES: f64 = 0.7;
/// A blob must have at least this share of a disc of a third of a square.
const MIN_BLOB_SHARE: f64 = 0.3;

impl Parallax {
    pub fn height_mm(&self, role: Role) -> f64 {
        self.heights_mm[role as usize - 1]
    }

    /// What the problems of a loaded model are, by field.
    pub fn check(&self) -> Result<(), String> {
        if !(self.per_mm.is_finite() && self.per_mm.abs() < 0.1) {
            return Err(format!(
                "parallax.per_mm: {} is not a camera's",
                self.per_mm
            ));
        }
        if !self
            .lean_per_mm
            .iter()
            .all(|v| v.is_finite() && v.abs() < 1.0)
        {
            return Err("parallax.lean_per_mm: not a camera's".into());
        }
        if !self
            .heights_mm
            .iter()
            .all(|h| h.is_finite() && *h > 0.0 && *h < 500.0)
        {
            return Err("parallax.heights_mm: each must be a height 0..500 mm".into());
        }
        if !(self.square_mm.is_finite() && (5.0..=200.0).contains(&self.square_mm)) {
            return Err(format!(
                "parallax.square_mm: {} is not 5..200 mm",
                self.square_mm
            ));
        }
        Ok(())
    }

    /// Where the centroid of a piece of height `h` standing at board point
    /// `x` (squares) shows.
    fn seen_at(&self, x: [f64; 2], h: f64) -> [f64; 2] {
        let [wx, wy] = self.lean_per_mm;
        [
            x[0] + h * (self.per_mm * x[0] + wx),
            x[1] + h * (self.per_mm * x[1] + wy),
        ]
    }

    /// The base's centre of a piece of height `h` whose centroid shows at `m`.
    fn base_of(&self, m: [f64; 2], h: f64) -> [f64; 2] {
        let [wx, wy] = self.lean_per_mm;
        let k = 1.0 + h * self.per_mm;
        [(m[0] - h * wx) / k, (m[1] - h * wy) / k]
    }

    /// Fits the model to the pieces of `layout` standing on their centres in
    /// a frame, from their blobs' centroids (board frame, squares).
    pub fn fit(
        centroids: &[(Square, Role, [f64; 2])],
        heights_mm: [f64; 6],
        square_mm: f64,
    ) -> Option<Parallax> {
        if centroids.len() < 6 {
            return None;
        }
        // Unknowns c, wx, wy: dx = h·x·c + h·wx, dy = h·y·c + h·wy.
        let mut ata = Matrix3::zeros();
        let mut atb = Vector3::zeros();
        let height = |r: Role| heights_mm[r as usize - 1];
        let centre = |sq: Square| {
            [
                u8::from(sq.file()) as f64 + 0.5,
                u8::from(sq.rank()) as f64 + 0.5,
            ]
        };
        for (sq, role, m) in centroids {
            let (h, x) = (height(*role), centre(*sq));
            for (row, d) in [
                (Vector3::new(h * x[0], h, 0.0), m[0] - x[0]),
                (Vector3::new(h * x[1], 0.0, h), m[1] - x[1]),
            ] {
                ata += row * row.transpose();
                atb += row * d;
            }
        }
        let sol = ata.try_inverse()? * atb;
        let mut p = Parallax {
            per_mm: sol[0],
            lean_per_mm: [sol[1], sol[2]],
            heights_mm,
            square_mm,
            rms_mm: 0.0,
        };
        let sum: f64 = centroids
            .iter()
            .map(|(sq, role, m)| {
                let b = p.base_of(*m, height(*role));
                let c = centre(*sq);
                (b[0] - c[0]).powi(2) + (b[1] - c[1]).powi(2)
            })
            .sum();
        p.rms_mm = (sum / centroids.len() as f64).sqrt() * square_mm;
        p.check().ok().map(|_| p)
    }

    /// Every piece of `board` located in a frame whose classes are `map`,
    /// under the board homography `h` (squares → pixels). A piece whose
    /// blob cannot be found (covered, fallen, not there) has no spot.
    pub fn locate<C: PixelClasses>(&self, map: &mut C, h: &Homography, board: &Board) -> Vec<Spot> {
        let Some(inv) = h.0.try_inverse() else {
            return Vec::new();
        };
        // Two passes: every blob alone, then each cut from its same-coloured
        // neighbours' by the bisector between their first centroids (two
        // pieces set down touching show one blob).
        let found: Vec<Candidate> = board
            .iter()
            .map(|(square, piece)| {
                let centre = [
                    u8::from(square.file()) as f64 + 0.5,
                    u8::from(square.rank()) as f64 + 0.5,
                ];
                let height_mm = self.height_mm(piece.role);
                let class = if piece.color == Color::White {
                    Class::LightPiece
                } else {
                    Class::DarkPiece
                };
                let seed = self.seen_at(centre, height_mm);
                Candidate {
                    square,
                    class,
                    height_mm,
                    centre,
                    alone: blob_centroid(map, h, &inv, seed, class, &[]).map(|b| b.0),
                }
            })
            .collect();
        let mut spots = Vec::new();
        for (k, c) in found.iter().enumerate() {
            let Some(m1) = c.alone else {
                continue;
            };
            let rivals: Vec<[f64; 2]> = found
                .iter()
                .enumerate()
                .filter(|(j, f)| *j != k && f.class == c.class)
                .filter_map(|(_, f)| f.alone)
                .filter(|m| (m[0] - m1[0]).hypot(m[1] - m1[1]) < 1.5)
                .collect();
            let Some((m, pixels)) = blob_centroid(map, h, &inv, m1, c.class, &rivals) else {
                continue;
            };
            let b = self.base_of(m, c.height_mm);
            spots.push(Spot {
                square: c.square,
                offset_mm: [
                    (b[0] - c.centre[0]) * self.square_mm,
                    (b[1] - c.centre[1]) * self.square_mm,
                ],
                pixels,
            });
        }
        spots
    }
}

/// A piece of the position, and its blob's centroid found alone (board
/// frame, squares).
struct Candidate {
    square: Square,
    class: Class,
    height_mm: f64,
    centre: [f64; 2],
    alone: Option<[f64; 2]>,
}

/// The centroid (board frame, squares) and size of the blob of `class`
/// pixels nearest `seed` (board frame), 4-connected, within
/// `REACH_SQUARES` of it and nearer to it than to any of `rivals` (board
/// frame: the centres of touching blobs of the same colour).
pub fn blob_centroid<C: PixelClasses>(
    map: &mut C,
    h: &Homography,
    inv: &Matrix3<f64>,
    seed: [f64; 2],
    class: Class,
    rivals: &[[f64; 2]],
) -> Option<([f64; 2], usize)> {
    let (w, hgt) = (map.width() as i64, map.height() as i64);
    let s = h.apply(seed);
    if !s.iter().all(|v| v.is_finite()) {
        return None;
    }
    let e = h.apply([seed[0] + 1.0, seed[1]]);
    let px_per_square = (e[0] - s[0]).hypot(e[1] - s[1]);
    if !(2.0..=2000.0).contains(&px_per_square) {
        return None;
    }
    let reach = REACH_SQUARES * px_per_square;
    let (cx, cy) = (s[0], s[1]);
    let x0 = ((cx - reach).floor() as i64).max(0);
    let x1 = ((cx + reach).ceil() as i64).min(w - 1);
    let y0 = ((cy - reach).floor() as i64).max(0);
    let y1 = ((cy + reach).ceil() as i64).min(hgt - 1);
    if x0 > x1 || y0 > y1 {
        return None;
    }
    let bw = (x1 - x0 + 1) as usize;
    let rivals: Vec<[f64; 2]> = rivals.iter().map(|r| h.apply(*r)).collect();
    let inside = |x: i64, y: i64| {
        let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
        let d2 = (px - cx).powi(2) + (py - cy).powi(2);
        x >= x0
            && x <= x1
            && y >= y0
            && y <= y1
            && d2 <= reach * reach
            && rivals
                .iter()
                .all(|r| (px - r[0]).powi(2) + (py - r[1]).powi(2) > d2)
    };
    // The start: the pixel of the class nearest the seed, within half the reach.
    let r0 = (reach / 2.0).ceil() as i64;
    let (sx, sy) = (cx.floor() as i64, cy.floor() as i64);
    let mut start = None;
    let mut best = f64::MAX;
    for y in (sy - r0).max(y0)..=(sy + r0).min(y1) {
        for x in (sx - r0).max(x0)..=(sx + r0).min(x1) {
            let d = (x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2);
            if d < best && map.class_u8(x as usize, y as usize) == class as u8 {
                best = d;
                start = Some((x, y));
            }
        }
    }
    let (sx, sy) = start?;
    let mut seen = vec![false; bw * (y1 - y0 + 1) as usize];
    let idx = |x: i64, y: i64| (y - y0) as usize * bw + (x - x0) as usize;
    let mut stack = vec![(sx, sy)];
    seen[idx(sx, sy)] = true;
    let (mut n, mut sum_x, mut sum_y) = (0usize, 0.0, 0.0);
    while let Some((x, y)) = stack.pop() {
        n += 1;
        sum_x += x as f64 + 0.5;
        sum_y += y as f64 + 0.5;
        for (nx, ny) in [(x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)] {
            if inside(nx, ny)
                && !seen[idx(nx, ny)]
                && map.class_u8(nx as usize, ny as usize) == class as u8
            {
                seen[idx(nx, ny)] = true;
                stack.push((nx, ny));
            }
        }
    }
    let disc = std::f64::consts::PI * (px_per_square / 3.0).powi(2);
    if (n as f64) < MIN_BLOB_SHARE * disc {
        return None;
    }
    let (mx, my) = (sum_x / n as f64, sum_y / n as f64);
    let b = inv * Vector3::new(mx, my, 1.0);
    (b.z.abs() > 1e-12).then(|| ([b.x / b.z, b.y / b.z], n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_model_inverts_and_fits_its_own_centroids() {
        let truth = Parallax {
            per_mm: 0.0021,
            lean_per_mm: [-0.0085, -0.0083],
            heights_mm: [24.0, 30.0, 34.0, 28.0, 40.0, 46.0],
            square_mm: 30.0,
            rms_mm: 0.0,
        };
        let board = Board::default();
        let seen: Vec<(Square, Role, [f64; 2])> = board
            .iter()
            .map(|(sq, p)| {
                let c = [
                    u8::from(sq.file()) as f64 + 0.5,
                    u8::from(sq.rank()) as f64 + 0.5,
                ];
                (sq, p.role, truth.seen_at(c, truth.height_mm(p.role)))
            })
            .collect();
        let fit = Parallax::fit(&seen, truth.heights_mm, 30.0).unwrap();
        assert!((fit.per_mm - truth.per_mm).abs() < 1e-12, "{fit:?}");
        assert!(fit.rms_mm < 1e-9);
        let x = [3.3, 6.1];
        let back = fit.base_of(fit.seen_at(x, 46.0), 46.0);
        assert!((back[0] - x[0]).abs() < 1e-12 && (back[1] - x[1]).abs() < 1e-12);
        assert!(Parallax::fit(&seen[..3], truth.heights_mm, 30.0).is_none());
    }
}
