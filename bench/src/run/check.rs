//! Regression baselines: `bench run --check BASELINE` and `--update-baseline FILE`.
//!
//! A baseline holds, per row, its status and metrics, and the tolerances it is judged with. A
//! check fails, naming the row, when a row that was ok is now not ok (failed, timed out,
//! skipped or missing), or a metric is worse than `baseline + max(absolute, relative x
//! |baseline|)` in its bad direction. Rows new since the baseline pass (and are listed).
//!
//! Methods that vary from run to run with the same seed (`method_tolerances`: COLMAP,
//! pycolmap) are held to a success only where they solved the scene: a row of theirs that was
//! ok but registered fewer than every image sits at the edge of what the method can do, and
//! may fail on the next run without anything having changed (pycolmap's global mapper made a
//! 23-of-24 model of checker-room ci in one run and none in the next, from the same dataset).
//! Such a row's failure is listed as unstable, not judged a regression. Any other regressed row
//! of theirs is run again before it counts (`bench run` does, in `super::rerun`):
//! COLMAP 3.8 cannot be made to repeat from outside. Its extraction threads number the images
//! in the order they finish, and its CPU matcher differs by a match or two on 122 of 276 pairs
//! of facade-orbit ci between two runs even on one thread with the image ids fixed.
//!
//! Times are judged at the baseline machine's speed: each is divided by the machine's time
//! scale, the median over the rows ok in both of (time now / time in the baseline). The ci
//! baseline's machine and a later CI machine differed by 2.6x on every method alike, which no
//! tolerance both catches a regression through and survives; a ratio between methods of one
//! run holds. The median is over every method, the peers' rows included, so one method slowing
//! down does not move it.

use super::job::Status;
use super::leaderboard::{METRICS, Row};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// How much worse a metric may get.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tolerance {
    /// Fraction of the baseline value.
    #[serde(default)]
    pub relative: f64,
    /// In the metric's unit.
    #[serde(default)]
    pub absolute: f64,
}

