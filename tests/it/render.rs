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
    // Drawn by the device (the golden's maker) and by the processor.
    for on_processor in [false, true] {
        cam.render_on_processor(on_processor).unwrap();
        cam.restart();
        golden_start_frame(
            cam.capture(&settled(&scene, &Board::default())).unwrap(),
            on_processor,
        );
    }
}

fn golden_start_frame(frame: RgbImage, on_processor: bool) {
    let golden_path = repo_path("tests/data/golden/start-160x120.png");
    if std::env::var_os("MARINEBLUE_BLESS").is_some() {
        if on_processor {
            return;
        }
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
        panic!("frame (drawn on the {}) differs from the golden: mean {mean:.2}, p99 {p99} (actual and diff written beside it)", if on_processor { "processor" } else { "device" });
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
    // Both drawn whole (parts are `a_frame_drawn_in_parts_is_the_frame_drawn_whole`).
    cam.draw_frames_in_parts(false);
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

/// The shift (px) that best carries `a` onto `b` inside a window
/// [x0, y0, x1, y1]: least squares over the brightness gradient of `a`
/// (valid for shifts well under a pixel).
fn shift_between(a: &RgbImage, b: &RgbImage, window: [u32; 4]) -> [f64; 2] {
    let lum = |img: &RgbImage, x: u32, y: u32| {
        let p = img.get_pixel(x, y).0;
        (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0
    };
    let (mut sxx, mut sxy, mut syy, mut sxt, mut syt) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for y in window[1].max(1)..window[3].min(a.height() - 1) {
        for x in window[0].max(1)..window[2].min(a.width() - 1) {
            let gx = (lum(a, x + 1, y) - lum(a, x - 1, y)) / 2.0;
            let gy = (lum(a, x, y + 1) - lum(a, x, y - 1)) / 2.0;
            if gx.abs() + gy.abs() < 5.0 {
                continue;
            }
            // b(p) = a(p − d) ≈ a(p) − g·d
            let dt = lum(a, x, y) - lum(b, x, y);
            sxx += gx * gx;
            sxy += gx * gy;
            syy += gy * gy;
            sxt += gx * dt;
            syt += gy * dt;
        }
    }
    let det = sxx * syy - sxy * sxy;
    assert!(det > 0.0, "no edges in {window:?}");
    [(syy * sxt - sxy * syt) / det, (sxx * syt - sxy * sxt) / det]
}

#[test]
fn a_watching_frame_has_its_own_jitter_and_light() {
    let mut scene = clean(default_scene());
    scene.randomization.camera_jitter_deg = 0.3;
    scene.randomization.camera_jitter_mm = 1.0;
    scene.randomization.light_intensity = 0.1;
    scene.randomization.exposure = 0.1;
    scene.randomization.white_balance = 0.05;
    let (Some(mut watching), Some(mut full)) = (camera(&scene), camera(&scene)) else {
        return;
    };
    let world = settled(&scene, &Board::default());
    let (mut w, mut f) = (RgbImage::new(640, 480), RgbImage::new(640, 480));
    let nominal = model(&scene);
    let mut jitter: f64 = 0.0;
    for index in 0..4 {
        watching.watch_into(&world, &mut w).unwrap();
        full.capture_into(&world, &mut f).unwrap();
        // Each quarter of the frame: the watching frame lies where the
        // full frame does, to a small fraction of a pixel.
        for window in [
            [0, 0, 320, 240],
            [320, 0, 640, 240],
            [0, 240, 320, 480],
            [320, 240, 640, 480],
        ] {
            let d = shift_between(&f, &w, window);
            assert!(
                d[0].hypot(d[1]) < 0.1,
                "frame {index}, window {window:?}: the watching frame is {d:?} px off the full frame"
            );
        }
        let m = full.model_for_frame(index);
        let c = frames::square_center_mm(&scene, 0, 0);
        let (p, q) = (
            m.project([c[0], c[1], 0.0]).unwrap(),
            nominal.project([c[0], c[1], 0.0]).unwrap(),
        );
        jitter = jitter.max((p[0] - q[0]).hypot(p[1] - q[1]));
        // The light: a square's middle, channel by channel.
        let c = frames::square_center_mm(&scene, 3, 4);
        let p = m.project([c[0], c[1], 0.0]).unwrap();
        let (a, b) = (
            w.get_pixel(p[0] as u32, p[1] as u32).0,
            f.get_pixel(p[0] as u32, p[1] as u32).0,
        );
        for ch in 0..3 {
            assert!(
                a[ch].abs_diff(b[ch]) <= 2,
                "frame {index}: light {a:?} in the watching frame, {b:?} in the full frame"
            );
        }
    }
    assert!(
        jitter > 2.0,
        "the jitter moved a1 by only {jitter:.2} px: the test shows nothing"
    );
}

#[test]
fn a_frame_drawn_in_parts_is_the_frame_drawn_whole() {
    let scene = default_scene();
    let (Some(mut parts), Some(mut whole)) = (camera(&scene), camera(&scene)) else {
        return;
    };
    whole.draw_frames_in_parts(false);
    // A board of a game under way, pieces off their squares' centres.
    let board: Board = "r1bqk2r/pp3ppp/2n5/8/1b6/8/PP3PPP/R1BQK2R".parse().unwrap();
    let mut world = settled(&scene, &board);
    for (i, sq) in [
        shakmaty::Square::C2,
        shakmaty::Square::D7,
        shakmaty::Square::E1,
    ]
    .into_iter()
    .enumerate()
    {
        if let Some(p) = world.piece_on(sq) {
            world.nudge_piece(p, [3.0 * i as f64, -2.0]);
        }
    }
    world.settle(1.0);
    let (mut differing, mut worst, mut pixels) = (0usize, 0u8, 0usize);
    for _ in 0..6 {
        let (a, b) = (
            parts.capture(&world).unwrap(),
            whole.capture(&world).unwrap(),
        );
        pixels += (a.width() * a.height()) as usize;
        for (p, q) in a.pixels().zip(b.pixels()) {
            let d = (0..3).map(|c| p[c].abs_diff(q[c])).max().unwrap_or(0);
            if d > 0 {
                differing += 1;
                worst = worst.max(d);
            }
        }
    }
    // The same frame up to the rounding of the parts' projections: an
    // edge sample here and there lands on the other side of its edge.
    assert!(
        differing * 10_000 <= pixels,
        "{differing} of {pixels} pixels differ (worst by {worst} levels)"
    );
}

#[test]
fn a_watching_frame_redraws_what_moved_and_only_that() {
    let scene = clean(default_scene());
    let (Some(mut watching), Some(mut full)) = (camera(&scene), camera(&scene)) else {
        return;
    };
    // One draw of the whole frame, as the kept frame's first is.
    full.draw_frames_in_parts(false);
    let mut world = settled(&scene, &Board::default());
    let (mut w, mut f) = (RgbImage::new(640, 480), RgbImage::new(640, 480));
    watching.watch_into(&world, &mut w).unwrap();
    full.capture_into(&world, &mut f).unwrap();
    assert!(w == f, "the first watching frame is a full frame");
    let before_visuals = world.visuals();
    let i = world.piece_on(shakmaty::Square::E2).unwrap();
    let (before, _) = world.piece_pose_mm(i);
    world.nudge_piece(i, [0.0, 12.0]);
    world.settle(2.0);
    let (after, _) = world.piece_pose_mm(i);
    assert!(
        (after[1] - before[1]).abs() > 8.0,
        "the pawn did not move: {after:?}"
    );
    watching.watch_into(&world, &mut w).unwrap();
    full.capture_into(&world, &mut f).unwrap();
    let m = model(&scene);
    // The outlines (from above) of every visual that moved: the pawn, and
    // whatever rocked a little meanwhile; widened by the steps a redrawn
    // region is rounded to (64 × 48 px), inside which still things are
    // drawn again too.
    let boxes: Vec<[f64; 4]> = before_visuals
        .iter()
        .zip(world.visuals())
        .filter(|(a, b)| a.pose != b.pose)
        .flat_map(|(a, b)| [*a, b])
        .map(|v| outline(&m, &v))
        .collect();
    assert!(!boxes.is_empty(), "nothing moved");
    let near = |x: u32, y: u32| {
        let (x, y) = (x as f64 + 0.5, y as f64 + 0.5);
        boxes
            .iter()
            .any(|b| x >= b[0] - 66.0 && x <= b[2] + 66.0 && y >= b[1] - 50.0 && y <= b[3] + 50.0)
    };
    let top = world.pieces[i].height_mm;
    let mut inside = 0;
    for (x, y, p) in w.enumerate_pixels() {
        let q = f.get_pixel(x, y);
        if (0..3).any(|c| p[c].abs_diff(q[c]) > 0) {
            assert!(
                near(x, y),
                "({x}, {y}) changed away from what moved: {p:?} vs {q:?}"
            );
            inside += 1;
        }
    }
    // Only edges differ (what moved, and what stands in its region, is
    // drawn without anti-aliasing): a piece's outline is about 90 px long.
    let moved = boxes.len() / 2;
    assert!(
        inside <= 250 * moved,
        "{inside} pixels differ where {moved} visuals moved"
    );
    let p = m.project([after[0], after[1], top]).unwrap();
    let colour = scene.pieces.rgb(shakmaty::Color::White);
    let got = w.get_pixel(p[0] as u32, p[1] as u32).0;
    assert!(
        (0..3).all(|c| got[c].abs_diff(f.get_pixel(p[0] as u32, p[1] as u32)[c]) <= 2),
        "the pawn's top in the watching frame: {got:?} (its colour {colour:?})"
    );
}

#[test]
fn a_restarted_camera_takes_the_frames_a_new_one_takes() {
    let scene = default_scene();
    let (Some(mut used), Some(mut new)) = (camera(&scene), camera(&scene)) else {
        return;
    };
    let mut world = settled(&scene, &Board::default());
    let mut frame = RgbImage::new(640, 480);
    used.capture_into(&world, &mut frame).unwrap();
    used.watch_into(&world, &mut frame).unwrap();
    used.restart();
    let pawn = world.piece_on(shakmaty::Square::D2).unwrap();
    world.nudge_piece(pawn, [0.0, 9.0]);
    world.settle(1.0);
    for _ in 0..2 {
        assert!(used.capture(&world).unwrap() == new.capture(&world).unwrap());
        let (mut a, mut b) = (RgbImage::new(640, 480), RgbImage::new(640, 480));
        used.watch_into(&world, &mut a).unwrap();
        new.watch_into(&world, &mut b).unwrap();
        assert!(a == b, "the watching frames differ");
    }
    assert_eq!(used.frames_taken(), 4);
}

#[test]
fn a_frame_drawn_on_the_processor_is_the_frame_the_device_draws() {
    let scene = default_scene();
    let (Some(mut device), Some(mut processor)) = (camera(&scene), camera(&scene)) else {
        return;
    };
    device.render_on_processor(false).unwrap();
    processor.render_on_processor(true).unwrap();
    // A game under way: pieces off their squares' centres, some taken to
    // the graveyards' side of the table, the arm over the board.
    let board: Board = "r1bqk2r/pp3ppp/2n5/8/1b6/8/PP3PPP/R1BQK2R".parse().unwrap();
    let mut world = settled(&scene, &board);
    if let Some(p) = world.piece_on(shakmaty::Square::C6) {
        world.nudge_piece(p, [4.0, -3.0]);
    }
    world.settle(1.0);
    let (mut values, mut off, mut far_off) = (0usize, 0usize, 0usize);
    for parts in [true, false] {
        device.draw_frames_in_parts(parts);
        processor.draw_frames_in_parts(parts);
        for _ in 0..3 {
            let (a, b) = (
                device.capture(&world).unwrap(),
                processor.capture(&world).unwrap(),
            );
            values += a.as_raw().len();
            off += values_apart(&a, &b, 0);
            far_off += values_apart(&a, &b, 2);
        }
    }
    // The same frames up to rounding: a level apart where the sRGB
    // encodings round differently (the device's resolve rounds the table
    // inside a part a level off its clear colour outside), and edge
    // samples here and there on the other side of their edge.
    assert!(
        far_off * 5_000 <= values,
        "{far_off} of {values} values differ by more than 2 levels"
    );
    assert!(off * 10 <= values, "{off} of {values} values differ");
}

#[test]
fn a_region_redrawn_on_the_processor_is_the_region_the_device_redraws() {
    use marineblue::sim::hand::HandJob;
    let scene = default_scene();
    let (Some(mut device), Some(mut processor)) = (camera(&scene), camera(&scene)) else {
        return;
    };
    device.render_on_processor(false).unwrap();
    processor.render_on_processor(true).unwrap();
    // The hand carries a pawn two squares on and goes back: its boxes and
    // the pawn move through the kept frame, over squares and pieces.
    let mut world = settled(&scene, &Board::default());
    let pawn = world.piece_on(shakmaty::Square::E2).unwrap();
    world.hand.push(HandJob::Transfer {
        piece: pawn,
        to_mm: frames::square_center_mm(&scene, 4, 3),
        scatter: true,
    });
    world.hand.push(HandJob::Rest);
    let (mut a, mut b) = (RgbImage::new(640, 480), RgbImage::new(640, 480));
    let (mut off, mut far_off, mut values, mut moved) = (0usize, 0usize, 0usize, 0usize);
    let mut before = a.clone();
    for _ in 0..40 {
        world.run_for(0.1);
        device.watch_into(&world, &mut a).unwrap();
        processor.watch_into(&world, &mut b).unwrap();
        values += a.as_raw().len();
        off += values_apart(&a, &b, 0);
        far_off += values_apart(&a, &b, 2);
        moved += values_apart(&a, &before, 40);
        before.clone_from(&a);
    }
    assert!(
        moved > 10_000,
        "the hand hardly moved: {moved} values changed"
    );
    // The same pixels up to rounding: colours a level apart where the two
    // sRGB encodings round differently, and an edge pixel here and there
    // on the other side of its edge.
    assert!(
        far_off * 10_000 <= values,
        "{far_off} of {values} values differ by more than 2 levels"
    );
    assert!(off * 200 <= values, "{off} of {values} values differ");
}

/// The pixel box a visual can cover seen by `m`: its 8 corners projected.
fn outline(m: &CameraModel, v: &marineblue::sim::world::Visual) -> [f64; 4] {
    use marineblue::sim::world::VisualShape;
    let half = match v.shape {
        VisualShape::Cuboid { half } => [half.x, half.y, half.z],
        VisualShape::Cylinder {
            radius,
            half_height,
        } => [radius, radius, half_height],
    };
    let mut b = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    for k in 0..8 {
        let s = |bit: usize, h: f32| if k & bit == 0 { -h } else { h };
        let local = rapier3d::math::Vector::new(s(1, half[0]), s(2, half[1]), s(4, half[2]));
        let p = v.pose * local;
        let [x, y] = m
            .project([p.x as f64 * 1e3, p.y as f64 * 1e3, p.z as f64 * 1e3])
            .unwrap();
        b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
    }
    b
}
