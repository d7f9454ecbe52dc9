//! The serial controller port against a pseudo-terminal that plays the controller.

use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use marineblue::robot::driver::{DriverError, ServoDriver};
use marineblue::robot::robix::{Dialect, Interpreter};
use marineblue::robot::serial::{LineDriver, SerialSettings};

/// A pty pair: the controller's end (master), the port's end and its path.
fn pty() -> (File, File, String) {
    let (master, slave, path) = marineblue::sim::serve::pty_pair().expect("openpty");
    (File::from(master), File::from(slave), path)
}

/// Plays the controller: records lines, answers `ok` (or `error` for lines
/// containing "refuse"); hangs up after `hang_up_after` lines.
fn controller(
    master: File,
    hang_up_after: usize,
) -> (Arc<Mutex<Vec<String>>>, std::thread::JoinHandle<()>) {
    let seen = Arc::new(Mutex::new(Vec::new()));
    let log = seen.clone();
    let h = std::thread::spawn(move || {
        let mut out = master.try_clone().unwrap();
        let mut input = BufReader::new(master);
        let mut line = String::new();
        loop {
            line.clear();
            match input.read_line(&mut line) {
                Ok(0) | Err(_) => return,
                Ok(_) => {}
            }
            let l = line.trim().to_string();
            if l.is_empty() {
                continue;
            }
            log.lock().unwrap().push(l.clone());
            if log.lock().unwrap().len() >= hang_up_after {
                return; // drops both ends of the master: the line goes dead
            }
            let reply = if l.contains("refuse") {
                "error 104 Command not recognized.\n"
            } else {
                "ok\n"
            };
            if out.write_all(reply.as_bytes()).is_err() {
                return;
            }
        }
    });
    (seen, h)
}

fn settings() -> SerialSettings {
    SerialSettings {
        baud: 9600,
        reply_timeout: std::time::Duration::from_millis(800),
        motion_timeout: std::time::Duration::from_secs(2),
    }
}

#[test]
fn native_commands_go_one_per_line_and_wait_is_a_sync() {
    let (master, _slave, path) = pty();
    let (seen, h) = controller(master, usize::MAX);
    let mut d = LineDriver::open(&path, settings()).unwrap();
    d.sleep = |_| {};
    Interpreter::new(Dialect::Lpt)
        .run("maxspd all 50\nmacro grip\nmove 5 to 400\npause 3\nend\nmove 1,2 to 100, 3 by -5\ngrip\n", &mut d)
        .unwrap();
    drop(d);
    let got = seen.lock().unwrap().clone();
    assert_eq!(
        got,
        [
            "maxspd all 50",
            "move 1,2 to 100, 3 by -5",
            "move 5 to 400",
            "sync"
        ]
    );
    drop(h);
}

#[test]
fn a_refused_command_is_an_error() {
    let (master, _slave, path) = pty();
    let (_seen, _h) = controller(master, usize::MAX);
    let mut d = LineDriver::open(&path, settings()).unwrap();
    let e = d.send("refuse me").unwrap_err();
    assert!(matches!(e, DriverError::Refused { .. }), "{e}");
}

#[test]
fn a_missing_port_is_named() {
    let e = LineDriver::open("/dev/marineblue-no-such-port", settings())
        .err()
        .expect("no such port");
    assert!(
        e.to_string().contains("/dev/marineblue-no-such-port"),
        "{e}"
    );
}

#[test]
fn a_controller_that_drops_out_mid_move_is_a_clear_error() {
    let (master, slave, path) = pty();
    let (_seen, h) = controller(master, 3);
    let mut d = LineDriver::open(&path, settings()).unwrap();
    d.sleep = |_| {};
    let e = Interpreter::new(Dialect::Lpt)
        .run(
            "move 1 to 10\nmove 1 to 20\nmove 1 to 30\nmove 1 to 40\nmove 1 to 50\n",
            &mut d,
        )
        .unwrap_err();
    h.join().unwrap();
    drop(slave);
    assert_eq!(e.code, 510, "{e}");
    assert_eq!(
        e.line, 3,
        "the third command found the controller gone: {e}"
    );
    assert!(e.message.contains(&path), "{e}");
}

/// A peer that trickles a byte every 300 ms, one that sends bytes without
/// a line end, and one that sends a flood of garbage: each is a clear error
/// within the reply deadline (0.8 s here), not per byte.
#[test]
fn a_trickling_or_garbage_peer_is_cut_off_at_the_reply_deadline() {
    for (what, peer) in [
        ("trickle", 0usize),
        ("no line end", 1),
        ("garbage flood", 2),
    ] {
        let (master, _slave, path) = pty();
        let mut out = master.try_clone().unwrap();
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let stop2 = stop.clone();
        let h = std::thread::spawn(move || {
            let _keep = master;
            let start = std::time::Instant::now();
            while !stop2.load(std::sync::atomic::Ordering::Relaxed)
                && start.elapsed() < std::time::Duration::from_secs(10)
            {
                let r = match peer {
                    0 => out.write_all(b"o"),
                    1 => out.write_all(b"okay, almost"),
                    _ => out.write_all(&[0xA5; 64]),
                };
                if r.is_err() {
                    return;
                }
                std::thread::sleep(std::time::Duration::from_millis(if peer == 2 {
                    5
                } else {
                    300
                }));
            }
        });
        let mut d = LineDriver::open(&path, settings()).unwrap();
        let t0 = std::time::Instant::now();
        let e = d.send("move 1 to 10").unwrap_err();
        let took = t0.elapsed();
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        drop(d);
        h.join().unwrap();
        assert!(matches!(e, DriverError::Port { .. }), "{what}: {e}");
        assert!(e.to_string().contains(&path), "{what}: {e}");
        assert!(
            took < std::time::Duration::from_millis(1500),
            "{what}: cut off at the deadline, took {took:?}: {e}"
        );
    }
}

