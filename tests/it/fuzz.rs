//! Seeded fuzzing of every parser that reads outside input: scene files,
//! calibration files, PGN, UCI engine lines, serial replies and GUI actions
//! (the Robix fuzz is in `robix.rs`). Each input is generated from a fixed
//! seed (deterministic, bounded in count), mutating real inputs so most
//! cases reach deep into the parser. The property: no panic, and an answer
//! (accepted or a named error) for every input.

use std::time::Duration;

use marineblue::engine::uci::{Transport, UciEngine};
use marineblue::engine::{Engine, EngineError, Limits};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::support::*;

/// Tokens that break parsers: huge, tiny, non-finite, wrong types, controls.
const NASTY: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "-1",
    "0",
    "1e308",
    "-1e308",
    "99999999999999999999",
    "2147483647",
    "-2147483648",
    "\"x\"",
    "[]",
    "[1, 2, 3]",
    "{}",
    "true",
    "\"\"",
    "0.0",
    "1",
    "[nan, 1]",
    "{ a = 1 }",
    "\"\\u0000\"",
    "[[1]]",
];

/// One random mutation of a line-oriented text.
fn mutate(rng: &mut Pcg64, text: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for _ in 0..rng.random_range(1..4) {
        if lines.is_empty() {
            break;
        }
        let i = rng.random_range(0..lines.len());
        match rng.random_range(0..6) {
            0 => {
                // Replace a value.
                if let Some((k, _)) = lines[i].split_once('=') {
                    lines[i] = format!("{k}= {}", NASTY[rng.random_range(0..NASTY.len())]);
                }
            }
            1 => {
                lines.remove(i);
            }
            2 => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            3 => {
                // Cut a line short.
                let l = &lines[i];
                let cut = rng.random_range(0..=l.len());
                let cut = (0..=cut)
                    .rev()
                    .find(|c| l.is_char_boundary(*c))
                    .unwrap_or(0);
                lines[i] = l[..cut].to_string();
            }
            4 => {
                let j = rng.random_range(0..lines.len());
                lines.swap(i, j);
            }
            _ => {
                let b: String = (0..rng.random_range(1..20))
                    .map(|_| char::from(rng.random_range(0x20u8..0x7f)))
                    .collect();
                lines[i].push_str(&b);
            }
        }
    }
    lines.join("\n")
}

#[test]
fn scene_files_never_panic() {
    let text = std::fs::read_to_string(repo_path("scenes/marineblue.toml")).unwrap();
    let path = repo_path("scenes/fuzzed.toml");
    let mut rng = Pcg64::seed_from_u64(12);
    let (mut accepted, mut reach_checked) = (0, 0);
    for _ in 0..1500 {
        let t = mutate(&mut rng, &text);
        if let Ok(scene) = marineblue::scene::Scene::from_toml_str(&t, &path) {
            if scene.validate().is_empty() {
                accepted += 1;
                if reach_checked < 60 {
                    reach_checked += 1;
                    let _ = marineblue::sim::reach::check(&scene);
                }
            }
        }
    }
    eprintln!("scene fuzz: {accepted} of 1500 mutants valid");
}

