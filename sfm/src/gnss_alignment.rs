//! The similarity that takes a model's camera centres onto their GNSS fixes, by least median of
//! squares (no threshold: whether a receiver errs by 2 cm or 3 m is what the residuals tell).
//! The georegistration uses it once, the mapper before each global adjustment that holds the
//! fixes.

use crate::estimators::lmeds::lmeds;
use crate::estimators::ransac::{RansacOptions, lo_ransac};
use crate::estimators::sim3::Sim3Estimator;
use geometry::{DVec3, Sim3};

/// Inliers lie within this many robust sigmas (3-D): 3.4 passes a 3-D Gaussian's norm 99.4 %
/// of the time.
const CUTOFF_SIGMAS: f64 = 3.4;

/// A fit of `world_from_model` to (model centre, fix) pairs.
#[derive(Debug, Clone)]
pub struct GnssAlignment {
    pub world_from_model: Sim3,
    /// Which pairs agree with it.
    pub inliers: Vec<bool>,
    /// The inlier bound (m).
    pub max_error_m: f64,
    /// The residuals' robust scale (m); 0 when three fixes left no median to speak of.
    pub scale_m: f64,
}

/// The inlier bound is never tighter than `min_max_error_m` nor than 3 sigma of the fixes'
/// `stated` accuracy (horizontal, vertical; m): the block is not adjusted to them yet and
/// may bend by a metre over a long strip.
pub fn align(
    pairs: &[(DVec3, DVec3)],
    stated: Option<[f64; 2]>,
    min_max_error_m: f64,
    seed: u64,
) -> Result<GnssAlignment, String> {
    let floor_m = stated.map_or(0.0, |[h, v]| 3.0 * (2.0 * h * h + v * v).sqrt());
    let floor_m = floor_m.max(min_max_error_m);
    let fit = lmeds::<Sim3Estimator>(pairs, 3, CUTOFF_SIGMAS, floor_m, 500, seed)
        .filter(|f| f.num_inliers >= 3);
    if let Some(f) = fit {
        return Ok(GnssAlignment {
            world_from_model: f.model,
            inliers: f.inliers,
            max_error_m: f.max_error,
            scale_m: f.scale,
        });
    }
    // Three fixes: no median to speak of; RANSAC at the bound.
    let rep = lo_ransac::<Sim3Estimator>(
        pairs,
        &RansacOptions {
            max_error_px: floor_m,
            seed,
            ..Default::default()
        },
    );
    match rep.model {
        Some(sim) if rep.num_inliers >= 3 => Ok(GnssAlignment {
            world_from_model: sim,
            inliers: rep.inliers,
            max_error_m: floor_m,
            scale_m: 0.0,
        }),
        _ => Err(format!(
            "the GNSS priors are degenerate (collinear or coincident) or fewer than 3 agree \
             with the model within {floor_m:.3} m"
        )),
    }
}

/// The root-mean-square distance of `points` from their best-fitting line (m): how far a set
/// of fixes is from fixing the rotation about that line.
pub fn spread_off_line_m(points: &[DVec3]) -> f64 {
    let n = points.len();
    if n < 3 {
        return 0.0;
    }
    let mean = points.iter().copied().sum::<DVec3>() / n as f64;
    let mut c = nalgebra::Matrix3::<f64>::zeros();
    for p in points {
        let d = *p - mean;
        let d = nalgebra::Vector3::new(d.x, d.y, d.z);
        c += d * d.transpose();
    }
    let mut e: Vec<f64> = c.symmetric_eigenvalues().iter().copied().collect();
    e.sort_by(f64::total_cmp);
    ((e[0] + e[1]).max(0.0) / n as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::DQuat;

    #[test]
    fn recovers_the_similarity_and_rejects_a_wild_fix() {
        let truth = Sim3::new(
            2.5,
            DQuat::from_rotation_z(0.4),
            DVec3::new(100.0, -50.0, 30.0),
        );
        let model: Vec<DVec3> = (0..20)
            .map(|k| DVec3::new((k % 5) as f64, (k / 5) as f64, 0.1 * (k % 3) as f64))
            .collect();
        let mut pairs: Vec<(DVec3, DVec3)> = model
            .iter()
            .map(|m| (*m, truth.transform_point(*m)))
            .collect();
        pairs[7].1.z += 40.0;
        let a = align(&pairs, None, 3.0, 1).unwrap();
        assert!(!a.inliers[7] && a.inliers.iter().filter(|k| **k).count() == 19);
        for m in &model {
            let d = a.world_from_model.transform_point(*m) - truth.transform_point(*m);
            assert!(d.length() < 1e-6, "{d}");
        }
    }

    #[test]
    fn a_strip_has_no_spread_off_its_line_and_a_grid_has() {
        let strip: Vec<DVec3> = (0..10).map(|k| DVec3::new(k as f64, 0.0, 40.0)).collect();
        assert!(spread_off_line_m(&strip) < 1e-9);
        let grid: Vec<DVec3> = (0..20)
            .map(|k| DVec3::new((k % 10) as f64, 4.0 * (k / 10) as f64, 40.0))
            .collect();
        assert!((spread_off_line_m(&grid) - 2.0).abs() < 1e-9);
    }
}
