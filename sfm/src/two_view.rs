//! Two-view geometry of an image pair, chosen as COLMAP does: essential matrix (calibrated,
//! from the cameras' intrinsics), fundamental matrix and homography each by LO-RANSAC, then the
//! configuration by inlier support: calibrated when E explains (almost) what F does, planar or
//! panoramic when H explains most of it too, uncalibrated when only F does. Pairs with too few
//! inliers are degenerate and dropped (counted by the caller).

use crate::estimators::Pair;
use crate::estimators::essential::{FivePoint, recover_pose};
use crate::estimators::fundamental::EightPoint;
use crate::estimators::homography::FourPoint;
use crate::estimators::ransac::{RansacOptions, lo_ransac};
use crate::features::Keypoint;
use crate::matching::Match;
use geometry::Camera;
use glam::DVec2;
use nalgebra::{Matrix3, Vector3};

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TwoViewOptions {
    /// Fewest inliers for a usable pair (COLMAP: 15).
    pub min_inliers: usize,
    /// Inlier threshold (px); for E divided by the mean focal length.
    pub max_error_px: f64,
    /// Calibrated when E's inliers are at least this fraction of F's (COLMAP: 0.95).
    pub min_e_f_inlier_ratio: f64,
    /// Planar or panoramic when H's inliers exceed this fraction (COLMAP: 0.8).
    pub max_h_inlier_ratio: f64,
    /// Median triangulation angle (deg) under which a calibrated pair is panoramic.
    pub min_triangulation_angle_deg: f64,
    pub ransac: RansacOptions,
}

