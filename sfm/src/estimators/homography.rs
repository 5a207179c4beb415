//! The homography by the normalised direct linear transform (4 or more points), scored by the
//! squared transfer error in the second image.

use super::{Estimator, accumulate, normalized_pairs, null_vector};
use glam::DVec2;
use nalgebra::{DMatrix, Matrix3, Vector3};

/// `x2 ~ H x1`.
pub struct FourPoint;

impl Estimator for FourPoint {
    type Sample = (DVec2, DVec2);
    type Model = Matrix3<f64>;
    const MIN_SAMPLES: usize = 4;

    fn estimate(pairs: &[(DVec2, DVec2)]) -> Vec<Matrix3<f64>> {
        if pairs.len() < 4 {
            return vec![];
        }
        let (t1, t2, normalized) = normalized_pairs(pairs);
        let mut ata = DMatrix::<f64>::zeros(9, 9);
        for (p, q) in &normalized {
            accumulate(
                &mut ata,
                &[-p.x, -p.y, -1.0, 0.0, 0.0, 0.0, q.x * p.x, q.x * p.y, q.x],
            );
            accumulate(
                &mut ata,
                &[0.0, 0.0, 0.0, -p.x, -p.y, -1.0, q.y * p.x, q.y * p.y, q.y],
            );
        }
        let h = null_vector(ata);
        let hn = Matrix3::from_row_slice(h.as_slice());
        let Some(t2_inv) = t2.try_inverse() else {
            return vec![];
        };
        let h = t2_inv * hn * t1;
        if !h[(2, 2)].is_finite() || h.norm() == 0.0 {
            return vec![];
        }
        vec![h / h.norm()]
    }

    fn residuals(h: &Matrix3<f64>, pairs: &[(DVec2, DVec2)], out: &mut Vec<f64>) {
        out.clear();
        out.extend(pairs.iter().map(|(a, b)| {
            let p = h * Vector3::new(a.x, a.y, 1.0);
            if p.z.abs() < 1e-15 {
                return f64::INFINITY;
            }
            (DVec2::new(p.x / p.z, p.y / p.z) - *b).length_squared()
        }));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_points_recover_a_homography() {
        let h_true = Matrix3::new(1.1, 0.05, 20.0, -0.03, 0.95, -7.0, 1e-4, -2e-4, 1.0);
        let pts: Vec<DVec2> = (0..30)
            .map(|k| DVec2::new((k * 37 % 600) as f64 + 0.3, (k * k * 91 % 400) as f64 + 0.7))
            .collect();
        let pairs: Vec<(DVec2, DVec2)> = pts
            .iter()
            .map(|p| {
                let q = h_true * Vector3::new(p.x, p.y, 1.0);
                (*p, DVec2::new(q.x / q.z, q.y / q.z))
            })
            .collect();
        let h = &FourPoint::estimate(&pairs[..4])[0];
        let mut r = Vec::new();
        FourPoint::residuals(h, &pairs, &mut r);
        assert!(r.iter().all(|e| *e < 1e-14), "{r:?}");
        let ht = h_true / h_true.norm();
        assert!((h - ht).norm().min((h + ht).norm()) < 1e-9);
    }
}
