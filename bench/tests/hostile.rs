//! Hostile and careless input to the real `bench` binary, one table entry per input.
//!
//! Every case builds its own folder (usually a hard-linked copy of one uas-seed ci dataset,
//! rendered once per test process, with one file edited), runs `bench` in that folder and
//! judges the outcome:
//!
//! - [`Expect::Refused`]: a non-zero exit that is not a panic (101) and not a timeout, stderr
//!   one line holding each needle (the offending file and what to do), no `panicked` or
//!   `RUST_BACKTRACE` anywhere, and the case's folder exactly as it was before the run: no
//!   `--out` folder, no `*.partial*` temporary, a pre-existing output untouched, no cache or
//!   results folder made on the way.
//! - [`Expect::Works`]: exit 0, stdout holding each needle, no panic text, no `*.partial*`
//!   leftovers.
//!
//! A dataset that fails `bench reconstruct`'s input check (`dataset::Inputs`) is bad input like
//! any other: the error on stderr, and no `--out` folder (a folder holding only a failed
//! run.json would make the corrected rerun fail on "--out exists", and with `--force` it
//! would replace the previous result).
//!
//! A needle `a|b` is met by either alternative. Every failing case is reported in one
//! assertion message. To add a case, add one entry to [`free_cases`] (no dataset needed; these
//! run while the other test renders the dataset) or [`dataset_cases`]. Edited datasets get
//! their manifest's hashes recomputed ([`reseal`]) so that the check under test, not the
//! sha256 check, is what meets the edit.

use std::collections::BTreeMap;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant, SystemTime};

/// Anything that should be refused is refused in well under this; a case that runs longer is
/// doing the work it should have refused to start.
const TIMEOUT: Duration = Duration::from_secs(10);

struct Case {
    name: &'static str,
    /// Builds the case's files in its (empty) folder.
    setup: fn(&Path),
    /// `bench`'s arguments; `{dir}` is the case's folder, `{ds}` is `{dir}/ds`.
    args: &'static [&'static str],
    expect: Expect,
}

enum Expect {
    /// Refused with one stderr line holding each of these; nothing written.
    Refused(&'static [&'static str]),
    /// Exit 0 with stdout holding each of these.
    Works(&'static [&'static str]),
}
use Expect::{Refused, Works};

// ---------------------------------------------------------------------------------------------
// Scratch folders and the one dataset.

fn bench_exe() -> &'static str {
    env!("CARGO_BIN_EXE_bench")
}

/// This process's scratch folder (the folders of finished test processes are removed).
fn scratch() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
        if let Ok(entries) = std::fs::read_dir(&base) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().to_string();
                if let Some(pid) = name.strip_prefix("hostile-")
                    && !Path::new("/proc").join(pid).exists()
                {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
        let dir = base.join(format!("hostile-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    })
}

/// uas-seed at the ci preset, seed 1, rendered once per process by the binary under test.
fn source_dataset() -> &'static Path {
    static DS: OnceLock<PathBuf> = OnceLock::new();
    DS.get_or_init(|| {
        let ds = scratch().join("source/uas-seed-ci");
        let out = Command::new(bench_exe())
            .args([
                "render", "uas-seed", "--preset", "ci", "--seed", "1", "--out",
            ])
            .arg(&ds)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "bench render uas-seed --preset ci failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        ds
    })
}

/// Hard-links every file of `from` into `to` (edits must go through [`write`], which breaks
/// the link first, so the source dataset is never changed).
fn link_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let (src, dst) = (e.path(), to.join(e.file_name()));
        if e.file_type().unwrap().is_dir() {
            link_tree(&src, &dst);
        } else if std::fs::hard_link(&src, &dst).is_err() {
            std::fs::copy(&src, &dst).unwrap();
        }
    }
}

/// `dir/ds`: a copy of the dataset.
fn ds(dir: &Path) -> PathBuf {
    let d = dir.join("ds");
    link_tree(source_dataset(), &d);
    d
}

/// Replaces the file at `dir/rel` (never writing through a hard link).
fn write(dir: &Path, rel: &str, bytes: impl AsRef<[u8]>) {
    let p = dir.join(rel);
    let _ = std::fs::remove_file(&p);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(&p, bytes).unwrap();
}

fn read(dir: &Path, rel: &str) -> String {
    std::fs::read_to_string(dir.join(rel)).unwrap()
}

/// Rewrites `dir/rel` line by line: `f(line number from 1, line)`, `None` drops the line.
fn edit_lines(dir: &Path, rel: &str, f: impl Fn(usize, &str) -> Option<String>) {
    let text: String = read(dir, rel)
        .lines()
        .enumerate()
        .filter_map(|(i, l)| f(i + 1, l))
        .map(|l| l + "\n")
        .collect();
    write(dir, rel, text);
}

/// Line `n` of `dir/rel` replaced by `line`.
fn set_line(dir: &Path, rel: &str, n: usize, line: &str) {
    edit_lines(dir, rel, |i, l| {
        Some(if i == n {
            line.to_string()
        } else {
            l.to_string()
        })
    });
}

/// Field `col` (from 0) of line `n` of the CSV `dir/rel` set to `value`.
fn set_field(dir: &Path, rel: &str, n: usize, col: usize, value: &str) {
    edit_lines(dir, rel, |i, l| {
        let mut f: Vec<String> = l.split(',').map(str::to_string).collect();
        if i == n {
            f[col] = value.to_string();
        }
        Some(f.join(","))
    });
}

/// The CSV `dir/rel` without its column `name`.
fn drop_column(dir: &Path, rel: &str, name: &str) {
    let col = read(dir, rel)
        .lines()
        .next()
        .unwrap()
        .split(',')
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("{rel} has no column {name}"));
    edit_lines(dir, rel, |_, l| {
        let mut f: Vec<&str> = l.split(',').collect();
        f.remove(col);
        Some(f.join(","))
    });
}

