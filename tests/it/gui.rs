//! The GUI in a real browser: `marineblue gui` on a free port, headless
//! Chromium driven over WebDriver (chromedriver). The test loads the page,
//! checks the live frame and the board appear, calibrates vision by clicking
//! colour samples on the calibration frame, calibrates the robot by jogging
//! and training the corners (with the errors a user meets on the way), and
//! plays one human and one robot move. Screenshots go to
//! `target/tmp/gui-screenshots/` (the test prints the folder).

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::actions::{
    InputSource, KeyAction, KeyActions, MouseActions, PointerAction, MOUSE_BUTTON_LEFT,
};
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{json, Value};

use crate::support::program;

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";

/// Kills a child process, and every process of its process group (the
/// browser chromedriver started), when the test ends, however it ends.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        if let Ok(pgid) = i32::try_from(self.0.id()) {
            // SAFETY: kill(2) with a negative pid signals that process group;
            // the group is the child's own (process_group(0) at spawn).
            unsafe {
                libc::kill(-pgid, libc::SIGKILL);
            }
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// Starts `marineblue gui` on a free port; returns it and the page's URL.
fn start_gui(out: &Path) -> (Killed, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_marineblue"))
        .process_group(0)
        .args(["gui", "--addr", "127.0.0.1:0", "--out"])
        .arg(out)
        .current_dir(out)
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(out.join("gui-stderr.log")).expect("a log file"))
        .spawn()
        .expect("marineblue gui starts");
    let stdout = child.stdout.take().expect("piped stdout");
    let guard = Killed(child);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Some(url) = line.split_whitespace().find(|w| w.starts_with("http://")) {
                let _ = tx.send(url.to_string());
            }
        }
    });
    let url = rx
        .recv_timeout(Duration::from_secs(120))
        .expect("marineblue gui prints the address it serves on");
    (guard, url)
}

fn start_chromedriver() -> (Killed, String) {
    let port = free_port();
    let child = Command::new(CHROMEDRIVER)
        .arg(format!("--port={port}"))
        .process_group(0)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("chromedriver starts");
    let guard = Killed(child);
    let t0 = Instant::now();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "chromedriver does not listen on {port}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    (guard, format!("http://127.0.0.1:{port}"))
}

async fn browser(driver: &str, profile: &Path) -> Client {
    let mut caps = serde_json::Map::new();
    caps.insert("browserName".into(), json!("chrome"));
    caps.insert(
        "goog:chromeOptions".into(),
        json!({
            "binary": CHROMIUM,
            "args": [
                "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                "--disable-background-networking", "--disable-component-update",
                "--disable-sync", "--disable-quic", "--window-size=1400,2000",
                format!("--user-data-dir={}", profile.display()),
            ],
        }),
    );
    ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(driver)
        .await
        .expect("a Chromium session over WebDriver")
}

