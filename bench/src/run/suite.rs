//! Suites as data (`bench/suites.toml`) and the job matrix they expand to.

use super::check::Tolerance;
use super::job::{JobKey, MethodSpec};
use super::leaderboard::METRICS;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The suites, compiled in.
pub const SUITES_TOML: &str = include_str!("../../suites.toml");

/// One suite as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteDef {
    pub description: String,
    pub preset: String,
    pub scenes: Vec<String>,
    pub methods: Vec<String>,
    #[serde(default = "one")]
    pub seeds: u64,
    pub time_limit_s: f64,
    /// Regression tolerances (metric name -> tolerance), optional; the defaults are
    /// [`super::check::default_tolerances`].
    #[serde(default)]
    pub tolerances: BTreeMap<String, Tolerance>,
    /// Tables of leaderboard.md, in order: `ranking` (the default) and `table6` (the paper's
    /// Table 6: time, points, mean and std of the signed surface error per method and setting).
    #[serde(default = "ranking")]
    pub tables: Vec<String>,
    /// A scored run whose camera-centre or check-point RMSE exceeds this many GSD is
    /// `inaccurate`: ranked after every accurate row and counted as a failure.
    #[serde(default = "ten")]
    pub inaccurate_above_gsd: f64,
}

/// The default bound of `inaccurate_above_gsd`: ten GSD is no survey's answer.
pub const INACCURATE_ABOVE_GSD: f64 = 10.0;

fn ten() -> f64 {
    INACCURATE_ABOVE_GSD
}

fn ranking() -> Vec<String> {
    vec!["ranking".into()]
}

fn one() -> u64 {
    1
}

/// A suite resolved: scene ids checked, method specs parsed.
#[derive(Debug, Clone)]
pub struct Suite {
    pub name: String,
    pub def: SuiteDef,
    pub scenes: Vec<String>,
    pub methods: Vec<MethodSpec>,
}

/// The names of the suites in `bench/suites.toml`.
pub fn names() -> Vec<String> {
    let t: toml::Table = toml::from_str(SUITES_TOML).expect("bench/suites.toml parses");
    t.keys().cloned().collect()
}

/// Parses a suites file's text (`file` names it in errors) and resolves suite `name`.
pub fn load(file: &str, text: &str, name: &str) -> Result<Suite, String> {
    let all: toml::Table = toml::from_str(text).map_err(|e| format!("{file}: {e}"))?;
    let Some(v) = all.get(name) else {
        return Err(format!(
            "{file} has no suite `{name}`; it has: {}",
            all.keys().cloned().collect::<Vec<_>>().join(", ")
        ));
    };
    let def: SuiteDef = v
        .clone()
        .try_into()
        .map_err(|e: toml::de::Error| format!("{file} [{name}]: {}", e.to_string().trim()))?;
    resolve(file, name, def)
}

/// Checks a suite's scenes, methods and limits.
pub fn resolve(file: &str, name: &str, def: SuiteDef) -> Result<Suite, String> {
    let err = |m: String| format!("{file} [{name}]: {m}");
    let catalog: Vec<String> = bench_scenes::catalog::all()
        .map_err(|e| err(e.to_string()))?
        .iter()
        .map(|s| s.id().to_string())
        .collect();
    let scenes: Vec<String> = if def.scenes.iter().any(|s| s == "all") {
        catalog.clone()
    } else {
        for s in &def.scenes {
            if !catalog.contains(s) {
                return Err(err(format!(
                    "unknown scene `{s}`; the scenes are: {}",
                    catalog.join(", ")
                )));
            }
        }
        def.scenes.clone()
    };
    for s in &scenes {
        let file = bench_scenes::catalog::find(s).map_err(|e| err(e.to_string()))?;
        file.preset(&def.preset).map_err(|e| err(e.to_string()))?;
    }
    if def.methods.is_empty() {
        return Err(err("`methods` is empty".into()));
    }
    let methods = def
        .methods
        .iter()
        .map(|m| MethodSpec::parse(m).map_err(&err))
        .collect::<Result<Vec<_>, _>>()?;
    if def.seeds == 0 {
        return Err(err("`seeds` must be at least 1".into()));
    }
    if !(def.time_limit_s > 0.0) {
        return Err(err(format!(
            "`time_limit_s` must be positive, got {}",
            def.time_limit_s
        )));
    }
    for t in &def.tables {
        if !["ranking", "table6"].contains(&t.as_str()) {
            return Err(err(format!(
                "unknown table `{t}`; the tables are ranking, table6"
            )));
        }
    }
    for k in def.tolerances.keys() {
        if !METRICS.iter().any(|m| m.key == k) {
            return Err(err(format!(
                "tolerance for unknown metric `{k}`; the metrics are: {}",
                METRICS.iter().map(|m| m.key).collect::<Vec<_>>().join(", ")
            )));
        }
    }
    Ok(Suite {
        name: name.to_string(),
        def,
        scenes,
        methods,
    })
}

