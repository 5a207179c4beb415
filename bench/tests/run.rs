//! `bench run` and `bench merge` as a user runs them, on a small suite of our own (one scene, two
//! Rust presets, so the rows are deterministic): the outputs, resuming, `--check` passing on its
//! own baseline and failing on one it should fail on, shards merged equal to one run, the
//! results page loading in headless Chromium with its charts, and a timeout as a row.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const SUITE: &str = r#"
[tiny]
description = "one scene, two Rust presets"
preset = "ci"
scenes = ["uas-seed"]
methods = ["rust:fast", "rust:default"]
time_limit_s = 600
tolerances = { centre_rmse_gsd = { relative = 0.1, absolute = 0.01 } }
"#;

fn bench(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_bench"))
        .args(args)
        .output()
        .unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

struct Dirs {
    root: PathBuf,
}

impl Dirs {
    fn new() -> Dirs {
        let root = std::env::temp_dir().join(format!("bench-run-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        std::fs::write(root.join("suite.toml"), SUITE).unwrap();
        Dirs { root }
    }
    fn p(&self, s: &str) -> String {
        self.root.join(s).to_string_lossy().to_string()
    }
    fn run(&self, out: &str, extra: &[&str]) -> Output {
        self.run_on("cache", out, extra)
    }
    /// `run` with its own cache folder.
    fn run_on(&self, cache: &str, out: &str, extra: &[&str]) -> Output {
        let (suite, cache, out) = (self.p("suite.toml"), self.p(cache), self.p(out));
        let mut args = vec![
            "run",
            "--suite",
            "tiny",
            "--suite-file",
            &suite,
            "--cache",
            &cache,
            "--out",
            &out,
        ];
        args.extend_from_slice(extra);
        bench(&args)
    }
}

fn board(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("leaderboard.json")).unwrap()).unwrap()
}

/// The rows without what legitimately differs between two runs: times and memory.
fn comparable(rows: &serde_json::Value) -> Vec<serde_json::Value> {
    rows.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let mut r = r.clone();
            let m = r.as_object_mut().unwrap();
            m.retain(|k, _| !k.ends_with("_s") && k != "peak_memory_mib");
            r
        })
        .collect()
}

/// The row `name` of a baseline's JSON, to edit.
fn baseline_row<'a>(baseline: &'a mut serde_json::Value, name: &str) -> &'a mut serde_json::Value {
    baseline["rows"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .find(|r| r["name"] == name)
        .unwrap()
}

