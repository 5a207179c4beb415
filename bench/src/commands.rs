//! `bench run`, `bench merge` and `bench sweep`: argument handling, progress, exit codes.

use crate::run::check::{self, Baseline};
use crate::run::job::MethodSpec;
use crate::run::leaderboard::Row;
use crate::run::output::{self, Leaderboard};
use crate::run::rerun::Reruns;
use crate::run::{self as runner, RunOptions, suite};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Options of `bench run`.
#[derive(Debug, Clone, Default)]
pub struct RunArgs {
    pub suite: String,
    pub suite_file: Option<PathBuf>,
    pub methods: Vec<String>,
    pub seeds: Option<u64>,
    pub shard: Option<String>,
    pub check: Option<PathBuf>,
    pub update_baseline: Option<PathBuf>,
    pub out: Option<PathBuf>,
    pub cache: Option<PathBuf>,
    pub fresh: bool,
    pub time_limit_s: Option<f64>,
    /// Skip the cached datasets' sha256 check.
    pub no_verify: bool,
    /// Results folders whose keyed rows stand in for cached ones.
    pub reuse: Vec<PathBuf>,
}

fn fail(what: &str, e: impl std::fmt::Display) -> ExitCode {
    eprintln!("bench {what}: {e}");
    ExitCode::from(2)
}

/// The cache folder: `--cache`, else `BENCH_CACHE`, else `.bench-cache` here.
pub fn cache_dir(arg: Option<&Path>) -> PathBuf {
    arg.map(Path::to_path_buf)
        .or_else(|| std::env::var_os("BENCH_CACHE").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from(".bench-cache"))
}

/// Runs the jobs: a bar on a terminal, and one line per finished job (above the bar, or on
/// stderr in pipes and CI).
fn run_with_progress(o: &RunOptions) -> runner::RunResult {
    let (bar, tty) = progress_printer();
    let start = std::time::Instant::now();
    let result = runner::run(o, &mut |done, total, line| {
        // (k, n, job name) as job k+1 starts; (k+1, n, result line) as it ends.
        bar.set_length(total as u64);
        if done as u64 > bar.position() {
            bar.set_position(done as u64);
            if tty {
                bar.println(line);
            } else {
                // Logs (CI, Slurm) get the elapsed wall time and the job count on each line.
                let t = start.elapsed().as_secs();
                eprintln!(
                    "[{:02}:{:02}:{:02} {done}/{total}] {line}",
                    t / 3600,
                    t / 60 % 60,
                    t % 60
                );
            }
        } else {
            bar.set_message(line.to_string());
        }
    });
    bar.finish_and_clear();
    result
}