/// The tolerances a baseline gets unless its suite says otherwise. Accuracy metrics allow the
/// run-to-run spread of a non-deterministic method (COLMAP's threads) plus a margin; time and
/// memory allow for a shared, noisy machine.
pub fn default_tolerances() -> BTreeMap<String, Tolerance> {
    let t = |relative, absolute| Tolerance { relative, absolute };
    [
        ("time_s", t(2.0, 5.0)),
        ("peak_memory_mib", t(1.0, 100.0)),
        ("registered_fraction", t(0.0, 0.0)),
        ("centre_rmse_gsd", t(0.5, 0.05)),
        ("surface_rmse_m", t(0.5, 0.02)),
        ("check_rmse_gsd", t(0.5, 0.1)),
        ("reprojection_mean_px", t(0.5, 0.1)),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// The tolerances of methods whose results vary from run to run with the same seed. COLMAP
/// 3.8's multi-threaded mapper gave camera-centre RMSEs of 0.21 m and 0.58 m on two runs of one
/// uas-seed ci dataset, and 0.026 m and 0.51 m on repetitive-texture. pycolmap's adapter fixes
/// what it can cheaply (image order, every seed, one incremental-mapper thread: see its
/// header), but FAISS matching and the global mapper's threads still vary (0.0125 m and
/// 0.0096 m on corridor ci with the global mapper).
/// No accuracy tolerance is both safe and useful for them, so their rows are checked for
/// status, registration (one image in five may come and go) and time only; their accuracy is
/// what `--seeds N` and its intervals are for.
pub fn default_method_tolerances() -> BTreeMap<String, BTreeMap<String, Tolerance>> {
    let t = |relative, absolute| Tolerance { relative, absolute };
    let status_only: BTreeMap<String, Tolerance> = [
        ("time_s", t(2.0, 30.0)),
        ("registered_fraction", t(0.0, 0.2)),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    [("colmap", status_only.clone()), ("pycolmap", status_only)]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineRow {
    pub name: String,
    pub status: Status,
    pub metrics: BTreeMap<String, f64>,
    /// The headline error (check points, else camera centres) in GSD, for the paired
    /// verdicts of a method run with several seeds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub headline_gsd: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Baseline {
    pub suite: String,
    /// Metric key -> tolerance; only these metrics are checked.
    pub tolerances: BTreeMap<String, Tolerance>,
    /// Method family -> metric -> tolerance: for that method's rows, these replace `tolerances`
    /// (a metric not listed is not checked for it).
    #[serde(default)]
    pub method_tolerances: BTreeMap<String, BTreeMap<String, Tolerance>>,
    pub rows: Vec<BaselineRow>,
}

impl Baseline {
    pub fn from_rows(suite: &str, tolerances: BTreeMap<String, Tolerance>, rows: &[Row]) -> Self {
        Baseline {
            suite: suite.to_string(),
            rows: rows
                .iter()
                .map(|r| BaselineRow {
                    name: r.name.clone(),
                    status: r.status,
                    metrics: tolerances
                        .keys()
                        .filter_map(|k| Some((k.clone(), r.metric(k)?)))
                        .collect(),
                    headline_gsd: r.check_rmse_gsd.or(r.centre_rmse_gsd),
                })
                .collect(),
            tolerances,
            method_tolerances: default_method_tolerances(),
        }
    }

    pub fn load(path: &std::path::Path) -> Result<Baseline, String> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            format!(
                "cannot read baseline {}: {e} (write one with --update-baseline)",
                path.display()
            )
        })?;
        let b: Baseline =
            serde_json::from_str(&text).map_err(|e| format!("baseline {}: {e}", path.display()))?;
        let keys = b
            .tolerances
            .keys()
            .chain(b.method_tolerances.values().flat_map(|t| t.keys()));
        for k in keys {
            if !METRICS.iter().any(|m| m.key == k) {
                return Err(format!(
                    "baseline {}: tolerance for unknown metric `{k}`",
                    path.display()
                ));
            }
        }
        Ok(b)
    }
}

/// The outcome of a check.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CheckReport {
    /// One line per regression, naming the row.
    pub regressions: Vec<String>,
    /// The names of the rows those lines are about (a paired verdict names a method, not a
    /// row, and is not among them).
    pub regressed_rows: Vec<String>,
    /// Rows in this run the baseline does not know.
    pub new_rows: Vec<String>,
    /// Rows of a run-to-run varying method that had only partly solved their scene in the
    /// baseline and failed now: listed, not regressions.
    pub unstable: Vec<String>,
    /// Per method run with several seeds in both: its paired verdict against the baseline
    /// (a `worse` one is also a regression).
    pub verdicts: Vec<String>,
    pub checked: usize,
    /// This machine's times over the baseline's (the median ratio), and the rows it is the
    /// median of; times are judged after dividing by it.
    pub time_scale: TimeScale,
}

/// How much slower (> 1) or faster this run's machine is than the baseline's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeScale {
    pub ratio: f64,
    pub rows: usize,
}

impl Default for TimeScale {
    fn default() -> Self {
        TimeScale {
            ratio: 1.0,
            rows: 0,
        }
    }
}

/// Rows faster than this carry mostly process start-up, whose cost does not scale with the
/// machine's speed the way the work does.
const TIME_SCALE_MIN_S: f64 = 1.0;
/// Fewer rows than this leave the scale at 1: a median of a handful would absorb a real
/// slowdown of one method.
const TIME_SCALE_MIN_ROWS: usize = 5;

/// The median of (time now / time in the baseline) over the expected rows ok in both.
fn time_scale(
    baseline: &Baseline,
    by_name: &BTreeMap<&str, &Row>,
    expected: &[String],
) -> TimeScale {
    let mut ratios: Vec<f64> = baseline
        .rows
        .iter()
        .filter(|b| b.status == Status::Ok && expected.contains(&b.name))
        .filter_map(|b| {
            let r = by_name.get(b.name.as_str())?;
            let was = *b.metrics.get("time_s")?;
            let now = r.time_s?;
            (r.status == Status::Ok && was >= TIME_SCALE_MIN_S && now >= TIME_SCALE_MIN_S)
                .then(|| now / was)
        })
        .collect();
    if ratios.len() < TIME_SCALE_MIN_ROWS {
        return TimeScale::default();
    }
    ratios.sort_by(f64::total_cmp);
    let n = ratios.len();
    let ratio = if n % 2 == 1 {
        ratios[n / 2]
    } else {
        0.5 * (ratios[n / 2 - 1] + ratios[n / 2])
    };
    TimeScale { ratio, rows: n }
}

