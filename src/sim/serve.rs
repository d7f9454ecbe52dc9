//! `marineblue twin serve`: the twin as its own process, at the far end of
//! a real serial line and a real camera URL — software-in-the-loop, as
//! PX4 runs its flight code against a simulator.
//!
//! - a pseudo-terminal whose other end behaves as the chosen controller
//!   ([`super::emulate`]): only that controller's answers, at its baud rate
//!   (a host at another rate gets what a UART would give it: garbage);
//! - camera snapshots over HTTP on 127.0.0.1, one rendered frame per GET,
//!   with the scene's sensor effects: `/snapshot.png`, `/snapshot.jpg`
//!   (also mjpg-streamer's `/?action=snapshot` and `/shot.jpg`);
//! - the simulated person at the twin's board, who plays on its own: it
//!   moves once the arm has rested and the board shows the robot's reply
//!   (and first once the robot's controller has been spoken to); or, when
//!   the play side speaks to it (`--opponent http://…/api/person`), when it
//!   is told, hearing "redo your move" and answering "which piece?" as in
//!   the twin's own games;
//! - sim time in lockstep with wall time × `speed` (`PX4_SIM_SPEED_FACTOR`):
//!   the hardware side runs unchanged and finds the world faster.
//!
//! Everything runs on one thread that owns the world; the HTTP server
//! hands it jobs. Nothing here decides anything for the play side.

use std::io::Write;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::Context;
use image::RgbImage;
use shakmaty::{Board, Chess, Color, Position, Role, Square};

use super::emulate;
use super::person::{PersonPlan, SimPerson};
use super::World;
use crate::game::HumanSpec;
use crate::render::Camera;
use crate::robot::wiring::{Protocol, Wiring};
use crate::scene::Scene;

/// How long the arm must rest (wall time) before the person, playing on its
/// own, takes the robot's move as made.
pub const ARM_REST_WALL_S: f64 = 2.0;
/// After the game is over, the twin serves this long (wall) for the play
/// side's last looks, then exits.
pub const GAME_OVER_GRACE_S: f64 = 5.0;
/// The most sim time one turn of the loop advances before it looks at the
/// serial line and the HTTP jobs again, s.
const MAX_SIM_PER_TURN_S: f64 = 0.05;
/// Falling further behind than this (sim s) resets the lockstep origin.
const MAX_LAG_S: f64 = 1.0;

/// What `twin serve` runs.
pub struct ServeConfig {
    pub scene: Scene,
    pub seed: u64,
    pub protocol: Protocol,
    pub wiring: Wiring,
    /// The baud rate the twin's controller listens at.
    pub baud: u32,
    pub http: std::net::SocketAddr,
    /// Sim seconds per wall second.
    pub speed: f64,
    pub person: HumanSpec,
    pub robot_color: Color,
}

/// A job for the world's thread.
enum Job {
    Snapshot {
        jpeg: bool,
        reply: tokio::sync::oneshot::Sender<Result<Vec<u8>, String>>,
    },
    Person {
        message: PersonMessage,
        reply: tokio::sync::oneshot::Sender<serde_json::Value>,
    },
    Status {
        reply: tokio::sync::oneshot::Sender<serde_json::Value>,
    },
}

/// What the play side says to the person (`POST /api/person`).
#[derive(Debug, Clone, serde::Deserialize, serde::Serialize, PartialEq)]
#[serde(tag = "say", rename_all = "kebab-case", deny_unknown_fields)]
pub enum PersonMessage {
    YourTurn {
        #[serde(default)]
        robot_played: Option<String>,
    },
    Redo {
        why: String,
    },
    Remind {
        waited_s: f64,
    },
    /// "Set the board up as `board` (a FEN board field)".
    RestoreBoard {
        board: String,
        #[serde(default)]
        wrong: Vec<String>,
    },
    MoveSeen {
        san: String,
    },
    /// "Which piece?" — answered `{"role": "q"|"r"|"b"|"n"|null}`.
    Promotion {
        square: String,
    },
}

