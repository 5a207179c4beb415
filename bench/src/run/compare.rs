//! Paired verdicts between two sets of rows (`bench compare A B`), in the manner of COLMAP's
//! benchmark harness: each method's runs in A and B are paired by scene, preset and seed, the
//! mean difference of their headline error (check-point RMSE in GSD where the scene has check
//! points, else camera-centre RMSE in GSD) is resampled over the pairs (a seeded percentile
//! bootstrap, so a rerun gives the same verdict), and its 95 % interval is judged against a
//! minimum effect: wholly below minus the effect, B is better; wholly above it, worse; wholly
//! within it, equivalent; else inconclusive.
//!
//! A run without an accurate model (failed, timed out, inaccurate) counts at the inaccurate
//! bound, and errors are capped there: one wrong model moves the mean by the bound over the
//! pair count, not by its hundreds of GSD.

use super::job::Status;
use super::leaderboard::Row;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::Serialize;

/// The default minimum effect (GSD): a tenth of a pixel on the ground is below what any
/// survey would act on.
pub const MIN_EFFECT_GSD: f64 = 0.1;

/// One method's verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    pub label: String,
    /// Scene x seed pairs found in both.
    pub pairs: usize,
    pub mean_a_gsd: f64,
    pub mean_b_gsd: f64,
    /// Mean of B - A and its bootstrap 95 % interval (GSD).
    pub difference_gsd: f64,
    pub ci95_gsd: [f64; 2],
    /// better / worse / equivalent / inconclusive (B against A).
    pub verdict: &'static str,
}

/// The headline error of a row in GSD, capped at `cap_gsd` (failures at the cap).
fn error_gsd(r: &Row, cap_gsd: f64) -> f64 {
    if !r.status.scored() || r.status == Status::Inaccurate {
        return cap_gsd;
    }
    r.check_rmse_gsd
        .or(r.centre_rmse_gsd)
        .map_or(cap_gsd, |e| e.min(cap_gsd))
}

/// The pair key: scene, preset and seed.
fn key(r: &Row) -> (String, String, u64) {
    (r.scene.clone(), r.preset.clone(), r.seed)
}

