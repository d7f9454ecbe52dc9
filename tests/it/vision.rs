//! Vision on frames of the twin and on a real camera frame.

use image::RgbImage;
use marineblue::rig;
use marineblue::scene::Scene;
use marineblue::sim::World;
use marineblue::vision::board::{self, Occupancy, Window};
use marineblue::vision::calibration::{self, VisionCalibration};
use marineblue::vision::classify::ClassMap;
use marineblue::vision::position::{infer, Inference};
use marineblue::vision::Vision;
use rand::{Rng, SeedableRng};
use shakmaty::{fen::Fen, uci::UciMove, Board, CastlingMode, Chess, Position, Role};

use crate::support::*;

/// A calibration in the twin, or a loud skip (a failure under CI) without an adapter.
fn calibrated(scene: &Scene) -> Option<VisionCalibration> {
    match rig::calibrate_vision(scene, scene.seed) {
        Ok(c) => Some(c),
        Err(rig::RigError::Render(e)) if std::env::var("CI").as_deref() != Ok("true") => {
            eprintln!("\n*** SKIPPING vision test: {e} ***\n");
            None
        }
        Err(e) => panic!("{e}"),
    }
}

fn random_position(seed: u64, plies: usize) -> Chess {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut pos = Chess::default();
    for _ in 0..plies {
        let moves = pos.legal_moves();
        if moves.is_empty() {
            break;
        }
        let m = moves[rng.random_range(0..moves.len())];
        pos.play_unchecked(m);
    }
    pos
}

#[test]
fn unseen_positions_read_exactly_in_every_scene() {
    for path in shipped_scenes() {
        let scene = Scene::load(&path).unwrap();
        let Some(cal) = calibrated(&scene) else {
            return;
        };
        let mut vision = Vision::new(cal);
        for k in 0..6u64 {
            let pos = random_position(1000 + k, 20 + 8 * k as usize);
            let frame = rig::frame_of(&scene, pos.board(), 77 + k).unwrap();
            let reading = vision
                .analyse(&frame)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(
                !reading.occluded,
                "{}: position {k} read as occluded",
                path.display()
            );
            assert_eq!(
                reading.occupancy.field(),
                Occupancy::from_board(pos.board()).field(),
                "{}: position {k} ({})",
                path.display(),
                pos.board()
            );
        }
    }
}

/// A camera 1.6 m up sees past the table to a dark carpet, and a dark book
/// lies beside the board: the paper's corner search is fooled, the frame
/// is found by its shape, and the squares land where the camera model says.
#[test]
fn the_board_is_found_by_its_shape_when_the_camera_sees_past_the_table() {
    let mut scene = Scene::load(&repo_path("scenes/high-camera.toml")).unwrap();
    // The camera exactly where the scene puts it: the truth to measure by.
    scene.randomization.camera_jitter_mm = 0.0;
    scene.randomization.camera_jitter_deg = 0.0;
    let Some(cal) = calibrated(&scene) else {
        return;
    };
    let ratio = cal.frame_ratio;
    let mut vision = Vision::new(cal);
    let model = marineblue::render::CameraModel::new(&scene.camera, [0.0; 3], [0.0; 3]);
    for k in 0..3u64 {
        let pos = random_position(2000 + k, 10 + 12 * k as usize);
        let frame = rig::frame_of(&scene, pos.board(), 5 + k).unwrap();
        let paper = board::extreme_corners(&mut vision.class_map(&frame), &mut Default::default());
        let fooled = match &paper {
            Ok(c) => {
                board::checker_score(&mut vision.class_map(&frame), c, ratio)
                    < board::MIN_CHECKER_SCORE
            }
            Err(_) => true,
        };
        assert!(
            fooled,
            "position {k}: the paper's search alone found {paper:?}"
        );
        let reading = vision
            .analyse(&frame)
            .unwrap_or_else(|e| panic!("position {k}: {e}"));
        assert_eq!(
            reading.occupancy.field(),
            Occupancy::from_board(pos.board()).field(),
            "position {k}"
        );
        let mut worst: f64 = 0.0;
        for f in 0..8u8 {
            for r in 0..8u8 {
                let c = marineblue::sim::frames::square_center_mm(&scene, f, r);
                let want = model.project([c[0], c[1], 0.0]).unwrap();
                let got = reading.homography.apply([f as f64 + 0.5, r as f64 + 0.5]);
                worst = worst.max((got[0] - want[0]).hypot(got[1] - want[1]));
            }
        }
        eprintln!("position {k}: worst square centre {worst:.2} px");
        // The default scene's camera, 1 m up, reads them to 0.82 px: the
        // edge refinement's own error, not the search's.
        assert!(
            worst < 1.5,
            "position {k}: a square centre {worst:.2} px off"
        );
    }
}

