//! The binary's contract for scene files: exit codes and messages.

use std::process::Command;

use crate::support::*;

fn marineblue(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_marineblue"))
        .args(args)
        .current_dir(repo_path(""))
        .output()
        .expect("binary runs")
}

fn temp_scene(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("marineblue-it-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn scene_check_json_is_ok_for_the_default() {
    let out = marineblue(&["scene", "check", "scenes/marineblue.toml", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["ok"], true);
    assert_eq!(v["reachable_squares"], 64);
    assert!(v["errors"].as_array().unwrap().is_empty());
}

#[test]
fn unknown_field_fails_naming_file_and_field() {
    let text = std::fs::read_to_string(repo_path("scenes/marineblue.toml"))
        .unwrap()
        .replace(
            "frame_width_mm = 15.0",
            "frame_width_mm = 15.0\nframe_colour = 3",
        );
    let p = temp_scene("unknown.toml", &text);
    let out = marineblue(&["scene", "check", p.to_str().unwrap(), "--json"]);
    assert!(!out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["ok"], false);
    let msg = v["errors"][0].as_str().unwrap();
    assert!(
        msg.contains("unknown.toml") && msg.contains("frame_colour") && msg.contains("board"),
        "{msg}"
    );
}

#[test]
fn negative_square_fails_naming_the_field() {
    let text = std::fs::read_to_string(repo_path("scenes/marineblue.toml"))
        .unwrap()
        .replace("square_mm = 30.0", "square_mm = -30.0");
    let p = temp_scene("negative.toml", &text);
    let out = marineblue(&["scene", "check", p.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("negative.toml") && err.contains("board.square_mm"),
        "{err}"
    );
}

#[test]
fn variant_errors_name_the_variant_file() {
    let base = repo_path("scenes/marineblue.toml");
    let text = format!(
        "base = {:?}\n[arm]\nl2_mm = -5.0\n[[arm.servos]]\nbacklash_deg = 0.7\nwobble = 1\n",
        base.to_str().unwrap()
    );
    let p = temp_scene("variant.toml", &text);
    let out = marineblue(&["scene", "check", p.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("variant.toml") && err.contains("arm.servos[0]") && err.contains("wobble"),
        "{err}"
    );
}

#[test]
fn missing_scene_file_is_an_error_not_a_panic() {
    let out = marineblue(&["scene", "check", "scenes/nope.toml"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("nope.toml") && !err.contains("panicked"),
        "{err}"
    );
}