#[test]
fn run_check_shard_merge_and_page() {
    let d = Dirs::new();
    let out = d.run("a", &["--update-baseline", &d.p("baseline.json")]);
    assert!(out.status.success(), "{}", text(&out));
    let a = d.root.join("a");
    for f in [
        "leaderboard.md",
        "leaderboard.json",
        "leaderboard.csv",
        "index.html",
        "charts/uas-seed.svg",
    ] {
        assert!(a.join(f).is_file(), "{f} missing");
    }
    let b = board(&a);
    let rows = b["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for r in rows {
        assert_eq!(r["status"], "ok", "{r}");
        assert_eq!(r["registered"], r["images"], "{r}");
        assert!(r["time_s"].as_f64().unwrap() > 0.0);
        assert!(r["peak_memory_mib"].as_f64().unwrap() > 10.0);
        let figs = a.join(r["figures"].as_str().unwrap());
        assert!(
            figs.join("map_signed_error.png").is_file(),
            "{}",
            figs.display()
        );
    }
    let csv = std::fs::read_to_string(a.join("leaderboard.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3);
    let md = std::fs::read_to_string(a.join("leaderboard.md")).unwrap();
    assert!(md.contains("## uas-seed") && md.contains("rust:fast") && md.contains("rust:default"));

    // Resumed from the cache: the same rows, times included, and the check passes on its own
    // baseline.
    let again = d.run("a2", &["--check", &d.p("baseline.json")]);
    assert!(again.status.success(), "{}", text(&again));
    assert!(
        text(&again).contains("passed (2 rows judged"),
        "{}",
        text(&again)
    );
    assert_eq!(board(&d.root.join("a2"))["rows"], b["rows"]);

    // A baseline it must fail on: rust:default's centre error recorded as a tenth of what it is.
    let mut base: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.p("baseline.json")).unwrap()).unwrap();
    assert_eq!(
        base["tolerances"]["centre_rmse_gsd"]["relative"], 0.1,
        "the suite's tolerance overrides the default"
    );
    let row = baseline_row(&mut base, "uas-seed/ci/s1/rust:default");
    let was = row["metrics"]["centre_rmse_gsd"].as_f64().unwrap();
    row["metrics"]["centre_rmse_gsd"] = serde_json::json!(was / 10.0);
    std::fs::write(d.p("strict.json"), base.to_string()).unwrap();
    let strict = d.run("a3", &["--check", &d.p("strict.json")]);
    assert_eq!(strict.status.code(), Some(1), "{}", text(&strict));
    let err = String::from_utf8_lossy(&strict.stderr).to_string();
    let regressions: Vec<&str> = err.lines().filter(|l| l.starts_with("  ")).collect();
    assert!(err.contains("1 regression(s)"), "{err}");
    assert!(
        regressions.len() == 1
            && regressions[0].contains("uas-seed/ci/s1/rust:default: centre RMSE (GSD) worsened"),
        "{err}"
    );
    assert!(
        !err.contains("running it again"),
        "a deterministic method's row was run again: {err}"
    );

    // A row of a method the baseline says varies from run to run (as COLMAP's do) is run again
    // before its regression is believed: the cached row, marked as having registered half the
    // images, fails the check; the fresh run of the same dataset passes, and its row is kept.
    let mut varying: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.p("baseline.json")).unwrap()).unwrap();
    varying["method_tolerances"]["rust"] =
        serde_json::json!({ "registered_fraction": { "absolute": 0.0 } });
    std::fs::write(d.p("varying.json"), varying.to_string()).unwrap();
    let cached = std::fs::read_dir(d.root.join("cache/runs"))
        .unwrap()
        .map(|e| e.unwrap().path().join("row.json"))
        .find(|p| p.to_string_lossy().contains("-rust-fast-"))
        .unwrap();
    let mut marked: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cached).unwrap()).unwrap();
    let images = marked["images"].as_u64().unwrap();
    marked["registered"] = serde_json::json!(images / 2);
    std::fs::write(&cached, marked.to_string()).unwrap();
    let rerun = d.run("a4", &["--check", &d.p("varying.json")]);
    assert!(rerun.status.success(), "{}", text(&rerun));
    assert!(
        text(&rerun).contains(
            "unstable (not a regression): uas-seed/ci/s1/rust:fast: run 2 of the same dataset kept; the run before it regressed (registered worsened"
        ),
        "{}",
        text(&rerun)
    );
    // The leaderboard says so, and the cache holds the run that was kept.
    let a4 = board(&d.root.join("a4"));
    assert!(
        a4["notes"].as_array().unwrap().iter().any(|n| n
            .as_str()
            .unwrap()
            .starts_with("rerun by --check: uas-seed/ci/s1/rust:fast: run 2")),
        "{}",
        a4["notes"]
    );
    let recached: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cached).unwrap()).unwrap();
    assert_eq!(recached["registered"], images);
    // A row that regresses on every run is a regression, said so: here one whose baseline
    // registered more images than the dataset has.
    let row = baseline_row(&mut varying, "uas-seed/ci/s1/rust:fast");
    row["metrics"]["registered_fraction"] = serde_json::json!(2.0);
    std::fs::write(d.p("never.json"), varying.to_string()).unwrap();
    let never = d.run("a5", &["--check", &d.p("never.json")]);
    assert_eq!(never.status.code(), Some(1), "{}", text(&never));
    assert!(
        text(&never).contains("uas-seed/ci/s1/rust:fast: regressed on each of its 3 runs"),
        "{}",
        text(&never)
    );
    let fast = |b: &serde_json::Value| {
        b["rows"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["name"] == "uas-seed/ci/s1/rust:fast")
            .unwrap()
            .clone()
    };
    assert_eq!(fast(&board(&d.root.join("a4")))["registered"], images);

    // Two shards run afresh and merged: the same leaderboard as one run, times aside.
    for (i, name) in [(1, "s1"), (2, "s2")] {
        let shard = format!("{i}/2");
        let o = d.run(name, &["--shard", &shard, "--fresh"]);
        assert!(o.status.success(), "{}", text(&o));
        assert_eq!(
            board(&d.root.join(name))["rows"].as_array().unwrap().len(),
            1
        );
    }
    let merged = bench(&[
        "merge",
        "--out",
        &d.p("m"),
        &d.p("s1"),
        &d.p("s2"),
        "--check",
        &d.p("baseline.json"),
    ]);
    assert!(merged.status.success(), "{}", text(&merged));
    let m = board(&d.root.join("m"));
    assert_eq!(comparable(&m["rows"]), comparable(&b["rows"]));
    assert!(m["shard"].is_null());
    // One shard alone is an incomplete merge, said so with a non-zero exit.
    let half = bench(&["merge", "--out", &d.p("m1"), &d.p("s1")]);
    assert_eq!(half.status.code(), Some(1));
    assert!(text(&half).contains("in no shard"), "{}", text(&half));

    // The shards' outputs reused by a run on an empty cache: their rows, times included (no
    // job ran again), with their figures. A row whose key is not the job's runs again.
    let mut tampered = board(&d.root.join("s2"));
    tampered["rows"][0]["key"] = serde_json::json!("0".repeat(64));
    std::fs::create_dir_all(d.root.join("s2x")).unwrap();
    std::fs::write(d.root.join("s2x/leaderboard.json"), tampered.to_string()).unwrap();
    for (out, reuse) in [
        ("r", format!("{},{}", d.p("s1"), d.p("s2"))),
        ("rx", d.p("s1") + "," + &d.p("s2x")),
    ] {
        let o = d.run_on(&format!("cache-{out}"), out, &["--reuse", &reuse]);
        assert!(o.status.success(), "{}", text(&o));
    }
    let r = board(&d.root.join("r"));
    assert_eq!(r["rows"], m["rows"]);
    for row in r["rows"].as_array().unwrap() {
        let figs = d.root.join("r").join(row["figures"].as_str().unwrap());
        assert!(
            figs.join("map_signed_error.png").is_file(),
            "{}",
            figs.display()
        );
    }
    let rx = board(&d.root.join("rx"));
    let s2_row = &board(&d.root.join("s2"))["rows"][0];
    let rerun = rx["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["name"] == s2_row["name"])
        .unwrap();
    assert_ne!(
        rerun["time_s"], s2_row["time_s"],
        "a row with another key was reused"
    );

    // A later run's row (here s2's, marked) takes the place of the shards' row of its name; a
    // run of another suite is refused, naming the folder.
    let mut later = board(&d.root.join("s2"));
    later["rows"][0]["time_s"] = serde_json::json!(12345.0);
    std::fs::create_dir_all(d.root.join("later")).unwrap();
    std::fs::write(d.root.join("later/leaderboard.json"), later.to_string()).unwrap();
    let replaced = bench(&[
        "merge",
        "--out",
        &d.p("mr"),
        &d.p("s1"),
        &d.p("s2"),
        "--replace",
        &d.p("later"),
    ]);
    assert!(replaced.status.success(), "{}", text(&replaced));
    let mr = board(&d.root.join("mr"));
    let row = |b: &serde_json::Value| {
        b["rows"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["name"] == s2_row["name"])
            .unwrap()
            .clone()
    };
    assert_eq!(row(&mr)["time_s"], 12345.0);
    assert_eq!(mr["rows"].as_array().unwrap().len(), 2);
    assert!(
        text(&replaced).contains("1 row(s) replaced, 0 added"),
        "{}",
        text(&replaced)
    );
    // Refused, naming the folder, writing nothing: another suite, a job outside the shards'
    // matrix (another seed count, say), a run with no rows.
    let refuse = |later: &serde_json::Value, says: &str| {
        std::fs::write(d.root.join("later/leaderboard.json"), later.to_string()).unwrap();
        let refused = bench(&[
            "merge",
            "--out",
            &d.p("mr2"),
            &d.p("s1"),
            &d.p("s2"),
            "--replace",
            &d.p("later"),
        ]);
        assert_eq!(refused.status.code(), Some(2), "{}", text(&refused));
        let t = text(&refused);
        assert!(
            t.contains("--replace") && t.contains("later") && t.contains(says),
            "{t}"
        );
        assert!(!d.root.join("mr2").exists());
    };
    let mut other_suite = later.clone();
    other_suite["suite"] = serde_json::json!("another");
    refuse(&other_suite, "a run of suite `another`");
    let mut foreign = later.clone();
    foreign["matrix"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!("uas-seed/ci/s9/rust:fast"));
    refuse(
        &foreign,
        "not in the shards' matrix (first: uas-seed/ci/s9/rust:fast",
    );
    let mut empty = later.clone();
    empty["rows"] = serde_json::json!([]);
    refuse(&empty, "holds no rows");

    // The page: every chart loads and nothing errs, in headless Chromium.
    let page = a.join("index.html");
    let profile = d.root.join("chromium-profile");
    let chromium = Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--allow-file-access-from-files",
            "--virtual-time-budget=5000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("--dump-dom")
        .arg(format!("file://{}", page.display()))
        .output()
        .expect("chromium runs (Debian package chromium; .ci/run installs it)");
    let dom = String::from_utf8_lossy(&chromium.stdout);
    assert!(
        dom.contains("data-charts=\"1\"") && dom.contains("data-charts-loaded=\"1\""),
        "charts not loaded: {}",
        &dom[..dom.len().min(400)]
    );
    assert!(
        dom.contains("data-errors=\"0\""),
        "{}",
        &dom[..dom.len().min(400)]
    );

    // A method past its time limit is a row, not an abort. The cached rust:fast row took longer
    // than this limit, so it is not reused: the job runs again and times out.
    let out = d.run("t", &["--methods", "rust:fast", "--time-limit", "0.05"]);
    assert!(out.status.success(), "{}", text(&out));
    let t = board(&d.root.join("t"));
    let rows = t["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["status"], "timeout", "{}", rows[0]);
    assert!(
        rows[0]["error"]
            .as_str()
            .unwrap()
            .contains("past the time limit")
    );
    let md = std::fs::read_to_string(d.root.join("t/leaderboard.md")).unwrap();
    assert!(md.contains("timeout"), "{md}");
    // A timeout under a short limit is not the answer under a longer one: it runs again.
    let out = d.run("t2", &["--methods", "rust:fast"]);
    assert!(out.status.success(), "{}", text(&out));
    let t2 = board(&d.root.join("t2"));
    assert_eq!(t2["rows"][0]["status"], "ok", "{}", t2["rows"][0]);
    let _ = std::fs::remove_dir_all(&d.root);
}

#[test]
fn bad_run_input_gets_one_line_and_exit_2() {
    for (args, expect) in [
        (vec!["run", "--suite", "nope"], "no suite `nope`"),
        (
            vec!["run", "--suite", "ci", "--shard", "3/2"],
            "--shard 3/2",
        ),
        (
            vec!["run", "--suite", "ci", "--methods", "meshroom"],
            "unknown method",
        ),
        (
            vec!["run", "--suite", "ci", "--check", "/nonexistent/b.json"],
            "cannot read baseline",
        ),
        (
            vec!["merge", "--out", "/tmp/x", "/nonexistent/shard"],
            "cannot read",
        ),
        (
            vec![
                "reconstruct",
                "/nonexistent",
                "--method",
                "colmap",
                "--out",
                "/tmp/x",
            ],
            "not a dataset folder",
        ),
    ] {
        let o = bench(&args);
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(expect), "{args:?}: {err}");
    }
}

