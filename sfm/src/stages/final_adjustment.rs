//! Stage 8: the final adjustment in the world frame, in passes: the points alone (the
//! refined observations moved), the whole block; the tie points re-weighted by the sigma
//! their residuals show and the blunders beyond it dropped; the GNSS priors likewise, until
//! their sigma settles (variance component estimation); the camera model chosen (and the
//! block adjusted with it if it changed); optionally a camera per image; as COLMAP ends, the
//! final filter and one more pass; last, the points estimated again, cameras held, without the
//! observations the refinement's wide pass could not fit.

use super::block::Block;
use super::gnss_accuracy::{self, GnssAccuracy};
use crate::bundle::{BundleOptions, BundleReport, GnssShift, Observation, Problem, bundle_adjust};
use crate::camera_choice::CameraModelChoice;
use crate::features::FeatureSet;
use crate::settings::Settings;
use geometry::{Camera, CameraId, CameraModel, DVec2, DVec3};
use std::collections::{BTreeMap, BTreeSet};

#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FinalAdjustmentReport {
    /// The camera-model choice, on the pass with the estimated sigma (else the first).
    pub camera_model: Option<CameraModelChoice>,
    pub final_rms_px: Option<f64>,
    /// The tie-point observations' sigma the final adjustment weighted them by after its
    /// first pass (px; estimated from that pass's residuals when `estimate_observation_sigma`).
    pub observation_sigma_px: Option<f64>,
    /// The GNSS priors' sigma: stated, estimated per pass, used; priors kept and dropped.
    pub gnss: Option<GnssAccuracy>,
    /// Every pass (iterations, costs, RMS, seconds): the first; one with the estimated sigma;
    /// one per re-weighting of the GNSS priors;
    /// one with the chosen camera model when the choice changed it; one with a camera per
    /// image when asked; one after the final filter when it dropped anything.
    pub passes: Vec<BundleReport>,
    /// The model points the final filters dropped, by reason, over every filter pass.
    pub points_filtered: PointFilterReport,
    /// Observations kept for the cameras but taken out of the points they observe
    /// (`Settings::points_from_fitted_observations`; the exported tracks do not list them), and
    /// the points that left the cloud for want of two fitted observations.
    pub observations_out_of_points: usize,
    pub points_without_two_fitted: usize,
}

/// Model points dropped by the final filters.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct PointFilterReport {
    /// Left with fewer than two observations within the reprojection bound.
    pub reprojection: usize,
    /// Left with two when the reprojection bound dropped its others (`drop_two_view_remnants`).
    pub two_view_remnant: usize,
    /// Whose widest pair of rays is under the triangulation angle.
    pub angle: usize,
    /// Whose depth their neighbours in the images contradict (`depth_outliers`).
    pub depth: usize,
    /// Whose error ellipsoid is longer than `max_uncertainty_ratio` times its width.
    pub uncertainty: usize,
}

/// The final filter's bounds.
#[derive(Debug, Clone, Copy)]
struct FilterBounds {
    max_error_px: f64,
    min_angle_deg: f64,
    depth_fence_sigmas: f64,
    max_uncertainty_ratio: f64,
    drop_two_view_remnants: bool,
}

impl FilterBounds {
    /// No bound: the filter only drops the points left with fewer than two observations and
    /// rebuilds the problem's observations from the tracks.
    const NONE: FilterBounds = FilterBounds {
        max_error_px: f64::INFINITY,
        min_angle_deg: 0.0,
        depth_fence_sigmas: 0.0,
        max_uncertainty_ratio: 0.0,
        drop_two_view_remnants: false,
    };
}

/// The passes' shared state: the options (re-weighted as the sigma is estimated) and the
/// final filter's bound.
struct Passes<'a> {
    block: &'a mut Block,
    features: &'a [FeatureSet],
    options: BundleOptions,
    bounds: FilterBounds,
    report: FinalAdjustmentReport,
}

