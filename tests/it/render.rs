//! The overhead camera: golden image, geometry against the camera model,
//! determinism, odd widths.

use image::{Rgb, RgbImage};
use marineblue::render::{Camera, CameraModel};
use marineblue::scene::{Randomization, Scene};
use marineblue::sim::{frames, World};
use shakmaty::Board;

use crate::support::*;

/// A camera, or a loud skip (a failure under CI) when this machine has no adapter.
fn camera(scene: &Scene) -> Option<Camera> {
    match Camera::new(scene, 1) {
        Ok(c) => Some(c),
        Err(e) if std::env::var("CI").as_deref() != Ok("true") => {
            eprintln!("\n*** SKIPPING render test: {e} ***\n");
            None
        }
        Err(e) => panic!("CI needs a graphics adapter: {e}"),
    }
}

fn clean(mut scene: Scene) -> Scene {
    scene.randomization = Randomization::default();
    scene
}

fn settled(scene: &Scene, board: &Board) -> World {
    let mut w = World::new(scene, board, 1);
    w.settle(1.0);
    w
}

#[test]
fn golden_start_position_small() {
    let mut scene = default_scene();
    scene.camera.resolution = [160, 120];
    scene.randomization.noise_sigma = 0.0;
    let Some(mut cam) = camera(&scene) else {
        return;
    };
    let frame = cam.capture(&settled(&scene, &Board::default())).unwrap();
    let golden_path = repo_path("tests/data/golden/start-160x120.png");
    if std::env::var_os("MARINEBLUE_BLESS").is_some() {
        std::fs::create_dir_all(golden_path.parent().unwrap()).unwrap();
        frame.save(&golden_path).unwrap();
        return;
    }
    let golden = image::open(&golden_path)
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e} (run with MARINEBLUE_BLESS=1 to create)",
                golden_path.display()
            )
        })
        .to_rgb8();
    assert_eq!(golden.dimensions(), frame.dimensions());
    let mut diffs: Vec<u8> = Vec::with_capacity(160 * 120);
    let mut diff_img = RgbImage::new(160, 120);
    for ((a, b), d) in frame
        .pixels()
        .zip(golden.pixels())
        .zip(diff_img.pixels_mut())
    {
        let m = (0..3).map(|c| a[c].abs_diff(b[c])).max().unwrap();
        diffs.push(m);
        *d = Rgb([m.saturating_mul(4), 0, 0]);
    }
    let mean = diffs.iter().map(|d| *d as f64).sum::<f64>() / diffs.len() as f64;
    diffs.sort_unstable();
    let p99 = diffs[diffs.len() * 99 / 100];
    if mean > 2.0 || p99 > 48 {
        frame
            .save(golden_path.with_file_name("start-160x120-actual.png"))
            .unwrap();
        diff_img
            .save(golden_path.with_file_name("start-160x120-diff.png"))
            .unwrap();
        panic!("frame differs from the golden: mean {mean:.2}, p99 {p99} (actual and diff written beside it)");
    }
}

/// Flood fill from `seed` over pixels within `tol` of `color`, inside a window; centroid.
fn blob_centroid(
    img: &RgbImage,
    seed: [f64; 2],
    color: [u8; 3],
    tol: u8,
    window: f64,
) -> Option<([f64; 2], usize)> {
    let (w, h) = img.dimensions();
    let close = |x: u32, y: u32| {
        let p = img.get_pixel(x, y);
        (0..3).all(|c| p[c].abs_diff(color[c]) <= tol)
    };
    let (sx, sy) = (seed[0] as u32, seed[1] as u32);
    if sx >= w || sy >= h || !close(sx, sy) {
        return None;
    }
    let mut seen = vec![false; (w * h) as usize];
    let mut stack = vec![(sx, sy)];
    let (mut cx, mut cy, mut n) = (0.0, 0.0, 0usize);
    while let Some((x, y)) = stack.pop() {
        let i = (y * w + x) as usize;
        if seen[i] || !close(x, y) {
            continue;
        }
        if (x as f64 + 0.5 - seed[0]).abs() > window || (y as f64 + 0.5 - seed[1]).abs() > window {
            continue;
        }
        seen[i] = true;
        cx += x as f64 + 0.5;
        cy += y as f64 + 0.5;
        n += 1;
        if x > 0 {
            stack.push((x - 1, y));
        }
        if y > 0 {
            stack.push((x, y - 1));
        }
        if x + 1 < w {
            stack.push((x + 1, y));
        }
        if y + 1 < h {
            stack.push((x, y + 1));
        }
    }
    (n > 0).then(|| ([cx / n as f64, cy / n as f64], n))
}

fn model(scene: &Scene) -> CameraModel {
    CameraModel::new(&scene.camera, [0.0; 3], [0.0; 3])
}

#[test]
fn square_centres_land_where_the_camera_model_says() {
    let mut scene = clean(default_scene());
    // A frame colour of its own, so edge squares are bounded like the others.
    scene.board.frame_rgb = [20, 160, 40];
    scene.board.rotation_deg = 3.0;
    let Some(mut cam) = camera(&scene) else {
        return;
    };
    let frame = cam.capture(&settled(&scene, &Board::empty())).unwrap();
    let m = model(&scene);
    let mut worst: f64 = 0.0;
    for f in 0..8u8 {
        for r in 0..8u8 {
            let c = frames::square_center_mm(&scene, f, r);
            let p = m.project([c[0], c[1], 0.0]).unwrap();
            let expected = frame.get_pixel(p[0] as u32, p[1] as u32).0;
            let (got, n) = blob_centroid(&frame, p, expected, 6, 40.0)
                .unwrap_or_else(|| panic!("square {f},{r}: no blob"));
            assert!(n > 900, "square {f},{r}: blob of {n} px");
            worst = worst.max((got[0] - p[0]).hypot(got[1] - p[1]));
        }
    }
    eprintln!("worst square centre error {worst:.3} px");
    assert!(
        worst < 1.0,
        "worst square centre {worst:.2} px from the model"
    );
}

