//! The results folder of a run (or of merged shards):
//!
//! ```text
//! leaderboard.md      ranked tables per scene
//! leaderboard.json    the suite, the job matrix, notes, every row, every aggregate
//! leaderboard.csv     every row, every column
//! charts/SCENE.svg    speed against accuracy, Pareto front marked
//! figures/JOB/        per row: error maps (PNG), signed-error histogram (SVG), cube profile
//! index.html          all of it on one static page
//! ```
//! Every file is written under a temporary name and renamed; `figures/` and `charts/` are
//! replaced as a whole.

use super::job::Status;
use super::leaderboard::{self, Aggregate, Row};
use super::{charts, html};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `leaderboard.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Leaderboard {
    pub suite: String,
    pub description: String,
    /// `I/N` for one shard's output, absent for a whole run or a merge.
    pub shard: Option<String>,
    /// Every job of the suite, in order (all shards).
    pub matrix: Vec<String>,
    pub notes: Vec<String>,
    /// leaderboard.md's tables (`ranking`, `table6`).
    #[serde(default)]
    pub tables: Vec<String>,
    pub rows: Vec<Row>,
    #[serde(default, skip_deserializing)]
    pub aggregates: Vec<Aggregate>,
}

fn io(path: &Path, e: std::io::Error) -> String {
    format!("cannot write {}: {e}", path.display())
}

pub(crate) fn copy_dir(src: &Path, dst: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(dst)?;
    for e in std::fs::read_dir(src)? {
        let e = e?;
        let to = dst.join(e.file_name());
        if e.file_type()?.is_dir() {
            copy_dir(&e.path(), &to)?;
        } else {
            std::fs::copy(e.path(), to)?;
        }
    }
    Ok(())
}

/// Replaces `dir` with a folder filled by `fill` (built beside it, then renamed).
fn replace_dir(dir: &Path, fill: &dyn Fn(&Path) -> Result<(), String>) -> Result<(), String> {
    let parent = dir.parent().unwrap_or(Path::new("."));
    let leaf = dir.file_name().unwrap_or_default().to_string_lossy();
    let tmp = parent.join(format!(".{leaf}.partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| io(&tmp, e))?;
    fill(&tmp)?;
    let old = parent.join(format!(".{leaf}.old-{}", std::process::id()));
    if dir.exists() {
        std::fs::rename(dir, &old).map_err(|e| io(dir, e))?;
    }
    std::fs::rename(&tmp, dir).map_err(|e| io(dir, e))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// Writes every output of `board` into `out`; `figures_of(row)` says where a row's figures are
/// now (the cache, or a shard's output).
pub fn write(
    out: &Path,
    board: &mut Leaderboard,
    figures_of: &dyn Fn(&Row) -> Option<PathBuf>,
) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| io(out, e))?;
    // Rows in matrix order, so a merge of shards equals one run.
    let order = |r: &Row| {
        board
            .matrix
            .iter()
            .position(|n| n == &r.name)
            .unwrap_or(usize::MAX)
    };
    board.rows.sort_by_key(order);
    board.rows.dedup_by(|a, b| a.name == b.name);
    board.aggregates = leaderboard::aggregate(&board.rows);

    let sources: Vec<(String, PathBuf)> = board
        .rows
        .iter()
        .filter_map(|r| Some((r.figures.clone()?, figures_of(r)?)))
        .filter(|(_, src)| src.is_dir())
        .collect();
    replace_dir(&out.join("figures"), &|tmp| {
        for (rel, src) in &sources {
            let leaf = Path::new(rel).file_name().unwrap_or_default();
            copy_dir(src, &tmp.join(leaf)).map_err(|e| io(&tmp.join(leaf), e))?;
        }
        Ok(())
    })?;
    // Rows whose figures could not be found lose the link rather than point nowhere.
    for r in board.rows.iter_mut() {
        if let Some(f) = &r.figures {
            if !out.join(f).is_dir() {
                r.figures = None;
            }
        }
    }
    board.aggregates = leaderboard::aggregate(&board.rows);

    let mut scenes: Vec<String> = Vec::new();
    for a in &board.aggregates {
        if !scenes.contains(&a.scene) {
            scenes.push(a.scene.clone());
        }
    }
    let aggs = &board.aggregates;
    let rows = &board.rows;
    replace_dir(&out.join("charts"), &|tmp| {
        for scene in &scenes {
            let these: Vec<&Aggregate> = aggs.iter().filter(|a| &a.scene == scene).collect();
            let gsd = rows
                .iter()
                .find(|r| &r.scene == scene && r.gsd_m.is_some())
                .and_then(|r| r.gsd_m);
            let path = tmp.join(format!("{scene}.svg"));
            charts::write_pareto(scene, &these, gsd, &path).map_err(|e| io(&path, e))?;
            if board.tables.iter().any(|t| t == "table6") {
                // The paper's Figures 7 and 8: every row's cloud of the scene overlaid (its
                // first seed's).
                let sources: Vec<(String, PathBuf)> = these
                    .iter()
                    .filter_map(|a| {
                        let r = rows
                            .iter()
                            .filter(|r| &r.scene == scene && r.label() == a.label)
                            .filter(|r| r.figures.is_some())
                            .min_by_key(|r| r.seed)?;
                        Some((a.label.clone(), out.join(r.figures.as_ref()?)))
                    })
                    .collect();
                crate::score::write_overlays(scene, &sources, tmp).map_err(|e| io(tmp, e))?;
            }
        }
        Ok(())
    })?;
    let charts: Vec<(String, String)> = scenes
        .iter()
        .map(|s| (s.clone(), format!("charts/{s}.svg")))
        .collect();

    let write = |name: &str, text: &str| {
        let p = out.join(name);
        geometry::colmap::write_atomic(&p, text.as_bytes()).map_err(|e| io(&p, e))
    };
    write(
        "leaderboard.json",
        &serde_json::to_string_pretty(&board).expect("leaderboard serialises"),
    )?;
    write("leaderboard.csv", &leaderboard::csv(&board.rows))?;
    write(
        "leaderboard.md",
        &leaderboard::markdown(
            &board.suite,
            &board.rows,
            &board.aggregates,
            &board.notes,
            &board.tables,
        ),
    )?;
    write(
        "index.html",
        &html::page(
            &format!("Leaderboard: suite {}", board.suite),
            &board.description,
            &board.notes,
            &board.rows,
            &board.aggregates,
            &charts,
        ),
    )?;
    Ok(())
}

/// Reads a `leaderboard.json`.
pub fn read(dir: &Path) -> Result<Leaderboard, String> {
    let p = dir.join("leaderboard.json");
    let text = std::fs::read_to_string(&p).map_err(|e| {
        format!(
            "cannot read {}: {e} (a results folder of `bench run`, `bench merge` or one shard)",
            p.display()
        )
    })?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))
}

/// Joins shard outputs: same suite and matrix, rows united; then the rows of each `replace`
/// folder (a later run of the same suite for some of its jobs, say after a fix of one method)
/// take the place of the shards' rows of the same name. Returns the merged board, where each
/// row's figures are, and the jobs no shard ran.
pub fn merge(dirs: &[PathBuf], replace: &[PathBuf]) -> Result<Merged, String> {
    let mut merged: Option<Leaderboard> = None;
    let mut figures = Vec::new();
    for d in dirs {
        let b = read(d)?;
        for r in &b.rows {
            if let Some(f) = &r.figures {
                figures.push((r.name.clone(), d.join(f)));
            }
        }
        match &mut merged {
            None => merged = Some(b),
            Some(m) => {
                if m.suite != b.suite || m.matrix != b.matrix {
                    return Err(format!(
                        "{} is from another run (suite `{}`, {} jobs) than the first (suite `{}`, {} jobs): merge shards of one `bench run` only",
                        d.display(),
                        b.suite,
                        b.matrix.len(),
                        m.suite,
                        m.matrix.len()
                    ));
                }
                for n in &b.notes {
                    if !m.notes.contains(n) {
                        m.notes.push(n.clone());
                    }
                }
                for r in b.rows {
                    if !m.rows.iter().any(|x| x.name == r.name) {
                        m.rows.push(r);
                    }
                }
            }
        }
    }
    let mut m = merged.ok_or("bench merge: give at least one shard folder")?;
    let mut replaced = Vec::new();
    for d in replace {
        replaced.push(replace_rows(&mut m, &mut figures, d)?);
    }
    m.shard = None;
    let missing = m
        .matrix
        .iter()
        .filter(|n| !m.rows.iter().any(|r| &r.name == *n))
        .cloned()
        .collect();
    Ok(Merged {
        board: m,
        figures,
        missing,
        replaced,
    })
}

/// What `bench merge` joined: the board, each row's figures folder, the matrix's jobs no
/// folder ran, and what each `--replace` folder did.
pub struct Merged {
    pub board: Leaderboard,
    pub figures: Vec<(String, PathBuf)>,
    pub missing: Vec<String>,
    pub replaced: Vec<Replaced>,
}

/// One `--replace` folder's effect: rows put in the place of the shards' rows of the same
/// name, rows added for jobs of the matrix no shard ran, and the replaced rows that were ok
/// and are not now (a peer missing on the later machine, say).
pub struct Replaced {
    pub dir: PathBuf,
    pub replaced: usize,
    pub added: usize,
    pub no_longer_ok: Vec<String>,
}

/// Puts the rows of results folder `dir` in the place of `m`'s rows of the same name, with their
/// figures and notes; `dir` must be a run of `m`'s suite, with rows, whose jobs are all in
/// `m`'s matrix.
fn replace_rows(
    m: &mut Leaderboard,
    figures: &mut Vec<(String, PathBuf)>,
    dir: &Path,
) -> Result<Replaced, String> {
    let b = read(dir)?;
    if b.suite != m.suite {
        return Err(format!(
            "--replace {}: a run of suite `{}`, the shards are of suite `{}`: replace rows with a run of the same suite (filtered with --methods)",
            dir.display(),
            b.suite,
            m.suite
        ));
    }
    let foreign: Vec<&String> = b.matrix.iter().filter(|n| !m.matrix.contains(n)).collect();
    if let Some(first) = foreign.first() {
        return Err(format!(
            "--replace {}: {} job(s) not in the shards' matrix (first: {first}; another preset, seed count or suite file?): rerun with the shards' suite, --seeds and --preset",
            dir.display(),
            foreign.len()
        ));
    }
    if b.rows.is_empty() {
        return Err(format!(
            "--replace {}: the run holds no rows, so nothing would be replaced",
            dir.display()
        ));
    }
    for n in b.notes {
        if !m.notes.contains(&n) {
            m.notes.push(n);
        }
    }
    let mut report = Replaced {
        dir: dir.to_path_buf(),
        replaced: 0,
        added: 0,
        no_longer_ok: Vec::new(),
    };
    for r in b.rows {
        figures.retain(|(n, _)| n != &r.name);
        if let Some(f) = &r.figures {
            figures.push((r.name.clone(), dir.join(f)));
        }
        match m.rows.iter_mut().find(|x| x.name == r.name) {
            Some(x) => {
                if x.status == Status::Ok && r.status != Status::Ok {
                    report
                        .no_longer_ok
                        .push(format!("{} ({})", r.name, r.status.name()));
                }
                report.replaced += 1;
                *x = r;
            }
            None => {
                report.added += 1;
                m.rows.push(r);
            }
        }
    }
    Ok(report)
}