impl CheckReport {
    pub fn passed(&self) -> bool {
        self.regressions.is_empty()
    }

    fn regress(&mut self, row: &str, line: String) {
        self.regressions.push(line);
        if !self.regressed_rows.iter().any(|r| r == row) {
            self.regressed_rows.push(row.to_string());
        }
    }

    /// The regressed rows of methods that vary from run to run with the same seed
    /// (`method_tolerances`): a row of theirs may fail once and pass on the next run of the
    /// same dataset (COLMAP 3.8 registered 24, 24, then 19 of facade-orbit ci's 24 images),
    /// so these are run again before the check is believed (`super::rerun`). Deterministic
    /// methods' rows are not: the same inputs give them the same row. Nor are skipped rows: a
    /// tool that is not installed stays so.
    pub fn rerunnable(&self, baseline: &Baseline, rows: &[Row]) -> Vec<String> {
        self.regressed_rows
            .iter()
            .filter(|name| {
                rows.iter().any(|r| {
                    &r.name == *name
                        && r.status != Status::Skipped
                        && baseline.method_tolerances.contains_key(r.method.as_str())
                })
            })
            .cloned()
            .collect()
    }
}

/// `scene/preset/sSEED/method:settings` -> (method:settings, seed).
fn label_and_seed(name: &str) -> Option<(&str, u64)> {
    let mut parts = name.rsplitn(2, '/');
    let label = parts.next()?;
    let seed = parts
        .next()?
        .rsplit('/')
        .next()?
        .strip_prefix('s')?
        .parse()
        .ok()?;
    Some((label, seed))
}

/// The methods judged by paired verdicts: those with two or more seeds among the rows both
/// the baseline and this run hold. Each gets its verdict (run against baseline, failures and
/// inaccurate rows at the inaccurate bound), the regression a `worse` one.
fn verdicts(
    baseline: &Baseline,
    by_name: &BTreeMap<&str, &Row>,
    expected: &[String],
) -> BTreeMap<String, super::compare::Verdict> {
    let cap = super::suite::INACCURATE_ABOVE_GSD;
    let capped = |ok: bool, e: Option<f64>| {
        if ok {
            e.map_or(cap, |e| e.min(cap))
        } else {
            cap
        }
    };
    let mut pairs: BTreeMap<String, (Vec<u64>, Vec<(f64, f64)>)> = BTreeMap::new();
    for b in baseline.rows.iter().filter(|b| expected.contains(&b.name)) {
        let (Some((label, seed)), Some(r)) =
            (label_and_seed(&b.name), by_name.get(b.name.as_str()))
        else {
            continue;
        };
        // A baseline written before it stored the headline error cannot be paired.
        if b.status == Status::Ok && b.headline_gsd.is_none() {
            pairs.entry(label.to_string()).or_default().0.push(u64::MAX);
            continue;
        }
        let was = capped(b.status == Status::Ok, b.headline_gsd);
        let now = capped(
            r.status == Status::Ok,
            r.check_rmse_gsd.or(r.centre_rmse_gsd),
        );
        let e = pairs.entry(label.to_string()).or_default();
        e.0.push(seed);
        e.1.push((was, now));
    }
    pairs
        .into_iter()
        .filter_map(|(label, (mut seeds, mut p))| {
            seeds.sort_unstable();
            seeds.dedup();
            if seeds.len() < 2 || seeds.contains(&u64::MAX) {
                return None;
            }
            let v = super::compare::verdict_of_pairs(
                label.clone(),
                &mut p,
                super::compare::MIN_EFFECT_GSD,
            );
            Some((label, v))
        })
        .collect()
}

/// The metrics that say how wrong a model is (the headline errors).
const ERROR_METRICS: [&str; 2] = ["centre_rmse_gsd", "check_rmse_gsd"];