/// Seeded random replies (mangled `ok` / `error` lines, control bytes,
/// long runs): every command gets an answer or a named error in bounded
/// time, never a panic.
#[test]
fn random_replies_never_panic() {
    use rand::{Rng, SeedableRng};
    let (master, _slave, path) = pty();
    let mut out = master.try_clone().unwrap();
    let h = std::thread::spawn(move || {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(16);
        let mut input = BufReader::new(master);
        let mut line = String::new();
        let replies: [&[u8]; 8] = [
            b"ok\n",
            b"error 104 x\n",
            b"OK\r\n",
            b"ok ok\n",
            b"\x00\xff\n",
            b"error\n",
            b"\n",
            b"okay",
        ];
        loop {
            line.clear();
            match input.read_line(&mut line) {
                Ok(0) | Err(_) => return,
                Ok(_) => {}
            }
            let mut r = replies[rng.random_range(0..replies.len())].to_vec();
            if rng.random_bool(0.1) {
                r.extend((0..rng.random_range(0..400)).map(|_| rng.random::<u8>()));
            }
            if out.write_all(&r).is_err() {
                return;
            }
        }
    });
    let mut s = settings();
    s.reply_timeout = std::time::Duration::from_millis(100);
    let mut d = LineDriver::open(&path, s).unwrap();
    let t0 = std::time::Instant::now();
    let (mut ok, mut refused, mut port) = (0, 0, 0);
    for i in 0..200 {
        match d.send(&format!("move 1 to {i}")) {
            Ok(()) => ok += 1,
            Err(DriverError::Refused { .. }) => refused += 1,
            Err(_) => port += 1,
        }
    }
    drop(d);
    drop(h);
    eprintln!("random replies: {ok} ok, {refused} refused, {port} port errors");
    assert!(ok > 0 && refused > 0, "both kinds of answer seen");
    assert!(
        t0.elapsed() < std::time::Duration::from_secs(40),
        "{:?}",
        t0.elapsed()
    );
}

// ── The hosted drivers (SSC-32, Maestro) against a pty that plays the board ──

use marineblue::robot::hosted::HostedDriver;
use marineblue::robot::wiring::{Protocol, Wiring};

/// How the fake SSC-32 misbehaves.
#[derive(Clone, Copy, PartialEq)]
enum Board {
    Fine,
    NeverAnswersQ,
    HangsUpOnQ,
    GarbageForQ,
    AlwaysMoving,
}

/// A fake SSC-32 on the pty: answers VER, QP (the pulses it was given) and
/// Q as told; records every line.
fn fake_ssc32(master: File, board: Board) -> Arc<Mutex<Vec<String>>> {
    let seen = Arc::new(Mutex::new(Vec::new()));
    let log = seen.clone();
    std::thread::spawn(move || {
        use std::io::Read;
        let mut out = master.try_clone().unwrap();
        let mut input = master;
        let mut pulses = [150u8; 32];
        let mut line = Vec::new();
        let mut buf = [0u8; 256];
        loop {
            let n = match input.read(&mut buf) {
                Ok(0) | Err(_) => return,
                Ok(n) => n,
            };
            for &b in &buf[..n] {
                if b != b'\r' {
                    line.push(b);
                    continue;
                }
                let l = String::from_utf8_lossy(&line).to_string();
                line.clear();
                log.lock().unwrap().push(l.clone());
                let reply: Vec<u8> = if l == "VER" {
                    b"SSC32-V2.50USB\r".to_vec()
                } else if let Some(q) = l.strip_prefix("QP ") {
                    q.split(" QP ")
                        .map(|c| pulses[c.parse::<usize>().unwrap()])
                        .collect()
                } else if l == "Q" {
                    match board {
                        Board::Fine => b".".to_vec(),
                        Board::NeverAnswersQ => Vec::new(),
                        Board::HangsUpOnQ => return,
                        Board::GarbageForQ => b"x".to_vec(),
                        Board::AlwaysMoving => b"+".to_vec(),
                    }
                } else {
                    for part in l.split('#').skip(1) {
                        let (ch, rest) = part.split_once('P').unwrap();
                        let pw: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
                        pulses[ch.parse::<usize>().unwrap()] =
                            (pw.parse::<f64>().unwrap() / 10.0).round() as u8;
                    }
                    Vec::new()
                };
                if out.write_all(&reply).is_err() {
                    return;
                }
            }
        }
    });
    seen
}