/// The dataset's manifest listing the sha256 of its files as they are now (an edited dataset
/// that is consistent with its manifest, as a user's own dataset would be).
fn reseal(ds: &Path) {
    let mut m: serde_json::Value = serde_json::from_str(&read(ds, "manifest.json")).unwrap();
    let files = dataset::manifest::hash_files(ds).unwrap();
    m["files"] = serde_json::to_value(files).unwrap();
    write(
        ds,
        "manifest.json",
        serde_json::to_string_pretty(&m).unwrap(),
    );
}

/// A dataset copy with one file edited by `f`, manifest resealed.
fn ds_with(dir: &Path, f: impl FnOnce(&Path)) {
    let d = ds(dir);
    f(&d);
    reseal(&d);
}

/// `dir/recon`: the dataset's true model as a reconstruction (edited by `f`), beside `dir/ds`.
fn recon_with(dir: &Path, f: impl FnOnce(&Path)) {
    let d = ds(dir);
    let r = dir.join("recon");
    std::fs::create_dir_all(&r).unwrap();
    for f in ["cameras.txt", "images.txt", "points3D.txt"] {
        std::fs::copy(d.join("gt").join(f), r.join(f)).unwrap();
    }
    f(&r);
}

/// An 8-bit RGB PNG of `w` x `h` of one grey.
fn png(w: u32, h: u32) -> Vec<u8> {
    let img = image::RgbImage::from_pixel(w, h, image::Rgb([128, 128, 128]));
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .unwrap();
    bytes
}

/// The GCP labels `1`, `2`, ... as `GCP01`, `GCP02`, ... in every file that names them.
fn text_gcp_labels(ds: &Path) {
    let relabel = |v: &str| format!("GCP{:02}", v.parse::<u32>().unwrap());
    for (rel, col) in [
        ("gcp/gcps.csv", 0),
        ("gt/gcps.csv", 0),
        ("gcp/observations.csv", 1),
    ] {
        edit_lines(ds, rel, |i, l| {
            let mut f: Vec<String> = l.split(',').map(str::to_string).collect();
            if i > 1 {
                f[col] = relabel(&f[col]);
            }
            Some(f.join(","))
        });
    }
}

// ---------------------------------------------------------------------------------------------
// The tables.

/// `bench reconstruct {ds} --settings fast --out {dir}/out` followed by `extra`. (The fast
/// preset: a case the code wrongly accepts then costs two seconds, not ten.)
macro_rules! reconstruct {
    ($($extra:expr),*) => {
        &["reconstruct", "{ds}", "--settings", "fast", "--out", "{dir}/out" $(, $extra)*]
    };
}

const RECONSTRUCT: &[&str] = reconstruct!();

const SCORE_RECON: &[&str] = &["score", "{ds}", "{dir}/recon"];
const SCORE_GT: &[&str] = &["score", "{ds}", "{ds}/gt"];