#[test]
fn light_on_light_and_dark_on_dark() {
    let scene = default_scene();
    let Some(cal) = calibrated(&scene) else {
        return;
    };
    let mut vision = Vision::new(cal);
    // White pieces on light squares only, Black on dark squares only.
    let board: Board = "1n1b1q1k/r1p1p1p1/1P1P1P1P/N1B1Q1K1/8/8/8/8"
        .parse()
        .unwrap();
    let frame = rig::frame_of(&scene, &board, 3).unwrap();
    let reading = vision.analyse(&frame).unwrap();
    assert_eq!(reading.occupancy, Occupancy::from_board(&board));
}

fn play(pos: &Chess, uci: &str) -> shakmaty::Move {
    UciMove::from_ascii(uci.as_bytes())
        .unwrap()
        .to_move(pos)
        .unwrap()
}

/// The hand plays `uci` from `fen`; vision must name the move from the frame pair.
fn recover(vision: &mut Vision, scene: &Scene, fen: &str, uci: &str, declared: Role) {
    let pos: Chess = fen
        .parse::<Fen>()
        .unwrap()
        .into_position(CastlingMode::Standard)
        .unwrap();
    let mut world = World::new(scene, pos.board(), 11);
    world.settle(1.0);
    let mut camera = marineblue::render::Camera::new(scene, 11).unwrap();
    let before = vision.analyse(&camera.capture(&world).unwrap()).unwrap();
    assert_eq!(
        infer(&pos, &before.occupancy, declared),
        Inference::NoChange,
        "{fen}"
    );
    let m = play(&pos, uci);
    assert!(world.hand_play(&m), "the hand can play {uci}");
    world.run_hand(120.0);
    world.settle(2.0);
    let after = vision.analyse(&camera.capture(&world).unwrap()).unwrap();
    assert!(!after.occluded, "{uci}: hand still over the board");
    assert_eq!(
        infer(&pos, &after.occupancy, declared),
        Inference::Move(m),
        "{fen} {uci}: read {}",
        after.occupancy.field()
    );
}

#[test]
fn moves_of_every_kind_are_recovered_from_frame_pairs() {
    let scene = default_scene();
    let Some(cal) = calibrated(&scene) else {
        return;
    };
    let mut vision = Vision::new(cal);
    recover(
        &mut vision,
        &scene,
        "rnbqkbnr/pppppppp/8/8/8/8/PPPPPPPP/RNBQKBNR w KQkq - 0 1",
        "e2e4",
        Role::Queen,
    );
    recover(
        &mut vision,
        &scene,
        "rnbqkbnr/ppp1pppp/8/3p4/4P3/8/PPPP1PPP/RNBQKBNR w KQkq d6 0 2",
        "e4d5",
        Role::Queen,
    );
    let castle = "r3k2r/pppqbppp/2npbn2/4p3/4P3/2NPBN2/PPPQBPPP/R3K2R w KQkq - 0 1";
    recover(&mut vision, &scene, castle, "e1g1", Role::Queen);
    recover(&mut vision, &scene, castle, "e1c1", Role::Queen);
    recover(
        &mut vision,
        &scene,
        "r3k2r/pppqbppp/2npbn2/4p3/4P3/2NPBN2/PPPQBPPP/R3K2R b KQkq - 0 1",
        "e8c8",
        Role::Queen,
    );
    recover(
        &mut vision,
        &scene,
        "rnbqkbnr/ppp1p1pp/8/3pPp2/8/8/PPPP1PPP/RNBQKBNR w KQkq f6 0 3",
        "e5f6",
        Role::Queen,
    );
    recover(
        &mut vision,
        &scene,
        "1n2k3/P7/8/8/8/8/8/4K3 w - - 0 1",
        "a7b8q",
        Role::Queen,
    );
    recover(
        &mut vision,
        &scene,
        "4k3/8/8/8/8/8/p7/4K3 b - - 0 1",
        "a2a1q",
        Role::Queen,
    );
}

