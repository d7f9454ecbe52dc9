//! The game loop: a short headless game in the twin, through the CLI.

use std::process::Command;

use crate::support::*;

#[test]
fn a_short_game_plays_with_camera_feedback_and_writes_its_records() {
    let out = std::env::temp_dir().join(format!("marineblue-it-{}-game", std::process::id()));
    let Some(_) = play_json(&[
        "play",
        "--max-plies",
        "24",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]) else {
        return;
    };
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    for field in [
        "result",
        "termination",
        "plies",
        "final_fen",
        "true_final_board",
        "moves",
        "robot_moves",
        "max_placement_error_mm",
        "mean_placement_error_mm",
        "pieces_knocked_over",
        "vision_mismatches",
        "unrecovered_faults",
        "sim_seconds",
        "wall_seconds",
        "faults",
    ] {
        assert!(report.get(field).is_some(), "report.json lacks {field}");
    }
    assert_eq!(report["unrecovered_faults"], 0);
    assert_eq!(report["vision_mismatches"], 0);
    assert_eq!(report["pieces_knocked_over"], 0);
    let board_of_fen = report["final_fen"]
        .as_str()
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .to_string();
    assert_eq!(
        report["true_final_board"].as_str().unwrap(),
        board_of_fen,
        "the pieces truly stand where the game says"
    );
    assert!(report["max_placement_error_mm"].as_f64().unwrap() <= 3.0);
    let moves = report["moves"].as_array().unwrap();
    assert!(
        moves
            .iter()
            .filter(|m| m["by"] == "human")
            .all(|m| m["uci"] == m["detected_uci"]),
        "vision recognised every human move"
    );
    let pgn = std::fs::read_to_string(out.join("game.pgn")).unwrap();
    let games = marineblue::pgn::parse(&pgn).unwrap();
    assert_eq!(
        games[0].moves.len(),
        report["plies"].as_u64().unwrap() as usize
    );
    assert_eq!(games[0].tag("Seed"), Some("3"));
}

/// Replays every game of a PGN through the real pipeline (the human side by
/// the simulated person's hand, seen by vision only; the robot side by the
/// arm), two at a time on the two cores.
///
/// Asserted per game: every move played, the final position equal to the
/// PGN's, the pieces truly standing where the game says, no vision mismatch,
/// no unrecovered fault, no piece knocked over, every placement within 3 mm.
#[test]
fn every_regression_game_replays_in_the_twin() {
    replay_every_game("tests/data/regression.pgn");
}

/// Four lichess games the project was never tuned on (CC0; a promotion,
/// castling, captures, mate): the same checks.
#[test]
fn unseen_lichess_games_replay_in_the_twin() {
    replay_every_game("tests/data/unseen.pgn");
}

