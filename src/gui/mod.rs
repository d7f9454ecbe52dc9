//! `marineblue gui`: the paper's GUI layer as a local web page. A small
//! axum server (bound to localhost unless told otherwise) serves the page,
//! its script and style (embedded in the binary: it works offline), the
//! workbench's state as JSON and its images as PNG, and passes the page's
//! actions to the worker thread that owns the [`workbench::Workbench`].
//!
//! Routes:
//! - `GET /` the page; `GET /app.js`, `GET /style.css`
//! - `GET /api/state` everything the page shows (JSON)
//! - `GET /api/image/{name}` `frame`, `classes`, `overlay`, `calibration-frame`,
//!   `calibration-classes`, `calibration-overlay` (PNG)
//! - `POST /api/action` one [`workbench::Action`] as JSON; answers
//!   `{"ok": true, "message": …}` or, with status 400, `{"ok": false, "error": …}`
//!
//! Every request passes [`guard::Access`] first: the Host and Origin of the
//! page itself, JSON actions only, and a per-run token beyond loopback.
//! Saves go only into the out folder under plain names; engine programs
//! only from the `--engine-allow` list (see [`workbench::Allowed`]).

pub mod guard;
pub mod person;
pub mod workbench;

use std::net::SocketAddr;
use std::panic::AssertUnwindSafe;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};

use anyhow::Context;
use axum::extract::{DefaultBodyLimit, Path, State};
use axum::http::{header, StatusCode};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde_json::json;

use workbench::{Action, Live, Workbench, WorkbenchConfig};

const INDEX_HTML: &str = include_str!("../../assets/gui/index.html");
const APP_JS: &str = include_str!("../../assets/gui/app.js");
const STYLE_CSS: &str = include_str!("../../assets/gui/style.css");

/// The largest action body served (an action is a few hundred bytes).
const MAX_ACTION_BYTES: usize = 16 * 1024;

type Reply = tokio::sync::oneshot::Sender<Result<String, String>>;

#[derive(Clone)]
struct AppState {
    live: Arc<Mutex<Live>>,
    worker: mpsc::Sender<(Action, Reply)>,
}

/// Starts the workbench (calibrating what was not given), then serves the
/// page on `addr` until the process is stopped. Prints the address it
/// listens on (useful with port 0).
///
/// # Errors
/// The workbench could not start, or the address cannot be bound.
pub fn run(addr: SocketAddr, cfg: WorkbenchConfig) -> anyhow::Result<()> {
    let (worker, requests) = mpsc::channel::<(Action, Reply)>();
    let (ready, started) = mpsc::channel();
    std::thread::Builder::new()
        .name("workbench".into())
        .spawn(move || match Workbench::new(cfg) {
            Ok(mut wb) => {
                let _ = ready.send(Ok(wb.live()));
                serve_actions(&mut wb, &requests);
            }
            Err(e) => {
                let _ = ready.send(Err(e.to_string()));
            }
        })
        .context("cannot start the workbench thread")?;
    let live = started
        .recv()
        .context("the workbench thread stopped while starting")?
        .map_err(|e| anyhow::anyhow!("the workbench could not start: {e}"))?;
    let app = router(AppState { live, worker });
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the server's runtime")?;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .with_context(|| format!("cannot listen on {addr} (in use? try --addr 127.0.0.1:0)"))?;
        let local = listener.local_addr()?;
        let token = if local.ip().is_loopback() {
            None
        } else {
            Some(guard::new_token().context("cannot make the access token")?)
        };
        let url = match &token {
            None => format!("http://{local}/"),
            Some(t) => {
                eprintln!(
                    "warning: serving on {local}, not localhost: whoever has the address with its token can drive the arm"
                );
                format!("http://{local}/?token={t}")
            }
        };
        let access = Arc::new(guard::Access::new(local, token));
        let app = app.layer(axum::middleware::from_fn_with_state(access, guard::guard));
        println!("marineblue gui: open {url}");
        axum::serve(listener, app)
            .await
            .context("the server stopped")
    })
}

