//! Every setting of a run of the pipeline, and the presets (`sfm/settings.toml`): partial
//! overrides deep-merged over the defaults.

use crate::bundle::IntrinsicsMode;
use crate::features::sift::SiftOptions;
use crate::mapper::MapperOptions;
use crate::matching::MatchOptions;
use crate::two_view::TwoViewOptions;

/// Every setting of a run; presets are data (`sfm/settings.toml`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Settings {
    /// Feature family: SIFT or ORB.
    pub features: FeatureKind,
    pub sift: SiftOptions,
    pub orb: crate::features::orb::OrbOptions,
    /// Halve the images this many times before extracting (positions are scaled back).
    pub downsample: u32,
    /// Then shrink them to at most this many pixels on the longer side (COLMAP's
    /// `SiftExtraction.max_image_size`; 0: no bound). Sensors this large are sharper than
    /// their lens and noisier per pixel than the texture: their finest scale holds mostly
    /// unrepeatable extrema, which crowd out the rest of the per-image feature cap. The
    /// refinement still fits the tracks in the full-size images.
    pub max_image_size: usize,
    pub matching: MatchOptions,
    /// Nearest neighbours by GNSS prior; 0 matches all pairs.
    pub spatial_neighbors: usize,
    /// Guided matching (guided.rs): the strongest features first, then every feature along
    /// the epipolar lines of their geometry.
    pub guided: crate::guided::GuidedOptions,
    pub two_view: TwoViewOptions,
    pub mapper: MapperOptions,
    /// Least-squares refinement of the mapped tracks' observations before the final adjustment.
    pub refine: crate::refine::RefineOptions,
    /// Short tracks proposed in the images that should see them, for the refinement to confirm.
    pub extend: crate::extend::ExtendOptions,
    /// Camera model refined in the final adjustment (the prior is PINHOLE).
    pub final_intrinsics: IntrinsicsMode,
    /// Model to refine: PINHOLE, SIMPLE_RADIAL, RADIAL or OPENCV.
    pub camera_model: String,
    /// After the final adjustment has fitted `camera_model`, fall back to the simplest model of
    /// the chain OPENCV > RADIAL > SIMPLE_RADIAL > SIMPLE_PINHOLE whose constraints the data
    /// do not reject (`camera_choice`), and adjust again with it.
    pub choose_camera_model: bool,
    /// ... also taking a simpler model when what it drops moves the observations by less than
    /// this (px RMS; `camera_choice` says why).
    pub camera_model_tolerance_px: f64,
    /// The choice tests the simpler models of the chain; false keeps `camera_model` and tests
    /// only the nominal focal length (the truth ceiling, which fits the true lens model).
    pub simpler_camera_models: bool,
    /// After the shared camera's final passes (and its model's choice), give every image a
    /// camera of its own, started from the shared one with the same focal prior, and adjust
    /// again: COLMAP's `single_camera = false`, for images whose intrinsics may differ (a
    /// zoom lens, several cameras). For one fixed camera it only adds unknowns.
    pub per_image_intrinsics: bool,
    /// The final adjustment's function tolerance, looser than the mapper's: the robust loss is
    /// minimised by reweighting, which converges linearly, so a tighter bound only adds
    /// iterations that leave the camera centres, check points and reprojection errors as they are.
    pub final_function_tolerance: f64,
    /// The best a GNSS receiver delivers (m, per axis; RTK fixed): the priors' sigma, stated or
    /// estimated from their residuals, never goes below it.
    pub gnss_min_sigma_m: f64,
    /// Adjust one shift shared by every GNSS fix where control points hold the datum, its prior
    /// sigma the fixes' own (`bundle::GnssShift`): a receiver's bias for the flight then moves
    /// the block as a whole instead of bending it.
    pub estimate_gnss_shift: bool,
    /// The GNSS priors' sigma (m) in the final adjustment's first pass where priors/gnss.csv
    /// states none, at least (the georegistration's robust scale of the fixes' residuals
    /// when larger); the later passes weight them by their residuals.
    pub gnss_initial_sigma_m: f64,
    /// A GNSS prior (or a control GCP, without GNSS) farther than this from the model's point
    /// under the georegistration's Sim3 is an outlier (m): it sets no prior. Generous, because
    /// the model is not yet adjusted to the priors and may bend by a metre over a long strip.
    pub georegistration_max_error_m: f64,
    pub gcp_sigma_m: f64,
    /// Sigma of the GCPs' image observations (px): how precisely the targets were clicked
    /// (Metashape's marker projection accuracy, 0.5 px by default there too).
    pub gcp_click_sigma_px: f64,
    /// After the final adjustment's first pass, weight the tie points by the sigma their
    /// residuals show (robust, corrected for the degrees of freedom) instead of the assumed
    /// `mapper.bundle.observation_sigma_px`, and adjust again: the a-posteriori variance factor
    /// of a photogrammetric adjustment. The images are weighted against the GNSS, GCP and
    /// focal-length priors by it; refined features at 0.05 px weighted as 1 px let 3 cm of
    /// GNSS noise bend the block.
    pub estimate_observation_sigma: bool,
    /// With the sigma estimated, the final filter also drops observations farther than this
    /// many sigmas (a 2-D Gaussian's norm passes 5 sigma once in 270 000): blunder detection
    /// at the images' own precision, where COLMAP's fixed 4 px keeps mismatches of 0.5-4 px
    /// when the features are good to 0.05 px.
    pub outlier_sigmas: f64,
    /// The final filter drops points whose log depth is this many robust sigmas off their
    /// neighbours' in most images that see them (0: no depth test).
    pub depth_outlier_sigmas: f64,
    /// The final filter drops points whose error ellipsoid is longer than this many times its
    /// width (Metashape's "reconstruction uncertainty", whose gradual selection is run at
    /// 10-15): two rays a few degrees apart fix a point across them, not along them, and a
    /// mismatch along the epipolar line goes unseen (facade-orbit standard: two-view tracks at
    /// 3.6 degrees 18 m off a facade). 0: no such test.
    pub max_uncertainty_ratio: f64,
    /// The final filter drops a point left with two observations where the reprojection bound
    /// dropped its others: those disagreed, and two views cannot show a mismatch along their
    /// epipolar line (on uas-seed standard a quarter of the final two-view points, and
    /// among the worst of the sparse cloud's tail).
    pub drop_two_view_remnants: bool,
    /// The points are estimated again, cameras held, from their fitted observations alone:
    /// without the detected observations of noise-limited tracks that the refinement's wide
    /// pass could not fit (`crate::refine::Refined::unfitted_wide`), which stay in the camera
    /// solution; a point left with fewer than two leaves the cloud. Each camera holds hundreds
    /// of observations and averages their error out, a point three to eight (on uas-seed
    /// standard those observations were 1.65 px from the truth at the median, the wide fits
    /// 0.45 px): taken out of the adjustment they cost the rotations 15 %, out of the points
    /// they take the cloud's std from 2.99 to 2.51 cm at the same cameras.
    pub points_from_fitted_observations: bool,
    /// Sigma of the prior on the focal length in the final adjustment, as a fraction of the
    /// nominal focal length (a lens is within a few percent of its label); 0 = no prior.
    pub focal_prior_fraction: f64,
    pub use_gcps: bool,
    /// When the mapper leaves more than this fraction of the images unregistered (or finds no
    /// model), features, pairs and mapping run once more with denser features, the images not
    /// halved, the upsampled first octave and at least 8192 features (COLMAP's defaults),
    /// and the model registering more images is kept: faint or noisy texture gives too few
    /// repeatable extrema for the per-image target. 0: never.
    pub escalate_unregistered_fraction: f64,
    /// Seed of every random draw (RANSAC per pair, registration); `bench run --seeds N` varies it.
    pub seed: u64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            features: FeatureKind::Sift,
            sift: SiftOptions::default(),
            orb: Default::default(),
            downsample: 0,
            max_image_size: 3200,
            matching: MatchOptions::default(),
            spatial_neighbors: 12,
            guided: Default::default(),
            two_view: TwoViewOptions::default(),
            mapper: MapperOptions::default(),
            refine: Default::default(),
            extend: Default::default(),
            final_intrinsics: IntrinsicsMode::All,
            camera_model: "OPENCV".into(),
            final_function_tolerance: 1e-4,
            choose_camera_model: true,
            camera_model_tolerance_px: 0.1,
            simpler_camera_models: true,
            per_image_intrinsics: false,
            gnss_min_sigma_m: 0.01,
            estimate_gnss_shift: true,
            gnss_initial_sigma_m: 0.05,
            georegistration_max_error_m: 3.0,
            gcp_sigma_m: 0.01,
            gcp_click_sigma_px: 0.5,
            estimate_observation_sigma: true,
            outlier_sigmas: 5.0,
            depth_outlier_sigmas: 5.0,
            max_uncertainty_ratio: 15.0,
            drop_two_view_remnants: true,
            points_from_fitted_observations: true,
            focal_prior_fraction: 0.05,
            use_gcps: true,
            escalate_unregistered_fraction: 0.1,
            seed: 0,
        }
    }
}

