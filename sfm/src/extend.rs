//! Track extension: where a mapped point should be seen but no feature of it was detected, a
//! proposed observation at its projection, which the track refinement confirms or drops
//! (`crate::refine`).
//!
//! Why: a difference-of-Gaussians extremum repeats in only some of the images that see its
//! surface point (under the paper's noise, about half of uas-seed's tracks are two-view). A
//! two-view track cannot show a mismatch along its epipolar line, and sits on one baseline.
//! Proposing the point in the other images that see it, and keeping what the patch fit
//! confirms, gives the adjustment the views to test and to fix it (Photoscan's and
//! least-squares matching's multi-image tie points; COLMAP's track completion does this with
//! the features it matched only).

use crate::features::{FeatureSet, Keypoint};
use crate::mapper::Model;
use glam::{DVec2, DVec3};
use rayon::prelude::*;

/// Track extension settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExtendOptions {
    /// Propose observations for tracks shorter than `min_track_length` (needs the refinement).
    pub enabled: bool,
    /// Tracks with fewer observations get proposals, as many as they lack.
    pub min_track_length: usize,
    /// A proposal's ray may be at most this far (degrees) from the nearest ray of the track:
    /// beyond it the affine warp of a patch no longer holds, and surfaces turn away or hide.
    pub max_view_angle_deg: f64,
    /// Projections nearer the image border than this (px) are not proposed: the patch must fit.
    pub border_px: f64,
    /// A point with this many proposals and none confirmed is dropped (0: never).
    pub refuting_proposals: usize,
    /// A point is also dropped when a point on its surface would confirm as few of its
    /// proposals with at most this probability, at the rate this run's proposals are
    /// confirmed (a binomial tail; 0: no such test): a mismatch is confirmed almost nowhere,
    /// and a true point in most of the images that should see it.
    pub refuting_probability: f64,
}

impl Default for ExtendOptions {
    fn default() -> Self {
        ExtendOptions {
            enabled: true,
            min_track_length: 8,
            max_view_angle_deg: 30.0,
            border_px: 50.0,
            refuting_proposals: 2,
            refuting_probability: 1e-3,
        }
    }
}

/// A proposed observation: the track (model point), the image and the keypoint to start the
/// patch fit from (its scale and orientation carry the reference's, warped into the image).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proposal {
    pub track: usize,
    pub image: usize,
    pub keypoint: Keypoint,
}

/// The proposals for `model`'s short tracks, in track order, from the features its tracks
/// index; a track's reference is its observation of finest scale, as the refinement's.
pub fn propose(model: &Model, features: &[FeatureSet], o: &ExtendOptions) -> Vec<Proposal> {
    if !o.enabled {
        return Vec::new();
    }
    let max_cos = o.max_view_angle_deg.to_radians().cos();
    model
        .points
        .par_iter()
        .enumerate()
        .flat_map_iter(|(pi, p)| {
            let lacking = o.min_track_length.saturating_sub(p.track.len());
            if lacking == 0 {
                return Vec::new();
            }
            let rays: Vec<DVec3> = p
                .track
                .iter()
                .map(|&(i, _)| (p.xyz - model.poses[&i].camera_center()).normalize())
                .collect();
            let reference = crate::refine::track_reference(p.track.iter().copied(), |(i, k)| {
                features[i].keypoints[k].scale
            });
            let Some((ri, rk)) = reference else {
                return Vec::new();
            };
            // Candidates by the widest angle they add to the track: the most geometry first.
            // (Nearest the image centre first kept fewer observations near the borders, and
            // the camera-model choice then dropped the tangential terms on uas-rtk seed 1:
            // centres 2.2 cm against 1.1.)
            let mut candidates: Vec<(f64, usize, DVec2)> = model
                .poses
                .iter()
                .filter(|(i, _)| !p.track.iter().any(|&(j, _)| j == **i))
                .filter_map(|(&i, pose)| {
                    let q = inside(model, i, p.xyz, o.border_px)?;
                    let ray = (p.xyz - pose.camera_center()).normalize();
                    let cos: Vec<f64> = rays.iter().map(|r| r.dot(ray)).collect();
                    let nearest = cos.iter().copied().fold(-1.0f64, f64::max);
                    let widest = cos.iter().copied().fold(1.0f64, f64::min);
                    (nearest >= max_cos).then_some((widest, i, q))
                })
                .collect();
            candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            candidates
                .into_iter()
                .take(lacking)
                .filter_map(|(_, i, q)| {
                    let keypoint = warped(model, (ri, &features[ri].keypoints[rk]), i, p.xyz, q)?;
                    Some(Proposal {
                        track: pi,
                        image: i,
                        keypoint,
                    })
                })
                .collect()
        })
        .collect()
}

