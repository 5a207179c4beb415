//! `bench run --check`'s second look at the methods that vary from run to run with the same
//! seed (`method_tolerances`: COLMAP, pycolmap): each of their rows that regressed is run again,
//! up to [`VARYING_RERUNS`] times, before the regression counts, and the first run that passes
//! is kept. COLMAP 3.8 cannot be made to repeat from outside (see `check.rs`), so one run of
//! such a row says little. `bench merge --check` cannot run anything and judges the rows it is
//! given.
//!
//! The trade-off: a row that fails one run in three still passes the check 26 times in 27, but
//! a change that makes a row fail half its runs passes within three runs 7 times in 8. The
//! leaderboard's notes name every row kept from a later run, so a rising count shows.

use super::check::{self, Baseline};
use super::{RunOptions, RunResult};

/// How many more runs a regressed row of a varying method gets.
pub const VARYING_RERUNS: usize = 2;

/// What the reruns did: `kept`, one line per row that passed on a later run (for the
/// leaderboard's notes and the check's unstable list); `failed`, one per row that regressed on
/// every run.
#[derive(Debug, Default)]
pub struct Reruns {
    pub kept: Vec<String>,
    pub failed: Vec<String>,
}

/// The regression lines about `name` in `r`, without the row's name.
fn reasons(r: &check::CheckReport, name: &str) -> String {
    let lines: Vec<&str> = r
        .regressions
        .iter()
        .filter_map(|l| l.strip_prefix(name)?.strip_prefix(": "))
        .collect();
    lines.join("; ")
}

/// Runs each regressed row of a varying method again with `run` (fresh, so the cache holds
/// the last run), replacing it in `result` by each new run until one passes.
pub fn varying_rows(
    o: &RunOptions,
    b: &Baseline,
    result: &mut RunResult,
    run: &mut dyn FnMut(&RunOptions) -> RunResult,
) -> Reruns {
    let first = check::check(b, &result.rows, &result.expected);
    let mut out = Reruns::default();
    for name in first.rerunnable(b, &result.rows) {
        let (Some(job), Some(at)) = (
            o.matrix.iter().find(|j| j.name() == name),
            result.rows.iter().position(|r| r.name == name),
        ) else {
            continue;
        };
        let again = RunOptions {
            suite: o.suite.clone(),
            matrix: vec![job.clone()],
            out: o.out.clone(),
            cache: o.cache.clone(),
            shard: None,
            fresh: true,
            verify: o.verify,
            reuse: Default::default(),
        };
        let mut why = vec![reasons(&first, &name)];
        for attempt in 1..=VARYING_RERUNS {
            eprintln!(
                "{name}: regressed on run {attempt} ({}); running it again",
                why[attempt - 1]
            );
            let Some(row) = run(&again).rows.pop() else {
                break;
            };
            result.rows[at] = row;
            let now = check::check(b, &result.rows, &result.expected);
            if !now.regressed_rows.contains(&name) {
                out.kept.push(format!(
                    "{name}: run {} of the same dataset kept; {} before it regressed ({})",
                    attempt + 1,
                    if attempt == 1 { "the run" } else { "the runs" },
                    why.join("; then ")
                ));
                break;
            }
            why.push(reasons(&now, &name));
            if attempt == VARYING_RERUNS {
                out.failed.push(format!(
                    "{name}: regressed on each of its {} runs ({})",
                    attempt + 1,
                    why.join("; then ")
                ));
            }
        }
    }
    out
}