/// A pseudo-terminal pair: the twin keeps the controller's end and the
/// port's end open (a host closing its end is not a hang-up).
struct Pty {
    master: OwnedFd,
    _slave: OwnedFd,
    path: String,
}

/// A fresh pseudo-terminal pair: the controller's end (master), the port's
/// end (slave) and the port's path (what a host opens).
///
/// # Errors
/// The system has no pseudo-terminal to give.
pub fn pty_pair() -> std::io::Result<(OwnedFd, OwnedFd, String)> {
    let (mut master, mut slave) = (0, 0);
    // SAFETY: openpty writes two fds into the out-parameters; null name,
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
    if rc != 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: both fds are fresh from openpty and owned from here on.
    let (master, slave) = unsafe { (OwnedFd::from_raw_fd(master), OwnedFd::from_raw_fd(slave)) };
    // SAFETY: ttyname returns a pointer to a static C string, or null.
    let name = unsafe { libc::ttyname(slave.as_raw_fd()) };
    if name.is_null() {
        return Err(std::io::Error::other("the pseudo-terminal has no name"));
    }
    // SAFETY: not null, so a C string.
    let path = unsafe { std::ffi::CStr::from_ptr(name) }
        .to_string_lossy()
        .into_owned();
    Ok((master, slave, path))
}

fn open_pty(baud: u32) -> anyhow::Result<Pty> {
    let (master, slave, path) =
        pty_pair().map_err(|e| anyhow::anyhow!("cannot open a pseudo-terminal: {e}"))?;
    // Raw bytes at the controller's baud rate, as a UART would see them.
    // SAFETY: termios is plain data; the calls get a valid fd and pointer.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        if libc::tcgetattr(slave.as_raw_fd(), &mut t) == 0 {
            libc::cfmakeraw(&mut t);
            let speed = baud_constant(baud).unwrap_or(libc::B9600);
            libc::cfsetispeed(&mut t, speed);
            libc::cfsetospeed(&mut t, speed);
            libc::tcsetattr(slave.as_raw_fd(), libc::TCSANOW, &t);
        }
        let flags = libc::fcntl(master.as_raw_fd(), libc::F_GETFL);
        libc::fcntl(master.as_raw_fd(), libc::F_SETFL, flags | libc::O_NONBLOCK);
    }
    Ok(Pty {
        master,
        _slave: slave,
        path,
    })
}

fn baud_constant(baud: u32) -> Option<libc::speed_t> {
    Some(match baud {
        1200 => libc::B1200,
        2400 => libc::B2400,
        4800 => libc::B4800,
        9600 => libc::B9600,
        19200 => libc::B19200,
        38400 => libc::B38400,
        57600 => libc::B57600,
        115200 => libc::B115200,
        230400 => libc::B230400,
        _ => return None,
    })
}

impl Pty {
    /// The baud rate the port's user set last (termios2 holds it as a
    /// number however it was set).
    fn host_baud(&self) -> Option<u32> {
        // SAFETY: termios2 is plain data; the fd is valid; TCGETS2 fills it.
        unsafe {
            let mut t: libc::termios2 = std::mem::zeroed();
            (libc::ioctl(self.master.as_raw_fd(), libc::TCGETS2, &mut t) == 0).then_some(t.c_ospeed)
        }
    }

    fn read(&self, buf: &mut [u8]) -> usize {
        // SAFETY: buf is a valid writable buffer of its length.
        let n = unsafe { libc::read(self.master.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) };
        usize::try_from(n).unwrap_or(0)
    }

    fn write(&self, bytes: &[u8]) {
        // A full buffer (nobody reading) drops the answer, as a line would.
        // SAFETY: bytes is a valid buffer of its length.
        let _ = unsafe { libc::write(self.master.as_raw_fd(), bytes.as_ptr().cast(), bytes.len()) };
    }
}