/// The presets file, compiled in.
pub const PRESETS_TOML: &str = include_str!("../settings.toml");

/// The features of a dense retry: the upsampled first octave and at least this many.
const DENSE_MAX_FEATURES: usize = 8192;

impl Settings {
    /// The settings of the dense retry (`escalate_unregistered_fraction`), which does not
    /// retry again.
    pub fn dense_retry(&self) -> Settings {
        let mut d = self.clone();
        d.downsample = 0;
        d.sift.first_octave = d.sift.first_octave.min(-1);
        d.sift.max_features = d.sift.max_features.max(DENSE_MAX_FEATURES);
        d.sift.target_features = d.sift.target_features.max(DENSE_MAX_FEATURES);
        d.escalate_unregistered_fraction = 0.0;
        d
    }

    /// The names of the presets in `sfm/settings.toml`.
    pub fn preset_names() -> Vec<String> {
        let t: toml::Table = toml::from_str(PRESETS_TOML).expect("sfm/settings.toml parses");
        t.keys().cloned().collect()
    }

    /// A preset: its overrides deep-merged over the defaults, then parsed (unknown keys and
    /// wrong types are errors naming the preset).
    pub fn preset(name: &str) -> Result<Settings, String> {
        let all: toml::Table =
            toml::from_str(PRESETS_TOML).map_err(|e| format!("sfm/settings.toml: {e}"))?;
        let Some(toml::Value::Table(over)) = all.get(name) else {
            return Err(format!(
                "no settings preset `{name}`; the presets are: {}",
                all.keys().cloned().collect::<Vec<_>>().join(", ")
            ));
        };
        let mut base = toml::Table::try_from(Settings::default()).map_err(|e| e.to_string())?;
        merge(&mut base, over);
        toml::Value::Table(base)
            .try_into()
            .map_err(|e: toml::de::Error| {
                format!("sfm/settings.toml [{name}]: {}", e.to_string().trim())
            })
    }
}

fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureKind {
    Sift,
    Orb,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_dense_retry_upsamples_takes_more_features_and_does_not_retry_again() {
        for name in ["default", "fast", "accurate"] {
            let s = Settings::preset(name).unwrap();
            let d = s.dense_retry();
            assert_eq!((d.sift.first_octave, d.downsample), (-1, 0), "{name}");
            assert!(d.sift.max_features >= 8192 && d.sift.target_features >= 8192);
            assert_eq!(d.escalate_unregistered_fraction, 0.0);
            // Everything after the features is the preset's own.
            assert_eq!((d.refine, d.mapper, d.seed), (s.refine, s.mapper, s.seed));
        }
        assert!(Settings::default().escalate_unregistered_fraction > 0.0);
    }

    #[test]
    fn presets_parse_and_differ_from_the_default() {
        let names = Settings::preset_names();
        for want in [
            "default",
            "fast",
            "accurate",
            "orb",
            "global-ba",
            "no-gcp",
            "pinhole-only",
            "over-parameterised",
            "per-image-intrinsics",
        ] {
            assert!(names.iter().any(|n| n == want), "{want} missing");
        }
        assert_eq!(Settings::preset("default").unwrap(), Settings::default());
        let fast = Settings::preset("fast").unwrap();
        assert_eq!((fast.downsample, fast.sift.max_features), (1, 2048));
        assert_eq!(Settings::preset("orb").unwrap().features, FeatureKind::Orb);
        assert!(!Settings::preset("no-gcp").unwrap().use_gcps);
        assert!(!Settings::default().per_image_intrinsics);
        assert!(
            Settings::preset("per-image-intrinsics")
                .unwrap()
                .per_image_intrinsics
        );
        assert_eq!(Settings::default().mapper.local_ba_images, 6);
        assert_eq!(
            Settings::preset("global-ba")
                .unwrap()
                .mapper
                .local_ba_images,
            0
        );
        let e = Settings::preset("nope").unwrap_err();
        assert!(e.contains("nope") && e.contains("accurate"), "{e}");
    }
}
