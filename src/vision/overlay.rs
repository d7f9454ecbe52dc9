//! Pictures a person checks when calibrating (the paper's Figures 3 and 4):
//! the classification map, and the frame with the found corners, the square
//! grid and each square's verdict.

use image::{Rgb, RgbImage};

use super::board::Cell;
use super::Reading;

fn put(img: &mut RgbImage, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

fn line(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], c: [u8; 3]) {
    let n = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil() as usize).max(1);
    for i in 0..=n {
        let t = i as f64 / n as f64;
        put(
            img,
            (a[0] + (b[0] - a[0]) * t).round() as i64,
            (a[1] + (b[1] - a[1]) * t).round() as i64,
            c,
        );
    }
}

fn ring(img: &mut RgbImage, centre: [f64; 2], r: f64, c: [u8; 3]) {
    let n = (r * 8.0).ceil() as usize;
    for i in 0..n {
        let a = i as f64 / n as f64 * std::f64::consts::TAU;
        for dr in [0.0, 1.0] {
            put(
                img,
                (centre[0] + (r + dr) * a.cos()).round() as i64,
                (centre[1] + (r + dr) * a.sin()).round() as i64,
                c,
            );
        }
    }
}

/// The frame with corners (magenta crosses), grid (yellow) and verdicts:
/// a white ring for a light piece, a black ring for a dark one, a small green
/// dot for an empty square; red squares were occluded.
pub fn annotate(frame: &RgbImage, reading: &Reading, frame_ratio: f64) -> RgbImage {
    let mut img = frame.clone();
    let h = &reading.homography;
    for i in 0..=8 {
        let t = i as f64;
        line(
            &mut img,
            h.apply([t, 0.0]),
            h.apply([t, 8.0]),
            [255, 230, 0],
        );
        line(
            &mut img,
            h.apply([0.0, t]),
            h.apply([8.0, t]),
            [255, 230, 0],
        );
    }
    let f = frame_ratio;
    let outer = [[-f, -f], [-f, 8.0 + f], [8.0 + f, 8.0 + f], [8.0 + f, -f]];
    for k in 0..4 {
        line(
            &mut img,
            h.apply(outer[k]),
            h.apply(outer[(k + 1) % 4]),
            [255, 0, 255],
        );
    }
    for c in &reading.corners {
        for d in -6..=6 {
            put(
                &mut img,
                c.x.round() as i64 + d,
                c.y.round() as i64,
                [255, 0, 255],
            );
            put(
                &mut img,
                c.x.round() as i64,
                c.y.round() as i64 + d,
                [255, 0, 255],
            );
        }
    }
    let px_per_square = {
        let a = h.apply([0.0, 0.0]);
        let b = h.apply([8.0, 0.0]);
        (b[0] - a[0]).hypot(b[1] - a[1]) / 8.0
    };
    for r in 0..8 {
        for fl in 0..8 {
            let c = h.apply([fl as f64 + 0.5, r as f64 + 0.5]);
            let e = reading.evidence[r][fl];
            if e.other > 0.25 {
                ring(&mut img, c, px_per_square * 0.2, [255, 0, 0]);
            }
            match reading.occupancy.0[r][fl] {
                Cell::Light => ring(&mut img, c, px_per_square * 0.3, [255, 255, 255]),
                Cell::Dark => ring(&mut img, c, px_per_square * 0.3, [0, 0, 0]),
                Cell::Empty => ring(&mut img, c, 1.5, [0, 200, 0]),
            }
        }
    }
    img
}
