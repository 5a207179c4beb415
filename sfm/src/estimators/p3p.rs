//! Absolute pose from three bearing-point correspondences (Grunert 1841, in the form of
//! Haralick et al. 1994): the three depths from a quartic, then the rigid transform that moves
//! the three world points onto the three camera-frame points. Up to four solutions; RANSAC
//! picks by support. Residuals are squared angular-free image errors on the normalised plane.

use super::Estimator;
use geometry::Rigid3;
use glam::{DMat3, DQuat, DVec2, DVec3};

/// (unit bearing in the camera frame, world point).
pub type BearingPoint = (DVec3, DVec3);

/// `cam_from_world` from bearing-point correspondences.
pub struct P3P;

/// Real roots of `a4 x^4 + a3 x^3 + a2 x^2 + a1 x + a0`, polished by Newton steps.
pub fn quartic_roots(c: [f64; 5]) -> Vec<f64> {
    let [a4, a3, a2, a1, a0] = c;
    if a4.abs() < 1e-14 * (a3.abs() + a2.abs() + a1.abs() + a0.abs()).max(1e-300) {
        return vec![];
    }
    // Companion matrix of the monic polynomial.
    let m = nalgebra::Matrix4::new(
        -a3 / a4,
        -a2 / a4,
        -a1 / a4,
        -a0 / a4,
        1.0,
        0.0,
        0.0,
        0.0,
        0.0,
        1.0,
        0.0,
        0.0,
        0.0,
        0.0,
        1.0,
        0.0,
    );
    let p = |x: f64| (((a4 * x + a3) * x + a2) * x + a1) * x + a0;
    let dp = |x: f64| ((4.0 * a4 * x + 3.0 * a3) * x + 2.0 * a2) * x + a1;
    m.complex_eigenvalues()
        .iter()
        .filter(|z| z.im.abs() < 1e-6 * (1.0 + z.re.abs()))
        .map(|z| {
            let mut x = z.re;
            for _ in 0..4 {
                let d = dp(x);
                if d == 0.0 {
                    break;
                }
                x -= p(x) / d;
            }
            x
        })
        .collect()
}

