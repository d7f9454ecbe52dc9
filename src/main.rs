//! `marineblue`: the command-line front of the twin. Parses flags into a
//! validated configuration and calls the library; nothing else lives here.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};
use marineblue::scene::{Scene, SceneError};

#[derive(Parser)]
#[command(
    name = "marineblue",
    version,
    about = "Digital twin of the MarineBlue chess robot"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Play a game in the twin (not built yet).
    Play {
        #[arg(long, default_value = marineblue::scene::DEFAULT_SCENE_PATH)]
        scene: PathBuf,
    },
    /// Scene files.
    Scene {
        #[command(subcommand)]
        command: SceneCommand,
    },
    /// Benchmark figures.
    Bench {
        #[arg(long, default_value = marineblue::scene::DEFAULT_SCENE_PATH)]
        scene: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum SceneCommand {
    /// Load and validate a scene file.
    Check {
        /// Scene file (default: scenes/marineblue.toml).
        path: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// Loads a scene; the built-in default when the default path is absent.
fn load_scene(path: &Path) -> Result<Scene, SceneError> {
    if path == Path::new(marineblue::scene::DEFAULT_SCENE_PATH) && !path.exists() {
        return Ok(Scene::default_scene());
    }
    Scene::load(path)
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Play { scene } => {
            let _scene = load_scene(&scene)?;
            eprintln!(
                "marineblue play: the game loop is not built yet (issues: camera, vision, robot control, engines, game).\n\
                 What works now: `marineblue scene check`, `marineblue bench`."
            );
            Ok(ExitCode::from(3))
        }
        Command::Scene {
            command: SceneCommand::Check { path, json },
        } => {
            let path = path.unwrap_or_else(|| PathBuf::from(marineblue::scene::DEFAULT_SCENE_PATH));
            let report = marineblue::scene::check(&path);
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else if report.ok {
                println!("{}: ok", path.display());
            } else {
                for e in &report.errors {
                    eprintln!("{e}");
                }
            }
            Ok(if report.ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
        Command::Bench { scene, json } => {
            let scene = load_scene(&scene)?;
            let report = marineblue::bench::run(&scene)
                .map_err(anyhow::Error::msg)
                .context("benchmark failed")?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!(
                    "physics_realtime_factor  {:.1}",
                    report.physics_realtime_factor
                );
                println!("physics_us_per_step      {:.1}", report.physics_us_per_step);
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