/// What the refinement stage tells the final adjustment about the observations.
pub struct RefinedObservations<'a> {
    /// Detected observations the wide pass could not fit: kept for the cameras, not the points.
    pub unfitted: &'a BTreeSet<(usize, usize)>,
    /// Observations of an image closer than this (px) may share image noise (0: none do).
    pub correlation_radius_px: f64,
}

pub fn run(
    block: &mut Block,
    features: &[FeatureSet],
    nominal: &Camera,
    refined: RefinedObservations,
    s: &Settings,
) -> FinalAdjustmentReport {
    let unfitted = refined.unfitted;
    if s.focal_prior_fraction > 0.0 {
        let (fx, fy) = nominal.focal();
        let f0 = 0.5 * (fx + fy);
        block
            .problem
            .focal_priors
            .insert(0, (f0, s.focal_prior_fraction * f0));
    }
    if s.estimate_gnss_shift {
        block.problem.gnss_shift = gnss_shift_for(&block.problem);
    }
    let options = BundleOptions {
        intrinsics: s.final_intrinsics,
        max_iterations: 50,
        function_tolerance: s.final_function_tolerance,
        ..s.mapper.bundle.clone()
    };
    if s.refine.enabled {
        // The refined observations moved: the points first, cameras held.
        crate::bundle::adjust_points(&mut block.problem, &options, 5);
    }
    let mut passes = Passes {
        block,
        features,
        options,
        bounds: FilterBounds {
            // COLMAP's fixed bound, or tighter at the images' own precision once estimated.
            max_error_px: s.mapper.filter_max_error_px,
            min_angle_deg: s.mapper.triangulation.min_angle_deg,
            depth_fence_sigmas: s.depth_outlier_sigmas,
            max_uncertainty_ratio: s.max_uncertainty_ratio,
            drop_two_view_remnants: s.drop_two_view_remnants,
        },
        report: FinalAdjustmentReport::default(),
    };
    let mut br = passes.adjust();
    if s.estimate_observation_sigma
        && let Some(b) = passes.reweight(s.outlier_sigmas)
    {
        br = b;
    }
    for _ in 0..MAX_GNSS_REWEIGHTS {
        match passes.reweight_gnss(s) {
            Some(b) => br = b,
            None => break,
        }
    }
    if let (Some(g), Some(shift)) = (&mut passes.block.gnss, passes.block.problem.gnss_shift) {
        g.shift_m = Some(shift.shift_m.to_array());
    }
    passes.report.gnss = passes.block.gnss.clone();
    if s.choose_camera_model {
        let tolerance_px = s.camera_model_tolerance_px;
        let radius_px = refined.correlation_radius_px;
        passes.choose_camera_model(br, (tolerance_px, radius_px), s.simpler_camera_models);
    }
    if s.per_image_intrinsics {
        passes.camera_per_image();
    }
    // As COLMAP ends: drop what the refined cameras reproject badly and points whose rays
    // became too parallel (far, unstable points), then adjust once more without them.
    if passes.filter() > 0 {
        passes.adjust();
    }
    if s.points_from_fitted_observations && !unfitted.is_empty() {
        passes.points_without(unfitted);
    }
    // The model's own RMS: after the points left their unfitted observations, not the last
    // pass's.
    passes.report.final_rms_px = Some(crate::bundle::rms_px(
        &passes.block.problem,
        &passes.options,
    ));
    passes.report
}

/// The focal length's prior sigma (a fraction of it) once the data accept the nominal one: held
/// to 0.001 % (0.4 mm of ground at 40 m), a prior rather than a fixed parameter so that every
/// camera model keeps its other terms free.
const NOMINAL_FOCAL_HOLD: f64 = 1e-5;