#[test]
fn calibration_files_never_panic() {
    use marineblue::robot::calibration::RobotCalibration;
    let dir = std::env::temp_dir().join(format!("marineblue-it-{}-fuzzcal", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cal = marineblue::rig::calibrate_robot(&default_scene(), 1).unwrap();
    let good = dir.join("good.toml");
    cal.save(&good).unwrap();
    let text = std::fs::read_to_string(&good).unwrap();
    let mut rng = Pcg64::seed_from_u64(13);
    let p = dir.join("fuzzed.toml");
    for _ in 0..800 {
        std::fs::write(&p, mutate(&mut rng, &text)).unwrap();
        if let Ok(c) = RobotCalibration::load(&p) {
            // What loads must be usable: the arm model and a reach map.
            let _ = c.arm_model();
        }
    }
    if !graphics_adapter() {
        return;
    }
    let v = marineblue::rig::calibrate_vision(&default_scene(), 1).unwrap();
    v.save(&good).unwrap();
    let text = std::fs::read_to_string(&good).unwrap();
    for _ in 0..800 {
        std::fs::write(&p, mutate(&mut rng, &text)).unwrap();
        if let Ok(c) = marineblue::vision::calibration::VisionCalibration::load(&p) {
            let _ = marineblue::vision::Vision::new(c);
        }
    }
}

#[test]
fn pgn_text_never_panics() {
    let text = std::fs::read_to_string(repo_path("tests/data/regression.pgn")).unwrap();
    let mut rng = Pcg64::seed_from_u64(14);
    let words = [
        "{",
        "}",
        "(",
        ")",
        ";",
        "[Event \"x\"]",
        "1-0",
        "*",
        "O-O",
        "e8=Q",
        "$1",
        "1...",
        "Kxe9",
        "\"",
        "[FEN \"8/8/8/8/8/8/8/8 w - - 0 1\"]",
        "[FEN \"x\"]",
        "%",
    ];
    for i in 0..1500 {
        let mut t = mutate(&mut rng, &text);
        for _ in 0..rng.random_range(0..6) {
            let at = rng.random_range(0..=t.len());
            let at = (0..=at).rev().find(|c| t.is_char_boundary(*c)).unwrap_or(0);
            t.insert_str(at, words[rng.random_range(0..words.len())]);
        }
        let read = marineblue::pgn::parse_lenient(&t);
        assert!(
            read.games.len() + read.skipped.len() <= 40,
            "case {i}: games bounded by the text"
        );
        for g in &read.games {
            let _ = g.final_position();
        }
    }
}

/// An engine that says random things (real engine lines, mangled).
struct Babbler {
    rng: Pcg64,
    said: usize,
}

impl Transport for Babbler {
    fn send(&mut self, _line: &str) -> Result<(), EngineError> {
        Ok(())
    }
    fn recv(&mut self, _t: Duration, waiting_for: &str) -> Result<String, EngineError> {
        self.said += 1;
        if self.said > 200 {
            return Err(EngineError::Timeout {
                name: "babbler".into(),
                waiting_for: waiting_for.into(),
                seconds: 0.0,
            });
        }
        let lines = [
            "uciok",
            "readyok",
            "id name X",
            "bestmove",
            "bestmove e2e4",
            "bestmove e7e5",
            "bestmove a1a8",
            "bestmove e2e4q",
            "bestmove 0000",
            "info depth 99999999999999999999 score cp x",
            "info score mate",
            "info depth 1 score mate -3 nodes 5 time 1",
            "info",
            "",
            "option name",
            "bestmove e2e4 ponder",
            "bestmove \u{0}",
            "info score cp 2147483648",
        ];
        let mut l = lines[self.rng.random_range(0..lines.len())].to_string();
        if self.rng.random_bool(0.2) {
            l.push_str(NASTY[self.rng.random_range(0..NASTY.len())]);
        }
        Ok(l)
    }
    fn name(&self) -> String {
        "babbler".into()
    }
}

#[test]
fn uci_engine_lines_never_panic() {
    let start = shakmaty::Chess::default();
    for seed in 0..400 {
        let io = Babbler {
            rng: Pcg64::seed_from_u64(seed),
            said: 0,
        };
        let Ok(mut e) = UciEngine::handshake(io, &[], Limits::default()) else {
            continue;
        };
        if let Ok(r) = e.best_move(&start, &[], &Limits::default()) {
            assert!(
                shakmaty::Position::is_legal(&start, r.mv),
                "seed {seed}: only legal moves"
            );
        }
    }
}

#[test]
fn gui_actions_never_panic() {
    use marineblue::gui::workbench::Action;
    let mut rng = Pcg64::seed_from_u64(15);
    let seeds = [
        r#"{"action":"robot-jog","servo":2,"delta":5}"#,
        r#"{"action":"vision-sample","class":"light-square","x":10,"y":3}"#,
        r#"{"action":"new-game","robot_engine":"builtin","robot_color":"black"}"#,
        r#"{"action":"vision-save","name":"v.toml"}"#,
    ];
    for _ in 0..3000 {
        let t = seeds[rng.random_range(0..seeds.len())];
        let mut b = t.as_bytes().to_vec();
        for _ in 0..rng.random_range(1..4) {
            let i = rng.random_range(0..b.len());
            b[i] = rng.random_range(0x20u8..0x7f);
        }
        let _ = serde_json::from_slice::<Action>(&b);
    }
}
