//! Minimal and non-minimal solvers, kept apart from robust estimation (COLMAP's layering):
//! each solver is an [`Estimator`]; [`ransac::lo_ransac`] drives any of them.
//!
//! * [`essential`]: the 5-point essential matrix (Gröbner basis / action matrix), pose
//!   decomposition and cheirality.
//! * [`fundamental`]: normalised 8-point fundamental matrix, Sampson error.
//! * [`homography`]: normalised 4-point DLT homography, transfer error.
//! * [`p3p`]: absolute pose from three bearing-point pairs (Grunert), Kabsch.
//! * [`sim3`]: the similarity between two frames from three or more point pairs (Umeyama).
//!
//! [`lmeds::lmeds`] drives a solver without an inlier threshold and estimates the noise scale.

pub mod essential;
pub mod fundamental;
pub mod homography;
pub mod lmeds;
pub mod p3p;
pub mod ransac;
pub mod sim3;

use glam::DVec2;

/// A solver for a model from correspondences (`Sample`: a 2D-2D pair, a bearing and a 3D point).
pub trait Estimator {
    type Sample: Copy;
    type Model: Clone;
    /// Correspondences a minimal sample holds.
    const MIN_SAMPLES: usize;
    /// Models fitting `samples` (a minimal sample, or more for least squares); empty when
    /// degenerate.
    fn estimate(samples: &[Self::Sample]) -> Vec<Self::Model>;
    /// Squared residual of each correspondence (in the units of the inlier threshold).
    fn residuals(model: &Self::Model, samples: &[Self::Sample], out: &mut Vec<f64>);
}

/// A 2D-2D correspondence (first image, second image).
pub type Pair = (DVec2, DVec2);

/// Hartley normalisation: the similarity taking points to centroid 0, mean distance sqrt 2.
pub(crate) fn normalization(points: impl Iterator<Item = DVec2> + Clone) -> nalgebra::Matrix3<f64> {
    let n = points.clone().count().max(1) as f64;
    let c = points.clone().fold(DVec2::ZERO, |a, p| a + p) / n;
    let mean_dist = points.map(|p| (p - c).length()).sum::<f64>() / n;
    let s = if mean_dist > 0.0 {
        std::f64::consts::SQRT_2 / mean_dist
    } else {
        1.0
    };
    nalgebra::Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0)
}

pub(crate) fn apply(t: &nalgebra::Matrix3<f64>, p: DVec2) -> nalgebra::Vector3<f64> {
    t * nalgebra::Vector3::new(p.x, p.y, 1.0)
}

/// Adds `row^T row` to a 9 x 9 normal matrix.
pub(crate) fn accumulate(ata: &mut nalgebra::DMatrix<f64>, row: &[f64; 9]) {
    for i in 0..9 {
        for j in 0..9 {
            ata[(i, j)] += row[i] * row[j];
        }
    }
}

/// Hartley-normalised point pairs and their two normalising transforms.
pub(crate) fn normalized_pairs(
    pairs: &[(DVec2, DVec2)],
) -> (
    nalgebra::Matrix3<f64>,
    nalgebra::Matrix3<f64>,
    Vec<(nalgebra::Vector3<f64>, nalgebra::Vector3<f64>)>,
) {
    let t1 = normalization(pairs.iter().map(|p| p.0));
    let t2 = normalization(pairs.iter().map(|p| p.1));
    let n = pairs
        .iter()
        .map(|(a, b)| (apply(&t1, *a), apply(&t2, *b)))
        .collect();
    (t1, t2, n)
}

/// The unit vector minimising |A x| (A^T A's eigenvector of the smallest eigenvalue).
pub(crate) fn null_vector(ata: nalgebra::DMatrix<f64>) -> nalgebra::DVector<f64> {
    let eig = ata.symmetric_eigen();
    let (mut k, mut min) = (0, f64::INFINITY);
    for (i, v) in eig.eigenvalues.iter().enumerate() {
        if *v < min {
            min = *v;
            k = i;
        }
    }
    eig.eigenvectors.column(k).into_owned()
}

#[cfg(test)]
pub(crate) mod tests {
    use glam::{DMat3, DQuat, DVec2, DVec3};
    use nalgebra::Matrix3;

    fn m3(m: DMat3) -> Matrix3<f64> {
        Matrix3::from_column_slice(&m.to_cols_array())
    }

    /// Noise-free correspondences of `n` random points seen by two cameras (focal 800 px,
    /// 1000 x 800 images), and the true fundamental matrix.
    pub fn two_view(n: usize, seed: u64) -> (Vec<(DVec2, DVec2)>, Matrix3<f64>) {
        let mut s = seed;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let k = DMat3::from_cols(
            DVec3::new(800.0, 0.0, 0.0),
            DVec3::new(0.0, 800.0, 0.0),
            DVec3::new(500.0, 400.0, 1.0),
        );
        // Camera 2 = R X + t.
        let rot = DQuat::from_euler(glam::EulerRot::XYZ, 0.05, -0.1, 0.08);
        let t = DVec3::new(-1.0, 0.1, 0.2);
        let project = |p: DVec3| {
            let q = k * p;
            DVec2::new(q.x / q.z, q.y / q.z)
        };
        let pairs = (0..n)
            .map(|_| {
                let x = DVec3::new(r() * 8.0 - 4.0, r() * 6.0 - 3.0, 8.0 + r() * 6.0);
                (project(x), project(rot * x + t))
            })
            .collect();
        let tx = DMat3::from_cols(
            DVec3::new(0.0, t.z, -t.y),
            DVec3::new(-t.z, 0.0, t.x),
            DVec3::new(t.y, -t.x, 0.0),
        );
        let ki = k.inverse();
        let f = ki.transpose() * tx * DMat3::from_quat(rot) * ki;
        (pairs, m3(f))
    }
}
