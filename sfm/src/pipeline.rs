//! The whole pipeline on a dataset folder, reading only what a user has: `images/`, the nominal
//! camera (`priors/cameras.txt`), GNSS priors (`priors/gnss.csv`) and the surveyed coordinates
//! and image observations of the *control* GCPs (`gcp/gcps.csv` surveyed columns,
//! `gcp/observations.csv`). It never opens `gt/`, never reads the true GCP columns and never
//! uses check points.
//!
//! Stages (timed in `run.json`): features (SIFT per image, parallel), matching (pairs by GNSS
//! proximity when priors exist, else all pairs), verification (two-view geometry per pair),
//! mapping (incremental), adjustment (the track refinement; georegistration: a Sim3 from the
//! GNSS priors, or without them from the control GCPs, Umeyama inside RANSAC; then bundle
//! adjustment with GNSS and control-point priors, the camera-model choice, the final filter).
//! The output is a COLMAP model in the world frame when georegistered.

use crate::bundle::{BundleOptions, IntrinsicsMode, Observation, Problem, bundle_adjust};
use crate::features::FeatureSet;
use crate::features::sift::{SiftOptions, extract};
use crate::image::GrayImage;
use crate::mapper::{MapperOptions, MapperReport, reconstruct};
use crate::matching::{MatchOptions, PairSelection, match_pairs, select_pairs};
use crate::two_view::{TwoViewOptions, estimate};
use geometry::{
    Camera, CameraId, CameraModel, DVec2, DVec3, Image, ImageId, Point2D, Point3D, Point3DId,
    Reconstruction, Sim3, TrackElement,
};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    pub matching: MatchOptions,
    /// Nearest neighbours by GNSS prior; 0 matches all pairs.
    pub spatial_neighbors: usize,
    pub two_view: TwoViewOptions,
    pub mapper: MapperOptions,
    /// Least-squares refinement of the mapped tracks' observations before the final adjustment.
    pub refine: crate::refine::RefineOptions,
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
    /// After the shared camera's final passes (and its model's choice), give every image a
    /// camera of its own, started from the shared one with the same focal prior, and adjust
    /// again: COLMAP's `single_camera = false`, for images whose intrinsics may differ (a
    /// zoom lens, several cameras). For one fixed camera it only adds unknowns.
    pub per_image_intrinsics: bool,
    /// The final adjustment's function tolerance. The robust loss is minimised by
    /// reweighting, which converges linearly: near the optimum each Gauss-Newton step gains
    /// 1e-5 to 1e-4 of the cost. 1e-6 ran uas-seed ci's first final pass 44 iterations for
    /// 0.1 % of cost, with the same camera centres, check points and reprojection errors on
    /// every ci scene and on uas-seed standard as 1e-4.
    pub final_function_tolerance: f64,
    pub gnss_sigma_m: f64,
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
    /// Sigma of the prior on the focal length in the final adjustment, as a fraction of the
    /// nominal focal length (a lens is within a few percent of its label); 0 = no prior.
    pub focal_prior_fraction: f64,
    pub use_gcps: bool,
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
            matching: MatchOptions::default(),
            spatial_neighbors: 12,
            two_view: TwoViewOptions::default(),
            mapper: MapperOptions::default(),
            refine: Default::default(),
            final_intrinsics: IntrinsicsMode::All,
            camera_model: "OPENCV".into(),
            final_function_tolerance: 1e-4,
            choose_camera_model: true,
            camera_model_tolerance_px: 0.1,
            per_image_intrinsics: false,
            gnss_sigma_m: 0.05,
            georegistration_max_error_m: 3.0,
            gcp_sigma_m: 0.01,
            gcp_click_sigma_px: 0.5,
            estimate_observation_sigma: true,
            outlier_sigmas: 5.0,
            focal_prior_fraction: 0.05,
            use_gcps: true,
            seed: 0,
        }
    }
}

/// The presets file, compiled in.
pub const PRESETS_TOML: &str = include_str!("../settings.toml");

impl Settings {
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

#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct StageSeconds {
    pub features: f64,
    pub matching: f64,
    pub verification: f64,
    pub mapping: f64,
    pub adjustment: f64,
    pub total: f64,
}