fn quick_wiring(protocol: Protocol) -> Wiring {
    let mut w = Wiring::standard(protocol);
    w.reply_timeout_ms = 300;
    w.motion_timeout_s = 0.5;
    w
}

/// The same Robix script becomes SSC-32 group lines, byte for byte: the
/// coordinated move one line with the slowest profile's time, `by` relative
/// to the read-back start, a jump with no time, a wait a `Q` poll and a
/// read-back.
#[test]
fn robix_scripts_become_ssc32_group_lines() {
    let (master, _slave, path) = pty();
    let seen = fake_ssc32(master, Board::Fine);
    let mut d = HostedDriver::open(&path, quick_wiring(Protocol::Ssc32), 9600).unwrap();
    d.sleep = |_| {};
    assert_eq!(d.greeting, "SSC32-V2.50USB");
    Interpreter::new(Dialect::Lpt)
        .run(
            "maxspd all 50\nmove 1,2 to 100, 3 by -50\npause 0\njump 5 to -600\npause 0\npower 4 off\n",
            &mut d,
        )
        .unwrap();
    // Moves are not acknowledged: give the board a moment to read the last line.
    let t0 = Instant::now();
    while seen.lock().unwrap().len() < 9 && t0.elapsed() < Duration::from_secs(2) {
        std::thread::sleep(Duration::from_millis(10));
    }
    let got = seen.lock().unwrap().clone();
    let qp = "QP 0 QP 1 QP 2 QP 3 QP 4";
    assert_eq!(
        got,
        [
            "VER",
            qp,
            // 100 units at maxspd 50, accel 10: a triangular profile of
            // 6.32 frames of 20 ms = 126.5 ms.
            "#0P1550#1P1550#2P1475T127",
            "Q",
            qp,
            "#4P1200",
            "Q",
            qp,
            "#3P0",
        ]
    );
    // Servo 6 is wired to nothing: refused by name, nothing sent.
    let e = d.send("move 6 to 10").unwrap_err();
    assert!(e.to_string().contains("servo 6"), "{e}");
    // Beyond the controller file's pulse range: refused, nothing sent.
    let e = d
        .send("p0pos 1 4600")
        .and_then(|_| d.send("move 1 to 0"))
        .unwrap_err();
    assert!(e.to_string().contains("2300 µs"), "{e}");
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(seen.lock().unwrap().len(), got.len());
}

/// A controller that never answers `Q`, one that hangs up mid-move, one
/// that answers garbage and one that never finishes: each a clear error
/// within its bound, naming the port and the arm's last known state.
#[test]
fn a_misbehaving_controller_is_a_bounded_error_with_the_arms_last_state() {
    for (board, says, bound_ms) in [
        (Board::NeverAnswersQ, "no answer to Q", 1000),
        (Board::HangsUpOnQ, "Q", 1000),
        (Board::GarbageForQ, "neither '.' nor '+'", 1000),
        (Board::AlwaysMoving, "still reports motion", 2500),
    ] {
        let (master, slave, path) = pty();
        let _seen = fake_ssc32(master, board);
        let mut d = HostedDriver::open(&path, quick_wiring(Protocol::Ssc32), 9600).unwrap();
        d.send("move 1 to 200").unwrap();
        let t0 = Instant::now();
        let e = d.wait_motion().unwrap_err().to_string();
        let took = t0.elapsed();
        drop(slave);
        assert!(e.contains(says) && e.contains(&path), "{e}");
        assert!(
            e.contains("last known state")
                && e.contains("servo 1 (channel 0) commanded 1600 µs, read back 1500 µs"),
            "{e}"
        );
        assert!(took < Duration::from_millis(bound_ms), "{e}: took {took:?}");
    }
}

/// A Maestro that is not there (nothing answers get-errors), and a line
/// of garbage where an SSC-32's version should be: refused at open.
#[test]
fn a_controller_that_does_not_answer_as_its_protocol_is_refused_at_open() {
    let (master, _slave, path) = pty();
    let _keep = master;
    let t0 = Instant::now();
    let e = HostedDriver::open(&path, quick_wiring(Protocol::Maestro), 9600)
        .err()
        .expect("no Maestro");
    assert!(
        e.to_string().contains("get-errors") && e.to_string().contains("Maestro at 9600 baud"),
        "{e}"
    );
    assert!(t0.elapsed() < Duration::from_secs(1));
    let (master, _slave, path) = pty();
    let mut out = master.try_clone().unwrap();
    std::thread::spawn(move || {
        let _keep = master;
        let _ = out.write_all(&[0x00, 0xFF, 0x07, b'\r']);
        std::thread::sleep(Duration::from_secs(2));
    });
    std::thread::sleep(Duration::from_millis(50));
    let e = HostedDriver::open(&path, quick_wiring(Protocol::Ssc32), 9600)
        .err()
        .expect("not an SSC-32");
    assert!(e.to_string().contains("VER"), "{e}");
}
