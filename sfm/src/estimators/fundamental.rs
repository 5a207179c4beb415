//! The fundamental matrix by the normalised 8-point algorithm (Hartley 1997), rank 2 enforced,
//! scored by the Sampson error.

use super::{Estimator, accumulate, normalized_pairs, null_vector};
use glam::DVec2;
use nalgebra::{DMatrix, Matrix3, Vector3};

/// `x2^T F x1 = 0` for corresponding pixels `x1`, `x2` (homogeneous).
pub struct EightPoint;

impl Estimator for EightPoint {
    type Sample = (DVec2, DVec2);
    type Model = Matrix3<f64>;
    const MIN_SAMPLES: usize = 8;

    fn estimate(pairs: &[(DVec2, DVec2)]) -> Vec<Matrix3<f64>> {
        if pairs.len() < 8 {
            return vec![];
        }
        let (t1, t2, normalized) = normalized_pairs(pairs);
        let mut ata = DMatrix::<f64>::zeros(9, 9);
        for (p, q) in &normalized {
            let row = [
                q.x * p.x,
                q.x * p.y,
                q.x,
                q.y * p.x,
                q.y * p.y,
                q.y,
                p.x,
                p.y,
                1.0,
            ];
            accumulate(&mut ata, &row);
        }
        let f = null_vector(ata);
        let fm = Matrix3::from_row_slice(f.as_slice());
        // Closest rank-2 matrix.
        let svd = fm.svd(true, true);
        let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
            return vec![];
        };
        let mut s = svd.singular_values;
        s[2] = 0.0;
        let f2 = u * Matrix3::from_diagonal(&s) * vt;
        let f = t2.transpose() * f2 * t1;
        let n = f.norm();
        if !(n > 0.0) || !n.is_finite() {
            return vec![];
        }
        vec![f / n]
    }

    fn residuals(f: &Matrix3<f64>, pairs: &[(DVec2, DVec2)], out: &mut Vec<f64>) {
        out.clear();
        out.extend(pairs.iter().map(|(a, b)| sampson_error2(f, *a, *b)));
    }
}

/// Squared Sampson distance of a correspondence to the epipolar geometry `F` (px^2).
pub fn sampson_error2(f: &Matrix3<f64>, a: DVec2, b: DVec2) -> f64 {
    let x1 = Vector3::new(a.x, a.y, 1.0);
    let x2 = Vector3::new(b.x, b.y, 1.0);
    let fx1 = f * x1;
    let ftx2 = f.transpose() * x2;
    let e = x2.dot(&fx1);
    let d = fx1.x * fx1.x + fx1.y * fx1.y + ftx2.x * ftx2.x + ftx2.y * ftx2.y;
    if d > 0.0 { e * e / d } else { f64::INFINITY }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimators::tests::two_view;

    #[test]
    fn eight_points_recover_the_epipolar_geometry() {
        let (pairs, f_true) = two_view(40, 1);
        let f = &EightPoint::estimate(&pairs[..8])[0];
        // Every correspondence (not just the 8 used) satisfies it.
        let mut r = Vec::new();
        EightPoint::residuals(f, &pairs, &mut r);
        assert!(
            r.iter().all(|e| *e < 1e-12),
            "{:?}",
            r.iter().cloned().fold(0.0, f64::max)
        );
        // Equal to the true F up to sign.
        let ft = f_true / f_true.norm();
        assert!((f - ft).norm().min((f + ft).norm()) < 1e-6);
        assert!(f.determinant().abs() < 1e-12);
    }
}