#[test]
fn sweep_charts_error_against_a_factor_and_finds_the_break() {
    let root = std::env::temp_dir().join(format!("bench-sweep-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let p = |s: &str| root.join(s).to_string_lossy().to_string();
    let sweep = |out: &str, tolerance: &str| {
        bench(&[
            "sweep",
            "uas-seed",
            "--factor",
            "blur",
            "--values",
            "0.5,1.5",
            "--methods",
            "rust:fast",
            "--tolerance-gsd",
            tolerance,
            "--cache",
            &p("cache"),
            "--out",
            &p(out),
        ])
    };
    let loose = sweep("loose", "1000");
    assert!(loose.status.success(), "{}", text(&loose));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("loose/sweep.json")).unwrap())
            .unwrap();
    assert_eq!(report["factor"], "blur");
    let curve = &report["methods"][0];
    assert_eq!(curve["label"], "rust:fast");
    let points = curve["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    for pt in points {
        assert_eq!(pt["ok"], true, "{pt}");
        assert!(pt["error_gsd"].as_f64().unwrap() > 0.0);
    }
    assert!(curve["breaks_at"].is_null());
    // The two values rendered two datasets (the variant names its preset).
    let datasets: Vec<String> = std::fs::read_dir(root.join("cache/datasets"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    assert!(
        datasets.iter().any(|d| d.contains("ci+blur=0.5"))
            && datasets.iter().any(|d| d.contains("ci+blur=1.5")),
        "{datasets:?}"
    );
    for f in ["sweep.md", "sweep.csv", "sweep.svg"] {
        assert!(root.join("loose").join(f).is_file(), "{f}");
    }
    // The same runs (from the cache) judged against a tolerance no run can meet: broken at the
    // first value.
    let strict = sweep("strict", "0.000001");
    assert!(strict.status.success(), "{}", text(&strict));
    let md = std::fs::read_to_string(root.join("strict/sweep.md")).unwrap();
    assert!(md.contains("rust:fast: breaks at blur = 0.5"), "{md}");
    // A factor the scene cannot take is one line and exit 2, before anything runs.
    let bad = bench(&[
        "sweep",
        "uas-seed",
        "--factor",
        "images",
        "--values",
        "10",
        "--cache",
        &p("cache"),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        text(&bad).contains("sweep overlap instead"),
        "{}",
        text(&bad)
    );
    let _ = std::fs::remove_dir_all(&root);
}
