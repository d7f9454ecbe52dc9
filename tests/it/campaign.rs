//! Campaigns: sharded in two processes and merged; re-run shards skip what
//! is recorded; a game that crashes is recorded, not lost; and the same
//! campaign as a Slurm job array on a one-node cluster started here.

use std::process::{Command, Stdio};

use marineblue::campaign::{report, run, spec::Spec, Shard};

use crate::support::*;

fn tiny_spec(dir: &std::path::Path, plies: usize) -> std::path::PathBuf {
    let spec = dir.join("tiny.toml");
    std::fs::write(
        &spec,
        format!(
            "name = \"tiny\"\nscenes = [\"{}\", \"{}\"]\nseeds = [1, 2]\nmax_plies = {plies}\n[faults]\nbump = 0.5\n",
            repo_path("scenes/marineblue.toml").display(),
            repo_path("scenes/dim.toml").display()
        ),
    )
    .unwrap();
    spec
}

fn report_json(dir: &std::path::Path) -> serde_json::Value {
    let r = Command::new(env!("CARGO_BIN_EXE_marineblue"))
        .args(["campaign", "report", dir.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    serde_json::from_slice(&r.stdout).unwrap()
}

#[test]
fn a_campaign_sharded_in_two_processes_merges_resumes_and_keeps_every_game() {
    if !graphics_adapter() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("marineblue-it-{}-campaign", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let spec = tiny_spec(&dir, 4);
    let out = dir.join("out");
    let shard = |i: usize| {
        Command::new(env!("CARGO_BIN_EXE_marineblue"))
            .args([
                "campaign",
                spec.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
            .args(["--shard", &format!("{i}/2"), "--jobs", "1"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (shard(0), shard(1));
    for c in [a, b] {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let r = report_json(&out);
    assert_eq!(r["games_planned"], 4, "{r}");
    assert_eq!(r["games_done"], 4, "{r}");
    assert_eq!(r["games_complete"], 4, "{r}");
    assert_eq!(r["unrecovered_faults"], 0, "{r}");
    assert_eq!(r["placement_by_scene"].as_array().unwrap().len(), 2, "{r}");
    assert!(r["max_placement_error_mm"].as_f64().unwrap() > 0.0, "{r}");
    // Each game's processor time, from the kernel's accounting of its process.
    assert!(r["cpu_seconds_mean"].as_f64().unwrap() > 0.0, "{r}");
    assert!(r["games_per_core_hour"].as_f64().unwrap() > 0.0, "{r}");
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(
        page.contains("<svg") && page.contains("placement error"),
        "{page}"
    );
    assert!(
        !page.contains("http://") && !page.contains("https://"),
        "self-contained"
    );
    assert!(
        !out.join("games").exists()
            || std::fs::read_dir(out.join("games"))
                .unwrap()
                .next()
                .is_none(),
        "artefacts only for failing games"
    );

    // A re-run shard plays nothing it has recorded.
    let o = Command::new(env!("CARGO_BIN_EXE_marineblue"))
        .args([
            "campaign",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--shard", "1/2"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("0 games of its 2 played (2 already recorded)"),
        "{err}"
    );

    // Games whose program crashes (a signal) or exits without a report are
    // recorded as lost, with their replay command and artefacts.
    let crash = dir.join("crash.sh");
    std::fs::write(
        &crash,
        "#!/bin/sh\necho 'about to crash' >&2\nkill -SEGV $$\n",
    )
    .unwrap();
    std::process::Command::new("chmod")
        .args(["+x", crash.to_str().unwrap()])
        .status()
        .unwrap();
    let lost = dir.join("lost");
    let cfg = run::RunConfig {
        spec: Spec::load(&spec).unwrap(),
        out: lost.clone(),
        shard: Shard::ALL,
        jobs: 2,
        program: crash,
        progress: false,
    };
    let s = run::run(&cfg).unwrap();
    assert_eq!((s.played, s.failed), (4, 4));
    let summary = report::summarize(&lost);
    assert_eq!((summary.games_done, summary.games_lost), (4, 4));
    let f = &summary.failures[0];
    assert!(
        f.error.contains("signal 11") && f.error.contains("about to crash"),
        "{f:?}"
    );
    assert!(
        f.replay_command.starts_with("marineblue play --scene "),
        "{f:?}"
    );
    assert!(lost.join("games/000000/replay.sh").exists());

    // Against the good campaign as baseline, the crashing one is worse.
    let worse = report::worse(&summary, &report::summarize(&out));
    assert!(
        worse.iter().any(|w| w.starts_with("games lost")),
        "{worse:?}"
    );
    assert!(report::worse(&report::summarize(&out), &report::summarize(&out)).is_empty());
}

/// The one-node cluster of tools/slurm, stopped when dropped.
struct Cluster(std::path::PathBuf);

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(repo_path("tools/slurm/one-node-cluster.sh"))
            .args(["stop", self.0.to_str().unwrap()])
            .status();
    }
}

/// `sbatch --wait --array=0-3 tools/slurm/campaign.sbatch SPEC DIR` on a
/// one-node cluster (munged, slurmctld, slurmd) started by the test: four
/// shards, one merged report.
#[test]
fn a_campaign_runs_as_a_slurm_job_array() {
    if !program("/usr/bin/sbatch", "slurm-wlm")
        || !program("/usr/sbin/munged", "munge")
        || !graphics_adapter()
    {
        return;
    }
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI runs the Slurm test as root"
        );
        eprintln!("\n*** SKIPPING: a one-node Slurm cluster needs root ***\n");
        return;
    }
    let dir = std::env::temp_dir().join(format!("marineblue-it-{}-slurm", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let state = dir.join("cluster");
    let up = Command::new(repo_path("tools/slurm/one-node-cluster.sh"))
        .args(["start", state.to_str().unwrap()])
        .output()
        .unwrap();
    let _cluster = Cluster(state.clone());
    assert!(
        up.status.success(),
        "{}{}",
        String::from_utf8_lossy(&up.stdout),
        String::from_utf8_lossy(&up.stderr)
    );
    let spec = tiny_spec(&dir, 4);
    let out = dir.join("out");
    let r = Command::new("sbatch")
        .args(["--wait", "--array=0-3"])
        .arg(repo_path("tools/slurm/campaign.sbatch"))
        .args([spec.to_str().unwrap(), out.to_str().unwrap()])
        .env("SLURM_CONF", state.join("slurm.conf"))
        .env("MARINEBLUE", env!("CARGO_BIN_EXE_marineblue"))
        .current_dir(&dir)
        .output()
        .unwrap();
    let logs: String = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().starts_with("slurm-"))
        .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
        .collect();
    assert!(
        r.status.success(),
        "sbatch: {}{}\n{logs}",
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr)
    );
    for i in 0..4 {
        assert!(
            out.join(format!("results/shard-{i}-of-4.jsonl")).exists(),
            "shard {i}: {logs}"
        );
        assert!(logs.contains(&format!("task {i} of 4")), "{logs}");
    }
    let r = report_json(&out);
    assert_eq!(r["games_planned"], 4, "{r}");
    assert_eq!(r["games_done"], 4, "{r}");
    assert_eq!(r["games_complete"], 4, "{r}\n{logs}");
}
