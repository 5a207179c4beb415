//! The similarity between two frames from point pairs (Umeyama 1991, in `geometry::Sim3`): the
//! georegistration's solver, inside RANSAC so that a GNSS fix gone wrong (multipath, a wrong
//! time tag) or a mis-identified GCP cannot drag the whole model.

use super::Estimator;
use geometry::Sim3;
use glam::DVec3;

/// (model-frame point, world point).
pub type PointPair = (DVec3, DVec3);

pub struct Sim3Estimator;

impl Estimator for Sim3Estimator {
    type Sample = PointPair;
    type Model = Sim3;
    const MIN_SAMPLES: usize = 3;

    fn estimate(samples: &[PointPair]) -> Vec<Sim3> {
        let (src, dst): (Vec<DVec3>, Vec<DVec3>) = samples.iter().copied().unzip();
        Sim3::umeyama(&src, &dst).into_iter().collect()
    }

    /// Squared distance (world units) between the mapped model point and the world point.
    fn residuals(model: &Sim3, samples: &[PointPair], out: &mut Vec<f64>) {
        out.clear();
        out.extend(
            samples
                .iter()
                .map(|(a, b)| (model.transform_point(*a) - *b).length_squared()),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimators::ransac::{RansacOptions, lo_ransac};
    use glam::DQuat;

    #[test]
    fn ransac_recovers_a_known_similarity_among_40_percent_outliers() {
        let truth = Sim3 {
            scale: 37.5,
            rotation: DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.2, 1.1),
            translation: DVec3::new(120.0, -45.0, 230.0),
        };
        let mut s = 9u64;
        let mut r = || crate::bundle::lcg(&mut s) - 0.5;
        let mut pairs = Vec::new();
        let mut outlier = Vec::new();
        for k in 0..50 {
            let a = DVec3::new(r(), r(), 0.1 * r()) * 4.0;
            let mut b = truth.transform_point(a);
            let bad = k % 5 < 2;
            if bad {
                // Metres to tens of metres off: gross GNSS errors.
                b += DVec3::new(r(), r(), r()) * 60.0 + DVec3::splat(5.0);
            }
            pairs.push((a, b));
            outlier.push(bad);
        }
        let rep = lo_ransac::<Sim3Estimator>(
            &pairs,
            &RansacOptions {
                max_error_px: 0.5,
                seed: 4,
                ..Default::default()
            },
        );
        let m = rep.model.expect("a model");
        assert!((m.scale / truth.scale - 1.0).abs() < 1e-9, "{m:?}");
        assert!(m.rotation.angle_between(truth.rotation) < 1e-9);
        assert!((m.translation - truth.translation).length() < 1e-6);
        for (k, bad) in outlier.iter().enumerate() {
            assert_eq!(rep.inliers[k], !bad, "pair {k}");
        }
    }
}
