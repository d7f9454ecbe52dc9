//! Robot control in the twin: calibration, whole chess moves through Robix,
//! placement accuracy.

use marineblue::rig::{self, RobotArm};
use marineblue::robot::driver::RecordingDriver;
use marineblue::sim::driver::SimDriver;
use marineblue::sim::{Location, World};
use shakmaty::{fen::Fen, uci::UciMove, CastlingMode, Chess, Color, Position};

use crate::support::*;

#[test]
fn calibration_recovers_the_hidden_maps_and_the_board() {
    let scene = default_scene();
    let cal = rig::calibrate_robot(&scene, 1).unwrap();
    for (i, m) in cal.maps.iter().enumerate() {
        assert!(m.rms_deg < 0.1, "servo {}: fit rms {}", i + 1, m.rms_deg);
        // Up and down maps straddle the true map by about the backlash and dead band.
        let s = &scene.arm.servos[i];
        for u in [-900.0, 0.0, 900.0] {
            let truth = s.true_map.angle_deg(u);
            let (up, down) = (m.angle_deg(u), cal.maps_down[i].angle_deg(u));
            let band = s.backlash_deg + s.deadband_units * s.true_map.scale_deg_per_unit.abs();
            assert!(
                (up - truth).abs() < band && (down - truth).abs() < band,
                "servo {} at {u}: {up} {down} vs {truth}",
                i + 1
            );
        }
    }
    // The corners of a nominal board seen from the robot: a1 is far right.
    let a1 = cal.corners_mm[0];
    assert!(
        (a1[0] - 325.0).abs() < 3.0 && (a1[1] + 105.0).abs() < 3.0,
        "{a1:?}"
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
    assert!(p.moves >= 400, "{p:?}");
    assert_eq!((p.failed, p.knocked_over), (0, 0), "{p:?}");
    assert!(p.max_mm < 3.0, "{p:?}");
}
