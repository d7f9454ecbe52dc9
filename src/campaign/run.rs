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
    let workers = cfg.jobs.max(1).min(todo.len().max(1));
    // One game per core: each worker's games stay on a processor of their
    // own, where there are enough for every worker and this process may
    // use all of them (a container's processor quota below its processor
    // set leaves games where the kernel puts them).
    let cpus = allowed_cpus();
    let usable = std::thread::available_parallelism().map_or(1, |n| n.get());
    let pinned = workers > 1 && workers <= cpus.len() && usable >= cpus.len();
    let work = |cpu: Option<usize>| loop {
        let k = next.fetch_add(1, Ordering::SeqCst);
        let Some(g) = todo.get(k) else { return };
        let line = play_one(cfg, g, cpu);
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
    };
    std::thread::scope(|s| {
        for w in 0..workers {
            let cpu = pinned.then(|| cpus.get(w).copied()).flatten();
            let work = &work;
            s.spawn(move || work(cpu));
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
fn play_one(cfg: &RunConfig, g: &PlannedGame, cpu: Option<usize>) -> Value {
    let game_dir = cfg.out.join("games").join(format!("{:06}", g.index));
    let args = cfg.spec.play_args(g, &game_dir);
    let replay_args = cfg
        .spec
        .play_args(g, Path::new(&format!("out/replay-{:06}", g.index)));
    let replay_command = shell_line("marineblue", &replay_args);
    let t0 = Instant::now();
    let outcome = run_game_process(&cfg.program, &args, GAME_TIMEOUT, cpu);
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
        Ok(f) => {
            line["process_cpu_seconds"] = json!(f.cpu_seconds);
            (f.code, f.code, f.stdout, f.stderr)
        }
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

/// What a game's process left.
#[derive(Debug, Clone, Default)]
pub struct Finished {
    /// Its exit code: none if killed by a signal or the deadline.
    pub code: Option<i32>,
    pub stdout: Vec<u8>,
    pub stderr: Vec<u8>,
    /// Processor seconds it used, user and system, all its threads.
    pub cpu_seconds: f64,
}

/// The processors this process may run on (its affinity mask), in order.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: sched_getaffinity fills one plain bit set of the size given.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let size = std::mem::size_of::<libc::cpu_set_t>();
    if unsafe { libc::sched_getaffinity(0, size, &mut set) } != 0 {
        return Vec::new();
    }
    (0..libc::CPU_SETSIZE as usize)
        // SAFETY: `cpu` is below CPU_SETSIZE, the set's size.
        .filter(|&cpu| unsafe { libc::CPU_ISSET(cpu, &set) })
        .collect()
}

/// Runs one game's `marineblue play` (or any child) as a campaign does,
/// with a deadline: Mesa's software rasterizer on the game's own thread
/// (`LP_NUM_THREADS=1` unless the user set it) and, given `cpu`, the
/// process kept on that one processor. Its processor time is measured
/// from the kernel's accounting of the child.
///
/// # Errors
/// The program cannot be started or waited for.
pub fn run_game_process(
    program: &Path,
    args: &[String],
    timeout: Duration,
    cpu: Option<usize>,
) -> Result<Finished, String> {
    use std::io::Read;
    let mut command = Command::new(program);
    // One game per core: the rasterizer's worker threads would only
    // contend with the other games for the same cores.
    if std::env::var_os("LP_NUM_THREADS").is_none() {
        command.env("LP_NUM_THREADS", "1");
    }
    if let Some(cpu) = cpu.filter(|&c| c < libc::CPU_SETSIZE as usize) {
        use std::os::unix::process::CommandExt;
        // SAFETY: a zeroed bit set with one bit set, below its size.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        unsafe { libc::CPU_SET(cpu, &mut set) };
        // SAFETY: between fork and exec only sched_setaffinity runs, a
        // system call on the child itself; a refusal leaves it unpinned.
        unsafe {
            command.pre_exec(move || {
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
                Ok(())
            });
        }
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
    let pid = child.id() as libc::pid_t;
    let t0 = Instant::now();
    let (status, cpu_seconds) = loop {
        match reap(pid, false)? {
            Some((status, cpu)) => break (Some(status), cpu),
            None if t0.elapsed() > timeout => {
                let _ = child.kill();
                let cpu = reap(pid, true)?.map_or(0.0, |(_, cpu)| cpu);
                break (None, cpu);
            }
            None => std::thread::sleep(Duration::from_millis(50)),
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
    Ok(Finished {
        code: status.and_then(|s| s.code()),
        stdout,
        stderr,
        cpu_seconds,
    })
}

/// Waits for child `pid` (`block`: until it ends) and returns how it
/// ended with the processor seconds it used; `None` while it runs.
fn reap(pid: libc::pid_t, block: bool) -> Result<Option<(std::process::ExitStatus, f64)>, String> {
    use std::os::unix::process::ExitStatusExt;
    loop {
        let mut status = 0;
        // SAFETY: wait4 writes one int and one plain struct.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        let flags = if block { 0 } else { libc::WNOHANG };
        let r = unsafe { libc::wait4(pid, &mut status, flags, &mut usage) };
        if r == pid {
            let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
            return Ok(Some((
                std::process::ExitStatus::from_raw(status),
                t(usage.ru_utime) + t(usage.ru_stime),
            )));
        }
        if r == 0 {
            return Ok(None);
        }
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::Interrupted {
            return Err(format!("waiting for game process {pid}: {e}"));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_game_process_is_kept_on_its_processor_and_its_time_measured() {
        let cpus = allowed_cpus();
        assert!(!cpus.is_empty(), "this process runs on some processor");
        let cpu = *cpus.last().unwrap_or(&0);
        // A child that prints where it may run, then spins a little.
        let script = "grep Cpus_allowed_list /proc/self/status; \
                      i=0; while [ $i -lt 100000 ]; do i=$((i+1)); done";
        let f = run_game_process(
            Path::new("/bin/sh"),
            &["-c".to_string(), script.to_string()],
            Duration::from_secs(60),
            Some(cpu),
        )
        .unwrap_or_default();
        let out = String::from_utf8_lossy(&f.stdout);
        assert_eq!(f.code, Some(0), "{out}");
        assert_eq!(
            out.split_whitespace().nth(1),
            Some(cpu.to_string().as_str()),
            "{out}"
        );
        assert!(f.cpu_seconds > 0.0, "{}", f.cpu_seconds);

        // One past its deadline is killed, and its time still counted.
        let f = run_game_process(
            Path::new("/bin/sh"),
            &["-c".to_string(), "while :; do :; done".to_string()],
            Duration::from_millis(300),
            None,
        )
        .unwrap_or_default();
        assert_eq!(f.code, None);
        assert!(String::from_utf8_lossy(&f.stderr).contains("killed after"));
        assert!(f.cpu_seconds > 0.05, "{}", f.cpu_seconds);
    }
}