/// The rotation and translation with `b_i = R a_i + t` for three (or more) point pairs
/// (Kabsch, no scale).
pub fn rigid_from_points(a: &[DVec3], b: &[DVec3]) -> Option<Rigid3> {
    let n = a.len() as f64;
    let ca = a.iter().copied().sum::<DVec3>() / n;
    let cb = b.iter().copied().sum::<DVec3>() / n;
    let mut h = nalgebra::Matrix3::<f64>::zeros();
    for (p, q) in a.iter().zip(b) {
        let (p, q) = (*p - ca, *q - cb);
        h += nalgebra::Vector3::new(q.x, q.y, q.z)
            * nalgebra::Vector3::new(p.x, p.y, p.z).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = nalgebra::Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * vt;
    let rm = DMat3::from_cols(
        DVec3::new(r[(0, 0)], r[(1, 0)], r[(2, 0)]),
        DVec3::new(r[(0, 1)], r[(1, 1)], r[(2, 1)]),
        DVec3::new(r[(0, 2)], r[(1, 2)], r[(2, 2)]),
    );
    let q = DQuat::from_mat3(&rm).normalize();
    Some(Rigid3::new(q, cb - q * ca))
}

impl Estimator for P3P {
    type Sample = BearingPoint;
    type Model = Rigid3;
    const MIN_SAMPLES: usize = 3;

    fn estimate(s: &[BearingPoint]) -> Vec<Rigid3> {
        if s.len() < 3 {
            return vec![];
        }
        let (f1, f2, f3) = (s[0].0.normalize(), s[1].0.normalize(), s[2].0.normalize());
        let (x1, x2, x3) = (s[0].1, s[1].1, s[2].1);
        let a2 = (x2 - x3).length_squared();
        let b2 = (x1 - x3).length_squared();
        let c2 = (x1 - x2).length_squared();
        if b2 < 1e-24 || a2 < 1e-24 || c2 < 1e-24 {
            return vec![];
        }
        let (ca, cb, cg) = (f2.dot(f3), f1.dot(f3), f1.dot(f2));
        let q = (a2 - c2) / b2;
        let p = (a2 + c2) / b2;
        let coeffs = [
            (q - 1.0).powi(2) - 4.0 * c2 / b2 * ca * ca,
            4.0 * (q * (1.0 - q) * cb - (1.0 - p) * ca * cg + 2.0 * c2 / b2 * ca * ca * cb),
            2.0 * (q * q - 1.0 + 2.0 * q * q * cb * cb + 2.0 * (b2 - c2) / b2 * ca * ca
                - 4.0 * p * ca * cb * cg
                + 2.0 * (b2 - a2) / b2 * cg * cg),
            4.0 * (-q * (1.0 + q) * cb + 2.0 * a2 / b2 * cg * cg * cb - (1.0 - p) * ca * cg),
            (1.0 + q).powi(2) - 4.0 * a2 / b2 * cg * cg,
        ];
        let mut out = Vec::new();
        for v in quartic_roots(coeffs) {
            let den = 2.0 * (cg - v * ca);
            if den.abs() < 1e-14 {
                continue;
            }
            let u = ((-1.0 + q) * v * v - 2.0 * q * cb * v + 1.0 + q) / den;
            let d = 1.0 + u * u - 2.0 * u * cg;
            if d <= 0.0 {
                continue;
            }
            let s1 = (c2 / d).sqrt();
            let (s2, s3) = (u * s1, v * s1);
            if s1 <= 0.0 || s2 <= 0.0 || s3 <= 0.0 {
                continue;
            }
            let cam = [f1 * s1, f2 * s2, f3 * s3];
            if let Some(pose) = rigid_from_points(&[x1, x2, x3], &cam) {
                out.push(pose);
            }
        }
        out
    }

    /// Squared distance on the normalised image plane between the bearing and the projected
    /// point (infinite behind the camera).
    fn residuals(pose: &Rigid3, s: &[BearingPoint], out: &mut Vec<f64>) {
        out.clear();
        out.extend(s.iter().map(|(f, x)| {
            let p = pose.transform_point(*x);
            if p.z <= 0.0 || f.z <= 0.0 {
                return f64::INFINITY;
            }
            (DVec2::new(p.x / p.z, p.y / p.z) - DVec2::new(f.x / f.z, f.y / f.z)).length_squared()
        }));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimators::ransac::{RansacOptions, lo_ransac};

    fn scene(n: usize, seed: u64) -> (Vec<BearingPoint>, Rigid3) {
        let mut s = seed;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let pose = Rigid3::new(
            DQuat::from_euler(glam::EulerRot::XYZ, r() - 0.5, r() - 0.5, 6.0 * r()).normalize(),
            DVec3::new(r() - 0.5, r() - 0.5, r() + 5.0),
        );
        let pts = (0..n)
            .map(|_| {
                let x = DVec3::new(r() * 6.0 - 3.0, r() * 6.0 - 3.0, r() * 2.0 - 1.0);
                (pose.transform_point(x).normalize(), x)
            })
            .collect();
        (pts, pose)
    }

    #[test]
    fn quartic_roots_are_found() {
        // (x - 1)(x + 2)(x - 0.5)(x - 3)
        let r = quartic_roots([1.0, -2.5, -4.0, 8.5, -3.0]);
        let mut r = r.clone();
        r.sort_by(f64::total_cmp);
        let want = [-2.0, 0.5, 1.0, 3.0];
        assert_eq!(r.len(), 4);
        for (a, b) in r.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{r:?}");
        }
    }

    #[test]
    fn three_points_recover_the_pose() {
        for seed in 0..30 {
            let (pts, pose) = scene(10, seed);
            let sols = P3P::estimate(&pts[..3]);
            let best = sols
                .iter()
                .map(|s| {
                    (s.translation - pose.translation).length()
                        + geometry::transform::rotation_angle_deg(s.rotation, pose.rotation)
                })
                .fold(f64::INFINITY, f64::min);
            assert!(
                best < 1e-6,
                "seed {seed}: {} solutions, best off by {best}",
                sols.len()
            );
        }
    }

    #[test]
    fn ransac_registers_among_40_percent_outliers() {
        let (mut pts, pose) = scene(150, 3);
        let mut s = 8u64;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let outlier: Vec<bool> = pts
            .iter_mut()
            .map(|p| {
                if r() < 0.4 {
                    p.0 = DVec3::new(r() - 0.5, r() - 0.5, 1.0).normalize();
                    true
                } else {
                    false
                }
            })
            .collect();
        let rep = lo_ransac::<P3P>(
            &pts,
            &RansacOptions {
                max_error_px: 1e-3,
                ..Default::default()
            },
        );
        assert_eq!(rep.inliers, outlier.iter().map(|o| !o).collect::<Vec<_>>());
        let m = rep.model.unwrap();
        assert!((m.translation - pose.translation).length() < 1e-6);
    }
}