/// Cases that need no dataset (they run while it renders).
fn free_cases() -> Vec<Case> {
    vec![
        Case {
            name: "render-unknown-scene",
            setup: |_| {},
            args: &["render", "no-such-scene", "--out", "{dir}/x"],
            expect: Refused(&["no-such-scene", "uas-seed"]),
        },
        Case {
            name: "render-unknown-preset",
            setup: |_| {},
            args: &["render", "uas-seed", "--preset", "huge", "--out", "{dir}/x"],
            expect: Refused(&["huge", "ci, full, standard"]),
        },
        Case {
            name: "render-out-under-a-file",
            setup: |d| write(d, "somefile", "not a folder\n"),
            args: &["render", "uas-seed", "--out", "{dir}/somefile/ds"],
            expect: Refused(&["somefile", "not a folder|cannot create|writable"]),
        },
        Case {
            name: "stability-file-missing",
            setup: |_| {},
            args: &[
                "stability",
                "--stability-file",
                "{dir}/none.toml",
                "--out",
                "{dir}/out",
            ],
            expect: Refused(&["none.toml", "cannot read"]),
        },
        Case {
            name: "stability-file-bad-value",
            setup: |d| {
                write(
                    d,
                    "s.toml",
                    "description = \"d\"\npreset = \"ci\"\nmethods = [\"rust:fast\"]\nseeds = 1\ntolerance_gsd = 2.0\ntime_limit_s = 60\n[[sweep]]\nscene = \"uas-seed\"\nfactor = \"noise\"\nvalues = [0.0, -1.0]\n",
                )
            },
            args: &[
                "stability",
                "--stability-file",
                "{dir}/s.toml",
                "--out",
                "{dir}/out",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["s.toml", "[[sweep]] 1", "noise", "out of range"]),
        },
        Case {
            name: "sweep-negative-noise",
            setup: |_| {},
            args: &[
                "sweep",
                "uas-seed",
                "--factor",
                "noise",
                "--values",
                "-0.1",
                "--methods",
                "rust:fast",
                "--out",
                "{dir}/sweep",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["noise", "-0.1", "allowed [0, "]),
        },
        Case {
            name: "sweep-nan-value",
            setup: |_| {},
            args: &[
                "sweep",
                "uas-seed",
                "--factor",
                "blur",
                "--values",
                "NaN",
                "--methods",
                "rust:fast",
                "--out",
                "{dir}/sweep",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["blur", "NaN", "not a number"]),
        },
        Case {
            name: "sweep-unknown-factor",
            setup: |_| {},
            args: &[
                "sweep",
                "uas-seed",
                "--factor",
                "wind",
                "--values",
                "1",
                "--methods",
                "rust:fast",
                "--out",
                "{dir}/sweep",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["wind", "noise"]),
        },
        Case {
            name: "sweep-unknown-scene",
            setup: |_| {},
            args: &[
                "sweep",
                "no-such-scene",
                "--factor",
                "noise",
                "--values",
                "0.1",
                "--out",
                "{dir}/sweep",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["no-such-scene", "uas-seed"]),
        },
        Case {
            name: "score-dataset-missing",
            setup: |_| {},
            args: &["score", "{dir}/no-dataset", "{dir}/no-recon"],
            expect: Refused(&["no-dataset/manifest.json", "bench render"]),
        },
        Case {
            name: "reconstruct-dataset-missing",
            setup: |_| {},
            args: &["reconstruct", "{dir}/no-dataset", "--out", "{dir}/out"],
            expect: Refused(&["no-dataset", "bench render|dataset folder"]),
        },
        Case {
            name: "run-unknown-suite",
            setup: |_| {},
            args: &[
                "run",
                "--suite",
                "nope",
                "--out",
                "{dir}/res",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["`nope`", "bench/suites.toml", "ci, "]),
        },
        Case {
            name: "run-suite-file-missing",
            setup: |_| {},
            args: &[
                "run",
                "--suite-file",
                "{dir}/suites.toml",
                "--suite",
                "ci",
                "--out",
                "{dir}/res",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["suites.toml", "cannot read"]),
        },
        Case {
            name: "run-check-baseline-missing",
            setup: |_| {},
            args: &[
                "run",
                "--suite",
                "ci",
                "--check",
                "{dir}/baseline.json",
                "--out",
                "{dir}/res",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["baseline.json", "--update-baseline"]),
        },
        Case {
            name: "run-check-baseline-not-json",
            setup: |d| write(d, "baseline.json", "{\"suite\": \"ci\", "),
            args: &[
                "run",
                "--suite",
                "ci",
                "--check",
                "{dir}/baseline.json",
                "--out",
                "{dir}/res",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["baseline.json", "line 1|EOF"]),
        },
        Case {
            name: "run-shard-3-of-2",
            setup: |_| {},
            args: &[
                "run",
                "--suite",
                "ci",
                "--shard",
                "3/2",
                "--out",
                "{dir}/res",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["--shard 3/2", "1 <= I <= N"]),
        },
        Case {
            name: "run-shard-0-of-2",
            setup: |_| {},
            args: &[
                "run",
                "--suite",
                "ci",
                "--shard",
                "0/2",
                "--out",
                "{dir}/res",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["--shard 0/2", "1 <= I <= N"]),
        },
        Case {
            name: "run-shard-not-a-fraction",
            setup: |_| {},
            args: &[
                "run",
                "--suite",
                "ci",
                "--shard",
                "half",
                "--out",
                "{dir}/res",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["--shard half", "I/N"]),
        },
        Case {
            name: "run-seeds-zero",
            setup: |_| {},
            args: &[
                "run",
                "--suite",
                "ci",
                "--seeds",
                "0",
                "--out",
                "{dir}/res",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["--seeds", "at least 1"]),
        },
        Case {
            name: "run-negative-time-limit",
            setup: |_| {},
            args: &[
                "run",
                "--suite",
                "ci",
                "--time-limit=-5",
                "--out",
                "{dir}/res",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["--time-limit", "positive"]),
        },
        Case {
            name: "run-unknown-method",
            setup: |_| {},
            args: &[
                "run",
                "--suite",
                "ci",
                "--methods",
                "meshroom",
                "--out",
                "{dir}/res",
                "--cache",
                "{dir}/cache",
            ],
            expect: Refused(&["meshroom", "rust"]),
        },
        Case {
            name: "merge-shard-missing",
            setup: |_| {},
            args: &["merge", "{dir}/no-shard", "--out", "{dir}/merged"],
            expect: Refused(&["no-shard"]),
        },
        Case {
            name: "compare-folder-missing",
            setup: |d| std::fs::create_dir_all(d.join("a")).unwrap(),
            args: &["compare", "{dir}/a", "{dir}/b"],
            expect: Refused(&["a/leaderboard.json", "a results folder"]),
        },
        Case {
            name: "compare-negative-effect",
            setup: |_| {},
            args: &["compare", "{dir}/a", "{dir}/b", "--min-effect-gsd=-1"],
            expect: Refused(&["--min-effect-gsd -1", "0 or more"]),
        },
    ]
}