/// Runs the twin until killed or until its game is over.
///
/// # Errors
/// No pseudo-terminal, no graphics adapter, the HTTP address in use, the
/// person's engine cannot start.
pub fn run(cfg: ServeConfig) -> anyhow::Result<()> {
    if !(cfg.speed.is_finite() && cfg.speed > 0.0 && cfg.speed <= 100.0) {
        anyhow::bail!("--speed {}: must be within (0, 100]", cfg.speed);
    }
    if baud_constant(cfg.baud).is_none() {
        anyhow::bail!(
            "--baud {}: a pseudo-terminal offers 1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200 or 230400",
            cfg.baud
        );
    }
    let mut world = World::new(&cfg.scene, &Board::default(), cfg.seed);
    let mut camera = Camera::new(&cfg.scene, cfg.seed).context("the twin's camera")?;
    let mut person = SimPerson::new(
        cfg.person.clone(),
        !cfg.robot_color,
        Chess::default(),
        &[],
        PersonPlan::default(),
        cfg.seed,
    )
    .context("the twin's person")?;
    let mut controller = emulate::emulator(cfg.protocol, &cfg.wiring, &world);
    let pty = open_pty(cfg.baud)?;

    let (jobs_tx, jobs) = mpsc::channel::<Job>();
    let (bound_tx, bound) = mpsc::channel();
    let http = cfg.http;
    std::thread::Builder::new()
        .name("twin-http".into())
        .spawn(move || serve_http(http, jobs_tx, bound_tx))
        .context("cannot start the HTTP thread")?;
    let local = bound
        .recv()
        .context("the HTTP thread stopped while starting")?
        .map_err(anyhow::Error::msg)?;

    let mut out = std::io::stdout().lock();
    writeln!(out, "port: {}", pty.path)?;
    writeln!(out, "camera: http://{local}/snapshot.png")?;
    writeln!(out, "person: http://{local}/api/person")?;
    out.flush()?;
    drop(out);
    eprintln!(
        "twin serve: {} controller at {} baud on {}; {}× wall time; the person plays {} ({})",
        cfg.protocol.name(),
        cfg.baud,
        pty.path,
        cfg.speed,
        if cfg.robot_color == Color::Black {
            "white"
        } else {
            "black"
        },
        person.name()
    );

    let step_s = world.clock.step_s();
    let (mut wall0, mut sim0) = (Instant::now(), world.clock.now_s());
    let mut frame = RgbImage::new(1, 1);
    let mut buf = [0u8; 1024];
    let mut answers = Vec::new();
    let mut spoken_to: Option<Instant> = None;
    let mut truth = TwinRecord::default();
    let mut told = false;
    let mut arm_moved_at = Instant::now();
    let mut last_look = Instant::now();
    let mut last_request = Instant::now();
    let mut game_over_at: Option<Instant> = None;
    let mut lag_warned = false;
    loop {
        // The serial line.
        let n = pty.read(&mut buf);
        if n > 0 {
            spoken_to.get_or_insert_with(Instant::now);
            if pty.host_baud().is_none_or(|b| b == cfg.baud) {
                controller.feed(&buf[..n], &mut world, &mut answers);
            } else {
                // Framing errors both ways: the host's bytes are noise to
                // the controller, and whatever it sends back is noise too.
                answers.extend(std::iter::repeat_n(0xF8u8, n.min(8)));
            }
        }
        // The HTTP jobs.
        while let Ok(job) = jobs.try_recv() {
            last_request = Instant::now();
            match job {
                Job::Snapshot { jpeg, reply } => {
                    let r = camera
                        .capture_into(&world, &mut frame)
                        .map_err(|e| e.to_string())
                        .and_then(|_| encode(&frame, jpeg));
                    let _ = reply.send(r);
                }
                Job::Person { message, reply } => {
                    told = true;
                    let _ = reply.send(hear(&mut person, &mut world, message));
                    truth.book(&person, &world);
                }
                Job::Status { reply } => {
                    let _ = reply.send(serde_json::json!({
                        "sim_s": world.clock.now_s(),
                        "speed": cfg.speed,
                        "protocol": cfg.protocol.name(),
                        "moving": world.arm.is_moving(),
                        "servo_units": (0..5)
                            .map(|i| world.arm.commanded_units(i).round())
                            .collect::<Vec<f64>>(),
                        "servo_powered": (0..5)
                            .map(|i| world.arm.controller.params(i).is_some_and(|p| p.powered))
                            .collect::<Vec<bool>>(),
                        "person_plies": person.plies(),
                        "true_board": world.true_board().to_string(),
                        "pieces_knocked_over": world.knocked_over(),
                        "robot_moves": truth.robot_moves,
                        "max_placement_error_mm": truth.max_placement_error_mm(),
                    }));
                }
            }
        }
        // Time, in lockstep with the wall × speed.
        let due = sim0 + wall0.elapsed().as_secs_f64() * cfg.speed;
        let turn_end = world.clock.now_s() + MAX_SIM_PER_TURN_S;
        let mut stepped = false;
        while world.clock.now_s() + step_s <= due.min(turn_end) {
            controller.step(step_s, &mut world, &mut answers);
            world.step();
            stepped = true;
        }
        if due - world.clock.now_s() > MAX_LAG_S {
            if !lag_warned {
                eprintln!(
                    "twin serve: the simulation cannot keep up with {}× wall time; it runs as fast as it can",
                    cfg.speed
                );
                lag_warned = true;
            }
            (wall0, sim0) = (Instant::now(), world.clock.now_s());
        }
        if !answers.is_empty() {
            pty.write(&answers);
            answers.clear();
        }
        if world.arm.is_moving() {
            arm_moved_at = Instant::now();
        }
        // The person at the board, once a second at most.
        let rested = arm_moved_at.elapsed().as_secs_f64() >= ARM_REST_WALL_S;
        if last_look.elapsed() >= Duration::from_millis(250) && rested && !world.hand.is_busy() {
            last_look = Instant::now();
            let _ = person.look(&world);
            truth.book(&person, &world);
            let mine = person.position().turn() == person.color;
            // On its own only once the robot's side has had time to speak to it.
            let awake = spoken_to.is_some_and(|t| t.elapsed().as_secs_f64() >= ARM_REST_WALL_S);
            if !told && awake && mine && !person.position().is_game_over() {
                if let Err(e) = person.your_turn(&mut world) {
                    eprintln!("twin serve: the person does not move: {e}");
                }
                truth.book(&person, &world);
            }
            if person.position().is_game_over() && game_over_at.is_none() {
                eprintln!(
                    "twin serve: the game is over ({:?}); serving {GAME_OVER_GRACE_S} s more",
                    person.position().outcome()
                );
                game_over_at = Some(Instant::now());
            }
        }
        if let Some(t) = game_over_at {
            if t.elapsed().as_secs_f64() > GAME_OVER_GRACE_S
                && last_request.elapsed().as_secs_f64() > GAME_OVER_GRACE_S / 2.0
            {
                eprintln!(
                    "twin serve: {} robot moves, placement max {:.2} mm, {} pieces knocked over",
                    truth.robot_moves.len(),
                    truth.max_placement_error_mm(),
                    world.knocked_over()
                );
                return Ok(());
            }
        }
        if !stepped && n == 0 {
            std::thread::sleep(Duration::from_micros(500));
        }
    }
}