/// The worker: answers actions in order; while a game is playing, plays
/// a ply whenever no action waits. A panic in an action is reported to the
/// page and the game paused; the server goes on.
fn serve_actions(wb: &mut Workbench, requests: &mpsc::Receiver<(Action, Reply)>) {
    loop {
        let next = if wb.wants_to_play() {
            match requests.try_recv() {
                Ok(r) => Some(r),
                Err(mpsc::TryRecvError::Empty) => None,
                Err(mpsc::TryRecvError::Disconnected) => return,
            }
        } else {
            match requests.recv() {
                Ok(r) => Some(r),
                Err(_) => return,
            }
        };
        match next {
            Some((action, reply)) => {
                let r = std::panic::catch_unwind(AssertUnwindSafe(|| wb.act(action)))
                    .unwrap_or_else(|_| {
                        Err("internal error while doing that (a bug: please report it); the game is paused".into())
                    });
                if r.is_err() {
                    let _ =
                        std::panic::catch_unwind(AssertUnwindSafe(|| wb.act(Action::Pause).ok()));
                }
                let _ = reply.send(r);
            }
            None => {
                if std::panic::catch_unwind(AssertUnwindSafe(|| wb.step())).is_err() {
                    let _ =
                        std::panic::catch_unwind(AssertUnwindSafe(|| wb.act(Action::Pause).ok()));
                }
            }
        }
    }
}

fn router(state: AppState) -> Router {
    Router::new()
        .route("/", get(|| async { Html(INDEX_HTML) }))
        .route(
            "/app.js",
            get(|| async { ([(header::CONTENT_TYPE, "text/javascript")], APP_JS) }),
        )
        .route(
            "/style.css",
            get(|| async { ([(header::CONTENT_TYPE, "text/css")], STYLE_CSS) }),
        )
        .route("/api/state", get(state_json))
        .route("/api/image/{name}", get(image_png))
        .route("/api/action", post(action))
        .layer(DefaultBodyLimit::max(MAX_ACTION_BYTES))
        .with_state(state)
}

fn lock(live: &Mutex<Live>) -> std::sync::MutexGuard<'_, Live> {
    live.lock().unwrap_or_else(|e| e.into_inner())
}

async fn state_json(State(app): State<AppState>) -> Response {
    let s = lock(&app.live).state();
    ([(header::CACHE_CONTROL, "no-store")], Json(s)).into_response()
}

async fn image_png(State(app): State<AppState>, Path(name): Path<String>) -> Response {
    let name = name.trim_end_matches(".png");
    match lock(&app.live).png(name) {
        Some(bytes) => (
            [
                (header::CONTENT_TYPE, "image/png"),
                (header::CACHE_CONTROL, "no-store"),
            ],
            bytes.as_ref().clone(),
        )
            .into_response(),
        None => (
            StatusCode::NOT_FOUND,
            format!("no image {name:?} yet (frame, classes, overlay, calibration-frame, calibration-classes, calibration-overlay)"),
        )
            .into_response(),
    }
}

fn refused(status: StatusCode, error: String) -> Response {
    (status, Json(json!({"ok": false, "error": error}))).into_response()
}

async fn action(State(app): State<AppState>, body: String) -> Response {
    let action: Action = match serde_json::from_str(&body) {
        Ok(a) => a,
        Err(e) => return refused(StatusCode::BAD_REQUEST, format!("bad action: {e}")),
    };
    // The answer to the promotion question goes straight to the waiting
    // game: the worker is busy in that very ply.
    if let Action::Promotion { piece } = action {
        return match lock(&app.live).answer_promotion(piece) {
            Ok(message) => Json(json!({"ok": true, "message": message})).into_response(),
            Err(error) => refused(StatusCode::BAD_REQUEST, error),
        };
    }
    let (tx, rx) = tokio::sync::oneshot::channel();
    if app.worker.send((action, tx)).is_err() {
        return refused(
            StatusCode::SERVICE_UNAVAILABLE,
            "the workbench has stopped".into(),
        );
    }
    match rx.await {
        Ok(Ok(message)) => Json(json!({"ok": true, "message": message})).into_response(),
        Ok(Err(error)) => refused(StatusCode::BAD_REQUEST, error),
        Err(_) => refused(
            StatusCode::SERVICE_UNAVAILABLE,
            "the workbench has stopped".into(),
        ),
    }
}
