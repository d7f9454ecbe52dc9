//! The campaign file (TOML; relative paths are relative to the file):
//!
//! ```toml
//! name = "nightly"                        # optional, shown in the report
//! scenes = ["../scenes/marineblue.toml", "../scenes/dim.toml"]
//! seeds = { from = 1, count = 25 }        # or a list: [1, 2, 3]
//! max_plies = 30
//! robot_engine = "builtin"                # optional
//! opponent = "sim:engine:builtin:depth=2" # optional
//! [faults]                                # optional: per-game chance of each
//! illegal = 0.1    # the person first tries a move no rule allows
//! linger = 0.1     # the person's hand stays over the board after moving
//! intrude = 0.1    # a hand reaches in while the robot moves
//! bump = 0.1       # the piece the robot placed is knocked a few mm
//! ```
//!
//! Each (scene, seed) is one game with a stable index, scenes outer and
//! seeds inner; its faults (which, at which ply, how much) are drawn from
//! its index and seed alone, so a game replays the same whatever the shard.

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// The most games one campaign may plan.
pub const MAX_GAMES: usize = 1_000_000;

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum Seeds {
    List(Vec<u64>),
    Range { from: u64, count: u64 },
}

#[derive(Debug, Clone, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FaultRates {
    #[serde(default)]
    pub illegal: f64,
    #[serde(default)]
    pub linger: f64,
    #[serde(default)]
    pub intrude: f64,
    #[serde(default)]
    pub bump: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    #[serde(default)]
    name: Option<String>,
    scenes: Vec<PathBuf>,
    seeds: Seeds,
    #[serde(default = "default_max_plies")]
    max_plies: usize,
    #[serde(default)]
    robot_engine: Option<String>,
    #[serde(default)]
    opponent: Option<String>,
    #[serde(default)]
    faults: FaultRates,
}

fn default_max_plies() -> usize {
    200
}

/// A checked campaign.
#[derive(Debug, Clone, Serialize)]
pub struct Spec {
    pub name: String,
    /// The spec file, as given.
    pub path: PathBuf,
    /// The scenes, resolved against the spec's folder.
    pub scenes: Vec<PathBuf>,
    pub seeds: Vec<u64>,
    pub max_plies: usize,
    pub robot_engine: String,
    pub opponent: String,
    pub faults: FaultRates,
}

/// The faults one game is given (`play`'s injection flags).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct FaultPlan {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub illegal_at: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub linger: Option<(usize, f64)>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub intrude: Option<(usize, f64)>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bump: Option<(usize, [f64; 2])>,
}

/// One planned game.
#[derive(Debug, Clone, Serialize)]
pub struct PlannedGame {
    pub index: usize,
    pub scene: PathBuf,
    pub seed: u64,
    pub faults: FaultPlan,
}

impl Spec {
    /// Reads and checks a campaign file; every scene is loaded (so a bad
    /// one is named now, not in game 4,711).
    ///
    /// # Errors
    /// Unreadable, malformed or out-of-range fields, named with the file.
    pub fn load(path: &Path) -> Result<Spec, String> {
        let here = |m: String| format!("{}: {m}", path.display());
        let text = crate::files::read_text_bounded(path, crate::files::MAX_CONFIG_BYTES)
            .map_err(|e| here(e.to_string()))?;
        let de = toml::Deserializer::parse(&text).map_err(|e| here(e.to_string()))?;
        let f: SpecFile = serde_path_to_error::deserialize(de).map_err(|e| {
            let field = crate::scene::path_string(e.path()).unwrap_or_default();
            here(format!("{field}: {}", e.into_inner().to_string().trim()))
        })?;
        if f.scenes.is_empty() {
            return Err(here("scenes: no scene listed".into()));
        }
        let base = path.parent().unwrap_or(Path::new("."));
        let scenes: Vec<PathBuf> = f
            .scenes
            .iter()
            .map(|s| {
                tidy(&if s.is_absolute() {
                    s.clone()
                } else {
                    base.join(s)
                })
            })
            .collect();
        for (i, s) in scenes.iter().enumerate() {
            crate::scene::Scene::load(s).map_err(|e| here(format!("scenes[{i}]: {e}")))?;
        }
        let seeds = match f.seeds {
            Seeds::List(v) => v,
            Seeds::Range { from, count } => {
                if count as usize > MAX_GAMES {
                    return Err(here(format!(
                        "seeds.count: at most {MAX_GAMES}, got {count}"
                    )));
                }
                (0..count).map(|k| from.wrapping_add(k)).collect()
            }
        };
        if seeds.is_empty() {
            return Err(here("seeds: no seed".into()));
        }
        if scenes.len().saturating_mul(seeds.len()) > MAX_GAMES {
            return Err(here(format!(
                "{} scenes × {} seeds is more than {MAX_GAMES} games",
                scenes.len(),
                seeds.len()
            )));
        }
        if !(1..=2000).contains(&f.max_plies) {
            return Err(here(format!(
                "max_plies: must be within 1..2000, got {}",
                f.max_plies
            )));
        }
        let robot_engine = f.robot_engine.unwrap_or_else(|| "builtin".into());
        robot_engine
            .parse::<crate::engine::EngineSpec>()
            .map_err(|e| here(format!("robot_engine: {e}")))?;
        let opponent = f
            .opponent
            .unwrap_or_else(|| "sim:engine:builtin:depth=2".into());
        let Some(human) = opponent.strip_prefix("sim:") else {
            return Err(here(format!(
                "opponent: {opponent:?}: a campaign's opponent is the twin's person, sim:HUMAN_SPEC"
            )));
        };
        human
            .parse::<crate::game::HumanSpec>()
            .map_err(|e| here(format!("opponent: {e}")))?;
        for (name, r) in [
            ("illegal", f.faults.illegal),
            ("linger", f.faults.linger),
            ("intrude", f.faults.intrude),
            ("bump", f.faults.bump),
        ] {
            if !(r.is_finite() && (0.0..=1.0).contains(&r)) {
                return Err(here(format!(
                    "faults.{name}: a chance within 0..1, got {r}"
                )));
            }
        }
        Ok(Spec {
            name: f.name.unwrap_or_else(|| {
                path.file_stem()
                    .map_or("campaign".into(), |s| s.to_string_lossy().into_owned())
            }),
            path: path.to_owned(),
            scenes,
            seeds,
            max_plies: f.max_plies,
            robot_engine,
            opponent,
            faults: f.faults,
        })
    }