/// What the twin measures of the robot's moves (its ground truth; the play
/// side never sees it, tests and benches read it from `/api/status`).
#[derive(Debug, Default)]
struct TwinRecord {
    /// Moves of the game already looked at.
    booked: usize,
    robot_moves: Vec<serde_json::Value>,
}

impl TwinRecord {
    /// Measures every robot move the person has booked since the last call.
    fn book(&mut self, person: &SimPerson, world: &World) {
        let robot = !person.color;
        let moves = person.moves();
        let mut pos = Chess::default();
        for (i, m) in moves.iter().enumerate() {
            if i >= self.booked && pos.turn() == robot {
                let to = match m {
                    shakmaty::Move::Castle { king, rook } => Square::from_coords(
                        if rook.file() > king.file() {
                            shakmaty::File::G
                        } else {
                            shakmaty::File::C
                        },
                        king.rank(),
                    ),
                    other => other.to(),
                };
                let error = world
                    .piece_on(to)
                    .map(|p| world.offset_from_square_mm(p, to));
                self.robot_moves.push(serde_json::json!({
                    "ply": i + 1,
                    "uci": m.to_uci(shakmaty::CastlingMode::Standard).to_string(),
                    "placement_error_mm": error,
                }));
            }
            pos.play_unchecked(*m);
        }
        self.booked = moves.len();
    }