impl Default for TwoViewOptions {
    fn default() -> Self {
        TwoViewOptions {
            min_inliers: 15,
            max_error_px: 4.0,
            min_e_f_inlier_ratio: 0.95,
            max_h_inlier_ratio: 0.8,
            min_triangulation_angle_deg: 1.0,
            ransac: RansacOptions::default(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Configuration {
    Degenerate,
    Calibrated,
    Uncalibrated,
    Planar,
    Panoramic,
    PlanarOrPanoramic,
}

#[derive(Debug, Clone)]
pub struct TwoViewGeometry {
    pub config: Configuration,
    /// The matches consistent with the chosen model.
    pub inliers: Vec<Match>,
    pub e: Option<Matrix3<f64>>,
    pub f: Option<Matrix3<f64>>,
    pub h: Option<Matrix3<f64>>,
    /// `x2 ~ R x1 + t` (camera 2 from camera 1), |t| = 1, for calibrated pairs.
    pub relative_pose: Option<(Matrix3<f64>, Vector3<f64>)>,
    /// Median angle between the two rays of the inliers (deg), calibrated pairs.
    pub median_triangulation_angle_deg: f64,
    pub num_e_inliers: usize,
    pub num_f_inliers: usize,
    pub num_h_inliers: usize,
}

fn triangulation_angle_deg(r: &Matrix3<f64>, t: &Vector3<f64>, a: DVec2, b: DVec2) -> Option<f64> {
    let p = crate::estimators::essential::triangulate_midpoint(r, t, a, b)?;
    let c2 = -(r.transpose() * t);
    let (u, v) = (p, p - c2);
    Some(u.angle(&v).to_degrees())
}

/// Estimates the geometry of a matched pair. `seed` varies the RANSAC draws per pair.
pub fn estimate(
    cam1: &Camera,
    kp1: &[Keypoint],
    cam2: &Camera,
    kp2: &[Keypoint],
    matches: &[Match],
    o: &TwoViewOptions,
    seed: u64,
) -> TwoViewGeometry {
    let mut g = TwoViewGeometry {
        config: Configuration::Degenerate,
        inliers: Vec::new(),
        e: None,
        f: None,
        h: None,
        relative_pose: None,
        median_triangulation_angle_deg: 0.0,
        num_e_inliers: 0,
        num_f_inliers: 0,
        num_h_inliers: 0,
    };
    if matches.len() < o.min_inliers {
        return g;
    }
    let px = |k: &Keypoint| DVec2::new(k.x as f64, k.y as f64);
    let pixel_pairs: Vec<Pair> = matches
        .iter()
        .map(|&(i, j)| (px(&kp1[i as usize]), px(&kp2[j as usize])))
        .collect();
    // Normalised (undistorted) coordinates; a point outside a camera's valid domain is kept
    // with a far value so it can only be an outlier.
    let norm = |c: &Camera, p: DVec2| c.cam_from_img(p).unwrap_or(DVec2::splat(1e6));
    let normalized: Vec<Pair> = pixel_pairs
        .iter()
        .map(|(a, b)| (norm(cam1, *a), norm(cam2, *b)))
        .collect();
    let f_mean = 0.25 * (cam1.focal().0 + cam1.focal().1 + cam2.focal().0 + cam2.focal().1);
    let ro = |scale: f64, salt: u64| RansacOptions {
        max_error_px: o.max_error_px * scale,
        seed: seed.wrapping_mul(0x9e37_79b9).wrapping_add(salt),
        ..o.ransac.clone()
    };
    let e = lo_ransac::<FivePoint>(&normalized, &ro(1.0 / f_mean, 1));
    let f = lo_ransac::<EightPoint>(&pixel_pairs, &ro(1.0, 2));
    let h = lo_ransac::<FourPoint>(&pixel_pairs, &ro(1.0, 3));
    (g.num_e_inliers, g.num_f_inliers, g.num_h_inliers) =
        (e.num_inliers, f.num_inliers, h.num_inliers);
    (g.e, g.f, g.h) = (e.model, f.model, h.model);
    let (ne, nf, nh) = (
        e.num_inliers as f64,
        f.num_inliers as f64,
        h.num_inliers as f64,
    );
    let min = o.min_inliers;
    let pick = |mask: &[bool]| -> Vec<Match> {
        matches
            .iter()
            .zip(mask)
            .filter(|(_, m)| **m)
            .map(|(m, _)| *m)
            .collect()
    };
    if e.num_inliers < min && f.num_inliers < min && h.num_inliers < min {
        return g;
    }
    if e.num_inliers >= min && ne >= o.min_e_f_inlier_ratio * nf {
        g.inliers = pick(&e.inliers);
        let inl: Vec<Pair> = normalized
            .iter()
            .zip(&e.inliers)
            .filter(|(_, m)| **m)
            .map(|(p, _)| *p)
            .collect();
        if let Some((r, t, _)) = g.e.as_ref().and_then(|em| recover_pose(em, &inl)) {
            let mut angles: Vec<f64> = inl
                .iter()
                .filter_map(|(a, b)| triangulation_angle_deg(&r, &t, *a, *b))
                .collect();
            angles.sort_by(f64::total_cmp);
            g.median_triangulation_angle_deg = angles.get(angles.len() / 2).copied().unwrap_or(0.0);
            g.relative_pose = Some((r, t));
        }
        g.config = if nh > o.max_h_inlier_ratio * ne {
            if g.median_triangulation_angle_deg < o.min_triangulation_angle_deg {
                Configuration::Panoramic
            } else {
                Configuration::Planar
            }
        } else {
            Configuration::Calibrated
        };
    } else if f.num_inliers >= min {
        g.inliers = pick(&f.inliers);
        g.config = if nh > o.max_h_inlier_ratio * nf {
            Configuration::PlanarOrPanoramic
        } else {
            Configuration::Uncalibrated
        };
    } else {
        g.inliers = pick(&h.inliers);
        g.config = Configuration::PlanarOrPanoramic;
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::{CameraId, CameraModel};
    use glam::{DQuat, DVec3};

    fn kp(p: DVec2) -> Keypoint {
        Keypoint {
            x: p.x as f32,
            y: p.y as f32,
            scale: 2.0,
            orientation: 0.0,
            response: 1.0,
        }
    }

    /// Two cameras looking at random 3-D points (or a plane), with 30 % wrong matches.
    fn pair(
        planar: bool,
        baseline: f64,
    ) -> (Camera, Vec<Keypoint>, Vec<Keypoint>, Vec<Match>, usize) {
        let cam = Camera::new(
            CameraId(1),
            CameraModel::Pinhole,
            1000,
            800,
            vec![900.0, 900.0, 500.0, 400.0],
        )
        .unwrap();
        let rot = DQuat::from_rotation_y(0.05);
        let t = DVec3::new(-baseline, 0.0, 0.0);
        let mut s = 3u64;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut k1, mut k2, mut m) = (vec![], vec![], vec![]);
        let mut good = 0;
        for i in 0..300u32 {
            let x = DVec3::new(
                r() * 8.0 - 4.0,
                r() * 6.0 - 3.0,
                if planar { 10.0 } else { 7.0 + 6.0 * r() },
            );
            let y = rot * x + t;
            let (Some(a), Some(b)) = (cam.img_from_cam(x), cam.img_from_cam(y)) else {
                continue;
            };
            k1.push(kp(a));
            if r() < 0.3 {
                k2.push(kp(DVec2::new(r() * 1000.0, r() * 800.0)));
            } else {
                k2.push(kp(b));
                good += 1;
            }
            m.push((i, i));
        }
        (cam, k1, k2, m, good)
    }

    /// Both views share the camera; 1 px threshold, seed 1.
    fn estimate_1px(
        cam: &Camera,
        k1: &[Keypoint],
        k2: &[Keypoint],
        m: &[Match],
    ) -> TwoViewGeometry {
        let o = TwoViewOptions {
            max_error_px: 1.0,
            ..Default::default()
        };
        estimate(cam, k1, cam, k2, m, &o, 1)
    }

    #[test]
    fn a_general_scene_is_calibrated_with_the_true_relative_pose() {
        let (cam, k1, k2, m, good) = pair(false, 1.0);
        let g = estimate_1px(&cam, &k1, &k2, &m);
        assert_eq!(
            g.config,
            Configuration::Calibrated,
            "{:?}",
            (g.num_e_inliers, g.num_f_inliers, g.num_h_inliers)
        );
        assert!(g.inliers.len() >= good && g.inliers.len() <= good + 3);
        let (r, t) = g.relative_pose.unwrap();
        let rt = Matrix3::from_column_slice(
            &glam::DMat3::from_quat(DQuat::from_rotation_y(0.05)).to_cols_array(),
        );
        assert!((r - rt).norm() < 1e-6);
        assert!((t - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-6);
        assert!(g.median_triangulation_angle_deg > 1.0);
    }

    #[test]
    fn a_plane_is_planar_and_too_few_matches_are_degenerate() {
        let (cam, k1, k2, m, _) = pair(true, 1.0);
        let g = estimate_1px(&cam, &k1, &k2, &m);
        assert_eq!(g.config, Configuration::Planar);
        let g = estimate(&cam, &k1, &cam, &k2, &m[..10], &Default::default(), 1);
        assert_eq!(g.config, Configuration::Degenerate);
        // A pure rotation: panoramic.
        let (cam, k1, k2, m, _) = pair(false, 0.0);
        let g = estimate_1px(&cam, &k1, &k2, &m);
        assert!(
            matches!(
                g.config,
                Configuration::Panoramic | Configuration::PlanarOrPanoramic
            ),
            "{:?}",
            g.config
        );
    }
}
