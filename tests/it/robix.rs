//! The Robix interpreter: errors with code, line and column; macros; golden
//! native-command traces; the twin's driver; never a panic.

use marineblue::robot::driver::RecordingDriver;
use marineblue::robot::robix::{lexer, parser, Dialect, Interpreter};
use marineblue::sim::driver::SimDriver;
use marineblue::sim::World;
use rand::{Rng, SeedableRng};

use crate::support::*;

fn err(script: &str, dialect: Dialect) -> (u16, usize, usize, String) {
    let e = Interpreter::new(dialect)
        .run(script, &mut RecordingDriver::default())
        .unwrap_err();
    (e.code, e.line, e.column, e.token)
}

#[test]
fn broken_scripts_give_code_line_and_column() {
    assert_eq!(err("move 1,1 to 5", Dialect::Lpt), (106, 1, 8, "1".into()));
    assert_eq!(
        err("macro a\n  a\nend\na", Dialect::Lpt),
        (504, 2, 3, "a".into())
    );
    assert_eq!(
        err("maxspd all 10\nmove 2 by", Dialect::Lpt),
        (101, 2, 10, "".into())
    );
    assert_eq!(err("move 1 300", Dialect::Lpt).0, 107);
    assert_eq!(err("move 1 by maxpos", Dialect::Lpt).0, 108);
    assert_eq!(err("fly 1 to 3", Dialect::Lpt).0, 104);
    assert_eq!(err("move 1 to 5 6", Dialect::Lpt).0, 103);
    assert_eq!(err("maxspd 1 0", Dialect::Lpt).0, 102);
    assert_eq!(err("invert 1 maybe", Dialect::Lpt).0, 110);
    assert_eq!(err("aux 1,1 on", Dialect::Lpt).0, 105);
    assert_eq!(err("move 7 to 0", Dialect::Lpt).0, 501);
    assert_eq!(err("end", Dialect::Lpt).0, 502);
    assert_eq!(err("macro a\nmacro b\nend\nend", Dialect::Lpt).0, 503);
    assert_eq!(err("pause 3", Dialect::Usb).0, 505);
    assert_eq!(err("wait 3", Dialect::Lpt).0, 104);
    assert_eq!(err("digout 1 on", Dialect::Lpt).0, 104);
    assert_eq!(
        err(&format!("move 1 to {}", "9".repeat(40)), Dialect::Lpt).0,
        100
    );
    assert_eq!(
        err("macro a\nb\nend\nmacro b\na\nend\na", Dialect::Lpt).0,
        504
    );
}

#[test]
fn macros_defined_anywhere_first_wins_with_repeats() {
    let mut d = RecordingDriver::default();
    let script = "grip 2 # before its definition\nmacro GRIP\n move 5 to 900\n move 5 to -900\nend\nmacro grip\n move 1 to 1\nend\nMove 1 TO 100; jump 2 to initpos: maxpos 3 default\n";
    Interpreter::new(Dialect::Lpt).run(script, &mut d).unwrap();
    assert_eq!(
        d.commands,
        [
            "move 5 to 900",
            "move 5 to -900",
            "move 5 to 900",
            "move 5 to -900",
            "move 1 to 100",
            "jump 2 to initpos",
            "maxpos 3 default"
        ]
    );
}

#[test]
fn golden_trace_of_a_capture_script() {
    let script = std::fs::read_to_string(repo_path("tests/data/robix/capture.rbx")).unwrap();
    let mut d = RecordingDriver::default();
    Interpreter::new(Dialect::Lpt).run(&script, &mut d).unwrap();
    let golden = repo_path("tests/data/robix/capture.trace");
    if std::env::var_os("MARINEBLUE_BLESS").is_some() {
        std::fs::write(&golden, d.trace.join("\n") + "\n").unwrap();
    }
    let want = std::fs::read_to_string(&golden).unwrap();
    assert_eq!(d.trace.join("\n").trim(), want.trim());
}

#[test]
fn canonical_text_round_trips() {
    for text in [
        "move 3,4 to -300, 1 to maxpos, 5 by -250",
        "accdec all 20",
        "minpos 5 -800",
        "power 2 55",
        "invert 1,2 on",
        "aux 1,2 off",
        "restart",
        "jump 1 to initpos",
    ] {
        let c = parser::parse_native(text, Dialect::Lpt).unwrap();
        assert_eq!(c.to_string(), text);
    }
}

