//! Every shipped scene loads, validates and is fully reachable.

use marineblue::scene::{self, Scene};

use crate::support::*;

#[test]
fn every_shipped_scene_loads_and_checks_ok() {
    let scenes = shipped_scenes();
    assert!(
        scenes.len() >= 3,
        "default plus at least two variants: {scenes:?}"
    );
    for path in scenes {
        let s = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(!s.name.is_empty(), "{}: has a name", path.display());
        let report = scene::check(&path);
        assert!(report.ok, "{}: {:?}", path.display(), report.errors);
        assert_eq!(report.reachable_squares, 64, "{}", path.display());
        assert_eq!(
            report.reachable_off_board,
            report.off_board_places,
            "{}",
            path.display()
        );
    }
}

#[test]
fn compiled_in_default_equals_the_file() {
    assert_eq!(Scene::default_scene(), default_scene());
}

#[test]
fn variants_differ_from_the_default_where_they_say() {
    let base = default_scene();
    let worn = Scene::load(&repo_path("scenes/worn-servos.toml")).unwrap();
    assert!(worn.arm.servos[0].backlash_deg > base.arm.servos[0].backlash_deg);
    assert_eq!(worn.board, base.board);
    let dim = Scene::load(&repo_path("scenes/dim.toml")).unwrap();
    assert!(dim.lights.intensity < base.lights.intensity);
    assert_eq!(dim.arm, base.arm);
    let high = Scene::load(&repo_path("scenes/high-camera.toml")).unwrap();
    assert!(high.camera.position_mm[2] > base.camera.position_mm[2]);
    assert!(high.board.floor_rgb.is_some() && !high.objects.is_empty());
    assert!(base.board.floor_rgb.is_none() && base.objects.is_empty());
    let wooden = Scene::load(&repo_path("scenes/wooden-set.toml")).unwrap();
    assert_ne!(wooden.board.light_square_rgb, base.board.light_square_rgb);
    assert_ne!(wooden.pieces.dark_rgb, base.pieces.dark_rgb);
    let side = Scene::load(&repo_path("scenes/side-light.toml")).unwrap();
    assert!(side.lights.direction[2].abs() < side.lights.direction[0].abs());
}

/// The robustness matrix: every shipped scene, seeds 1 and 2, one full game
/// each (two games at a time, each its own `play` process).
#[test]
fn every_shipped_scene_plays_full_games_cleanly() {
    if !graphics_adapter() {
        return;
    }
    let out = std::env::temp_dir().join(format!("marineblue-it-{}-matrix", std::process::id()));
    let runs: Vec<(std::path::PathBuf, u64)> = shipped_scenes()
        .into_iter()
        .flat_map(|s| [(s.clone(), 1), (s, 2)])
        .collect();
    let mut table = Vec::new();
    for pair in runs.chunks(2) {
        let children: Vec<_> = pair
            .iter()
            .map(|(scene, seed)| {
                let name = scene.file_stem().unwrap().to_string_lossy().to_string();
                let dir = out.join(format!("{name}-{seed}"));
                let child = std::process::Command::new(env!("CARGO_BIN_EXE_marineblue"))
                    .args(["play", "--scene"])
                    .arg(scene)
                    .args(["--seed", &seed.to_string(), "--json", "--out"])
                    .arg(&dir)
                    .current_dir(repo_path(""))
                    .stdin(std::process::Stdio::null())
                    .stdout(std::process::Stdio::piped())
                    .stderr(std::process::Stdio::piped())
                    .spawn()
                    .expect("play starts");
                (name, *seed, child)
            })
            .collect();
        for (name, seed, child) in children {
            let run = child.wait_with_output().expect("play runs");
            assert!(
                run.status.success(),
                "{name} seed {seed}: {}",
                String::from_utf8_lossy(&run.stderr)
            );
            let r: serde_json::Value = serde_json::from_slice(&run.stdout).expect("report");
            let max = r["max_placement_error_mm"].as_f64().unwrap();
            let mean = r["mean_placement_error_mm"].as_f64().unwrap();
            table.push(format!(
                "{name} {seed}: {} after {} plies, placement max {max:.2} mean {mean:.2} mm, \
                 {} safety pauses ({} false)",
                r["termination"], r["plies"], r["safety_pauses"], r["false_safety_pauses"]
            ));
            assert_ne!(
                r["termination"], "fault",
                "{name} seed {seed}: {}",
                r["faults"]
            );
            assert_eq!(
                r["unrecovered_faults"], 0,
                "{name} seed {seed}: {}",
                r["faults"]
            );
            assert_eq!(
                r["pieces_knocked_over"], 0,
                "{name} seed {seed}: {}",
                r["knocked_over"]
            );
            assert_eq!(
                r["false_safety_pauses"], 0,
                "{name} seed {seed}: {}",
                r["faults"]
            );
            assert_eq!(r["vision_mismatches"], 0, "{name} seed {seed}");
            assert_eq!(
                r["true_final_board"].as_str().unwrap(),
                r["final_fen"].as_str().unwrap().split(' ').next().unwrap(),
                "{name} seed {seed}"
            );
            // 3 mm everywhere, worn servos too (the grasps aim where the
            // camera sees each piece).
            assert!(max <= 3.0, "{name} seed {seed}: placement max {max:.2} mm");
            assert!(
                mean <= 1.5,
                "{name} seed {seed}: placement mean {mean:.2} mm"
            );
        }
    }
    eprintln!("{}", table.join("\n"));
    let _ = std::fs::remove_dir_all(out);
}
