//! Software-in-the-loop: `marineblue twin serve` in one process, the
//! hardware path in another, across a real pseudo-terminal and a real
//! HTTP camera — the code path that will drive a real arm.

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use marineblue::hw::http::Url;

use crate::support::*;

/// A running `twin serve`, killed when dropped.
struct Served {
    child: Child,
    port: String,
    camera: String,
    person: String,
}

impl Served {
    fn start(args: &[&str]) -> Served {
        let mut child = Command::new(env!("CARGO_BIN_EXE_marineblue"))
            .arg("twin")
            .arg("serve")
            .args(args)
            .current_dir(repo_path(""))
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("twin serve starts");
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let mut field = |name: &str| {
            let l = lines
                .next()
                .unwrap_or_else(|| panic!("twin serve printed no {name} line"))
                .unwrap();
            l.strip_prefix(&format!("{name}: "))
                .unwrap_or_else(|| panic!("expected {name}: …, got {l:?}"))
                .to_string()
        };
        let (port, camera, person) = (field("port"), field("camera"), field("person"));
        Served {
            child,
            port,
            camera,
            person,
        }
    }

    fn status(&self) -> serde_json::Value {
        let url = Url::parse(&self.person.replace("/api/person", "/api/status")).unwrap();
        let body = url
            .request(None, "application/json", Duration::from_secs(5), 1 << 20)
            .expect("status");
        serde_json::from_slice(&body).unwrap()
    }

