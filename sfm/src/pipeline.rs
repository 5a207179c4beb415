//! The whole pipeline on a dataset folder, reading only what a user has: `images/`, the nominal
//! camera (`priors/cameras.txt`), GNSS priors (`priors/gnss.csv`) and the surveyed control
//! GCPs with their image observations (`gcp/`), through `dataset::Inputs`. It never opens
//! `gt/` and never uses check points.
//!
//! The stages ([`crate::stages`]) run in order, each timed and reported into `run.json`:
//! inputs, extraction, matching, verification, mapping, then (timed together as the
//! adjustment) refinement, georegistration, final adjustment; export writes the COLMAP model,
//! in the world frame when georegistered.

use crate::mapper::Model;
use crate::stages::{
    block::Block, export, extraction, final_adjustment, georegistration, inputs, mapping, matching,
    refinement, verification,
};
use dataset::run_json::{RunJson, StageSeconds};
use std::path::Path;
use std::time::Instant;

pub use crate::settings::{FeatureKind, PRESETS_TOML, Settings};
pub use crate::stages::block::widen_camera;
pub use crate::stages::georegistration::Georegistration;

/// What the stages reported, beside run.json's common keys.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct StageReports {
    pub inputs: Option<inputs::InputsReport>,
    pub extraction: extraction::ExtractionReport,
    pub matching: matching::MatchingReport,
    pub verification: verification::VerificationReport,
    pub mapper: crate::mapper::MapperReport,
    /// The first attempt's mapping when a dense retry ran (`escalate_unregistered_fraction`);
    /// the reports above are then the kept attempt's.
    pub dense_retry: Option<DenseRetry>,
    /// The track refinement (its seconds are part of the adjustment stage's).
    pub refinement: Option<crate::refine::RefineReport>,
    pub georegistration: Option<Georegistration>,
    pub final_adjustment: final_adjustment::FinalAdjustmentReport,
    pub settings: Settings,
}

/// What the first attempt registered when the mapper left too many images out, and which
/// attempt's model was kept.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct DenseRetry {
    pub first_registered: usize,
    pub first_features_mean: f64,
    pub kept_retry: bool,
}

/// A run: `run.json`'s common keys (`summary`) and the stages' reports (`stages`, written
/// beside them).
#[derive(Debug, Clone, PartialEq)]
pub struct RunReport {
    pub summary: RunJson,
    pub stages: StageReports,
}

/// The process's peak resident set (Linux: `VmHWM` in /proc/self/status).
pub fn peak_memory_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Runs the pipeline on `dataset`, writing the model and `run.json` into `out`.
pub fn run(dataset: &Path, out: &Path, settings: &Settings) -> RunReport {
    run_on(dataset::Inputs::read(dataset), out, settings)
}

/// Runs the pipeline on inputs already read (or the reason they could not be).
pub fn run_on(
    inputs: Result<dataset::Inputs, dataset::DatasetError>,
    out: &Path,
    settings: &Settings,
) -> RunReport {
    let t0 = Instant::now();
    let mut report = RunReport {
        summary: RunJson {
            method: "rust".into(),
            seed: settings.seed,
            status: "failed".into(),
            ..Default::default()
        },
        stages: StageReports {
            settings: settings.clone(),
            ..Default::default()
        },
    };
    match run_stages(inputs, out, settings, &mut report) {
        Ok(()) => report.summary.status = "ok".into(),
        Err(e) => report.summary.error = Some(e),
    }
    report.summary.seconds.total = t0.elapsed().as_secs_f64();
    report.summary.peak_memory_mib = peak_memory_mib();
    let mut json = report.summary.clone();
    if let Ok(serde_json::Value::Object(m)) = serde_json::to_value(&report.stages) {
        json.details = m.into_iter().collect();
    }
    let _ = json.write(out);
    report
}

/// Seconds since `t`, and `t` reset.
fn lap(t: &mut Instant) -> f64 {
    let s = t.elapsed().as_secs_f64();
    *t = Instant::now();
    s
}

/// Features, pairs, their geometry and the mapper under `s`, the stages' reports into `r` and
/// their seconds added to it.
fn sparse_model(
    inputs: &dataset::Inputs,
    s: &Settings,
    r: &mut RunReport,
    t: &mut Instant,
) -> Result<(extraction::Extracted, Result<Model, String>), String> {
    let (extracted, report) = extraction::run(&inputs.images, s)?;
    r.stages.extraction = report;
    r.summary.seconds.features += lap(t);
    let (matches, report) = matching::run(inputs, &extracted.features, s);
    r.stages.matching = report;
    r.summary.seconds.matching += lap(t);
    let (geometries, report) = verification::run(&inputs.camera, &extracted.features, &matches, s);
    r.stages.verification = report;
    r.summary.seconds.verification += lap(t);
    let (model, report) = mapping::run(inputs, &extracted.features, &geometries, s);
    r.stages.mapper = report;
    r.summary.seconds.mapping += lap(t);
    Ok((extracted, model))
}

fn run_stages(
    inputs: Result<dataset::Inputs, dataset::DatasetError>,
    out: &Path,
    s: &Settings,
    r: &mut RunReport,
) -> Result<(), String> {
    let inputs = inputs?;
    let inputs_report = inputs::report(&inputs);
    r.summary.images = inputs.images.len();
    r.stages.inputs = Some(inputs_report);
    let mut t = Instant::now();
    let (mut extracted, mut model) = sparse_model(&inputs, s, r, &mut t)?;
    let registered = |m: &Result<Model, String>| m.as_ref().map_or(0, |m| m.poses.len());
    let n = inputs.images.len() as f64;
    let unregistered = 1.0 - registered(&model) as f64 / n;
    if s.escalate_unregistered_fraction > 0.0 && unregistered > s.escalate_unregistered_fraction {
        let first = r.stages.clone();
        let retry = DenseRetry {
            first_registered: registered(&model),
            first_features_mean: r.stages.extraction.features_mean,
            kept_retry: false,
        };
        let (dense, dense_model) = sparse_model(&inputs, &s.dense_retry(), r, &mut t)?;
        let kept_retry = registered(&dense_model) > registered(&model);
        if kept_retry {
            (extracted, model) = (dense, dense_model);
        } else {
            // The first attempt's reports (the seconds keep both attempts' time).
            r.stages = first;
        }
        r.stages.dense_retry = Some(DenseRetry {
            kept_retry,
            ..retry
        });
    }
    let mut model = model?;
    let seconds: &mut StageSeconds = &mut r.summary.seconds;
    let refined = refinement::run(&mut extracted, &mut model, &inputs.images, s)?;
    let (report, unfitted) = refined.map_or((None, Default::default()), |r| {
        (Some(r.report), r.unfitted_wide)
    });
    // Observations closer than the widest refinement patch may share image noise.
    let correlation_radius_px = report.as_ref().map_or(0.0, |r| r.widest_patch_px);
    r.stages.refinement = report;
    let features = extracted.features;
    let mut block = Block::new(model, &features, s)?;
    r.stages.georegistration = georegistration::run(&mut block, &inputs, s)?;
    let refined = final_adjustment::RefinedObservations {
        unfitted: &unfitted,
        correlation_radius_px,
    };
    r.stages.final_adjustment =
        final_adjustment::run(&mut block, &features, &inputs.camera, refined, s);
    seconds.adjustment = lap(&mut t);
    r.summary.georegistered = r.stages.georegistration.is_some();
    r.summary.registered = block.images.len();
    r.summary.points = block.points.len();
    export::run(&block, &features, &inputs.image_names(), out)
}
