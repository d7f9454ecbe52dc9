//! Playing one shard of a campaign: each game a `marineblue play` child
//! process (a panic or a crash is recorded with its exit, never lost), a
//! worker per core, one JSON line per game appended to the shard's results
//! file, games already recorded skipped, artefacts kept for failing games.

use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

use super::spec::{shell_line, PlannedGame, Spec};
use super::Shard;

/// The longest one game may take before it is killed and recorded as such.
pub const GAME_TIMEOUT: Duration = Duration::from_secs(30 * 60);

/// How a shard runs.
pub struct RunConfig {
    pub spec: Spec,
    pub out: PathBuf,
    pub shard: Shard,
    /// Games at once (one per core by default).
    pub jobs: usize,
    /// The `marineblue` program the games run with.
    pub program: PathBuf,
    /// Show a progress bar on standard error.
    pub progress: bool,
}

/// What a shard did.
#[derive(Debug, Default, Clone, Copy)]
pub struct ShardSummary {
    pub planned: usize,
    pub skipped: usize,
    pub played: usize,
    pub failed: usize,
}

/// The results file of a shard.
pub fn results_path(out: &Path, shard: Shard) -> PathBuf {
    out.join("results")
        .join(format!("shard-{}-of-{}.jsonl", shard.index, shard.count))
}

/// Every game index already recorded in any results file under `out`.
pub fn recorded_indices(out: &Path) -> BTreeSet<usize> {
    super::report::read_results(out)
        .0
        .iter()
        .filter_map(|v| v["index"].as_u64().map(|i| i as usize))
        .collect()
}

/// Plays the shard's games not yet recorded.
///
/// # Errors
/// The out folder or the results file cannot be written.
pub fn run(cfg: &RunConfig) -> Result<ShardSummary, String> {
    let results = results_path(&cfg.out, cfg.shard);
    let dir = results.parent().unwrap_or(&cfg.out).to_owned();
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let plan = json!({
        "name": cfg.spec.name,
        "spec": cfg.spec.path,
        "games_planned": cfg.spec.games(),
        "scenes": cfg.spec.scenes,
        "seeds": cfg.spec.seeds.len(),
        "max_plies": cfg.spec.max_plies,
        "robot_engine": cfg.spec.robot_engine,
        "opponent": cfg.spec.opponent,
        "faults": cfg.spec.faults,
    });
    crate::files::write_atomic(
        &cfg.out.join("campaign.json"),
        format!(
            "{}\n",
            serde_json::to_string_pretty(&plan).unwrap_or_default()
        )
        .as_bytes(),
    )
    .map_err(|e| format!("{}: {e}", cfg.out.join("campaign.json").display()))?;

    let done = recorded_indices(&cfg.out);
    let mine: Vec<PlannedGame> = (0..cfg.spec.games())
        .filter(|i| cfg.shard.owns(*i))
        .filter_map(|i| cfg.spec.game(i))
        .collect();
    let todo: Vec<PlannedGame> = mine
        .iter()
        .filter(|g| !done.contains(&g.index))
        .cloned()
        .collect();
    let mut summary = ShardSummary {
        planned: mine.len(),
        skipped: mine.len() - todo.len(),
        ..ShardSummary::default()
    };
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&results)
        .map_err(|e| format!("{}: {e}", results.display()))?;
    let file = Arc::new(Mutex::new(file));
    let bar = if cfg.progress {
        let b = indicatif::ProgressBar::new(todo.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} games, {msg} ({elapsed}, ~{eta} left)",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        b.set_prefix(format!("shard {}/{}", cfg.shard.index, cfg.shard.count));
        b.set_message("0 failed");
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let next = AtomicUsize::new(0);
    let failed = AtomicUsize::new(0);
    let write_error: Mutex<Option<String>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..cfg.jobs.max(1).min(todo.len().max(1)) {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some(g) = todo.get(k) else { return };
                let line = play_one(cfg, g);
                if line["status"] != "complete" {
                    let f = failed.fetch_add(1, Ordering::SeqCst) + 1;
                    bar.set_message(format!("{f} failed"));
                }
                let text = format!("{line}\n");
                let r = file.lock().map_err(|e| e.to_string()).and_then(|mut f| {
                    f.write_all(text.as_bytes())
                        .and_then(|_| f.sync_data())
                        .map_err(|e| e.to_string())
                });
                if let Err(e) = r {
                    if let Ok(mut w) = write_error.lock() {
                        w.get_or_insert(format!("{}: {e}", results.display()));
                    }
                    return;
                }
                bar.inc(1);
            });
        }
    });
    bar.finish_and_clear();
    if let Some(e) = write_error.into_inner().ok().flatten() {
        return Err(e);
    }
    summary.played = todo.len();
    summary.failed = failed.load(Ordering::SeqCst);
    Ok(summary)
}

