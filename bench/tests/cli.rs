//! The `bench` binary as a user runs it: `bench list --json`, and bad `bench render` input
//! getting one clear line and a non-zero exit.

use std::process::Command;

fn bench(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_bench"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn list_json_lists_every_scene_with_version_and_hash() {
    let out = bench(&["list", "--json"]);
    assert!(out.status.success());
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let ids: Vec<&str> = rows
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["id"].as_str().unwrap())
        .collect();
    let committed: Vec<String> = bench_scenes::catalog::all()
        .unwrap()
        .iter()
        .map(|s| s.id().to_string())
        .collect();
    assert_eq!(ids, committed);
    assert_eq!(ids.len(), 9);
    for r in rows.as_array().unwrap() {
        assert!(r["version"].as_u64().unwrap() >= 1);
        assert!(
            r["hash"]
                .as_str()
                .unwrap()
                .chars()
                .all(|c| c.is_ascii_hexdigit())
        );
        assert_eq!(r["presets"], serde_json::json!(["ci", "full", "standard"]));
    }
    // A header line and one per scene.
    let table = bench(&["list"]);
    let lines = String::from_utf8(table.stdout).unwrap().lines().count();
    assert_eq!(lines, ids.len() + 1);
}

#[test]
fn render_takes_a_sweep_variant_and_rejects_bad_input_with_one_line() {
    let dir = std::env::temp_dir().join(format!("bench-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("existing")).unwrap();
    let d = |p: &str| dir.join(p).to_string_lossy().to_string();

    let out = bench(&["render", "no-such-scene", "--out", &d("x")]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("no-such-scene") && err.contains("uas-seed"),
        "{err}"
    );

    let out = bench(&["render", "uas-seed", "--preset", "huge", "--out", &d("x")]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(
        err.contains("no preset `huge`") && err.contains("ci, full, standard"),
        "{err}"
    );

    // A sweep's one-factor variant renders as a dataset of its own, named by it.
    let out = bench(&[
        "render",
        "turntable",
        "--preset",
        "ci+images=3",
        "--out",
        &d("tt3"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let images = std::fs::read_dir(dir.join("tt3/images")).unwrap().count();
    assert_eq!(images, 3);
    let manifest = std::fs::read_to_string(dir.join("tt3/manifest.json")).unwrap();
    assert!(manifest.contains("\"ci+images=3\""), "{manifest}");
    let out = bench(&[
        "render",
        "turntable",
        "--preset",
        "ci+images=x",
        "--out",
        &d("tt4"),
    ]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        err.contains("ci+images=x") && err.contains("not a number"),
        "{err}"
    );
    assert!(!dir.join("tt4").exists());

    let out = bench(&["render", "uas-seed", "--out", &d("existing")]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(
        err.contains("already exists") && err.contains("--force"),
        "{err}"
    );

    std::fs::write(dir.join("bad.toml"), "id = \"x\"\nversion = 0\n").unwrap();
    let out = bench(&["render", &d("bad.toml"), "--out", &d("y")]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        err.contains("bad.toml") && err.contains("missing field"),
        "{err}"
    );
    assert!(
        !dir.join("x").exists() && !dir.join("y").exists(),
        "nothing written"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn score_rejects_missing_folders_with_one_line() {
    let out = bench(&["score", "/nonexistent/dataset", "/nonexistent/recon"]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("/nonexistent/dataset/manifest.json") && err.contains("bench render"),
        "{err}"
    );
}

#[test]
fn sweep_rejects_a_value_out_of_its_factors_range_before_rendering() {
    let cache = std::env::temp_dir().join(format!("bench-cli-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&cache);
    let out = bench(&[
        "sweep",
        "uas-seed",
        "--factor",
        "noise",
        "--values",
        "0,-0.1",
        "--cache",
        &cache.to_string_lossy(),
        "--out",
        &cache.join("out").to_string_lossy(),
    ]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("`noise`: -0.1 is out of range; allowed [0, 0.5]"),
        "{err}"
    );
    assert!(!cache.exists(), "nothing is rendered or written");
}

/// Ctrl-C during `bench run` says what was kept and how to resume, exits 130 and writes no
/// results folder.
#[test]
fn an_interrupted_run_says_how_to_resume() {
    let dir = std::env::temp_dir().join(format!("bench-interrupt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_bench"))
        .args(["run", "--suite", "ci", "--methods", "rust:default"])
        .arg("--out")
        .arg(dir.join("results"))
        .arg("--cache")
        .arg(dir.join("cache"))
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The first dataset takes seconds to render: the signal arrives mid-run.
    std::thread::sleep(std::time::Duration::from_millis(1500));
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) },
        0
    );
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(
        stderr.contains("interrupted") && stderr.contains("resumes"),
        "{stderr}"
    );
    assert!(!dir.join("results").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