/// Compares a run's rows with a baseline. Only the rows this run was asked for are judged, so a
/// shard can be checked against the whole baseline: pass `expected` = the run's job names.
/// A method with several seeds in both is judged by its paired verdict (a statistical
/// statement: worse by more than the minimum effect, with 95 % confidence), its rows' status
/// and accuracy tolerances not applied; its time and memory still are, row by row.
pub fn check(baseline: &Baseline, rows: &[Row], expected: &[String]) -> CheckReport {
    let mut report = CheckReport::default();
    let by_name: BTreeMap<&str, &Row> = rows.iter().map(|r| (r.name.as_str(), r)).collect();
    let judged = verdicts(baseline, &by_name, expected);
    report.time_scale = time_scale(baseline, &by_name, expected);
    for v in judged.values() {
        let line = format!(
            "{}: {} against the baseline over {} scene x seed pairs: {:+.3} GSD [{:+.3}, {:+.3}] (minimum effect {} GSD)",
            v.label,
            v.verdict,
            v.pairs,
            v.difference_gsd,
            v.ci95_gsd[0],
            v.ci95_gsd[1],
            super::compare::MIN_EFFECT_GSD
        );
        if v.verdict == "worse" {
            report.regressions.push(line.clone());
        }
        report.verdicts.push(line);
    }
    for b in &baseline.rows {
        if !expected.contains(&b.name) {
            continue;
        }
        report.checked += 1;
        let Some(r) = by_name.get(b.name.as_str()) else {
            report.regress(&b.name, format!("{}: in the baseline but not run", b.name));
            continue;
        };
        if judged.contains_key(&r.label()) {
            if b.status == Status::Ok && r.status == Status::Ok {
                check_metrics(baseline, b, r, &["time_s", "peak_memory_mib"], &mut report);
            }
            continue;
        }
        let varies = baseline.method_tolerances.contains_key(r.method.as_str());
        let solved = b
            .metrics
            .get("registered_fraction")
            .is_some_and(|&f| f >= 1.0 - 1e-9);
        if b.status == Status::Ok && r.status != Status::Ok && varies && !solved {
            report.unstable.push(format!(
                "{}: was ok with part of the scene registered, now {}: {}",
                b.name,
                r.status.name(),
                r.error.as_deref().unwrap_or("")
            ));
            continue;
        }
        let tolerances = baseline
            .method_tolerances
            .get(r.method.as_str())
            .unwrap_or(&baseline.tolerances);
        // Accuracy the baseline does not hold a method to (the peers' run-to-run spread) may
        // cross the inaccurate bound either way without a regression.
        let accuracy_checked = ERROR_METRICS.iter().any(|k| tolerances.contains_key(*k));
        // A baseline written before degenerate models were judged holds them as ok with no
        // error: the rule changed, not the method.
        let measured = ERROR_METRICS.iter().any(|k| b.metrics.contains_key(*k));
        let degenerate = r
            .error
            .as_deref()
            .is_some_and(|e| e.starts_with("degenerate"));
        if b.status == Status::Ok && r.status == Status::Inaccurate && !measured && degenerate {
            report.unstable.push(format!(
                "{}: was ok with no error measured, now inaccurate: {} (the baseline predates the rule; write it again with --update-baseline)",
                b.name,
                r.error.as_deref().unwrap_or("")
            ));
            continue;
        }
        if b.status == Status::Ok && r.status == Status::Inaccurate && !accuracy_checked {
            report.unstable.push(format!(
                "{}: was ok, now inaccurate: {}",
                b.name,
                r.error.as_deref().unwrap_or("")
            ));
            continue;
        }
        if b.status == Status::Ok && r.status != Status::Ok {
            let line = format!(
                "{}: was ok, now {}: {}",
                b.name,
                r.status.name(),
                r.error.as_deref().unwrap_or("")
            );
            report.regress(&b.name, line);
            continue;
        }
        if r.status != Status::Ok {
            continue;
        }
        let keys: Vec<&str> = tolerances.keys().map(String::as_str).collect();
        check_metrics(baseline, b, r, &keys, &mut report);
    }
    for r in rows {
        if !baseline.rows.iter().any(|b| b.name == r.name) {
            report.new_rows.push(r.name.clone());
        }
    }
    report
}