    fn max_placement_error_mm(&self) -> f64 {
        self.robot_moves
            .iter()
            .filter_map(|m| m["placement_error_mm"].as_f64())
            .fold(0.0, f64::max)
    }
}

/// The person hears the play side.
fn hear(person: &mut SimPerson, world: &mut World, message: PersonMessage) -> serde_json::Value {
    match message {
        PersonMessage::YourTurn { .. } => match person.your_turn(world) {
            Ok(()) => serde_json::json!({ "ok": true }),
            Err(e) => serde_json::json!({ "ok": false, "error": e }),
        },
        PersonMessage::Redo { .. } => {
            person.redo(world);
            serde_json::json!({ "ok": true })
        }
        PersonMessage::Remind { waited_s } => {
            person
                .log
                .push(format!("heard a reminder after {waited_s:.0} s"));
            serde_json::json!({ "ok": true })
        }
        PersonMessage::RestoreBoard { board, .. } => match board.parse::<shakmaty::Board>() {
            Ok(b) => {
                person.restore(world, &b);
                serde_json::json!({ "ok": true })
            }
            Err(e) => serde_json::json!({ "ok": false, "error": format!("board {board}: {e}") }),
        },
        PersonMessage::MoveSeen { .. } => serde_json::json!({ "ok": true }),
        PersonMessage::Promotion { square } => {
            let asked = square.parse::<Square>().ok();
            let role = person
                .promotion()
                .filter(|_| asked.is_some())
                .map(|r: Role| r.char().to_string());
            serde_json::json!({ "role": role })
        }
    }
}

fn encode(frame: &RgbImage, jpeg: bool) -> Result<Vec<u8>, String> {
    let mut bytes = Vec::new();
    if jpeg {
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, 92)
            .encode_image(frame)
            .map_err(|e| e.to_string())?;
    } else {
        use image::ImageEncoder;
        image::codecs::png::PngEncoder::new_with_quality(
            &mut bytes,
            image::codecs::png::CompressionType::Fast,
            image::codecs::png::FilterType::Sub,
        )
        .write_image(
            frame.as_raw(),
            frame.width(),
            frame.height(),
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| e.to_string())?;
    }
    Ok(bytes)
}

