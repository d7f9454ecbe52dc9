//! Helpers shared by the integration tests.

use std::path::PathBuf;

use marineblue::scene::Scene;
use marineblue::sim::World;

pub fn repo_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Runs the `marineblue` binary in the repository, standard input closed.
pub fn marineblue(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_marineblue"))
        .args(args)
        .current_dir(repo_path(""))
        .stdin(std::process::Stdio::null())
        .output()
        .expect("binary runs")
}

pub fn default_scene() -> Scene {
    Scene::load(&repo_path("scenes/marineblue.toml")).expect("default scene loads")
}

pub fn shipped_scenes() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(repo_path("scenes"))
        .expect("scenes/ exists")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

pub use marineblue::sim::scripted::{gripper_units_for_opening, move_to, vertical};

/// As [`move_to`], panicking with the target when unreachable.
pub fn arm_to(world: &mut World, p_board: [f64; 2], z_mm: f64, gripper_units: f64) {
    move_to(world, p_board, z_mm, gripper_units).unwrap_or_else(|e| panic!("{e}"));
}

/// As [`vertical`], panicking when unreachable.
pub fn arm_vertical(world: &mut World, p_board: [f64; 2], z0: f64, z1: f64, gripper_units: f64) {
    vertical(world, p_board, z0, z1, gripper_units).unwrap_or_else(|e| panic!("{e}"));
}

/// The real program, or a loud skip (a failure under CI) when it is missing.
pub fn program(path: &str, package: &str) -> bool {
    if std::path::Path::new(path).exists() {
        return true;
    }
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "CI needs {path} (Debian package {package})"
    );
    eprintln!("\n*** SKIPPING: {path} is missing (apt-get install {package}) ***\n");
    false
}

/// Whether wgpu finds a graphics adapter (a GPU or Mesa's software
/// rasterizers); a loud skip when not, a failure under CI. Tests that need
/// the camera ask this first and then treat any failure as a failure.
pub fn graphics_adapter() -> bool {
    static FOUND: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    let found = FOUND.get_or_init(|| {
        marineblue::render::Camera::new(&default_scene(), 1)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
    match found {
        Ok(()) => true,
        Err(e) => {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "CI needs a graphics adapter: {e}"
            );
            eprintln!("\n*** SKIPPING: no graphics adapter ({e}; apt-get install mesa-vulkan-drivers libvulkan1) ***\n");
            false
        }
    }
}

/// Frames of these positions rendered by `marineblue render` (another
/// process), copied into `dir/frames/` in the order `sequence` gives (as
/// a camera would deliver them); returns that folder.
pub fn recorded_frames(
    dir: &std::path::Path,
    positions: &[shakmaty::Chess],
    sequence: &[usize],
) -> PathBuf {
    let frames = dir.join("frames");
    let _ = std::fs::remove_dir_all(&frames);
    std::fs::create_dir_all(&frames).unwrap();
    let rendered: Vec<PathBuf> = positions
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let fen =
                shakmaty::fen::Fen::from_position(p, shakmaty::EnPassantMode::Legal).to_string();
            let out = dir.join(format!("position-{k}.png"));
            let r = std::process::Command::new(env!("CARGO_BIN_EXE_marineblue"))
                .args([
                    "render",
                    "--fen",
                    &fen,
                    "--seed",
                    &(k + 2).to_string(),
                    "--out",
                ])
                .arg(&out)
                .current_dir(repo_path(""))
                .output()
                .unwrap();
            assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
            out
        })
        .collect();
    for (i, k) in sequence.iter().enumerate() {
        std::fs::copy(&rendered[*k], frames.join(format!("{i:03}.png"))).unwrap();
    }
    frames
}

/// How many values of two images of the same size lie more than `levels`
/// apart.
pub fn values_apart(a: &image::RgbImage, b: &image::RgbImage, levels: u8) -> usize {
    a.as_raw()
        .iter()
        .zip(b.as_raw())
        .filter(|(p, q)| p.abs_diff(**q) > levels)
        .count()
}
