//! Robot control in the twin: calibration, whole chess moves through Robix,
//! placement accuracy.

use marineblue::rig::{self, RobotArm};
use marineblue::robot::driver::RecordingDriver;
use marineblue::sim::driver::SimDriver;
use marineblue::sim::{Location, World};
use shakmaty::{fen::Fen, uci::UciMove, CastlingMode, Chess, Color, Position};

use crate::support::*;

/// Calibration measures the arm as built, with a person's instruments, not
/// its drawing: the ruler finds the true lengths and plane height to its
/// ±0.5 mm; the maps fit the protractor's σ 0.5° readings and straddle the
/// true maps by the backlash and dead band; the mounting trained over the
/// table's marks puts the reserve queens within 2 mm of the truth, where the
/// mounting drawing is further off.
#[test]
fn calibration_recovers_the_arm_as_built_and_the_board() {
    use marineblue::sim::instruments::{PROTRACTOR_SIGMA_DEG, RULER_ERROR_MM};
    let scene = default_scene();
    let a = &scene.arm;
    let cal = rig::calibrate_robot(&scene, 1).unwrap();
    let drawn = [a.l1_mm, a.l2_mm, a.l3_mm, a.l4_mm, a.gripper_length_mm];
    for (i, (got, truth)) in cal.lengths_mm.iter().zip(a.true_lengths_mm()).enumerate() {
        assert!(
            (got - truth).abs() <= RULER_ERROR_MM,
            "length {i}: {got} vs {truth}"
        );
    }
    assert!(
        cal.lengths_mm
            .iter()
            .zip(drawn)
            .any(|(g, d)| (g - d).abs() > 1.0),
        "the default arm is not built to its drawing: {:?} vs {drawn:?}",
        cal.lengths_mm
    );
    assert!((cal.plane_height_mm - a.true_plane_height_mm()).abs() <= RULER_ERROR_MM);
    for (i, m) in cal.maps.iter().enumerate() {
        let sigma = PROTRACTOR_SIGMA_DEG;
        assert!(
            m.rms_deg < 2.0 * sigma,
            "servo {}: fit rms {}",
            i + 1,
            m.rms_deg
        );
        // Up and down maps straddle the true map by about the backlash and
        // dead band, give or take the fit's share of the protractor's noise.
        let s = &a.servos[i];
        for u in [-900.0, 0.0, 900.0] {
            let truth = s.true_map.angle_deg(u);
            let (up, down) = (m.angle_deg(u), cal.maps_down[i].angle_deg(u));
            let band = s.backlash_deg + s.deadband_units * s.true_map.scale_deg_per_unit.abs();
            assert!(
                (up - truth).abs() < band + 1.5 * sigma
                    && (down - truth).abs() < band + 1.5 * sigma,
                "servo {} at {u}: {up} {down} vs {truth}",
                i + 1
            );
        }
    }
    // The corners as trained, against where the true mounting sees them
    // (the operator's eye is within 1 mm; the maps add their own error).
    for (k, sq) in marineblue::robot::calibration::CORNERS.iter().enumerate() {
        let c = marineblue::sim::frames::square_center_mm(
            &scene,
            u8::from(sq.file()),
            u8::from(sq.rank()),
        );
        let truth = marineblue::sim::reach::robot_from_board(&scene, c);
        let got = cal.corners_mm[k];
        let off = (got[0] - truth[0]).hypot(got[1] - truth[1]);
        assert!(off < 2.5, "{sq}: trained {got:?}, truly {truth:?}");
    }
    // The table's marks: where the true mounting puts them, against the
    // trained mounting and the drawn one.
    let trained = cal.robot_from_table.expect("the table's marks are trained");
    let drawing = rig::robot_layout(&scene).robot_from_table;
    let apply = |m: [f64; 6], p: [f64; 2]| {
        [
            m[0] * p[0] + m[1] * p[1] + m[2],
            m[3] * p[0] + m[4] * p[1] + m[5],
        ]
    };
    let mut drawn_off = 0.0f64;
    for p in [
        scene.graveyard.white_reserve_queen_mm,
        scene.graveyard.black_reserve_queen_mm,
    ] {
        let truth = marineblue::sim::reach::robot_from_board(&scene, p);
        let off = |q: [f64; 2]| (q[0] - truth[0]).hypot(q[1] - truth[1]);
        let (t, d) = (off(apply(trained, p)), off(apply(drawing, p)));
        assert!(
            t < 2.0,
            "reserve at {p:?}: trained {t:.2} mm off, drawn {d:.2} mm off"
        );
        drawn_off = drawn_off.max(d);
    }
    assert!(
        drawn_off > 1.5,
        "the mounting drawing is off by {drawn_off:.2} mm"
    );
}

