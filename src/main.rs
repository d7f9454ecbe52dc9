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
    /// Render one overhead-camera frame of a position.
    Render {
        #[arg(long, default_value = marineblue::scene::DEFAULT_SCENE_PATH)]
        scene: PathBuf,
        /// Position to set up (FEN; the board field is enough). Default: the start.
        #[arg(long)]
        fen: Option<String>,
        /// Seed of the frame's randomisation (default: the scene's).
        #[arg(long)]
        seed: Option<u64>,
        /// Where to write the PNG.
        #[arg(long)]
        out: PathBuf,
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

/// A board from a full FEN or just its board field.
fn parse_board(fen: &str) -> anyhow::Result<shakmaty::Board> {
    let field = fen.split_whitespace().next().unwrap_or("");
    field
        .parse::<shakmaty::Board>()
        .map_err(|e| anyhow::anyhow!("--fen {fen:?}: not a FEN board: {e}"))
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
        Command::Render {
            scene,
            fen,
            seed,
            out,
        } => {
            let scene = load_scene(&scene)?;
            let board = match fen {
                Some(f) => parse_board(&f)?,
                None => shakmaty::Board::default(),
            };
            let seed = seed.unwrap_or(scene.seed);
            let mut world = marineblue::sim::World::new(&scene, &board, seed);
            world.settle(2.0);
            let mut camera = marineblue::render::Camera::new(&scene, seed)?;
            let frame = camera.capture(&world)?;
            frame
                .save(&out)
                .with_context(|| format!("cannot write {}", out.display()))?;
            eprintln!(
                "{}: {}×{} frame on {}",
                out.display(),
                frame.width(),
                frame.height(),
                camera.adapter_name()
            );
            Ok(ExitCode::SUCCESS)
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
                match report.render_ms_per_frame {
                    Some(ms) => println!(
                        "render_ms_per_frame      {ms:.2}  ({})",
                        report.render_adapter
                    ),
                    None => println!("render_ms_per_frame      -  ({})", report.render_adapter),
                }
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
