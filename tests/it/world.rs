//! The rapier world: settling, the hand, the gripper, determinism.

use marineblue::sim::{frames, reach, Location, World};
use shakmaty::{fen::Fen, CastlingMode, Chess, Color, Position, Role, Square};

use crate::support::*;

#[test]
fn start_position_settles_on_square_centres() {
    let scene = default_scene();
    let mut w = World::new(&scene, &shakmaty::Board::default(), 1);
    w.run_for(1.0);
    assert_eq!(w.knocked_over(), 0);
    for (sq, _) in shakmaty::Board::default().iter() {
        let i = w.piece_on(sq).unwrap_or_else(|| panic!("no piece on {sq}"));
        let off = w.offset_from_square_mm(i, sq);
        assert!(off < 0.5, "{sq}: {off} mm off centre");
    }
    assert_eq!(w.true_board(), shakmaty::Board::default());
}

#[test]
fn any_fen_sets_up() {
    let scene = default_scene();
    let fen: Fen = "r1bqkbnr/pppp1ppp/2n5/4p3/4P3/5N2/PPPP1PPP/RNBQKB1R w KQkq - 2 3"
        .parse()
        .unwrap();
    let board = fen.as_setup().board.clone();
    let mut w = World::new(&scene, &board, 1);
    w.run_for(0.5);
    assert_eq!(w.true_board(), board);
}

#[test]
fn hand_moves_e2_to_e4_upright() {
    let scene = default_scene();
    let mut w = World::new(&scene, &shakmaty::Board::default(), 3);
    let pos = Chess::default();
    let mv = shakmaty::uci::UciMove::from_ascii(b"e2e4")
        .unwrap()
        .to_move(&pos)
        .unwrap();
    assert!(w.hand_play(&mv));
    w.run_hand(30.0);
    w.settle(2.0);
    let i = w.piece_on(Square::E4).expect("pawn on e4");
    assert_eq!(w.pieces[i].piece.role, Role::Pawn);
    let (_, tilt) = w.piece_pose_mm(i);
    assert!(tilt < 2.0, "tilt {tilt}");
    assert!(w.offset_from_square_mm(i, Square::E4) <= scene.hand.max_scatter_mm + 0.5);
    assert_eq!(w.true_board(), pos.play(mv).unwrap().board().clone());
    assert_eq!(w.knocked_over(), 0);
}

#[test]
fn capture_puts_the_victim_in_the_graveyard() {
    let scene = default_scene();
    let fen: Fen = "rnbqkbnr/ppp1pppp/8/3p4/4P3/8/PPPP1PPP/RNBQKBNR w KQkq d6 0 2"
        .parse()
        .unwrap();
    let pos: Chess = fen.into_position(CastlingMode::Standard).unwrap();
    let mut w = World::new(&scene, pos.board(), 5);
    w.settle(1.0);
    let victim = w.piece_on(Square::D5).unwrap();
    let mv = shakmaty::uci::UciMove::from_ascii(b"e4d5")
        .unwrap()
        .to_move(&pos)
        .unwrap();
    assert!(w.hand_play(&mv));
    w.run_hand(60.0);
    w.settle(2.0);
    assert_eq!(w.location(victim), Location::OffBoard);
    let (c, tilt) = w.piece_pose_mm(victim);
    let slot = scene.graveyard.grid(Color::Black).slots_mm()[0];
    let d = ((c[0] - slot[0]).powi(2) + (c[1] - slot[1]).powi(2)).sqrt();
    assert!(
        d < 5.0 && tilt < 2.0,
        "victim {d} mm from its slot, tilt {tilt}"
    );
    assert_eq!(w.true_board(), pos.play(mv).unwrap().board().clone());
}

#[test]
fn same_scene_and_seed_give_bit_identical_poses() {
    let scene = default_scene();
    let run = || {
        let mut w = World::new(&scene, &shakmaty::Board::default(), 9);
        let pos = Chess::default();
        let mv = shakmaty::uci::UciMove::from_ascii(b"g1f3")
            .unwrap()
            .to_move(&pos)
            .unwrap();
        w.hand_play(&mv);
        w.run_hand(30.0);
        w.run_for(0.5);
        w.pose_bits()
    };
    assert_eq!(run(), run());
}