/// Cases on a copy of the dataset.
fn dataset_cases() -> Vec<Case> {
    const GNSS: &str = "priors/gnss.csv";
    const GCPS: &str = "gcp/gcps.csv";
    const OBS: &str = "gcp/observations.csv";
    const CAMS: &str = "priors/cameras.txt";
    vec![
        // --sparse: checked before anything is written.
        Case {
            name: "sparse-without-run-json",
            setup: |d| recon_with(d, |_| {}),
            args: &[
                "reconstruct",
                "{ds}",
                "--settings",
                "dense-lowest",
                "--sparse",
                "{dir}/recon",
                "--out",
                "{dir}/out",
            ],
            expect: Refused(&["--sparse", "run.json", "made by bench reconstruct"]),
        },
        Case {
            name: "sparse-with-a-sparse-preset",
            setup: |d| recon_with(d, |_| {}),
            args: &[
                "reconstruct",
                "{ds}",
                "--settings",
                "fast",
                "--sparse",
                "{dir}/recon",
                "--out",
                "{dir}/out",
            ],
            expect: Refused(&["--sparse is for the dense presets", "dense-medium"]),
        },
        Case {
            name: "sparse-of-a-failed-run",
            setup: |d| {
                recon_with(d, |r| {
                    std::fs::write(
                        r.join("run.json"),
                        r#"{"method": "rust", "status": "failed"}"#,
                    )
                    .unwrap()
                })
            },
            args: &[
                "reconstruct",
                "{ds}",
                "--settings",
                "dense-lowest",
                "--sparse",
                "{dir}/recon",
                "--out",
                "{dir}/out",
            ],
            expect: Refused(&["--sparse", "failed", "finished reconstruction"]),
        },
        Case {
            name: "method-and-settings-name-two-presets",
            setup: |d| ds_with(d, |_| {}),
            args: &[
                "reconstruct",
                "{ds}",
                "--method",
                "rust:fast",
                "--settings",
                "accurate",
                "--out",
                "{dir}/out",
            ],
            expect: Refused(&["--method rust:fast", "`accurate`", "--method rust:PRESET"]),
        },
        Case {
            // The METHOD:PRESET form runs the Rust pipeline in this process, as --settings
            // does (its summary counts the points; an external method's does not).
            name: "method-with-its-preset",
            setup: |d| ds_with(d, |_| {}),
            args: &[
                "reconstruct",
                "{ds}",
                "--method",
                "rust:fast",
                "--out",
                "{dir}/out",
            ],
            expect: Works(&["ok: 24/24 images registered", " points, "]),
        },
        // priors/gnss.csv
        Case {
            name: "gnss-column-missing",
            setup: |d| ds_with(d, |d| drop_column(d, GNSS, "z_m")),
            args: RECONSTRUCT,
            expect: Refused(&["priors/gnss.csv", "z_m", "header"]),
        },
        Case {
            name: "gnss-garbage-line",
            setup: |d| {
                ds_with(d, |d| {
                    set_line(d, GNSS, 3, "IMG_0002.png -20.64 -12.32 38.68")
                })
            },
            args: RECONSTRUCT,
            expect: Refused(&["priors/gnss.csv:3", "header's columns"]),
        },
        Case {
            name: "gnss-unknown-image",
            setup: |d| ds_with(d, |d| set_field(d, GNSS, 3, 0, "IMG_9999.png")),
            args: RECONSTRUCT,
            expect: Refused(&[
                "priors/gnss.csv:3",
                "IMG_9999.png",
                "remove the row|correct the name",
            ]),
        },
        Case {
            name: "gnss-nan",
            setup: |d| ds_with(d, |d| set_field(d, GNSS, 3, 1, "NaN")),
            args: RECONSTRUCT,
            expect: Refused(&[
                "priors/gnss.csv:3",
                "x_m",
                "NaN",
                "measured value|remove the row",
            ]),
        },
        Case {
            name: "gnss-not-a-number",
            setup: |d| ds_with(d, |d| set_field(d, GNSS, 3, 3, "38.7m")),
            args: RECONSTRUCT,
            expect: Refused(&["priors/gnss.csv:3", "z_m", "38.7m", "decimal number"]),
        },
        Case {
            name: "gnss-duplicate-image",
            setup: |d| ds_with(d, |d| set_field(d, GNSS, 3, 0, "IMG_0001.png")),
            args: RECONSTRUCT,
            expect: Refused(&[
                "priors/gnss.csv:3",
                "IMG_0001.png",
                "one position per image",
            ]),
        },
        Case {
            name: "gnss-empty-file",
            setup: |d| ds_with(d, |d| write(d, GNSS, "")),
            args: RECONSTRUCT,
            expect: Refused(&["priors/gnss.csv", "empty", "header row"]),
        },
        Case {
            // A priors file that holds no prior is a failed export, as an empty file is.
            name: "gnss-header-only",
            setup: |d| ds_with(d, |d| write(d, GNSS, "image,x_m,y_m,z_m\n")),
            args: RECONSTRUCT,
            expect: Refused(&[
                "priors/gnss.csv",
                "no rows|no row|no data|only a header|header only",
                "remove|delete",
            ]),
        },
        Case {
            // Careless but fine: columns in another order, CRLF line ends, a comment, an
            // empty sigma cell (unknown accuracy).
            name: "gnss-reordered-crlf",
            setup: |d| {
                ds_with(d, |d| {
                    let t: String = read(d, GNSS)
                        .lines()
                        .enumerate()
                        .map(|(i, l)| {
                            let f: Vec<&str> = l.split(',').collect();
                            let s = match i {
                                0 => "sigma_xy_m",
                                1 => "",
                                _ => "0.05",
                            };
                            format!("{},{},{},{},{s}\r\n", f[3], f[0], f[2], f[1])
                        })
                        .collect();
                    write(d, GNSS, format!("# exported by the flight app\r\n{t}"));
                })
            },
            args: RECONSTRUCT,
            expect: Works(&["ok: 24/24 images registered"]),
        },
        Case {
            // Excel's "CSV UTF-8" starts the file with a byte-order mark.
            name: "gnss-utf8-bom",
            setup: |d| ds_with(d, |d| write(d, GNSS, format!("\u{feff}{}", read(d, GNSS)))),
            args: RECONSTRUCT,
            expect: Works(&["ok: 24/24 images registered"]),
        },
        Case {
            name: "gnss-negative-sigma",
            setup: |d| {
                ds_with(d, |d| {
                    edit_lines(d, GNSS, |i, l| {
                        Some(format!(
                            "{l},{}",
                            match i {
                                1 => "sigma_xy_m",
                                3 => "-0.05",
                                _ => "0.05",
                            }
                        ))
                    })
                })
            },
            args: RECONSTRUCT,
            expect: Refused(&["priors/gnss.csv:3", "sigma_xy_m", "> 0"]),
        },
        // gcp/gcps.csv
        Case {
            name: "gcps-bad-role",
            setup: |d| ds_with(d, |d| set_field(d, GCPS, 2, 4, "ctrl")),
            args: RECONSTRUCT,
            expect: Refused(&["gcp/gcps.csv:2", "ctrl", "control", "check"]),
        },
        Case {
            name: "gcps-duplicate-label",
            setup: |d| ds_with(d, |d| set_field(d, GCPS, 3, 0, "1")),
            args: RECONSTRUCT,
            expect: Refused(&["gcp/gcps.csv:3", "`1`", "own label"]),
        },
        Case {
            name: "gcps-nan",
            setup: |d| ds_with(d, |d| set_field(d, GCPS, 2, 3, "nan")),
            args: RECONSTRUCT,
            expect: Refused(&["gcp/gcps.csv:2", "z_m", "not a finite number"]),
        },
        Case {
            name: "gcps-column-missing",
            setup: |d| ds_with(d, |d| drop_column(d, GCPS, "y_m")),
            args: RECONSTRUCT,
            expect: Refused(&["gcp/gcps.csv", "y_m", "header"]),
        },
        Case {
            // European spreadsheet export.
            name: "gcps-semicolons",
            setup: |d| ds_with(d, |d| edit_lines(d, GCPS, |_, l| Some(l.replace(',', ";")))),
            args: RECONSTRUCT,
            expect: Refused(&["gcp/gcps.csv", "label", "header"]),
        },
        Case {
            name: "gcps-text-labels-reconstruct",
            setup: |d| ds_with(d, text_gcp_labels),
            args: RECONSTRUCT,
            expect: Works(&["ok: 24/24 images registered"]),
        },
        Case {
            name: "gcps-text-labels-score",
            setup: |d| ds_with(d, text_gcp_labels),
            args: &["score", "{ds}", "{ds}/gt", "--json", "{dir}/score.json"],
            expect: Works(&["registered 24/24 images", "check points (4)"]),
        },
        // gcp/observations.csv
        Case {
            name: "observation-outside-image",
            setup: |d| ds_with(d, |d| set_field(d, OBS, 2, 2, "700.5")),
            args: RECONSTRUCT,
            expect: Refused(&[
                "gcp/observations.csv:2",
                "u_px",
                "outside the 600 x 400 px image",
            ]),
        },
        Case {
            name: "observation-negative-coordinate",
            setup: |d| ds_with(d, |d| set_field(d, OBS, 2, 3, "-3.5")),
            args: RECONSTRUCT,
            expect: Refused(&["gcp/observations.csv:2", "v_px", "outside", "top-left"]),
        },
        Case {
            name: "observation-unknown-image",
            setup: |d| ds_with(d, |d| set_field(d, OBS, 2, 0, "IMG_9999.png")),
            args: RECONSTRUCT,
            expect: Refused(&[
                "gcp/observations.csv:2",
                "IMG_9999.png",
                "correct the name|remove the row",
            ]),
        },
        Case {
            name: "observation-unknown-gcp",
            setup: |d| ds_with(d, |d| set_field(d, OBS, 2, 1, "99")),
            args: RECONSTRUCT,
            expect: Refused(&["gcp/observations.csv:2", "`99`", "gcp/gcps.csv"]),
        },
        Case {
            name: "observation-outside-image-score",
            setup: |d| ds_with(d, |d| set_field(d, OBS, 2, 2, "700.5")),
            args: SCORE_GT,
            expect: Refused(&["gcp/observations.csv:2", "outside the 600 x 400 px image"]),
        },
        // images/
        Case {
            name: "image-of-another-size",
            setup: |d| ds_with(d, |d| write(d, "images/IMG_0005.png", png(300, 200))),
            args: RECONSTRUCT,
            expect: Refused(&["IMG_0005.png", "300 x 200", "remove this image|resize"]),
        },
        Case {
            // The header survives: only decoding the whole file finds it.
            name: "image-truncated-png",
            setup: |d| {
                ds_with(d, |d| {
                    let b = std::fs::read(d.join("images/IMG_0005.png")).unwrap();
                    write(d, "images/IMG_0005.png", &b[..b.len() / 2]);
                })
            },
            args: RECONSTRUCT,
            expect: Refused(&["IMG_0005.png", "replace or remove|replace|remove"]),
        },
        Case {
            name: "image-truncated-to-its-signature",
            setup: |d| {
                ds_with(d, |d| {
                    let b = std::fs::read(d.join("images/IMG_0005.png")).unwrap();
                    write(d, "images/IMG_0005.png", &b[..12]);
                })
            },
            args: RECONSTRUCT,
            expect: Refused(&["IMG_0005.png", "replace or remove"]),
        },
        Case {
            name: "images-only-one",
            setup: |d| {
                ds_with(d, |d| {
                    for e in std::fs::read_dir(d.join("images")).unwrap() {
                        let p = e.unwrap().path();
                        if !p.ends_with("IMG_0001.png") {
                            std::fs::remove_file(p).unwrap();
                        }
                    }
                })
            },
            args: RECONSTRUCT,
            expect: Refused(&["images", "1 image", "at least two"]),
        },
        Case {
            name: "images-folder-missing",
            setup: |d| ds_with(d, |d| std::fs::remove_dir_all(d.join("images")).unwrap()),
            args: RECONSTRUCT,
            expect: Refused(&["images", "images/"]),
        },
        // priors/cameras.txt
        Case {
            name: "camera-unknown-model",
            setup: |d| {
                ds_with(d, |d| {
                    set_line(d, CAMS, 3, "1 FISHEYE_PRO 600 400 413.79 413.79 300 200")
                })
            },
            args: RECONSTRUCT,
            expect: Refused(&["priors/cameras.txt", "FISHEYE_PRO", "PINHOLE"]),
        },
        Case {
            name: "camera-wrong-parameter-count",
            setup: |d| {
                ds_with(d, |d| {
                    set_line(d, CAMS, 3, "1 PINHOLE 600 400 413.79 300 200")
                })
            },
            args: RECONSTRUCT,
            expect: Refused(&["priors/cameras.txt", "PINHOLE", "parameter|params"]),
        },
        Case {
            name: "camera-nan-focal",
            setup: |d| {
                ds_with(d, |d| {
                    set_line(d, CAMS, 3, "1 PINHOLE 600 400 NaN NaN 300 200")
                })
            },
            args: RECONSTRUCT,
            expect: Refused(&["priors/cameras.txt", "NaN|finite"]),
        },
        Case {
            name: "camera-two-cameras",
            setup: |d| {
                ds_with(d, |d| {
                    let mut t = read(d, CAMS);
                    t += "2 PINHOLE 600 400 400 400 300 200\n";
                    write(d, CAMS, t);
                })
            },
            args: RECONSTRUCT,
            expect: Refused(&["priors/cameras.txt", "2 cameras", "keep the one camera"]),
        },
        // manifest.json
        Case {
            name: "manifest-sha256-input-reconstruct",
            setup: |d| {
                let d = ds(d);
                set_field(&d, GNSS, 3, 1, "-20.7");
            },
            args: RECONSTRUCT,
            expect: Refused(&["priors/gnss.csv", "sha256", "--no-verify"]),
        },
        Case {
            name: "manifest-sha256-gt-images-score",
            setup: |d| {
                let d = ds(d);
                let t = read(&d, "gt/images.txt") + "# edited\n";
                write(&d, "gt/images.txt", t);
            },
            args: SCORE_GT,
            expect: Refused(&["gt/images.txt", "sha256", "--no-verify"]),
        },
        Case {
            name: "manifest-sha256-no-verify-score",
            setup: |d| {
                let d = ds(d);
                let t = read(&d, "gt/images.txt") + "# edited\n";
                write(&d, "gt/images.txt", t);
            },
            args: &["score", "{ds}", "{ds}/gt", "--no-verify"],
            expect: Works(&["registered 24/24 images", "check points (4)"]),
        },
        Case {
            // --no-verify skips the hashes, never the checks of what is read.
            name: "manifest-no-verify-still-checks-inputs",
            setup: |d| {
                let d = ds(d);
                set_field(&d, GNSS, 3, 1, "NaN");
            },
            args: reconstruct!("--no-verify"),
            expect: Refused(&["priors/gnss.csv:3", "NaN"]),
        },
        Case {
            name: "manifest-not-json-reconstruct",
            setup: |d| {
                let d = ds(d);
                write(&d, "manifest.json", "scene: uas-seed\n");
            },
            args: RECONSTRUCT,
            expect: Refused(&["manifest.json", "not a dataset manifest", "restore"]),
        },
        Case {
            name: "manifest-not-json-score",
            setup: |d| {
                let d = ds(d);
                let t = read(&d, "manifest.json");
                write(&d, "manifest.json", &t[..t.len() / 2]);
            },
            args: SCORE_GT,
            expect: Refused(&["manifest.json", "not a dataset manifest", "restore"]),
        },
        Case {
            name: "manifest-gsd-zero-score",
            setup: |d| {
                let d = ds(d);
                let mut m: serde_json::Value =
                    serde_json::from_str(&read(&d, "manifest.json")).unwrap();
                m["gsd_m"] = 0.0.into();
                write(
                    &d,
                    "manifest.json",
                    serde_json::to_string_pretty(&m).unwrap(),
                );
            },
            args: SCORE_GT,
            expect: Refused(&["manifest.json", "gsd_m", "metres per pixel"]),
        },
        // The truth, as `bench score` reads it.
        Case {
            name: "truth-mesh-truncated",
            setup: |d| {
                ds_with(d, |d| {
                    let b = std::fs::read(d.join("gt/mesh.ply")).unwrap();
                    write(d, "gt/mesh.ply", &b[..b.len() / 3]);
                })
            },
            args: SCORE_GT,
            expect: Refused(&["gt/mesh.ply"]),
        },
        Case {
            name: "truth-gcp-missing",
            setup: |d| {
                ds_with(d, |d| {
                    edit_lines(d, "gt/gcps.csv", |i, l| (i != 3).then(|| l.to_string()))
                })
            },
            args: SCORE_GT,
            expect: Refused(&["gt/gcps.csv", "`2`", "add a row"]),
        },
        // The reconstruction folder.
        Case {
            name: "recon-point-nan",
            setup: |d| {
                recon_with(d, |r| {
                    // Image 1 gets one 2-D point, seen by a point at NaN.
                    edit_lines(r, "images.txt", |i, l| {
                        Some(if i == 6 {
                            "263.2 181.3 1".to_string()
                        } else {
                            l.to_string()
                        })
                    });
                    let t = read(r, "points3D.txt") + "1 NaN 1.0 2.0 128 128 128 0.5 1 0\n";
                    write(r, "points3D.txt", t);
                })
            },
            args: SCORE_RECON,
            expect: Refused(&["points3D.txt", "finite|NaN", "failed"]),
        },
        Case {
            name: "recon-pose-nan",
            setup: |d| {
                recon_with(d, |r| {
                    edit_lines(r, "images.txt", |i, l| {
                        Some(if i == 5 {
                            let mut f: Vec<&str> = l.split(' ').collect();
                            f[1] = "nan";
                            f.join(" ")
                        } else {
                            l.to_string()
                        })
                    })
                })
            },
            args: SCORE_RECON,
            expect: Refused(&[
                "recon/images.txt:5",
                "not a finite number|non-finite",
                "failed",
            ]),
        },
        Case {
            // A reconstruction of another dataset.
            name: "recon-images-not-in-dataset",
            setup: |d| {
                recon_with(d, |r| {
                    edit_lines(r, "images.txt", |_, l| {
                        Some(l.replace("IMG_", "DSC_").replace(".png", ".JPG"))
                    })
                })
            },
            args: SCORE_RECON,
            expect: Refused(&["images.txt", "DSC_0001.JPG"]),
        },
        Case {
            name: "recon-folder-missing",
            setup: |d| {
                ds(d);
            },
            args: SCORE_RECON,
            expect: Refused(&["recon", "not a folder", "reconstruction folder"]),
        },
        Case {
            name: "recon-no-cameras-file",
            setup: |d| recon_with(d, |r| std::fs::remove_file(r.join("cameras.txt")).unwrap()),
            args: SCORE_RECON,
            expect: Refused(&["recon", "cameras.txt", "COLMAP model"]),
        },
        Case {
            name: "recon-run-json-not-json",
            setup: |d| recon_with(d, |r| write(r, "run.json", "{\"status\": ")),
            args: SCORE_RECON,
            expect: Refused(&["run.json"]),
        },
        Case {
            name: "score-json-under-a-file",
            setup: |d| {
                ds(d);
                write(d, "somefile", "not a folder\n");
            },
            args: &[
                "score",
                "{ds}",
                "{ds}/gt",
                "--json",
                "{dir}/somefile/score.json",
            ],
            expect: Refused(&["somefile", "cannot write"]),
        },
        // bench reconstruct's arguments.
        Case {
            name: "out-exists",
            setup: |d| {
                ds(d);
                write(d, "out/keep.txt", "an earlier result\n");
            },
            args: RECONSTRUCT,
            expect: Refused(&["out", "exists", "--force"]),
        },
        Case {
            // --force replaces a finished result only with a finished one.
            name: "out-exists-force-bad-input",
            setup: |d| {
                ds_with(d, |d| set_field(d, GNSS, 3, 1, "NaN"));
                write(d, "out/keep.txt", "an earlier result\n");
            },
            args: reconstruct!("--force"),
            expect: Refused(&["priors/gnss.csv:3", "NaN"]),
        },
        Case {
            name: "out-inside-dataset",
            setup: |d| {
                ds(d);
            },
            args: &[
                "reconstruct",
                "{ds}",
                "--settings",
                "fast",
                "--out",
                "{ds}/images/recon",
            ],
            expect: Refused(&["inside the dataset", "outside"]),
        },
        Case {
            name: "out-is-the-dataset",
            setup: |d| {
                ds(d);
            },
            args: &[
                "reconstruct",
                "{ds}",
                "--settings",
                "fast",
                "--out",
                "{ds}",
                "--force",
            ],
            expect: Refused(&["--out", "dataset", "give a"]),
        },
        Case {
            name: "out-is-another-dataset",
            setup: |d| {
                ds(d);
                link_tree(source_dataset(), &d.join("other"));
            },
            args: &[
                "reconstruct",
                "{ds}",
                "--settings",
                "fast",
                "--out",
                "{dir}/other",
                "--force",
            ],
            expect: Refused(&["other", "is a dataset", "new folder"]),
        },
        Case {
            name: "out-under-a-file",
            setup: |d| {
                ds(d);
                write(d, "somefile", "not a folder\n");
            },
            args: &[
                "reconstruct",
                "{ds}",
                "--settings",
                "fast",
                "--out",
                "{dir}/somefile/out",
            ],
            expect: Refused(&["somefile", "cannot create|writable"]),
        },
        Case {
            name: "unknown-method",
            setup: |d| {
                ds(d);
            },
            args: &[
                "reconstruct",
                "{ds}",
                "--method",
                "meshroom",
                "--out",
                "{dir}/out",
            ],
            expect: Refused(&["meshroom", "rust, colmap"]),
        },
        Case {
            name: "unknown-settings-rust",
            setup: |d| {
                ds(d);
            },
            args: &[
                "reconstruct",
                "{ds}",
                "--settings",
                "turbo",
                "--out",
                "{dir}/out",
            ],
            expect: Refused(&["turbo", "fast"]),
        },
        Case {
            name: "unknown-settings-colmap",
            setup: |d| {
                ds(d);
            },
            args: &[
                "reconstruct",
                "{ds}",
                "--method",
                "colmap",
                "--settings",
                "turbo",
                "--out",
                "{dir}/out",
            ],
            expect: Refused(&["turbo", "bench/methods.toml"]),
        },
    ]
}

