//! Campaigns: thousands of seeded games over scenes × seeds, sharded over
//! the cores of one machine, a Slurm job array or a Kubernetes Indexed Job,
//! and one merged report that says what got worse.
//!
//! - [`spec`]: the campaign file and the games it plans, each with a
//!   stable index (scenes outer, seeds inner) and its own fault plan drawn
//!   from the index and seed;
//! - [`run`]: plays one shard (index ≡ I mod N), each game a `marineblue
//!   play` child process (a crash is recorded, never lost), one JSON line
//!   per game appended to `DIR/results/shard-I-of-N.jsonl`; games already
//!   recorded are skipped, artefacts kept only for failing games;
//! - [`report`]: merges every shard's lines, `--json` figures, a
//!   self-contained `DIR/report.html`, and the comparison with a baseline.

pub mod report;
pub mod run;
pub mod spec;

/// Which shard this process plays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Whether this shard plays game `i`.
    pub fn owns(&self, i: usize) -> bool {
        i % self.count == self.index
    }

    /// `I/N`.
    ///
    /// # Errors
    /// Not `I/N` with 0 ≤ I < N.
    pub fn parse(s: &str) -> Result<Shard, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("--shard {s:?}: expected I/N, e.g. 0/4"))?;
        let num = |x: &str| {
            x.trim()
                .parse::<usize>()
                .map_err(|_| format!("--shard {s:?}: {x:?} is not a number"))
        };
        Shard::new(num(i)?, num(n)?).map_err(|e| format!("--shard {s:?}: {e}"))
    }

    /// # Errors
    /// N is 0 or I ≥ N.
    pub fn new(index: usize, count: usize) -> Result<Shard, String> {
        if count == 0 || index >= count || count > 100_000 {
            return Err(format!(
                "shard {index} of {count}: needs 0 ≤ I < N ≤ 100000"
            ));
        }
        Ok(Shard { index, count })
    }

    /// The shard from the environment: `SLURM_ARRAY_TASK_ID` with
    /// `SLURM_ARRAY_TASK_COUNT` (a Slurm job array), or
    /// `JOB_COMPLETION_INDEX` (a Kubernetes Indexed Job) with `shards` or
    /// `CAMPAIGN_SHARDS`; `None` when neither is set.
    ///
    /// # Errors
    /// A variable that is set but not a number, or an index without a count.
    pub fn from_env(
        var: impl Fn(&str) -> Option<String>,
        shards: Option<usize>,
    ) -> Result<Option<Shard>, String> {
        let num = |name: &str| -> Result<Option<usize>, String> {
            match var(name) {
                None => Ok(None),
                Some(v) => v
                    .trim()
                    .parse::<usize>()
                    .map(Some)
                    .map_err(|_| format!("{name}={v:?} is not a number")),
            }
        };
        if let Some(i) = num("SLURM_ARRAY_TASK_ID")? {
            let n = num("SLURM_ARRAY_TASK_COUNT")?.ok_or(
                "SLURM_ARRAY_TASK_ID is set without SLURM_ARRAY_TASK_COUNT (submit with sbatch --array=0-(N-1))",
            )?;
            // Arrays may start anywhere: --array=1-4 is shards 0..3.
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            return Shard::new(i.saturating_sub(min), n).map(Some);
        }
        if let Some(i) = num("JOB_COMPLETION_INDEX")? {
            let n = match shards {
                Some(n) => n,
                None => num("CAMPAIGN_SHARDS")?.ok_or(
                    "JOB_COMPLETION_INDEX is set without a count: pass --shards N or set CAMPAIGN_SHARDS (the Job's completions)",
                )?,
            };
            return Shard::new(i, n).map(Some);
        }
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_come_from_the_flag_or_the_scheduler() {
        assert_eq!(Shard::parse("1/4"), Ok(Shard { index: 1, count: 4 }));
        for bad in ["4/4", "1", "a/2", "0/0"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                pairs
                    .iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            }
        };
        assert_eq!(Shard::from_env(env(&[]), None), Ok(None));
        assert_eq!(
            Shard::from_env(
                env(&[
                    ("SLURM_ARRAY_TASK_ID", "3"),
                    ("SLURM_ARRAY_TASK_COUNT", "4")
                ]),
                None
            ),
            Ok(Some(Shard { index: 3, count: 4 }))
        );
        assert_eq!(
            Shard::from_env(
                env(&[
                    ("SLURM_ARRAY_TASK_ID", "4"),
                    ("SLURM_ARRAY_TASK_COUNT", "4"),
                    ("SLURM_ARRAY_TASK_MIN", "1")
                ]),
                None
            ),
            Ok(Some(Shard { index: 3, count: 4 }))
        );
        assert_eq!(
            Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "2")]), Some(5)),
            Ok(Some(Shard { index: 2, count: 5 }))
        );
        assert!(Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "2")]), None).is_err());
        assert!(Shard::from_env(env(&[("SLURM_ARRAY_TASK_ID", "x")]), None).is_err());
        assert!(Shard { index: 1, count: 2 }.owns(3));
        assert!(!Shard { index: 1, count: 2 }.owns(4));
    }
}