fn progress_printer() -> (indicatif::ProgressBar, bool) {
    let tty = std::io::stderr().is_terminal();
    let bar = if tty {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} jobs {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    (bar, tty)
}

fn report_check(
    path: &Path,
    b: &Baseline,
    rows: &[Row],
    expected: &[String],
    reruns: &Reruns,
) -> bool {
    let r = check::check(b, rows, expected);
    for line in reruns.kept.iter().chain(&r.unstable) {
        eprintln!("unstable (not a regression): {line}");
    }
    for line in &r.verdicts {
        println!("paired verdict: {line}");
    }
    if r.time_scale.rows > 0 {
        println!(
            "times judged at the baseline machine's speed: this machine took {:.2}x its times (median over {} rows ok in both)",
            r.time_scale.ratio, r.time_scale.rows
        );
    }
    if r.passed() {
        println!(
            "check against {}: passed ({} rows judged{})",
            path.display(),
            r.checked,
            if r.new_rows.is_empty() {
                String::new()
            } else {
                format!(", {} new rows not in the baseline", r.new_rows.len())
            }
        );
        true
    } else {
        eprintln!(
            "check against {}: {} regression(s):",
            path.display(),
            r.regressions.len()
        );
        for line in &r.regressions {
            eprintln!("  {line}");
        }
        for line in &reruns.failed {
            eprintln!("{line}");
        }
        false
    }
}

fn write_baseline(path: &Path, suite: &suite::Suite, rows: &[Row]) -> Result<(), String> {
    let mut tol = check::default_tolerances();
    tol.extend(suite.def.tolerances.clone());
    let b = Baseline::from_rows(&suite.name, tol, rows);
    let text = serde_json::to_string_pretty(&b).expect("baseline serialises");
    geometry::colmap::write_atomic(path, text.as_bytes())
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    println!("baseline written: {} ({} rows)", path.display(), rows.len());
    Ok(())
}

/// `bench run`.
pub fn run(a: &RunArgs) -> ExitCode {
    let loaded = match &a.suite_file {
        Some(f) => std::fs::read_to_string(f)
            .map_err(|e| format!("cannot read suite file {}: {e}", f.display()))
            .and_then(|t| suite::load(&f.display().to_string(), &t, &a.suite)),
        None => suite::load("bench/suites.toml", suite::SUITES_TOML, &a.suite),
    };
    let mut s = match loaded {
        Ok(s) => s,
        Err(e) => return fail("run", e),
    };
    if !a.methods.is_empty() {
        if let Err(e) = runner::filter_methods(&mut s, &a.methods) {
            return fail("run", e);
        }
    }
    if let Some(n) = a.seeds {
        if n == 0 {
            return fail("run", "--seeds must be at least 1");
        }
        s.def.seeds = n;
    }
    if let Some(t) = a.time_limit_s {
        if !(t > 0.0) {
            return fail("run", "--time-limit must be positive (seconds)");
        }
        s.def.time_limit_s = t;
    }
    let shard = match a.shard.as_deref().map(suite::parse_shard).transpose() {
        Ok(x) => x,
        Err(e) => return fail("run", e),
    };
    let baseline = match a.check.as_deref().map(Baseline::load).transpose() {
        Ok(b) => b,
        Err(e) => return fail("run", e),
    };
    let out = a.out.clone().unwrap_or_else(|| match shard {
        Some((i, n)) => PathBuf::from(format!("results/{}-shard-{i}-of-{n}", s.name)),
        None => PathBuf::from(format!("results/{}", s.name)),
    });
    let reuse = match runner::reuse::Reused::load(&a.reuse) {
        Ok(r) => r,
        Err(e) => return fail("run", e),
    };
    let o = RunOptions {
        matrix: s.jobs(),
        suite: s.clone(),
        out: out.clone(),
        cache: cache_dir(a.cache.as_deref()),
        shard,
        fresh: a.fresh,
        verify: !a.no_verify,
        reuse,
    };
    crate::interrupt::on_interrupt_say("run", &o.cache);
    let start = Instant::now();
    let mut result = run_with_progress(&o);
    let reruns = match &baseline {
        Some(b) => runner::rerun::varying_rows(&o, b, &mut result, &mut run_with_progress),
        None => Reruns::default(),
    };
    let mut notes = result.notes.clone();
    notes.extend(reruns.kept.iter().map(|l| format!("rerun by --check: {l}")));
    let mut board = Leaderboard {
        suite: s.name.clone(),
        description: s.def.description.clone(),
        shard: shard.map(|(i, n)| format!("{i}/{n}")),
        matrix: result.matrix.clone(),
        notes,
        tables: s.def.tables.clone(),
        rows: result.rows.clone(),
        aggregates: Vec::new(),
    };
    let cache = o.cache.clone();
    if let Err(e) = output::write(&out, &mut board, &|r| runner::figures_source(&cache, r)) {
        return fail("run", e);
    }
    match std::fs::read_to_string(out.join("leaderboard.md")) {
        Ok(md) => print!("{md}"),
        Err(e) => return fail("run", e),
    }
    println!(
        "{} jobs in {:.0} s -> {}/ (leaderboard.md, .json, .csv, charts/, figures/, index.html)",
        result.rows.len(),
        start.elapsed().as_secs_f64(),
        out.display()
    );
    if let Some(p) = &a.update_baseline {
        if let Err(e) = write_baseline(p, &s, &result.rows) {
            return fail("run", e);
        }
    }
    if let (Some(path), Some(b)) = (&a.check, &baseline)
        && !report_check(path, b, &result.rows, &result.expected, &reruns)
    {
        return ExitCode::from(1);
    }
    ExitCode::SUCCESS
}

/// `bench compare A B`: the paired verdicts, printed as Markdown.
pub fn compare(a: &Path, b: &Path, min_effect_gsd: f64) -> ExitCode {
    if !(min_effect_gsd >= 0.0) {
        return fail(
            "compare",
            format!("--min-effect-gsd {min_effect_gsd}: give 0 or more"),
        );
    }
    let (ra, rb) = match (output::read(a), output::read(b)) {
        (Ok(x), Ok(y)) => (x, y),
        (Err(e), _) | (_, Err(e)) => return fail("compare", e),
    };
    let cap = suite::INACCURATE_ABOVE_GSD;
    let v = runner::compare::compare(&ra.rows, &rb.rows, min_effect_gsd, cap);
    if v.is_empty() {
        return fail(
            "compare",
            format!(
                "{} and {} share no method run on the same scene, preset and seed",
                a.display(),
                b.display()
            ),
        );
    }
    print!(
        "{}",
        runner::compare::markdown(
            &v,
            &a.display().to_string(),
            &b.display().to_string(),
            min_effect_gsd,
            cap
        )
    );
    ExitCode::SUCCESS
}

/// `bench scaling --out DIR RESULTS...`.
pub fn scaling(results: &[PathBuf], out: &Path) -> ExitCode {
    let report = match crate::scaling::summarise(results) {
        Ok(r) => r,
        Err(e) => return fail("scaling", e),
    };
    if let Err(e) = crate::scaling::write(&report, out) {
        return fail("scaling", e);
    }
    print!("{}", crate::scaling::markdown(&report));
    println!("{} curves -> {}/", report.curves.len(), out.display());
    ExitCode::SUCCESS
}

/// `bench merge --out DIR SHARD... [--replace DIR]`.
pub fn merge(
    out: &Path,
    shards: &[PathBuf],
    replace: &[PathBuf],
    check_against: Option<&Path>,
) -> ExitCode {
    let output::Merged {
        mut board,
        figures,
        missing,
        replaced,
    } = match output::merge(shards, replace) {
        Ok(x) => x,
        Err(e) => return fail("merge", e),
    };
    for r in &replaced {
        eprintln!(
            "bench merge: --replace {}: {} row(s) replaced, {} added (jobs no shard ran)",
            r.dir.display(),
            r.replaced,
            r.added
        );
        if !r.no_longer_ok.is_empty() {
            eprintln!(
                "bench merge: warning: {} row(s) that were ok are not now: {}",
                r.no_longer_ok.len(),
                r.no_longer_ok.join(", ")
            );
        }
    }
    // Rows are judged against the suite's bound as a run judges them (rows written before
    // there was one, too); a suite not in bench/suites.toml gets the default bound.
    let bound = suite::load("bench/suites.toml", suite::SUITES_TOML, &board.suite)
        .map_or(suite::INACCURATE_ABOVE_GSD, |s| s.def.inaccurate_above_gsd);
    for r in &mut board.rows {
        r.judge(bound);
    }
    let figures_of = |r: &Row| {
        figures
            .iter()
            .find(|(n, _)| n == &r.name)
            .map(|(_, p)| p.clone())
    };
    if let Err(e) = output::write(out, &mut board, &figures_of) {
        return fail("merge", e);
    }
    match std::fs::read_to_string(out.join("leaderboard.md")) {
        Ok(md) => print!("{md}"),
        Err(e) => return fail("merge", e),
    }
    println!(
        "{} rows from {} shard(s) -> {}/",
        board.rows.len(),
        shards.len(),
        out.display()
    );
    if !missing.is_empty() {
        eprintln!(
            "bench merge: {} job(s) of the matrix are in no shard (is a shard missing?): {}",
            missing.len(),
            missing.join(", ")
        );
        return ExitCode::from(1);
    }
    if let Some(path) = check_against {
        let b = match Baseline::load(path) {
            Ok(b) => b,
            Err(e) => return fail("merge", e),
        };
        if !report_check(path, &b, &board.rows, &board.matrix, &Reruns::default()) {
            return ExitCode::from(1);
        }
    }
    ExitCode::SUCCESS
}

/// Options of `bench sweep`.
#[derive(Debug, Clone, Default)]
pub struct SweepArgs {
    pub scene: String,
    pub factor: String,
    pub values: Vec<f64>,
    pub preset: String,
    pub methods: Vec<String>,
    pub seeds: u64,
    pub tolerance_gsd: f64,
    pub out: Option<PathBuf>,
    pub cache: Option<PathBuf>,
    pub fresh: bool,
    pub time_limit_s: f64,
    /// Skip the cached datasets' sha256 check.
    pub no_verify: bool,
}

/// `bench sweep SCENE --factor F --values ...`.
pub fn sweep(a: &SweepArgs) -> ExitCode {
    let file = match bench_scenes::catalog::find(&a.scene) {
        Ok(f) => f,
        Err(e) => return fail("sweep", e),
    };
    if a.values.is_empty() {
        return fail(
            "sweep",
            "--values: give at least one value, for example --values 0,0.05,0.1",
        );
    }
    // Every value in its factor's range, then every variant a valid scene, before anything runs.
    for &v in &a.values {
        if let Err(e) = bench_scenes::sweep::check_value(&a.factor, v) {
            return fail("sweep", e);
        }
    }
    for &v in &a.values {
        if let Err(e) = bench_scenes::sweep::variant(&file, &a.preset, &a.factor, v) {
            return fail("sweep", e);
        }
    }
    if a.seeds == 0 || !(a.tolerance_gsd > 0.0) || !(a.time_limit_s > 0.0) {
        return fail(
            "sweep",
            "--seeds, --tolerance-gsd and --time-limit must be positive",
        );
    }
    let methods: Vec<MethodSpec> = if a.methods.is_empty() {
        match suite::load("bench/suites.toml", suite::SUITES_TOML, "ci") {
            Ok(s) => s.methods,
            Err(e) => return fail("sweep", e),
        }
    } else {
        match a.methods.iter().map(|m| MethodSpec::parse(m)).collect() {
            Ok(m) => m,
            Err(e) => return fail("sweep", format!("--methods: {e}")),
        }
    };
    let name = format!("sweep-{}-{}", a.scene, a.factor);
    let def = suite::SuiteDef {
        description: format!("{} at {}, {} varied", a.scene, a.preset, a.factor),
        preset: a.preset.clone(),
        scenes: vec![a.scene.clone()],
        methods: methods.iter().map(MethodSpec::label).collect(),
        seeds: a.seeds,
        time_limit_s: a.time_limit_s,
        tolerances: Default::default(),
        tables: vec!["ranking".into()],
        inaccurate_above_gsd: suite::INACCURATE_ABOVE_GSD,
    };
    let s = suite::Suite {
        name: name.clone(),
        def,
        scenes: vec![a.scene.clone()],
        methods: methods.clone(),
    };
    let o = RunOptions {
        matrix: runner::sweep::jobs(&a.scene, &a.preset, &a.factor, &a.values, a.seeds, &methods),
        suite: s,
        out: a
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("results/{name}"))),
        cache: cache_dir(a.cache.as_deref()),
        shard: None,
        fresh: a.fresh,
        verify: !a.no_verify,
        reuse: Default::default(),
    };
    crate::interrupt::on_interrupt_say("sweep", &o.cache);
    let result = run_with_progress(&o);
    let report = runner::sweep::summarise(
        &a.scene,
        &a.preset,
        &a.factor,
        &a.values,
        &methods,
        a.tolerance_gsd,
        result.rows,
        result.notes,
    );
    if let Err(e) = runner::sweep::write(&report, &o.out) {
        return fail("sweep", e);
    }
    print!("{}", runner::sweep::markdown(&report));
    println!(
        "-> {}/ (sweep.md, sweep.json, sweep.csv, sweep.svg)",
        o.out.display()
    );
    ExitCode::SUCCESS
}