impl Suite {
    /// The whole matrix in a fixed order: scene, seed, method.
    pub fn jobs(&self) -> Vec<JobKey> {
        let mut jobs = Vec::new();
        for scene in &self.scenes {
            for seed in 1..=self.def.seeds {
                for m in &self.methods {
                    jobs.push(JobKey {
                        scene: scene.clone(),
                        preset: self.def.preset.clone(),
                        seed,
                        method: m.clone(),
                    });
                }
            }
        }
        jobs
    }
}

/// `I/N` (1-based) -> (I, N).
pub fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("--shard {s}: write I/N with 1 <= I <= N, for example 2/8");
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (i.parse().map_err(|_| bad())?, n.parse().map_err(|_| bad())?);
    if n == 0 || i == 0 || i > n {
        return Err(bad());
    }
    Ok((i, n))
}

/// The jobs of shard `i` of `n`: a contiguous part of the matrix, cut between datasets (scene,
/// preset, seed) where there are at least `n` of them, so each dataset is rendered by one shard
/// only (rendering a standard dataset takes minutes; machines without a shared cache would
/// each render every dataset of an interleaved shard). Fewer datasets than shards: `n` nearly
/// equal runs of jobs.
pub fn shard(jobs: &[JobKey], i: usize, n: usize) -> Vec<JobKey> {
    // Start of each dataset's run of jobs (the matrix lists a dataset's jobs together).
    let starts: Vec<usize> = (0..jobs.len())
        .filter(|&k| {
            k == 0 || {
                let (a, b) = (&jobs[k - 1], &jobs[k]);
                (&a.scene, &a.preset, a.seed) != (&b.scene, &b.preset, b.seed)
            }
        })
        .collect();
    let cut = |part: usize| -> usize {
        if starts.len() >= n {
            starts
                .get(part * starts.len() / n)
                .copied()
                .unwrap_or(jobs.len())
        } else {
            part * jobs.len() / n
        }
    };
    jobs[cut(i - 1)..cut(i)].to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_suite_resolves() {
        for n in names() {
            let s = load("bench/suites.toml", SUITES_TOML, &n).unwrap();
            assert!(!s.jobs().is_empty(), "{n}");
        }
    }

    #[test]
    fn bad_suites_name_the_problem() {
        let e = load("x.toml", "[a]\ndescription='d'\npreset='ci'\nscenes=['nowhere']\nmethods=['rust']\ntime_limit_s=1\n", "a").unwrap_err();
        assert!(
            e.contains("unknown scene `nowhere`") && e.contains("uas-seed"),
            "{e}"
        );
        let e = load("x.toml", "[a]\ndescription='d'\npreset='ci'\nscenes=['all']\nmethods=['colmap:warp']\ntime_limit_s=1\n", "a").unwrap_err();
        assert!(e.contains("x.toml [a]") && e.contains("warp"), "{e}");
        let e = load("x.toml", "[a]\ndescription='d'\npreset='huge'\nscenes=['all']\nmethods=['rust']\ntime_limit_s=1\n", "a").unwrap_err();
        assert!(e.contains("no preset `huge`"), "{e}");
        let e = load("x.toml", "[a]\ndescription='d'\n", "b").unwrap_err();
        assert!(e.contains("no suite `b`"), "{e}");
    }

    #[test]
    fn shards_partition_the_matrix() {
        let s = load("bench/suites.toml", SUITES_TOML, "ci").unwrap();
        let jobs = s.jobs();
        let mut all: Vec<JobKey> = (1..=3).flat_map(|i| shard(&jobs, i, 3)).collect();
        all.sort();
        let mut expected = jobs.clone();
        expected.sort();
        assert_eq!(all, expected);
        // Each dataset in one shard only, where there are enough datasets.
        let dataset = |j: &JobKey| (j.scene.clone(), j.preset.clone(), j.seed);
        let datasets: std::collections::BTreeSet<_> = jobs.iter().map(dataset).collect();
        assert!(datasets.len() >= 3);
        for d in &datasets {
            let holders = (1..=3)
                .filter(|&i| shard(&jobs, i, 3).iter().any(|j| &dataset(j) == d))
                .count();
            assert_eq!(holders, 1, "{d:?}");
        }
        // More shards than datasets: runs of jobs, none empty.
        let one: Vec<JobKey> = jobs
            .iter()
            .filter(|j| dataset(j) == dataset(&jobs[0]))
            .cloned()
            .collect();
        assert!(one.len() >= 2);
        assert!((1..=2).all(|i| !shard(&one, i, 2).is_empty()));
        assert!(parse_shard("0/3").is_err() && parse_shard("4/3").is_err());
        assert_eq!(parse_shard("2/3").unwrap(), (2, 3));
    }
}
