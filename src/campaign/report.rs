//! `campaign report DIR`: every shard's result lines merged into one
//! summary (JSON or text), a self-contained `DIR/report.html` with plots,
//! and — with `--baseline DIR2` — what got worse.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use serde::Serialize;
use serde_json::Value;

/// The largest results file read, bytes.
const MAX_RESULTS_BYTES: u64 = 1 << 30;

/// Every result line under `DIR/results/` (one per game: a game recorded
/// twice counts once, the last line wins), and what could not be read.
pub fn read_results(out: &Path) -> (Vec<Value>, Vec<String>) {
    let mut by_index: BTreeMap<u64, Value> = BTreeMap::new();
    let mut problems = Vec::new();
    let dir = out.join("results");
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return (Vec::new(), problems);
    };
    let mut files: Vec<_> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "jsonl"))
        .collect();
    files.sort();
    for f in files {
        let text = match std::fs::metadata(&f) {
            Ok(m) if m.len() > MAX_RESULTS_BYTES => {
                problems.push(format!("{}: larger than 1 GiB, skipped", f.display()));
                continue;
            }
            _ => match std::fs::read_to_string(&f) {
                Ok(t) => t,
                Err(e) => {
                    problems.push(format!("{}: {e}", f.display()));
                    continue;
                }
            },
        };
        for (n, l) in text.lines().enumerate() {
            if l.trim().is_empty() {
                continue;
            }
            match serde_json::from_str::<Value>(l) {
                Ok(v) if v["index"].is_u64() => {
                    by_index.insert(v["index"].as_u64().unwrap_or(0), v);
                }
                // A line cut short by a killed shard: reported, and the game plays again on a re-run.
                _ => problems.push(format!(
                    "{}:{}: not a result line (cut short?)",
                    f.display(),
                    n + 1
                )),
            }
        }
    }
    (by_index.into_values().collect(), problems)
}

/// Placement figures of one scene.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ScenePlacement {
    pub scene: String,
    pub games: usize,
    pub robot_moves: usize,
    pub max_mm: f64,
    pub mean_mm: f64,
    pub p95_mm: f64,
}

/// A failing game.
#[derive(Debug, Clone, Serialize)]
pub struct Failure {
    pub index: u64,
    pub scene: String,
    pub seed: u64,
    pub status: String,
    pub error: String,
    pub replay_command: String,
}

/// The merged report.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub name: String,
    pub games_planned: usize,
    pub games_done: usize,
    pub games_complete: usize,
    /// Games that faulted or never reported (crash, timeout).
    pub games_lost: usize,
    pub unrecovered_faults: usize,
    pub faults_by_kind: BTreeMap<String, usize>,
    pub max_placement_error_mm: f64,
    pub mean_placement_error_mm: f64,
    pub p95_placement_error_mm: f64,
    pub placement_by_scene: Vec<ScenePlacement>,
    pub vision_mismatches: usize,
    pub pieces_knocked_over: usize,
    pub safety_pauses: usize,
    pub false_safety_pauses: usize,
    pub wall_seconds_mean: f64,
    pub wall_seconds_p95: f64,
    pub wall_seconds_max: f64,
    /// Processor seconds a game's process used, user and system (games
    /// recorded before this was measured are left out).
    pub cpu_seconds_mean: f64,
    /// Games one core plays in an hour at that rate: 3600 / `cpu_seconds_mean`
    /// (0 when no game has a processor time).
    pub games_per_core_hour: f64,
    pub failures: Vec<Failure>,
    /// Lines that could not be read.
    pub problems: Vec<String>,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let k = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[k.min(sorted.len() - 1)]
}

fn sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.retain(|x| x.is_finite());
    v.sort_by(f64::total_cmp);
    v
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn num(v: &Value, k: &str) -> usize {
    v[k].as_u64().unwrap_or(0) as usize
}

fn scene_name(v: &Value) -> String {
    v["scene"].as_str().unwrap_or("?").to_string()
}

/// The placements of every robot move in these lines.
fn placements(lines: &[&Value]) -> Vec<f64> {
    sorted(
        lines
            .iter()
            .flat_map(|v| {
                v["placement_errors_mm"]
                    .as_array()
                    .cloned()
                    .unwrap_or_default()
            })
            .filter_map(|x| x.as_f64())
            .collect(),
    )
}

