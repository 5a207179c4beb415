//! Embeds the hashes that key finished jobs in the cache (with the dataset, the job and the tool
//! version): sha256 of every source file that decides what a leaderboard row holds, in three
//! groups, so a change reruns only the rows it touches:
//! - `BENCH_RESULTS_HASH`: what every row shares (the geometry, scoring, the runner, the method
//!   launchers) and the compiler's version;
//! - `BENCH_RESULTS_HASH_RUST`: the Rust pipeline (the `rust` rows, and the `truth` rows its
//!   final stages adjust);
//! - `BENCH_RESULTS_HASH_DENSE`: the Rust multi-view stereo (the dense `rust` rows, besides the
//!   group above);
//! - `BENCH_RESULTS_HASH_EXTERNAL`: the COLMAP, pycolmap and openmvg-rs adapters.
//!
//! The presets files are not hashed whole: each row's key holds its own preset's resolved
//! settings (run/mod.rs), so editing one preset reruns its rows only. Editing documentation,
//! the command line or the charts keeps a long suite's finished jobs.

use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Files and folders, relative to this crate, per group.
const COMMON: &[&str] = &[
    "../geometry/src",
    "../dataset/src",
    "../evaluate/src",
    "src/run/job.rs",
    "src/run/methods.rs",
    "src/run/mod.rs",
    "src/run/process.rs",
    "src/run/leaderboard.rs",
    "src/score.rs",
];
const RUST: &[&str] = &["../sfm/src", "src/reconstruct.rs", "src/ceiling.rs"];
const DENSE: &[&str] = &["../mvs/src"];
const EXTERNAL: &[&str] = &["adapters", "src/run/openmvg.rs"];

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

/// sha256 over the files of `inputs` (paths relative to `root`, then contents).
fn hash(root: &Path, inputs: &[&str], with_compiler: bool) -> String {
    let mut all = Vec::new();
    for i in inputs {
        let p = root.join(i);
        println!("cargo:rerun-if-changed={}", p.display());
        files(&p, &mut all);
    }
    let mut h = Sha256::new();
    for f in &all {
        let rel = f.strip_prefix(root).unwrap_or(f);
        h.update(rel.to_string_lossy().as_bytes());
        h.update(b"\0");
        h.update(std::fs::read(f).expect("source file readable"));
        h.update(b"\0");
    }
    if with_compiler {
        // The compiler too: its version, as cargo's RUSTC reports it.
        let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
        if let Ok(out) = std::process::Command::new(rustc).arg("--version").output() {
            h.update(&out.stdout);
        }
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    for (name, inputs, compiler) in [
        ("BENCH_RESULTS_HASH", COMMON, true),
        ("BENCH_RESULTS_HASH_RUST", RUST, false),
        ("BENCH_RESULTS_HASH_DENSE", DENSE, false),
        ("BENCH_RESULTS_HASH_EXTERNAL", EXTERNAL, false),
    ] {
        println!("cargo:rustc-env={name}={}", hash(&root, inputs, compiler));
    }
}
