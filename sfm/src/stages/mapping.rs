//! Stage 5: incremental mapping from the verified pairs, its global adjustments holding the
//! GNSS fixes; the largest model goes on.

use super::verification::PairGeometries;
use crate::features::FeatureSet;
use crate::mapper::{MapperGnss, MapperOptions, MapperReport, Model, reconstruct};
use crate::settings::Settings;
use dataset::Inputs;

pub fn run(
    inputs: &Inputs,
    features: &[FeatureSet],
    geometries: &PairGeometries,
    s: &Settings,
) -> (Result<Model, String>, MapperReport) {
    let camera = &inputs.camera;
    let (fx, fy) = camera.focal();
    let f0 = 0.5 * (fx + fy);
    let options = MapperOptions {
        seed: s.mapper.seed ^ s.seed,
        focal_prior: (s.focal_prior_fraction > 0.0).then_some((f0, s.focal_prior_fraction * f0)),
        gnss: gnss_fixes(inputs, s),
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

/// The images' GNSS fixes by image index, weighted as the georegistration weights them first.
fn gnss_fixes(inputs: &Inputs, s: &Settings) -> MapperGnss {
    let by_name: std::collections::BTreeMap<&str, &dataset::GnssPrior> =
        inputs.gnss.iter().map(|g| (g.image.as_str(), g)).collect();
    MapperGnss {
        fixes: (inputs.images.iter().enumerate())
            .filter_map(|(i, im)| {
                let g = by_name.get(im.name.as_str())?;
                Some((i, (g.xyz, g.stated_sigma_m())))
            })
            .collect(),
        initial_sigma_m: s.gnss_initial_sigma_m,
        min_sigma_m: s.gnss_min_sigma_m,
        min_max_error_m: s.georegistration_max_error_m,
    }
}