/// `run.json`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunReport {
    pub method: String,
    pub status: String,
    pub error: Option<String>,
    pub georegistered: bool,
    pub seconds: StageSeconds,
    pub images: usize,
    pub registered: usize,
    pub points: usize,
    pub features_mean: f64,
    pub pairs_matched: usize,
    pub pairs_verified: usize,
    pub pairs_dropped: usize,
    pub mapper: MapperReport,
    /// The track refinement (its seconds are part of the adjustment stage's).
    pub refinement: Option<crate::refine::RefineReport>,
    /// How the model reached the world frame.
    pub georegistration: Option<Georegistration>,
    /// The camera-model choice, on the pass with the estimated sigma (else the first).
    pub camera_model: Option<crate::camera_choice::CameraModelChoice>,
    pub final_rms_px: Option<f64>,
    /// The tie-point observations' sigma the final adjustment weighted them by after its
    /// first pass (px; estimated from that pass's residuals when `estimate_observation_sigma`).
    pub observation_sigma_px: Option<f64>,
    /// The final adjustment in the world frame (iterations, costs, RMS, seconds): the first
    /// pass; one with the estimated sigma; one with the chosen camera model when the choice
    /// changed it; one with a camera per image when asked; one after the final filter when it
    /// dropped anything.
    pub final_adjustment: Vec<crate::bundle::BundleReport>,
    /// Peak resident memory of the process (MiB, Linux `VmHWM`), `None` where unknown.
    pub peak_memory_mib: Option<f64>,
    pub settings: Settings,
}

/// The georegistration in run.json: `gnss` (camera centres to the GNSS priors) or `gcp` (the
/// control GCPs, triangulated, to their surveyed coordinates), and how many pairs agreed.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Georegistration {
    pub source: String,
    pub pairs: usize,
    pub inliers: usize,
}

/// The process's peak resident set (Linux: `VmHWM` in /proc/self/status).
pub fn peak_memory_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// The nominal camera a user knows (`priors/cameras.txt`: PINHOLE from the focal length and
/// pixel pitch of the camera's specification).
pub fn nominal_camera(dir: &Path) -> Result<Camera, String> {
    let path = dir.join("priors/cameras.txt");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        format!(
            "cannot read {}: {e} (the nominal camera a user knows)",
            path.display()
        )
    })?;
    let line = text
        .lines()
        .find(|l| !l.starts_with('#') && !l.trim().is_empty())
        .ok_or_else(|| format!("{}: no camera line", path.display()))?;
    let f: Vec<&str> = line.split_whitespace().collect();
    let model = CameraModel::from_name(f.get(1).copied().unwrap_or(""))
        .ok_or_else(|| format!("{}: unknown camera model", path.display()))?;
    let num = |s: &str| {
        s.parse::<f64>()
            .map_err(|_| format!("{}: bad number {s}", path.display()))
    };
    let params = f[4..]
        .iter()
        .map(|s| num(s))
        .collect::<Result<Vec<_>, _>>()?;
    Camera::new(
        CameraId(1),
        model,
        num(f[2])? as u64,
        num(f[3])? as u64,
        params,
    )
    .map_err(|e| format!("{}: {e}", path.display()))
}

fn read_csv(path: &Path) -> Result<Vec<Vec<String>>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    Ok(text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect())
}

/// An image kept for the track refinement: width, height, 8-bit grey.
type KeptImage = (usize, usize, Vec<u8>);

/// Runs the pipeline on `dataset`, writing the model and `run.json` into `out`.
pub fn run(dataset: &Path, out: &Path, settings: &Settings) -> RunReport {
    let t0 = Instant::now();
    let mut report = RunReport {
        method: "rust".into(),
        status: "failed".into(),
        error: None,
        georegistered: false,
        seconds: StageSeconds::default(),
        images: 0,
        registered: 0,
        points: 0,
        features_mean: 0.0,
        pairs_matched: 0,
        pairs_verified: 0,
        pairs_dropped: 0,
        mapper: MapperReport::default(),
        refinement: None,
        georegistration: None,
        camera_model: None,
        final_rms_px: None,
        observation_sigma_px: None,
        final_adjustment: Vec::new(),
        peak_memory_mib: None,
        settings: settings.clone(),
    };
    if let Err(e) = run_inner(dataset, out, settings, &mut report) {
        report.error = Some(e);
    } else {
        report.status = "ok".into();
    }
    report.seconds.total = t0.elapsed().as_secs_f64();
    report.peak_memory_mib = peak_memory_mib();
    let _ = std::fs::create_dir_all(out);
    let _ = geometry::colmap::write_atomic(
        &out.join("run.json"),
        serde_json::to_string_pretty(&report)
            .expect("serialises")
            .as_bytes(),
    );
    report
}