/// The projection of `x` into image `i` when it is in front and at least `border_px` inside.
fn inside(model: &Model, i: usize, x: DVec3, border_px: f64) -> Option<DVec2> {
    let c = &model.camera;
    let q = c.img_from_cam(model.poses[&i].transform_point(x))?;
    let (w, h) = (c.width as f64, c.height as f64);
    (q.x >= border_px && q.y >= border_px && q.x <= w - border_px && q.y <= h - border_px)
        .then_some(q)
}

/// The reference keypoint `(r, kp)` carried into image `i` at `q` (the projection of `x`):
/// its scale and orientation through the local affine map between the two images of the
/// plane through `x` facing the reference camera.
fn warped(
    model: &Model,
    (r, kp): (usize, &Keypoint),
    i: usize,
    x: DVec3,
    q: DVec2,
) -> Option<Keypoint> {
    let c = &model.camera;
    let (pose_r, pose_i) = (&model.poses[&r], &model.poses[&i]);
    let depth = pose_r.transform_point(x).z;
    let step = (kp.scale as f64).max(1.0);
    let image_of = |d: DVec2| -> Option<DVec2> {
        let uv = c
            .cam_from_img(DVec2::new(kp.x as f64, kp.y as f64) + d)
            .ok()?;
        let world = pose_r
            .inverse()
            .transform_point(DVec3::new(uv.x, uv.y, 1.0) * depth);
        Some((c.img_from_cam(pose_i.transform_point(world))? - q) / step)
    };
    let (ax, ay) = (image_of(DVec2::X * step)?, image_of(DVec2::Y * step)?);
    let det = ax.x * ay.y - ay.x * ax.y;
    if det <= 0.0 {
        return None;
    }
    Some(Keypoint {
        x: q.x as f32,
        y: q.y as f32,
        scale: (kp.scale as f64 * det.sqrt()) as f32,
        orientation: (kp.orientation as f64 + ax.y.atan2(ax.x)) as f32,
        response: 0.0,
    })
}