/// Polls a JavaScript expression until it is truthy; panics with `what`
/// and the page's error banner after `seconds`.
async fn wait_for(c: &Client, expr: &str, what: &str, seconds: u64) -> Value {
    let t0 = Instant::now();
    loop {
        let v = c
            .execute(&format!("return ({expr});"), vec![])
            .await
            .unwrap_or(Value::Null);
        if !(v.is_null() || v == json!(false) || v == json!(0) || v == json!("")) {
            return v;
        }
        if t0.elapsed() > Duration::from_secs(seconds) {
            let banner = c
                .execute(
                    "return document.getElementById('error').textContent;",
                    vec![],
                )
                .await
                .unwrap_or(Value::Null);
            panic!("timed out waiting for {what} ({expr}); error banner: {banner}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn click(c: &Client, css: &str) {
    c.find(Locator::Css(css))
        .await
        .unwrap_or_else(|e| panic!("no element {css}: {e}"))
        .click()
        .await
        .unwrap_or_else(|e| panic!("cannot click {css}: {e}"));
}

/// Clicks, then waits until the page has shown the server's answer.
async fn act(c: &Client, css: &str) {
    let before = c
        .execute("return answered;", vec![])
        .await
        .expect("page script")
        .as_u64()
        .unwrap_or(0);
    click(c, css).await;
    wait_for(
        c,
        &format!("answered > {before}"),
        &format!("an answer to {css}"),
        120,
    )
    .await;
}

/// Replaces the text of the input with id `id`.
async fn type_into(c: &Client, id: &str, text: &str) {
    let field = c.find(Locator::Id(id)).await.expect("the input field");
    field.clear().await.expect("cleared");
    field.send_keys(text).await.expect("typed");
}

async fn error_banner(c: &Client) -> String {
    c.execute(
        "const e = document.getElementById('error'); return e.hidden ? '' : e.textContent;",
        vec![],
    )
    .await
    .expect("page script")
    .as_str()
    .unwrap_or_default()
    .to_string()
}

async fn screenshot(c: &Client, dir: &Path, name: &str) {
    let png = c.screenshot().await.expect("a screenshot");
    std::fs::write(dir.join(name), png).expect("screenshot written");
}

/// Clicks the calibration frame at pixel (x, y) of the image (the element
/// shows it scaled).
async fn click_frame_pixel(c: &Client, x: f64, y: f64) {
    let img = c
        .find(Locator::Id("cal-frame"))
        .await
        .expect("calibration frame");
    let size = c
        .execute(
            "const i = document.getElementById('cal-frame'); i.scrollIntoView({block: 'center'}); const b = i.getBoundingClientRect(); return [b.width, b.height, i.naturalWidth, i.naturalHeight];",
            vec![],
        )
        .await
        .expect("page script");
    let s: Vec<f64> = serde_json::from_value(size).expect("sizes");
    let (dx, dy) = (x * s[0] / s[2] - s[0] / 2.0, y * s[1] / s[3] - s[1] / 2.0);
    let mouse = MouseActions::new("mouse".into())
        .then(PointerAction::MoveToElement {
            element: img,
            duration: None,
            x: dx.round(),
            y: dy.round(),
        })
        .then(PointerAction::Down {
            button: MOUSE_BUTTON_LEFT,
        })
        .then(PointerAction::Up {
            button: MOUSE_BUTTON_LEFT,
        });
    c.perform_actions(mouse)
        .await
        .expect("a click on the frame");
}

/// A point of the board (files, ranks from a1's corner) in frame pixels,
/// from the grid vision detected (bilinear between the grid's corners).
fn board_px(grid: &[[f64; 2]], f: f64, r: f64) -> [f64; 2] {
    let (u, v) = (f / 8.0, r / 8.0);
    let w = [(1.0 - u) * (1.0 - v), u * (1.0 - v), u * v, (1.0 - u) * v];
    [0, 1].map(|k| (0..4).map(|i| w[i] * grid[i][k]).sum::<f64>().floor())
}

async fn servo_units(c: &Client, servo: u32) -> i64 {
    c.execute(
        &format!("return +document.querySelector('td.units[data-servo=\"{servo}\"]').textContent;"),
        vec![],
    )
    .await
    .expect("page script")
    .as_i64()
    .expect("units are a number")
}

#[test]
fn the_gui_in_chromium_calibrates_and_plays_a_move() {
    if !program(CHROMIUM, "chromium") || !program(CHROMEDRIVER, "chromium-driver") {
        return;
    }
    let work = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gui-test");
    let shots = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gui-screenshots");
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).expect("work dir");
    std::fs::create_dir_all(&shots).expect("screenshot dir");
    let (_gui, url) = start_gui(&work);
    let (_driver, driver_url) = start_chromedriver();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("a runtime");
    rt.block_on(async {
        let c = browser(&driver_url, &work.join("chromium-profile")).await;
        // The walk-through runs as a task so that the browser session is
        // closed even when an assertion fails in it.
        let walk = tokio::spawn(walk_through(c.clone(), url, work, shots.clone())).await;
        let _ = c.close().await;
        if let Err(e) = walk {
            if e.is_panic() {
                std::panic::resume_unwind(e.into_panic());
            }
            panic!("the walk-through did not finish: {e}");
        }
    });
    eprintln!("GUI screenshots: {}", shots.display());
}

/// What a user does in the page, checked step by step.
async fn walk_through(c: Client, url: String, work: PathBuf, shots: PathBuf) {
    c.goto(&url).await.expect("the page loads");

    // The live frame, its vision layers and the board appear.
    wait_for(
        &c,
        "document.getElementById('frame').naturalWidth > 0",
        "the live frame",
        60,
    )
    .await;
    wait_for(
        &c,
        "document.getElementById('overlay').naturalWidth > 0",
        "the overlay",
        60,
    )
    .await;
    wait_for(
        &c,
        "document.querySelectorAll('#board .piece').length === 32",
        "32 pieces on the board",
        60,
    )
    .await;
    let occupancy = wait_for(
        &c,
        "state.reading && state.reading.occupancy",
        "a vision reading",
        60,
    )
    .await;
    assert_eq!(
        occupancy,
        json!("DDDDDDDD/DDDDDDDD/8/8/8/8/LLLLLLLL/LLLLLLLL")
    );
    screenshot(&c, &shots, "01-page.png").await;

    // Vision calibration by clicking colour samples.
    act(&c, "#btn-vision-recompute").await;
    assert!(error_banner(&c)
        .await
        .contains("take a calibration frame first"));
    act(&c, "#btn-vision-frame").await;
    wait_for(
        &c,
        "document.getElementById('cal-frame').naturalWidth > 0",
        "the calibration frame",
        60,
    )
    .await;
    let reading = wait_for(&c, "state.reading", "the reading", 10).await;
    let grid: Vec<[f64; 2]> =
        serde_json::from_value(reading["grid_corners_px"].clone()).expect("grid corners");
    let frame: Vec<[f64; 2]> =
        serde_json::from_value(reading["frame_corners_px"].clone()).expect("frame corners");
    let mut clicks = vec![
        ("light-square", board_px(&grid, 4.5, 3.5)),
        ("light-square", board_px(&grid, 2.5, 4.5)),
        ("dark-square", board_px(&grid, 3.5, 3.5)),
        ("dark-square", board_px(&grid, 5.5, 4.5)),
        ("light-piece", board_px(&grid, 4.5, 1.5)),
        ("dark-piece", board_px(&grid, 4.5, 6.5)),
        // The kings' shaded sides, which the camera sees beside their tops.
        ("light-piece", board_px(&grid, 4.35, 0.72)),
        ("light-piece", board_px(&grid, 4.5, 0.72)),
        ("light-piece", board_px(&grid, 4.65, 0.72)),
        ("dark-piece", board_px(&grid, 4.35, 7.28)),
        ("dark-piece", board_px(&grid, 4.5, 7.28)),
        ("dark-piece", board_px(&grid, 4.65, 7.28)),
        ("other", [12.0, 12.0]),
    ];
    // The dark frame: half-way between each outer corner and the grid's nearest corner.
    for o in &frame {
        let g = grid
            .iter()
            .min_by(|a, b| {
                let d = |p: &[f64; 2]| (p[0] - o[0]).hypot(p[1] - o[1]);
                d(a).total_cmp(&d(b))
            })
            .expect("four grid corners");
        clicks.push((
            "dark-square",
            [((o[0] + g[0]) / 2.0).floor(), ((o[1] + g[1]) / 2.0).floor()],
        ));
    }
    for (k, (class, p)) in clicks.iter().enumerate() {
        click(&c, &format!("input[name=class][value={class}]")).await;
        click_frame_pixel(&c, p[0], p[1]).await;
        wait_for(
            &c,
            &format!("state.vision.samples.length === {}", k + 1),
            "the sample to be taken",
            30,
        )
        .await;
    }
    let samples = c
        .execute("return state.vision.samples;", vec![])
        .await
        .expect("samples");
    for (s, (class, p)) in samples.as_array().expect("a list").iter().zip(&clicks) {
        assert_eq!(s["class"], json!(class));
        // The page converts the click to frame pixels; WebDriver moves the
        // pointer in whole CSS pixels of a scaled image (and from the
        // element's rounded centre), so allow two frame pixels.
        assert!(
            (s["x"].as_f64().unwrap() - p[0]).abs() <= 2.5,
            "{s} vs {p:?}"
        );
        assert!(
            (s["y"].as_f64().unwrap() - p[1]).abs() <= 2.5,
            "{s} vs {p:?}"
        );
    }
    act(&c, "#btn-vision-recompute").await;
    assert_eq!(error_banner(&c).await, "", "recompute from the clicks");
    let told = c
        .execute(
            "return state.events[state.events.length - 1].message;",
            vec![],
        )
        .await
        .expect("page script");
    let told = told.as_str().unwrap_or_default();
    assert!(
        told.starts_with("vision recomputed from 17 clicks"),
        "{told}"
    );
    assert!(
        !told.contains("close to the limit"),
        "a robust calibration: {told}"
    );
    wait_for(&c, "state.vision.candidate", "a recomputed calibration", 30).await;
    wait_for(
        &c,
        "document.getElementById('cal-overlay').naturalWidth > 0",
        "the recomputed overlay",
        30,
    )
    .await;
    wait_for(
        &c,
        "document.getElementById('cal-classes').naturalWidth > 0",
        "the clicked classification",
        30,
    )
    .await;
    screenshot(&c, &shots, "02-vision-calibration.png").await;
    // Saves go into the out folder under a plain name, nowhere else.
    for bad in [
        "calibrations/vision.toml",
        "../vision.toml",
        "/tmp/vision.toml",
        "vision",
    ] {
        type_into(&c, "vision-path", bad).await;
        act(&c, "#btn-vision-save").await;
        assert!(
            error_banner(&c).await.contains("plain file name"),
            "save as {bad} refused: {}",
            error_banner(&c).await
        );
    }
    assert!(!work.join("calibrations").exists() && !work.join("../vision.toml").exists());
    type_into(&c, "vision-path", "vision.toml").await;
    act(&c, "#btn-vision-save").await;
    assert_eq!(error_banner(&c).await, "");
    let saved = marineblue::vision::calibration::VisionCalibration::load(&work.join("vision.toml"))
        .expect("the saved vision calibration loads");
    assert_eq!(
        saved.domains.len(),
        5,
        "four board classes and the clicked other"
    );

    // Robot calibration.
    click(&c, "button.tab[data-tab=robot-tab]").await;
    let jog = "button.jog[data-servo=\"2\"][data-delta=\"5\"]";
    act(&c, jog).await;
    assert!(
        error_banner(&c).await.contains("Clear the board"),
        "jogging over a set-up board is refused"
    );
    act(&c, "#btn-robot-clear").await;
    wait_for(
        &c,
        "state.stage === 'bench' && document.querySelectorAll('#board .piece').length === 0",
        "the cleared board",
        30,
    )
    .await;
    let u0 = servo_units(&c, 2).await;
    act(&c, jog).await;
    wait_for(
        &c,
        &format!("state.arm.servos[1].units === {}", u0 + 5),
        "servo 2 jogged by +5",
        30,
    )
    .await;
    assert_eq!(servo_units(&c, 2).await, u0 + 5);
    // The teach keys: w jogs servo 2 up by the fine step, Shift+s down by the coarse one.
    let keys = KeyActions::new("keys".into())
        .then(KeyAction::Down { value: 'w' })
        .then(KeyAction::Up { value: 'w' });
    c.perform_actions(keys).await.expect("key presses");
    wait_for(
        &c,
        &format!("state.arm.servos[1].units === {}", u0 + 10),
        "servo 2 jogged by the w key",
        30,
    )
    .await;
    act(&c, "#btn-robot-save").await;
    assert!(error_banner(&c)
        .await
        .contains("measure the segment lengths first"));
    act(&c, "#btn-robot-lengths").await;
    act(&c, "#btn-robot-maps").await;
    wait_for(&c, "state.robot.maps_measured", "the angle maps", 60).await;
    act(&c, "#btn-robot-save").await;
    assert!(
        error_banner(&c)
            .await
            .contains("record the corner squares a1, h1, h8, a8 first"),
        "save without corners: {}",
        error_banner(&c).await
    );
    for k in 0..4 {
        act(&c, &format!("button.go-near[data-corner=\"{k}\"]")).await;
        act(&c, &format!("button.record[data-corner=\"{k}\"]")).await;
        wait_for(
            &c,
            &format!("state.robot.corners[{k}].units"),
            "the recorded corner",
            30,
        )
        .await;
    }
    // A coarse jog far past servo 1's limit is refused and the arm stays.
    let before = servo_units(&c, 3).await;
    for _ in 0..60 {
        act(&c, "button.jog[data-servo=\"3\"][data-delta=\"50\"]").await;
        if !error_banner(&c).await.is_empty() {
            break;
        }
    }
    assert!(
        error_banner(&c).await.contains("past its limits"),
        "{}",
        error_banner(&c).await
    );
    let after = servo_units(&c, 3).await;
    assert!(
        after <= 1400 && after > before,
        "servo 3 went from {before} to {after}"
    );
    act(&c, "#btn-grip-open").await;
    act(&c, "#btn-grip-close").await;
    act(&c, "#btn-park").await;
    act(&c, "#btn-robot-compute").await;
    assert_eq!(error_banner(&c).await, "");
    wait_for(
        &c,
        "document.querySelectorAll('#reach .cell.ok').length === 64",
        "64 reachable squares",
        30,
    )
    .await;
    screenshot(&c, &shots, "03-robot-calibration.png").await;
    type_into(&c, "robot-path", "robot.toml").await;
    act(&c, "#btn-robot-save").await;
    assert_eq!(error_banner(&c).await, "");
    marineblue::robot::calibration::RobotCalibration::load(&work.join("robot.toml"))
        .expect("the saved robot calibration loads");

    // A new game with both new calibrations: the human's move, then the robot's.
    act(&c, "#btn-new").await;
    wait_for(
        &c,
        "state.stage === 'game' && document.querySelectorAll('#board .piece').length === 32",
        "pieces set up",
        60,
    )
    .await;
    act(&c, "#btn-step").await;
    wait_for(
        &c,
        "document.querySelectorAll('#moves li').length === 1",
        "the human's move",
        120,
    )
    .await;
    act(&c, "#btn-step").await;
    wait_for(
        &c,
        "document.querySelectorAll('#moves li').length === 2",
        "the robot's move",
        120,
    )
    .await;
    let game = c
        .execute("return state.game;", vec![])
        .await
        .expect("game state");
    assert_eq!(game["moves"][1]["by"], json!("robot"));
    let faults = c
        .execute(
            "return state.events.filter(e => e.level === 'fault').map(e => e.message);",
            vec![],
        )
        .await
        .expect("page script");
    assert_eq!(
        faults,
        json!([]),
        "the game with the clicked calibration had faults"
    );
    let placed = game["moves"][1]["placement_error_mm"]
        .as_f64()
        .expect("placement measured");
    assert!(
        placed < 5.0,
        "the robot placed its piece {placed} mm off centre"
    );
    assert!(game["last_move"]["to"].is_string());
    let highlighted = c
        .execute(
            &format!(
                "return document.querySelector('#board rect[data-square=\"{}\"]').getAttribute('fill');",
                game["last_move"]["to"].as_str().unwrap_or_default()
            ),
            vec![],
        )
        .await
        .expect("page script");
    assert!(
        highlighted == json!("#cdd26a") || highlighted == json!("#aaa23a"),
        "last move highlighted: {highlighted}"
    );
    assert_eq!(error_banner(&c).await, "");
    screenshot(&c, &shots, "04-game.png").await;
}

/// The workbench without a browser: bad actions are refused with messages
/// that say what to do, and nothing is changed by them.
#[test]
fn the_workbench_refuses_bad_actions_with_what_to_do() {
    use marineblue::gui::workbench::{Action, Workbench, WorkbenchConfig};
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("workbench-test");
    let scene = crate::support::default_scene();
    let mut wb = Workbench::new(WorkbenchConfig {
        seed: scene.seed,
        scene,
        scene_path: "scenes/marineblue.toml".into(),
        out: out.clone(),
        vision: None,
        robot: None,
        allowed: Default::default(),
        real: None,
    })
    .expect("the workbench starts");
    let refused = |wb: &mut Workbench, a: Action| wb.act(a).expect_err("refused");
    assert!(refused(&mut wb, Action::VisionRecompute).contains("take a calibration frame first"));
    assert!(refused(&mut wb, Action::RobotJog { servo: 1, delta: 5 }).contains("Clear the board"));
    assert!(refused(
        &mut wb,
        Action::NewGame {
            robot_engine: "builtin".into(),
            robot_color: "green".into(),
            human: None,
        }
    )
    .contains("expected white or black"));
    wb.act(Action::VisionFrame).expect("a calibration frame");
    assert!(refused(
        &mut wb,
        Action::VisionSample {
            class: marineblue::vision::classify::Class::Other,
            x: 10_000,
            y: 3
        }
    )
    .contains("outside the 640×480 frame"));
    assert!(
        refused(&mut wb, Action::VisionRecompute).contains("click on at least one light square")
    );
    assert!(refused(
        &mut wb,
        Action::VisionSave {
            name: "x.toml".into()
        }
    )
    .contains("recompute"));
    wb.act(Action::RobotClearBoard).expect("board cleared");
    assert!(refused(&mut wb, Action::Step).contains("start a new game first"));
    assert!(refused(&mut wb, Action::RobotJog { servo: 9, delta: 5 }).contains("servos 1 to 5"));
    assert!(refused(
        &mut wb,
        Action::RobotJog {
            servo: 2,
            delta: 100_000
        }
    )
    .contains("past its limits"));
    assert!(refused(&mut wb, Action::RobotGoNear { corner: 7 }).contains("expected 0 to 3"));
    wb.act(Action::RobotMeasureLengths).expect("lengths");
    wb.act(Action::RobotMeasureMaps).expect("maps");
    wb.act(Action::RobotRecordCorner { corner: 0 })
        .expect("a1 recorded");
    assert!(refused(
        &mut wb,
        Action::RobotSave {
            name: "r.toml".into()
        }
    )
    .contains("record the corner squares h1, h8, a8 first"));
    assert!(!out.join("r.toml").exists(), "nothing saved");
    // Saves only under plain names in the out folder; engines and PGN files
    // only from the lists given on the command line.
    for bad in [
        "../r.toml",
        "/tmp/r.toml",
        "sub/r.toml",
        ".toml",
        "r.txt",
        "",
    ] {
        assert!(
            refused(&mut wb, Action::RobotSave { name: bad.into() }).contains("plain file name"),
            "{bad:?}"
        );
    }
    for (engine, human) in [
        ("uci:/bin/sh", None),
        ("cecp:/usr/bin/env", None),
        ("builtin", Some("engine:uci:/bin/sh")),
        ("builtin", Some("pgn:/etc/passwd")),
    ] {
        let e = refused(
            &mut wb,
            Action::NewGame {
                robot_engine: engine.into(),
                robot_color: "black".into(),
                human: human.map(str::to_string),
            },
        );
        assert!(e.contains("is not allowed") && e.contains("-allow"), "{e}");
    }
    // The actions JSON the page sends parses; a wrong one names the problem.
    let a: Action =
        serde_json::from_str(r#"{"action":"robot-jog","servo":2,"delta":-5}"#).expect("parses");
    assert_eq!(
        a,
        Action::RobotJog {
            servo: 2,
            delta: -5
        }
    );
    let e = serde_json::from_str::<Action>(r#"{"action":"robot-jog","servo":2}"#)
        .expect_err("incomplete");
    assert!(e.to_string().contains("delta"), "{e}");
}

/// One raw HTTP/1.1 request to the GUI (headers as given, nothing added):
/// the status code and the body.
fn raw_http(port: u16, request: &str) -> (u16, String) {
    use std::io::{Read, Write};
    let mut s = TcpStream::connect(("127.0.0.1", port)).expect("the GUI listens");
    s.set_read_timeout(Some(Duration::from_secs(30)))
        .expect("timeout");
    s.write_all(request.as_bytes()).expect("request sent");
    let mut answer = String::new();
    let _ = s.read_to_string(&mut answer);
    let status = answer
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = answer
        .split_once("\r\n\r\n")
        .map_or("", |(_, b)| b)
        .to_string();
    (status, body)
}

fn post_action(
    port: u16,
    host: &str,
    extra: &str,
    content_type: &str,
    body: &str,
) -> (u16, String) {
    raw_http(
        port,
        &format!(
            "POST /api/action HTTP/1.1\r\nHost: {host}\r\n{extra}Content-Type: {content_type}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
            body.len()
        ),
    )
}

fn page_state(port: u16) -> Value {
    let (status, body) = raw_http(
        port,
        &format!("GET /api/state HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"),
    );
    assert_eq!(status, 200, "{body}");
    serde_json::from_str(&body).expect("the state is JSON")
}

/// Serves `page` to every request on a free port of 127.0.0.1 (another
/// origin than the GUI's) until the test process ends.
fn serve_page(page: String) -> u16 {
    use std::io::{Read, Write};
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("a port");
    let port = listener.local_addr().expect("its address").port();
    std::thread::spawn(move || {
        for mut s in listener.incoming().map_while(Result::ok).take(50) {
            let mut buf = [0u8; 4096];
            let _ = s.read(&mut buf);
            let _ = write!(
                s,
                "HTTP/1.1 200 OK\r\nContent-Type: text/html\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{page}",
                page.len()
            );
        }
    });
    port
}

/// Another web page the user visits (another origin) tries to drive the
/// GUI: a form post, a no-cors fetch with a text body, a JSON fetch (which
/// needs a CORS preflight). All are refused and nothing changes: no frame
/// taken, no file written, no event. Raw requests with a foreign Host
/// (DNS rebinding) or a non-JSON body are refused too; the page's own
/// request is served.
#[test]
fn other_web_pages_cannot_drive_the_gui() {
    if !program(CHROMIUM, "chromium") || !program(CHROMEDRIVER, "chromium-driver") {
        return;
    }
    let work = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gui-cross-origin");
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).expect("work dir");
    let (_gui, url) = start_gui(&work);
    let port: u16 = url
        .trim_end_matches('/')
        .rsplit(':')
        .next()
        .and_then(|p| p.parse().ok())
        .expect("a port in the URL");
    let gui = format!("http://127.0.0.1:{port}");
    let events_before = page_state(port)["events"].as_array().map_or(0, Vec::len);

    // Raw requests as a rebinding page or a careless script would send them.
    let frame = r#"{"action":"vision-frame"}"#;
    let host = format!("127.0.0.1:{port}");
    for (h, extra, ct, what) in [
        ("evil.example", "", "application/json", "a foreign Host"),
        (
            &format!("evil.example:{port}")[..],
            "",
            "application/json",
            "a foreign Host with the port",
        ),
        (
            &host[..],
            "Origin: http://evil.example\r\n",
            "application/json",
            "a foreign Origin",
        ),
        (&host[..], "", "text/plain", "a text body"),
        (
            &host[..],
            "",
            "application/x-www-form-urlencoded",
            "a form body",
        ),
        (
            &host[..],
            "Sec-Fetch-Site: cross-site\r\n",
            "application/json",
            "a cross-site fetch",
        ),
    ] {
        let (status, body) = post_action(port, h, extra, ct, frame);
        assert!(
            status == 403 || status == 415,
            "{what}: refused, got {status} {body}"
        );
        assert!(body.contains("\"ok\":false"), "{what}: {body}");
    }
    assert_eq!(page_state(port)["vision"]["has_frame"], json!(false));

    let evil = format!(
        r#"<!doctype html><html><body>
<form id="f" method="POST" action="{gui}/api/action" enctype="text/plain" target="sink">
<input name='{{"action":"vision-frame","x":"' value='"}}'></form>
<iframe name="sink"></iframe>
<script>
window.results = [];
async function go() {{
  const send = async (label, opts) => {{
    try {{ const r = await fetch("{gui}/api/action", opts); results.push(label + ": " + r.type + " " + r.status); }}
    catch (e) {{ results.push(label + ": failed"); }}
  }};
  for (const a of ['{{"action":"vision-frame"}}', '{{"action":"vision-auto"}}', '{{"action":"vision-save","name":"pwned.toml"}}',
                   '{{"action":"new-game","robot_engine":"uci:/bin/sh","robot_color":"black"}}']) {{
    await send("no-cors text", {{method: "POST", mode: "no-cors", headers: {{"Content-Type": "text/plain"}}, body: a}});
    await send("cors json", {{method: "POST", headers: {{"Content-Type": "application/json"}}, body: a}});
  }}
  document.getElementById("f").submit();
  await new Promise((r) => setTimeout(r, 1000));
  window.done = true;
}}
go();
</script></body></html>"#
    );
    let evil_port = serve_page(evil);
    let (_driver, driver_url) = start_chromedriver();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("a runtime");
    let results = rt.block_on(async {
        let c = browser(&driver_url, &work.join("chromium-profile")).await;
        let visit = async {
            c.goto(&format!("http://127.0.0.1:{evil_port}/"))
                .await
                .expect("the other page loads");
            wait_for(&c, "window.done === true", "the other page's attempts", 60).await;
            c.execute("return window.results;", vec![])
                .await
                .expect("results")
        };
        let r = tokio::time::timeout(Duration::from_secs(120), visit).await;
        let _ = c.close().await;
        r.expect("the visit ends")
    });
    eprintln!("the other page saw: {results}");
    // The JSON fetch dies at the preflight; the no-cors ones are opaque.
    for r in results.as_array().expect("a list") {
        let r = r.as_str().unwrap_or_default();
        assert!(
            r.ends_with(": failed") || r.ends_with("opaque 0"),
            "the other page learnt nothing: {r}"
        );
    }
    let state = page_state(port);
    assert_eq!(
        state["vision"]["has_frame"],
        json!(false),
        "no calibration frame taken"
    );
    assert_eq!(
        state["game"]["robot_engine"],
        json!("builtin"),
        "no new game"
    );
    assert_eq!(
        state["events"].as_array().map_or(0, Vec::len),
        events_before,
        "no action reached the workbench"
    );
    assert!(!work.join("pwned.toml").exists(), "nothing written");
    let log = std::fs::read_to_string(work.join("gui-stderr.log")).unwrap_or_default();
    let refusals = log.lines().filter(|l| l.contains("refused")).count();
    assert!(
        refusals >= 6 + 9,
        "every attempt refused and logged ({refusals}):\n{log}"
    );

    // The page's own request is served.
    let (status, body) = post_action(
        port,
        &host,
        &format!("Origin: {gui}\r\n"),
        "application/json",
        frame,
    );
    assert_eq!(status, 200, "{body}");
    assert_eq!(page_state(port)["vision"]["has_frame"], json!(true));
}

/// The GUI on a real table (a `dir:` camera of recorded frames, a
/// `record:` port) with the person playing through the page: what the loop
/// says appears on the page; the promotion question is answered from the
/// page straight to the waiting game; the twin's bench is refused.
#[test]
fn the_gui_on_a_real_table_talks_to_the_person_through_the_page() {
    use marineblue::gui::workbench::{Action, RealTable, Workbench, WorkbenchConfig};
    use marineblue::hw::{camera::CameraSpec, port::PortSpec};
    use shakmaty::Position;
    if !crate::support::graphics_adapter() {
        return;
    }
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gui-real-table");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scene = crate::support::default_scene();
    let mut pos = shakmaty::Chess::default();
    let start = pos.clone();
    let e4 = shakmaty::uci::UciMove::from_ascii(b"e2e4")
        .unwrap()
        .to_move(&pos)
        .unwrap();
    pos.play_unchecked(e4);
    // The first frame is the page's first look; then the person's move
    // (read twice) and the safety look; then the robot's move.
    let frames = crate::support::recorded_frames(&dir, &[start, pos], &[0, 1, 1, 1]);
    let mut wb = Workbench::new(WorkbenchConfig {
        seed: scene.seed,
        scene: scene.clone(),
        scene_path: "scenes/marineblue.toml".into(),
        out: dir.join("out"),
        vision: Some(marineblue::rig::calibrate_vision(&scene, 1).unwrap()),
        robot: Some(marineblue::rig::calibrate_robot(&scene, 1).unwrap()),
        allowed: Default::default(),
        real: Some(RealTable {
            camera: CameraSpec::Dir(frames),
            port: PortSpec::Record(dir.join("commands.txt")),
        }),
    })
    .expect("the workbench starts on a real table");
    wb.act(Action::Step).expect("the person's ply");
    let live = wb.live();
    let state = serde_json::to_value(live.lock().unwrap().state()).unwrap();
    let said = state["desk"]["said"].to_string();
    assert!(
        said.contains("Your move.") && said.contains("I saw e4."),
        "{said}"
    );
    assert_eq!(state["game"]["moves"][0]["detected_uci"], "e2e4", "{state}");
    assert_eq!(state["game"]["white"], "person", "the person plays White");
    let e = wb.act(Action::RobotClearBoard).expect_err("no twin bench");
    assert!(e.contains("calibrate robot --port"), "{e}");
    // No question waiting: an answer is refused.
    let e = live
        .lock()
        .unwrap()
        .answer_promotion('n')
        .expect_err("nothing asked");
    assert!(e.contains("no question"), "{e}");
}

/// "Which piece?" through the page: the question appears, the page's
/// answer reaches the waiting game; no answer in time means a queen.
#[test]
fn the_promotion_question_is_answered_from_the_page() {
    use marineblue::game::seams::Opponent;
    use marineblue::gui::person::GuiPerson;
    let scene = crate::support::default_scene();
    let Ok(wb) =
        marineblue::gui::workbench::Workbench::new(marineblue::gui::workbench::WorkbenchConfig {
            seed: scene.seed,
            scene: scene.clone(),
            scene_path: "scenes/marineblue.toml".into(),
            out: PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gui-promotion"),
            vision: None,
            robot: None,
            allowed: Default::default(),
            real: None,
        })
    else {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI needs a graphics adapter"
        );
        return;
    };
    let live = wb.live();
    let mut person = GuiPerson::new(live.clone());
    let page = {
        let live = live.clone();
        std::thread::spawn(move || {
            let t0 = Instant::now();
            loop {
                let asked = live
                    .lock()
                    .unwrap()
                    .state()
                    .map(|s| s.desk.question.is_some());
                if asked == Some(true) || t0.elapsed() > Duration::from_secs(10) {
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            live.lock().unwrap().answer_promotion('n')
        })
    };
    let got = person.promotion(shakmaty::Square::E8, 20.0);
    assert_eq!(page.join().unwrap(), Ok("Knight it is".into()));
    assert_eq!(got, Some(shakmaty::Role::Knight));
    let t0 = Instant::now();
    assert_eq!(
        person.promotion(shakmaty::Square::E8, 0.3),
        None,
        "no answer: the loop takes a queen"
    );
    assert!(t0.elapsed() < Duration::from_secs(2));
}