/// The HTTP side: snapshots, the person's ears, a status page.
fn serve_http(
    addr: std::net::SocketAddr,
    jobs: mpsc::Sender<Job>,
    bound: mpsc::Sender<Result<std::net::SocketAddr, String>>,
) {
    use axum::extract::{DefaultBodyLimit, State};
    use axum::http::{header, StatusCode};
    use axum::response::{IntoResponse, Response};
    use axum::routing::{get, post};
    use axum::{Json, Router};
    use std::sync::Arc;

    type Jobs = Arc<std::sync::Mutex<mpsc::Sender<Job>>>;

    async fn snapshot(jobs: Jobs, jpeg: bool) -> Response {
        let (tx, rx) = tokio::sync::oneshot::channel();
        let sent = jobs
            .lock()
            .map(|j| j.send(Job::Snapshot { jpeg, reply: tx }).is_ok())
            .unwrap_or(false);
        match (sent, rx.await) {
            (true, Ok(Ok(bytes))) => (
                [
                    (
                        header::CONTENT_TYPE,
                        if jpeg { "image/jpeg" } else { "image/png" },
                    ),
                    (header::CACHE_CONTROL, "no-store"),
                ],
                bytes,
            )
                .into_response(),
            (true, Ok(Err(e))) => (StatusCode::INTERNAL_SERVER_ERROR, e).into_response(),
            _ => (StatusCode::SERVICE_UNAVAILABLE, "the twin has stopped").into_response(),
        }
    }
    async fn png(State(j): State<Jobs>) -> Response {
        snapshot(j, false).await
    }
    async fn jpg(State(j): State<Jobs>) -> Response {
        snapshot(j, true).await
    }
    async fn root(
        State(j): State<Jobs>,
        axum::extract::RawQuery(q): axum::extract::RawQuery,
    ) -> Response {
        if q.as_deref() == Some("action=snapshot") {
            snapshot(j, true).await
        } else {
            (
                StatusCode::OK,
                [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
                "marineblue twin: GET /snapshot.png, /snapshot.jpg, /?action=snapshot, /shot.jpg; GET /api/status; POST /api/person\n",
            )
                .into_response()
        }
    }
    async fn person(State(j): State<Jobs>, body: Json<PersonMessage>) -> Response {
        let (tx, rx) = tokio::sync::oneshot::channel();
        let sent = j
            .lock()
            .map(|j| {
                j.send(Job::Person {
                    message: body.0,
                    reply: tx,
                })
                .is_ok()
            })
            .unwrap_or(false);
        match (sent, rx.await) {
            (true, Ok(v)) => Json(v).into_response(),
            _ => (StatusCode::SERVICE_UNAVAILABLE, "the twin has stopped").into_response(),
        }
    }
    async fn status(State(j): State<Jobs>) -> Response {
        let (tx, rx) = tokio::sync::oneshot::channel();
        let sent = j
            .lock()
            .map(|j| j.send(Job::Status { reply: tx }).is_ok())
            .unwrap_or(false);
        match (sent, rx.await) {
            (true, Ok(v)) => Json(v).into_response(),
            _ => (StatusCode::SERVICE_UNAVAILABLE, "the twin has stopped").into_response(),
        }
    }

    let rt = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            let _ = bound.send(Err(format!("cannot start the HTTP runtime: {e}")));
            return;
        }
    };
    rt.block_on(async move {
        let listener = match tokio::net::TcpListener::bind(addr).await {
            Ok(l) => l,
            Err(e) => {
                let _ = bound.send(Err(format!(
                    "cannot listen on {addr}: {e} (in use? try --http 127.0.0.1:0)"
                )));
                return;
            }
        };
        let Ok(local) = listener.local_addr() else {
            let _ = bound.send(Err("no local address".into()));
            return;
        };
        let access = Arc::new(crate::gui::guard::Access::new(local, None));
        let app = Router::new()
            .route("/", get(root))
            .route("/snapshot.png", get(png))
            .route("/snapshot.jpg", get(jpg))
            .route("/shot.jpg", get(jpg))
            .route("/api/status", get(status))
            .route("/api/person", post(person))
            .layer(DefaultBodyLimit::max(4096))
            .with_state(Arc::new(std::sync::Mutex::new(jobs)))
            .layer(axum::middleware::from_fn_with_state(
                access,
                crate::gui::guard::guard,
            ));
        let _ = bound.send(Ok(local));
        let _ = axum::serve(listener, app).await;
    });
}