/// P(X <= k) for X ~ Binomial(n, p): the chance that a point confirmed in each image with
/// probability `p` is confirmed in `k` or fewer of `n`.
pub fn binomial_cdf(k: usize, n: usize, p: f64) -> f64 {
    if k >= n || p <= 0.0 {
        return 1.0;
    }
    if p >= 1.0 {
        return 0.0;
    }
    // Terms from P(X = 0) = (1 - p)^n up, each from the last: n is a track's proposals.
    let ratio = p / (1.0 - p);
    let mut term = (n as f64 * (1.0 - p).ln()).exp();
    let mut sum = term;
    for i in 0..k {
        term *= ratio * (n - i) as f64 / (i + 1) as f64;
        sum += term;
    }
    sum.min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapper::MapPoint;
    use geometry::{Camera, CameraId, Rigid3};
    use glam::DQuat;

    /// Nadir cameras (x right, y down: looking along -z) at `centres`, each turned by its yaw
    /// about the vertical.
    fn model(centres: &[(DVec3, f64)], points: Vec<MapPoint>) -> Model {
        let down = DQuat::from_rotation_x(std::f64::consts::PI);
        Model {
            camera: Camera::pinhole_from_hfov(CameraId(1), 1000, 800, 100.0),
            poses: centres
                .iter()
                .enumerate()
                .map(|(i, &(c, yaw))| {
                    let r = DQuat::from_rotation_z(yaw) * down;
                    (i, Rigid3::cam_from_world_from_center(c, r))
                })
                .collect(),
            points,
            bundle_reports: Vec::new(),
        }
    }

    /// The binomial tail against its terms summed by hand and the edge cases.
    #[test]
    fn binomial_cdf_is_the_lower_tail() {
        assert!((binomial_cdf(0, 2, 0.5) - 0.25).abs() < 1e-15);
        assert!((binomial_cdf(1, 2, 0.5) - 0.75).abs() < 1e-15);
        // n = 10, p = 0.3: P(X <= 3) = 0.6496107184.
        assert!((binomial_cdf(3, 10, 0.3) - 0.649_610_718_4).abs() < 1e-10);
        // Fourteen proposals at a rate of 0.8, two confirmed: about 1.1e-7.
        let two = 0.2f64.powi(14) + 14.0 * 0.8 * 0.2f64.powi(13) + 91.0 * 0.64 * 0.2f64.powi(12);
        assert!((binomial_cdf(2, 14, 0.8) / two - 1.0).abs() < 1e-12);
        assert_eq!(binomial_cdf(5, 5, 0.9), 1.0);
        assert_eq!(binomial_cdf(0, 3, 0.0), 1.0);
        assert_eq!(binomial_cdf(2, 3, 1.0), 0.0);
    }

    fn features_at(model: &Model, x: DVec3, scale: f32) -> Vec<FeatureSet> {
        (0..model.poses.len())
            .map(|i| {
                let q = model
                    .camera
                    .img_from_cam(model.poses[&i].transform_point(x))
                    .unwrap();
                FeatureSet {
                    keypoints: vec![Keypoint {
                        x: q.x as f32,
                        y: q.y as f32,
                        scale,
                        orientation: 0.3,
                        response: 1.0,
                    }],
                    descriptor_len: 0,
                    float_descriptors: Vec::new(),
                    binary_descriptors: Vec::new(),
                }
            })
            .collect()
    }

    #[test]
    fn a_short_track_is_proposed_where_the_point_projects_with_the_warped_scale_and_turn() {
        let x = DVec3::new(1.0, 2.0, 0.0);
        // Two at 100 m, one at 50 m turned by 90 degrees, one whose view is 40 degrees off.
        let centres = [
            (DVec3::new(0.0, 0.0, 100.0), 0.0),
            (DVec3::new(10.0, 0.0, 100.0), 0.0),
            (DVec3::new(5.0, 5.0, 50.0), std::f64::consts::FRAC_PI_2),
            (DVec3::new(1.0 + 84.0, 2.0, 100.0), 0.0),
        ];
        let track = vec![(0, 0), (1, 0)];
        let m = model(&centres, vec![MapPoint { xyz: x, track }]);
        let features = features_at(&m, x, 2.0);
        let o = ExtendOptions {
            border_px: 10.0,
            ..Default::default()
        };
        let p = propose(&m, &features, &o);
        assert_eq!(p.len(), 1, "{p:?}");
        assert_eq!((p[0].track, p[0].image), (0, 2));
        let k = p[0].keypoint;
        let truth = &features[2].keypoints[0];
        assert!((k.x - truth.x).abs() < 1e-3 && (k.y - truth.y).abs() < 1e-3);
        // Half the distance: twice the scale. World x, the reference's image x, runs along
        // image y of the turned camera: a quarter turn from x towards y.
        assert!((k.scale - 4.0).abs() < 1e-3, "{}", k.scale);
        let turn = (k.orientation as f64 - 0.3).rem_euclid(std::f64::consts::TAU);
        assert!((turn - std::f64::consts::FRAC_PI_2).abs() < 1e-3, "{turn}");
        // With the oblique view allowed, it comes first: it adds the widest angle.
        let wide = ExtendOptions {
            max_view_angle_deg: 45.0,
            ..o.clone()
        };
        let p = propose(&m, &features, &wide);
        assert_eq!(p.iter().map(|p| p.image).collect::<Vec<_>>(), [3, 2]);
        let o1 = ExtendOptions {
            min_track_length: 3,
            ..wide.clone()
        };
        assert_eq!(propose(&m, &features, &o1)[0].image, 3);
        // Long enough tracks get none, nor does a point outside every other image.
        let o4 = ExtendOptions {
            min_track_length: 2,
            ..o.clone()
        };
        assert!(propose(&m, &features, &o4).is_empty());
        let far = DVec3::new(-150.0, 0.0, 0.0);
        let track = vec![(0, 0), (1, 0)];
        let m = model(&centres, vec![MapPoint { xyz: far, track }]);
        assert!(propose(&m, &features, &o).is_empty());
    }
}
