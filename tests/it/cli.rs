//! The binary's contract for scene files: exit codes and messages.

use std::process::Command;

use crate::support::*;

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

fn out_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("marineblue-it-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn render_calibrate_and_read_a_move_through_the_cli() {
    if !graphics_adapter() {
        return;
    }
    let d = out_dir("vision-cli");
    let cal = d.join("vision.toml");
    let frame = d.join("after.png");
    let fen_after = "rnbqkbnr/pppp1ppp/8/4p3/4P3/8/PPPP1PPP/RNBQKBNR w KQkq e6 0 2";
    let r = marineblue(&[
        "render",
        "--fen",
        fen_after,
        "--out",
        frame.to_str().unwrap(),
    ]);
    assert!(
        r.status.success(),
        "render: {}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let c = marineblue(&["calibrate", "vision", "--out", cal.to_str().unwrap()]);
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    let v = marineblue(&[
        "vision",
        frame.to_str().unwrap(),
        "--calibration",
        cal.to_str().unwrap(),
        "--previous",
        "rnbqkbnr/pppppppp/8/8/4P3/8/PPPP1PPP/RNBQKBNR b KQkq - 0 1",
        "--overlay",
        d.join("overlay").to_str().unwrap(),
        "--json",
    ]);
    assert!(v.status.success(), "{}", String::from_utf8_lossy(&v.stderr));
    let j: serde_json::Value = serde_json::from_slice(&v.stdout).unwrap();
    assert_eq!(j["move"], "e7e5");
    assert_eq!(
        j["board"],
        "rnbqkbnr/pppp1ppp/8/4p3/4P3/8/PPPP1PPP/RNBQKBNR"
    );
    assert_eq!(j["occupancy"][1], "DDDD.DDD");
    assert_eq!(j["occupancy"][4], "....L...");
    // Every piece of the position shown, located within its square (they
    // stand on their centres in a rendered set-up: within a millimetre).
    let pieces = j["pieces"].as_array().expect("pieces located");
    assert_eq!(pieces.len(), 32);
    let e5 = pieces.iter().find(|p| p["square"] == "e5").expect("e5");
    let off: Vec<f64> = e5["offset_mm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(off[0].hypot(off[1]) < 1.0, "e5 at {off:?}");
    assert!(d.join("overlay/classes.png").exists() && d.join("overlay/grid.png").exists());
}

#[test]
fn the_renderer_is_chosen_by_name_and_a_wrong_name_is_refused() {
    if !graphics_adapter() {
        return;
    }
    let d = out_dir("renderer");
    let render = |choice: &str, name: &str| {
        let out = d.join(name);
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_marineblue"))
            .args(["render", "--out", out.to_str().unwrap()])
            .env("MARINEBLUE_RENDERER", choice)
            .current_dir(repo_path(""))
            .stdin(std::process::Stdio::null())
            .output()
            .expect("binary runs");
        (o, out)
    };
    let (device, a) = render("device", "device.png");
    let (processor, b) = render("processor", "processor.png");
    for o in [&device, &processor] {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (a, b) = (
        image::open(a).unwrap().to_rgb8(),
        image::open(b).unwrap().to_rgb8(),
    );
    let far_off = values_apart(&a, &b, 2);
    assert!(
        far_off * 5_000 <= a.as_raw().len(),
        "{far_off} values differ by more than 2 levels"
    );
    let (bad, _) = render("gpu", "bad.png");
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("MARINEBLUE_RENDERER=\"gpu\"")
            && err.contains("`device`")
            && !err.contains("panicked"),
        "{err}"
    );
}

#[test]
fn vision_bad_input_is_named_not_panicked() {
    if !graphics_adapter() {
        return;
    }
    let d = out_dir("vision-bad");
    let junk = d.join("junk.png");
    std::fs::write(&junk, b"not a png").unwrap();
    let grey = d.join("grey.png");
    image::RgbImage::from_pixel(640, 480, image::Rgb([120, 120, 120]))
        .save(&grey)
        .unwrap();
    let small = d.join("small.png");
    image::RgbImage::from_pixel(320, 240, image::Rgb([120, 120, 120]))
        .save(&small)
        .unwrap();
    let bad_cal = d.join("bad.toml");
    std::fs::write(
        &bad_cal,
        "resolution = [640, 480]\nframe_ratio = \"wide\"\n",
    )
    .unwrap();
    let good_cal = d.join("good.toml");
    let c = marineblue(&["calibrate", "vision", "--out", good_cal.to_str().unwrap()]);
    assert!(
        c.status.success(),
        "calibrate: {}",
        String::from_utf8_lossy(&c.stderr)
    );
    let cases: [(&std::path::Path, &std::path::Path, &str); 4] = [
        (&junk, &good_cal, "junk.png"),
        (&grey, &good_cal, "no board"),
        (&small, &good_cal, "recalibrate"),
        (&grey, &bad_cal, "bad.toml"),
    ];
    for (frame, cal, needle) in cases {
        let out = marineblue(&[
            "vision",
            frame.to_str().unwrap(),
            "--calibration",
            cal.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{needle}: should fail");
        assert!(
            err.contains(needle) && !err.contains("panicked"),
            "{needle}: {err}"
        );
    }
    let missing = marineblue(&[
        "vision",
        grey.to_str().unwrap(),
        "--calibration",
        "/nonexistent/cal.toml",
    ]);
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/cal.toml"));
}

/// Hostile numbers in a scene: each is refused within seconds by
/// `scene check`, naming the field (and `play` refuses the same scene).
#[test]
fn hostile_scene_numbers_are_refused_naming_the_field() {
    let base = std::fs::read_to_string(repo_path("scenes/marineblue.toml")).unwrap();
    let cases: [(&str, &str, &str, &str); 9] = [
        (
            "nan-camera",
            "position_mm = [120.0, 120.0, 1000.0]",
            "position_mm = [nan, 120.0, 1000.0]",
            "camera.position_mm[0]",
        ),
        (
            "nan-light",
            "color = [1.0, 1.0, 1.0]",
            "color = [1.0, nan, 1.0]",
            "lights.color[1]",
        ),
        (
            "negative-light",
            "color = [1.0, 1.0, 1.0]",
            "color = [1.0, -1.0, 1.0]",
            "lights.color[1]",
        ),
        (
            "inf-table",
            "table_half_size_mm = [",
            "table_half_size_mm = [inf, ",
            "board.table_half_size_mm",
        ),
        (
            "resolution-3",
            "resolution = [640, 480]",
            "resolution = [640, 480, 3]",
            "camera.resolution",
        ),
        (
            "p0pos-overflow",
            "deadband_units = 8.0\nbacklash_deg = 0.5\n",
            "deadband_units = 8.0\nbacklash_deg = 0.5\np0pos = 2147483647\n",
            "arm.servos[0]",
        ),
        (
            "gripper-rate-0",
            "opening_mm_per_deg = -0.25",
            "opening_mm_per_deg = 0.0",
            "arm.gripper.opening_mm_per_deg",
        ),
        (
            "huge-graveyard",
            "rows = 6, columns = 3 }",
            "rows = 65536, columns = 65536 }",
            "graveyard.white",
        ),
        (
            "long-graveyard",
            "rows = 6, columns = 3 }",
            "rows = 20000, columns = 20 }",
            "graveyard.white",
        ),
    ];
    for (name, from, to, field) in cases {
        assert!(
            base.contains(from),
            "{name}: the default scene has {from:?}"
        );
        let p = temp_scene(&format!("{name}.toml"), &base.replacen(from, to, 1));
        let t0 = std::time::Instant::now();
        let out = marineblue(&["scene", "check", p.to_str().unwrap(), "--json"]);
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(10),
            "{name}: {:?}",
            t0.elapsed()
        );
        assert!(!out.status.success(), "{name}: refused");
        let v: serde_json::Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| panic!("{name}: {e}: {}", String::from_utf8_lossy(&out.stdout)));
        let errors = v["errors"].to_string();
        assert!(errors.contains(field), "{name}: names {field}: {errors}");
        let play = marineblue(&[
            "play",
            "--scene",
            p.to_str().unwrap(),
            "--max-plies",
            "1",
            "--out",
            "/dev/null/x",
        ]);
        assert!(!play.status.success(), "{name}: play refuses it");
        let err = String::from_utf8_lossy(&play.stderr);
        assert!(
            err.contains(name) && !err.contains("panicked"),
            "{name}: {err}"
        );
    }
}

/// Calibration files with values that load but would fail later: refused
/// on load, naming the field.
#[test]
fn hostile_calibration_values_are_refused_on_load_naming_the_field() {
    use marineblue::robot::calibration::RobotCalibration;
    use marineblue::vision::calibration::VisionCalibration;
    let dir = std::env::temp_dir().join(format!("marineblue-it-{}-cal", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let edit = |file: &str, text: &str, f: &dyn Fn(&mut toml::Table)| {
        let mut t: toml::Table = toml::from_str(text).unwrap();
        f(&mut t);
        let p = dir.join(file);
        std::fs::write(&p, toml::to_string(&t).unwrap()).unwrap();
        p
    };
    let scene = default_scene();
    let robot = marineblue::rig::calibrate_robot(&scene, 1).expect("robot calibration");
    let good = dir.join("robot.toml");
    robot.save(&good).unwrap();
    let text = std::fs::read_to_string(&good).unwrap();
    RobotCalibration::load(&good).expect("the good one loads");
    type Edit = Box<dyn Fn(&mut toml::Table)>;
    let robot_cases: Vec<(&str, Edit)> = vec![
        (
            "min_units[1]",
            Box::new(|t| t["min_units"].as_array_mut().unwrap()[1] = (-5000).into()),
        ),
        (
            "park_units[0]",
            Box::new(|t| t["park_units"].as_array_mut().unwrap()[0] = 5000.into()),
        ),
        (
            "plane_height_mm",
            Box::new(|t| t["plane_height_mm"] = (-3.0).into()),
        ),
        (
            "corners_mm[2]",
            Box::new(|t| {
                t["corners_mm"].as_array_mut().unwrap()[2] =
                    toml::Value::Array(vec![1e9.into(), 0.0.into()])
            }),
        ),
    ];
    for (field, f) in robot_cases {
        let p = edit("bad-robot.toml", &text, &*f);
        let e = RobotCalibration::load(&p).expect_err(field).to_string();
        assert!(
            e.contains(field) && e.contains("bad-robot.toml"),
            "{field}: {e}"
        );
    }
    if !graphics_adapter() {
        return;
    }
    let vision = marineblue::rig::calibrate_vision(&scene, 1).expect("vision calibration");
    let good = dir.join("vision.toml");
    vision.save(&good).unwrap();
    let text = std::fs::read_to_string(&good).unwrap();
    VisionCalibration::load(&good).expect("the good one loads");
    let vision_cases: Vec<(&str, Edit)> = vec![
        (
            "occluded_square_share",
            Box::new(|t| t["occluded_square_share"] = (-0.5).into()),
        ),
        (
            "debounce_frames",
            Box::new(|t| t["debounce_frames"] = 1_000_000_000_000_000_000i64.into()),
        ),
        ("max_distance", Box::new(|t| t["max_distance"] = 0.0.into())),
        (
            "classes swapped",
            Box::new(|t| {
                let d = t["domains"].as_array_mut().unwrap();
                let (a, b) = (d[0]["class"].clone(), d[1]["class"].clone());
                d[0]["class"] = b;
                d[1]["class"] = a;
            }),
        ),
        (
            "inv_cov",
            Box::new(|t| {
                t["domains"].as_array_mut().unwrap()[0]["inv_cov"]
                    .as_array_mut()
                    .unwrap()[0] = (-1.0).into();
            }),
        ),
    ];
    for (field, f) in vision_cases {
        let p = edit("bad-vision.toml", &text, &*f);
        let e = VisionCalibration::load(&p).expect_err(field).to_string();
        assert!(
            e.contains(field) && e.contains("bad-vision.toml"),
            "{field}: {e}"
        );
    }
}

/// `bench` with a workload that cannot run fails loudly: exit ≠ 0, each
/// failed workload named, no figures printed as if measured.
#[test]
fn bench_fails_loudly_when_a_workload_fails() {
    let out = Command::new(env!("CARGO_BIN_EXE_marineblue"))
        .args(["bench", "--json"])
        .env("WGPU_ADAPTER_NAME", "no-such-adapter")
        .current_dir(repo_path(""))
        .output()
        .expect("binary runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    for w in ["render:", "vision:", "game:", "no-such-adapter"] {
        assert!(err.contains(w), "names {w}: {err}");
    }
    assert!(
        out.stdout.is_empty(),
        "no report: {}",
        String::from_utf8_lossy(&out.stdout)
    );
}