fn position(fen: &str) -> Chess {
    fen.parse::<Fen>()
        .unwrap()
        .into_position(CastlingMode::Standard)
        .unwrap()
}

/// The robot plays `uci` in the twin; the true board afterwards is the position's.
fn robot_plays(fen: &str, uci: &str) -> World {
    let scene = default_scene();
    let cal = rig::calibrate_robot(&scene, 1).unwrap();
    let mut arm = RobotArm::new(&scene, cal);
    let pos = position(fen);
    let mut world = World::new(&scene, pos.board(), 4);
    world.settle(1.0);
    let m = UciMove::from_ascii(uci.as_bytes())
        .unwrap()
        .to_move(&pos)
        .unwrap();
    {
        let mut d = SimDriver::new(&mut world);
        arm.play(pos.board(), &m, &mut d).unwrap();
    }
    world.settle(2.0);
    let after = pos.play(m).unwrap();
    assert_eq!(
        world.true_board(),
        after.board().clone(),
        "{uci} from {fen}"
    );
    assert_eq!(world.knocked_over(), 0);
    world
}

#[test]
fn the_arm_plays_captures_castling_en_passant_and_promotion() {
    let w = robot_plays(
        "rnbqkbnr/ppp1pppp/8/3p4/4P3/8/PPPP1PPP/RNBQKBNR b KQkq e3 0 2",
        "d5e4",
    );
    let victim_in_grave = (0..w.pieces.len()).any(|i| {
        w.pieces[i].piece.color == Color::White
            && w.location(i) == Location::OffBoard
            && !w.pieces[i].reserve
    });
    assert!(victim_in_grave, "the captured pawn lies in the graveyard");
    robot_plays(
        "r3k2r/pppqbppp/2npbn2/4p3/4P3/2NPBN2/PPPQBPPP/R3K2R b KQkq - 0 1",
        "e8g8",
    );
    robot_plays(
        "r3k2r/pppqbppp/2npbn2/4p3/4P3/2NPBN2/PPPQBPPP/R3K2R b KQkq - 0 1",
        "e8c8",
    );
    robot_plays(
        "rnbqkbnr/pppp1ppp/8/8/3Pp3/8/PPP1PPPP/RNBQKBNR b KQkq d3 0 3",
        "e4d3",
    );
    robot_plays("4k3/8/8/8/8/8/p7/4K3 b - - 0 1", "a2a1q");
}

#[test]
fn a_capture_as_native_commands() {
    let scene = default_scene();
    let mut arm = RobotArm::new(&scene, rig::calibrate_robot(&scene, 1).unwrap());
    let pos = position("rnbqkbnr/ppp1pppp/8/3p4/4P3/8/PPPP1PPP/RNBQKBNR w KQkq d6 0 2");
    let m = UciMove::from_ascii(b"e4d5").unwrap().to_move(&pos).unwrap();
    let mut d = RecordingDriver::default();
    arm.play(pos.board(), &m, &mut d).unwrap();
    assert!(d
        .commands
        .iter()
        .all(|c| c.starts_with("move ") || c.starts_with("maxspd") || c.starts_with("accdec")));
    // Two transfers: each opens, closes, opens (gripper), then the arm parks.
    let gripper_moves = d
        .commands
        .iter()
        .filter(|c| c.starts_with("move 5 "))
        .count();
    assert_eq!(gripper_moves, 6);
    let park = rig::start_units(&scene);
    assert_eq!(
        d.commands.last().unwrap(),
        &format!(
            "move 1 to {}, 2 to {}, 3 to {}, 4 to {}",
            park[0], park[1], park[2], park[3]
        )
    );
}

