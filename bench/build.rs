//! Embeds `BENCH_RESULTS_HASH`: sha256 of every source file that decides what a leaderboard row
//! holds (the Rust pipeline, the shared geometry, scoring, the method adapters and their
//! presets) and the compiler's version. A finished job is cached under it (with the dataset, the job and the tool
//! version), so editing documentation or the command line keeps a long suite's finished jobs,
//! while any change to a method or to scoring reruns them.

use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Files and folders, relative to this crate.
const INPUTS: &[&str] = &[
    "../geometry/src",
    "../sfm/src",
    "../sfm/settings.toml",
    "../evaluate/src",
    "src/run/methods.rs",
    "src/run/mod.rs",
    "src/run/process.rs",
    "src/run/leaderboard.rs",
    "src/score.rs",
    "adapters",
    "methods.toml",
];

fn files(p: &Path, out: &mut Vec<PathBuf>) {
    if p.is_dir() {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(p)
            .expect("source folder readable")
            .map(|e| e.expect("entry").path())
            .collect();
        entries.sort();
        for e in entries {
            files(&e, out);
        }
    } else if p.is_file() {
        out.push(p.to_path_buf());
    }
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let mut all = Vec::new();
    for i in INPUTS {
        let p = root.join(i);
        println!("cargo:rerun-if-changed={}", p.display());
        files(&p, &mut all);
    }
    let mut h = Sha256::new();
    for f in &all {
        let rel = f.strip_prefix(&root).unwrap_or(f);
        h.update(rel.to_string_lossy().as_bytes());
        h.update(b"\0");
        h.update(std::fs::read(f).expect("source file readable"));
        h.update(b"\0");
    }
    // The compiler too: its version, as cargo's RUSTC reports it.
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    if let Ok(out) = std::process::Command::new(rustc).arg("--version").output() {
        h.update(&out.stdout);
    }
    let hex: String = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
    println!("cargo:rustc-env=BENCH_RESULTS_HASH={hex}");
}