#[test]
fn piece_tops_land_where_the_camera_model_says() {
    let scene = clean(default_scene());
    let board: Board = "8/8/2n5/8/4P3/8/8/R6K".parse().unwrap();
    let Some(mut cam) = camera(&scene) else {
        return;
    };
    let world = settled(&scene, &board);
    let frame = cam.capture(&world).unwrap();
    let m = model(&scene);
    for (sq, piece) in board.iter() {
        let i = world.piece_on(sq).unwrap();
        let (c, _) = world.piece_pose_mm(i);
        let top = [c[0], c[1], c[2] + world.pieces[i].height_mm / 2.0];
        let p = m.project(top).unwrap();
        let expected = frame.get_pixel(p[0] as u32, p[1] as u32).0;
        let (got, n) =
            blob_centroid(&frame, p, expected, 4, 20.0).unwrap_or_else(|| panic!("{sq}: no top"));
        assert!(n > 100, "{sq} ({piece:?}): top of {n} px");
        let err = (got[0] - p[0]).hypot(got[1] - p[1]);
        eprintln!("{sq}: top centre error {err:.3} px");
        assert!(err < 1.0, "{sq}: top centre {err:.2} px from the model");
    }
}

#[test]
fn same_seed_same_frame_and_frames_vary_with_index() {
    let scene = default_scene();
    let Some(mut a) = camera(&scene) else { return };
    let Some(mut b) = camera(&scene) else { return };
    let world = settled(&scene, &Board::default());
    let fa = a.capture(&world).unwrap();
    let fb = b.capture(&world).unwrap();
    assert!(
        fa == fb,
        "same scene, seed and frame index must give the same frame"
    );
    let fa2 = a.capture(&world).unwrap();
    assert!(fa2 != fa, "sensor noise differs from frame to frame");
}

#[test]
fn odd_widths_read_back_correctly() {
    let mut scene = clean(default_scene());
    scene.camera.resolution = [333, 251];
    let Some(mut cam) = camera(&scene) else {
        return;
    };
    let frame = cam.capture(&settled(&scene, &Board::empty())).unwrap();
    assert_eq!(frame.dimensions(), (333, 251));
    let m = model(&scene);
    for (f, r) in [(0u8, 0u8), (7, 7), (0, 7), (7, 0), (3, 4)] {
        let c = frames::square_center_mm(&scene, f, r);
        let p = m.project([c[0], c[1], 0.0]).unwrap();
        let px = frame.get_pixel(p[0] as u32, p[1] as u32).0;
        let want = if (f + r) % 2 == 1 {
            scene.board.light_square_rgb
        } else {
            scene.board.dark_square_rgb
        };
        let other = if (f + r) % 2 == 1 {
            scene.board.dark_square_rgb
        } else {
            scene.board.light_square_rgb
        };
        let d = |a: [u8; 3], b: [u8; 3]| {
            (0..3)
                .map(|k| (a[k] as i32 - b[k] as i32).abs())
                .sum::<i32>()
        };
        assert!(
            d(px, want) < d(px, other),
            "square {f},{r} at {p:?}: {px:?}"
        );
    }
}

#[test]
fn a_table_filling_the_view_is_the_clear_colour_and_looks_the_same() {
    use marineblue::sim::world::{Visual, VisualShape};
    let mut scene = default_scene();
    scene.randomization.noise_sigma = 0.0;
    let Some(mut cam) = camera(&scene) else {
        return;
    };
    let world = settled(&scene, &Board::default());
    let mut visuals = Vec::new();
    world.visuals_into(&mut visuals);
    let mut as_clear = RgbImage::new(640, 480);
    cam.render_visuals(&visuals, 3, &mut as_clear).unwrap();
    // A speck far below the table comes first: the table is then drawn as
    // geometry, like every other visual.
    let mut speck = visuals[0];
    speck.shape = VisualShape::Cuboid {
        half: rapier3d::math::Vector::new(0.001, 0.001, 0.001),
    };
    speck.pose.translation.z -= 1.0;
    let drawn: Vec<Visual> = std::iter::once(speck).chain(visuals).collect();
    let mut as_geometry = RgbImage::new(640, 480);
    cam.render_visuals(&drawn, 3, &mut as_geometry).unwrap();
    let worst = as_clear
        .pixels()
        .zip(as_geometry.pixels())
        .flat_map(|(a, b)| (0..3).map(move |k| (a.0[k] as i32 - b.0[k] as i32).abs()))
        .max()
        .unwrap();
    assert!(
        worst <= 1,
        "clear colour and drawn table differ by {worst} levels"
    );

    // A table smaller than the view is drawn: beyond it, the dark background.
    let mut small = scene.clone();
    small.board.table_half_size_mm = [180.0, 180.0];
    let Some(mut cam) = camera(&small) else {
        return;
    };
    let frame = cam.capture(&settled(&small, &Board::default())).unwrap();
    assert_eq!(frame.get_pixel(2, 2).0, [0, 0, 0], "outside a small table");
    let inside = frame.get_pixel(320, 240).0;
    assert!(
        inside.iter().any(|c| *c > 20),
        "the board is drawn: {inside:?}"
    );
}