#[test]
fn centred_grasp_lifts_and_places_the_piece() {
    let scene = default_scene();
    let mut w = World::new(&scene, &shakmaty::Board::default(), 1);
    w.settle(1.0);
    let i = w.piece_on(Square::D7).unwrap();
    let (c, _) = w.piece_pose_mm(i);
    let open = gripper_units_for_opening(&w, 30.0);
    let shut = gripper_units_for_opening(&w, 12.0);
    let grasp = reach::grasp_height_mm(&scene, Role::Pawn);
    let carry = reach::carry_height_mm(&scene, Role::Pawn);
    arm_to(&mut w, [c[0], c[1]], carry, open);
    arm_vertical(&mut w, [c[0], c[1]], carry, grasp, open);
    arm_to(&mut w, [c[0], c[1]], grasp, shut);
    w.run_for(0.3);
    assert_eq!(w.location(i), Location::Held, "the cups took the pawn");
    arm_vertical(&mut w, [c[0], c[1]], grasp, carry, shut);
    let d5 = frames::square_center_mm(&scene, 3, 4);
    arm_to(&mut w, d5, carry, shut);
    arm_vertical(&mut w, d5, carry, grasp + 0.5, shut);
    arm_to(&mut w, d5, grasp + 0.5, open);
    w.run_for(0.3);
    arm_vertical(&mut w, d5, grasp + 0.5, carry, open);
    w.settle(2.0);
    assert_eq!(w.location(i), Location::Square(Square::D5));
    let err = w.offset_from_square_mm(i, Square::D5);
    assert!(err < 3.0, "placed {err} mm off centre");
    assert_eq!(w.knocked_over(), 0);
}

#[test]
fn off_centre_grasp_fails_and_disturbs_instead_of_lifting() {
    let scene = default_scene();
    let mut w = World::new(&scene, &shakmaty::Board::default(), 1);
    w.settle(1.0);
    let i = w.piece_on(Square::D7).unwrap();
    let (c, _) = w.piece_pose_mm(i);
    let open = gripper_units_for_opening(&w, 30.0);
    let shut = gripper_units_for_opening(&w, 4.0);
    let grasp = reach::grasp_height_mm(&scene, Role::Pawn);
    let carry = reach::carry_height_mm(&scene, Role::Pawn);
    // 11 mm off along the ranks: outside the 5 mm capture radius, inside the fingers' sweep.
    let p = [c[0], c[1] + 11.0];
    arm_to(&mut w, p, carry, open);
    arm_vertical(&mut w, p, carry, grasp, open);
    arm_to(&mut w, p, grasp, shut);
    w.run_for(0.3);
    assert_ne!(w.location(i), Location::Held, "no silent success");
    arm_vertical(&mut w, p, grasp, carry, shut);
    w.settle(2.0);
    let (after, _) = w.piece_pose_mm(i);
    // Whatever happened (pushed aside, jammed and tipped), it is not a grasp:
    // the pawn is not held upright in the cups.
    let upright_in_air =
        after[2] > scene.pieces.pawn.height_mm / 2.0 + 1.0 && w.piece_pose_mm(i).1 < 2.0;
    assert!(
        !upright_in_air,
        "the pawn hangs upright from the gripper: a silent grasp"
    );
    let moved = ((after[0] - c[0]).powi(2) + (after[1] - c[1]).powi(2)).sqrt();
    let tilt = w.piece_pose_mm(i).1;
    assert!(
        moved > 0.5 || tilt > 2.0 || w.location(i) != Location::Square(Square::D7),
        "a finger closing on the pawn must disturb it (moved {moved} mm, tilt {tilt}°)"
    );
}

#[test]
fn hand_takes_a_knight_from_between_bishop_and_rook_without_touching_them() {
    let scene = default_scene();
    let mut w = World::new(&scene, &shakmaty::Board::default(), 1);
    w.settle(1.0);
    let before: Vec<[f64; 3]> = (0..w.pieces.len()).map(|i| w.piece_pose_mm(i).0).collect();
    let knight = w.piece_on(Square::G1).unwrap();
    let pos = Chess::default();
    let mv = shakmaty::uci::UciMove::from_ascii(b"g1f3")
        .unwrap()
        .to_move(&pos)
        .unwrap();
    assert!(w.hand_play(&mv));
    w.run_hand(30.0);
    w.settle(2.0);
    for (i, b) in before.iter().enumerate() {
        if i != knight {
            let a = w.piece_pose_mm(i).0;
            let d = (a[0] - b[0]).hypot(a[1] - b[1]);
            assert!(d < 0.5, "{:?} moved {d:.2} mm", w.pieces[i].piece);
        }
    }
}

/// What a close of the gripper at a square's centre did to a piece standing
/// `offset_mm` off it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum GraspOutcome {
    /// Lifted in the cups, centred on the gripper axis.
    Held,
    /// Not lifted; pushed this far, or tipped, or untouched.
    Pushed,
    Tipped,
    Missed,
}