fn run_inner(
    dataset: &Path,
    out: &Path,
    s: &Settings,
    report: &mut RunReport,
) -> Result<(), String> {
    let mut names: Vec<PathBuf> = std::fs::read_dir(dataset.join("images"))
        .map_err(|e| format!("cannot read {}/images: {e}", dataset.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png" || x == "jpg"))
        .collect();
    names.sort();
    report.images = names.len();
    if names.len() < 2 {
        return Err(format!(
            "{}/images holds fewer than two images",
            dataset.display()
        ));
    }
    let prior = nominal_camera(dataset)?;
    // GNSS priors by image name.
    let gnss_path = dataset.join("priors/gnss.csv");
    let mut gnss: BTreeMap<String, DVec3> = BTreeMap::new();
    if gnss_path.exists() {
        for f in read_csv(&gnss_path)? {
            let v: Vec<f64> = f[1..4].iter().filter_map(|x| x.parse().ok()).collect();
            if v.len() == 3 {
                gnss.insert(f[0].clone(), DVec3::new(v[0], v[1], v[2]));
            }
        }
    }
    let image_names: Vec<String> = names
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().to_string())
        .collect();

    // Features.
    let t = Instant::now();
    let load_gray = |p: &Path| -> Result<GrayImage, String> {
        let img = image::open(p)
            .map_err(|e| format!("cannot read {}: {e}", p.display()))?
            .into_rgb8();
        Ok(GrayImage::from_rgb8(&img))
    };
    // The track refinement reads the images again: from memory (8-bit grey, read while the
    // features are extracted) when they fit in its budget, else from disk, quantised the same
    // way, so the results do not depend on the budget.
    let keep_images = s.refine.enabled && {
        let mut bytes = 0u64;
        for p in &names {
            let (w, h) = image::image_dimensions(p)
                .map_err(|e| format!("cannot read {}: {e}", p.display()))?;
            bytes += w as u64 * h as u64;
        }
        bytes <= s.refine.keep_images_mib * 1024 * 1024
    };
    let (mut features, kept): (Vec<FeatureSet>, Vec<Option<KeptImage>>) = names
        .par_iter()
        .map(|p| -> Result<(FeatureSet, Option<KeptImage>), String> {
            let mut g = load_gray(p)?;
            let kept = keep_images.then(|| (g.width, g.height, g.to_u8()));
            for _ in 0..s.downsample {
                g = g.half();
            }
            let mut f = match s.features {
                FeatureKind::Sift => extract(&g, &s.sift),
                FeatureKind::Orb => crate::features::orb::extract(&g, &s.orb),
            };
            if s.downsample > 0 {
                f.scale_positions((1u32 << s.downsample) as f32);
            }
            Ok((f, kept))
        })
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .unzip();
    report.seconds.features = t.elapsed().as_secs_f64();
    report.features_mean =
        features.iter().map(|f| f.len()).sum::<usize>() as f64 / features.len() as f64;

    // Matching.
    let t = Instant::now();
    let centres: Option<Vec<[f64; 3]>> = (gnss.len() == names.len())
        .then(|| image_names.iter().map(|n| gnss[n].to_array()).collect());
    let selection = match (&centres, s.spatial_neighbors) {
        (Some(_), k) if k > 0 => PairSelection::Spatial {
            neighbors: k,
            max_distance_m: 0.0,
        },
        _ => PairSelection::Exhaustive,
    };
    let pairs = select_pairs(names.len(), &selection, centres.as_deref());
    let matches = match_pairs(&features, &pairs, &s.matching);
    report.pairs_matched = matches.len();
    report.seconds.matching = t.elapsed().as_secs_f64();

    // Verification.
    let t = Instant::now();
    let geometries: Vec<(usize, usize, crate::two_view::TwoViewGeometry)> = matches
        .par_iter()
        .map(|(i, j, m)| {
            let g = estimate(
                &prior,
                &features[*i].keypoints,
                &prior,
                &features[*j].keypoints,
                m,
                &s.two_view,
                (*i * 100_003 + *j) as u64 ^ s.seed.wrapping_mul(0x2545_f491_4f6c_dd1d),
            );
            (*i, *j, g)
        })
        .collect();
    report.pairs_verified = geometries
        .iter()
        .filter(|g| g.2.config != crate::two_view::Configuration::Degenerate)
        .count();
    report.pairs_dropped = geometries.len() - report.pairs_verified;
    report.seconds.verification = t.elapsed().as_secs_f64();

    // Mapping.
    let t = Instant::now();
    let (fx, fy) = prior.focal();
    let f0 = 0.5 * (fx + fy);
    let mapper_options = MapperOptions {
        seed: s.mapper.seed ^ s.seed,
        focal_prior: (s.focal_prior_fraction > 0.0).then_some((f0, s.focal_prior_fraction * f0)),
        ..s.mapper.clone()
    };
    // The mapper refines the settings' camera model in its global adjustments.
    let mapper_camera = widen_camera(&prior, &s.camera_model)?;
    let (models, mreport) = reconstruct(&features, &geometries, &mapper_camera, &mapper_options);
    report.mapper = mreport.clone();
    report.seconds.mapping = t.elapsed().as_secs_f64();
    let Some(model) = models.into_iter().next() else {
        return Err(mreport.reason.unwrap_or_else(|| "no model".into()));
    };

    // Track refinement, georegistration and the final adjustment.
    let t = Instant::now();
    if s.refine.enabled {
        let mut keypoints: Vec<Vec<crate::features::Keypoint>> = features
            .iter_mut()
            .map(|f| std::mem::take(&mut f.keypoints))
            .collect();
        let tracks: Vec<Vec<(usize, usize)>> =
            model.points.iter().map(|m| m.track.clone()).collect();
        let refined = crate::refine::refine_tracks(
            &mut keypoints,
            &tracks,
            &|i| match &kept[i] {
                Some((w, h, data)) => Ok(GrayImage::from_u8(*w, *h, data)),
                None => {
                    let g = load_gray(&names[i])?;
                    Ok(GrayImage::from_u8(g.width, g.height, &g.to_u8()))
                }
            },
            &s.refine,
        );
        for (f, k) in features.iter_mut().zip(keypoints) {
            f.keypoints = k;
        }
        report.refinement = Some(refined?);
    }
    let mut camera = model.camera.clone();
    if camera.model != CameraModel::from_name(&s.camera_model).unwrap_or(camera.model) {
        camera = widen_camera(&camera, &s.camera_model)?;
    }
    let images: Vec<usize> = model.poses.keys().copied().collect();
    let index: BTreeMap<usize, usize> = images.iter().enumerate().map(|(a, b)| (*b, a)).collect();
    let mut p = Problem {
        cameras: vec![camera],
        poses: images.iter().map(|i| model.poses[i]).collect(),
        pose_camera: vec![0; images.len()],
        points: model.points.iter().map(|m| m.xyz).collect(),
        fixed_poses: vec![false; images.len()],
        ..Default::default()
    };
    for (pi, m) in model.points.iter().enumerate() {
        for &(i, k) in &m.track {
            let kp = &features[i].keypoints[k];
            p.observations.push(Observation {
                image: index[&i],
                point: pi,
                xy: DVec2::new(kp.x as f64, kp.y as f64),
            });
        }
    }
    let with_priors: Vec<(usize, DVec3)> = images
        .iter()
        .filter_map(|i| gnss.get(&image_names[*i]).map(|c| (index[i], *c)))
        .collect();
    // The world frame: a Sim3 from the model's camera centres to the GNSS priors, else from
    // the control GCPs triangulated in the model to their surveyed coordinates; Umeyama inside
    // RANSAC either way (a GNSS fix gone wrong gets no prior).
    let control = if s.use_gcps {
        control_gcps(dataset, &image_names, &index)?
    } else {
        Vec::new()
    };
    let ransac = |pairs: &[(DVec3, DVec3)]| {
        crate::estimators::ransac::lo_ransac::<crate::estimators::sim3::Sim3Estimator>(
            pairs,
            &crate::estimators::ransac::RansacOptions {
                max_error_px: s.georegistration_max_error_m,
                seed: s.seed ^ 0x5133,
                ..Default::default()
            },
        )
    };
    let mut georegistered = false;
    if with_priors.len() >= 3 {
        let pairs: Vec<(DVec3, DVec3)> = with_priors
            .iter()
            .map(|(a, c)| (p.poses[*a].camera_center(), *c))
            .collect();
        let rep = ransac(&pairs);
        let sim = rep.model.filter(|_| rep.num_inliers >= 3).ok_or_else(|| {
            format!(
                "the GNSS priors are degenerate (collinear or coincident) or fewer than 3 agree \
                 with the model within georegistration_max_error_m = {} m",
                s.georegistration_max_error_m
            )
        })?;
        apply_sim3(&mut p, &sim);
        for ((a, c), inlier) in with_priors.iter().zip(&rep.inliers) {
            if *inlier {
                p.position_priors.insert(*a, (*c, s.gnss_sigma_m));
            }
        }
        report.georegistration = Some(Georegistration {
            source: "gnss".into(),
            pairs: pairs.len(),
            inliers: rep.num_inliers,
        });
        georegistered = true;
    } else {
        let pairs: Vec<(DVec3, DVec3)> = control
            .iter()
            .filter_map(|(surveyed, mine)| {
                let views: Vec<crate::triangulation::View> = mine
                    .iter()
                    .map(|&(a, xy)| crate::triangulation::View {
                        camera: &p.cameras[0],
                        cam_from_world: &p.poses[a],
                        xy,
                    })
                    .collect();
                crate::triangulation::triangulate_dlt(&views).map(|x| (x, *surveyed))
            })
            .collect();
        if pairs.len() >= 3 {
            let rep = ransac(&pairs);
            if let Some(sim) = rep.model.filter(|_| rep.num_inliers >= 3) {
                apply_sim3(&mut p, &sim);
                report.georegistration = Some(Georegistration {
                    source: "gcp".into(),
                    pairs: pairs.len(),
                    inliers: rep.num_inliers,
                });
                georegistered = true;
            }
        }
    }
    if georegistered {
        add_control_points(&mut p, &control, s.gcp_sigma_m, s.gcp_click_sigma_px);
    } else {
        // No world frame: hold the first pose and the scale.
        p.fixed_poses[0] = true;
        p.fixed_translation = Some((1.min(images.len() - 1), 0));
    }
    if s.focal_prior_fraction > 0.0 {
        let (fx, fy) = prior.focal();
        let f0 = 0.5 * (fx + fy);
        p.focal_priors.insert(0, (f0, s.focal_prior_fraction * f0));
    }
    let mut final_options = BundleOptions {
        intrinsics: s.final_intrinsics,
        max_iterations: 50,
        function_tolerance: s.final_function_tolerance,
        ..s.mapper.bundle.clone()
    };
    if s.refine.enabled {
        // The refined observations moved: the points first, cameras held.
        crate::bundle::adjust_points(&mut p, &final_options, 5);
    }
    let mut br = bundle_adjust(&mut p, &final_options);
    report.final_adjustment.push(br.clone());
    let mut model = model;
    // The final filter's bound: COLMAP's fixed one, or tighter at the images' own precision.
    let mut max_error_px = s.mapper.filter_max_error_px;
    if s.estimate_observation_sigma {
        let intrinsics = crate::bundle::refined_params(&p.cameras[0], final_options.intrinsics);
        if let Some((sigma, _)) = crate::bundle::residual_sigma_px(&p, intrinsics.len()) {
            // Quantised 8-bit images of noise-free scenes still leave 0.02-0.03 px.
            let sigma = sigma.max(0.01);
            // The robust loss keeps its scale in pixels.
            let old = final_options.observation_sigma_px;
            final_options.loss = final_options.loss.scaled(old / sigma);
            final_options.observation_sigma_px = sigma;
            report.observation_sigma_px = Some(sigma);
            max_error_px = max_error_px.min(s.outlier_sigmas * sigma);
            // Blunders out at the images' own precision before the camera model is judged
            // on the residuals.
            filter_final(
                &mut p,
                &mut model.points,
                &features,
                &index,
                max_error_px,
                s.mapper.triangulation.min_angle_deg,
            );
            br = bundle_adjust(&mut p, &final_options);
            report.final_adjustment.push(br.clone());
        }
    }
    if s.choose_camera_model
        && let Some(choice) = crate::camera_choice::choose(
            &p,
            &br,
            final_options.intrinsics,
            s.camera_model_tolerance_px,
            final_options.observation_sigma_px,
        )
    {
        if choice.chosen != choice.fitted {
            let model = CameraModel::from_name(&choice.chosen).expect("a model of the chain");
            p.cameras[0] = crate::camera_choice::convert(&p.cameras[0], model);
            br = bundle_adjust(&mut p, &final_options);
            report.final_adjustment.push(br.clone());
        }
        report.camera_model = Some(choice);
    }
    if s.per_image_intrinsics {
        let shared = p.cameras[0].clone();
        p.cameras = (0..images.len())
            .map(|a| Camera {
                id: CameraId(a as u32 + 1),
                ..shared.clone()
            })
            .collect();
        p.pose_camera = (0..images.len()).collect();
        if let Some(prior) = p.focal_priors.get(&0).copied() {
            p.focal_priors = (0..images.len()).map(|a| (a, prior)).collect();
        }
        br = bundle_adjust(&mut p, &final_options);
        report.final_adjustment.push(br.clone());
    }
    // As COLMAP ends: drop what the refined cameras reproject badly and points whose rays
    // became too parallel (far, unstable points), then adjust once more without them.
    let dropped = filter_final(
        &mut p,
        &mut model.points,
        &features,
        &index,
        max_error_px,
        s.mapper.triangulation.min_angle_deg,
    );
    if dropped > 0 {
        br = bundle_adjust(&mut p, &final_options);
        report.final_adjustment.push(br.clone());
    }
    report.final_rms_px = Some(br.final_rms_px);
    report.seconds.adjustment = t.elapsed().as_secs_f64();
    report.georegistered = georegistered;
    report.registered = images.len();
    report.points = model.points.len();

    // The COLMAP model (points only from the features, not the GCPs).
    let mut rec = Reconstruction::default();
    for c in &p.cameras {
        rec.cameras.insert(c.id, c.clone());
    }
    let mut points2d: BTreeMap<usize, Vec<Point2D>> = BTreeMap::new();
    for (pi, m) in model.points.iter().enumerate() {
        let mut track = Vec::new();
        let mut error_sum = 0.0;
        for &(i, k) in &m.track {
            let kp = &features[i].keypoints[k];
            let list = points2d.entry(i).or_default();
            track.push(TrackElement {
                image_id: ImageId(i as u32 + 1),
                point2d_idx: list.len() as u32,
            });
            let xy = DVec2::new(kp.x as f64, kp.y as f64);
            let a = index[&i];
            error_sum += p.cameras[p.pose_camera[a]]
                .img_from_cam(p.poses[a].transform_point(p.points[pi]))
                .map_or(0.0, |q| (q - xy).length());
            list.push(Point2D {
                xy,
                point3d_id: Some(Point3DId(pi as u64 + 1)),
            });
        }
        let error = error_sum / m.track.len().max(1) as f64;
        rec.points3d.insert(
            Point3DId(pi as u64 + 1),
            Point3D {
                xyz: p.points[pi],
                color: [128; 3],
                error,
                track,
            },
        );
    }
    for (a, i) in images.iter().enumerate() {
        let id = ImageId(*i as u32 + 1);
        rec.images.insert(
            id,
            Image {
                id,
                camera_id: p.cameras[p.pose_camera[a]].id,
                name: image_names[*i].clone(),
                cam_from_world: p.poses[a],
                points2d: points2d.remove(i).unwrap_or_default(),
            },
        );
    }
    rec.write_text(out)
        .map_err(|e| format!("cannot write the model into {}: {e}", out.display()))?;
    Ok(())
}

/// The same camera in a model with more distortion terms (zeros).
/// The final filter: in `points` (the model's, which are `p.points[..points.len()]`; GCPs follow
/// them in `p`), drops observations reprojecting worse than `max_error_px` with the adjusted
/// cameras, then points left with fewer than two, or whose widest pair of rays is under
/// `min_angle_deg`. `p` is rebuilt to match (GCP points, observations, priors and sigmas kept,
/// renumbered).
/// Returns how many observations were dropped (those of dropped points included).
fn filter_final(
    p: &mut Problem,
    points: &mut Vec<crate::mapper::MapPoint>,
    features: &[FeatureSet],
    index: &BTreeMap<usize, usize>,
    max_error_px: f64,
    min_angle_deg: f64,
) -> usize {
    let n_model = points.len();
    let before: usize = points.iter().map(|m| m.track.len()).sum();
    let mut kept_points = Vec::with_capacity(n_model);
    let mut new_xyz = Vec::with_capacity(p.points.len());
    for (pi, mut m) in std::mem::take(points).into_iter().enumerate() {
        let x = p.points[pi];
        m.track.retain(|&(i, k)| {
            let kp = &features[i].keypoints[k];
            let a = index[&i];
            p.cameras[p.pose_camera[a]]
                .img_from_cam(p.poses[a].transform_point(x))
                .is_some_and(|q| {
                    (q - DVec2::new(kp.x as f64, kp.y as f64)).length() <= max_error_px
                })
        });
        if m.track.len() < 2 {
            continue;
        }
        let rays: Vec<DVec3> = m
            .track
            .iter()
            .map(|&(i, _)| (x - p.poses[index[&i]].camera_center()).normalize())
            .collect();
        let min_cos = rays
            .iter()
            .enumerate()
            .flat_map(|(a, r)| rays[a + 1..].iter().map(move |q| r.dot(*q)))
            .fold(1.0f64, f64::min);
        if min_cos.clamp(-1.0, 1.0).acos().to_degrees() < min_angle_deg {
            continue;
        }
        m.xyz = x;
        new_xyz.push(x);
        kept_points.push(m);
    }
    let after: usize = kept_points.iter().map(|m| m.track.len()).sum();
    // Rebuild the problem: model points first, then the GCP points renumbered.
    let gcp_base = kept_points.len();
    let mut observations = Vec::with_capacity(after + p.observations.len());
    for (pi, m) in kept_points.iter().enumerate() {
        for &(i, k) in &m.track {
            let kp = &features[i].keypoints[k];
            observations.push(Observation {
                image: index[&i],
                point: pi,
                xy: DVec2::new(kp.x as f64, kp.y as f64),
            });
        }
    }
    for o in &p.observations {
        if o.point >= n_model {
            observations.push(Observation {
                point: o.point - n_model + gcp_base,
                ..*o
            });
        }
    }
    new_xyz.extend_from_slice(&p.points[n_model..]);
    // Everything keyed by GCP point follows its point.
    fn renumber<V>(m: &mut BTreeMap<usize, V>, from: usize, to: usize) {
        *m = std::mem::take(m)
            .into_iter()
            .map(|(k, v)| (k - from + to, v))
            .collect();
    }
    renumber(&mut p.point_priors, n_model, gcp_base);
    renumber(&mut p.point_sigma_px, n_model, gcp_base);
    p.points = new_xyz;
    p.observations = observations;
    *points = kept_points;
    before - after
}

/// `c` as another model: the same focal length(s) and principal point, zero distortion (the
/// start of a self-calibration).
pub fn widen_camera(c: &Camera, model: &str) -> Result<Camera, String> {
    let m = CameraModel::from_name(model).ok_or_else(|| format!("unknown camera model {model}"))?;
    let (fx, fy) = c.focal();
    let pp = c.principal_point();
    let mut params = match m.param_names()[0] {
        "f" => vec![0.5 * (fx + fy)],
        _ => vec![fx, fy],
    };
    params.extend([pp.x, pp.y]);
    params.resize(m.num_params(), 0.0);
    Camera::new(c.id, m, c.width, c.height, params)
}

fn apply_sim3(p: &mut Problem, s: &Sim3) {
    for pose in p.poses.iter_mut() {
        *pose = s.transform_pose(pose);
    }
    for x in p.points.iter_mut() {
        *x = s.transform_point(*x);
    }
}

/// A control GCP: surveyed coordinates and (problem image, clicked pixel) observations.
type ControlGcp = (DVec3, Vec<(usize, DVec2)>);

/// The control GCPs (surveyed coordinates only, never the true columns) with their image
/// observations in the registered images (`index`: image -> problem image).
fn control_gcps(
    dataset: &Path,
    names: &[String],
    index: &BTreeMap<usize, usize>,
) -> Result<Vec<ControlGcp>, String> {
    let gcp_path = dataset.join("gcp/gcps.csv");
    if !gcp_path.exists() {
        return Ok(Vec::new());
    }
    let by_name: BTreeMap<&str, usize> = names
        .iter()
        .enumerate()
        .map(|(i, n)| (n.as_str(), i))
        .collect();
    let obs = read_csv(&dataset.join("gcp/observations.csv"))?;
    let mut out = Vec::new();
    for f in read_csv(&gcp_path)? {
        // id, x, y, z (truth: never read), surveyed x, y, z, role.
        if f.len() != 8 || f[7] != "control" {
            continue;
        }
        let v: Vec<f64> = f[4..7].iter().filter_map(|x| x.parse().ok()).collect();
        if v.len() != 3 {
            continue;
        }
        let mine: Vec<(usize, DVec2)> = obs
            .iter()
            .filter(|o| o.len() == 4 && o[1] == f[0])
            .filter_map(|o| {
                let img = *by_name.get(o[0].as_str())?;
                let a = *index.get(&img)?;
                Some((a, DVec2::new(o[2].parse().ok()?, o[3].parse().ok()?)))
            })
            .collect();
        if !mine.is_empty() {
            out.push((DVec3::new(v[0], v[1], v[2]), mine));
        }
    }
    Ok(out)
}

/// Control GCPs as points with priors at their surveyed coordinates (sigma m), observed where
/// the dataset says they were clicked.
fn add_control_points(p: &mut Problem, control: &[ControlGcp], sigma: f64, click_sigma_px: f64) {
    for (surveyed, mine) in control {
        let pi = p.points.len();
        p.points.push(*surveyed);
        p.point_priors.insert(pi, (*surveyed, sigma));
        p.point_sigma_px.insert(pi, click_sigma_px);
        for &(a, xy) in mine {
            p.observations.push(Observation {
                image: a,
                point: pi,
                xy,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The final filter renumbers the GCP points behind the model points it keeps: their
    /// priors and their own observation sigma must follow them.
    #[test]
    fn the_final_filter_keeps_each_gcps_prior_and_sigma_on_it() {
        let mut p = crate::bundle::synthetic_problem();
        let n = p.points.len();
        // Model points 0..n as tracks of their exact observations; point 0's observation in
        // one image is 10 px off, so it is dropped along with its track if that leaves < 2.
        let mut features: Vec<FeatureSet> = (0..p.poses.len())
            .map(|_| FeatureSet {
                keypoints: Vec::new(),
                descriptor_len: 0,
                float_descriptors: Vec::new(),
                binary_descriptors: Vec::new(),
            })
            .collect();
        let mut points: Vec<crate::mapper::MapPoint> = (0..n)
            .map(|i| crate::mapper::MapPoint {
                xyz: p.points[i],
                track: Vec::new(),
            })
            .collect();
        for o in &p.observations {
            let f = &mut features[o.image];
            points[o.point].track.push((o.image, f.keypoints.len()));
            let off = if o.point == 0 { 10.0 } else { 0.0 };
            f.keypoints.push(crate::features::Keypoint {
                x: (o.xy.x + off) as f32,
                y: o.xy.y as f32,
                scale: 1.0,
                orientation: 0.0,
                response: 1.0,
            });
        }
        // A GCP after the model points.
        let gcp = p.points[1] + DVec3::new(0.0, 0.0, 0.01);
        p.points.push(gcp);
        p.point_priors.insert(n, (gcp, 0.01));
        p.point_sigma_px.insert(n, 0.5);
        let index: BTreeMap<usize, usize> = (0..p.poses.len()).map(|i| (i, i)).collect();
        // Points seen twice or more stay, but point 0.
        let kept = points.iter().skip(1).filter(|m| m.track.len() >= 2).count();
        let dropped = filter_final(&mut p, &mut points, &features, &index, 4.0, 0.0);
        assert!(dropped > 0);
        assert_eq!(points.len(), kept);
        assert_eq!(p.points.len(), kept + 1);
        assert_eq!(p.point_priors.keys().copied().collect::<Vec<_>>(), [kept]);
        assert_eq!(p.point_sigma_px.keys().copied().collect::<Vec<_>>(), [kept]);
        assert_eq!(p.points[kept], gcp);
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