#[test]
fn a_hand_over_the_board_is_occlusion() {
    let scene = default_scene();
    let Some(cal) = calibrated(&scene) else {
        return;
    };
    let mut vision = Vision::new(cal);
    let mut world = World::new(&scene, &Board::default(), 2);
    world.hand.push(marineblue::sim::hand::HandJob::Hover {
        at_mm: [100.0, 110.0, 70.0],
        seconds: 5.0,
    });
    world.run_for(1.5);
    let mut camera = marineblue::render::Camera::new(&scene, 2).unwrap();
    let r = vision.analyse(&camera.capture(&world).unwrap()).unwrap();
    assert!(r.occluded, "the hand over d4 must make the frame occluded");
}

#[test]
fn a_covered_frame_corner_is_read_with_the_last_corners() {
    let scene = default_scene();
    let Some(cal) = calibrated(&scene) else {
        return;
    };
    let mut vision = Vision::new(cal);
    let world = {
        let mut w = World::new(&scene, &Board::default(), 2);
        w.settle(1.0);
        w
    };
    let mut camera = marineblue::render::Camera::new(&scene, 2).unwrap();
    let frame = camera.capture(&world).unwrap();
    let whole = vision.analyse(&frame).unwrap();
    // Something grey (the arm's aluminium) over the frame's top-left corner.
    let mut covered = frame.clone();
    let c = whole.corners[0];
    let (cx, cy) = (c.x as i64, c.y as i64);
    for y in (cy - 40).max(0)..(cy + 40).min(480) {
        for x in (cx - 40).max(0)..(cx + 40).min(640) {
            covered.put_pixel(x as u32, y as u32, image::Rgb([205, 205, 200]));
        }
    }
    let evidence = vision
        .evidence_with_corners(&covered, &whole.corners)
        .unwrap();
    // Away from the cover the squares read as in the whole frame; under it
    // something shows.
    let mut changed = 0;
    for (r, (was_row, now_row)) in whole.evidence.iter().zip(&evidence).enumerate() {
        for (f, (&was, &now)) in was_row.iter().zip(now_row).enumerate() {
            if f <= 1 && r >= 6 {
                changed += (was != now) as usize;
            } else {
                assert_eq!(was, now, "square {f},{r} is away from the cover");
            }
        }
    }
    assert!(changed > 0, "the cover shows on the corner's squares");
}

/// Which squares (file, rank) a calibration trains on.
type SquareFilter = fn(usize, usize) -> bool;

/// Calibrates on the squares `train` picks (placement known through `h`)
/// and classifies the whole frame: the class map and the occupancy threshold.
fn classified(
    img: &RgbImage,
    h: &board::Homography,
    layout: &Board,
    train: SquareFilter,
) -> (ClassMap, f64) {
    let settings = calibration::CalibrationSettings::default();
    let (classifier, threshold) = calibration::fit_on_region(
        img,
        h,
        layout,
        train,
        settings.max_distance,
        settings.window_radius,
    )
    .unwrap();
    let mut map = ClassMap {
        width: img.width(),
        height: img.height(),
        classes: Vec::new(),
    };
    classifier.classify_into(img.as_raw(), &mut map.classes);
    (map, threshold)
}

