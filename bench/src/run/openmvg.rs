//! `openmvg-rs:PRESET`: openmvg-rs (a pure-Rust port of OpenMVG's incremental and global SfM,
//! from PyPI) through `bench/adapters/openmvg_adapter.py` in its own virtual environment
//! (`scripts/setup.sh` makes `.venv-openmvg`).
//!
//! openmvg-rs takes either a fixed camera matrix (`K.txt`) or no calibration at all (it then
//! starts from EXIF, which rendered images do not carry, and refines). It gets the nominal
//! camera as `K.txt`, as a user with the camera's specification would give it: on uas-seed ci
//! its self-calibration put the camera centres 11.3 m off against 0.34 m with `K.txt`. `K.txt`
//! has no distortion terms, so on a distorted lens openmvg-rs fits a pinhole. It has no
//! georegistration either: bench moves its model onto the GNSS priors with the same robust
//! Sim3 (Umeyama in LO-RANSAC) the Rust pipeline uses, at the preset's threshold.

use super::job::{MethodSpec, Status};
use super::methods::{DatasetInfo, Failure, Job, Success, dataset_info, failure_status};
use super::process;
use dataset::run_json::{RunJson, StageSeconds};
use geometry::colmap::{ModelFormat, Reconstruction};
use geometry::{DVec3, Sim3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

const ADAPTER: &str = include_str!("../../adapters/openmvg_adapter.py");

/// The method family's name in `METHOD:PRESET`.
pub const METHOD: &str = "openmvg-rs";

/// One preset of openmvg-rs (`bench/methods.toml [openmvg-rs.NAME]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OpenMvgPreset {
    /// `incremental` or `global`.
    pub engine: String,
    /// `alp` (openmvg-rs's default) or `sift`.
    pub extraction_method: String,
    /// RANSAC threshold (m) of the Sim3 from camera centres to the GNSS priors.
    pub alignment_max_error_m: f64,
}

impl Default for OpenMvgPreset {
    fn default() -> Self {
        OpenMvgPreset {
            engine: "incremental".into(),
            extraction_method: "alp".into(),
            alignment_max_error_m: 1.0,
        }
    }
}

impl OpenMvgPreset {
    pub fn load(name: &str) -> Result<OpenMvgPreset, String> {
        let t: toml::Table = toml::from_str(super::methods::METHODS_TOML)
            .map_err(|e| format!("bench/methods.toml: {e}"))?;
        let Some(v) = t.get(METHOD).and_then(|m| m.get(name)) else {
            return Err(format!(
                "no preset `{name}` for method `{METHOD}` in bench/methods.toml; it has: {}",
                super::methods::ExternalPreset::names(METHOD).join(", ")
            ));
        };
        let p: OpenMvgPreset = v
            .clone()
            .try_into()
            .map_err(|e: toml::de::Error| format!("bench/methods.toml [{METHOD}.{name}]: {e}"))?;
        let bad = |key: &str, allowed: &str| {
            Err(format!(
                "bench/methods.toml [{METHOD}.{name}]: `{key}` must be {allowed}"
            ))
        };
        if !matches!(p.engine.as_str(), "incremental" | "global") {
            return bad("engine", "\"incremental\" or \"global\"");
        }
        if !matches!(p.extraction_method.as_str(), "alp" | "sift") {
            return bad("extraction_method", "\"alp\" or \"sift\"");
        }
        if !(p.alignment_max_error_m.is_finite() && p.alignment_max_error_m > 0.0) {
            return bad("alignment_max_error_m", "a positive number of metres");
        }
        Ok(p)
    }
}

/// The python of the openmvg-rs environment and openmvg-rs's version: `BENCH_OPENMVG_PYTHON`,
/// else `.venv-openmvg/bin/python` in the current folder or in the workspace bench was built in.
pub fn python() -> Option<(PathBuf, String)> {
    super::methods::find_python(
        "BENCH_OPENMVG_PYTHON",
        ".venv-openmvg",
        "import openmvg_rs; print(openmvg_rs.__version__)",
    )
}

pub fn availability() -> Result<String, String> {
    python()
        .map(|(_, v)| format!("openmvg-rs {v}"))
        .ok_or_else(|| {
            "not installed: scripts/setup.sh makes the virtual environment .venv-openmvg \
         (pip install openmvg-rs), or set BENCH_OPENMVG_PYTHON to a python that imports it"
                .into()
        })
}

/// The nominal camera as openmvg-rs's `K.txt`: OpenMVG puts the first pixel's centre at 0,
/// COLMAP (and the dataset) at 0.5, so the principal point moves by half a pixel.
fn k_txt(info: &DatasetInfo) -> String {
    let (fx, fy) = info.camera.focal();
    let c = info.camera.principal_point();
    format!("{fx} 0 {}\n0 {fy} {}\n0 0 1\n", c.x - 0.5, c.y - 0.5)
}

#[derive(Deserialize, Default)]
#[serde(default)]
struct Stages {
    seconds: BTreeMap<String, f64>,
    registered: usize,
    points: usize,
}

