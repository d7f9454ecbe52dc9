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
    /// Show the graphics stack's own messages (hidden by default).
    #[arg(long, global = true)]
    verbose: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Play a game: in the twin (the simulated person against the robot),
    /// or on a real table (--camera, --port, --opponent person).
    Play {
        /// The scene (default scenes/marineblue.toml; with --resume, the game's Scene tag).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// With --resume, the game's Seed tag unless given.
        #[arg(long)]
        seed: Option<u64>,
        /// white or black (default black; with --resume, the game's RobotColor tag).
        #[arg(long)]
        robot_color: Option<String>,
        #[arg(long, default_value = "builtin")]
        robot_engine: String,
        /// The simulated person: engine:SPEC, random or pgn:FILE[#N] (same as --opponent sim:SPEC).
        #[arg(long, conflicts_with = "opponent")]
        human: Option<String>,
        /// sim:HUMAN_SPEC (the twin's person; default sim:engine:builtin:depth=2), person (at the
        /// terminal) or http://HOST:PORT/api/person (a served twin's person, told over HTTP).
        #[arg(long)]
        opponent: Option<String>,
        /// twin (default), file:PATH, dir:PATH or http://HOST:PORT/PATH.
        #[arg(long, default_value = "twin")]
        camera: String,
        /// twin (default), serial:PATH[:line|ssc32|maestro|FILE.toml][:BAUD], record:FILE or print.
        #[arg(long, default_value = "twin")]
        port: String,
        /// A vision calibration (needed off the twin; in the twin, instead of calibrating there).
        #[arg(long)]
        vision: Option<PathBuf>,
        /// A robot calibration (needed off the twin; in the twin, instead of calibrating there).
        #[arg(long)]
        robot: Option<PathBuf>,
        #[arg(long, default_value_t = 200)]
        max_plies: usize,
        /// Remind the opponent after this many seconds with no move.
        #[arg(long, default_value_t = marineblue::game::PATIENCE_S, value_parser = parse_seconds)]
        patience: f64,
        /// Adjourn the game when the opponent has not moved in this many seconds.
        #[arg(long, default_value_t = 600.0, value_parser = parse_seconds)]
        opponent_timeout: f64,
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Store every frame the camera took under OUT/frames/.
        #[arg(long)]
        frames: bool,
        /// Continue the game recorded in DIR/game.pgn (and write there).
        #[arg(long, value_name = "DIR")]
        resume: Option<PathBuf>,
        /// Fault injection: after the robot's move at ply PLY, push the piece it placed by DX,DY mm.
        #[arg(long, value_name = "PLY:DX,DY", value_parser = parse_bump)]
        bump: Option<(usize, [f64; 2])>,
        /// Fault injection: at human ply PLY the person first makes an illegal move.
        #[arg(long, value_name = "PLY")]
        illegal_at: Option<usize>,
        /// Fault injection: at human ply PLY the hand stays over the board for S seconds.
        #[arg(long, value_name = "PLY:S", value_parser = parse_linger)]
        linger: Option<(usize, f64)>,
        /// Fault injection: during the robot's move at ply PLY a hand reaches over the board for S seconds.
        #[arg(long, value_name = "PLY:S", value_parser = parse_linger)]
        intrude: Option<(usize, f64)>,
        #[arg(long)]
        json: bool,
    },
    /// Replay a PGN game in the twin: the human side by the hand (recognised by
    /// vision), the robot side by the arm.
    Replay {
        /// The PGN file.
        pgn: PathBuf,
        /// Which game of the file (1-based).
        #[arg(long, default_value_t = 1)]
        game: usize,
        #[arg(long, default_value = marineblue::scene::DEFAULT_SCENE_PATH)]
        scene: PathBuf,
        #[arg(long)]
        seed: Option<u64>,
        #[arg(long, default_value = "black")]
        robot_color: String,
        #[arg(long, default_value = "out")]
        out: PathBuf,
        #[arg(long)]
        frames: bool,
        #[arg(long)]
        json: bool,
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
    /// Calibrate a module in the twin.
    Calibrate {
        #[command(subcommand)]
        what: CalibrateWhat,
    },
    /// Read a camera frame: occupancy, and the move from a previous position.
    Vision {
        /// The frame (PNG).
        frame: PathBuf,
        /// Calibrate in this scene's twin first (default when no --calibration).
        #[arg(long, conflicts_with = "calibration")]
        scene: Option<PathBuf>,
        /// A vision calibration file (from `calibrate vision`).
        #[arg(long)]
        calibration: Option<PathBuf>,
        /// The position before the frame (FEN): infer the move that was played.
        #[arg(long)]
        previous: Option<String>,
        /// The piece a promoting pawn became (q, r, b, n).
        #[arg(long, default_value = "q")]
        promotion: char,
        /// Write the classification map and the annotated frame here.
        #[arg(long)]
        overlay: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Inverse kinematics of a square or point (the scene's nominal arm).
    Ik {
        /// A square, e.g. h8.
        #[arg(long, conflicts_with = "xy")]
        square: Option<String>,
        /// A point in the robot frame, mm: X,Y.
        #[arg(long, value_name = "X,Y")]
        xy: Option<String>,
        /// grasp, carry, or a height in mm of the grasp point.
        #[arg(long, default_value = "grasp")]
        height: String,
        #[arg(long, default_value = marineblue::scene::DEFAULT_SCENE_PATH)]
        scene: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Write the Robix script that plays a move (planner + command layer).
    Plan {
        /// The position (FEN).
        #[arg(long)]
        fen: String,
        /// The move (UCI, e.g. e4d5).
        #[arg(long = "move")]
        mv: String,
        /// A robot calibration (default: calibrate in the scene's twin first).
        #[arg(long)]
        calibration: Option<PathBuf>,
        #[arg(long, default_value = marineblue::scene::DEFAULT_SCENE_PATH)]
        scene: PathBuf,
        /// The script and each step's smallest clearance to the pieces
        /// robot control believes stand on the board, as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run a Robix script against a driver.
    Robix {
        /// The script file.
        script: PathBuf,
        #[arg(long, default_value = "lpt")]
        dialect: String,
        /// sim (the twin), print (the native-command stream), record:FILE or
        /// serial:PATH[:line|ssc32|maestro|FILE.toml][:BAUD] (a real controller).
        #[arg(long, default_value = "sim")]
        driver: String,
        #[arg(long, default_value = marineblue::scene::DEFAULT_SCENE_PATH)]
        scene: PathBuf,
        /// Refuse targets beyond minpos/maxpos (error 102) instead of clamping.
        #[arg(long)]
        strict: bool,
    },
    /// Campaigns of seeded games: `campaign SPEC.toml --out DIR [--shard I/N]`
    /// plays (one game per core; the shard also from SLURM_ARRAY_TASK_ID /
    /// SLURM_ARRAY_TASK_COUNT or JOB_COMPLETION_INDEX), `campaign report DIR`
    /// merges every shard's results.
    #[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Campaign {
        #[command(subcommand)]
        command: Option<CampaignCommand>,
        /// The campaign file (scenes, seeds, engines, faults).
        #[arg(required = true)]
        spec: Option<PathBuf>,
        /// Where results go (shards may share it).
        #[arg(long, required = true)]
        out: Option<PathBuf>,
        /// Play only the games whose index ≡ I (mod N).
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
        /// With JOB_COMPLETION_INDEX (a Kubernetes Indexed Job): how many shards.
        #[arg(long)]
        shards: Option<usize>,
        /// Games at once (default: SLURM_CPUS_PER_TASK, 1 in a Slurm array, else every core).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// The twin as its own process (software-in-the-loop).
    Twin {
        #[command(subcommand)]
        command: TwinCommand,
    },
    /// Scene files.
    Scene {
        #[command(subcommand)]
        command: SceneCommand,
    },
    /// The built-in engine as a UCI engine on stdin/stdout.
    Uci,
    /// An engine match from varied openings (the regression games' first plies), colours alternating.
    Match {
        /// Engine A (e.g. builtin:movetime=100).
        #[arg(long, default_value = "builtin:movetime=100")]
        a: String,
        /// Engine B.
        #[arg(
            long,
            default_value = "uci:/usr/games/stockfish:UCI_LimitStrength=true:UCI_Elo=1500:Threads=1:movetime=100"
        )]
        b: String,
        #[arg(long, default_value_t = 20)]
        games: usize,
        /// Plies of each regression game used as an opening.
        #[arg(long, default_value_t = 6)]
        opening_plies: usize,
        #[arg(long, default_value_t = 240)]
        max_plies: usize,
        #[arg(long)]
        json: bool,
    },
    /// The GUI: a local web page to watch the twin, play, and calibrate vision and the robot.
    Gui {
        #[arg(long, default_value = marineblue::scene::DEFAULT_SCENE_PATH)]
        scene: PathBuf,
        #[arg(long)]
        seed: Option<u64>,
        /// Address to serve on (localhost unless told otherwise; port 0 picks a free one).
        #[arg(long, default_value = "127.0.0.1:8080")]
        addr: std::net::SocketAddr,
        /// Where GUI games write game.pgn and report.json.
        #[arg(long, default_value = "out/gui")]
        out: PathBuf,
        /// Start with this vision calibration (else calibrate in the twin).
        #[arg(long)]
        vision: Option<PathBuf>,
        /// Start with this robot calibration (else calibrate in the twin).
        #[arg(long)]
        robot: Option<PathBuf>,
        /// Engine programs the page may start (uci:/cecp: specs); none by default.
        #[arg(long = "engine-allow", num_args = 1.., value_name = "PATH")]
        engine_allow: Vec<PathBuf>,
        /// PGN files the page may name for the simulated person (pgn: specs).
        #[arg(long = "pgn-allow", num_args = 1.., value_name = "PATH")]
        pgn_allow: Vec<PathBuf>,
        /// twin (default) or a real camera (file:, dir:, http://, v4l2:).
        #[arg(long, default_value = "twin")]
        camera: String,
        /// twin (default) or a real controller port (serial:…, record:FILE, print).
        #[arg(long, default_value = "twin")]
        port: String,
        /// sim (the twin's person, chosen on the page) or gui (a person at a
        /// real board, told and asked through the page).
        #[arg(long, default_value = "sim")]
        opponent: String,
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
enum CampaignCommand {
    /// Merge every shard's results: figures, failing games with their replay
    /// commands, DIR/report.html; with --baseline, what got worse.
    Report {
        dir: PathBuf,
        #[arg(long)]
        json: bool,
        /// Another campaign's folder to compare with.
        #[arg(long)]
        baseline: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum TwinCommand {
    /// Serve the twin: a pseudo-terminal that behaves as a real servo
    /// controller, camera snapshots over HTTP, and the simulated person at
    /// the board. Prints "port: /dev/pts/N", "camera: http://…" and
    /// "person: http://…" first; runs until killed or its game is over.
    Serve {
        #[arg(long, default_value = marineblue::scene::DEFAULT_SCENE_PATH)]
        scene: PathBuf,
        #[arg(long)]
        seed: Option<u64>,
        /// The controller the pseudo-terminal behaves as: ssc32, maestro or line.
        #[arg(long)]
        protocol: String,
        /// A controller file: the wiring of the servos to the channels
        /// (default: servos 1–5 on channels 0–4, 0.5 µs per unit).
        #[arg(long)]
        controller: Option<PathBuf>,
        /// The controller's baud rate (a host at another rate gets garbage).
        #[arg(long)]
        baud: Option<u32>,
        /// Where the camera (and the person) listen: 127.0.0.1:PORT (0: any free port).
        #[arg(long, default_value = "127.0.0.1:0")]
        http: std::net::SocketAddr,
        /// Sim seconds per wall second (lockstep, like PX4_SIM_SPEED_FACTOR).
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// The person at the twin's board: sim:HUMAN_SPEC (default sim:engine:builtin:depth=2).
        #[arg(long, default_value = "sim:engine:builtin:depth=2")]
        opponent: String,
        /// The robot's colour (the person plays the other): white or black.
        #[arg(long, default_value = "black")]
        robot_color: String,
    },
}

#[derive(Subcommand)]
enum CalibrateWhat {
    /// Robot: segment lengths, two-direction servo maps, the board by corner training.
    Robot {
        #[arg(long, default_value = marineblue::scene::DEFAULT_SCENE_PATH)]
        scene: PathBuf,
        #[arg(long)]
        seed: Option<u64>,
        /// twin (default: the twin's instruments) or a real arm's port
        /// (serial:PATH[:PROTOCOL][:BAUD], record:FILE, print).
        #[arg(long, default_value = "twin")]
        port: String,
        /// On a real arm: the ruler's and protractor's figures (and corner
        /// units); what is not there is asked for on the terminal.
        #[arg(long)]
        measurements: Option<PathBuf>,
        #[arg(long, default_value = "out/robot.toml")]
        out: PathBuf,
    },
    /// Vision: class colour domains, orientation and thresholds from a frame of the start position.
    Vision {
        #[arg(long, default_value = marineblue::scene::DEFAULT_SCENE_PATH)]
        scene: PathBuf,
        #[arg(long)]
        seed: Option<u64>,
        /// twin (default) or a real camera: file:PATH, dir:PATH, http://HOST:PORT/PATH
        /// (a frame of the start position; the scene gives the board's drawing).
        #[arg(long, default_value = "twin")]
        camera: String,
        #[arg(long, default_value = "out/vision.toml")]
        out: PathBuf,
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
    marineblue::render::set_verbose(cli.verbose);
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            ExitCode::from(2)
        }
    }
}

/// The error and its causes, each said once (many messages already quote their cause).
fn error_chain(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}

/// Loads a scene; the built-in default when the default path is absent.
fn load_scene(path: &Path) -> Result<Scene, SceneError> {
    if path == Path::new(marineblue::scene::DEFAULT_SCENE_PATH) && !path.exists() {
        return Ok(Scene::default_scene());
    }
    Scene::load(path)
}

/// Loads a scene a game will be played on: validated, and every square,
/// graveyard slot and reserve place reachable by its true arm (the check
/// `scene check` makes), so a game does not fail at ply 2 for a scene that
/// could never work.
fn load_scene_for_a_game(path: &Path) -> anyhow::Result<Scene> {
    let scene = load_scene(path)?;
    let reach = marineblue::sim::reach::check(&scene);
    if !reach.problems.is_empty() {
        let list: Vec<String> = reach
            .problems
            .iter()
            .map(|p| format!("  unreachable: {p}"))
            .collect();
        anyhow::bail!(
            "{}: the arm cannot reach every place a game needs (see `marineblue scene check`):\n{}",
            path.display(),
            list.join("\n")
        );
    }
    Ok(scene)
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
        Command::Play {
            scene,
            seed,
            robot_color,
            robot_engine,
            human,
            opponent,
            camera,
            port,
            vision,
            robot,
            max_plies,
            patience,
            opponent_timeout,
            out,
            frames,
            resume,
            bump,
            illegal_at,
            linger,
            intrude,
            json,
        } => {
            let (out, resume, scene, seed, robot_color) = match resume {
                Some(dir) => {
                    let r = resume_record(&dir, scene, seed, robot_color)?;
                    (
                        dir,
                        Some((r.start, r.moves)),
                        r.scene,
                        r.seed,
                        r.robot_color,
                    )
                }
                None => (
                    out,
                    None,
                    scene.unwrap_or_else(|| marineblue::scene::DEFAULT_SCENE_PATH.into()),
                    seed,
                    robot_color.unwrap_or_else(|| "black".into()),
                ),
            };
            let scene_path = scene.display().to_string();
            let scene = load_scene_for_a_game(&scene)?;
            let robot_color = parse_color("--robot-color", &robot_color)?;
            let camera: marineblue::hw::camera::CameraSpec =
                camera.parse().map_err(anyhow::Error::msg)?;
            let port: marineblue::hw::port::PortSpec =
                port.parse().map_err(|e| anyhow::anyhow!("--port {e}"))?;
            let opponent = match (opponent, human) {
                (Some(o), _) => o,
                (None, Some(h)) => format!("sim:{h}"),
                (None, None) => "sim:engine:builtin:depth=2".into(),
            };
            let (human, person) = match opponent.strip_prefix("sim:") {
                Some(h) => (h.to_string(), None),
                None if opponent == "person" => ("random".to_string(), Some(opponent.clone())),
                None if opponent.starts_with("http://") => {
                    marineblue::hw::http::Url::parse(&opponent)
                        .map_err(|e| anyhow::anyhow!("--opponent {e}"))?;
                    ("random".to_string(), Some(opponent.clone()))
                }
                None if opponent == "gui" => anyhow::bail!(
                    "--opponent gui: a person playing through the page is `marineblue gui`"
                ),
                None => anyhow::bail!(
                    "--opponent {opponent:?}: expected sim:HUMAN_SPEC, person or http://HOST:PORT/api/person (the twin's person, as `twin serve` prints it)"
                ),
            };
            let cfg = marineblue::game::GameConfig {
                seed: seed.unwrap_or(scene.seed),
                scene,
                scene_path,
                robot_color,
                robot_engine: robot_engine.parse()?,
                human: human.parse().map_err(anyhow::Error::msg)?,
                max_plies,
                out: out.clone(),
                save_frames: frames,
                opponent_name: String::new(),
                opponent_timeout_s: opponent_timeout,
                patience_s: patience,
                replay: None,
                resume,
                bump,
                illegal_at,
                linger,
                intrude,
            };
            let twin = camera == marineblue::hw::camera::CameraSpec::Twin
                && port == marineblue::hw::port::PortSpec::Twin
                && person.is_none();
            let report = if twin {
                match (vision, robot) {
                    (None, None) => marineblue::rig::play_twin(&cfg)?,
                    (v, r) => {
                        let vision = match v {
                            Some(p) => {
                                marineblue::vision::calibration::VisionCalibration::load(&p)?
                            }
                            None => marineblue::rig::calibrate_vision(&cfg.scene, cfg.seed)?,
                        };
                        let robot = match r {
                            Some(p) => marineblue::robot::calibration::RobotCalibration::load(&p)?,
                            None => marineblue::rig::calibrate_robot(&cfg.scene, cfg.seed)?,
                        };
                        let table = marineblue::rig::twin_table(&cfg)?;
                        let mut cfg = cfg.clone();
                        cfg.opponent_name = marineblue::rig::person_name(&cfg, &table);
                        marineblue::game::play_on(&cfg, Box::new(table), vision, robot, 0.0)?
                    }
                }
            } else {
                real_table_game(cfg, &camera, &port, person, vision, robot)?
            };
            print_report(&report, &out, json)?;
            Ok(if report.unrecovered_faults == 0 {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
        Command::Replay {
            pgn,
            game,
            scene,
            seed,
            robot_color,
            out,
            frames,
            json,
        } => {
            let scene_path = scene.display().to_string();
            let scene = load_scene_for_a_game(&scene)?;
            let text = marineblue::files::read_text_bounded(&pgn, marineblue::files::MAX_PGN_BYTES)
                .with_context(|| format!("cannot read {}", pgn.display()))?;
            let read = marineblue::pgn::parse_lenient(&text);
            for e in &read.skipped {
                eprintln!("warning: {}: skipped {e}", pgn.display());
            }
            let g = marineblue::pgn::Game::numbered(&read, game)
                .map_err(|e| anyhow::anyhow!("{}: --game {game}: {e}", pgn.display()))?;
            let robot_color = parse_color("--robot-color", &robot_color)?;
            let cfg = marineblue::game::GameConfig {
                seed: seed.unwrap_or(scene.seed),
                scene,
                scene_path,
                robot_color,
                robot_engine: "builtin".parse()?,
                human: "random".parse().map_err(anyhow::Error::msg)?,
                max_plies: usize::MAX,
                out: out.clone(),
                save_frames: frames,
                opponent_name: String::new(),
                opponent_timeout_s: 600.0,
                patience_s: marineblue::game::PATIENCE_S,
                replay: Some((g.start.clone(), g.moves.clone(), g.result.clone())),
                resume: None,
                bump: None,
                illegal_at: None,
                linger: None,
                intrude: None,
            };
            let report = marineblue::rig::play_twin(&cfg)?;
            print_report(&report, &out, json)?;
            let end = shakmaty::Position::board(&g.final_position()).to_string();
            let ok = report.unrecovered_faults == 0
                && report.plies == g.moves.len()
                && report.final_fen.split(" ").next() == Some(end.as_str());
            Ok(if ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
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
        Command::Calibrate {
            what:
                CalibrateWhat::Vision {
                    scene,
                    seed,
                    camera,
                    out,
                },
        } => {
            let scene = load_scene(&scene)?;
            let camera: marineblue::hw::camera::CameraSpec =
                camera.parse().map_err(anyhow::Error::msg)?;
            let cal = match camera {
                marineblue::hw::camera::CameraSpec::Twin => {
                    marineblue::rig::calibrate_vision(&scene, seed.unwrap_or(scene.seed))?
                }
                real => {
                    let mut source = real.open(None).map_err(anyhow::Error::msg)?;
                    let mut frame = image::RgbImage::new(1, 1);
                    source.capture(&mut frame).map_err(anyhow::Error::msg)?;
                    marineblue::vision::calibration::calibrate(
                        &frame,
                        &shakmaty::Board::default(),
                        marineblue::rig::vision_settings(&scene),
                    )
                    .context(
                        "the frame must show the start position, the whole board and its frame",
                    )?
                }
            };
            create_parent(&out)?;
            cal.save(&out)
                .with_context(|| format!("cannot write {}", out.display()))?;
            println!(
                "{}: {} colour domains, a1 at image corner {}, occupied above {:.2}",
                out.display(),
                cal.domains.len(),
                cal.a1_corner,
                cal.occupied_threshold
            );
            match &cal.parallax {
                Some(p) => println!(
                    "pieces are located within their squares (parallax fitted to the start position's pieces, rms {:.2} mm)",
                    p.rms_mm
                ),
                None => println!(
                    "pieces are not located within their squares (the start position's pieces fit no parallax model): grasps aim at the squares' centres"
                ),
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Calibrate {
            what:
                CalibrateWhat::Robot {
                    scene,
                    seed,
                    port,
                    measurements,
                    out,
                },
        } => {
            let scene = load_scene(&scene)?;
            let port: marineblue::hw::port::PortSpec =
                port.parse().map_err(|e| anyhow::anyhow!("--port {e}"))?;
            let cal = if port == marineblue::hw::port::PortSpec::Twin {
                if measurements.is_some() {
                    anyhow::bail!("--measurements is for a real arm: give --port too");
                }
                marineblue::rig::calibrate_robot(&scene, seed.unwrap_or(scene.seed))?
            } else {
                use marineblue::hw::bench::{Measurements, OperatorBench, Terminal};
                let m = match &measurements {
                    Some(p) => Measurements::load(p).map_err(anyhow::Error::msg)?,
                    None => Measurements::default(),
                };
                let mut driver = port.open().map_err(anyhow::Error::msg)?;
                let plan = marineblue::rig::robot_plan(&scene);
                let mut ask = Terminal;
                let mut bench = OperatorBench::new(driver.as_mut(), m, &mut ask, plan.clone());
                let cal = marineblue::robot::calibration::calibrate(&mut bench, &plan);
                if let Some(e) = bench.error.take() {
                    anyhow::bail!("robot calibration stopped: {e}");
                }
                cal?
            };
            create_parent(&out)?;
            cal.save(&out)
                .with_context(|| format!("cannot write {}", out.display()))?;
            let rms: Vec<String> = cal
                .maps
                .iter()
                .map(|m| format!("{:.3}", m.rms_deg))
                .collect();
            println!(
                "{}: servo map fit rms {}°; corners a1 h1 h8 a8 at {:?} mm (robot frame)",
                out.display(),
                rms.join(" "),
                cal.corners_mm.map(|c| [c[0].round(), c[1].round()])
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Plan {
            fen,
            mv,
            calibration,
            scene,
            json,
        } => {
            use shakmaty::Position;
            let scene = load_scene(&scene)?;
            let pos: shakmaty::Chess = fen
                .parse::<shakmaty::fen::Fen>()
                .map_err(|e| anyhow::anyhow!("--fen {fen:?}: {e}"))?
                .into_position(shakmaty::CastlingMode::Standard)
                .map_err(|e| anyhow::anyhow!("--fen {fen:?}: {e}"))?;
            let m = shakmaty::uci::UciMove::from_ascii(mv.as_bytes())
                .map_err(|e| anyhow::anyhow!("--move {mv:?}: {e}"))?
                .to_move(&pos)
                .map_err(|e| anyhow::anyhow!("--move {mv:?}: not legal here: {e}"))?;
            let cal = match calibration {
                Some(p) => marineblue::robot::calibration::RobotCalibration::load(&p)?,
                None => marineblue::rig::calibrate_robot(&scene, scene.seed)?,
            };
            let mut arm = marineblue::rig::RobotArm::new(&scene, cal);
            let script = arm.script_for(pos.board(), &m)?;
            if json {
                let least = arm
                    .last_clearances
                    .iter()
                    .min_by(|a, b| a.clearance_mm.total_cmp(&b.clearance_mm));
                let out = serde_json::json!({
                    "fen": fen,
                    "move": mv,
                    "script": script,
                    "clearances": arm.last_clearances,
                    "min_clearance_mm": least.map(|c| c.clearance_mm),
                    "replanned": arm.last_replanned,
                });
                println!("{}", serde_json::to_string_pretty(&out)?);
            } else {
                println!("# {mv} in {fen}");
                print!("{script}");
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Vision {
            frame,
            scene,
            calibration,
            previous,
            promotion,
            overlay,
            json,
        } => vision_command(
            frame,
            scene,
            calibration,
            previous,
            promotion,
            overlay,
            json,
        ),
        Command::Match {
            a,
            b,
            games,
            opening_plies,
            max_plies,
            json,
        } => {
            let a: marineblue::engine::EngineSpec = a.parse()?;
            let b: marineblue::engine::EngineSpec = b.parse()?;
            let openings: Vec<(shakmaty::Chess, Vec<shakmaty::Move>)> =
                marineblue::pgn::parse(marineblue::bench::REGRESSION_PGN)?
                    .into_iter()
                    .map(|g| {
                        (
                            g.start.clone(),
                            g.moves.iter().take(opening_plies).copied().collect(),
                        )
                    })
                    .collect();
            let r =
                marineblue::engine::tournament::play_match(&a, &b, games, &openings, max_plies)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                println!(
                    "{} vs {}: +{} ={} -{}  score {:.1}/{} ({:.0} %), illegal or failed moves {}",
                    r.a,
                    r.b,
                    r.a_wins,
                    r.draws,
                    r.a_losses,
                    r.a_score * r.games as f64,
                    r.games,
                    r.a_score * 100.0,
                    r.illegal_or_failed_moves
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Gui {
            scene,
            seed,
            addr,
            out,
            vision,
            robot,
            engine_allow,
            pgn_allow,
            camera,
            port,
            opponent,
        } => {
            let sc = load_scene_for_a_game(&scene)?;
            let camera: marineblue::hw::camera::CameraSpec =
                camera.parse().map_err(anyhow::Error::msg)?;
            let port: marineblue::hw::port::PortSpec =
                port.parse().map_err(|e| anyhow::anyhow!("--port {e}"))?;
            let real = match (camera, port, opponent.as_str()) {
                (
                    marineblue::hw::camera::CameraSpec::Twin,
                    marineblue::hw::port::PortSpec::Twin,
                    "sim",
                ) => None,
                (camera, port, "gui")
                    if camera != marineblue::hw::camera::CameraSpec::Twin
                        && port != marineblue::hw::port::PortSpec::Twin =>
                {
                    if vision.is_none() || robot.is_none() {
                        anyhow::bail!("on a real table the GUI needs --vision FILE and --robot FILE");
                    }
                    Some(marineblue::gui::workbench::RealTable { camera, port })
                }
                _ => anyhow::bail!(
                    "the GUI plays either in the twin (no --camera/--port, --opponent sim) or on a real table (--camera, --port and --opponent gui)"
                ),
            };
            let allowed = marineblue::gui::workbench::Allowed::new(&engine_allow, &pgn_allow)
                .map_err(anyhow::Error::msg)?;
            let cfg = marineblue::gui::workbench::WorkbenchConfig {
                allowed,
                real,
                seed: seed.unwrap_or(sc.seed),
                scene: sc,
                scene_path: scene.display().to_string(),
                out,
                vision: vision
                    .map(|p| marineblue::vision::calibration::VisionCalibration::load(&p))
                    .transpose()?,
                robot: robot
                    .map(|p| marineblue::robot::calibration::RobotCalibration::load(&p))
                    .transpose()?,
            };
            marineblue::gui::run(addr, cfg)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Uci => {
            let stdin = std::io::stdin();
            marineblue::engine::uci_server::serve(stdin.lock(), std::io::stdout().lock())?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Ik {
            square,
            xy,
            height,
            scene,
            json,
        } => ik_command(square, xy, height, scene, json),
        Command::Robix {
            script,
            dialect,
            driver,
            scene,
            strict,
        } => robix_command(script, dialect, driver, scene, strict),
        Command::Campaign {
            command:
                Some(CampaignCommand::Report {
                    dir,
                    json,
                    baseline,
                }),
            ..
        } => {
            use marineblue::campaign::report;
            if !dir.join("results").is_dir() {
                anyhow::bail!(
                    "{}: no campaign results here (expected {}/results/*.jsonl from `campaign SPEC --out {}`)",
                    dir.display(),
                    dir.display(),
                    dir.display()
                );
            }
            let s = report::summarize(&dir);
            let worse = match &baseline {
                Some(b) => {
                    if !b.join("results").is_dir() {
                        anyhow::bail!("--baseline {}: no campaign results there", b.display());
                    }
                    Some(report::worse(&s, &report::summarize(b)))
                }
                None => None,
            };
            let page = dir.join("report.html");
            marineblue::files::write_atomic(
                &page,
                report::html(&dir, &s, worse.as_deref()).as_bytes(),
            )
            .with_context(|| format!("cannot write {}", page.display()))?;
            if json {
                let mut v = serde_json::to_value(&s)?;
                if let Some(w) = &worse {
                    v["worse_than_baseline"] = serde_json::json!(w);
                }
                println!("{}", serde_json::to_string_pretty(&v)?);
            } else {
                print!("{}", report::text(&s));
                if let Some(w) = &worse {
                    if w.is_empty() {
                        println!("against the baseline: nothing got worse");
                    }
                    for l in w {
                        println!("WORSE: {l}");
                    }
                }
                println!("report: {}", page.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Campaign {
            command: None,
            spec,
            out,
            shard,
            shards,
            jobs,
        } => {
            use marineblue::campaign::{run, spec::Spec, Shard};
            let (Some(spec), Some(out)) = (spec, out) else {
                anyhow::bail!("usage: marineblue campaign SPEC.toml --out DIR [--shard I/N]");
            };
            let spec = Spec::load(&spec).map_err(anyhow::Error::msg)?;
            let var = |k: &str| std::env::var(k).ok();
            let from_env = Shard::from_env(var, shards).map_err(anyhow::Error::msg)?;
            let shard = match &shard {
                Some(s) => Shard::parse(s).map_err(anyhow::Error::msg)?,
                None => from_env.unwrap_or(Shard::ALL),
            };
            let jobs = match jobs {
                Some(0) => anyhow::bail!("--jobs 0: at least one game at a time"),
                Some(j) => j,
                None => match var("SLURM_CPUS_PER_TASK").and_then(|v| v.parse().ok()) {
                    Some(j) => j,
                    None if var("SLURM_ARRAY_TASK_ID").is_some() => 1,
                    None => std::thread::available_parallelism().map_or(1, |n| n.get()),
                },
            };
            let cfg = run::RunConfig {
                spec,
                out: out.clone(),
                shard,
                jobs,
                program: std::env::current_exe().context("cannot find this program")?,
                progress: true,
            };
            eprintln!(
                "campaign {}: {} games planned; shard {}/{} on {} worker(s), results in {}",
                cfg.spec.name,
                cfg.spec.games(),
                shard.index,
                shard.count,
                jobs,
                run::results_path(&out, shard).display()
            );
            let s = run::run(&cfg).map_err(anyhow::Error::msg)?;
            eprintln!(
                "shard {}/{}: {} games of its {} played ({} already recorded), {} failed; `marineblue campaign report {}` merges",
                shard.index,
                shard.count,
                s.played,
                s.planned,
                s.skipped,
                s.failed,
                out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Twin {
            command:
                TwinCommand::Serve {
                    scene,
                    seed,
                    protocol,
                    controller,
                    baud,
                    http,
                    speed,
                    opponent,
                    robot_color,
                },
        } => {
            use marineblue::robot::wiring::{Protocol, Wiring};
            let protocol: Protocol = protocol
                .parse()
                .map_err(|e| anyhow::anyhow!("--protocol {e}"))?;
            let wiring = match &controller {
                Some(f) => {
                    let w = Wiring::load(f).map_err(anyhow::Error::msg)?;
                    if w.protocol != protocol {
                        anyhow::bail!(
                            "--controller {}: the file is for {}, not --protocol {}",
                            f.display(),
                            w.protocol.name(),
                            protocol.name()
                        );
                    }
                    w
                }
                None => Wiring::standard(protocol),
            };
            if !http.ip().is_loopback() {
                anyhow::bail!("--http {http}: the twin serves on 127.0.0.1 only");
            }
            let Some(person) = opponent.strip_prefix("sim:") else {
                anyhow::bail!("--opponent {opponent:?}: the twin's person is sim:HUMAN_SPEC");
            };
            let scene_value = load_scene_for_a_game(&scene)?;
            let cfg = marineblue::sim::serve::ServeConfig {
                seed: seed.unwrap_or(scene_value.seed),
                scene: scene_value,
                protocol,
                baud: baud.or(wiring.baud).unwrap_or(9600),
                wiring,
                http,
                speed,
                person: person.parse().map_err(anyhow::Error::msg)?,
                robot_color: parse_color("--robot-color", &robot_color)?,
            };
            marineblue::sim::serve::run(cfg)?;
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
            let scene_value = load_scene(&scene)?;
            let report = marineblue::bench::run(&scene_value, &scene)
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
                if let (Some(ms), Some(sq), Some(mv)) = (
                    report.vision_ms_per_frame,
                    report.vision_square_accuracy,
                    report.vision_move_accuracy,
                ) {
                    println!("vision_ms_per_frame      {ms:.3}");
                    println!(
                        "vision_square_accuracy   {:.4}  ({} frames)",
                        sq, report.vision_frames
                    );
                    println!("vision_move_accuracy     {mv:.4}");
                }
                println!("engine_nodes_per_s       {:.0}", report.engine_nodes_per_s);
                if let (Some(w), Some(r)) = (report.game_wall_s, report.game_sim_to_wall) {
                    println!(
                        "game_wall_s              {w:.2}  ({} plies, {r:.0}× real time)",
                        report.game_plies
                    );
                }
                if let (Some(g), Some(c), Some(i)) = (
                    report.campaign_games_per_core_hour,
                    report.game_cpu_s,
                    report.game_in_process_cpu_s,
                ) {
                    println!(
                        "campaign_games_per_core_hour {g:.0}  ({c:.1} s of processor per game in its own process on one core; {i:.1} s in this one; {})",
                        if report.campaign_game_same_moves {
                            "the same moves"
                        } else {
                            "OTHER MOVES"
                        }
                    );
                }
                if let Some(r) = report.game_render_share {
                    println!(
                        "game_render_share        {r:.3}  (of the in-process game's wall time)"
                    );
                }
                if let (Some(w), Some(p)) =
                    (report.sitl_game_wall_s, report.sitl_max_placement_error_mm)
                {
                    println!(
                        "sitl_game_wall_s         {w:.2}  ({} plies over twin serve at {}×, {}, placement max {p:.2} mm)",
                        report.sitl_plies,
                        report.sitl_speed,
                        if report.sitl_same_moves {
                            "the same moves"
                        } else {
                            "OTHER MOVES than in-process"
                        }
                    );
                }
                println!("ik_us_per_solve          {:.2}", report.ik_us_per_solve);
                println!(
                    "robix_commands_per_s     {:.0}",
                    report.robix_commands_per_s
                );
                if let (Some(mx), Some(mean)) = (report.placement_max_mm, report.placement_mean_mm)
                {
                    println!(
                        "placement_max_mm         {mx:.2}  ({} moves, {} failed)",
                        report.placement_moves, report.placement_failed_moves
                    );
                    println!("placement_mean_mm        {mean:.2}");
                }
                match report.render_ms_per_frame {
                    Some(ms) => println!(
                        "render_ms_per_frame      {ms:.2}  ({})",
                        report.render_adapter
                    ),
                    None => println!("render_ms_per_frame      -  ({})", report.render_adapter),
                }
                if let Some(ms) = report.render_watch_ms_per_frame {
                    println!("render_watch_ms_per_frame {ms:.2}");
                }
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn vision_command(
    frame_path: PathBuf,
    scene: Option<PathBuf>,
    calibration: Option<PathBuf>,
    previous: Option<String>,
    promotion: char,
    overlay: Option<PathBuf>,
    json: bool,
) -> anyhow::Result<ExitCode> {
    use marineblue::vision::{calibration::VisionCalibration, position, Vision};
    use shakmaty::Position;
    let frame = image::open(&frame_path)
        .with_context(|| format!("cannot read the frame {}", frame_path.display()))?
        .to_rgb8();
    let cal = match calibration {
        Some(p) => VisionCalibration::load(&p)?,
        None => {
            let scene = load_scene(
                &scene.unwrap_or_else(|| PathBuf::from(marineblue::scene::DEFAULT_SCENE_PATH)),
            )?;
            marineblue::rig::calibrate_vision(&scene, scene.seed)?
        }
    };
    let frame_ratio = cal.frame_ratio;
    let mut vision = Vision::new(cal);
    let reading = vision
        .analyse(&frame)
        .with_context(|| frame_path.display().to_string())?;
    if let Some(dir) = &overlay {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        vision
            .class_map(&frame)
            .to_image()
            .save(dir.join("classes.png"))?;
        marineblue::vision::overlay::annotate(&frame, &reading, frame_ratio)
            .save(dir.join("grid.png"))?;
    }
    let role = shakmaty::Role::from_char(promotion)
        .filter(|r| !matches!(r, shakmaty::Role::Pawn | shakmaty::Role::King))
        .ok_or_else(|| anyhow::anyhow!("--promotion {promotion:?}: expected q, r, b or n"))?;
    let mut board_field = reading.occupancy.field();
    let mut mv_json = serde_json::Value::Null;
    let mut verdict = String::from("occupancy read");
    // The position the frame shows, where it is known: after the move read,
    // the previous one when nothing changed, the start when it reads as such.
    let mut shown: Option<shakmaty::Board> = (previous.is_none()
        && reading.occupancy
            == marineblue::vision::board::Occupancy::from_board(&shakmaty::Board::default()))
    .then(shakmaty::Board::default);
    if let Some(fen) = previous {
        let pos: shakmaty::Chess = fen
            .parse::<shakmaty::fen::Fen>()
            .map_err(|e| anyhow::anyhow!("--previous {fen:?}: {e}"))?
            .into_position(shakmaty::CastlingMode::Standard)
            .map_err(|e| anyhow::anyhow!("--previous {fen:?}: {e}"))?;
        if reading.occluded {
            verdict = "occluded: something covers the board".into();
        } else {
            match position::infer(&pos, &reading.occupancy, role) {
                position::Inference::Move(m) => {
                    let uci = m.to_uci(shakmaty::CastlingMode::Standard).to_string();
                    let after = pos.clone().play(m).map_err(|e| anyhow::anyhow!("{e}"))?;
                    board_field = after.board().to_string();
                    shown = Some(after.board().clone());
                    verdict = format!("move {uci}");
                    mv_json = serde_json::Value::String(uci);
                }
                position::Inference::NoChange => {
                    board_field = pos.board().to_string();
                    shown = Some(pos.board().clone());
                    verdict = "no change".into();
                }
                position::Inference::Ambiguous(ms) => {
                    verdict = format!("ambiguous: {} moves fit", ms.len())
                }
                position::Inference::Illegal { changed_squares } => {
                    verdict = format!(
                    "no legal move explains the change ({changed_squares} squares): redo your move"
                )
                }
            }
        }
    }
    // Where each piece stands within its square (the calibration's parallax
    // model and the roles of the position shown).
    let spots = match (&shown, reading.occluded) {
        (Some(board), false) => Some(
            vision
                .locate_pieces(&frame, board)
                .with_context(|| frame_path.display().to_string())?,
        ),
        _ => None,
    };
    if json {
        let pieces = spots.as_ref().map(|spots| {
            spots
                .iter()
                .map(|s| {
                    serde_json::json!({
                        "square": s.square.to_string(),
                        "offset_mm": s.offset_mm,
                        "pixels": s.pixels,
                    })
                })
                .collect::<Vec<_>>()
        });
        let out = serde_json::json!({
            "board": board_field,
            "occupancy": reading.occupancy.rows(),
            "move": mv_json,
            "occluded": reading.occluded,
            "verdict": verdict,
            "corners": reading.corners.iter().map(|c| [c.x, c.y]).collect::<Vec<_>>(),
            "pieces": pieces,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        for row in reading.occupancy.rows() {
            println!("{row}");
        }
        println!("{verdict}");
        if let Some(spots) = &spots {
            let far = spots.iter().max_by(|a, b| {
                a.offset_mm[0]
                    .hypot(a.offset_mm[1])
                    .total_cmp(&b.offset_mm[0].hypot(b.offset_mm[1]))
            });
            if let Some(far) = far {
                println!(
                    "pieces located: {} (furthest from its centre: {} at {:+.1}, {:+.1} mm)",
                    spots.len(),
                    far.square,
                    far.offset_mm[0],
                    far.offset_mm[1]
                );
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn ik_command(
    square: Option<String>,
    xy: Option<String>,
    height: String,
    scene: PathBuf,
    json: bool,
) -> anyhow::Result<ExitCode> {
    use marineblue::sim::reach;
    let scene = load_scene(&scene)?;
    let arm = marineblue::robot::nominal::arm_model(&scene);
    let (point, role, label) = match (square, xy) {
        (Some(sq), None) => {
            let s: shakmaty::Square = sq
                .parse()
                .map_err(|_| anyhow::anyhow!("--square {sq:?}: not a square (a1..h8)"))?;
            let c = marineblue::robot::nominal::square_center_board(&scene, s);
            (
                reach::robot_from_board(&scene, c),
                shakmaty::Role::King,
                s.to_string(),
            )
        }
        (None, Some(t)) => {
            let v: Vec<f64> = t
                .split(',')
                .map(|p| p.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| anyhow::anyhow!("--xy {t:?}: expected X,Y in mm"))?;
            if v.len() != 2 {
                anyhow::bail!("--xy {t:?}: expected X,Y in mm");
            }
            (
                [v[0], v[1]],
                shakmaty::Role::King,
                format!("({}, {})", v[0], v[1]),
            )
        }
        _ => anyhow::bail!("give --square SQ or --xy X,Y"),
    };
    let z = match height.as_str() {
        "grasp" => reach::grasp_height_mm(&scene, role),
        "carry" => reach::carry_height_mm(&scene, role),
        h => h
            .parse::<f64>()
            .map_err(|_| anyhow::anyhow!("--height {h:?}: expected grasp, carry or mm"))?,
    };
    let result = arm.solve(point, z);
    let units = result
        .solution()
        .map(|s| marineblue::robot::nominal::units_for_joints(&scene, &s.joints_deg));
    let status = match &result {
        marineblue::robot::kinematics::IkResult::Reachable(_) => "reachable",
        marineblue::robot::kinematics::IkResult::JointLimited { .. } => "joint-limited",
        marineblue::robot::kinematics::IkResult::Unreachable { .. } => "unreachable",
    };
    if json {
        let out = serde_json::json!({
            "target": label, "robot_xy_mm": point, "height_mm": z, "status": status,
            "result": result, "units": units,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!("{label} at {z:.1} mm: {status}");
        if let (Some(s), Some(u)) = (result.solution(), units) {
            println!(
                "joints  {:.2}°  {:.2}°  {:.2}°  α {:.2}°  (γ {}°, elbow {:?})",
                s.joints_deg[0],
                s.joints_deg[1],
                s.joints_deg[2],
                s.joints_deg[3],
                s.gamma_deg,
                s.elbow
            );
            println!("units   {}  {}  {}  {}", u[0], u[1], u[2], u[3]);
        } else {
            println!("{result:?}");
        }
    }
    Ok(if result.is_reachable() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn robix_command(
    script: PathBuf,
    dialect: String,
    driver: String,
    scene: PathBuf,
    strict: bool,
) -> anyhow::Result<ExitCode> {
    use marineblue::robot::driver::{PrintDriver, ServoDriver};
    use marineblue::robot::robix::{Dialect, Interpreter};
    let text = marineblue::files::read_text_bounded(&script, marineblue::files::MAX_CONFIG_BYTES)
        .with_context(|| format!("cannot read {}", script.display()))?;
    let dialect = match dialect.as_str() {
        "lpt" => Dialect::Lpt,
        "usb" => Dialect::Usb,
        d => anyhow::bail!("--dialect {d:?}: expected lpt or usb"),
    };
    let mut interp = Interpreter::new(dialect);
    interp.strict_limits = strict;
    let result = match driver.as_str() {
        "print" => interp.run(&text, &mut PrintDriver),
        "sim" => {
            let scene = load_scene(&scene)?;
            let mut world =
                marineblue::sim::World::new(&scene, &shakmaty::Board::default(), scene.seed);
            let start: Vec<i32> = scene
                .arm
                .start_units
                .iter()
                .map(|u| u.round() as i32)
                .collect();
            interp.set_targets(&start);
            let mut d = marineblue::sim::driver::SimDriver::new(&mut world);
            d.dialect = dialect;
            let r = interp.run(&text, &mut d);
            let _ = d.wait_motion();
            let units: Vec<String> = (0..5)
                .map(|i| format!("{:.0}", world.arm.commanded_units(i)))
                .collect();
            eprintln!(
                "sim: {:.2} s simulated; servo set-points {}",
                world.clock.now_s(),
                units.join(" ")
            );
            r
        }
        other => {
            let spec: marineblue::hw::port::PortSpec = other
                .parse()
                .map_err(|e| anyhow::anyhow!("--driver {e} (or sim)"))?;
            let mut port = spec
                .open()
                .map_err(|e| anyhow::anyhow!("--driver {other}: {e}"))?;
            interp.run(&text, port.as_mut())
        }
    };
    match result {
        Ok(()) => Ok(ExitCode::SUCCESS),
        // `robix … --driver print | head`: the reader has all it wanted.
        Err(e)
            if e.code == 510
                && e.message.contains("standard output")
                && e.message.contains("os error 32") =>
        {
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => {
            eprintln!(
                "{}:{}:{}: error {}: {} (at {:?})",
                script.display(),
                e.line,
                e.column,
                e.code,
                e.message,
                e.token
            );
            Ok(ExitCode::from(1))
        }
    }
}

/// A game on a real table: the camera and port given, the person at the
/// terminal, the wall clock, saved calibrations. Nothing of the twin.
fn real_table_game(
    mut cfg: marineblue::game::GameConfig,
    camera: &marineblue::hw::camera::CameraSpec,
    port: &marineblue::hw::port::PortSpec,
    person: Option<String>,
    vision: Option<PathBuf>,
    robot: Option<PathBuf>,
) -> anyhow::Result<marineblue::game::Report> {
    use marineblue::hw::{camera::CameraSpec, port::PortSpec};
    let (
        CameraSpec::File(_)
        | CameraSpec::Dir(_)
        | CameraSpec::Http { .. }
        | CameraSpec::V4l2 { .. },
        false,
        Some(person),
    ) = (camera, *port == PortSpec::Twin, person)
    else {
        anyhow::bail!(
            "a game off the twin needs a real camera (--camera file:|dir:|http://…), a real port (--port serial:…|record:FILE|print) and --opponent person (or the served twin's http://…/api/person); the twin's in-process person cannot sit at a real board"
        );
    };
    let (Some(vision), Some(robot)) = (vision, robot) else {
        anyhow::bail!(
            "a game off the twin needs --vision FILE and --robot FILE (from `calibrate vision --camera …` and `calibrate robot`)"
        );
    };
    let vision = marineblue::vision::calibration::VisionCalibration::load(&vision)?;
    let robot = marineblue::robot::calibration::RobotCalibration::load(&robot)?;
    let table = marineblue::hw::HardwareTable {
        camera: camera
            .open(Some(vision.resolution))
            .map_err(anyhow::Error::msg)?,
        port: port.open().map_err(anyhow::Error::msg)?,
        opponent: if person.starts_with("http://") {
            Box::new(
                marineblue::hw::person::RemotePerson::new(&person).map_err(anyhow::Error::msg)?,
            )
        } else {
            Box::new(marineblue::hw::person::TerminalPerson::new())
        },
        clock: Box::new(marineblue::hw::WallClock::default()),
    };
    cfg.opponent_name = if person.starts_with("http://") {
        format!("the twin's person at {person}")
    } else {
        "person".into()
    };
    Ok(marineblue::game::play_on(
        &cfg,
        Box::new(table),
        vision,
        robot,
        0.0,
    )?)
}

/// What `--resume DIR` continues: the game in DIR/game.pgn, on the scene,
/// seed and colour its tags name (flags that say otherwise are refused).
struct Resumed {
    start: shakmaty::Chess,
    moves: Vec<shakmaty::Move>,
    scene: PathBuf,
    seed: Option<u64>,
    robot_color: String,
}

fn resume_record(
    dir: &Path,
    scene: Option<PathBuf>,
    seed: Option<u64>,
    robot_color: Option<String>,
) -> anyhow::Result<Resumed> {
    let path = dir.join("game.pgn");
    let text = marineblue::files::read_text_bounded(&path, marineblue::files::MAX_PGN_BYTES)
        .with_context(|| format!("--resume: cannot read {}", path.display()))?;
    let g = marineblue::pgn::parse(&text)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
        .into_iter()
        .next()
        .ok_or_else(|| anyhow::anyhow!("{}: no game in the file", path.display()))?;
    let result = g.tag("Result").unwrap_or(g.result.as_str());
    if result != "*" {
        anyhow::bail!(
            "{}: the game is over ({result}): nothing to resume (start a new one with --out)",
            path.display()
        );
    }
    let conflict = |flag: &str, given: &str, tag: &str| {
        anyhow::anyhow!(
            "--resume {}: the game was played with {flag} {tag}, not {given} (leave {flag} out to continue it)",
            dir.display()
        )
    };
    let scene = match (scene, g.tag("Scene")) {
        (Some(s), Some(t)) if s != Path::new(t) => {
            return Err(conflict("--scene", &s.display().to_string(), t))
        }
        (Some(s), _) => s,
        (None, Some(t)) => PathBuf::from(t),
        (None, None) => marineblue::scene::DEFAULT_SCENE_PATH.into(),
    };
    let tag_seed =
        match g.tag("Seed") {
            Some(t) => Some(t.parse::<u64>().map_err(|_| {
                anyhow::anyhow!("{}: Seed tag {t:?} is not a number", path.display())
            })?),
            None => None,
        };
    let seed = match (seed, tag_seed) {
        (Some(s), Some(t)) if s != t => {
            return Err(conflict("--seed", &s.to_string(), &t.to_string()))
        }
        (s, t) => s.or(t),
    };
    let robot_color = match (robot_color, g.tag("RobotColor")) {
        (Some(c), Some(t)) if c != t => return Err(conflict("--robot-color", &c, t)),
        (Some(c), _) => c,
        (None, Some(t)) => t.to_string(),
        (None, None) => "black".into(),
    };
    Ok(Resumed {
        start: g.start,
        moves: g.moves,
        scene,
        seed,
        robot_color,
    })
}

fn print_report(report: &marineblue::game::Report, out: &Path, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
                    "{} ({}) after {} plies; robot moves {}, placement max {:.2} mm mean {:.2} mm; vision mismatches {}; unrecovered faults {}; {:.0} s simulated in {:.1} s",
                    report.result, report.termination, report.plies, report.robot_moves, report.max_placement_error_mm,
                    report.mean_placement_error_mm, report.vision_mismatches, report.unrecovered_faults, report.sim_seconds, report.wall_seconds
                );
        println!(
            "final position {}\nrecords: {}/game.pgn, {}/report.json",
            report.final_fen,
            out.display(),
            out.display()
        );
        for f in &report.faults {
            println!("fault at ply {}: {} — {}", f.ply, f.kind, f.message);
        }
    }
    Ok(())
}

/// A duration in seconds: finite, 1 s to a day.
fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && (1.0..=86_400.0).contains(&x) => Ok(x),
        _ => Err(format!("{s:?}: expected seconds, 1 to 86400")),
    }
}

fn parse_bump(s: &str) -> Result<(usize, [f64; 2]), String> {
    let bad = || format!("{s:?}: expected PLY:DX,DY (e.g. 4:12,0)");
    let (ply, d) = s.split_once(':').ok_or_else(bad)?;
    let (dx, dy) = d.split_once(',').ok_or_else(bad)?;
    Ok((
        ply.parse().map_err(|_| bad())?,
        [
            dx.parse().map_err(|_| bad())?,
            dy.parse().map_err(|_| bad())?,
        ],
    ))
}

fn parse_linger(s: &str) -> Result<(usize, f64), String> {
    let bad = || format!("{s:?}: expected PLY:SECONDS (e.g. 3:4)");
    let (ply, t) = s.split_once(':').ok_or_else(bad)?;
    Ok((
        ply.parse().map_err(|_| bad())?,
        t.parse().map_err(|_| bad())?,
    ))
}

/// Creates the folder a file is to be written in.
fn create_parent(file: &Path) -> anyhow::Result<()> {
    if let Some(dir) = file.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    Ok(())
}

/// `white` or `black`.
fn parse_color(flag: &str, value: &str) -> anyhow::Result<shakmaty::Color> {
    match value {
        "white" => Ok(shakmaty::Color::White),
        "black" => Ok(shakmaty::Color::Black),
        c => anyhow::bail!("{flag} {c:?}: expected white or black"),
    }
}
