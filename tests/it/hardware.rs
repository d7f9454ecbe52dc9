//! The hardware path: a game on a table assembled from a `dir:` camera of
//! recorded frames, a `record:` port and the person at the terminal (no
//! terminal: a scripted, silent one), in a `marineblue play` process that
//! builds no twin at all; and the CLI's errors for real ports.

use std::process::{Command, Stdio};

use marineblue::engine::{builtin::Builtin, Engine, Limits};
use shakmaty::{uci::UciMove, CastlingMode, Chess, Position};

use crate::support::*;

#[test]
fn a_game_on_recorded_frames_and_a_recording_port_with_no_twin() {
    if !graphics_adapter() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("marineblue-it-{}-hw", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // The game: the person plays e4 and then a quiet developing move; the
    // robot's replies are what the default robot engine answers.
    let mut pos = Chess::default();
    let mut moves = Vec::new();
    let mut robot = Builtin::new(Limits::default());
    let mut positions = Vec::new();
    for human in [["e2e4"].as_slice(), ["d2d4", "g1f3", "b1c3"].as_slice()] {
        let m = human
            .iter()
            .filter_map(|u| UciMove::from_ascii(u.as_bytes()).ok()?.to_move(&pos).ok())
            .next()
            .expect("a legal human move");
        pos.play_unchecked(m);
        moves.push(m);
        positions.push(pos.clone());
        let r = robot
            .best_move(&Chess::default(), &moves, &Limits::default())
            .unwrap()
            .mv;
        pos.play_unchecked(r);
        moves.push(r);
        positions.push(pos.clone());
    }
    // The frames the loop will take, in order: the person's move (twice, a
    // stable reading), the safety look before the arm moves, the robot's
    // move (the verification's two readings, and spares the next turn
    // reads as "no change yet").
    let frames = recorded_frames(
        &dir,
        &positions,
        &[0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 3, 3, 3, 3],
    );
    // Calibrations as a user makes them: vision from a frame of the start
    // position through the camera source, the robot's by its procedure.
    let start = dir.join("start.png");
    let r = marineblue(&["render", "--out", start.to_str().unwrap()]);
    assert!(r.status.success());
    let (vision, robot_cal) = (dir.join("vision.toml"), dir.join("robot.toml"));
    let r = marineblue(&[
        "calibrate",
        "vision",
        "--camera",
        &format!("file:{}", start.display()),
        "--out",
        vision.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let r = marineblue(&["calibrate", "robot", "--out", robot_cal.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));

    let record = dir.join("commands.txt");
    let out = dir.join("out");
    let r = marineblue(&[
        "play",
        "--camera",
        &format!("dir:{}", frames.display()),
        "--port",
        &format!("record:{}", record.display()),
        "--opponent",
        "person",
        "--vision",
        vision.to_str().unwrap(),
        "--robot",
        robot_cal.to_str().unwrap(),
        "--max-plies",
        "4",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    let report: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let played: Vec<String> = moves
        .iter()
        .map(|m| m.to_uci(CastlingMode::Standard).to_string())
        .collect();
    let seen: Vec<String> = report["moves"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            m["detected_uci"]
                .as_str()
                .unwrap_or(m["uci"].as_str().unwrap())
                .to_string()
        })
        .collect();
    assert_eq!(seen, played, "{report}");
    assert_eq!(report["unrecovered_faults"], 0, "{report}");
    assert_eq!(report["true_final_board"], "", "no twin, no ground truth");
    assert!(
        err.contains("[to the person] Your move.") && err.contains("I played"),
        "{err}"
    );
    let commands = std::fs::read_to_string(&record).unwrap();
    assert!(
        commands.lines().filter(|l| l.starts_with("move ")).count() > 10,
        "{commands}"
    );
}

#[test]
fn real_ports_and_cameras_fail_naming_what_is_missing() {
    let r = marineblue(&[
        "robix",
        "tests/data/robix/capture.rbx",
        "--driver",
        "serial:/nonexistent",
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(
        err.contains("/nonexistent") && err.contains("cannot open"),
        "{err}"
    );
    let r = marineblue(&[
        "play",
        "--camera",
        "dir:/nonexistent",
        "--port",
        "print",
        "--opponent",
        "person",
        "--vision",
        "x",
        "--robot",
        "y",
    ]);
    assert!(!r.status.success());
    let r = marineblue(&["play", "--camera", "v4l2:/dev/video0"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("http://"),
        "advises the HTTP snapshot route: {err}"
    );
    let r = marineblue(&["play", "--port", "serial:/dev/x:rs485"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("\"rs485\" is not a protocol (line, ssc32, maestro)"),
        "{err}"
    );
    for protocol in ["ssc32", "maestro", "controllers/ssc32u.toml"] {
        let r = marineblue(&[
            "robix",
            "tests/data/robix/capture.rbx",
            "--driver",
            &format!("serial:/nonexistent:{protocol}"),
        ]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            !r.status.success() && err.contains("/nonexistent") && err.contains("cannot open"),
            "{err}"
        );
    }
    let r = marineblue(&[
        "robix",
        "tests/data/robix/capture.rbx",
        "--driver",
        "serial:/nonexistent:no-such-file.toml",
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("no-such-file.toml"), "{err}");
}

/// The twin's instruments, with every figure they give written down — as a
/// person with a ruler and a protractor writes them.
struct Notebook<'a> {
    inner: marineblue::sim::instruments::SimBench<'a>,
    lengths: Option<[f64; 5]>,
    plane_height: Option<f64>,
    readings: Vec<(usize, i32, bool, f64)>,
    corners: Vec<[i32; 4]>,
    marks: Vec<[i32; 4]>,
}

impl marineblue::robot::calibration::CalibrationBench for Notebook<'_> {
    fn measure_lengths(&mut self) -> [f64; 5] {
        let l = self.inner.measure_lengths();
        self.lengths = Some(l);
        l
    }
    fn measure_plane_height(&mut self) -> f64 {
        let h = self.inner.measure_plane_height();
        self.plane_height = Some(h);
        h
    }
    fn protractor(&mut self, servo: usize, units: i32, from_below: bool) -> f64 {
        let d = self.inner.protractor(servo, units, from_below);
        self.readings.push((servo, units, from_below, d));
        d
    }
    fn jog_over(&mut self, square: shakmaty::Square, start: [i32; 4]) -> [i32; 4] {
        let u = self.inner.jog_over(square, start);
        self.corners.push(u);
        u
    }
    fn jog_over_mark(&mut self, mark: usize, table_mm: [f64; 2], start: [i32; 4]) -> [i32; 4] {
        let u = self.inner.jog_over_mark(mark, table_mm, start);
        self.marks.push(u);
        u
    }
}

/// `calibrate robot` at a real arm: the figures a person measured, from a
/// file, give exactly the calibration the same figures give in the twin;
/// the arm is moved through the port to every pose read; a figure nobody
/// gives is a clear error; corners can be trained by jogging on the terminal.
#[test]
fn robot_calibration_at_a_real_arm_from_measured_figures() {
    use marineblue::robot::calibration::{self as cal, RobotCalibration};
    let scene = default_scene();
    let plan = marineblue::rig::robot_plan(&scene);
    let mut world = marineblue::sim::World::new(&scene, &shakmaty::Board::empty(), 1);
    let mut book = Notebook {
        inner: marineblue::sim::instruments::SimBench {
            world: &mut world,
            commands: 0,
        },
        lengths: None,
        plane_height: None,
        readings: Vec::new(),
        corners: Vec::new(),
        marks: Vec::new(),
    };
    let want = cal::calibrate(&mut book, &plan).expect("the twin's calibration");
    let dir = std::env::temp_dir().join(format!("marineblue-it-{}-hwcal", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let readings: Vec<String> = book
        .readings
        .iter()
        .map(|(s, u, below, d)| {
            format!(
                "  {{ servo = {}, units = {u}, approach = \"{}\", deg = {d:?} }},",
                s + 1,
                if *below { "below" } else { "above" }
            )
        })
        .collect();
    let l = book.lengths.unwrap();
    let h = book.plane_height.unwrap();
    let corners: Vec<String> = book.corners.iter().map(|c| format!("{c:?}")).collect();
    let marks: Vec<String> = book.marks.iter().map(|c| format!("{c:?}")).collect();
    let file = |name: &str, with_corners: bool, skip_first: bool| {
        let p = dir.join(name);
        let mut text = format!(
            "lengths_mm = [{:?}, {:?}, {:?}, {:?}, {:?}]\nplane_height_mm = {h:?}\nprotractor = [\n{}\n]\n",
            l[0],
            l[1],
            l[2],
            l[3],
            l[4],
            readings[usize::from(skip_first)..].join("\n")
        );
        if with_corners {
            text.push_str(&format!("corners_units = [{}]\n", corners.join(", ")));
            text.push_str(&format!("marks_units = [{}]\n", marks.join(", ")));
        }
        std::fs::write(&p, text).unwrap();
        p
    };
    let run = |m: &std::path::Path, stdin: &str| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_marineblue"))
            .args(["calibrate", "robot", "--port"])
            .arg(format!("record:{}", dir.join("commands.txt").display()))
            .arg("--measurements")
            .arg(m)
            .arg("--out")
            .arg(dir.join("robot.toml"))
            .current_dir(repo_path(""))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        use std::io::Write;
        let _ = child.stdin.take().unwrap().write_all(stdin.as_bytes());
        child.wait_with_output().unwrap()
    };
    let r = run(&file("all.toml", true, false), "");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let got = RobotCalibration::load(&dir.join("robot.toml")).unwrap();
    assert_eq!(got, want, "the same figures, the same calibration");
    let commands = std::fs::read_to_string(dir.join("commands.txt")).unwrap();
    let moves = commands.lines().filter(|c| c.starts_with("move ")).count();
    assert!(
        moves >= 5 * 9 * 2 * 2,
        "every protractor pose reached, from both sides: {moves}"
    );

    let r = run(&file("missing.toml", true, true), "");
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("no answer to") && err.contains("Protractor: servo 1"),
        "{err}"
    );

    // Corners by jogging on the terminal: accept the drawing's start poses.
    let r = run(
        &file("jog.toml", false, false),
        "done\ndone\ndone\n2 +5\n2 -5\ndone\ndone\ndone\n",
    );
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("Jog the grasp point over the centre of a1")
            && err.contains("Jog the grasp point over the mark of Black's graveyard slot 1"),
        "{err}"
    );
    if r.status.success() {
        let got = RobotCalibration::load(&dir.join("robot.toml")).unwrap();
        assert_eq!(got.lengths_mm, want.lengths_mm);
    } else {
        // The drawing's start poses are a few mm off: the corner fit may
        // refuse them, and says so.
        assert!(err.contains("corner"), "{err}");
    }
}

/// Serves `body` with `status` to every request on a free loopback port
/// (a phone webcam app's snapshot URL); `silent` accepts and never answers.
fn snapshot_server(status: &'static str, body: Vec<u8>, silent: bool) -> u16 {
    use std::io::{Read, Write};
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    std::thread::spawn(move || {
        let mut held = Vec::new();
        for mut s in listener.incoming().map_while(Result::ok).take(20) {
            // Read the whole request (closing with unread bytes resets the line).
            let mut req = Vec::new();
            let mut buf = [0u8; 512];
            while !req.windows(4).any(|w| w == b"\r\n\r\n") {
                match s.read(&mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(n) => req.extend_from_slice(&buf[..n]),
                }
            }
            if silent {
                held.push(s);
                continue;
            }
            let _ = write!(
                s,
                "HTTP/1.0 {status}\r\nContent-Type: image/png\r\nContent-Length: {}\r\n\r\n",
                body.len()
            );
            let _ = s.write_all(&body);
        }
    });
    port
}

/// An HTTP snapshot camera: one GET per frame; vision calibrates from it;
/// a 404 and a server that never answers are clear errors in bounded time.
#[test]
fn an_http_snapshot_camera_feeds_vision() {
    if !graphics_adapter() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("marineblue-it-{}-http", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let start = dir.join("start.png");
    let r = marineblue(&["render", "--out", start.to_str().unwrap()]);
    assert!(r.status.success());
    let port = snapshot_server("200 OK", std::fs::read(&start).unwrap(), false);
    let cal = dir.join("vision.toml");
    let url = format!("http://127.0.0.1:{port}/?action=snapshot");
    let r = marineblue(&[
        "calibrate",
        "vision",
        "--camera",
        &url,
        "--out",
        cal.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    marineblue::vision::calibration::VisionCalibration::load(&cal).expect("a calibration");

    let calibrate_from = |port: u16| {
        marineblue(&[
            "calibrate",
            "vision",
            "--camera",
            &format!("http://127.0.0.1:{port}/x"),
        ])
    };
    let port = snapshot_server("404 Not Found", b"no".to_vec(), false);
    let r = calibrate_from(port);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("404") && err.contains(&port.to_string()),
        "{err}"
    );

    let port = snapshot_server("200 OK", Vec::new(), true);
    let t0 = std::time::Instant::now();
    let r = calibrate_from(port);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("no whole answer"),
        "{err}"
    );
    assert!(
        t0.elapsed() < std::time::Duration::from_secs(15),
        "{:?}",
        t0.elapsed()
    );
}