// ---------------------------------------------------------------------------------------------
// Running and judging.

/// Every path under `dir` (folders too) with its size and modification time.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, (u64, Option<SystemTime>)> {
    fn walk(dir: &Path, out: &mut BTreeMap<PathBuf, (u64, Option<SystemTime>)>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            let Ok(m) = std::fs::symlink_metadata(&p) else {
                continue;
            };
            out.insert(
                p.clone(),
                (if m.is_dir() { 0 } else { m.len() }, m.modified().ok()),
            );
            if m.is_dir() {
                walk(&p, out);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, &mut out);
    out
}

struct Outcome {
    code: Option<i32>,
    timed_out: bool,
    seconds: f64,
    stdout: String,
    stderr: String,
}

/// Runs `bench args` in `dir` (its own process group, killed at [`TIMEOUT`]), with the
/// defaults that write (results/, the cache) pointed into `dir`.
fn run_bench(dir: &Path, args: &[String], logs: &Path) -> Outcome {
    let (out_path, err_path) = (logs.with_extension("stdout"), logs.with_extension("stderr"));
    let mut child = Command::new(bench_exe())
        .args(args)
        .current_dir(dir)
        .env("BENCH_CACHE", dir.join(".bench-cache"))
        .env_remove("RUST_BACKTRACE")
        .env_remove("RUST_LIB_BACKTRACE")
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .process_group(0)
        .spawn()
        .unwrap();
    let start = Instant::now();
    let (status, timed_out) = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break (s, false);
        }
        if start.elapsed() > TIMEOUT {
            // SAFETY: kill(2) on the child's own process group.
            unsafe { libc::kill(-(child.id() as i32), libc::SIGKILL) };
            break (child.wait().unwrap(), true);
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    Outcome {
        code: status.code(),
        timed_out,
        seconds: start.elapsed().as_secs_f64(),
        stdout: std::fs::read_to_string(&out_path).unwrap_or_default(),
        stderr: std::fs::read_to_string(&err_path).unwrap_or_default(),
    }
}