#[test]
fn the_interpreter_never_panics_on_any_input() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let alphabet: Vec<char> = "move jump to by all maxpos minpos initpos macro end wait pause aux digout on off 0123456789-+,;:#\n \t abcxyz".chars().collect();
    let words = [
        "move",
        "jump",
        "to",
        "by",
        "all",
        "macro",
        "end",
        "1",
        ",",
        ";",
        "\n",
        "-5",
        "maxspd",
        "a",
        "99999999999999999999",
    ];
    for i in 0..20_000 {
        let mut s = String::new();
        let n = rng.random_range(0..40);
        for _ in 0..n {
            if i % 2 == 0 {
                s.push(alphabet[rng.random_range(0..alphabet.len())]);
            } else {
                s.push_str(words[rng.random_range(0..words.len())]);
                s.push(' ');
            }
        }
        for dialect in [Dialect::Lpt, Dialect::Usb] {
            let mut interp = Interpreter::new(dialect);
            interp.command_budget = 10_000;
            let _ = interp.run(&s, &mut RecordingDriver::default());
            if let Ok(t) = lexer::tokenize(&s) {
                let _ = parser::parse(&t, dialect);
            }
        }
    }
}

#[test]
fn the_twin_driver_moves_the_servos_and_honours_wait() {
    let scene = default_scene();
    let mut world = World::new(&scene, &shakmaty::Board::default(), 1);
    let t0 = world.clock.now_s();
    {
        let mut d = SimDriver::new(&mut world);
        Interpreter::new(Dialect::Lpt)
            .run(
                "maxspd all 50\nmove 1,2 to 200, 5 to 300\npause 5\n",
                &mut d,
            )
            .unwrap();
    }
    assert!(
        world.clock.now_s() - t0 >= 0.5,
        "pause 5 waited for motion and 0.5 s"
    );
    assert_eq!(world.arm.commanded_units(0), 200.0);
    assert_eq!(world.arm.commanded_units(4), 300.0);
    assert!(!world.arm.is_moving());
}

/// Runaway scripts end with a clear error in well under a second: an empty
/// or wait-only macro repeated forever, thousands of chained macros, a
/// chain deeper than the controller allows.
#[test]
fn runaway_scripts_end_with_a_budget_error() {
    let t0 = std::time::Instant::now();
    let run = |script: &str| {
        let mut interp = Interpreter::new(Dialect::Lpt);
        interp.command_budget = 100_000;
        interp
            .run(script, &mut RecordingDriver::default())
            .expect_err("refused")
            .code
    };
    assert_eq!(run("macro m\nend\nm 0\n"), 511, "an empty body forever");
    assert_eq!(run("macro m\n pause 0\nend\nm 0\n"), 511, "pause 0 forever");
    let mut interp = Interpreter::new(Dialect::Lpt);
    assert_eq!(
        interp
            .run(
                "macro m\n pause 10\nend\nm 0\n",
                &mut RecordingDriver::default()
            )
            .expect_err("refused")
            .code,
        512,
        "pauses beyond the wait budget"
    );
    // 4,000 chained macros, each calling the next twice: linear to check,
    // too deep to run.
    let mut chain = String::new();
    for i in 0..4000 {
        chain.push_str(&format!("macro m{i}\n m{} 2\nend\n", i + 1));
    }
    chain.push_str("macro m4000\n move 1 by 1\nend\nm0 1\n");
    assert_eq!(run(&chain), 513, "nested too deeply");
    // 100,000 macros in a chain: no stack overflow.
    let mut long = String::new();
    for i in 0..100_000 {
        long.push_str(&format!("macro n{i}\n n{}\nend\n", i + 1));
    }
    long.push_str("macro n100000\n move 1 by 1\nend\nn0\n");
    assert_eq!(run(&long), 513);
    // A legal chain 64 deep runs.
    let mut ok = String::new();
    for i in 0..63 {
        ok.push_str(&format!("macro k{i}\n k{}\nend\n", i + 1));
    }
    ok.push_str("macro k63\n move 1 by 1\nend\nk0\n");
    let mut d = RecordingDriver::default();
    Interpreter::new(Dialect::Lpt)
        .run(&ok, &mut d)
        .expect("64 deep runs");
    assert_eq!(d.commands, ["move 1 by 1"]);
    assert_eq!(run("macro a\n b\nend\nmacro b\n a\nend\na\n"), 504);
    assert!(
        t0.elapsed() < std::time::Duration::from_secs(10),
        "{:?}",
        t0.elapsed()
    );
}

/// `pause 0` after a `jump` or a `restart` waits for the servos to get there.
#[test]
fn wait_after_a_jump_waits_for_the_servos() {
    let scene = default_scene();
    for script in [
        "jump 1 to 600\npause 0\n",
        "move 1 to 600\npause 0\nrestart\npause 0\n",
    ] {
        let mut world = World::new(&scene, &shakmaty::Board::default(), 1);
        let t0 = world.clock.now_s();
        {
            let mut d = SimDriver::new(&mut world);
            Interpreter::new(Dialect::Lpt).run(script, &mut d).unwrap();
        }
        assert!(world.clock.now_s() - t0 > 0.1, "{script:?}: time passed");
        assert!(!world.arm.is_moving(), "{script:?}: the servos arrived");
    }
}