#[test]
fn real_raspberry_turk_frame_held_out_half() {
    let img: RgbImage = image::open(repo_path("tests/data/rawcapture.png"))
        .unwrap()
        .to_rgb8();
    let label = std::fs::read_to_string(repo_path("tests/data/rawcapture.fen")).unwrap();
    let layout: Board = label.trim().parse().unwrap();
    let h = calibration::rectified_homography(60.0);
    let settings = calibration::CalibrationSettings::default();
    let want = Occupancy::from_board(&layout);
    // Train on one half of the squares, score the other half; all four halvings.
    let halves: [(&str, SquareFilter); 4] = [
        ("files a-d", |f, _| f < 4),
        ("files e-h", |f, _| f >= 4),
        ("ranks 1-4", |_, r| r < 4),
        ("ranks 5-8", |_, r| r >= 4),
    ];
    for (name, train) in halves {
        let (map, threshold) = classified(&img, &h, &layout, train);
        let (read, _) = board::occupancy(
            &map,
            &h,
            &Window::new(settings.window_radius, 16),
            threshold,
        );
        let mut correct = 0;
        let mut wrong = Vec::new();
        for rank in 0..8 {
            for file in 0..8 {
                if train(file, rank) {
                    continue;
                }
                if read.0[rank][file] == want.0[rank][file] {
                    correct += 1;
                } else {
                    wrong.push(format!("{}{}", (b'a' + file as u8) as char, rank + 1));
                }
            }
        }
        eprintln!("real frame, trained on {name}: {correct}/32 held-out squares correct");
        assert_eq!(correct, 32, "trained on {name}; wrong squares: {wrong:?}");
    }
}