#[test]
fn placement_accuracy_over_a_tour_of_the_board() {
    let scene = default_scene();
    let p = marineblue::bench::placement(&scene, 70).unwrap();
    assert_eq!(p.failed, 0);
    assert_eq!(p.knocked_over, 0);
    assert!(p.max_mm <= 3.0 && p.mean_mm <= 1.5, "{p:?}");
    assert!(p.max_neighbour_mm <= 1.0, "{p:?}");
}

#[test]
fn a_board_turned_on_the_table_leaves_the_graveyards_and_reserve_where_the_robot_reaches() {
    // The board turned 4° and moved 10 mm: the robot's captures, castlings,
    // en passants and promotions of every regression game (both colours)
    // go to graveyards and reserve queens that stand on the table, reached
    // through the table's drawing, not the board's trained map.
    let scene = marineblue::scene::Scene::load(&repo_path("scenes/shifted-camera.toml"))
        .expect("scene loads");
    let p = marineblue::bench::placement_in_games(&scene).unwrap();
    // The person's own slip (their hand knocking one of their pieces) ends
    // that game's run: not the robot's figure, but counted, and rare.
    assert!(p.hand_slips <= 1, "{p:?}");
    assert!(p.moves >= 390, "{p:?}");
    assert_eq!((p.failed, p.knocked_over), (0, 0), "{p:?}");
    assert!(p.max_mm < 3.0, "{p:?}");
}

/// A king set down 6 mm off its centre — beyond its 4.5 mm capture radius —
/// in eight directions: the grasp aimed where vision sees it plays the move
/// cleanly every time (placed ≈ 1.1 mm from d2's centre); aimed at the
/// square's centre, two of the eight are held off the axis and set down
/// 3.7 and 4.9 mm off.
#[test]
fn the_grasp_aims_where_vision_sees_the_piece() {
    if !graphics_adapter() {
        return;
    }
    let scene = default_scene();
    let mut vision = marineblue::vision::Vision::new(rig::calibrate_vision(&scene, 1).unwrap());
    let cal = rig::calibrate_robot(&scene, 1).unwrap();
    let pos = position("4k3/8/8/8/8/8/8/4K3 w - - 0 1");
    let m = UciMove::from_ascii(b"e1d2").unwrap().to_move(&pos).unwrap();
    let after = pos.clone().play(m).unwrap();
    let mut failed_at_centre = 0;
    for d in [
        [6.0, 0.0],
        [0.0, 6.0],
        [-6.0, 0.0],
        [0.0, -6.0],
        [4.2, 4.2],
        [-4.2, 4.2],
        [4.2, -4.2],
        [-4.2, -4.2],
    ] {
        for aim in [true, false] {
            let mut world = World::new(&scene, pos.board(), 4);
            let king = world.piece_on(shakmaty::Square::E1).unwrap();
            world.nudge_piece(king, d);
            world.settle(1.0);
            let mut arm = RobotArm::new(&scene, cal.clone());
            if aim {
                let frame = marineblue::render::Camera::new(&scene, 3)
                    .unwrap()
                    .capture(&world)
                    .unwrap();
                let spots = vision.locate_pieces(&frame, pos.board()).unwrap();
                let seen = spots
                    .iter()
                    .find(|s| s.square == shakmaty::Square::E1)
                    .unwrap();
                let e = (seen.offset_mm[0] - d[0]).hypot(seen.offset_mm[1] - d[1]);
                assert!(e < 1.0, "{d:?}: seen at {:?}", seen.offset_mm);
                arm.aim_at_seen(pos.board(), spots.iter().map(|s| (s.square, s.offset_mm)));
            }
            {
                let mut drv = SimDriver::new(&mut world);
                arm.play(pos.board(), &m, &mut drv).unwrap();
            }
            world.settle(2.0);
            let clean = world.true_board() == *after.board()
                && world.knocked_over() == 0
                && world
                    .piece_on(shakmaty::Square::D2)
                    .is_some_and(|i| world.offset_from_square_mm(i, shakmaty::Square::D2) <= 3.0);
            if aim {
                assert!(
                    clean,
                    "{d:?}: aimed where it was seen, the move failed: {}",
                    world.true_board()
                );
            } else if !clean {
                failed_at_centre += 1;
            }
        }
    }
    assert!(
        failed_at_centre >= 1,
        "aimed at the centre, every grasp still worked"
    );
}

