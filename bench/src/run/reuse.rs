//! `--reuse DIR`: the finished rows of earlier results folders (a shard's output, a committed
//! suite) taken as if this run's cache held them, wherever a row's job key (the code of its
//! hash groups, its resolved settings, the dataset's manifest, the job and the tool's version)
//! is this run's. A long suite can thus be spread over machines or sessions that share no
//! cache, and a change of one group's code reruns only the rows that group decides.

use super::leaderboard::Row;
use super::output;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Rows by job key, each with the folder its figures are in.
#[derive(Default)]
pub struct Reused {
    rows: BTreeMap<String, (Row, Option<PathBuf>)>,
}

impl Reused {
    /// The keyed rows of every results folder in `dirs` (rows written before rows carried
    /// their key are left out: nothing says what code made them).
    pub fn load(dirs: &[PathBuf]) -> Result<Reused, String> {
        let mut rows = BTreeMap::new();
        for d in dirs {
            let board = output::read(d).map_err(|e| format!("--reuse: {e}"))?;
            for r in board.rows {
                let Some(key) = r.key.clone() else { continue };
                let figures = r.figures.as_ref().map(|f| d.join(f));
                rows.entry(key).or_insert((r, figures));
            }
        }
        Ok(Reused { rows })
    }

    /// Writes the row of job `key` (with its figures and the limit it ran under) into the
    /// cache folder `dir`, as a run of the job would have; false when no row has the key.
    pub fn import(&self, key: &str, dir: &Path, limit_file: &str) -> Result<bool, String> {
        let Some((row, figures)) = self.rows.get(key) else {
            return Ok(false);
        };
        let Some(limit) = row.time_limit_s else {
            return Ok(false);
        };
        let io = |p: &Path, e: std::io::Error| format!("cannot write {}: {e}", p.display());
        let _ = std::fs::remove_dir_all(dir);
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        if let Some(src) = figures.as_ref().filter(|s| s.is_dir()) {
            output::copy_dir(src, &dir.join("figures")).map_err(|e| io(dir, e))?;
        }
        let text = serde_json::to_string_pretty(row).expect("row serialises");
        let write = geometry::colmap::write_atomic;
        write(&dir.join(limit_file), limit.to_string().as_bytes()).map_err(|e| io(dir, e))?;
        write(&dir.join("row.json"), text.as_bytes()).map_err(|e| io(dir, e))?;
        Ok(true)
    }
}