/// Merges the results under `out`.
pub fn summarize(out: &Path) -> Summary {
    let plan: Value = std::fs::read_to_string(out.join("campaign.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    let (lines, problems) = read_results(out);
    let all: Vec<&Value> = lines.iter().collect();
    let complete = lines.iter().filter(|v| v["status"] == "complete").count();
    let mut kinds = BTreeMap::new();
    for v in &lines {
        if let Some(m) = v["faults_by_kind"].as_object() {
            for (k, n) in m {
                *kinds.entry(k.clone()).or_insert(0) += n.as_u64().unwrap_or(0) as usize;
            }
        }
        if v["status"] == "lost" {
            *kinds.entry("lost".into()).or_insert(0) += 1;
        }
    }
    let p = placements(&all);
    let scenes: BTreeSet<String> = lines.iter().map(scene_name).collect();
    let placement_by_scene = scenes
        .iter()
        .map(|s| {
            let of: Vec<&Value> = lines.iter().filter(|v| scene_name(v) == *s).collect();
            let p = placements(&of);
            ScenePlacement {
                scene: s.clone(),
                games: of.len(),
                robot_moves: p.len(),
                max_mm: p.last().copied().unwrap_or(0.0),
                mean_mm: mean(&p),
                p95_mm: percentile(&p, 0.95),
            }
        })
        .collect();
    let walls = sorted(
        lines
            .iter()
            .filter_map(|v| v["process_wall_seconds"].as_f64())
            .collect(),
    );
    let cpus: Vec<f64> = lines
        .iter()
        .filter_map(|v| v["process_cpu_seconds"].as_f64())
        .filter(|c| c.is_finite() && *c >= 0.0)
        .collect();
    let cpu_seconds_mean = mean(&cpus);
    let failures = lines
        .iter()
        .filter(|v| v["status"] != "complete")
        .map(|v| Failure {
            index: v["index"].as_u64().unwrap_or(0),
            scene: scene_name(v),
            seed: v["seed"].as_u64().unwrap_or(0),
            status: v["status"].as_str().unwrap_or("?").to_string(),
            error: v["error"].as_str().unwrap_or("").to_string(),
            replay_command: v["replay_command"].as_str().unwrap_or("").to_string(),
        })
        .collect();
    Summary {
        name: plan["name"].as_str().unwrap_or("campaign").to_string(),
        games_planned: plan["games_planned"].as_u64().unwrap_or(0) as usize,
        games_done: lines.len(),
        games_complete: complete,
        games_lost: lines.len() - complete,
        unrecovered_faults: lines
            .iter()
            .map(|v| num(v, "unrecovered_faults"))
            .sum::<usize>()
            + lines.iter().filter(|v| v["status"] == "lost").count(),
        faults_by_kind: kinds,
        max_placement_error_mm: p.last().copied().unwrap_or(0.0),
        mean_placement_error_mm: mean(&p),
        p95_placement_error_mm: percentile(&p, 0.95),
        placement_by_scene,
        vision_mismatches: lines.iter().map(|v| num(v, "vision_mismatches")).sum(),
        pieces_knocked_over: lines.iter().map(|v| num(v, "pieces_knocked_over")).sum(),
        safety_pauses: lines.iter().map(|v| num(v, "safety_pauses")).sum(),
        false_safety_pauses: lines.iter().map(|v| num(v, "false_safety_pauses")).sum(),
        wall_seconds_mean: mean(&walls),
        wall_seconds_p95: percentile(&walls, 0.95),
        wall_seconds_max: walls.last().copied().unwrap_or(0.0),
        cpu_seconds_mean,
        games_per_core_hour: if cpu_seconds_mean > 0.0 {
            3600.0 / cpu_seconds_mean
        } else {
            0.0
        },
        failures,
        problems,
    }
}

/// What got worse from `baseline` to `now`: one line per figure.
pub fn worse(now: &Summary, baseline: &Summary) -> Vec<String> {
    let mut w = Vec::new();
    let rate = |s: &Summary| {
        if s.games_done == 0 {
            0.0
        } else {
            s.games_lost as f64 / s.games_done as f64
        }
    };
    if rate(now) > rate(baseline) {
        w.push(format!(
            "games lost: {:.1} % (baseline {:.1} %)",
            100.0 * rate(now),
            100.0 * rate(baseline)
        ));
    }
    let per_game = |s: &Summary, x: usize| {
        if s.games_done == 0 {
            0.0
        } else {
            x as f64 / s.games_done as f64
        }
    };
    for (name, a, b) in [
        (
            "unrecovered faults per game",
            per_game(now, now.unrecovered_faults),
            per_game(baseline, baseline.unrecovered_faults),
        ),
        (
            "vision mismatches per game",
            per_game(now, now.vision_mismatches),
            per_game(baseline, baseline.vision_mismatches),
        ),
        (
            "knocked-over pieces per game",
            per_game(now, now.pieces_knocked_over),
            per_game(baseline, baseline.pieces_knocked_over),
        ),
        (
            "false safety pauses per game",
            per_game(now, now.false_safety_pauses),
            per_game(baseline, baseline.false_safety_pauses),
        ),
    ] {
        if a > b + 1e-9 {
            w.push(format!("{name}: {a:.3} (baseline {b:.3})"));
        }
    }
    // Placement: worse by more than 0.1 mm (or 5 %).
    let mm = |a: f64, b: f64| a > b + (0.1f64).max(0.05 * b);
    if mm(now.max_placement_error_mm, baseline.max_placement_error_mm) {
        w.push(format!(
            "placement max: {:.2} mm (baseline {:.2} mm)",
            now.max_placement_error_mm, baseline.max_placement_error_mm
        ));
    }
    for s in &now.placement_by_scene {
        if let Some(b) = baseline
            .placement_by_scene
            .iter()
            .find(|b| b.scene == s.scene)
        {
            if mm(s.p95_mm, b.p95_mm) {
                w.push(format!(
                    "{}: placement p95 {:.2} mm (baseline {:.2} mm)",
                    s.scene, s.p95_mm, b.p95_mm
                ));
            }
        }
    }
    for (k, n) in &now.faults_by_kind {
        let b = baseline.faults_by_kind.get(k).copied().unwrap_or(0);
        if per_game(now, *n) > per_game(baseline, b) + 1e-9 {
            w.push(format!(
                "{k} faults per game: {:.3} (baseline {:.3})",
                per_game(now, *n),
                per_game(baseline, b)
            ));
        }
    }
    if now.cpu_seconds_mean > 1.2 * baseline.cpu_seconds_mean && baseline.cpu_seconds_mean > 0.0 {
        w.push(format!(
            "processor time per game: {:.1} s (baseline {:.1} s)",
            now.cpu_seconds_mean, baseline.cpu_seconds_mean
        ));
    }
    if now.wall_seconds_mean > 1.2 * baseline.wall_seconds_mean && baseline.wall_seconds_mean > 0.0
    {
        w.push(format!(
            "wall time per game: {:.1} s (baseline {:.1} s)",
            now.wall_seconds_mean, baseline.wall_seconds_mean
        ));
    }
    w
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// An SVG histogram of `values` in `bins` bins over [0, hi].
fn histogram_svg(
    title: &str,
    unit: &str,
    values: &[f64],
    hi: f64,
    bins: usize,
    colour: &str,
) -> String {
    let (w, h, pad) = (420.0, 180.0, 30.0);
    let hi = if hi > 0.0 { hi } else { 1.0 };
    let mut counts = vec![0usize; bins];
    for v in values {
        let b = ((v / hi) * bins as f64).floor() as usize;
        counts[b.min(bins - 1)] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(0).max(1) as f64;
    let bw = (w - 2.0 * pad) / bins as f64;
    let mut s = format!(
        "<figure><svg viewBox=\"0 0 {w} {h}\" width=\"{w}\" height=\"{h}\" role=\"img\"><title>{}</title>",
        esc(title)
    );
    for (i, c) in counts.iter().enumerate() {
        let bh = (h - 2.0 * pad) * (*c as f64) / top;
        s.push_str(&format!(
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{bh:.1}\" fill=\"{colour}\"><title>{:.2}–{:.2} {unit}: {c}</title></rect>",
            pad + i as f64 * bw + 1.0,
            h - pad - bh,
            bw - 2.0,
            hi * i as f64 / bins as f64,
            hi * (i + 1) as f64 / bins as f64,
        ));
    }
    s.push_str(&format!(
        "<line x1=\"{pad}\" y1=\"{y}\" x2=\"{x2}\" y2=\"{y}\" stroke=\"#333\"/><text x=\"{pad}\" y=\"{ty}\" font-size=\"11\">0</text><text x=\"{x2}\" y=\"{ty}\" font-size=\"11\" text-anchor=\"end\">{hi:.1} {unit}</text><text x=\"{pad}\" y=\"14\" font-size=\"11\">max count {top:.0}</text></svg><figcaption>{}</figcaption></figure>",
        esc(title),
        y = h - pad,
        x2 = w - pad,
        ty = h - pad + 14.0,
    ));
    s
}

/// A horizontal bar chart of counts.
fn bars_svg(title: &str, items: &[(String, usize)]) -> String {
    let (w, row) = (420.0, 22.0);
    let h = row * items.len().max(1) as f64 + 20.0;
    let top = items.iter().map(|(_, n)| *n).max().unwrap_or(0).max(1) as f64;
    let mut s = format!(
        "<figure><svg viewBox=\"0 0 {w} {h}\" width=\"{w}\" height=\"{h}\" role=\"img\"><title>{}</title>",
        esc(title)
    );
    if items.is_empty() {
        s.push_str("<text x=\"10\" y=\"20\" font-size=\"12\">none</text>");
    }
    for (i, (k, n)) in items.iter().enumerate() {
        let y = 10.0 + i as f64 * row;
        let bw = (w - 190.0) * (*n as f64) / top;
        s.push_str(&format!(
            "<text x=\"120\" y=\"{:.1}\" font-size=\"12\" text-anchor=\"end\">{}</text><rect x=\"126\" y=\"{y:.1}\" width=\"{bw:.1}\" height=\"{:.1}\" fill=\"#c0504d\"/><text x=\"{:.1}\" y=\"{:.1}\" font-size=\"12\">{n}</text>",
            y + 14.0,
            esc(k),
            row - 6.0,
            130.0 + bw,
            y + 14.0
        ));
    }
    s.push_str(&format!(
        "</svg><figcaption>{}</figcaption></figure>",
        esc(title)
    ));
    s
}

/// `DIR/report.html`: one page, no outside resources.
pub fn html(out: &Path, s: &Summary, worse_than_baseline: Option<&[String]>) -> String {
    let (lines, _) = read_results(out);
    let mut page = String::new();
    page.push_str(&format!(
        "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{name} — marineblue campaign</title><style>body{{font:14px/1.4 system-ui,sans-serif;margin:24px;max-width:1000px}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}th{{background:#eee}}td.l,th.l{{text-align:left}}figure{{display:inline-block;margin:8px 16px 8px 0}}figcaption{{font-size:12px;color:#444}}code{{font-size:12px;background:#f4f4f4;padding:1px 3px}}.bad{{color:#b00}}</style></head><body><h1>Campaign {name}</h1>",
        name = esc(&s.name)
    ));
    page.push_str(&format!(
        "<p>{} of {} games done: <b>{} complete</b>, <b class=\"{}\">{} lost</b>; {} unrecovered faults; placement max {:.2} mm, mean {:.2} mm, p95 {:.2} mm; {} vision mismatches; {} pieces knocked over; {} safety pauses ({} false); wall time per game mean {:.1} s, p95 {:.1} s; {:.1} s of processor per game ({:.0} games per core-hour).</p>",
        s.games_done, s.games_planned, s.games_complete,
        if s.games_lost > 0 { "bad" } else { "" },
        s.games_lost, s.unrecovered_faults, s.max_placement_error_mm, s.mean_placement_error_mm,
        s.p95_placement_error_mm, s.vision_mismatches, s.pieces_knocked_over, s.safety_pauses,
        s.false_safety_pauses, s.wall_seconds_mean, s.wall_seconds_p95, s.cpu_seconds_mean,
        s.games_per_core_hour
    ));
    if let Some(w) = worse_than_baseline {
        page.push_str("<h2>Against the baseline</h2>");
        if w.is_empty() {
            page.push_str("<p>Nothing got worse.</p>");
        } else {
            page.push_str("<ul>");
            for l in w {
                page.push_str(&format!("<li class=\"bad\">{}</li>", esc(l)));
            }
            page.push_str("</ul>");
        }
    }
    page.push_str("<h2>Placement error per scene</h2><table><tr><th class=\"l\">scene</th><th>games</th><th>robot moves</th><th>max mm</th><th>mean mm</th><th>p95 mm</th></tr>");
    for p in &s.placement_by_scene {
        page.push_str(&format!(
            "<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{:.2}</td><td>{:.2}</td><td>{:.2}</td></tr>",
            esc(&p.scene), p.games, p.robot_moves, p.max_mm, p.mean_mm, p.p95_mm
        ));
    }
    page.push_str("</table><div>");
    let hi = s.max_placement_error_mm.max(3.0).ceil();
    for p in &s.placement_by_scene {
        let of: Vec<&Value> = lines.iter().filter(|v| scene_name(v) == p.scene).collect();
        let name = Path::new(&p.scene)
            .file_name()
            .map_or(p.scene.clone(), |n| n.to_string_lossy().into_owned());
        page.push_str(&histogram_svg(
            &format!("placement error, {name} ({} moves)", p.robot_moves),
            "mm",
            &placements(&of),
            hi,
            15,
            "#4f81bd",
        ));
    }
    page.push_str("</div><h2>Faults and wall time</h2><div>");
    let kinds: Vec<(String, usize)> = s
        .faults_by_kind
        .iter()
        .map(|(k, n)| (k.clone(), *n))
        .collect();
    page.push_str(&bars_svg("faults by kind (recovered or not)", &kinds));
    let walls: Vec<f64> = lines
        .iter()
        .filter_map(|v| v["process_wall_seconds"].as_f64())
        .collect();
    page.push_str(&histogram_svg(
        &format!("wall time per game ({} games)", walls.len()),
        "s",
        &walls,
        s.wall_seconds_max.max(1.0).ceil(),
        15,
        "#9bbb59",
    ));
    page.push_str("</div><h2>Failing games</h2>");
    if s.failures.is_empty() {
        page.push_str("<p>None.</p>");
    } else {
        page.push_str("<table><tr><th>#</th><th class=\"l\">scene</th><th>seed</th><th class=\"l\">status</th><th class=\"l\">why</th><th class=\"l\">replay</th></tr>");
        for f in &s.failures {
            page.push_str(&format!(
                "<tr><td>{}</td><td class=\"l\">{}</td><td>{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td><td class=\"l\"><code>{}</code></td></tr>",
                f.index, esc(&f.scene), f.seed, esc(&f.status), esc(&f.error), esc(&f.replay_command)
            ));
        }
        page.push_str("</table>");
    }
    if !s.problems.is_empty() {
        page.push_str("<h2>Unreadable lines</h2><ul>");
        for p in &s.problems {
            page.push_str(&format!("<li>{}</li>", esc(p)));
        }
        page.push_str("</ul>");
    }
    page.push_str("</body></html>\n");
    page
}

/// The summary as text.
pub fn text(s: &Summary) -> String {
    let mut t = format!(
        "campaign {}: {} of {} games done, {} complete, {} lost\n\
         unrecovered faults {}; vision mismatches {}; knocked over {}; safety pauses {} ({} false)\n\
         placement max {:.2} mm, mean {:.2} mm, p95 {:.2} mm\n",
        s.name,
        s.games_done,
        s.games_planned,
        s.games_complete,
        s.games_lost,
        s.unrecovered_faults,
        s.vision_mismatches,
        s.pieces_knocked_over,
        s.safety_pauses,
        s.false_safety_pauses,
        s.max_placement_error_mm,
        s.mean_placement_error_mm,
        s.p95_placement_error_mm
    );
    for p in &s.placement_by_scene {
        t.push_str(&format!(
            "  {}: {} games, {} moves, max {:.2} / mean {:.2} / p95 {:.2} mm\n",
            p.scene, p.games, p.robot_moves, p.max_mm, p.mean_mm, p.p95_mm
        ));
    }
    t.push_str(&format!(
        "faults by kind: {}\nwall time per game: mean {:.1} s, p95 {:.1} s, max {:.1} s\nprocessor time per game: mean {:.1} s ({:.0} games per core-hour)\n",
        if s.faults_by_kind.is_empty() {
            "none".to_string()
        } else {
            s.faults_by_kind
                .iter()
                .map(|(k, n)| format!("{k} {n}"))
                .collect::<Vec<_>>()
                .join(", ")
        },
        s.wall_seconds_mean,
        s.wall_seconds_p95,
        s.wall_seconds_max,
        s.cpu_seconds_mean,
        s.games_per_core_hour
    ));
    for f in &s.failures {
        t.push_str(&format!(
            "FAILED #{} {} seed {} ({}): {}\n  replay: {}\n",
            f.index, f.scene, f.seed, f.status, f.error, f.replay_command
        ));
    }
    for p in &s.problems {
        t.push_str(&format!("warning: {p}\n"));
    }
    t
}