/// Robot control sweeps its own model of segment 4, the palm, the fingers
/// and a carried piece along each planned step against the pieces it
/// believes stand (parry3d): every step that moves the arm has a
/// clearance, the nearest piece is a neighbour of the move's squares, and
/// where a grasp's descent between neighbours passes closer than the margin
/// the fingers open less around a located piece, only where the move then
/// clears wider — for one of these start-position moves it does. `plan
/// --json` reports it.
#[test]
fn the_robot_checks_its_own_clearance_along_each_step() {
    let scene = default_scene();
    let cal = rig::calibrate_robot(&scene, 1).unwrap();
    let pos = Chess::default();
    let mut improved = 0;
    for uci in ["g1f3", "b1c3", "e2e4", "d2d4"] {
        let mut arm = RobotArm::new(&scene, cal.clone());
        // As if the camera had located every piece on its centre.
        arm.aim_at_seen(
            pos.board(),
            pos.board()
                .occupied()
                .into_iter()
                .map(|sq| (sq, [0.0, 0.0])),
        );
        let m = UciMove::from_ascii(uci.as_bytes())
            .unwrap()
            .to_move(&pos)
            .unwrap();
        arm.script_for(pos.board(), &m).unwrap();
        let c = &arm.last_clearances;
        // Down, close, lift, carry, down, open, up at least.
        assert!(c.len() >= 7, "{uci}: {c:?}");
        let tightest = c
            .iter()
            .min_by(|a, b| a.clearance_mm.total_cmp(&b.clearance_mm))
            .unwrap();
        let near: shakmaty::Square = tightest.nearest.parse().unwrap();
        let from = m.from().unwrap();
        assert!(
            near.distance(from) <= 1 || near.distance(m.to()) <= 1,
            "{uci}: nearest {near}"
        );
        if let Some(first) = arm.first_plan_least_clearance_mm {
            assert!(
                tightest.clearance_mm >= first,
                "{uci}: {first:.2} → {:.2}",
                tightest.clearance_mm
            );
            if tightest.clearance_mm > first {
                assert!(!arm.last_replanned.is_empty());
                improved += 1;
            }
        }
        eprintln!(
            "{uci}: least clearance {:.2} mm ({} {}), first plan {:?}, {:?}",
            tightest.clearance_mm,
            tightest.part,
            tightest.nearest,
            arm.first_plan_least_clearance_mm,
            arm.last_replanned
        );
    }
    assert!(improved >= 1, "no descent was given a wider way down");
    let out = marineblue(&[
        "plan",
        "--fen",
        "rnbqkbnr/pppppppp/8/8/8/8/PPPPPPPP/RNBQKBNR w KQkq - 0 1",
        "--move",
        "g1f3",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(j["script"].as_str().unwrap().contains("move 1 to"));
    assert!(j["min_clearance_mm"].as_f64().unwrap() > 0.0);
    let steps = j["clearances"].as_array().unwrap();
    assert!(steps
        .iter()
        .all(|s| s["purpose"].is_string() && s["part"].is_string()));
}