/// The person plays the PGN's moves for its side (the loop is never told
/// them: it sees them on the board), the robot plays the other side's.
fn replay_every_game(file: &str) {
    let text = std::fs::read_to_string(repo_path(file)).unwrap();
    let games = marineblue::pgn::parse(&text).unwrap();
    // Each file's games get their own folders (both tests run at once).
    let stem = std::path::Path::new(file)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("pgn")
        .to_string();
    let stem = &stem;
    let scene = default_scene();
    if !graphics_adapter() {
        return;
    }
    let results: Vec<(usize, marineblue::game::Report, String)> = std::thread::scope(|s| {
        let chunks: Vec<Vec<usize>> = vec![
            (0..games.len()).step_by(2).collect(),
            (1..games.len()).step_by(2).collect(),
        ];
        let handles: Vec<_> = chunks
            .into_iter()
            .map(|idx| {
                let (games, scene) = (&games, &scene);
                s.spawn(move || {
                    idx.into_iter()
                        .map(|i| {
                            let g = &games[i];
                            let out = std::env::temp_dir().join(format!(
                                "marineblue-it-{}-replay-{stem}-{}",
                                std::process::id(),
                                i + 1
                            ));
                            let cfg = marineblue::game::GameConfig {
                                human: marineblue::game::HumanSpec::Random,
                                max_plies: usize::MAX,
                                replay: Some((g.start.clone(), g.moves.clone(), g.result.clone())),
                                ..marineblue::game::GameConfig::new(scene.clone(), out)
                            };
                            let report = marineblue::rig::play_twin(&cfg).unwrap();
                            (
                                i,
                                report,
                                shakmaty::Position::board(&g.final_position()).to_string(),
                            )
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    for (i, r, want) in results {
        let n = i + 1;
        eprintln!(
            "game {n}: {} plies, knocked over {}, placement max {:.2} mm",
            r.plies, r.pieces_knocked_over, r.max_placement_error_mm
        );
        assert_eq!(r.plies, games[i].moves.len(), "game {n}: every move played");
        assert_eq!(
            r.final_fen.split(' ').next().unwrap(),
            want,
            "game {n}: final position"
        );
        assert_eq!(
            r.true_final_board, want,
            "game {n}: the pieces truly stand there"
        );
        assert_eq!(r.vision_mismatches, 0, "game {n}");
        assert_eq!(r.unrecovered_faults, 0, "game {n}: {:?}", r.faults);
        assert_eq!(r.pieces_knocked_over, 0, "game {n}: {:?}", r.knocked_over);
        assert!(
            r.max_placement_error_mm <= 3.0,
            "game {n}: placement {:.2} mm",
            r.max_placement_error_mm
        );
    }
}

#[test]
fn a_resumed_game_ends_where_an_uninterrupted_one_does() {
    let base = std::env::temp_dir().join(format!("marineblue-it-{}-resume", std::process::id()));
    let play = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_marineblue"))
            .args(args)
            .current_dir(repo_path(""))
            .output()
            .unwrap()
    };
    if !graphics_adapter() {
        return;
    }
    let (a, b) = (base.join("a"), base.join("b"));
    let full = play(&[
        "play",
        "--max-plies",
        "16",
        "--out",
        a.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        full.status.success(),
        "{}",
        String::from_utf8_lossy(&full.stderr)
    );
    assert!(
        play(&["play", "--max-plies", "8", "--out", b.to_str().unwrap()])
            .status
            .success()
    );
    let resumed = play(&[
        "play",
        "--max-plies",
        "16",
        "--resume",
        b.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    let fen = |dir: &std::path::Path| {
        let r: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("report.json")).unwrap()).unwrap();
        r["final_fen"].as_str().unwrap().to_string()
    };
    assert_eq!(fen(&a), fen(&b));
}

#[test]
fn a_bumped_piece_is_seen_and_put_right() {
    let out = std::env::temp_dir().join(format!("marineblue-it-{}-bump", std::process::id()));
    let run = Command::new(env!("CARGO_BIN_EXE_marineblue"))
        .args([
            "play",
            "--max-plies",
            "6",
            "--bump",
            "4:26,0",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ])
        .current_dir(repo_path(""))
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(r["faults"][0]["kind"], "verify");
    assert_eq!(r["faults"][0]["recovered"], true);
    assert_eq!(r["unrecovered_faults"], 0);
    assert_eq!(r["moves"][3]["retries"], 1);
    assert_eq!(
        r["true_final_board"].as_str().unwrap(),
        r["final_fen"].as_str().unwrap().split(' ').next().unwrap()
    );
}

/// A placed piece pushed 6 mm within its square: the camera still reads
/// the move, but sees the piece off its square's centre by more than the
/// robot's tolerance; it is re-grasped where the camera sees it and set
/// down on the centre.
#[test]
fn a_piece_set_down_off_its_centre_is_set_down_again() {
    let out = std::env::temp_dir().join(format!("marineblue-it-{}-recentre", std::process::id()));
    let Some(r) = play_json(&[
        "play",
        "--max-plies",
        "6",
        "--bump",
        "4:6,0",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]) else {
        return;
    };
    assert_eq!(r["termination"], "max-plies", "{}", r["faults"]);
    assert_eq!(r["faults"].as_array().unwrap().len(), 1, "{}", r["faults"]);
    assert_eq!(r["faults"][0]["kind"], "verify");
    assert!(
        r["faults"][0]["message"]
            .as_str()
            .unwrap()
            .contains("off its square's centre"),
        "{}",
        r["faults"][0]["message"]
    );
    assert_eq!(r["faults"][0]["recovered"], true);
    assert_eq!(r["moves"][3]["retries"], 1);
    let placed = r["moves"][3]["placement_error_mm"].as_f64().unwrap();
    assert!(placed <= 3.0, "set down again {placed:.2} mm off");
    assert_eq!(r["unrecovered_faults"], 0);
    let _ = std::fs::remove_dir_all(out);
}

/// A placed piece pushed 14 mm off its square: the camera sees the square
/// empty and no piece elsewhere; the robot re-grasps it where the camera
/// locates it. (Before: no correction for a piece missing alone, and the
/// game was adjourned at the person's next move.)
#[test]
fn a_piece_pushed_off_its_square_is_regrasped_where_the_camera_sees_it() {
    let out = std::env::temp_dir().join(format!("marineblue-it-{}-regrasp", std::process::id()));
    let Some(r) = play_json(&[
        "play",
        "--max-plies",
        "8",
        "--bump",
        "6:0,14",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]) else {
        return;
    };
    assert_eq!(r["termination"], "max-plies", "{}", r["faults"]);
    assert_eq!(r["faults"].as_array().unwrap().len(), 1, "{}", r["faults"]);
    assert_eq!(r["faults"][0]["kind"], "verify");
    assert_eq!(r["faults"][0]["recovered"], true);
    assert_eq!(r["moves"][5]["retries"], 1);
    assert_eq!(r["unrecovered_faults"], 0);
    let _ = std::fs::remove_dir_all(out);
}

/// A placed piece pushed onto the corner of four squares: two
/// corrections cannot put it right, so the person is asked to set the
/// board up as the game stands (square by square), the loop waits for the
/// camera to see it, and the game goes on. (Before: adjourned.)
#[test]
fn when_corrections_give_up_the_person_is_asked_to_restore_the_board() {
    let out = std::env::temp_dir().join(format!("marineblue-it-{}-restore", std::process::id()));
    let Some(r) = play_json(&[
        "play",
        "--max-plies",
        "6",
        "--bump",
        "4:15,15",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]) else {
        return;
    };
    assert_eq!(r["termination"], "max-plies", "{}", r["faults"]);
    let faults = r["faults"].as_array().unwrap();
    let restore = faults
        .iter()
        .find(|f| f["kind"] == "restore-board")
        .unwrap_or_else(|| panic!("no restore-board fault: {faults:?}"));
    assert_eq!(restore["recovered"], true);
    let message = restore["message"].as_str().unwrap();
    assert!(message.contains("belongs here"), "{message}");
    assert_eq!(faults[0]["kind"], "verify");
    assert!(
        faults[0]["message"]
            .as_str()
            .unwrap()
            .ends_with("the person restored the board"),
        "{}",
        faults[0]["message"]
    );
    assert_eq!(r["unrecovered_faults"], 0);
    assert_eq!(
        r["true_final_board"].as_str().unwrap(),
        r["final_fen"].as_str().unwrap().split(' ').next().unwrap()
    );
    let _ = std::fs::remove_dir_all(out);
}

fn play_json(args: &[&str]) -> Option<serde_json::Value> {
    if !graphics_adapter() {
        return None;
    }
    let run = Command::new(env!("CARGO_BIN_EXE_marineblue"))
        .args(args)
        .current_dir(repo_path(""))
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    Some(serde_json::from_slice(&run.stdout).unwrap())
}

#[test]
fn an_illegal_human_move_is_redone_and_the_game_goes_on() {
    let out = std::env::temp_dir().join(format!("marineblue-it-{}-illegal", std::process::id()));
    let Some(r) = play_json(&[
        "play",
        "--max-plies",
        "6",
        "--illegal-at",
        "3",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]) else {
        return;
    };
    assert_eq!(r["faults"][0]["kind"], "redo-your-move");
    assert_eq!(r["faults"][0]["recovered"], true);
    assert_eq!(r["plies"], 6);
    assert_eq!(r["unrecovered_faults"], 0);
    assert_eq!(
        r["true_final_board"].as_str().unwrap(),
        r["final_fen"].as_str().unwrap().split(' ').next().unwrap()
    );
}

#[test]
fn a_hand_left_over_the_board_is_waited_for() {
    let out = std::env::temp_dir().join(format!("marineblue-it-{}-linger", std::process::id()));
    let Some(r) = play_json(&[
        "play",
        "--max-plies",
        "4",
        "--linger",
        "3:5",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]) else {
        return;
    };
    let m = &r["moves"][2];
    assert_eq!(m["uci"], m["detected_uci"]);
    assert!(
        m["sim_seconds"].as_f64().unwrap() > r["moves"][0]["sim_seconds"].as_f64().unwrap() + 4.0,
        "it waited for the hand"
    );
    assert_eq!(r["unrecovered_faults"], 0);
}

#[test]
fn an_engine_answering_nonsense_is_restarted_then_replaced_by_the_builtin() {
    use std::os::unix::fs::PermissionsExt;
    let dir = std::env::temp_dir().join(format!("marineblue-it-{}-badengine", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let engine = dir.join("broken-uci.sh");
    std::fs::write(
        &engine,
        "#!/bin/sh\nwhile read line; do case \"$line\" in uci) echo 'id name Broken'; echo uciok;; isready) echo readyok;; go*) echo 'bestmove a1a1';; quit) exit 0;; esac; done\n",
    )
    .unwrap();
    std::fs::set_permissions(&engine, std::fs::Permissions::from_mode(0o755)).unwrap();
    let spec = format!("uci:{}", engine.display());
    let out = dir.join("out");
    let Some(r) = play_json(&[
        "play",
        "--max-plies",
        "4",
        "--robot-engine",
        &spec,
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]) else {
        return;
    };
    assert_eq!(r["faults"][0]["kind"], "engine");
    assert_eq!(r["faults"][0]["recovered"], true);
    assert!(
        r["faults"][0]["message"]
            .as_str()
            .unwrap()
            .contains("built-in"),
        "{}",
        r["faults"][0]["message"]
    );
    assert_eq!(r["plies"], 4);
    assert_eq!(r["unrecovered_faults"], 0);
}

#[test]
fn a_hand_reaching_in_during_a_robot_move_pauses_the_arm() {
    let out = std::env::temp_dir().join(format!("marineblue-it-{}-intrude", std::process::id()));
    let Some(r) = play_json(&[
        "play",
        "--max-plies",
        "2",
        "--intrude",
        "2:5",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]) else {
        return;
    };
    assert_eq!(r["faults"][0]["kind"], "safety");
    assert_eq!(r["faults"][0]["recovered"], true);
    assert_eq!(r["safety_pauses"], 1);
    assert_eq!(r["false_safety_pauses"], 0, "the hand was really there");
    assert!(
        r["moves"][1]["sim_seconds"].as_f64().unwrap() > 9.0,
        "the arm waited for the hand"
    );
    assert_eq!(r["unrecovered_faults"], 0);
    assert_eq!(
        r["true_final_board"].as_str().unwrap(),
        r["final_fen"].as_str().unwrap().split(' ').next().unwrap()
    );
}

#[test]
fn under_promotions_with_nothing_captured_play_on_with_stand_ins() {
    // Neither side has lost a piece: a rook, a bishop and a knight are
    // promoted to all the same, with the spares there are (reserve queens,
    // the first promoted pawn), and the records say which stood in.
    let out = std::env::temp_dir().join(format!("marineblue-it-{}-stand-ins", std::process::id()));
    let Some(r) = play_json(&[
        "replay",
        "tests/data/under-promotions.pgn",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]) else {
        return;
    };
    assert_eq!(r["termination"], "end-of-pgn");
    assert_eq!(r["unrecovered_faults"], 0, "{}", r["faults"]);
    assert_eq!(r["plies"], 5);
    let stand_ins: Vec<(String, Option<String>)> = r["moves"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            (
                m["san"].as_str().unwrap().to_string(),
                m["stand_in"].as_str().map(str::to_string),
            )
        })
        .collect();
    let said = |san: &str| {
        stand_ins
            .iter()
            .find(|(s, _)| s == san)
            .and_then(|(_, w)| w.clone())
            .unwrap_or_default()
    };
    assert_eq!(
        said("a8=R"),
        "a White Queen from the reserve stands for the Rook"
    );
    assert_eq!(
        said("b8=B"),
        "a White Pawn from graveyard slot 1 stands for the Bishop"
    );
    assert_eq!(
        said("h1=N"),
        "a Black Queen from the reserve stands for the Knight"
    );
    // The twin counts each stand-in as what it stands for.
    assert_eq!(
        r["true_final_board"].as_str().unwrap(),
        r["final_fen"].as_str().unwrap().split(' ').next().unwrap()
    );
    let _ = std::fs::remove_dir_all(out);
}

#[test]
fn the_twin_measures_whether_a_hand_is_over_the_board() {
    use marineblue::game::seams::TwinExtras;
    let scene = default_scene();
    let Ok(camera) = marineblue::render::Camera::new(&scene, 1) else {
        assert_ne!(
            std::env::var("CI").as_deref(),
            Ok("true"),
            "CI needs an adapter"
        );
        return;
    };
    let world = marineblue::sim::World::new(&scene, &shakmaty::Board::default(), 1);
    let mut table = marineblue::sim::table::TwinTable::new(world, camera, None);
    assert!(
        !table.something_over_board(),
        "the hand at rest beside the board"
    );
    table
        .world
        .hand
        .push(marineblue::sim::hand::HandJob::Hover {
            at_mm: [100.0, 110.0, 70.0],
            seconds: 5.0,
        });
    table.world.run_for(1.5);
    assert!(table.something_over_board(), "the hand over d4");
    table.world.run_for(6.0);
    assert!(!table.something_over_board(), "the hand back at rest");
}

/// A second table: the twin seen through a wrapper that counts what the loop
/// asks of it and offers none of the twin's extras (as a hardware table) —
/// the loop plays on any `Table`.
struct CountingTable {
    inner: marineblue::sim::table::TwinTable,
    captures: std::rc::Rc<std::cell::Cell<usize>>,
    turns: std::rc::Rc<std::cell::Cell<usize>>,
    /// The camera fails from the moment the arm's port is first used.
    blind_when_driven: bool,
    driven: bool,
    /// Whether the camera has failed, and the commands sent since.
    blinded: bool,
    sent_blind: std::rc::Rc<std::cell::Cell<usize>>,
}

/// The twin's port, counting commands sent once the camera has failed.
struct CountingPort<'a> {
    inner: Box<dyn marineblue::robot::driver::ServoDriver + 'a>,
    blind: bool,
    sent_blind: std::rc::Rc<std::cell::Cell<usize>>,
}

impl marineblue::robot::driver::ServoDriver for CountingPort<'_> {
    fn send(&mut self, native: &str) -> Result<(), marineblue::robot::driver::DriverError> {
        if self.blind {
            self.sent_blind.set(self.sent_blind.get() + 1);
        }
        self.inner.send(native)
    }
    fn wait_motion(&mut self) -> Result<(), marineblue::robot::driver::DriverError> {
        self.inner.wait_motion()
    }
    fn pause(&mut self, s: f64) -> Result<(), marineblue::robot::driver::DriverError> {
        self.inner.pause(s)
    }
}

use marineblue::game::seams::{Clock, ControllerPort, FrameSource, Opponent, Table};

impl FrameSource for CountingTable {
    fn capture(&mut self, out: &mut image::RgbImage) -> Result<(), String> {
        self.captures.set(self.captures.get() + 1);
        if self.blind_when_driven && self.driven {
            self.blinded = true;
            return Err("camera unplugged".into());
        }
        self.inner.capture(out)
    }
}
impl Clock for CountingTable {
    fn now_s(&self) -> f64 {
        self.inner.now_s()
    }
    fn wait(&mut self, s: f64) {
        self.inner.wait(s)
    }
    fn settle(&mut self) {
        self.inner.settle()
    }
}
impl ControllerPort for CountingTable {
    fn port(&mut self) -> Box<dyn marineblue::robot::driver::ServoDriver + '_> {
        self.driven = true;
        Box::new(CountingPort {
            inner: self.inner.port(),
            blind: self.blinded,
            sent_blind: self.sent_blind.clone(),
        })
    }
}
impl Opponent for CountingTable {
    fn your_turn(&mut self, robot_played: Option<&str>) {
        self.turns.set(self.turns.get() + 1);
        self.inner.your_turn(robot_played)
    }
    fn redo_your_move(&mut self, why: &str) {
        self.inner.redo_your_move(why)
    }
    fn remind(&mut self, waited_s: f64) {
        self.inner.remind(waited_s)
    }
    fn restore_board(&mut self, board: &str, wrong: &[String]) {
        self.inner.restore_board(board, wrong)
    }
    fn promotion(&mut self, square: shakmaty::Square, timeout_s: f64) -> Option<shakmaty::Role> {
        self.inner.promotion(square, timeout_s)
    }
    fn move_seen(&mut self, san: &str) {
        self.inner.move_seen(san)
    }
}
/// No extras: as a hardware table, no ground truth.
impl Table for CountingTable {}

/// The twin's table for a default game with this scene and seed.
fn twin(scene: &marineblue::scene::Scene, seed: u64) -> marineblue::sim::table::TwinTable {
    let cfg = marineblue::game::GameConfig {
        seed,
        ..marineblue::game::GameConfig::new(scene.clone(), std::env::temp_dir())
    };
    marineblue::rig::twin_table(&cfg).expect("the twin's table")
}

/// A counting table on the default twin, and both calibrations made there.
fn counting_table(
    scene: &marineblue::scene::Scene,
    blind_when_driven: bool,
) -> (
    CountingTable,
    marineblue::vision::calibration::VisionCalibration,
    marineblue::robot::calibration::RobotCalibration,
) {
    let table = CountingTable {
        inner: twin(scene, 1),
        captures: Default::default(),
        turns: Default::default(),
        blind_when_driven,
        driven: false,
        blinded: false,
        sent_blind: Default::default(),
    };
    let vision = marineblue::rig::calibrate_vision(scene, 1).unwrap();
    let robot = marineblue::rig::calibrate_robot(scene, 1).unwrap();
    (table, vision, robot)
}

#[test]
fn the_loop_plays_on_any_table() {
    let scene = default_scene();
    if !graphics_adapter() {
        return;
    }
    let (table, vision, robot) = counting_table(&scene, false);
    let (captures, opponent_moves) = (table.captures.clone(), table.turns.clone());
    let cfg = marineblue::game::GameConfig {
        robot_engine: "builtin:depth=2".parse().unwrap(),
        human: "engine:builtin:depth=1".parse().unwrap(),
        max_plies: 4,
        ..marineblue::game::GameConfig::new(
            scene.clone(),
            std::env::temp_dir().join(format!("marineblue-it-{}-table", std::process::id())),
        )
    };
    let r = marineblue::game::play_on(&cfg, Box::new(table), vision, robot, 0.0).unwrap();
    assert_eq!(r.plies, 4);
    assert_eq!(r.unrecovered_faults, 0);
    assert_eq!(opponent_moves.get(), 2);
    assert!(
        captures.get() >= 8,
        "vision read every ply through the table ({} frames)",
        captures.get()
    );
    assert!(
        r.true_final_board.is_empty(),
        "no ground truth on a table without it"
    );
}

/// The camera fails once the robot's move has begun: the safety guard fails
/// closed (no frame, no motion): the game ends with the fault, and the arm
/// was sent nothing after the camera failed.
#[test]
fn no_frame_means_no_motion() {
    let scene = default_scene();
    if !graphics_adapter() {
        return;
    }
    let (table, vision, robot) = counting_table(&scene, true);
    let sent_blind = table.sent_blind.clone();
    let cfg = marineblue::game::GameConfig {
        max_plies: 4,
        ..marineblue::game::GameConfig::new(
            scene.clone(),
            std::env::temp_dir().join(format!("marineblue-it-{}-blind", std::process::id())),
        )
    };
    let mut game = marineblue::game::Game::new(cfg, Box::new(table), vision, robot, 0.0).unwrap();
    while let Ok(Some(_)) = game.step() {}
    let faults = game.faults().to_vec();
    let f = faults
        .iter()
        .find(|f| !f.recovered)
        .expect("an unrecovered fault");
    assert!(
        f.message.contains("no frame") && f.message.contains("the arm stops"),
        "{f:?}"
    );
    assert_eq!(
        sent_blind.get(),
        0,
        "no command reached the arm once the camera failed"
    );
}

#[test]
fn a_pgn_human_plays_its_moves_while_they_fit() {
    let out = std::env::temp_dir().join(format!("marineblue-it-{}-pgnhuman", std::process::id()));
    let spec = format!("pgn:{}#3", repo_path("tests/data/regression.pgn").display());
    let Some(r) = play_json(&[
        "play",
        "--max-plies",
        "6",
        "--human",
        &spec,
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]) else {
        return;
    };
    let games = marineblue::pgn::parse(
        &std::fs::read_to_string(repo_path("tests/data/regression.pgn")).unwrap(),
    )
    .unwrap();
    let first =
        shakmaty::san::San::from_move(&shakmaty::Chess::default(), games[2].moves[0]).to_string();
    assert_eq!(
        r["moves"][0]["san"],
        first.as_str(),
        "the human opened as in the PGN"
    );
    assert_eq!(r["unrecovered_faults"], 0);
}

/// Same scene and seed twice: the same game.pgn byte for byte, and the
/// same report.json apart from wall-clock figures.
#[test]
fn the_same_seed_plays_the_same_game_twice() {
    if !graphics_adapter() {
        return;
    }
    let base =
        std::env::temp_dir().join(format!("marineblue-it-{}-determinism", std::process::id()));
    let run = |dir: &std::path::Path| {
        let out = Command::new(env!("CARGO_BIN_EXE_marineblue"))
            .args(["play", "--max-plies", "12", "--seed", "7", "--out"])
            .arg(dir)
            .current_dir(repo_path(""))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let pgn = std::fs::read_to_string(dir.join("game.pgn")).unwrap();
        let mut report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("report.json")).unwrap()).unwrap();
        strip_wall_times(&mut report);
        (pgn, report)
    };
    let (a, b) = (run(&base.join("a")), run(&base.join("b")));
    assert_eq!(a.0, b.0, "game.pgn");
    assert_eq!(a.1, b.1, "report.json apart from wall times");
    let _ = std::fs::remove_dir_all(&base);
}

/// Removes every figure of wall-clock time (they differ run to run).
fn strip_wall_times(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.retain(|k, _| !k.starts_with("wall") && k != "sim_to_wall");
            m.values_mut().for_each(strip_wall_times);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip_wall_times),
        _ => {}
    }
}

/// A game from a FEN keeps its start in game.pgn (SetUp/FEN) and resumes
/// from it; a finished game is not resumed; flags that contradict the
/// record's tags are refused.
#[test]
fn records_keep_their_start_and_resume_honours_their_tags() {
    if !graphics_adapter() {
        return;
    }
    let base = std::env::temp_dir().join(format!("marineblue-it-{}-records", std::process::id()));
    std::fs::create_dir_all(&base).unwrap();
    let mb = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_marineblue"))
            .args(args)
            .current_dir(repo_path(""))
            .output()
            .unwrap()
    };
    let fen = "r1bqkbnr/pppp1ppp/2n5/4p3/4P3/5N2/PPPP1PPP/RNBQKB1R w KQkq - 2 3";
    let src = base.join("from-fen.pgn");
    std::fs::write(
        &src,
        format!("[Event \"f\"]\n[SetUp \"1\"]\n[FEN \"{fen}\"]\n\n3. Bc4 Bc5 *\n"),
    )
    .unwrap();
    let out = base.join("replayed");
    let r = mb(&[
        "replay",
        src.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let pgn = std::fs::read_to_string(out.join("game.pgn")).unwrap();
    assert!(
        pgn.contains(&format!("[FEN \"{fen}\"]")) && pgn.contains("[SetUp \"1\"]"),
        "{pgn}"
    );
    let g = &marineblue::pgn::parse(&pgn).unwrap()[0];
    assert_eq!(
        shakmaty::fen::Fen::from_position(&g.start, shakmaty::EnPassantMode::Legal).to_string(),
        fen
    );
    // The replay ended at the end of its PGN ("*"): it can be continued.
    let r = mb(&[
        "play",
        "--max-plies",
        "4",
        "--resume",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let report: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(report["plies"], 4);
    let g = &marineblue::pgn::parse(&std::fs::read_to_string(out.join("game.pgn")).unwrap())
        .unwrap()[0];
    assert_eq!(g.moves.len(), 4, "the two replayed plies and two more");
    assert_ne!(g.start, shakmaty::Chess::default(), "still from the FEN");

    let r = mb(&["play", "--resume", out.to_str().unwrap(), "--seed", "99"]);
    assert!(!r.status.success());
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("--seed"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );

    let over = base.join("over");
    std::fs::create_dir_all(&over).unwrap();
    std::fs::write(
        over.join("game.pgn"),
        "[Event \"x\"]\n[Result \"1-0\"]\n\n1. f3 e5 2. g4 Qh4# 1-0\n",
    )
    .unwrap();
    let r = mb(&["play", "--resume", over.to_str().unwrap()]);
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("the game is over (1-0)"), "{err}");
    let _ = std::fs::remove_dir_all(&base);
}

/// Plays `plies` of a game in the twin whose person plays `human` and
/// behaves as `adjust` says; returns the report.
fn play_with_person(
    name: &str,
    human: &str,
    plies: usize,
    adjust: impl FnOnce(&mut marineblue::sim::person::PersonPlan),
) -> marineblue::game::Report {
    play_with_person_and(name, human, plies, adjust, |_| {})
}

/// As [`play_with_person`], with the game's settings adjusted too.
fn play_with_person_and(
    name: &str,
    human: &str,
    plies: usize,
    adjust: impl FnOnce(&mut marineblue::sim::person::PersonPlan),
    settings: impl FnOnce(&mut marineblue::game::GameConfig),
) -> marineblue::game::Report {
    let scene = default_scene();
    let mut cfg = marineblue::game::GameConfig::new(
        scene.clone(),
        std::env::temp_dir().join(format!("marineblue-it-{}-{name}", std::process::id())),
    );
    cfg.human = human.parse().unwrap();
    cfg.max_plies = plies;
    settings(&mut cfg);
    let mut table = marineblue::rig::twin_table(&cfg).unwrap();
    let person = table.person.as_mut().expect("a person");
    adjust(&mut person.plan);
    let vision = marineblue::rig::calibrate_vision(&scene, 1).unwrap();
    let robot = marineblue::rig::calibrate_robot(&scene, 1).unwrap();
    let mut game = marineblue::game::Game::new(cfg, Box::new(table), vision, robot, 0.0).unwrap();
    while let Ok(Some(_)) = game.step() {}
    game.finish().unwrap()
}

/// A person who thinks 20 s, and one who thinks 70 s (past the loop's
/// patience: reminded), are waited for; nothing is misread meanwhile.
#[test]
fn a_long_think_is_waited_for() {
    if !graphics_adapter() {
        return;
    }
    for think in [20.0, 70.0] {
        let r = play_with_person("think", "engine:builtin:depth=2", 4, |p| {
            p.long_think = Some((3, think))
        });
        assert_eq!(r.plies, 4, "think {think}: {:?}", r.faults);
        assert_eq!(r.unrecovered_faults, 0, "{:?}", r.faults);
        assert_eq!(r.vision_mismatches, 0);
        assert!(
            r.moves[2].sim_seconds >= think,
            "ply 3 took {} s",
            r.moves[2].sim_seconds
        );
    }
}

/// Castling in two touches: the king, a pause, the rook. A short pause is
/// waited out silently; one longer than the loop's patience for an illegal
/// board gets "redo your move" — and the person finishing the castling is
/// then accepted as the move (a legal successor).
#[test]
fn castling_in_two_touches_is_read_as_castling() {
    if !graphics_adapter() {
        return;
    }
    let pgn = std::env::temp_dir().join(format!("marineblue-it-{}-castle.pgn", std::process::id()));
    std::fs::write(&pgn, "1. e4 e5 2. Nf3 Nc6 3. Bc4 Bc5 4. O-O *\n").unwrap();
    let spec = format!("pgn:{}", pgn.display());
    for (pause, redo) in [(1.5, false), (6.0, true)] {
        let r = play_with_person("castle", &spec, 7, |p| p.castling_pause_s = pause);
        assert_eq!(r.plies, 7, "pause {pause}: {:?}", r.faults);
        assert_eq!(
            r.moves[6].detected_uci.as_deref(),
            Some("e1g1"),
            "pause {pause}"
        );
        assert_eq!(r.unrecovered_faults, 0, "{:?}", r.faults);
        let redone = r
            .faults
            .iter()
            .any(|f| f.kind == "redo-your-move" && f.recovered);
        assert_eq!(redone, redo, "pause {pause}: {:?}", r.faults);
    }
}

/// A piece picked up and put back before the real move is waited out, not
/// misread as a move.
#[test]
fn a_piece_picked_up_and_put_back_is_not_a_move() {
    if !graphics_adapter() {
        return;
    }
    let r = play_with_person("touch", "engine:builtin:depth=2", 4, |p| {
        p.touch_first = Some(3)
    });
    assert_eq!(r.plies, 4, "{:?}", r.faults);
    assert_eq!(r.unrecovered_faults, 0, "{:?}", r.faults);
    assert_eq!(r.vision_mismatches, 0);
    assert_eq!(r.moves[2].uci, r.moves[2].detected_uci.clone().unwrap());
}

/// An opponent who does not move within the opponent timeout: the game is
/// adjourned (`*`, a fault naming the wait), not lost.
#[test]
fn an_absent_opponent_adjourns_the_game() {
    if !graphics_adapter() {
        return;
    }
    let r = play_with_person_and(
        "absent",
        "engine:builtin:depth=2",
        4,
        |p| p.long_think = Some((3, 40.0)),
        |c| {
            c.opponent_timeout_s = 15.0;
            c.patience_s = 5.0;
        },
    );
    assert_eq!(r.plies, 2, "{:?}", r.faults);
    assert_eq!(r.result, "*");
    let f = r.faults.last().expect("a fault");
    assert_eq!(f.kind, "opponent");
    assert!(
        f.message.contains("no move seen in 15 s") && f.message.contains("adjourned"),
        "{f:?}"
    );
}