/// The real frame through the whole board layer: corners found from the
/// pixels, the homography from them, then occupancy. The Raspberry Turk
/// board has no reference frame (MarineBlue's board has one in the colour
/// of a1's squares), so the real 480×480 board is set in a frame made of its
/// own pixels of a1's colour, on a table of its other squares' pixels; every
/// pixel is from the real camera. (Its colours are inverted: a1 looks light,
/// and the calibration's "dark square" class is a1's colour.) Calibrated on one half of the squares with the known placement,
/// read with the corners vision finds itself: the other half 32/32 and the
/// found corners within 2 px of the true ones.
#[test]
fn real_frame_board_found_by_its_corners() {
    let real: RgbImage = image::open(repo_path("tests/data/rawcapture.png"))
        .unwrap()
        .to_rgb8();
    let label = std::fs::read_to_string(repo_path("tests/data/rawcapture.fen")).unwrap();
    let layout: Board = label.trim().parse().unwrap();
    let (sq, frame, margin) = (60u32, 30u32, 50u32);
    // A 40×40 patch from the centre of an empty square of a1's colour
    // ((file + rank) even) or of the other colour.
    let patch = |a1_colour: bool| -> RgbImage {
        let s = shakmaty::Square::ALL
            .into_iter()
            .find(|s| {
                let even = (u32::from(s.file()) + u32::from(s.rank())) % 2 == 0;
                even == a1_colour && layout.piece_at(*s).is_none()
            })
            .expect("an empty square of that colour");
        let (x, y) = (
            u32::from(s.file()) * sq + 10,
            (7 - u32::from(s.rank())) * sq + 10,
        );
        image::imageops::crop_imm(&real, x, y, 40, 40).to_image()
    };
    let (frame_px, table_px) = (patch(true), patch(false));
    let side = 8 * sq + 2 * (frame + margin);
    let offset = frame + margin;
    let img = RgbImage::from_fn(side, side, |x, y| {
        let inside = |lo: u32, hi: u32| x >= lo && x < hi && y >= lo && y < hi;
        if inside(offset, offset + 8 * sq) {
            *real.get_pixel(x - offset, y - offset)
        } else if inside(margin, side - margin) {
            *frame_px.get_pixel(x % 40, y % 40)
        } else {
            *table_px.get_pixel(x % 40, y % 40)
        }
    });
    // The known placement, for calibration only: board squares → pixels.
    let s = f64::from(sq);
    let o = f64::from(offset);
    let src =
        [[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [0.0, 8.0]].map(|p| nalgebra::Point2::new(p[0], p[1]));
    let dst = [
        [o, o + 8.0 * s],
        [o + 8.0 * s, o + 8.0 * s],
        [o + 8.0 * s, o],
        [o, o],
    ]
    .map(|p| nalgebra::Point2::new(p[0], p[1]));
    let known = board::Homography::from_points(&src, &dst).unwrap();
    let settings = calibration::CalibrationSettings::default();
    let ratio = f64::from(frame) / s;
    let want = Occupancy::from_board(&layout);
    let halves: [(&str, SquareFilter); 2] =
        [("files a-d", |f, _| f < 4), ("ranks 5-8", |_, r| r >= 4)];
    for (name, train) in halves {
        let (map, threshold) = classified(&img, &known, &layout, train);
        let corners = board::find_corners(&map, ratio, &mut board::Scratch::default())
            .unwrap_or_else(|e| panic!("trained on {name}: no board found: {e}"));
        let (lo, hi) = (f64::from(margin), f64::from(side - margin));
        for (c, t) in corners.iter().zip([[lo, lo], [hi, lo], [hi, hi], [lo, hi]]) {
            assert!(
                (c.x - t[0]).abs() <= 2.0 && (c.y - t[1]).abs() <= 2.0,
                "trained on {name}: corner {c:?} should be at {t:?} (±2 px)"
            );
        }
        let found = board::board_homography(&corners, board::Orientation { a1_corner: 3 }, ratio)
            .expect("a homography from the found corners");
        let (read, _) = board::occupancy(
            &map,
            &found,
            &Window::new(settings.window_radius, 16),
            threshold,
        );
        let wrong: Vec<String> = (0..8)
            .flat_map(|r| (0..8).map(move |f| (f, r)))
            .filter(|&(f, r)| !train(f, r) && read.0[r][f] != want.0[r][f])
            .map(|(f, r)| format!("{}{}", (b'a' + f as u8) as char, r + 1))
            .collect();
        eprintln!(
            "real frame, corners found, trained on {name}: {}/32 held-out squares",
            32 - wrong.len()
        );
        assert!(
            wrong.is_empty(),
            "trained on {name}; wrong squares: {wrong:?}"
        );
    }
}

/// Pieces set down up to 6 mm off their centres, in the start position and
/// two positions of random play, in the default scene and on a turned
/// board: vision finds each base's centre within 1 mm (the true offsets are
/// the twin's, turned into the board's own frame).
#[test]
fn pieces_are_located_within_their_squares_to_a_millimetre() {
    for path in ["scenes/marineblue.toml", "scenes/turned-board.toml"] {
        let scene = Scene::load(&repo_path(path)).unwrap();
        let Some(cal) = calibrated(&scene) else {
            return;
        };
        let fit = cal
            .parallax
            .expect("the twin's calibration knows the set's heights");
        assert!(fit.rms_mm < 0.5, "{path}: {fit:?}");
        let mut vision = Vision::new(cal);
        let (s, c) = scene.board.rotation_deg.to_radians().sin_cos();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let mut worst = 0.0f64;
        let mut located = 0;
        for (k, pos) in [
            Chess::default(),
            random_position(3, 24),
            random_position(5, 50),
        ]
        .iter()
        .enumerate()
        {
            let board = pos.board().clone();
            let mut world = World::new(&scene, &board, k as u64 + 1);
            for (sq, _) in board.iter() {
                let i = world.piece_on(sq).unwrap();
                let r = 6.0 * rng.random_range(0.0f64..1.0).sqrt();
                let a = rng.random_range(0.0..std::f64::consts::TAU);
                world.nudge_piece(i, [r * a.cos(), r * a.sin()]);
            }
            world.settle(2.0);
            let frame = marineblue::render::Camera::new(&scene, 10 + k as u64)
                .unwrap()
                .capture(&world)
                .unwrap();
            let spots = vision.locate_pieces(&frame, &board).unwrap();
            assert_eq!(spots.len(), board.occupied().count(), "{path} position {k}");
            for spot in spots {
                let i = world.piece_on(spot.square).unwrap();
                let (p, _) = world.piece_pose_mm(i);
                let centre = marineblue::sim::frames::square_center_mm(
                    &scene,
                    u8::from(spot.square.file()),
                    u8::from(spot.square.rank()),
                );
                let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
                let truth = [dx * c + dy * s, -dx * s + dy * c];
                let e = (spot.offset_mm[0] - truth[0]).hypot(spot.offset_mm[1] - truth[1]);
                worst = worst.max(e);
                located += 1;
            }
        }
        assert!(worst <= 1.0, "{path}: a piece located {worst:.2} mm off");
        eprintln!("{path}: {located} pieces, worst {worst:.2} mm");
    }
}