fn has(text: &str, needle: &str) -> bool {
    needle.split('|').any(|alt| text.contains(alt))
}

/// Runs one case; `Err` describes everything wrong with its outcome.
fn judge(c: &Case, root: &Path) -> Result<f64, String> {
    let dir = root.join(c.name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    (c.setup)(&dir);
    let before = snapshot(&dir);
    let (d, ds) = (
        dir.display().to_string(),
        dir.join("ds").display().to_string(),
    );
    let args: Vec<String> = c
        .args
        .iter()
        .map(|a| a.replace("{ds}", &ds).replace("{dir}", &d))
        .collect();
    let o = run_bench(&dir, &args, &root.join(format!("{}.log", c.name)));
    let after = snapshot(&dir);
    let mut problems = Vec::new();
    if o.timed_out {
        problems.push(format!(
            "still running after {} s (killed): it started the work instead of refusing",
            TIMEOUT.as_secs()
        ));
    }
    for bad in ["panicked", "RUST_BACKTRACE"] {
        if o.stderr.contains(bad) || o.stdout.contains(bad) {
            problems.push(format!("`{bad}` in the output"));
        }
    }
    let partials: Vec<_> = after
        .keys()
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().contains(".partial"))
        })
        .collect();
    // (A process killed at the timeout leaves its temporaries: the timeout is the finding.)
    if !partials.is_empty() && !o.timed_out {
        problems.push(format!("temporaries left: {partials:?}"));
    }
    match c.expect {
        Refused(needles) => {
            match o.code {
                Some(0) => problems.push("exit 0, expected a refusal".into()),
                Some(101) => problems.push("exit 101 (a panic)".into()),
                Some(_) => {}
                None if !o.timed_out => problems.push("killed by a signal".into()),
                None => {}
            }
            let lines: Vec<&str> = o.stderr.lines().filter(|l| !l.trim().is_empty()).collect();
            if lines.len() != 1 {
                problems.push(format!("{} stderr lines, expected one", lines.len()));
            }
            let missing: Vec<&&str> = needles.iter().filter(|n| !has(&o.stderr, n)).collect();
            if !missing.is_empty() {
                problems.push(format!("stderr lacks {missing:?}"));
            }
            let created: Vec<_> = after.keys().filter(|p| !before.contains_key(*p)).collect();
            if !created.is_empty() {
                let shown: Vec<_> = created
                    .iter()
                    .take(4)
                    .map(|p| p.strip_prefix(&dir).unwrap())
                    .collect();
                problems.push(format!("{} path(s) written: {shown:?}", created.len()));
            }
            let changed: Vec<_> = before
                .iter()
                .filter(|(p, v)| after.get(*p) != Some(v))
                .map(|(p, _)| p.strip_prefix(&dir).unwrap())
                .collect();
            if !changed.is_empty() {
                problems.push(format!("changed or removed: {changed:?}"));
            }
        }
        Works(needles) => {
            if o.code != Some(0) {
                problems.push(format!("exit {:?}, expected 0", o.code));
            }
            let missing: Vec<&&str> = needles.iter().filter(|n| !has(&o.stdout, n)).collect();
            if !missing.is_empty() {
                problems.push(format!("stdout lacks {missing:?}"));
            }
        }
    }
    if problems.is_empty() {
        let _ = std::fs::remove_dir_all(&dir);
        return Ok(o.seconds);
    }
    let head = |s: &str| s.lines().take(3).collect::<Vec<_>>().join("\n      | ");
    Err(format!(
        "{}: {}\n    bench {}\n    exit {:?} after {:.1} s\n    stderr: {}\n    stdout: {}\n    (folder kept: {})",
        c.name,
        problems.join("; "),
        c.args.join(" "),
        o.code,
        o.seconds,
        head(&o.stderr),
        head(&o.stdout),
        dir.display()
    ))
}