/// The tolerance checks of `keys` (those the row's method has a tolerance for) on one row.
fn check_metrics(
    baseline: &Baseline,
    b: &BaselineRow,
    r: &Row,
    keys: &[&str],
    report: &mut CheckReport,
) {
    let tolerances = baseline
        .method_tolerances
        .get(r.method.as_str())
        .unwrap_or(&baseline.tolerances);
    for (key, tol) in tolerances
        .iter()
        .filter(|(k, _)| keys.contains(&k.as_str()))
    {
        let Some(&was) = b.metrics.get(key) else {
            continue;
        };
        let metric = METRICS
            .iter()
            .find(|m| m.key == key)
            .expect("checked on load");
        let Some(measured) = (metric.get)(r) else {
            let line = format!("{}: {} was {was:.4}, now missing", b.name, metric.label);
            report.regress(&b.name, line);
            continue;
        };
        let scaled = key == "time_s" && report.time_scale.ratio != 1.0;
        let now = if scaled {
            measured / report.time_scale.ratio
        } else {
            measured
        };
        let allowed = tol.absolute.max(tol.relative * was.abs());
        let worse = if metric.lower_is_better {
            now - was
        } else {
            was - now
        };
        if worse > allowed + 1e-12 {
            let measured_note = if scaled {
                format!(
                    " at the baseline machine's speed; {measured:.4} measured, machine time scale {:.2}",
                    report.time_scale.ratio
                )
            } else {
                String::new()
            };
            let line = format!(
                "{}: {} worsened from {was:.4} to {now:.4} (tolerance {allowed:.4}{measured_note})",
                b.name, metric.label
            );
            report.regress(&b.name, line);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::job::{JobKey, MethodSpec};

    fn row(label: &str, err: f64, status: Status) -> Row {
        let job = JobKey {
            scene: "uas-seed".into(),
            preset: "ci".into(),
            seed: 1,
            method: MethodSpec::parse(label).unwrap(),
        };
        let mut r = Row::new(&job, 3, status, None);
        r.centre_rmse_gsd = Some(err);
        r.time_s = Some(10.0);
        r.images = Some(24);
        r.registered = Some(24);
        r
    }

    /// `label` on three scenes x three seeds, headline error `err(scene, seed)` GSD.
    fn seeded(label: &str, err: impl Fn(usize, u64) -> f64) -> Vec<Row> {
        let mut rows = Vec::new();
        for (k, scene) in ["uas-seed", "corridor", "turntable"].iter().enumerate() {
            for seed in 1..=3 {
                let job = JobKey {
                    scene: scene.to_string(),
                    preset: "ci".into(),
                    seed,
                    method: MethodSpec::parse(label).unwrap(),
                };
                let mut r = Row::new(&job, 3, Status::Ok, None);
                r.centre_rmse_gsd = Some(err(k, seed));
                r.time_s = Some(10.0);
                (r.images, r.registered) = (Some(24), Some(24));
                rows.push(r);
            }
        }
        rows
    }

    #[test]
    fn with_seeds_a_regression_is_a_paired_verdict_not_a_tolerance() {
        let base = seeded("rust:default", |k, s| {
            0.3 + 0.1 * k as f64 + 0.01 * s as f64
        });
        let names: Vec<String> = base.iter().map(|r| r.name.clone()).collect();
        let b = Baseline::from_rows("ci", default_tolerances(), &base);
        let r = check(&b, &base, &names);
        assert!(r.passed(), "{:?}", r.regressions);
        assert!(r.verdicts[0].contains("equivalent"), "{:?}", r.verdicts);
        // Every run 0.5 GSD worse: beyond the 0.1 GSD minimum effect with confidence.
        let worse = seeded("rust:default", |k, s| {
            0.8 + 0.1 * k as f64 + 0.01 * s as f64
        });
        let r = check(&b, &worse, &names);
        assert_eq!(r.regressions.len(), 1, "{:?}", r.regressions);
        assert!(
            r.regressions[0].starts_with("rust:default: worse"),
            "{:?}",
            r.regressions
        );
        // One seed failing on one scene, the rest as before: counted at the 10 GSD bound in
        // the paired mean, inconclusive over nine pairs, not a row-by-row regression.
        let mut one_failed = base.clone();
        one_failed[4].status = Status::Failed;
        let r = check(&b, &one_failed, &names);
        assert!(r.passed(), "{:?}", r.regressions);
        assert!(r.verdicts[0].contains("inconclusive"), "{:?}", r.verdicts);
    }

    #[test]
    fn passes_on_itself_and_fails_on_a_regression_naming_the_row() {
        let rows = vec![
            row("rust:default", 0.2, Status::Ok),
            row("colmap:fast", 2.0, Status::Ok),
        ];
        let names: Vec<String> = rows.iter().map(|r| r.name.clone()).collect();
        let b = Baseline::from_rows("ci", default_tolerances(), &rows);
        assert!(check(&b, &rows, &names).passed());

        let mut worse = rows.clone();
        worse[0].centre_rmse_gsd = Some(0.5);
        let r = check(&b, &worse, &names);
        assert_eq!(r.regressions.len(), 1, "{:?}", r.regressions);
        assert!(r.regressions[0].starts_with("uas-seed/ci/s1/rust:default: centre RMSE (GSD)"));

        // Within tolerance (0.2 + max(0.05, 0.5 x 0.2) = 0.3).
        let mut slightly = rows.clone();
        slightly[0].centre_rmse_gsd = Some(0.29);
        assert!(check(&b, &slightly, &names).passed());

        let mut failed = rows.clone();
        failed[1].status = Status::Failed;
        failed[1].error = Some("mapper made no model".into());
        let r = check(&b, &failed, &names);
        assert!(r.regressions[0].contains("colmap:fast: was ok, now failed: mapper made no model"));

        let mut partial = rows.clone();
        partial[0].registered = Some(20);
        assert!(!check(&b, &partial, &names).passed());

        // A missing row fails; a row outside the expected set (another shard's) is not judged.
        assert!(!check(&b, &rows[..1], &names).passed());
        assert!(check(&b, &rows[..1], &names[..1]).passed());

        // COLMAP's accuracy varies between runs: not judged; its registration and status are.
        let mut colmap = rows.clone();
        colmap[1].centre_rmse_gsd = Some(40.0);
        assert!(check(&b, &colmap, &names).passed());
        colmap[1].registered = Some(22);
        assert!(
            check(&b, &colmap, &names).passed(),
            "2 of 24 may come and go"
        );
        colmap[1].registered = Some(12);
        assert!(!check(&b, &colmap, &names).passed());
    }

    /// A peer whose accuracy the baseline does not check may cross the inaccurate bound
    /// (unstable, not a regression); a method held to its accuracy may not.
    #[test]
    fn turning_inaccurate_is_a_regression_only_where_accuracy_is_checked() {
        let rows = vec![
            row("rust:default", 0.2, Status::Ok),
            row("colmap:fast", 9.0, Status::Ok),
        ];
        let names: Vec<String> = rows.iter().map(|r| r.name.clone()).collect();
        let b = Baseline::from_rows("ci", default_tolerances(), &rows);
        let mut worse = rows.clone();
        for r in &mut worse {
            r.centre_rmse_gsd = Some(12.0);
            r.judge(10.0);
            assert_eq!(r.status, Status::Inaccurate);
        }
        let r = check(&b, &worse, &names);
        assert_eq!(r.regressions.len(), 1, "{:?}", r.regressions);
        assert!(r.regressions[0].contains("rust:default: was ok, now inaccurate"));
        assert_eq!(r.unstable.len(), 1, "{:?}", r.unstable);
        assert!(r.unstable[0].contains("colmap:fast: was ok, now inaccurate"));
    }

    #[test]
    fn a_degenerate_row_ok_in_an_older_baseline_is_not_a_regression() {
        // openmvg-rs on corridor ci: 2 of 22 images, no error measured, ok in the baseline.
        let mut old = row("openmvg-rs:incremental", 0.0, Status::Ok);
        (old.centre_rmse_gsd, old.registered, old.images) = (None, Some(2), Some(22));
        let names = vec![old.name.clone()];
        let b = Baseline::from_rows("ci", default_tolerances(), std::slice::from_ref(&old));
        let mut now = old.clone();
        now.judge(10.0);
        assert_eq!(now.status, Status::Inaccurate);
        let r = check(&b, &[now.clone()], &names);
        assert!(r.passed(), "{:?}", r.regressions);
        assert!(
            r.unstable[0].contains("predates the rule"),
            "{:?}",
            r.unstable
        );
        // Any other way of turning inaccurate stays a regression for a method held to its
        // accuracy.
        now.error = Some("camera-centre RMSE 12.0 GSD, over the suite's bound".into());
        let r = check(&b, &[now], &names);
        assert_eq!(r.regressions.len(), 1, "{:?}", r.regressions);
    }

    #[test]
    fn only_a_varying_methods_regressed_rows_are_run_again() {
        let base = vec![
            row("rust:default", 0.2, Status::Ok),
            row("colmap:fast", 2.0, Status::Ok),
            row("pycolmap:fast", 2.0, Status::Ok),
        ];
        let names: Vec<String> = base.iter().map(|r| r.name.clone()).collect();
        let b = Baseline::from_rows("ci", default_tolerances(), &base);
        // COLMAP registers 19 of 24 (as it did once on facade-orbit ci), rust:default's centre
        // error doubles, pycolmap is as it was.
        let mut now = base.clone();
        now[0].centre_rmse_gsd = Some(0.4);
        now[1].registered = Some(19);
        let r = check(&b, &now, &names);
        assert_eq!(r.regressed_rows, vec![names[0].clone(), names[1].clone()]);
        assert_eq!(r.rerunnable(&b, &now), vec![names[1].clone()]);
        assert!(check(&b, &base, &names).rerunnable(&b, &base).is_empty());
        // A peer that is not installed stays so: its row is not run again.
        now[1].status = Status::Skipped;
        assert!(check(&b, &now, &names).rerunnable(&b, &now).is_empty());
    }

    #[test]
    fn a_varying_method_may_fail_only_where_it_had_not_solved_the_scene() {
        let mut rows = vec![
            row("rust:default", 0.2, Status::Ok),
            row("pycolmap:fast", 2.0, Status::Ok),
            row("pycolmap:global-fast", 2.0, Status::Ok),
        ];
        for r in &mut rows[1..] {
            r.scene = "checker-room".into();
            r.name = r.name.replace("uas-seed", "checker-room");
        }
        rows[0].registered = Some(23);
        rows[2].registered = Some(23);
        let names: Vec<String> = rows.iter().map(|r| r.name.clone()).collect();
        let b = Baseline::from_rows("ci", default_tolerances(), &rows);
        let mut failed = rows.clone();
        for r in &mut failed {
            r.status = Status::Failed;
            r.error = Some("the mapper made no model".into());
        }
        let r = check(&b, &failed, &names);
        // Rust repeats itself: its failure is a regression even on a partly solved scene;
        // pycolmap's is one only where it had registered every image.
        assert_eq!(r.regressions.len(), 2, "{:?}", r.regressions);
        assert!(r.regressions[0].contains("rust:default: was ok, now failed"));
        assert!(r.regressions[1].contains("checker-room/ci/s1/pycolmap:fast: was ok"));
        assert_eq!(r.unstable.len(), 1, "{:?}", r.unstable);
        assert!(r.unstable[0].starts_with("checker-room/ci/s1/pycolmap:global-fast"));
    }

    /// Every row 3.4x slower is a slower machine, not a regression; one method 3.5x slower
    /// than the rest on that machine is one, whatever the tolerance on the raw times.
    #[test]
    fn times_are_judged_at_the_baseline_machines_speed() {
        let rows: Vec<Row> = ["rust:default", "colmap:fast", "pycolmap:fast"]
            .iter()
            .flat_map(|m| seeded(m, |_, _| 1.0))
            .collect();
        let names: Vec<String> = rows.iter().map(|r| r.name.clone()).collect();
        let b = Baseline::from_rows("ci", default_tolerances(), &rows);
        let mut slower_machine = rows.clone();
        for r in &mut slower_machine {
            r.time_s = Some(32.0 + r.seed as f64);
        }
        let r = check(&b, &slower_machine, &names);
        assert!(r.passed(), "{:?}", r.regressions);
        assert!(
            (r.time_scale.ratio - 3.4).abs() < 1e-9,
            "{:?}",
            r.time_scale
        );
        assert_eq!(r.time_scale.rows, 27);
        // rust:default 3.5x the others on that machine: 10 s became 119 s, judged as 35 s.
        let mut one_slower = slower_machine.clone();
        for r in one_slower.iter_mut().filter(|r| r.method == "rust") {
            r.time_s = Some(119.0);
        }
        let r = check(&b, &one_slower, &names);
        assert_eq!(r.regressions.len(), 9, "{:?}", r.regressions);
        assert!(
            r.regressions
                .iter()
                .all(|l| l.contains("rust:default: time"))
        );
        assert!(
            r.regressions[0].contains("119.0000 measured"),
            "{}",
            r.regressions[0]
        );
        // Too few rows to tell a machine from a method: times are judged as measured.
        let r = check(&b, &slower_machine[..4], &names[..4]);
        assert_eq!(r.time_scale, TimeScale::default());
        assert_eq!(r.regressions.len(), 4, "{:?}", r.regressions);
    }
}
