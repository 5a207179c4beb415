//! Scores one reconstruction against a dataset's truth, following DESIGN.md's "Scoring".
//!
//! * Alignment: Umeyama Sim3 of the estimated to the true camera centres (all registered
//!   images). Where the method says it georegistered (`run.json`: `"georegistered": true`), the
//!   poses are also scored as they are, in the world frame, under `georegistered`.
//! * Surface, check points and dense cloud are scored in the *scoring frame*: the world frame
//!   for a georegistered reconstruction (what a surveyor would use), the Sim3-aligned frame
//!   otherwise; `surface_frame` says which.
//! * Unregistered images count as infinite centre error in the AUC.
//! * Tolerances for accuracy / completeness / F-score are multiples of the dataset's GSD;
//!   completeness is the area fraction of the mesh faces seen from at least two images (the
//!   renderer's triangle-id buffers, `gt/visibility.json`) within the tolerance of the cloud,
//!   from stratified samples (one per GSD^2, at most `max_completeness_samples`) weighted by
//!   the area each carries.

use crate::cloud_tree::{CloudTree, in_morton_order, into_morton_order};
use crate::distance::MeshDistance;
use crate::precision::{SparsePrecision, sparse_precision};
use crate::truth::{GcpRole, ScoreError, Truth};
use geometry::transform::rotation_angle_deg;
use geometry::{Camera, DVec2, DVec3, ImageId, PlyData, Reconstruction, Rigid3, Sim3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// Centre-error thresholds of the AUC (m), as in the COLMAP/ETH3D pose benchmarks.
pub const AUC_THRESHOLDS_M: [f64; 4] = [0.02, 0.05, 0.2, 0.5];

#[derive(Debug, Clone)]
pub struct ScoreOptions {
    /// Accuracy / completeness / F-score tolerances in GSD multiples.
    pub tolerances_gsd: Vec<f64>,
    /// Signed-error histogram: bins of this width (GSD) over +-`histogram_range_gsd`.
    pub histogram_bin_gsd: f64,
    pub histogram_range_gsd: f64,
    /// A track is consistent when every observation's true surface point is within this many
    /// GSD of their centroid.
    pub track_tolerance_gsd: f64,
    /// Completeness samples per face: one per (spacing x GSD)^2 ...
    pub completeness_spacing_gsd: f64,
    /// ... or fewer, spaced wider, where the seen surface would need more than this many
    /// (`completeness_samples`).
    pub max_completeness_samples: usize,
}

impl Default for ScoreOptions {
    fn default() -> Self {
        ScoreOptions {
            tolerances_gsd: vec![1.0, 2.0, 5.0, 10.0, 20.0],
            histogram_bin_gsd: 0.5,
            histogram_range_gsd: 20.0,
            track_tolerance_gsd: 2.0,
            completeness_spacing_gsd: 1.0,
            max_completeness_samples: 4_000_000,
        }
    }
}

/// A reconstruction folder: COLMAP model, optional `dense.ply`, optional `run.json`.
pub struct Recon {
    pub model: Reconstruction,
    /// `dense.ply`'s points (its normals and colours are not scored).
    pub dense: Option<Vec<DVec3>>,
    pub georegistered: bool,
    pub run: Option<serde_json::Value>,
}

impl Recon {
    pub fn load(dir: &Path) -> Result<Recon, ScoreError> {
        if !dir.is_dir() {
            return Err(ScoreError(format!(
                "{} is not a folder: give the reconstruction folder (a COLMAP model, optional dense.ply and run.json)",
                dir.display()
            )));
        }
        let model = Reconstruction::read(dir).map_err(|e| {
            let invalid = e.message.contains("finite");
            ScoreError(if invalid {
                format!("{e} (the reconstruction is invalid: the method that wrote it failed or the file was damaged)")
            } else {
                e.to_string()
            })
        })?;
        let dense_path = dir.join("dense.ply");
        let dense = if dense_path.exists() {
            // The reader's errors name the file.
            let xyz = PlyData::read_vertices(&dense_path).map_err(|e| ScoreError(e.to_string()))?;
            if let Some(k) = xyz.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
                return Err(ScoreError(format!(
                    "{}: vertex {k} is at {:?}, not a finite position (the method that wrote it failed or the file was damaged)",
                    dense_path.display(),
                    xyz[k]
                )));
            }
            // The same size and alignment: collected in place, not copied.
            Some(xyz.into_iter().map(DVec3::from).collect())
        } else {
            None
        };
        let run_path = dir.join("run.json");
        let run: Option<serde_json::Value> = if run_path.exists() {
            let text = std::fs::read_to_string(&run_path)
                .map_err(|e| ScoreError(format!("cannot read {}: {e}", run_path.display())))?;
            Some(
                serde_json::from_str(&text)
                    .map_err(|e| ScoreError(format!("{}: {e}", run_path.display())))?,
            )
        } else {
            None
        };
        let georegistered = run
            .as_ref()
            .and_then(|r| r["georegistered"].as_bool())
            .unwrap_or(false);
        Ok(Recon {
            model,
            dense,
            georegistered,
            run,
        })
    }
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PoseErrors {
    pub camera_center_rmse_m: Option<f64>,
    pub camera_center_median_m: Option<f64>,
    pub camera_center_rmse_gsd: Option<f64>,
    pub camera_center_median_gsd: Option<f64>,
    pub rotation_error_median_deg: Option<f64>,
    /// AUC of the centre-error CDF up to each threshold (m, as a string key), unregistered
    /// images at infinite error.
    pub auc: BTreeMap<String, f64>,
    pub per_image: Vec<ImageError>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ImageError {
    pub name: String,
    pub center_error_m: f64,
    pub rotation_error_deg: f64,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Alignment {
    pub scale: f64,
    /// w, x, y, z of `true_from_estimated`.
    pub rotation: [f64; 4],
    pub translation_m: [f64; 3],
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct IntrinsicsError {
    pub camera_id: u32,
    pub focal_error_pct: f64,
    pub principal_point_error_px: f64,
    /// RMS over the image of the difference of the two distortion displacement fields
    /// (`x - (f n + c)`, n the undistorted normalised point), px.
    pub distortion_rms_px: f64,
    /// RMS over the image of where the estimated camera puts each true pixel ray, px: all of
    /// focal length, principal point and distortion together.
    pub intrinsics_rms_px: f64,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct DistanceStats {
    pub count: usize,
    pub mean_m: f64,
    pub std_m: f64,
    pub rmse_m: f64,
    pub median_abs_m: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Histogram {
    /// Bin edges (m), `counts.len() + 1` of them.
    pub edges_m: Vec<f64>,
    pub counts: Vec<u64>,
    pub below: u64,
    pub above: u64,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SurfaceScore {
    pub tolerance_gsd: f64,
    pub tolerance_m: f64,
    pub accuracy: f64,
    pub completeness: f64,
    pub f_score: f64,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PointToMesh {
    #[serde(flatten)]
    pub all: DistanceStats,
    pub inside_aoi: Option<DistanceStats>,
    pub outside_aoi: Option<DistanceStats>,
    pub histogram: Histogram,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CloudScore {
    pub points: usize,
    pub point_to_mesh: Option<PointToMesh>,
    pub surface: Vec<SurfaceScore>,
    /// The same inside the area of interest, where the scene has one: accuracy over the cloud's
    /// points inside it, completeness over the reference surface's samples inside it.
    pub surface_inside_aoi: Option<Vec<SurfaceScore>>,
    /// The same outside it.
    pub surface_outside_aoi: Option<Vec<SurfaceScore>>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CheckPoint {
    pub label: String,
    pub role: GcpRole,
    /// Images it was triangulated from (Metashape's "projections").
    pub observations: usize,
    /// Triangulated minus true position (m).
    pub error_m: [f64; 3],
    /// RMS distance of its clicks to the triangulated point's projections (px).
    pub reprojection_px: f64,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CheckPoints {
    pub rmse_x_m: f64,
    pub rmse_y_m: f64,
    pub rmse_z_m: f64,
    pub rmse_m: f64,
    /// ASPRS (2023) RMSE_H: sqrt(RMSE_x^2 + RMSE_y^2).
    pub rmse_horizontal_m: f64,
    /// ASPRS (2023) RMSE_V: RMSE_z.
    pub rmse_vertical_m: f64,
    pub count: usize,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Tracks {
    pub tracks: usize,
    /// Image observations of the model's points (every track's length, summed).
    pub observations: usize,
    /// Tracks whose observations all see one true surface point (within the tolerance);
    /// `None` (not available) for a dataset without true depth maps (`gt/depth/`).
    pub consistent_fraction: Option<f64>,
    pub tolerance_m: f64,
    pub reprojection_error_mean_px: f64,
    pub reprojection_error_median_px: f64,
    pub reprojection_error_p95_px: f64,
}

/// Everything `bench score` reports.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ScoreReport {
    pub images: usize,
    pub registered: usize,
    /// Images of the reconstruction that the dataset does not have (not scored).
    pub unknown_images: usize,
    pub gsd_m: f64,
    pub camera_center_rmse_m: Option<f64>,
    pub camera_center_median_m: Option<f64>,
    pub camera_center_rmse_gsd: Option<f64>,
    pub camera_center_median_gsd: Option<f64>,
    pub rotation_error_median_deg: Option<f64>,
    pub auc: BTreeMap<String, f64>,
    pub alignment: Option<Alignment>,
    /// Poses in the method's own world frame, without re-alignment (georegistered methods).
    pub georegistered: Option<PoseErrors>,
    pub intrinsics: Vec<IntrinsicsError>,
    /// "world" or "sim3-aligned".
    pub surface_frame: String,
    pub points: usize,
    pub point_to_mesh: Option<PointToMesh>,
    pub surface: Vec<SurfaceScore>,
    pub surface_inside_aoi: Option<Vec<SurfaceScore>>,
    pub surface_outside_aoi: Option<Vec<SurfaceScore>>,
    pub dense: Option<CloudScore>,
    /// 3-D RMSE of the check points (never used in the adjustment), triangulated from their
    /// image observations with the estimated cameras.
    pub check_points_rmse_m: Option<f64>,
    pub check_points: Option<CheckPoints>,
    pub control_points: Option<CheckPoints>,
    pub gcp_points: Vec<CheckPoint>,
    pub tracks: Option<Tracks>,
    /// The sparse cloud's signed error by track length against the precision its observations
    /// allow (`crate::precision`).
    pub sparse_precision: Option<SparsePrecision>,
    pub per_image: Vec<ImageError>,
}

/// Signed distances of a scored cloud, for maps and histograms (a dense cloud's points in
/// Morton order, not `dense.ply`'s).
pub struct ScoredCloud {
    pub points: Vec<DVec3>,
    pub signed_distance_m: Vec<f64>,
}

/// The median of `v` (reordered), by selection rather than a sort: a dense cloud's tens of
/// millions of distances take a tenth of the time.
fn median(v: &mut [f64]) -> f64 {
    let n = v.len();
    let (below, upper, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        *upper
    } else {
        let lower = below
            .iter()
            .copied()
            .max_by(f64::total_cmp)
            .expect("n >= 2");
        0.5 * (lower + *upper)
    }
}

pub fn distance_stats(d: &[f64]) -> Option<DistanceStats> {
    stats_of(d.iter().copied())
}

/// [`distance_stats`] of the distances `d` yields, walked once for each statistic: a subset of
/// a dense cloud's distances is not copied, but for the absolute values the median needs.
fn stats_of(d: impl Iterator<Item = f64> + Clone) -> Option<DistanceStats> {
    let mut abs: Vec<f64> = d.clone().map(f64::abs).collect();
    if abs.is_empty() {
        return None;
    }
    let n = abs.len() as f64;
    let mean = d.clone().sum::<f64>() / n;
    let var = d.clone().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    let rmse = (d.map(|x| x * x).sum::<f64>() / n).sqrt();
    Some(DistanceStats {
        count: abs.len(),
        mean_m: mean,
        std_m: var.sqrt(),
        rmse_m: rmse,
        median_abs_m: median(&mut abs),
    })
}

pub fn histogram(d: &[f64], bin_m: f64, range_m: f64) -> Histogram {
    let bins = (2.0 * range_m / bin_m).round().max(1.0) as usize;
    let edges_m: Vec<f64> = (0..=bins).map(|i| -range_m + i as f64 * bin_m).collect();
    let mut counts = vec![0u64; bins];
    let (mut below, mut above) = (0, 0);
    for &x in d {
        if x < -range_m {
            below += 1;
        } else if x >= range_m {
            above += 1;
        } else {
            let i = (((x + range_m) / bin_m).floor() as usize).min(bins - 1);
            counts[i] += 1;
        }
    }
    Histogram {
        edges_m,
        counts,
        below,
        above,
    }
}

/// AUC of the recall-vs-error curve up to `threshold`, normalised to [0, 1]; `errors` may hold
/// `f64::INFINITY` for unregistered images (COLMAP benchmark's pose AUC).
pub fn auc(errors: &[f64], threshold: f64) -> f64 {
    let n = errors.len();
    if n == 0 {
        return 0.0;
    }
    let mut e: Vec<f64> = errors.to_vec();
    e.sort_by(f64::total_cmp);
    let (mut area, mut prev_e, mut prev_r) = (0.0, 0.0, 0.0);
    for (i, &x) in e.iter().enumerate() {
        if x > threshold {
            break;
        }
        area += prev_r * (x - prev_e);
        prev_e = x;
        prev_r = (i + 1) as f64 / n as f64;
    }
    area += prev_r * (threshold - prev_e);
    area / threshold
}

/// Pose errors of estimated poses (already in the truth's frame) against the truth, by name.
fn pose_errors(truth: &Truth, est: &BTreeMap<String, Rigid3>) -> PoseErrors {
    let mut per_image = Vec::new();
    let mut all = Vec::new();
    for im in truth.model.images.values() {
        match est.get(&im.name) {
            Some(p) => {
                let e = (p.camera_center() - im.cam_from_world.camera_center()).length();
                let r = rotation_angle_deg(im.cam_from_world.rotation, p.rotation);
                per_image.push(ImageError {
                    name: im.name.clone(),
                    center_error_m: e,
                    rotation_error_deg: r,
                });
                all.push(e);
            }
            None => all.push(f64::INFINITY),
        }
    }
    let mut c: Vec<f64> = per_image.iter().map(|i| i.center_error_m).collect();
    let mut r: Vec<f64> = per_image.iter().map(|i| i.rotation_error_deg).collect();
    let rmse =
        (!c.is_empty()).then(|| (c.iter().map(|x| x * x).sum::<f64>() / c.len() as f64).sqrt());
    let med = (!c.is_empty()).then(|| median(&mut c));
    PoseErrors {
        camera_center_rmse_m: rmse,
        camera_center_median_m: med,
        camera_center_rmse_gsd: rmse.map(|x| x / truth.gsd_m),
        camera_center_median_gsd: med.map(|x| x / truth.gsd_m),
        rotation_error_median_deg: (!r.is_empty()).then(|| median(&mut r)),
        auc: AUC_THRESHOLDS_M
            .iter()
            .map(|&t| (format!("{t}"), auc(&all, t)))
            .collect(),
        per_image,
    }
}

fn intrinsics_error(truth: &Camera, est: &Camera) -> IntrinsicsError {
    // Compare at the truth's resolution when the method worked on resized images.
    let s = truth.width as f64 / est.width as f64;
    let (tf, _) = truth.focal();
    let (ef, _) = est.focal();
    let focal_error_pct = (ef * s - tf).abs() / tf * 100.0;
    let principal_point_error_px = (est.principal_point() * s - truth.principal_point()).length();
    let (mut d2, mut i2, mut n) = (0.0, 0.0, 0usize);
    let displacement = |c: &Camera, x: DVec2| -> Option<DVec2> {
        let u = c.cam_from_img(x).ok()?;
        let (fx, fy) = c.focal();
        Some(x - (DVec2::new(fx * u.x, fy * u.y) + c.principal_point()))
    };
    for j in 0..24 {
        for i in 0..32 {
            let x = DVec2::new(
                (i as f64 + 0.5) / 32.0 * truth.width as f64,
                (j as f64 + 0.5) / 24.0 * truth.height as f64,
            );
            let (Some(dt), Some(de)) = (displacement(truth, x), displacement(est, x / s)) else {
                continue;
            };
            let Ok(u) = truth.cam_from_img(x) else {
                continue;
            };
            let Some(xe) = est.img_from_cam(u.extend(1.0)) else {
                continue;
            };
            d2 += (de * s - dt).length_squared();
            i2 += (xe * s - x).length_squared();
            n += 1;
        }
    }
    let n = n.max(1) as f64;
    IntrinsicsError {
        camera_id: est.id.0,
        focal_error_pct,
        principal_point_error_px,
        distortion_rms_px: (d2 / n).sqrt(),
        intrinsics_rms_px: (i2 / n).sqrt(),
    }
}

/// Which entries of a per-point (or per-sample) list count: all of them, or those whose AOI
/// flag is the one given.
#[derive(Debug, Clone, Copy)]
pub struct Subset<'a>(pub Option<(&'a [bool], bool)>);

impl Subset<'_> {
    pub const ALL: Subset<'static> = Subset(None);

    fn has(&self, k: usize) -> bool {
        self.0.is_none_or(|(flags, want)| flags[k] == want)
    }
}

/// Points on the reference surface (the mesh faces seen from at least two images), each
/// standing for the area it carries: completeness is the area fraction within a tolerance of
/// the cloud, estimated from these samples.
#[derive(Debug, Clone, Default)]
pub struct SurfaceSamples {
    pub points: Vec<DVec3>,
    pub area_m2: Vec<f64>,
}

impl SurfaceSamples {
    /// The area fraction of the samples (of `subset`) whose distance `d` is within `tol`; 0
    /// for none.
    fn fraction_within(&self, d: &[f64], tol: f64, subset: Subset) -> f64 {
        let (mut hit, mut total) = (0.0, 0.0);
        for (k, (x, a)) in d.iter().zip(&self.area_m2).enumerate() {
            if !subset.has(k) {
                continue;
            }
            total += a;
            if x.abs() <= tol {
                hit += a;
            }
        }
        if total > 0.0 { hit / total } else { 0.0 }
    }
}

/// Stratified samples on the mesh faces seen from at least two images: each face split into
/// k^2 equal sub-triangles, one sample at each one's centroid, with k the face's side over the
/// spacing rounded up, and each sample carrying its share of the face's area (so faces smaller
/// than the spacing do not count more than their area). The spacing is `spacing_m`, or wider
/// where the seen surface would need more than `max_samples` at it: the area fraction is then
/// estimated from fewer, still uniform samples (the stratified estimator's error is far below
/// a per mille at millions), instead of 10^8 of them for a 1 cm GSD flight.
pub fn completeness_samples(truth: &Truth, spacing_m: f64, max_samples: usize) -> SurfaceSamples {
    let mut seen: BTreeMap<u32, u32> = BTreeMap::new();
    for faces in truth.visibility.values() {
        for f in faces.keys() {
            *seen.entry(*f).or_default() += 1;
        }
    }
    let triangles: Vec<([DVec3; 3], f64)> = seen
        .into_iter()
        .filter(|(_, n)| *n >= 2)
        .map(|(f, _)| {
            let [a, b, c] =
                truth.mesh.faces[f as usize].map(|i| DVec3::from(truth.mesh.vertices[i as usize]));
            ([a, b, c], 0.5 * (b - a).cross(c - a).length())
        })
        .collect();
    let area: f64 = triangles.iter().map(|(_, a)| a).sum();
    let spacing_m = spacing_m.max((area / max_samples.max(1) as f64).sqrt());
    let per_face: Vec<(Vec<DVec3>, f64)> = triangles
        .par_iter()
        .map(|&([a, b, c], area)| {
            let k = ((area.sqrt() / spacing_m).ceil() as usize).max(1);
            let mut out = Vec::with_capacity(k * k);
            let kf = k as f64;
            for i in 0..k {
                for j in 0..k - i {
                    // The centroids of the k^2 sub-triangles of a uniform subdivision.
                    let (u, v) = ((i as f64 + 1.0 / 3.0) / kf, (j as f64 + 1.0 / 3.0) / kf);
                    out.push(a + (b - a) * u + (c - a) * v);
                    if i + j + 1 < k {
                        let (u, v) = ((i as f64 + 2.0 / 3.0) / kf, (j as f64 + 2.0 / 3.0) / kf);
                        out.push(a + (b - a) * u + (c - a) * v);
                    }
                }
            }
            (out, area / (k * k) as f64)
        })
        .collect();
    let mut samples = SurfaceSamples::default();
    for (points, share) in per_face {
        samples
            .area_m2
            .extend(std::iter::repeat_n(share, points.len()));
        samples.points.extend(points);
    }
    samples
}

/// Distance from each sample to its nearest cloud point, or infinity where no cloud point is
/// within `max_m` (completeness needs no more: a distance beyond the largest tolerance counts
/// the same at every tolerance; `max_m` not positive and finite bounds nothing). The search
/// runs on the cloud in Morton order (a sorted copy, unless it is sorted already), where the
/// box tree is tight and a sample far from a partial cloud is dismissed at its top boxes.
pub fn nearest_cloud_distance(cloud: &[DVec3], samples: &[DVec3], max_m: f64) -> Vec<f64> {
    let sorted;
    let cloud = if in_morton_order(cloud) {
        cloud
    } else {
        sorted = into_morton_order(cloud.to_vec());
        &sorted
    };
    let bound_m = if max_m.is_finite() && max_m > 0.0 {
        max_m
    } else {
        f64::INFINITY
    };
    let tree = CloudTree::new(cloud);
    samples
        .par_iter()
        .map(|s| tree.nearest_within(*s, bound_m).unwrap_or(f64::INFINITY))
        .collect()
}

/// A cloud's signed distances to the true mesh, their statistics, and accuracy, completeness
/// and F-score against `samples` (`completeness_samples`), overall and in the AOI.
pub fn cloud_score(
    truth: &Truth,
    points: &[DVec3],
    distance: &MeshDistance,
    samples: &SurfaceSamples,
    opts: &ScoreOptions,
) -> (CloudScore, Vec<f64>) {
    let d = distance.signed_distances(points);
    let g = truth.gsd_m;
    // Which points are in the AOI: a flag a point, not the distances copied twice.
    let inside: Option<Vec<bool>> = truth
        .aoi_m
        .map(|_| points.par_iter().map(|p| truth.in_aoi(*p)).collect());
    let subset = |want: bool| {
        let inside = inside.as_deref().expect("an AOI");
        stats_of(
            d.iter()
                .zip(inside)
                .filter(move |(_, i)| **i == want)
                .map(|(x, _)| *x),
        )
    };
    let point_to_mesh = distance_stats(&d).map(|all| PointToMesh {
        all,
        inside_aoi: inside.as_ref().and_then(|_| subset(true)),
        outside_aoi: inside.as_ref().and_then(|_| subset(false)),
        histogram: histogram(&d, opts.histogram_bin_gsd * g, opts.histogram_range_gsd * g),
    });
    let tol = &opts.tolerances_gsd;
    let max_tolerance_m = tol.iter().copied().fold(0.0, f64::max) * g;
    let to_cloud = nearest_cloud_distance(points, &samples.points, max_tolerance_m);
    let scores = |points: Subset, samples_of: Subset| {
        surface_scores(&d, points, samples, &to_cloud, samples_of, tol, g)
    };
    let surface = scores(Subset::ALL, Subset::ALL);
    let sample_inside: Option<Vec<bool>> = inside
        .as_ref()
        .map(|_| samples.points.iter().map(|p| truth.in_aoi(*p)).collect());
    let aoi = |want: bool| {
        let (p, s) = (inside.as_deref()?, sample_inside.as_deref()?);
        Some(scores(Subset(Some((p, want))), Subset(Some((s, want)))))
    };
    let (surface_inside_aoi, surface_outside_aoi) = (aoi(true), aoi(false));
    (
        CloudScore {
            points: points.len(),
            point_to_mesh,
            surface,
            surface_inside_aoi,
            surface_outside_aoi,
        },
        d,
    )
}

/// Accuracy, completeness and F-score at each tolerance (GSD multiples of `gsd_m`), from the
/// distances to the surface `d` of the points of `points` and the distances to the cloud of the
/// surface samples of `samples_of`.
fn surface_scores(
    d: &[f64],
    points: Subset,
    samples: &SurfaceSamples,
    to_cloud: &[f64],
    samples_of: Subset,
    tolerances_gsd: &[f64],
    gsd_m: f64,
) -> Vec<SurfaceScore> {
    let within = |d: &[f64], tol: f64| {
        let (mut hit, mut total) = (0usize, 0usize);
        for (k, x) in d.iter().enumerate() {
            if points.has(k) {
                total += 1;
                hit += usize::from(x.abs() <= tol);
            }
        }
        if total == 0 {
            0.0
        } else {
            hit as f64 / total as f64
        }
    };
    tolerances_gsd
        .iter()
        .map(|&t| {
            let tol = t * gsd_m;
            let accuracy = within(d, tol);
            let completeness = samples.fraction_within(to_cloud, tol, samples_of);
            let f_score = if accuracy + completeness > 0.0 {
                2.0 * accuracy * completeness / (accuracy + completeness)
            } else {
                0.0
            };
            SurfaceScore {
                tolerance_gsd: t,
                tolerance_m: tol,
                accuracy,
                completeness,
                f_score,
            }
        })
        .collect()
}

/// Least-squares intersection of rays (origin, unit direction): the point nearest all of them.
pub fn triangulate_rays(rays: &[(DVec3, DVec3)]) -> Option<DVec3> {
    if rays.len() < 2 {
        return None;
    }
    let mut a = nalgebra::Matrix3::<f64>::zeros();
    let mut b = nalgebra::Vector3::<f64>::zeros();
    for (o, d) in rays {
        let d = nalgebra::Vector3::new(d.x, d.y, d.z);
        let o = nalgebra::Vector3::new(o.x, o.y, o.z);
        let m = nalgebra::Matrix3::identity() - d * d.transpose();
        a += m;
        b += m * o;
    }
    let x = a.lu().solve(&b)?;
    Some(DVec3::new(x.x, x.y, x.z))
}

/// RMSE per axis, 3-D and ASPRS of the points of one role; `None` without any.
pub fn rmse_of(points: &[CheckPoint], role: GcpRole) -> Option<CheckPoints> {
    let e: Vec<[f64; 3]> = points
        .iter()
        .filter(|p| p.role == role)
        .map(|p| p.error_m)
        .collect();
    if e.is_empty() {
        return None;
    }
    let n = e.len() as f64;
    let axis = |k: usize| (e.iter().map(|v| v[k] * v[k]).sum::<f64>() / n).sqrt();
    Some(CheckPoints {
        rmse_x_m: axis(0),
        rmse_y_m: axis(1),
        rmse_z_m: axis(2),
        rmse_m: (axis(0).powi(2) + axis(1).powi(2) + axis(2).powi(2)).sqrt(),
        rmse_horizontal_m: (axis(0).powi(2) + axis(1).powi(2)).sqrt(),
        rmse_vertical_m: axis(2),
        count: e.len(),
    })
}

/// Scores `recon` against `truth`. `distance` is the truth mesh prepared once (it is reused
/// across reconstructions of one dataset). Returns the report and the scored cloud: the dense
/// one where `recon` has one (its points moved into the scoring frame where they are, not
/// copied: a dense cloud is the largest thing scoring holds), else the sparse points.
pub fn score(
    truth: &Truth,
    mut recon: Recon,
    distance: &MeshDistance,
    opts: &ScoreOptions,
) -> Result<(ScoreReport, ScoredCloud), ScoreError> {
    let dense_points = recon.dense.take();
    let recon = &recon;
    let true_by_name: BTreeMap<&str, &geometry::Image> = truth
        .model
        .images
        .values()
        .map(|i| (i.name.as_str(), i))
        .collect();
    let registered: Vec<&geometry::Image> = recon
        .model
        .images
        .values()
        .filter(|i| true_by_name.contains_key(i.name.as_str()))
        .collect();
    let unknown_images = recon.model.images.len() - registered.len();
    if registered.is_empty() && unknown_images > 0 {
        let first = recon
            .model
            .images
            .values()
            .next()
            .map_or("", |i| i.name.as_str());
        return Err(ScoreError(format!(
            "the reconstruction's images.txt: none of its {unknown_images} images (e.g. `{first}`) is an image of the dataset {}; score a reconstruction of this dataset",
            truth.dir.display()
        )));
    }
    let src: Vec<DVec3> = registered
        .iter()
        .map(|i| i.cam_from_world.camera_center())
        .collect();
    let dst: Vec<DVec3> = registered
        .iter()
        .map(|i| true_by_name[i.name.as_str()].cam_from_world.camera_center())
        .collect();
    let sim = Sim3::umeyama(&src, &dst);
    let aligned: BTreeMap<String, Rigid3> = match &sim {
        Some(s) => registered
            .iter()
            .map(|i| (i.name.clone(), s.transform_pose(&i.cam_from_world)))
            .collect(),
        None => BTreeMap::new(),
    };
    let poses = pose_errors(truth, &aligned);
    let as_is: BTreeMap<String, Rigid3> = registered
        .iter()
        .map(|i| (i.name.clone(), i.cam_from_world))
        .collect();
    let georegistered = recon.georegistered.then(|| pose_errors(truth, &as_is));

    // The scoring frame for points and check points.
    let to_frame = if recon.georegistered {
        Some(Sim3::IDENTITY)
    } else {
        sim
    };
    let intrinsics = recon
        .model
        .cameras
        .values()
        .filter_map(|c| {
            let im = registered.iter().find(|i| i.camera_id == c.id)?;
            let t = &truth.model.cameras[&true_by_name[im.name.as_str()].camera_id];
            Some(intrinsics_error(t, c))
        })
        .collect();
    let (sparse, sparse_score, sparse_d, dense) =
        clouds(truth, recon, dense_points, distance, opts, &to_frame);
    let (dense, dense_cloud) = match dense {
        Some((score, cloud)) => (Some(score), Some(cloud)),
        None => (None, None),
    };
    let gcp_points = to_frame
        .as_ref()
        .map_or_else(Vec::new, |f| gcp_points(truth, recon, f, &true_by_name));
    let check_points = rmse_of(&gcp_points, GcpRole::Check);
    let control_points = rmse_of(&gcp_points, GcpRole::Control);

    let tracks = track_diagnostics(truth, recon, opts)?;
    let sparse_precision = to_frame
        .as_ref()
        .and_then(|f| sparse_precision(recon, &sparse_d, f));
    let report = ScoreReport {
        images: truth.model.images.len(),
        registered: registered.len(),
        unknown_images,
        gsd_m: truth.gsd_m,
        camera_center_rmse_m: poses.camera_center_rmse_m,
        camera_center_median_m: poses.camera_center_median_m,
        camera_center_rmse_gsd: poses.camera_center_rmse_gsd,
        camera_center_median_gsd: poses.camera_center_median_gsd,
        rotation_error_median_deg: poses.rotation_error_median_deg,
        auc: poses.auc.clone(),
        alignment: sim.map(|s| Alignment {
            scale: s.scale,
            rotation: [s.rotation.w, s.rotation.x, s.rotation.y, s.rotation.z],
            translation_m: s.translation.to_array(),
        }),
        georegistered,
        intrinsics,
        surface_frame: if recon.georegistered {
            "world"
        } else {
            "sim3-aligned"
        }
        .into(),
        points: sparse.len(),
        point_to_mesh: sparse_score.point_to_mesh,
        surface: sparse_score.surface,
        surface_inside_aoi: sparse_score.surface_inside_aoi,
        surface_outside_aoi: sparse_score.surface_outside_aoi,
        dense,
        check_points_rmse_m: check_points.as_ref().map(|c| c.rmse_m),
        check_points,
        control_points,
        gcp_points,
        tracks,
        sparse_precision,
        per_image: poses.per_image,
    };
    // The figures show the cloud the row is scored by: the dense one where there is one.
    let cloud = dense_cloud.unwrap_or(ScoredCloud {
        points: sparse,
        signed_distance_m: sparse_d,
    });
    Ok((report, cloud))
}

/// A dense cloud's score and its points with their signed distances.
type ScoredDense = (CloudScore, ScoredCloud);

/// The sparse points (in the scoring frame) and their score and signed distances, and the
/// dense cloud's score, points and signed distances; nothing without a frame.
fn clouds(
    truth: &Truth,
    recon: &Recon,
    dense: Option<Vec<DVec3>>,
    distance: &MeshDistance,
    opts: &ScoreOptions,
    to_frame: &Option<Sim3>,
) -> (Vec<DVec3>, CloudScore, Vec<f64>, Option<ScoredDense>) {
    let samples = completeness_samples(
        truth,
        opts.completeness_spacing_gsd * truth.gsd_m,
        opts.max_completeness_samples,
    );
    let sparse: Vec<DVec3> = match to_frame {
        Some(s) => recon
            .model
            .points3d
            .values()
            .map(|p| s.transform_point(p.xyz))
            .collect(),
        None => Vec::new(),
    };
    let (sparse_score, sparse_d) = cloud_score(truth, &sparse, distance, &samples, opts);
    let dense = match (dense, to_frame) {
        (Some(mut points), Some(s)) => {
            if *s != Sim3::IDENTITY {
                points
                    .par_iter_mut()
                    .for_each(|p| *p = s.transform_point(*p));
            }
            // Both the signed distance and the completeness search visit points in this order.
            let points = into_morton_order(points);
            let (score, d) = cloud_score(truth, &points, distance, &samples, opts);
            Some((
                score,
                ScoredCloud {
                    points,
                    signed_distance_m: d,
                },
            ))
        }
        _ => None,
    };
    (sparse, sparse_score, sparse_d, dense)
}

/// The GCPs triangulated from their observations with the estimated cameras in `frame`,
/// against their true positions.
fn gcp_points(
    truth: &Truth,
    recon: &Recon,
    frame: &Sim3,
    true_by_name: &BTreeMap<&str, &geometry::Image>,
) -> Vec<CheckPoint> {
    let est_by_name: BTreeMap<&str, &geometry::Image> = recon
        .model
        .images
        .values()
        .map(|i| (i.name.as_str(), i))
        .collect();
    let mut gcp_points = Vec::new();
    for g in &truth.gcps {
        // (camera, pose in the frame, click in the camera's pixels) of each observation.
        let views: Vec<(&geometry::Camera, Rigid3, DVec2)> = truth
            .observations
            .iter()
            .filter(|o| o.label == g.label)
            .filter_map(|o| {
                let im = est_by_name.get(o.image.as_str())?;
                let cam = recon.model.cameras.get(&im.camera_id)?;
                let t = &truth.model.cameras[&true_by_name.get(o.image.as_str())?.camera_id];
                let scale = cam.width as f64 / t.width as f64;
                Some((cam, frame.transform_pose(&im.cam_from_world), o.xy * scale))
            })
            .collect();
        let rays: Vec<(DVec3, DVec3)> = views
            .iter()
            .filter_map(|(cam, pose, xy)| {
                let u = cam.cam_from_img(*xy).ok()?;
                let world_from_cam = pose.inverse();
                Some((
                    world_from_cam.translation,
                    world_from_cam.transform_vector(u.extend(1.0).normalize()),
                ))
            })
            .collect();
        if let Some(x) = triangulate_rays(&rays) {
            let e = x - g.xyz;
            let r2: Vec<f64> = views
                .iter()
                .filter_map(|(cam, pose, xy)| {
                    Some((cam.img_from_cam(pose.transform_point(x))? - *xy).length_squared())
                })
                .collect();
            gcp_points.push(CheckPoint {
                label: g.label.clone(),
                role: g.role,
                observations: rays.len(),
                error_m: e.to_array(),
                reprojection_px: (r2.iter().sum::<f64>() / r2.len().max(1) as f64).sqrt(),
            });
        }
    }
    gcp_points
}

/// The true surface point under each observation in a track, by (image, index in its
/// `points2d`): the image's true depth at the observed pixel (scaled to the true image's
/// size), back-projected with the true camera. None where the pixel is outside the image or
/// sees no surface. One depth map is open a thread, read at the observed pixels only.
fn observed_surface(
    truth: &Truth,
    recon: &Recon,
) -> Result<HashMap<(ImageId, u32), DVec3>, ScoreError> {
    let true_by_name: BTreeMap<&str, &geometry::Image> = truth
        .model
        .images
        .values()
        .map(|i| (i.name.as_str(), i))
        .collect();
    let mut observed: BTreeMap<ImageId, Vec<u32>> = BTreeMap::new();
    for p in recon.model.points3d.values() {
        for t in &p.track {
            observed.entry(t.image_id).or_default().push(t.point2d_idx);
        }
    }
    let per_image: Vec<Vec<((ImageId, u32), DVec3)>> = observed
        .into_iter()
        .collect::<Vec<_>>()
        .into_par_iter()
        .map(|(id, mut indices)| {
            let mut out = Vec::new();
            let Some(im) = recon.model.images.get(&id) else {
                return Ok(out);
            };
            let (Some(ti), Some(cam)) = (
                true_by_name.get(im.name.as_str()),
                recon.model.cameras.get(&im.camera_id),
            ) else {
                return Ok(out);
            };
            let tc = &truth.model.cameras[&ti.camera_id];
            let to_true_px = tc.width as f64 / cam.width as f64;
            let world_from_cam = ti.cam_from_world.inverse();
            let mut depth = truth.depth_map(&im.name)?;
            indices.sort_unstable();
            indices.dedup();
            for i in indices {
                let Some(obs) = im.points2d.get(i as usize) else {
                    continue;
                };
                let xy = obs.xy * to_true_px;
                let (px, py) = (xy.x.floor(), xy.y.floor());
                if px < 0.0 || py < 0.0 || px >= depth.width as f64 || py >= depth.height as f64 {
                    continue;
                }
                let z = depth.at(px as usize, py as usize)? as f64;
                let Ok(u) = tc.cam_from_img(xy) else { continue };
                if z.is_finite() {
                    out.push(((id, i), world_from_cam.transform_point(u.extend(1.0) * z)));
                }
            }
            Ok(out)
        })
        .collect::<Vec<Result<_, ScoreError>>>()
        .into_iter()
        // The first error in image order, whatever the thread count.
        .collect::<Result<_, ScoreError>>()?;
    Ok(per_image.into_iter().flatten().collect())
}

/// Track consistency (from the true depth of every observed pixel) and reprojection errors.
fn track_diagnostics(
    truth: &Truth,
    recon: &Recon,
    opts: &ScoreOptions,
) -> Result<Option<Tracks>, ScoreError> {
    if recon.model.points3d.is_empty() {
        return Ok(None);
    }
    let has_depth = truth.dir.join("gt/depth").is_dir();
    let surface_at = if has_depth {
        observed_surface(truth, recon)?
    } else {
        HashMap::new()
    };
    let tol = opts.track_tolerance_gsd * truth.gsd_m;
    let results: Vec<(Option<bool>, Vec<f64>)> = recon
        .model
        .points3d
        .values()
        .collect::<Vec<_>>()
        .par_iter()
        .map(|p| {
            let mut surface = Vec::new();
            let mut reproj = Vec::new();
            for t in &p.track {
                let Some(im) = recon.model.images.get(&t.image_id) else {
                    continue;
                };
                let Some(obs) = im.points2d.get(t.point2d_idx as usize) else {
                    continue;
                };
                if let Some(cam) = recon.model.cameras.get(&im.camera_id)
                    && let Some(xy) = cam.img_from_cam(im.cam_from_world.transform_point(p.xyz))
                {
                    reproj.push((xy - obs.xy).length());
                }
                if let Some(s) = surface_at.get(&(t.image_id, t.point2d_idx)) {
                    surface.push(*s);
                }
            }
            let consistent = (surface.len() >= 2).then(|| {
                let c = surface.iter().copied().sum::<DVec3>() / surface.len() as f64;
                surface.iter().all(|s| (*s - c).length() <= tol)
            });
            (consistent, reproj)
        })
        .collect();
    let judged: Vec<bool> = results.iter().filter_map(|r| r.0).collect();
    let mut reproj: Vec<f64> = results.into_iter().flat_map(|r| r.1).collect();
    let n = reproj.len().max(1) as f64;
    let mean = reproj.iter().sum::<f64>() / n;
    reproj.sort_by(f64::total_cmp);
    let pick = |q: f64| {
        reproj
            .get(((reproj.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    Ok(Some(Tracks {
        tracks: judged.len(),
        observations: reproj.len(),
        consistent_fraction: has_depth.then(|| {
            if judged.is_empty() {
                0.0
            } else {
                judged.iter().filter(|c| **c).count() as f64 / judged.len() as f64
            }
        }),
        tolerance_m: tol,
        reprojection_error_mean_px: mean,
        reprojection_error_median_px: pick(0.5),
        reprojection_error_p95_px: pick(0.95),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::{PlyData, Reconstruction};
    use std::collections::BTreeMap;

    #[test]
    fn the_median_by_selection_is_the_sorted_middle() {
        assert_eq!(median(&mut [3.0, -1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&mut [5.0]), 5.0);
        let mut v: Vec<f64> = (0..1001).map(|i| ((i * 7919) % 1001) as f64).collect();
        assert_eq!(median(&mut v), 500.0);
    }

    /// A 10 m x 10 m square (two faces) seen by two images, GSD 0.1 m.
    fn square_truth() -> Truth {
        let mesh = PlyData {
            vertices: vec![
                [0.0, 0.0, 0.0],
                [10.0, 0.0, 0.0],
                [10.0, 10.0, 0.0],
                [0.0, 10.0, 0.0],
            ],
            normals: None,
            colors: None,
            faces: vec![[0, 1, 2], [0, 2, 3]],
        };
        let seen: BTreeMap<u32, u32> = [(0, 5), (1, 5)].into_iter().collect();
        Truth {
            dir: "/nonexistent".into(),
            gsd_m: 0.1,
            aoi_m: None,
            model: Reconstruction::default(),
            mesh,
            gcps: vec![],
            observations: vec![],
            visibility: [("a".to_string(), seen.clone()), ("b".to_string(), seen)]
                .into_iter()
                .collect(),
            objects: vec![],
        }
    }

    #[test]
    fn a_cloud_scores_the_same_at_one_and_two_threads_and_in_any_order() {
        let mut t = square_truth();
        t.aoi_m = Some([2.0, 2.0, 6.0, 8.0]);
        let mut s = 5u64;
        let mut r = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        // Half the square, noisy, with a patch of strays above it: every tolerance decides.
        let cloud: Vec<DVec3> = (0..200_000)
            .map(|k| {
                let z = if k % 50 == 0 {
                    1.0 + r()
                } else {
                    0.3 * (r() - 0.5)
                };
                DVec3::new(6.0 * r(), 10.0 * r(), z)
            })
            .collect();
        let md = crate::distance::MeshDistance::new(&t.mesh.vertices, &t.mesh.faces);
        let samples = completeness_samples(&t, t.gsd_m, usize::MAX);
        let opts = ScoreOptions::default();
        let run = |threads: usize, cloud: &[DVec3]| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| cloud_score(&t, cloud, &md, &samples, &opts))
        };
        let (one, d1) = run(1, &cloud);
        let (two, d2) = run(2, &cloud);
        assert_eq!(one, two);
        assert!(d1.iter().zip(&d2).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(one.surface_outside_aoi.is_some());
        // Sorted first, as `score` does: each point keeps its distance, and the score is the
        // same but for the order its sums ran in.
        let sorted = crate::cloud_tree::into_morton_order(cloud.clone());
        let (three, d3) = run(2, &sorted);
        assert_eq!(run(1, &sorted), (three.clone(), d3.clone()));
        let mut a: Vec<u64> = d1.iter().map(|x| x.to_bits()).collect();
        let mut b: Vec<u64> = d3.iter().map(|x| x.to_bits()).collect();
        a.sort_unstable();
        b.sort_unstable();
        assert_eq!(a, b);
        assert_eq!(one.surface, three.surface);
        assert_eq!(one.surface_inside_aoi, three.surface_inside_aoi);
        let (p, q) = (one.point_to_mesh.unwrap(), three.point_to_mesh.unwrap());
        assert_eq!(p.histogram, q.histogram);
        assert!(
            (p.all.mean_m - q.all.mean_m).abs() < 1e-15 && p.all.median_abs_m == q.all.median_abs_m
        );
    }

    #[test]
    fn completeness_of_half_a_square_is_a_half() {
        let t = square_truth();
        let samples = completeness_samples(&t, t.gsd_m, usize::MAX);
        // 10^4 samples of 0.01 m^2 each cover the 100 m^2 exactly.
        let n = samples.points.len();
        assert!((9_000..=12_000).contains(&n), "{n}");
        let area: f64 = samples.area_m2.iter().sum();
        assert!((area - 100.0).abs() < 1e-9, "{area}");
        // A cloud covering the left half densely (every 5 cm).
        let cloud: Vec<DVec3> = (0..100)
            .flat_map(|i| (0..200).map(move |j| DVec3::new(i as f64 * 0.05, j as f64 * 0.05, 0.0)))
            .collect();
        let d = nearest_cloud_distance(&cloud, &samples.points, f64::INFINITY);
        // Brute force on every sample.
        for (s, x) in samples.points.iter().zip(&d).step_by(37) {
            let b = cloud
                .iter()
                .map(|c| (*c - *s).length())
                .fold(f64::INFINITY, f64::min);
            assert!((b - x).abs() < 1e-12);
        }
        let within = d.iter().filter(|x| **x <= 0.1).count() as f64 / n as f64;
        assert!((within - 0.5).abs() < 0.02, "completeness {within}");
        // Faces seen from one image only are not part of the reference surface.
        let mut one = square_truth();
        one.visibility.remove("b");
        assert!(
            completeness_samples(&one, one.gsd_m, usize::MAX)
                .points
                .is_empty()
        );
    }

    /// Two 25 m^2 triangles on the left half of the 10 m square, and the right half as 400
    /// triangles of 0.125 m^2, every face seen twice.
    fn uneven_square_truth() -> Truth {
        let mut t = square_truth();
        let mut vertices = vec![
            [0.0, 0.0, 0.0],
            [5.0, 0.0, 0.0],
            [5.0, 10.0, 0.0],
            [0.0, 10.0, 0.0],
        ];
        let mut faces = vec![[0, 1, 2], [0, 2, 3]];
        for i in 0..10 {
            for j in 0..20 {
                let (x, y) = (5.0 + 0.5 * i as f64, 0.5 * j as f64);
                let v = vertices.len() as u32;
                vertices.extend([
                    [x, y, 0.0],
                    [x + 0.5, y, 0.0],
                    [x + 0.5, y + 0.5, 0.0],
                    [x, y + 0.5, 0.0],
                ]);
                faces.extend([[v, v + 1, v + 2], [v, v + 2, v + 3]]);
            }
        }
        let seen: BTreeMap<u32, u32> = (0..faces.len() as u32).map(|f| (f, 1)).collect();
        t.mesh.vertices = vertices;
        t.mesh.faces = faces;
        t.visibility = [("a".to_string(), seen.clone()), ("b".to_string(), seen)]
            .into_iter()
            .collect();
        t
    }

    /// The left half densely covered (every 5 cm).
    fn left_half_cloud() -> Vec<DVec3> {
        (0..100)
            .flat_map(|i| (0..200).map(move |j| DVec3::new(i as f64 * 0.05, j as f64 * 0.05, 0.0)))
            .collect()
    }

    #[test]
    fn faces_smaller_than_the_spacing_count_by_their_area() {
        let t = uneven_square_truth();
        // At 1 m: 25 samples on each big face, one on each small one (450 in all, 400 of them
        // on the right half).
        let samples = completeness_samples(&t, 1.0, usize::MAX);
        assert_eq!(samples.points.len(), 450);
        let d = nearest_cloud_distance(&left_half_cloud(), &samples.points, 0.5);
        let by_count = d.iter().filter(|x| **x <= 0.1).count() as f64 / d.len() as f64;
        assert!(by_count < 0.15, "{by_count}");
        let by_area = samples.fraction_within(&d, 0.1, Subset::ALL);
        assert!((by_area - 0.5).abs() < 1e-9, "{by_area}");
    }

    #[test]
    fn a_capped_sample_count_widens_the_spacing_and_keeps_the_estimate() {
        let t = square_truth();
        let cloud = left_half_cloud();
        let fine = completeness_samples(&t, 0.01, usize::MAX);
        let capped = completeness_samples(&t, 0.01, 1000);
        assert!(fine.points.len() >= 1_000_000);
        let n = capped.points.len();
        assert!((1000..=2500).contains(&n), "{n}");
        let area: f64 = capped.area_m2.iter().sum();
        assert!((area - 100.0).abs() < 1e-9, "{area}");
        let at = |s: &SurfaceSamples| {
            s.fraction_within(
                &nearest_cloud_distance(&cloud, &s.points, 0.1),
                0.1,
                Subset::ALL,
            )
        };
        let (f, c) = (at(&fine), at(&capped));
        assert!((f - c).abs() < 0.02, "fine {f}, capped {c}");
    }

    #[test]
    fn completeness_in_the_aoi_counts_the_samples_inside_it_only() {
        let mut t = square_truth();
        // The AOI is the left half, which the cloud covers densely; a few far points outside.
        t.aoi_m = Some([0.0, 0.0, 5.0, 10.0]);
        let mut cloud: Vec<DVec3> = (0..100)
            .flat_map(|i| (0..200).map(move |j| DVec3::new(i as f64 * 0.05, j as f64 * 0.05, 0.0)))
            .collect();
        cloud.extend((0..100).map(|k| DVec3::new(7.0, k as f64 * 0.1, 1.0)));
        let md = crate::distance::MeshDistance::new(&t.mesh.vertices, &t.mesh.faces);
        let samples = completeness_samples(&t, t.gsd_m, usize::MAX);
        let opts = ScoreOptions {
            tolerances_gsd: vec![1.0],
            ..Default::default()
        };
        let (c, _) = cloud_score(&t, &cloud, &md, &samples, &opts);
        let all = &c.surface[0];
        let inside = &c.surface_inside_aoi.as_ref().unwrap()[0];
        assert!(
            (all.completeness - 0.5).abs() < 0.02,
            "{}",
            all.completeness
        );
        assert!(inside.completeness > 0.98, "{}", inside.completeness);
        // The far points are outside the AOI: they lower the accuracy overall only.
        assert!(all.accuracy < 0.997 && inside.accuracy == 1.0);
        // Outside it are the far points only, and the right half the cloud leaves bare.
        let outside = &c.surface_outside_aoi.as_ref().unwrap()[0];
        assert_eq!(outside.accuracy, 0.0);
        assert!(outside.completeness < 0.05, "{}", outside.completeness);
        // Without an AOI there is no such split.
        t.aoi_m = None;
        let (c, _) = cloud_score(&t, &cloud, &md, &samples, &opts);
        assert!(c.surface_inside_aoi.is_none() && c.surface_outside_aoi.is_none());
    }

    #[test]
    fn a_dense_cloud_with_a_point_not_finite_is_refused_with_its_file_and_index() {
        let dir = std::env::temp_dir().join(format!("evaluate-nan-dense-{}", std::process::id()));
        Reconstruction::default().write_text(&dir).unwrap();
        let cloud = PlyData {
            vertices: vec![[0.0, 1.0, 2.0], [3.0, f64::NAN, 5.0]],
            ..Default::default()
        };
        let path = dir.join("dense.ply");
        cloud
            .write(&path, geometry::PlyFormat::BinaryLittleEndian)
            .unwrap();
        let msg = Recon::load(&dir).err().unwrap().to_string();
        assert!(
            msg.contains(&path.display().to_string()) && msg.contains("vertex 1 "),
            "{msg}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn auc_counts_unregistered_as_infinite() {
        assert!((auc(&[0.0, 0.0], 0.1) - 1.0).abs() < 1e-12);
        assert!((auc(&[0.0, f64::INFINITY], 0.1) - 0.5).abs() < 1e-12);
        // One image at half the threshold: recall 1 over the second half.
        assert!((auc(&[0.05], 0.1) - 0.5).abs() < 1e-12);
        let h = histogram(&[-3.0, -0.5, 0.2, 0.7, 5.0], 1.0, 2.0);
        assert_eq!(
            (h.below, h.above, h.counts.clone()),
            (1, 1, vec![0, 1, 2, 0])
        );
        let s = distance_stats(&[1.0, -1.0, 3.0]).unwrap();
        assert!((s.mean_m - 1.0).abs() < 1e-12 && (s.median_abs_m - 1.0).abs() < 1e-12);
    }
}