/// Runs every case and fails once, listing every case that failed.
fn run_table(table: &str, cases: Vec<Case>) {
    let mut names = std::collections::BTreeSet::new();
    for c in &cases {
        assert!(names.insert(c.name), "two cases named {}", c.name);
    }
    let root = scratch().join(table);
    std::fs::create_dir_all(&root).unwrap();
    let start = Instant::now();
    let mut failures = Vec::new();
    for c in &cases {
        match judge(c, &root) {
            Ok(s) => eprintln!("ok   {:<40} {s:.2} s", c.name),
            Err(e) => {
                eprintln!("FAIL {}", c.name);
                failures.push(e);
            }
        }
    }
    eprintln!(
        "{table}: {} cases, {} failed, {:.1} s",
        cases.len(),
        failures.len(),
        start.elapsed().as_secs_f64()
    );
    assert!(
        failures.is_empty(),
        "{} of {} {table} cases failed:\n\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n\n")
    );
}

#[test]
fn hostile_arguments() {
    run_table("arguments", free_cases());
}

#[test]
fn hostile_datasets() {
    run_table("datasets", dataset_cases());
    // Every case worked on links to the rendered dataset: none may have changed it.
    let problems = dataset::manifest::verify(source_dataset()).unwrap();
    assert!(
        problems.is_empty(),
        "the source dataset was changed: {problems:?}"
    );
}