    /// The status once the twin's person has seen `plies` plies (it books
    /// the robot's last move once the arm has rested).
    fn status_after(&self, plies: u64) -> serde_json::Value {
        let t0 = Instant::now();
        loop {
            let s = self.status();
            if s["person_plies"].as_u64() >= Some(plies) || t0.elapsed() > Duration::from_secs(10) {
                return s;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The port's end as a raw 8N1 line at `baud`.
fn raw_port(path: &str, baud: u32) -> Box<dyn serialport::SerialPort> {
    serialport::new(path, baud)
        .timeout(Duration::from_millis(500))
        .open()
        .expect("the twin's pty opens")
}

fn ask(port: &mut Box<dyn serialport::SerialPort>, bytes: &[u8], answer: usize) -> Vec<u8> {
    let _ = port.clear(serialport::ClearBuffer::Input);
    port.write_all(bytes).unwrap();
    let mut got = vec![0u8; answer];
    port.read_exact(&mut got).expect("an answer");
    got
}

/// The twin's SSC-32 answers only what an SSC-32 answers; a Robix script
/// through `robix --driver serial:PTY:ssc32` moves the twin's arm, and the
/// Maestro's binary queries answer in its formats; a host at the wrong baud
/// rate gets a clear error in bounded time.
#[test]
fn twin_serve_behaves_as_the_controller_it_stands_for() {
    if !graphics_adapter() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("marineblue-it-{}-serve", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let script = dir.join("reach.rbx");
    std::fs::write(
        &script,
        "maxspd all 60\nmove 1 to 300, 2 to -200, 3 to 100\npause 0\njump 5 to -600\npause 2\n",
    )
    .unwrap();

    let twin = Served::start(&["--protocol", "ssc32", "--speed", "5"]);
    let mut port = raw_port(&twin.port, 9600);
    let ver = ask(&mut port, b"VER\r", 5);
    assert_eq!(&ver, b"SSC32", "a version line");
    let mut rest = [0u8; 64];
    let _ = port.read(&mut rest);
    assert!(matches!(ask(&mut port, b"Q\r", 1)[0], b'.' | b'+'));
    // A two-second group move: '+' while it runs, '.' after; QP ramps.
    let before = ask(&mut port, b"QP 0\r", 1)[0];
    port.write_all(b"#0P2000T2000\r").unwrap();
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(ask(&mut port, b"Q\r", 1), b"+");
    let mid = ask(&mut port, b"QP 0\r", 1)[0];
    assert!(
        mid != before && mid != 200,
        "ramping: {before} → {mid} → 200"
    );
    std::thread::sleep(Duration::from_millis(600));
    assert_eq!(ask(&mut port, b"Q\r", 1), b".");
    assert_eq!(ask(&mut port, b"QP 0\r", 1), [200]);
    // Nonsense gets no answer at all, as on the real board.
    port.write_all(b"HELLO\r").unwrap();
    let mut b = [0u8; 1];
    assert!(port.read(&mut b).is_err(), "no answer to nonsense");
    drop(port);

    let r = marineblue(&[
        "robix",
        script.to_str().unwrap(),
        "--driver",
        &format!("serial:{}:ssc32", twin.port),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let s = twin.status();
    let units: Vec<f64> = s["servo_units"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    // 1 µs steps on the wire: within one Robix unit pair of the script's targets.
    for (got, want) in units.iter().zip([300.0, -200.0, 100.0]) {
        assert!((got - want).abs() <= 2.0, "{units:?}");
    }
    assert!((units[4] + 600.0).abs() <= 2.0, "{units:?}");

    let t0 = Instant::now();
    let r = marineblue(&[
        "robix",
        script.to_str().unwrap(),
        "--driver",
        &format!("serial:{}:ssc32:115200", twin.port),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(
        err.contains("115200 baud") && err.contains(&twin.port),
        "{err}"
    );
    assert!(t0.elapsed() < Duration::from_secs(3), "{:?}", t0.elapsed());
    drop(twin);

    let twin = Served::start(&["--protocol", "maestro", "--speed", "5"]);
    let mut port = raw_port(&twin.port, 9600);
    assert_eq!(ask(&mut port, &[0xA1], 2), [0, 0], "no errors at start");
    let p = ask(&mut port, &[0x90, 0], 2);
    let start = u16::from_le_bytes([p[0], p[1]]);
    assert!((3200..=8800).contains(&start), "quarter-µs: {start}");
    // Speed 20 (500 µs/s) and a target 250 µs away: moving, ramped, then there.
    port.write_all(&[0x87, 0, 20, 0]).unwrap();
    let target = start + 1000;
    port.write_all(&[0x84, 0, (target & 0x7F) as u8, (target >> 7) as u8])
        .unwrap();
    std::thread::sleep(Duration::from_millis(20));
    assert_eq!(ask(&mut port, &[0x93], 1), [1]);
    let p = ask(&mut port, &[0x90, 0], 2);
    let mid = u16::from_le_bytes([p[0], p[1]]);
    assert!(mid > start && mid < target, "{start} < {mid} < {target}");
    std::thread::sleep(Duration::from_millis(400));
    assert_eq!(ask(&mut port, &[0x93], 1), [0]);
    let p = ask(&mut port, &[0x90, 0], 2);
    assert_eq!(u16::from_le_bytes([p[0], p[1]]), target);
    // A data byte with no command sets the protocol-error bit, read once.
    port.write_all(&[0x05]).unwrap();
    assert_eq!(ask(&mut port, &[0xA1], 2), [0x10, 0]);
    assert_eq!(ask(&mut port, &[0xA1], 2), [0, 0]);
    // The Pololu protocol, addressed to any device (none configured).
    assert_eq!(ask(&mut port, &[0xAA, 12, 0x13], 1), [0]);
}

/// A short game over each protocol: `twin serve` in one process, `play`
/// with the HTTP camera, the serial port and the twin's person in another.
/// The moves are the in-process game's of the same seed; the twin's own
/// measurements say every piece landed within 3 mm.
#[test]
fn software_in_the_loop_games_over_ssc32_and_maestro() {
    if !graphics_adapter() {
        return;
    }
    const PLIES: &str = "8";
    let dir = std::env::temp_dir().join(format!("marineblue-it-{}-sitl", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let uci = |report: &serde_json::Value| -> Vec<String> {
        report["moves"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["uci"].as_str().unwrap().to_string())
            .collect()
    };
    let inproc = dir.join("inproc");
    let r = marineblue(&[
        "play",
        "--max-plies",
        PLIES,
        "--out",
        inproc.to_str().unwrap(),
        "--json",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let want = uci(&serde_json::from_slice(&r.stdout).unwrap());

    let robot_cal = dir.join("robot.toml");
    let r = marineblue(&["calibrate", "robot", "--out", robot_cal.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for (protocol, snapshot) in [("ssc32", "snapshot.png"), ("maestro", "shot.jpg")] {
        let twin = Served::start(&["--protocol", protocol, "--speed", "10"]);
        let camera = twin.camera.replace("snapshot.png", snapshot);
        let vision = dir.join(format!("vision-{protocol}.toml"));
        let r = marineblue(&[
            "calibrate",
            "vision",
            "--camera",
            &camera,
            "--out",
            vision.to_str().unwrap(),
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let out = dir.join(protocol);
        let r = marineblue(&[
            "play",
            "--camera",
            &camera,
            "--port",
            &format!("serial:{}:{protocol}", twin.port),
            "--opponent",
            &twin.person,
            "--vision",
            vision.to_str().unwrap(),
            "--robot",
            robot_cal.to_str().unwrap(),
            "--max-plies",
            PLIES,
            "--out",
            out.to_str().unwrap(),
            "--json",
        ]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(r.status.success(), "{protocol}: {err}");
        let report: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
        assert_eq!(uci(&report), want, "{protocol}: {report}");
        assert_eq!(report["unrecovered_faults"], 0, "{protocol}: {report}");
        assert_eq!(report["vision_mismatches"], 0, "{protocol}: {report}");
        let s = twin.status_after(8);
        assert_eq!(s["robot_moves"].as_array().unwrap().len(), 4, "{s}");
        let max = s["max_placement_error_mm"].as_f64().unwrap();
        assert!(max <= 3.0, "{protocol}: placement {max} mm: {s}");
        assert_eq!(s["pieces_knocked_over"], 0, "{s}");
    }
}