fn grasp_off_centre(role: Role, offset_mm: f64, along_faces: bool) -> GraspOutcome {
    let scene = default_scene();
    let mut board = shakmaty::Board::empty();
    board.set_piece_at(
        Square::D4,
        shakmaty::Piece {
            color: shakmaty::Color::White,
            role,
        },
    );
    let aim = frames::square_center_mm(&scene, 3, 3);
    let grasp = reach::grasp_height_mm(&scene, role);
    let carry = reach::carry_height_mm(&scene, role);
    // The servos' dead band and backlash put the gripper a little off its
    // aim: where its axis really comes down, from the same (deterministic)
    // motion over an empty board.
    let axis = {
        let mut dry = World::new(&scene, &shakmaty::Board::empty(), 1);
        dry.settle(1.0);
        let open = gripper_units_for_opening(&dry, 30.0);
        arm_to(&mut dry, aim, carry, open);
        arm_vertical(&mut dry, aim, carry, grasp, open);
        let pose = dry.arm.pose();
        let h = pose.headings_rad[2];
        let g = pose.grasp_mm;
        // Along the finger faces (the gripper's heading) closing cannot
        // correct an offset: the cups alone decide. Across them the
        // closing fingers sweep the piece towards the axis.
        let dir = if along_faces {
            [h.cos(), h.sin()]
        } else {
            [-h.sin(), h.cos()]
        };
        ([g[0], g[1]], dir)
    };
    let (axis, dir) = axis;
    let mut w = World::new(&scene, &board, 1);
    w.settle(1.0);
    let i = w.piece_on(Square::D4).unwrap();
    let (c, _) = w.piece_pose_mm(i);
    w.nudge_piece(
        i,
        [
            axis[0] + offset_mm * dir[0] - c[0],
            axis[1] + offset_mm * dir[1] - c[1],
        ],
    );
    w.settle(1.0);
    let (c0, _) = w.piece_pose_mm(i);
    let open = gripper_units_for_opening(&w, 30.0);
    let shut = gripper_units_for_opening(&w, 4.0);
    arm_to(&mut w, aim, carry, open);
    arm_vertical(&mut w, aim, carry, grasp, open);
    arm_to(&mut w, aim, grasp, shut);
    w.run_for(0.3);
    arm_vertical(&mut w, aim, grasp, carry, shut);
    if w.location(i) == Location::Held {
        let (c, _) = w.piece_pose_mm(i);
        let g = w.arm.pose().grasp_mm;
        let off = (c[0] - g[0]).hypot(c[1] - g[1]);
        assert!(
            off < 0.5,
            "{role:?} at {offset_mm} mm: held {off:.2} mm off the axis"
        );
        return GraspOutcome::Held;
    }
    w.settle(2.0);
    let (c, tilt) = w.piece_pose_mm(i);
    let moved = (c[0] - c0[0]).hypot(c[1] - c0[1]);
    if tilt > 10.0 {
        GraspOutcome::Tipped
    } else if moved > 0.5 {
        GraspOutcome::Pushed
    } else {
        GraspOutcome::Missed
    }
}

#[test]
fn each_piece_type_is_captured_within_its_own_radius_and_disturbed_beyond() {
    // Capture radius = cup radius + chamfer − head radius (11 + 3.5 − r):
    // pawn 6.5 mm, knight/bishop/rook 5.5 mm, queen/king 4.5 mm.
    let scene = default_scene();
    let mut table = Vec::new();
    for role in [
        Role::Pawn,
        Role::Knight,
        Role::Bishop,
        Role::Rook,
        Role::Queen,
        Role::King,
    ] {
        let radius = scene
            .arm
            .gripper
            .capture_radius_mm(scene.pieces.shape(role).diameter_mm);
        for offset in [0.0, 3.0, 5.0, 7.0, 9.0] {
            let along = grasp_off_centre(role, offset, true);
            let across = grasp_off_centre(role, offset, false);
            table.push(format!(
                "{role:?} {offset} mm: along the finger faces {along:?}, across them {across:?}"
            ));
            if offset <= radius {
                assert_eq!(
                    along,
                    GraspOutcome::Held,
                    "{role:?} at {offset} mm (radius {radius})"
                );
            } else {
                assert_ne!(
                    along,
                    GraspOutcome::Held,
                    "{role:?} at {offset} mm (radius {radius})"
                );
            }
            // Across the faces the fingers centre what the cups would:
            // never less than along them.
            if along == GraspOutcome::Held {
                assert_eq!(across, GraspOutcome::Held, "{role:?} at {offset} mm across");
            }
        }
    }
    eprintln!("{}", table.join("\n"));
}