/// Plays one game and makes its result line.
fn play_one(cfg: &RunConfig, g: &PlannedGame) -> Value {
    let game_dir = cfg.out.join("games").join(format!("{:06}", g.index));
    let args = cfg.spec.play_args(g, &game_dir);
    let replay_args = cfg
        .spec
        .play_args(g, Path::new(&format!("out/replay-{:06}", g.index)));
    let replay_command = shell_line("marineblue", &replay_args);
    let t0 = Instant::now();
    let outcome = run_with_timeout(&cfg.program, &args, GAME_TIMEOUT);
    let wall = t0.elapsed().as_secs_f64();
    let mut line = json!({
        "index": g.index,
        "scene": g.scene,
        "seed": g.seed,
        "opponent": cfg.spec.opponent,
        "robot_engine": cfg.spec.robot_engine,
        "max_plies": cfg.spec.max_plies,
        "faults_planned": g.faults,
        "replay_command": replay_command,
        "process_wall_seconds": wall,
    });
    let (status, exit, stdout, stderr) = match outcome {
        Ok((code, out, err)) => (code, code, out, err),
        Err(e) => (None, None, Vec::new(), e.into_bytes()),
    };
    line["exit_code"] = json!(exit);
    let report: Option<Value> = serde_json::from_slice(&stdout).ok();
    let tail = |b: &[u8]| {
        let s = String::from_utf8_lossy(b);
        let t: Vec<&str> = s.lines().rev().take(6).collect();
        t.into_iter().rev().collect::<Vec<_>>().join("\n")
    };
    match (&report, status) {
        (Some(r), Some(code)) => {
            let faults = r["faults"].as_array().cloned().unwrap_or_default();
            let mut by_kind = serde_json::Map::new();
            for f in &faults {
                let k = f["kind"].as_str().unwrap_or("?").to_string();
                let e = by_kind.entry(k).or_insert(json!(0));
                *e = json!(e.as_u64().unwrap_or(0) + 1);
            }
            let safety: Vec<usize> = faults
                .iter()
                .filter(|f| f["kind"] == "safety")
                .filter_map(|f| f["ply"].as_u64().map(|p| p as usize))
                .collect();
            // The twin's own count of pauses with nothing there; from a
            // game that does not give it, a pause counts as real only at
            // the ply where the twin sent a hand in.
            let intruded = g.faults.intrude.map(|(p, _)| p);
            let false_pauses = r["false_safety_pauses"].as_u64().map_or_else(
                || safety.iter().filter(|p| Some(**p) != intruded).count(),
                |n| n as usize,
            );
            let unrecovered: Vec<String> = faults
                .iter()
                .filter(|f| f["recovered"] == false)
                .map(|f| {
                    format!(
                        "{}: {}",
                        f["kind"].as_str().unwrap_or("?"),
                        f["message"].as_str().unwrap_or("")
                    )
                })
                .collect();
            let placements: Vec<Value> = r["moves"]
                .as_array()
                .map(|m| {
                    m.iter()
                        .filter_map(|p| p.get("placement_error_mm").cloned())
                        .filter(|v| !v.is_null())
                        .collect()
                })
                .unwrap_or_default();
            let complete = code == 0 && r["termination"] != "fault" && unrecovered.is_empty();
            for k in [
                "result",
                "termination",
                "plies",
                "robot_moves",
                "max_placement_error_mm",
                "mean_placement_error_mm",
                "pieces_knocked_over",
                "vision_mismatches",
                "unrecovered_faults",
                "sim_seconds",
                "wall_seconds",
                "sim_to_wall",
                "wall_breakdown",
            ] {
                line[k] = r[k].clone();
            }
            line["placement_errors_mm"] = json!(placements);
            line["faults_by_kind"] = Value::Object(by_kind);
            // The game's own count of pauses (a ply may pause more than
            // once); from a game that does not give it, one per safety fault.
            line["safety_pauses"] = r["safety_pauses"]
                .as_u64()
                .map_or_else(|| json!(safety.len()), |n| json!(n));
            line["false_safety_pauses"] = json!(false_pauses);
            line["status"] = json!(if complete { "complete" } else { "fault" });
            if !complete {
                line["error"] = json!(if unrecovered.is_empty() {
                    tail(&stderr)
                } else {
                    unrecovered.join("; ")
                });
            }
        }
        _ => {
            line["status"] = json!("lost");
            line["error"] = json!(match status {
                Some(code) => format!("exit {code}, no report: {}", tail(&stderr)),
                None => format!("no exit status (killed or timed out): {}", tail(&stderr)),
            });
        }
    }
    if line["status"] == "complete" {
        let _ = std::fs::remove_dir_all(&game_dir);
    } else {
        let _ = std::fs::create_dir_all(&game_dir);
        let _ = std::fs::write(game_dir.join("stderr.txt"), &stderr);
        let _ = std::fs::write(game_dir.join("replay.sh"), format!("{replay_command}\n"));
        line["artefacts"] = json!(game_dir);
    }
    line
}

