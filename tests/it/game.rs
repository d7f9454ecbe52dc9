//! The game loop: a short headless game in the twin, through the CLI.

use std::process::Command;

use crate::support::*;

#[test]
fn a_short_game_plays_with_camera_feedback_and_writes_its_records() {
    let out = std::env::temp_dir().join(format!("marineblue-it-{}-game", std::process::id()));
    let run = Command::new(env!("CARGO_BIN_EXE_marineblue"))
        .args([
            "play",
            "--max-plies",
            "24",
            "--seed",
            "3",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ])
        .current_dir(repo_path(""))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    if !run.status.success()
        && stderr.contains("no graphics adapter")
        && std::env::var("CI").as_deref() != Ok("true")
    {
        eprintln!("\n*** SKIPPING game test: {stderr} ***\n");
        return;
    }
    assert!(
        run.status.success(),
        "{stderr}\n{}",
        String::from_utf8_lossy(&run.stdout)
    );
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