/// The GNSS shift to adjust: where at least one control point holds the block's position
/// (the fixes' relative positions still give its scale and orientation), starting at zero with
/// the fixes' median sigma as its prior. `None` without control points (the fixes are then the
/// datum, and their common error is not observable) or with fewer than three fixes.
fn gnss_shift_for(p: &Problem) -> Option<GnssShift> {
    if p.point_priors.is_empty() || p.position_priors.len() < 3 {
        return None;
    }
    Some(GnssShift {
        shift_m: DVec3::ZERO,
        prior_sigma_m: median_prior_sigma(p),
    })
}

/// The GNSS priors' median sigma per axis (east, north, up); there must be priors.
fn median_prior_sigma(p: &Problem) -> DVec3 {
    let sigmas = p.position_priors.values().map(|q| q.sigma_m.to_array());
    DVec3::from_array(gnss_accuracy::median_sigma(sigmas).expect("GNSS priors"))
}

/// GNSS re-weightings at most: variance components settle in two or three.
const MAX_GNSS_REWEIGHTS: usize = 3;

/// A re-weighting that changes no sigma by more than this fraction (and drops no prior) ends
/// them.
const GNSS_SIGMA_SETTLED: f64 = 0.2;

impl Passes<'_> {
    /// The GNSS priors weighted by the larger of their stated sigma and the one their residuals
    /// now show, those beyond `outlier_sigmas` dropped, and a pass; `None` once the sigma has
    /// settled (or with too few priors to estimate it).
    fn reweight_gnss(&mut self, s: &Settings) -> Option<BundleReport> {
        let b = &mut *self.block;
        let p = &mut b.problem;
        let shift = p.shift_m();
        let residuals: Vec<DVec3> = p
            .position_priors
            .iter()
            .map(|(a, prior)| p.poses[*a].camera_center() + shift - prior.centre)
            .collect();
        // Without control points the priors hold the datum: a Sim3's 7 unknowns fit them.
        let absorbed = if p.point_priors.is_empty() { 7 } else { 0 };
        let estimated = gnss_accuracy::estimate(&residuals, absorbed)?;
        let control: Vec<f64> = p.point_priors.values().map(|(_, sigma)| *sigma).collect();
        let floor = gnss_accuracy::floor_m(s.gnss_min_sigma_m, &control, residuals.len());
        let mut changed = false;
        for (a, prior) in p.position_priors.iter_mut() {
            let sigma = gnss_accuracy::axes(gnss_accuracy::used(
                b.stated_gnss_sigma.get(a).copied(),
                Some(estimated),
                floor,
            ));
            let rel = ((sigma - prior.sigma_m) / prior.sigma_m)
                .abs()
                .max_element();
            changed |= rel > GNSS_SIGMA_SETTLED;
            prior.sigma_m = sigma;
        }
        let before = p.position_priors.len();
        let poses = &p.poses;
        p.position_priors.retain(|a, prior| {
            prior.whitened(poses[*a].camera_center() + shift).length() <= s.outlier_sigmas
        });
        if p.gnss_shift.is_some() && !p.position_priors.is_empty() {
            let sigma = median_prior_sigma(p);
            if let Some(g) = p.gnss_shift.as_mut() {
                g.prior_sigma_m = sigma;
            }
        }
        let dropped = before - p.position_priors.len();
        let g = b.gnss.get_or_insert_with(GnssAccuracy::default);
        g.estimated_sigma_m.push(estimated);
        g.used_sigma_m = gnss_accuracy::median_sigma(
            p.position_priors
                .values()
                .map(|q| [q.sigma_m.x, q.sigma_m.z]),
        );
        g.priors = p.position_priors.len();
        g.dropped += dropped;
        (changed || dropped > 0).then(|| self.adjust())
    }

    fn adjust(&mut self) -> BundleReport {
        let br = bundle_adjust(&mut self.block.problem, &self.options);
        self.report.passes.push(br.clone());
        br
    }

    fn filter(&mut self) -> usize {
        let b = &mut *self.block;
        filter_final(
            &mut b.problem,
            &mut b.points,
            self.features,
            &b.index,
            self.bounds,
            &mut self.report.points_filtered,
        )
    }

    /// The points estimated again, cameras held, without the observations `unfitted` names
    /// (image, keypoint), which stay in the solved cameras; points left with fewer than two
    /// leave the cloud, and the final filter runs on the re-estimated rest.
    fn points_without(&mut self, unfitted: &BTreeSet<(usize, usize)>) {
        let b = &mut *self.block;
        let before: usize = b.points.iter().map(|m| m.track.len()).sum();
        let mut lone = 0;
        for m in &mut b.points {
            m.track.retain(|o| !unfitted.contains(o));
            lone += usize::from(m.track.len() < 2);
        }
        let after: usize = b.points.iter().map(|m| m.track.len()).sum();
        self.report.observations_out_of_points = before - after;
        self.report.points_without_two_fitted = lone;
        // The problem's observations rebuilt from the tracks with no bound (only the lone
        // points go), so that the points are re-estimated before any bound judges them.
        let b = &mut *self.block;
        let mut lone_report = PointFilterReport::default();
        filter_final(
            &mut b.problem,
            &mut b.points,
            self.features,
            &b.index,
            FilterBounds::NONE,
            &mut lone_report,
        );
        debug_assert_eq!(lone_report.reprojection, lone);
        crate::bundle::adjust_points(&mut b.problem, &self.options, 5);
        self.filter();
    }

    /// The tie points weighted by the sigma their residuals show, the blunders beyond
    /// `outlier_sigmas` of it dropped before the camera model is judged, and a pass.
    fn reweight(&mut self, outlier_sigmas: f64) -> Option<BundleReport> {
        let p = &self.block.problem;
        let intrinsics = crate::bundle::refined_params(&p.cameras[0], self.options.intrinsics);
        let (sigma, _) = crate::bundle::residual_sigma_px(p, intrinsics.len())?;
        // Quantised 8-bit images of noise-free scenes still leave 0.02-0.03 px.
        let sigma = sigma.max(0.01);
        // The robust loss keeps its scale in pixels.
        let old = self.options.observation_sigma_px;
        self.options.loss = self.options.loss.scaled(old / sigma);
        self.options.observation_sigma_px = sigma;
        self.report.observation_sigma_px = Some(sigma);
        self.bounds.max_error_px = self.bounds.max_error_px.min(outlier_sigmas * sigma);
        self.filter();
        Some(self.adjust())
    }

    /// The simplest camera model the data do not reject (`camera_choice`); a pass with it
    /// when it differs from the fitted one.
    /// `(tolerance_px, correlation_radius_px)` as `camera_choice::choose` takes them.
    fn choose_camera_model(
        &mut self,
        br: BundleReport,
        (tolerance_px, correlation_radius_px): (f64, f64),
        simpler: bool,
    ) -> BundleReport {
        let Some(choice) = crate::camera_choice::choose(
            &self.block.problem,
            &br,
            self.options.intrinsics,
            (tolerance_px, self.options.observation_sigma_px),
            correlation_radius_px,
            simpler,
        ) else {
            return br;
        };
        let mut br = br;
        if choice.chosen != choice.fitted || choice.nominal_focal {
            let model = CameraModel::from_name(&choice.chosen).expect("a model of the chain");
            let p = &mut self.block.problem;
            p.cameras[0] = crate::camera_choice::convert(&p.cameras[0], model);
            // Every focal parameter at the prior's centre, the nominal (what was tested).
            if choice.nominal_focal
                && let Some(&(f0, _)) = p.focal_priors.get(&0)
            {
                let cam = &mut p.cameras[0];
                for (k, name) in cam.model.param_names().iter().enumerate() {
                    if name.starts_with('f') {
                        cam.params[k] = f0;
                    }
                }
                p.focal_priors.insert(0, (f0, NOMINAL_FOCAL_HOLD * f0));
            }
            br = self.adjust();
        }
        self.report.camera_model = Some(choice);
        br
    }

    /// A camera per image, started from the shared one with its focal prior (held at the
    /// nominal where the shared camera's data accepted it), and a pass.
    fn camera_per_image(&mut self) -> BundleReport {
        let n = self.block.images.len();
        let p = &mut self.block.problem;
        let shared = p.cameras[0].clone();
        p.cameras = (0..n)
            .map(|a| Camera {
                id: CameraId(a as u32 + 1),
                ..shared.clone()
            })
            .collect();
        p.pose_camera = (0..n).collect();
        if let Some(prior) = p.focal_priors.get(&0).copied() {
            p.focal_priors = (0..n).map(|a| (a, prior)).collect();
        }
        self.adjust()
    }
}