/// What a child process left: its exit code (none if killed by a signal
/// or the deadline), standard output and error.
type Finished = (Option<i32>, Vec<u8>, Vec<u8>);

/// Runs a child with a deadline.
fn run_with_timeout(
    program: &Path,
    args: &[String],
    timeout: Duration,
) -> Result<Finished, String> {
    use std::io::Read;
    let mut command = Command::new(program);
    // One game per core: Mesa's software rasterizer then renders on the
    // game's own thread, the same frames for ≈ 12 % less processor time than
    // with its worker threads contending for the same cores. A user's own
    // setting is kept.
    if std::env::var_os("LP_NUM_THREADS").is_none() {
        command.env("LP_NUM_THREADS", "1");
    }
    let mut child = command
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", program.display()))?;
    let mut out = child.stdout.take();
    let mut err = child.stderr.take();
    let t_out = std::thread::spawn(move || {
        let mut b = Vec::new();
        if let Some(o) = out.as_mut() {
            let _ = o.read_to_end(&mut b);
        }
        b
    });
    let t_err = std::thread::spawn(move || {
        let mut b = Vec::new();
        if let Some(e) = err.as_mut() {
            let _ = e.take(1 << 20).read_to_end(&mut b);
        }
        b
    });
    let t0 = Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(s)) => break Some(s),
            Ok(None) if t0.elapsed() > timeout => {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => return Err(e.to_string()),
        }
    };
    let stdout = t_out.join().unwrap_or_default();
    let mut stderr = t_err.join().unwrap_or_default();
    match status {
        None => {
            stderr.extend_from_slice(format!("\nkilled after {} s", timeout.as_secs()).as_bytes())
        }
        Some(s) => {
            use std::os::unix::process::ExitStatusExt;
            if let Some(sig) = s.signal() {
                stderr.extend_from_slice(format!("\nkilled by signal {sig}").as_bytes());
            }
        }
    }
    Ok((status.and_then(|s| s.code()), stdout, stderr))
}