/// Options of `bench stability`.
#[derive(Debug, Clone, Default)]
pub struct StabilityArgs {
    pub file: Option<PathBuf>,
    pub seeds: Option<u64>,
    pub shard: Option<String>,
    pub out: PathBuf,
    pub cache: Option<PathBuf>,
    pub fresh: bool,
    pub no_verify: bool,
    pub reuse: Vec<PathBuf>,
}

/// `bench stability`: the stability suite's matrix, then (without --shard) its pages.
pub fn stability(a: &StabilityArgs) -> ExitCode {
    use runner::stability;
    let loaded = match &a.file {
        None => stability::load("bench/stability.toml", stability::STABILITY_TOML),
        Some(p) => match std::fs::read_to_string(p) {
            Ok(t) => stability::load(&p.display().to_string(), &t),
            Err(e) => Err(format!("cannot read {}: {e}", p.display())),
        },
    };
    let mut s = match loaded {
        Ok(s) => s,
        Err(e) => return fail("stability", e),
    };
    if let Some(n) = a.seeds {
        if n == 0 {
            return fail("stability", "--seeds must be at least 1");
        }
        s.def.seeds = n;
    }
    let shard = match a.shard.as_deref().map(suite::parse_shard).transpose() {
        Ok(x) => x,
        Err(e) => return fail("stability", e),
    };
    let reuse = match runner::reuse::Reused::load(&a.reuse) {
        Ok(r) => r,
        Err(e) => return fail("stability", e),
    };
    let o = RunOptions {
        matrix: s.jobs(),
        suite: s.suite(),
        out: a.out.clone(),
        cache: cache_dir(a.cache.as_deref()),
        shard,
        fresh: a.fresh,
        verify: !a.no_verify,
        reuse,
    };
    crate::interrupt::on_interrupt_say("stability", &o.cache);
    let result = run_with_progress(&o);
    if let Some((i, n)) = shard {
        println!(
            "shard {i}/{n}: {} jobs done and cached in {}; run `bench stability` without --shard over the same cache to write {}",
            result.rows.len(),
            o.cache.display(),
            o.out.display()
        );
        return ExitCode::SUCCESS;
    }
    let reports = s.summarise(&result.rows, &result.notes);
    if let Err(e) = stability::write(&s, &reports, &result.notes, &o.out) {
        return fail("stability", e);
    }
    print!("{}", stability::markdown(&s, &reports, &result.notes));
    println!(
        "-> {}/ (README.md and a folder per factor)",
        o.out.display()
    );
    ExitCode::SUCCESS
}