/// The final filter: in `points` (the model's, which are `p.points[..points.len()]`; GCPs follow
/// them in `p`), drops observations reprojecting worse than `max_error_px` with the adjusted
/// cameras, then points left with fewer than two (or, with `drop_two_view_remnants`, with two
/// of three or more), whose widest pair of rays is under
/// `min_angle_deg`, or whose reconstruction uncertainty exceeds `max_uncertainty_ratio`
/// (0: no such test). `p` is rebuilt to match (GCP points, observations, priors and sigmas kept,
/// renumbered).
/// Returns how many observations were dropped (those of dropped points included).
fn filter_final(
    p: &mut Problem,
    points: &mut Vec<crate::mapper::MapPoint>,
    features: &[FeatureSet],
    index: &BTreeMap<usize, usize>,
    bounds: FilterBounds,
    report: &mut PointFilterReport,
) -> usize {
    let FilterBounds {
        max_error_px,
        min_angle_deg,
        depth_fence_sigmas,
        max_uncertainty_ratio,
        drop_two_view_remnants,
    } = bounds;
    let n_model = points.len();
    let before: usize = points.iter().map(|m| m.track.len()).sum();
    let depth_outlier = if depth_fence_sigmas > 0.0 {
        super::depth_outliers::depth_outliers(p, points, features, index, depth_fence_sigmas)
    } else {
        vec![false; n_model]
    };
    let mut kept_points = Vec::with_capacity(n_model);
    let mut new_xyz = Vec::with_capacity(p.points.len());
    for (pi, mut m) in std::mem::take(points).into_iter().enumerate() {
        let x = p.points[pi];
        if depth_outlier[pi] {
            report.depth += 1;
            continue;
        }
        let observed = m.track.len();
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
            report.reprojection += 1;
            continue;
        }
        // Its other views disagree, and two rays always meet up to their epipolar error: the
        // two left cannot show whether they are a mismatch.
        if drop_two_view_remnants && m.track.len() == 2 && observed > 2 {
            report.two_view_remnant += 1;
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
            report.angle += 1;
            continue;
        }
        if max_uncertainty_ratio > 0.0
            && uncertainty_ratio(p, index, &m.track, x).is_none_or(|r| r > max_uncertainty_ratio)
        {
            report.uncertainty += 1;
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

/// Metashape's reconstruction uncertainty of the point `x` seen by `track`: the ratio of the
/// longest to the shortest axis of its error ellipsoid under equal image noise, from the normal
/// matrix of its projections (`None` where it is singular or a projection fails).
fn uncertainty_ratio(
    p: &Problem,
    index: &BTreeMap<usize, usize>,
    track: &[(usize, usize)],
    x: DVec3,
) -> Option<f64> {
    let mut n = nalgebra::Matrix3::<f64>::zeros();
    for &(i, _) in track {
        let a = index[&i];
        let pose = &p.poses[a];
        let proj = p.cameras[p.pose_camera[a]].project_with_jacobians(pose.transform_point(x))?;
        for row in proj.d_xy_d_point {
            // d(xy)/d(world point) = d(xy)/d(camera point) R.
            let g = pose.rotation.inverse() * row;
            let g = nalgebra::Vector3::new(g.x, g.y, g.z);
            n += g * g.transpose();
        }
    }
    let e = n.symmetric_eigenvalues();
    let (lo, hi) = (e.min(), e.max());
    (lo > hi * 1e-12).then(|| (hi / lo).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` images' feature sets without keypoints, for tests to fill.
    fn no_features(n: usize) -> Vec<FeatureSet> {
        (0..n)
            .map(|_| FeatureSet {
                keypoints: Vec::new(),
                descriptor_len: 0,
                float_descriptors: Vec::new(),
                binary_descriptors: Vec::new(),
            })
            .collect()
    }

    /// Features and model points for `p.points`: point k observed at its exact projection in
    /// each image of `views[k]`, moved by the given offset (px) along x.
    fn tracks_seen(
        p: &Problem,
        views: &[&[(usize, f64)]],
    ) -> (Vec<FeatureSet>, Vec<crate::mapper::MapPoint>) {
        let mut features = no_features(p.poses.len());
        let mut points = Vec::new();
        for (&x, track_views) in p.points.iter().zip(views) {
            let mut track = Vec::new();
            for &(i, off) in *track_views {
                let xy = p.cameras[0]
                    .img_from_cam(p.poses[i].transform_point(x))
                    .expect("in front of the camera");
                track.push((i, features[i].keypoints.len()));
                features[i].keypoints.push(crate::features::Keypoint {
                    x: (xy.x + off) as f32,
                    y: xy.y as f32,
                    scale: 1.0,
                    orientation: 0.0,
                    response: 1.0,
                });
            }
            points.push(crate::mapper::MapPoint { xyz: x, track });
        }
        (features, points)
    }

    /// A block of `p` with every image registered under its own index.
    fn every_image_registered(p: Problem, points: Vec<crate::mapper::MapPoint>) -> Block {
        Block {
            index: (0..p.poses.len()).map(|i| (i, i)).collect(),
            images: (0..p.poses.len()).collect(),
            problem: p,
            points,
            stated_gnss_sigma: BTreeMap::new(),
            gnss: None,
        }
    }

    /// The passes over `block` at the default bundle options and `bounds`.
    fn test_passes<'a>(
        block: &'a mut Block,
        features: &'a [FeatureSet],
        bounds: FilterBounds,
    ) -> Passes<'a> {
        Passes {
            block,
            features,
            options: BundleOptions::default(),
            bounds,
            report: FinalAdjustmentReport::default(),
        }
    }

    /// The final filter renumbers the GCP points behind the model points it keeps: their
    /// priors and their own observation sigma must follow them.
    #[test]
    fn the_final_filter_keeps_each_gcps_prior_and_sigma_on_it() {
        let mut p = crate::bundle::synthetic_problem();
        let n = p.points.len();
        // Model points 0..n as tracks of their exact observations; point 0's observation in
        // one image is 10 px off, so it is dropped along with its track if that leaves < 2.
        let mut features = no_features(p.poses.len());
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
        let mut report = PointFilterReport::default();
        let dropped = filter_final(
            &mut p,
            &mut points,
            &features,
            &index,
            FilterBounds {
                max_error_px: 4.0,
                min_angle_deg: 0.0,
                depth_fence_sigmas: 0.0,
                max_uncertainty_ratio: 0.0,
                drop_two_view_remnants: true,
            },
            &mut report,
        );
        assert_eq!(
            (
                report.reprojection,
                report.angle,
                report.depth,
                report.uncertainty
            ),
            (n - kept, 0, 0, 0)
        );
        assert!(dropped > 0);
        assert_eq!(points.len(), kept);
        assert_eq!(p.points.len(), kept + 1);
        assert_eq!(p.point_priors.keys().copied().collect::<Vec<_>>(), [kept]);
        assert_eq!(p.point_sigma_px.keys().copied().collect::<Vec<_>>(), [kept]);
        assert_eq!(p.points[kept], gcp);
    }

    /// A point two rays a few degrees apart fix only across them is dropped; the same pair of
    /// images fixes a point at the block's own depth, and all eight images one 50 m down.
    #[test]
    fn points_fixed_along_their_rays_only_are_dropped() {
        let mut p = crate::bundle::synthetic_problem();
        // Cameras 0 and 1 are 4 m apart at 20 m over the ground: 11 degrees on the ground
        // (a ratio near 10), 2.9 degrees 80 m down (near 40).
        let ground = DVec3::new(2.0, 1.0, 0.0);
        let deep = DVec3::new(2.0, 1.0, -60.0);
        let seen_by_all = DVec3::new(2.0, 1.0, -30.0);
        p.points = vec![ground, deep, seen_by_all];
        let all: Vec<(usize, f64)> = (0..8).map(|i| (i, 0.0)).collect();
        let (features, mut points) =
            tracks_seen(&p, &[&[(0, 0.0), (1, 0.0)], &[(0, 0.0), (1, 0.0)], &all]);
        p.observations.clear();
        let index: BTreeMap<usize, usize> = (0..p.poses.len()).map(|i| (i, i)).collect();
        let ratio = |k: usize| uncertainty_ratio(&p, &index, &points[k].track, p.points[k]);
        let (near, far, many) = (ratio(0).unwrap(), ratio(1).unwrap(), ratio(2).unwrap());
        assert!(
            near < 15.0 && far > 30.0 && many < 15.0,
            "{near} {far} {many}"
        );
        let mut report = PointFilterReport::default();
        filter_final(
            &mut p,
            &mut points,
            &features,
            &index,
            FilterBounds {
                max_error_px: 4.0,
                min_angle_deg: 0.0,
                depth_fence_sigmas: 0.0,
                max_uncertainty_ratio: 15.0,
                drop_two_view_remnants: true,
            },
            &mut report,
        );
        assert_eq!(report.uncertainty, 1, "{report:?}");
        assert_eq!(p.points, vec![ground, seen_by_all]);
    }

    /// The observations named unfitted leave their points, not the cameras: a point keeps its
    /// fitted views and is estimated from them again, one left with a single fitted view
    /// leaves the cloud, and the poses do not move.
    #[test]
    fn unfitted_observations_are_taken_out_of_the_points_and_not_the_cameras() {
        let mut p = crate::bundle::synthetic_problem();
        let x = DVec3::new(2.0, 1.0, -30.0);
        p.points = vec![x, DVec3::new(1.0, 2.0, -25.0)];
        p.observations.clear();
        // Point 0: three exact views and one 2 px off; point 1: one exact view, one 2 px off.
        let views: [&[(usize, f64)]; 2] = [
            &[(0, 0.0), (1, 0.0), (2, 0.0), (3, 2.0)],
            &[(4, 0.0), (5, 2.0)],
        ];
        let (features, points) = tracks_seen(&p, &views);
        // Where the off view pulled point 0.
        p.points[0] = x + DVec3::new(0.03, -0.02, 0.05);
        let unfitted: BTreeSet<(usize, usize)> = [points[0].track[3], points[1].track[1]].into();
        let poses = p.poses.clone();
        let mut block = every_image_registered(p, points);
        let mut passes = test_passes(
            &mut block,
            &features,
            FilterBounds {
                max_error_px: 4.0,
                min_angle_deg: 0.0,
                depth_fence_sigmas: 0.0,
                max_uncertainty_ratio: 0.0,
                drop_two_view_remnants: true,
            },
        );
        passes.points_without(&unfitted);
        assert_eq!(passes.report.observations_out_of_points, 2);
        assert_eq!(passes.report.points_without_two_fitted, 1);
        assert_eq!(passes.report.points_filtered.reprojection, 0);
        assert_eq!(block.points.len(), 1);
        assert_eq!(block.points[0].track.len(), 3);
        let moved = (block.points[0].xyz - x).length();
        assert!(
            moved < 1e-4,
            "point 0 is {moved} m from its fitted views' point"
        );
        assert_eq!(block.problem.poses, poses);
        assert_eq!(block.problem.observations.len(), 3);
    }

    /// The bound judges a point where its fitted views put it, not where the unfitted one
    /// pulled it: a fitted view beyond the bound only at the pulled position stays.
    #[test]
    fn the_bound_judges_points_after_they_leave_their_unfitted_views() {
        let mut p = crate::bundle::synthetic_problem();
        let x = DVec3::new(2.0, 1.0, -30.0);
        p.points = vec![x];
        p.observations.clear();
        let views: [&[(usize, f64)]; 1] = [&[(0, 0.0), (1, 0.0), (2, 0.0), (3, 6.0)]];
        let (features, points) = tracks_seen(&p, &views);
        let pulled = x + DVec3::new(0.05, -0.03, 0.08);
        // The largest error of a fitted view at the pulled position; the bound is half of it.
        let worst_px = points[0].track[..3]
            .iter()
            .map(|&(i, k)| {
                let kp = &features[i].keypoints[k];
                let q = p.cameras[0]
                    .img_from_cam(p.poses[i].transform_point(pulled))
                    .expect("in front");
                (q - DVec2::new(kp.x as f64, kp.y as f64)).length()
            })
            .fold(0.0, f64::max);
        assert!(
            worst_px > 0.2,
            "the pull moves a fitted view by {worst_px} px only"
        );
        p.points[0] = pulled;
        let unfitted: BTreeSet<(usize, usize)> = [points[0].track[3]].into();
        let mut block = every_image_registered(p, points);
        let mut passes = test_passes(
            &mut block,
            &features,
            FilterBounds {
                max_error_px: 0.5 * worst_px,
                ..FilterBounds::NONE
            },
        );
        passes.points_without(&unfitted);
        assert_eq!(passes.report.points_filtered, PointFilterReport::default());
        assert_eq!(block.points.len(), 1);
        assert_eq!(block.points[0].track.len(), 3);
        assert!((block.points[0].xyz - x).length() < 1e-4);
    }

    /// A point whose third and fourth observations the reprojection bound drops is dropped
    /// with `drop_two_view_remnants`, and kept without it; a two-view point that loses
    /// nothing and a four-view one left with three stay either way.
    #[test]
    fn two_view_remnants_of_longer_tracks_are_dropped() {
        let run = |drop_two_view_remnants: bool| {
            let mut p = crate::bundle::synthetic_problem();
            let x = DVec3::new(2.0, 1.0, -30.0);
            p.points = vec![x; 3];
            p.observations.clear();
            // Point 0: four views, two 10 px off; point 1: two exact views; point 2: four
            // views, one 10 px off.
            let views: [&[(usize, f64)]; 3] = [
                &[(0, 0.0), (1, 0.0), (2, 10.0), (3, 10.0)],
                &[(4, 0.0), (5, 0.0)],
                &[(0, 0.0), (1, 0.0), (2, 0.0), (3, 10.0)],
            ];
            let (features, mut points) = tracks_seen(&p, &views);
            let index: BTreeMap<usize, usize> = (0..p.poses.len()).map(|i| (i, i)).collect();
            let mut report = PointFilterReport::default();
            filter_final(
                &mut p,
                &mut points,
                &features,
                &index,
                FilterBounds {
                    max_error_px: 4.0,
                    min_angle_deg: 0.0,
                    depth_fence_sigmas: 0.0,
                    max_uncertainty_ratio: 0.0,
                    drop_two_view_remnants,
                },
                &mut report,
            );
            let lengths: Vec<usize> = points.iter().map(|m| m.track.len()).collect();
            (report.two_view_remnant, lengths)
        };
        assert_eq!(run(true), (1, vec![2, 3]));
        assert_eq!(run(false), (0, vec![2, 2, 3]));
    }
}