    /// How many games the campaign plans.
    pub fn games(&self) -> usize {
        self.scenes.len() * self.seeds.len()
    }

    /// Game `index`.
    pub fn game(&self, index: usize) -> Option<PlannedGame> {
        if index >= self.games() {
            return None;
        }
        let (si, ki) = (index / self.seeds.len(), index % self.seeds.len());
        let seed = self.seeds[ki];
        Some(PlannedGame {
            index,
            scene: self.scenes[si].clone(),
            seed,
            faults: self.fault_plan(index, seed),
        })
    }

    /// The faults of one game, from its index and seed alone.
    fn fault_plan(&self, index: usize, seed: u64) -> FaultPlan {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(
            seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x00FA_0175,
        );
        let r = &self.faults;
        let plies = self.max_plies.max(2);
        // The robot plays Black: the person's plies are odd, the robot's even.
        let human_ply = |rng: &mut rand_pcg::Pcg64| 2 * rng.random_range(0..plies.div_ceil(2)) + 1;
        let robot_ply = |rng: &mut rand_pcg::Pcg64| 2 * rng.random_range(1..=plies / 2);
        let mut p = FaultPlan::default();
        // Every draw happens whatever the rates, so one rate does not shift another's games.
        let draws: [(f64, f64, f64); 4] = std::array::from_fn(|_| {
            (
                rng.random::<f64>(),
                rng.random::<f64>(),
                rng.random::<f64>(),
            )
        });
        let mut plies_rng = rand_pcg::Pcg64::seed_from_u64(seed.wrapping_add(index as u64));
        let hp: [usize; 2] = [human_ply(&mut plies_rng), human_ply(&mut plies_rng)];
        let rp: [usize; 2] = [robot_ply(&mut plies_rng), robot_ply(&mut plies_rng)];
        if draws[0].0 < r.illegal {
            p.illegal_at = Some(hp[0]);
        }
        if draws[1].0 < r.linger {
            p.linger = Some((hp[1], 1.0 + 3.0 * draws[1].1));
        }
        if draws[2].0 < r.intrude {
            p.intrude = Some((rp[0], 1.0 + 3.0 * draws[2].1));
        }
        if draws[3].0 < r.bump {
            let a = std::f64::consts::TAU * draws[3].1;
            let d = 2.0 + 3.0 * draws[3].2;
            p.bump = Some((rp[1], [round1(d * a.cos()), round1(d * a.sin())]));
        }
        p.linger = p.linger.map(|(k, s)| (k, round1(s)));
        p.intrude = p.intrude.map(|(k, s)| (k, round1(s)));
        p
    }