pub fn run(spec: &MethodSpec, job: &Job) -> Result<Success, Failure> {
    let fail = |status, e: String| (status, e, StageSeconds::default(), None);
    let p = OpenMvgPreset::load(&spec.settings).map_err(|e| fail(Status::Failed, e))?;
    let info = dataset_info(job.dataset).map_err(|e| fail(Status::Failed, e))?;
    let (python, _) =
        python().ok_or(fail(Status::Skipped, "openmvg-rs is not installed".into()))?;
    let model_out = job.work.join("model");
    let _ = std::fs::remove_dir_all(&model_out);
    let _ = std::fs::remove_file(job.work.join("stages.json"));
    let script = job.work.join("openmvg_adapter.py");
    let config = job.work.join("config.json");
    let k = job.work.join("K.txt");
    let cfg = serde_json::json!({
        "images": job.dataset.join("images"),
        "work": job.work,
        "out": model_out,
        "seed": job.seed,
        "engine": p.engine,
        "extraction_method": p.extraction_method,
        "intrinsics": k,
    });
    std::fs::write(&script, ADAPTER)
        .and_then(|_| std::fs::write(&k, k_txt(&info)))
        .and_then(|_| std::fs::write(&config, serde_json::to_string_pretty(&cfg).expect("json")))
        .map_err(|e| {
            let where_ = job.work.display();
            fail(Status::Failed, format!("cannot write into {where_}: {e}"))
        })?;
    let mut cmd = Command::new(python);
    cmd.arg(&script).arg(&config);
    let log = job.work.join("openmvg.log");
    let o = process::run(cmd, &log, job.deadline);
    let stages: Stages = std::fs::read_to_string(job.work.join("stages.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    let mut seconds = StageSeconds {
        // One call does features, matching and mapping; the process's wall time is the cost.
        mapping: stages.seconds.get("reconstruct").copied().unwrap_or(0.0),
        total: o.seconds,
        ..Default::default()
    };
    if !o.ok() {
        let why = o.describe("openmvg-rs adapter", &log);
        return Err((failure_status(&o), why, seconds, o.peak_memory_mib));
    }
    let t = std::time::Instant::now();
    let placed = georegister(&model_out.join("sparse/0"), job.out, &info, &p);
    seconds.adjustment = t.elapsed().as_secs_f64();
    seconds.total += seconds.adjustment;
    let georegistered =
        placed.map_err(|e| (Status::Failed, e, seconds.clone(), o.peak_memory_mib))?;
    let json = RunJson {
        georegistered,
        images: info.images,
        registered: stages.registered,
        points: stages.points,
        models: vec![stages.registered],
        ..Default::default()
    };
    Ok((seconds, o.peak_memory_mib, json))
}

/// Reads openmvg-rs's model, moves it onto the GNSS priors where at least three registered
/// images have one and a Sim3 agrees with them, and writes it (binary) into `out`. Returns
/// whether it was georegistered.
fn georegister(
    model: &Path,
    out: &Path,
    info: &DatasetInfo,
    p: &OpenMvgPreset,
) -> Result<bool, String> {
    let mut r = Reconstruction::read_text(model)
        .map_err(|e| format!("openmvg-rs wrote no readable model: {e}"))?;
    let gnss: BTreeMap<&str, DVec3> = info
        .gnss
        .iter()
        .map(|(n, x)| (n.as_str(), DVec3::from_array(*x)))
        .collect();
    let pairs: Vec<(DVec3, DVec3)> = r
        .images
        .values()
        .filter_map(|im| {
            let g = gnss.get(im.name.as_str())?;
            Some((im.cam_from_world.camera_center(), *g))
        })
        .collect();
    let sim3 = world_from_model(&pairs, info.alignment_max_error_m(p.alignment_max_error_m));
    if let Some(s) = &sim3 {
        transform(&mut r, s);
    }
    std::fs::create_dir_all(out)
        .and_then(|_| r.write(out, ModelFormat::Binary))
        .map_err(|e| format!("cannot write the model into {}: {e}", out.display()))?;
    Ok(sim3.is_some())
}

/// The Sim3 world_from_model inside LO-RANSAC, if at least three pairs agree within
/// `max_error_m`.
fn world_from_model(pairs: &[(DVec3, DVec3)], max_error_m: f64) -> Option<Sim3> {
    use sfm::estimators::ransac::{RansacOptions, lo_ransac};
    if pairs.len() < 3 {
        return None;
    }
    let report = lo_ransac::<sfm::estimators::sim3::Sim3Estimator>(
        pairs,
        &RansacOptions {
            max_error_px: max_error_m,
            seed: 0x5133,
            ..Default::default()
        },
    );
    let inliers = report.inliers.iter().filter(|&&i| i).count();
    report.model.filter(|_| inliers >= 3)
}

fn transform(r: &mut Reconstruction, world_from_model: &Sim3) {
    for im in r.images.values_mut() {
        im.cam_from_world = world_from_model.transform_pose(&im.cam_from_world);
    }
    for p in r.points3d.values_mut() {
        p.xyz = world_from_model.transform_point(p.xyz);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_loads_and_bad_values_are_refused() {
        let names = super::super::methods::ExternalPreset::names(METHOD);
        assert!(names.contains(&"incremental".to_string()), "{names:?}");
        assert!(names.contains(&"global".to_string()), "{names:?}");
        for n in &names {
            OpenMvgPreset::load(n).unwrap();
        }
        let e = OpenMvgPreset::load("turbo").unwrap_err();
        assert!(e.contains("incremental") && e.contains("global"), "{e}");
    }

    #[test]
    fn georegistration_recovers_a_known_similarity_despite_a_bad_fix() {
        let truth = Sim3::new(
            12.5,
            geometry::DQuat::from_rotation_z(0.7),
            DVec3::new(300.0, -20.0, 95.0),
        );
        let mut pairs: Vec<(DVec3, DVec3)> = (0..12)
            .map(|k| {
                let a = DVec3::new((k % 4) as f64, (k / 4) as f64, 0.1 * (k % 3) as f64);
                (a, truth.transform_point(a))
            })
            .collect();
        pairs[5].1 += DVec3::new(40.0, 0.0, 0.0);
        let s = world_from_model(&pairs, 1.0).unwrap();
        for (a, b) in pairs
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != 5)
            .map(|(_, p)| p)
        {
            assert!((s.transform_point(*a) - *b).length() < 1e-6);
        }
        assert!(world_from_model(&pairs[..2], 1.0).is_none());
    }
}
