//! `manifest.json`: what a dataset is (scene, version, preset, seed, generator) and the sha256
//! of every other file, so that a reader can tell a dataset from an edited copy of it.

use crate::DatasetError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::Path;

/// The manifest as `bench render` writes it. Read leniently: a dataset made elsewhere may
/// leave out what only our renderer knows (every field but `gsd_m` has a default).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Manifest {
    pub scene: String,
    pub scene_version: u32,
    pub scene_hash: String,
    pub preset: String,
    pub preset_hash: String,
    pub seed: u64,
    pub generator_version: String,
    pub images: usize,
    pub width: u64,
    pub height: u64,
    pub camera_model: String,
    /// Median over the images of (median true depth / focal length): metres per pixel.
    pub gsd_m: f64,
    /// The flight plan's nominal GSD at this preset's resolution (grid flights).
    pub nominal_gsd_m: Option<f64>,
    /// The area of interest of a grid flight: `[x_min, y_min, x_max, y_max]` (m).
    pub aoi_m: Option<[f64; 4]>,
    /// Every other file (path relative to the dataset, `/`-separated) and its sha256.
    pub files: BTreeMap<String, String>,
}

impl Manifest {
    /// `DIR/manifest.json`.
    pub fn read(dir: &Path) -> Result<Manifest, DatasetError> {
        let path = dir.join("manifest.json");
        let text = std::fs::read_to_string(&path).map_err(|e| {
            DatasetError::unreadable(
                &path,
                e,
                "is this a dataset folder (`bench render` writes one)?",
            )
        })?;
        serde_json::from_str(&text).map_err(|e| {
            DatasetError::new(
                &path,
                format!("not a dataset manifest: {e}"),
                "restore it from the published dataset",
            )
            .at_line(e.line())
        })
    }
}

/// Which of a dataset's files a reader checks against the manifest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    /// Everything but `gt/`: what a method reads.
    Inputs,
    /// Everything but `images/`: what the scorer reads.
    Truth,
    /// Every file.
    All,
}

impl Scope {
    fn covers(self, rel: &str) -> bool {
        match self {
            Scope::Inputs => !rel.starts_with("gt/"),
            Scope::Truth => !rel.starts_with("images/"),
            Scope::All => true,
        }
    }
}

pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Every file under `dir` (relative path, `/`-separated) in sorted order, `manifest.json` and
/// hidden files left out.
pub fn list_files(dir: &Path) -> std::io::Result<Vec<String>> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) -> std::io::Result<()> {
        let mut entries: Vec<_> = std::fs::read_dir(dir)?.collect::<Result<_, _>>()?;
        entries.sort_by_key(|e| e.file_name());
        for e in entries {
            let p = e.path();
            if e.file_type()?.is_dir() {
                walk(root, &p, out)?;
            } else {
                let rel = p.strip_prefix(root).expect("under root");
                out.push(
                    rel.components()
                        .map(|c| c.as_os_str().to_string_lossy())
                        .collect::<Vec<_>>()
                        .join("/"),
                );
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out)?;
    out.retain(|f| f != "manifest.json");
    Ok(out)
}

/// The sha256 of every file under `dir` but the manifest (what the manifest lists).
pub fn hash_files(dir: &Path) -> std::io::Result<BTreeMap<String, String>> {
    list_files(dir)?
        .into_par_iter()
        .map(|rel| Ok((sha256_hex(&std::fs::read(dir.join(&rel))?), rel)))
        .collect::<std::io::Result<Vec<_>>>()
        .map(|v| v.into_iter().map(|(h, r)| (r, h)).collect())
}

/// A dataset against its manifest: every listed file present with its hash, no file unlisted.
/// Returns the problems found, one line each.
pub fn verify(dir: &Path) -> Result<Vec<String>, DatasetError> {
    let m = Manifest::read(dir)?;
    let actual =
        hash_files(dir).map_err(|e| DatasetError::unreadable(dir, e, "check its permissions"))?;
    let mut problems = Vec::new();
    for (f, h) in &m.files {
        match actual.get(f) {
            None => problems.push(format!("{f}: missing")),
            Some(a) if a != h => problems.push(format!("{f}: sha256 differs from the manifest")),
            _ => {}
        }
    }
    for f in actual.keys() {
        if !m.files.contains_key(f) {
            problems.push(format!("{f}: not in the manifest"));
        }
    }
    Ok(problems)
}

/// Before a dataset is read: each file of `scope` that the manifest lists has the sha256 it
/// lists. A dataset without a manifest, or whose manifest lists no hashes, has nothing to
/// check against; files the manifest does not list are not judged (a user may add notes).
pub fn check(dir: &Path, scope: Scope) -> Result<(), DatasetError> {
    let path = dir.join("manifest.json");
    if !path.exists() {
        return Ok(());
    }
    let m = Manifest::read(dir)?;
    let listed: Vec<(&String, &String)> = m
        .files
        .iter()
        .filter(|(f, h)| {
            scope.covers(f) && h.len() == 64 && h.bytes().all(|b| b.is_ascii_hexdigit())
        })
        .collect();
    let bad = listed
        .par_iter()
        .map(|(f, h)| match std::fs::read(dir.join(f)) {
            Err(e) => Some((
                f,
                format!("listed in manifest.json but cannot be read: {e}"),
            )),
            Ok(b) => (!sha256_hex(&b).eq_ignore_ascii_case(h)).then(|| {
                (
                    f,
                    "its sha256 differs from the one manifest.json lists".to_string(),
                )
            }),
        })
        .find_first(|p| p.is_some())
        .flatten();
    match bad {
        None => Ok(()),
        Some((f, what)) => Err(DatasetError::new(
            &dir.join(f),
            what,
            "restore it from the published dataset or render the dataset again; to read an edited dataset on purpose, pass --no-verify",
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_finds_an_edited_file_within_its_scope_only() {
        let dir = std::env::temp_dir().join(format!("dataset-manifest-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        for (rel, text) in [
            ("images/a.png", "a"),
            ("gt/images.txt", "t"),
            ("priors/gnss.csv", "g"),
        ] {
            std::fs::create_dir_all(dir.join(rel).parent().unwrap()).unwrap();
            std::fs::write(dir.join(rel), text).unwrap();
        }
        let m = Manifest {
            gsd_m: 0.01,
            files: hash_files(&dir).unwrap(),
            ..Default::default()
        };
        std::fs::write(
            dir.join("manifest.json"),
            serde_json::to_string(&m).unwrap(),
        )
        .unwrap();
        assert!(check(&dir, Scope::All).is_ok());
        std::fs::write(dir.join("gt/images.txt"), "edited").unwrap();
        assert!(
            check(&dir, Scope::Inputs).is_ok(),
            "a method's check never reads gt/"
        );
        let e = check(&dir, Scope::Truth).unwrap_err().to_string();
        assert!(
            e.contains("gt/images.txt") && e.contains("--no-verify"),
            "{e}"
        );
        std::fs::write(dir.join("priors/gnss.csv"), "edited").unwrap();
        let e = check(&dir, Scope::Inputs).unwrap_err().to_string();
        assert!(e.contains("priors/gnss.csv"), "{e}");
        assert_eq!(verify(&dir).unwrap().len(), 2);
    }
}
