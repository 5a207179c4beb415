//! Stage 5: incremental mapping from the verified pairs; the largest model goes on.

use super::verification::PairGeometries;
use crate::features::FeatureSet;
use crate::mapper::{MapperOptions, MapperReport, Model, reconstruct};
use crate::settings::Settings;
use geometry::Camera;

pub fn run(
    camera: &Camera,
    features: &[FeatureSet],
    geometries: &PairGeometries,
    s: &Settings,
) -> (Result<Model, String>, MapperReport) {
    let (fx, fy) = camera.focal();
    let f0 = 0.5 * (fx + fy);
    let options = MapperOptions {
        seed: s.mapper.seed ^ s.seed,
        focal_prior: (s.focal_prior_fraction > 0.0).then_some((f0, s.focal_prior_fraction * f0)),
        ..s.mapper.clone()
    };
    // The mapper refines the settings' camera model in its global adjustments.
    let mapper_camera = match super::block::widen_camera(camera, &s.camera_model) {
        Ok(c) => c,
        Err(e) => return (Err(e), MapperReport::default()),
    };
    let (models, report) = reconstruct(features, geometries, &mapper_camera, &options);
    let model = models
        .into_iter()
        .next()
        .ok_or_else(|| report.reason.clone().unwrap_or_else(|| "no model".into()));
    (model, report)
}