    /// The `play` arguments of a game (without the program name).
    pub fn play_args(&self, g: &PlannedGame, out: &Path) -> Vec<String> {
        let mut a: Vec<String> = vec![
            "play".into(),
            "--scene".into(),
            g.scene.display().to_string(),
            "--seed".into(),
            g.seed.to_string(),
            "--max-plies".into(),
            self.max_plies.to_string(),
            "--robot-engine".into(),
            self.robot_engine.clone(),
            "--opponent".into(),
            self.opponent.clone(),
        ];
        if let Some(p) = g.faults.illegal_at {
            a.extend(["--illegal-at".into(), p.to_string()]);
        }
        if let Some((p, s)) = g.faults.linger {
            a.extend(["--linger".into(), format!("{p}:{s}")]);
        }
        if let Some((p, s)) = g.faults.intrude {
            a.extend(["--intrude".into(), format!("{p}:{s}")]);
        }
        if let Some((p, [dx, dy])) = g.faults.bump {
            a.extend(["--bump".into(), format!("{p}:{dx},{dy}")]);
        }
        a.extend(["--out".into(), out.display().to_string(), "--json".into()]);
        a
    }
}

/// A path without `.`/`..` steps, relative to the working folder when
/// under it (what a replay command shows the user).
fn tidy(p: &Path) -> PathBuf {
    let abs = std::fs::canonicalize(p).unwrap_or_else(|_| p.to_owned());
    match std::env::current_dir()
        .ok()
        .and_then(|d| abs.strip_prefix(d).ok().map(Path::to_owned))
    {
        Some(rel) if !rel.as_os_str().is_empty() => rel,
        _ => abs,
    }
}

fn round1(x: f64) -> f64 {
    (x * 10.0).round() / 10.0
}

/// A command line as a shell would read it back.
pub fn shell_line(program: &str, args: &[String]) -> String {
    let quote = |s: &str| {
        if !s.is_empty()
            && s.chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_./:=,+@%".contains(c))
        {
            s.to_string()
        } else {
            format!("'{}'", s.replace('\'', "'\\''"))
        }
    };
    std::iter::once(program)
        .chain(args.iter().map(String::as_str))
        .map(quote)
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(text: &str) -> Result<Spec, String> {
        let dir = std::env::temp_dir().join(format!("marineblue-spec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(format!(
            "{:x}.toml",
            text.len() * 7919 + text.bytes().map(usize::from).sum::<usize>()
        ));
        std::fs::write(&p, text).unwrap();
        Spec::load(&p)
    }

    #[test]
    fn games_are_planned_stably_and_mistakes_named() {
        let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/marineblue.toml");
        let s = spec(&format!(
            "scenes = [\"{scene}\", \"{scene}\"]\nseeds = {{ from = 5, count = 3 }}\nmax_plies = 30\n[faults]\nbump = 1.0\nintrude = 0.5\n"
        ))
        .unwrap();
        assert_eq!(s.games(), 6);
        let g = s.game(4).unwrap();
        assert_eq!((g.seed, g.index), (6, 4));
        assert_eq!(s.game(4).unwrap().faults, g.faults, "stable");
        let (ply, d) = g.faults.bump.expect("bump always");
        assert!(
            ply % 2 == 0 && ply <= 30 && d[0].hypot(d[1]) <= 5.1,
            "{ply} {d:?}"
        );
        assert!(s.game(6).is_none());
        let args = s.play_args(&g, Path::new("out/x"));
        assert!(args.contains(&"--bump".to_string()), "{args:?}");
        assert_eq!(
            shell_line("marineblue", &["play".into(), "a b".into(), "it's".into()]),
            "marineblue play 'a b' 'it'\\''s'"
        );
        for (text, says) in [
            ("scenes = []\nseeds = [1]\n", "no scene"),
            (&format!("scenes = [\"{scene}\"]\nseeds = []\n"), "no seed"),
            ("scenes = [\"nope.toml\"]\nseeds = [1]\n", "scenes[0]"),
            (
                &format!("scenes = [\"{scene}\"]\nseeds = [1]\nmax_plies = 0\n"),
                "max_plies",
            ),
            (
                &format!("scenes = [\"{scene}\"]\nseeds = [1]\n[faults]\nbump = 2\n"),
                "faults.bump",
            ),
            (
                &format!("scenes = [\"{scene}\"]\nseeds = [1]\n[faults]\nfire = 0.1\n"),
                "unknown field",
            ),
            (
                &format!("scenes = [\"{scene}\"]\nseeds = [1]\nopponent = \"person\"\n"),
                "sim:HUMAN_SPEC",
            ),
            (
                &format!("scenes = [\"{scene}\"]\nseeds = {{ from = 1, count = 2000000 }}\n"),
                "at most",
            ),
        ] {
            let e = spec(text).unwrap_err();
            assert!(e.contains(says), "{text}: {e}");
        }
    }
}