/// The verdict on paired differences `d` (B - A) against `min_effect_gsd`.
pub fn judge(d: &[f64], min_effect_gsd: f64, seed: u64) -> ([f64; 2], &'static str) {
    let n = d.len();
    let mean = d.iter().sum::<f64>() / n.max(1) as f64;
    if n < 2 {
        return ([mean, mean], "inconclusive");
    }
    let mut rng = StdRng::seed_from_u64(seed);
    let mut means: Vec<f64> = (0..4000)
        .map(|_| (0..n).map(|_| d[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let ci = [means[99], means[3899]];
    let verdict = if ci[1] < -min_effect_gsd {
        "better"
    } else if ci[0] > min_effect_gsd {
        "worse"
    } else if ci[0] >= -min_effect_gsd && ci[1] <= min_effect_gsd {
        "equivalent"
    } else {
        "inconclusive"
    };
    (ci, verdict)
}

/// The verdict of rows `b` against rows `a`, paired by scene, preset and seed; `None` when no
/// pair exists. The verdict is labelled `label`.
fn paired(
    a: &[&Row],
    b: &[&Row],
    label: String,
    min_effect_gsd: f64,
    cap_gsd: f64,
) -> Option<Verdict> {
    let mut pairs: Vec<(f64, f64)> = a
        .iter()
        .filter_map(|ra| {
            let rb = b.iter().find(|r| key(r) == key(ra))?;
            // A method that could not run here (not installed, no CUDA) was not judged.
            if ra.status == Status::Skipped || rb.status == Status::Skipped {
                return None;
            }
            Some((error_gsd(ra, cap_gsd), error_gsd(rb, cap_gsd)))
        })
        .collect();
    if pairs.is_empty() {
        return None;
    }
    Some(verdict_of_pairs(label, &mut pairs, min_effect_gsd))
}

/// The verdict on (A, B) headline errors paired already (GSD, capped), labelled `label`.
pub fn verdict_of_pairs(label: String, pairs: &mut [(f64, f64)], min_effect_gsd: f64) -> Verdict {
    // The bootstrap draws by index: the pairs in a fixed order, whatever the rows' order.
    pairs.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
    let n = pairs.len() as f64;
    let d: Vec<f64> = pairs.iter().map(|(x, y)| y - x).collect();
    let (ci, verdict) = judge(&d, min_effect_gsd, 0x5eed);
    Verdict {
        pairs: pairs.len(),
        mean_a_gsd: pairs.iter().map(|p| p.0).sum::<f64>() / n,
        mean_b_gsd: pairs.iter().map(|p| p.1).sum::<f64>() / n,
        difference_gsd: d.iter().sum::<f64>() / n,
        ci95_gsd: ci,
        verdict,
        label,
    }
}

/// The method labels of `rows`, first-seen order.
fn labels(rows: &[Row]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for r in rows {
        if !out.contains(&r.label()) {
            out.push(r.label());
        }
    }
    out
}

fn of<'a>(rows: &'a [Row], label: &str) -> Vec<&'a Row> {
    rows.iter().filter(|r| r.label() == label).collect()
}

/// Per method label in both `a` and `b` (in `a`'s order), the paired verdict of B against A.
pub fn compare(a: &[Row], b: &[Row], min_effect_gsd: f64, cap_gsd: f64) -> Vec<Verdict> {
    labels(a)
        .into_iter()
        .filter_map(|l| paired(&of(a, &l), &of(b, &l), l, min_effect_gsd, cap_gsd))
        .collect()
}

/// The best method of `rows` (lowest mean capped headline error over its runs) and every
/// other method's paired verdict against it, over the scenes and seeds both ran.
pub fn against_best(
    rows: &[Row],
    min_effect_gsd: f64,
    cap_gsd: f64,
) -> Option<(String, Vec<Verdict>)> {
    let mean = |l: &str| {
        let e: Vec<f64> = of(rows, l)
            .iter()
            .filter(|r| r.status != Status::Skipped)
            .map(|r| error_gsd(r, cap_gsd))
            .collect();
        if e.is_empty() {
            // Never ran here: it cannot be the best.
            return f64::INFINITY;
        }
        e.iter().sum::<f64>() / e.len() as f64
    };
    let all = labels(rows);
    let best = all
        .iter()
        .min_by(|x, y| mean(x).total_cmp(&mean(y)).then(x.cmp(y)))?
        .clone();
    let v = all
        .iter()
        .filter(|l| **l != best)
        .filter_map(|l| {
            paired(
                &of(rows, &best),
                &of(rows, l),
                l.clone(),
                min_effect_gsd,
                cap_gsd,
            )
        })
        .collect();
    Some((best, v))
}

/// How the verdicts were reached, in a sentence.
fn method_note(min_effect_gsd: f64, cap_gsd: f64) -> String {
    format!(
        "Paired by scene, preset and seed; headline error (check points, else camera centres) \
         in GSD, failures and inaccurate runs at {cap_gsd} GSD; minimum effect {min_effect_gsd} \
         GSD; 95 % percentile bootstrap over the pairs (seeded)."
    )
}

/// The verdicts as a Markdown table.
pub fn markdown(v: &[Verdict], a: &str, b: &str, min_effect_gsd: f64, cap_gsd: f64) -> String {
    format!(
        "# {b} against {a}\n\n{}\n\n{}",
        method_note(min_effect_gsd, cap_gsd),
        table(v, "A (GSD)", "B (GSD)")
    )
}

/// The leaderboard's section: every method against the best one of the run.
pub fn markdown_against_best(rows: &[Row], min_effect_gsd: f64, cap_gsd: f64) -> String {
    let Some((best, v)) = against_best(rows, min_effect_gsd, cap_gsd) else {
        return String::new();
    };
    if v.is_empty() {
        return String::new();
    }
    format!(
        "## Against the best: {best}\n\nEach method (B) against {best} (A), the lowest mean \
         error of the run. {}\n\n{}\n",
        method_note(min_effect_gsd, cap_gsd),
        table(&v, "best (GSD)", "method (GSD)")
    )
}

fn table(v: &[Verdict], a: &str, b: &str) -> String {
    let mut s = format!(
        "| method | pairs | {a} | {b} | B - A (GSD) | 95 % interval | verdict |\n\
         |---|---:|---:|---:|---:|---|---|\n"
    );
    for x in v {
        s += &format!(
            "| {} | {} | {:.3} | {:.3} | {:+.3} | [{:+.3}, {:+.3}] | {} |\n",
            x.label,
            x.pairs,
            x.mean_a_gsd,
            x.mean_b_gsd,
            x.difference_gsd,
            x.ci95_gsd[0],
            x.ci95_gsd[1],
            x.verdict
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::job::{JobKey, MethodSpec};

    /// Nine scenes x three seeds of one method, errors spread 0.2-1.5 GSD with seeded noise.
    fn rows(shift_gsd: f64, noise_seed: u64) -> Vec<Row> {
        let mut s = StdRng::seed_from_u64(noise_seed);
        let mut out = Vec::new();
        for scene in 0..9 {
            for seed in 1..=3 {
                let job = JobKey {
                    scene: format!("scene-{scene}"),
                    preset: "ci".into(),
                    seed,
                    method: MethodSpec::parse("rust:default").unwrap(),
                };
                let mut r = Row::new(&job, 1, Status::Ok, None);
                let base = 0.2 + 0.15 * scene as f64;
                r.centre_rmse_gsd = Some(base + shift_gsd + 0.004 * (s.random::<f64>() - 0.5));
                out.push(r);
            }
        }
        out
    }

    #[test]
    fn a_planted_improvement_is_better_a_tiny_one_equivalent_and_reruns_agree() {
        let a = rows(0.0, 1);
        let better = compare(&a, &rows(-0.5, 2), 0.1, 10.0);
        assert_eq!(better[0].pairs, 27);
        assert_eq!(better[0].verdict, "better", "{better:?}");
        let same = compare(&a, &rows(-0.01, 2), 0.1, 10.0);
        assert_eq!(same[0].verdict, "equivalent", "{same:?}");
        let worse = compare(&a, &rows(0.5, 2), 0.1, 10.0);
        assert_eq!(worse[0].verdict, "worse", "{worse:?}");
        // The same results give the same verdict and interval.
        assert_eq!(compare(&a, &rows(-0.5, 2), 0.1, 10.0), better);
    }

    #[test]
    fn the_leaderboard_judges_every_method_against_the_best() {
        let mut rows = rows(0.0, 1);
        for mut r in self::rows(0.5, 2) {
            r.method = "colmap".into();
            r.settings = "fast".into();
            rows.push(r);
        }
        let md = markdown_against_best(&rows, MIN_EFFECT_GSD, 10.0);
        assert!(md.starts_with("## Against the best: rust:default"), "{md}");
        let line = md.lines().find(|l| l.starts_with("| colmap:fast")).unwrap();
        assert!(
            line.contains("| 27 |") && line.ends_with("| worse |"),
            "{md}"
        );
    }

    #[test]
    fn a_difference_the_pairs_cannot_settle_is_inconclusive_and_failures_count_at_the_cap() {
        let a = rows(0.0, 1);
        let mut b = rows(0.0, 2);
        // One wrong model of 27: +10 GSD on one pair, a mean shift of 0.37 whose interval
        // reaches from about 0 to 1.
        b[4].status = Status::Failed;
        let v = compare(&a, &b, 0.1, 10.0);
        assert_eq!(v[0].verdict, "inconclusive", "{v:?}");
        assert!(
            (v[0].difference_gsd - (10.0 - 0.35) / 27.0).abs() < 0.01,
            "{v:?}"
        );
        // A skipped run (the tool cannot run here) is left out of the pairs, not a failure.
        let mut c = rows(0.0, 2);
        c[4].status = Status::Skipped;
        let v = compare(&a, &c, 0.1, 10.0);
        assert_eq!(v[0].pairs, 26, "{v:?}");
        assert!(v[0].difference_gsd.abs() < 0.05, "{v:?}");
        // Every run skipped: no verdict at all.
        for r in c.iter_mut() {
            r.status = Status::Skipped;
        }
        assert!(compare(&a, &c, 0.1, 10.0).is_empty());
    }
}
