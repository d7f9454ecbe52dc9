//! The serial controller port against a pseudo-terminal that plays the controller.

use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::os::fd::FromRawFd;
use std::sync::{Arc, Mutex};

use marineblue::robot::driver::{DriverError, ServoDriver};
use marineblue::robot::robix::{Dialect, Interpreter};
use marineblue::robot::serial::{LineDriver, SerialSettings};

/// A pty pair: the controller's end (master) and the port path (slave).
fn pty() -> (File, File, String) {
    let (mut master, mut slave) = (0, 0);
    // SAFETY: openpty writes two fds into the out-parameters; the null name,
    // termios and winsize pointers are allowed.
    let rc = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    assert_eq!(rc, 0, "openpty failed");
    // SAFETY: ttyname returns a pointer to a static buffer holding a C string.
    let name = unsafe { std::ffi::CStr::from_ptr(libc::ttyname(slave)) }
        .to_string_lossy()
        .into_owned();
    // SAFETY: both fds are fresh from openpty and owned here from now on.
    unsafe { (File::from_raw_fd(master), File::from_raw_fd(slave), name) }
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
