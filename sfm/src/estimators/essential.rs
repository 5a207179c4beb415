//! The essential matrix from five calibrated correspondences (Stewénius, Engels and Nistér
//! 2006: the Gröbner-basis form used by COLMAP), and the relative pose it encodes.
//!
//! The five epipolar constraints leave `E = x X + y Y + z Z + W` (the null space of a 5 x 9
//! system). `det E = 0` and the nine trace constraints `2 E E^T E - tr(E E^T) E = 0` are ten
//! cubics in (x, y, z) over twenty monomials; Gauss-Jordan elimination expresses the six cubic
//! monomials that contain x in the ten of degree <= 2, which is the action matrix of
//! multiplication by x. Its real eigenvectors are the monomial vectors of the solutions. The
//! polynomial coefficients are computed here by multiplying polynomials, not hard-coded.
//!
//! Points are normalised image coordinates (`K^-1 x`, undistorted); `x2^T E x1 = 0`.

use super::Estimator;
use glam::DVec2;
use nalgebra::{DMatrix, Matrix3, SMatrix, Vector3};

/// Monomials of degree <= 3 in (x, y, z), cubic first, in the order the elimination needs:
/// the six cubics with x, the four without, then degree 2, 1, 0 (the basis B).
const MONOMIALS: [(u8, u8, u8); 20] = [
    (3, 0, 0),
    (2, 1, 0),
    (2, 0, 1),
    (1, 2, 0),
    (1, 1, 1),
    (1, 0, 2),
    (0, 3, 0),
    (0, 2, 1),
    (0, 1, 2),
    (0, 0, 3),
    (2, 0, 0),
    (1, 1, 0),
    (1, 0, 1),
    (0, 2, 0),
    (0, 1, 1),
    (0, 0, 2),
    (1, 0, 0),
    (0, 1, 0),
    (0, 0, 1),
    (0, 0, 0),
];

fn index(e: (u8, u8, u8)) -> usize {
    MONOMIALS.iter().position(|m| *m == e).expect("degree <= 3")
}

/// A polynomial of degree <= 3, coefficients in `MONOMIALS` order.
#[derive(Clone, Copy)]
struct Poly([f64; 20]);

impl Poly {
    fn linear(x: f64, y: f64, z: f64, c: f64) -> Poly {
        let mut p = [0.0; 20];
        p[index((1, 0, 0))] = x;
        p[index((0, 1, 0))] = y;
        p[index((0, 0, 1))] = z;
        p[index((0, 0, 0))] = c;
        Poly(p)
    }
    fn mul(&self, o: &Poly) -> Poly {
        let mut p = [0.0; 20];
        for (i, a) in self.0.iter().enumerate() {
            if *a == 0.0 {
                continue;
            }
            for (j, b) in o.0.iter().enumerate() {
                if *b == 0.0 {
                    continue;
                }
                let (ma, mb) = (MONOMIALS[i], MONOMIALS[j]);
                let e = (ma.0 + mb.0, ma.1 + mb.1, ma.2 + mb.2);
                assert!(e.0 + e.1 + e.2 <= 3, "product exceeds degree 3");
                p[index(e)] += a * b;
            }
        }
        Poly(p)
    }
    fn add(&self, o: &Poly) -> Poly {
        Poly(std::array::from_fn(|k| self.0[k] + o.0[k]))
    }
    fn scale(&self, s: f64) -> Poly {
        Poly(self.0.map(|v| v * s))
    }
}

/// `x2^T E x1 = 0`, five or more normalised correspondences.
pub struct FivePoint;

impl FivePoint {
    fn solve(pairs: &[(DVec2, DVec2)]) -> Vec<Matrix3<f64>> {
        // Null space of the epipolar constraints (rows: q2 (x) q1, E row-major).
        let mut a = DMatrix::<f64>::zeros(pairs.len().max(9), 9);
        for (r, (p, q)) in pairs.iter().enumerate() {
            let (x1, x2) = ([p.x, p.y, 1.0], [q.x, q.y, 1.0]);
            for i in 0..3 {
                for j in 0..3 {
                    a[(r, 3 * i + j)] = x2[i] * x1[j];
                }
            }
        }
        let svd = a.svd(false, true);
        let Some(vt) = svd.v_t else { return vec![] };
        // The right singular vectors of the four smallest singular values.
        let mut order: Vec<usize> = (0..9).collect();
        order.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
        let basis: Vec<[f64; 9]> = order[5..9]
            .iter()
            .map(|&k| std::array::from_fn(|c| vt[(k, c)]))
            .collect();
        let (bx, by, bz, bw) = (basis[0], basis[1], basis[2], basis[3]);
        let e: [[Poly; 3]; 3] = std::array::from_fn(|i| {
            std::array::from_fn(|j| {
                let k = 3 * i + j;
                Poly::linear(bx[k], by[k], bz[k], bw[k])
            })
        });
        let zero = Poly([0.0; 20]);
        let mut eqs: Vec<Poly> = Vec::with_capacity(10);
        // det E.
        let det = e[0][0]
            .mul(
                &e[1][1]
                    .mul(&e[2][2])
                    .add(&e[1][2].mul(&e[2][1]).scale(-1.0)),
            )
            .add(
                &e[0][1].mul(
                    &e[1][2]
                        .mul(&e[2][0])
                        .add(&e[1][0].mul(&e[2][2]).scale(-1.0)),
                ),
            )
            .add(
                &e[0][2].mul(
                    &e[1][0]
                        .mul(&e[2][1])
                        .add(&e[1][1].mul(&e[2][0]).scale(-1.0)),
                ),
            );
        eqs.push(det);
        // E E^T is quadratic; the trace constraint cubic.
        let mut eet = [[zero; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                let mut s = zero;
                for k in 0..3 {
                    s = s.add(&e[i][k].mul(&e[j][k]));
                }
                eet[i][j] = s;
            }
        }
        let trace = eet[0][0].add(&eet[1][1]).add(&eet[2][2]);
        for i in 0..3 {
            for j in 0..3 {
                let mut s = zero;
                for k in 0..3 {
                    s = s.add(&eet[i][k].mul(&e[k][j]).scale(2.0));
                }
                eqs.push(s.add(&trace.mul(&e[i][j]).scale(-1.0)));
            }
        }
        // Gauss-Jordan on the 10 x 20 coefficient matrix, pivoting over the ten cubic columns.
        let mut m = SMatrix::<f64, 10, 20>::zeros();
        for (r, p) in eqs.iter().enumerate() {
            for c in 0..20 {
                m[(r, c)] = p.0[c];
            }
        }
        for c in 0..10 {
            let (mut piv, mut best) = (c, m[(c, c)].abs());
            for r in c + 1..10 {
                if m[(r, c)].abs() > best {
                    best = m[(r, c)].abs();
                    piv = r;
                }
            }
            if best < 1e-12 {
                return vec![];
            }
            m.swap_rows(c, piv);
            let d = m[(c, c)];
            for k in 0..20 {
                m[(c, k)] /= d;
            }
            for r in 0..10 {
                if r != c {
                    let f = m[(r, c)];
                    if f != 0.0 {
                        for k in 0..20 {
                            m[(r, k)] -= f * m[(c, k)];
                        }
                    }
                }
            }
        }
        // Row i of the action matrix: x * B_i in terms of B (B = monomials 10..20).
        // Cubic monomial c (row c after elimination) = -sum_k m[c, 10 + k] B_k.
        let mut act = SMatrix::<f64, 10, 10>::zeros();
        let times_x = |b: (u8, u8, u8)| (b.0 + 1, b.1, b.2);
        for (i, b) in MONOMIALS[10..].iter().enumerate() {
            let target = index(times_x(*b));
            if target < 10 {
                for k in 0..10 {
                    act[(i, k)] = -m[(target, 10 + k)];
                }
            } else {
                act[(i, target - 10)] = 1.0;
            }
        }
        let (ix, iy, iz, i1) = (
            index((1, 0, 0)) - 10,
            index((0, 1, 0)) - 10,
            index((0, 0, 1)) - 10,
            index((0, 0, 0)) - 10,
        );
        let mut out = Vec::new();
        // nalgebra's plain `complex_eigenvalues` iterates without bound, and a near-degenerate
        // sample (seen on blurred images) never converged: bound the QR iterations and give up
        // on the sample (RANSAC draws another).
        if !act.iter().all(|v| v.is_finite()) {
            return out;
        }
        let Some(schur) = nalgebra::linalg::Schur::try_new(act, 1e-14, 10_000) else {
            return out;
        };
        for lambda in schur.complex_eigenvalues().iter() {
            if lambda.im.abs() > 1e-8 * (1.0 + lambda.re.abs()) {
                continue;
            }
            // The eigenvector: the null vector of (A - lambda I).
            let shifted = act - SMatrix::<f64, 10, 10>::identity() * lambda.re;
            let svd = shifted.svd(false, true);
            let Some(vt) = svd.v_t else { continue };
            let (mut k, mut min) = (0, f64::INFINITY);
            for (i, s) in svd.singular_values.iter().enumerate() {
                if *s < min {
                    min = *s;
                    k = i;
                }
            }
            let v = vt.row(k);
            if v[i1].abs() < 1e-12 {
                continue;
            }
            let (x, y, z) = (v[ix] / v[i1], v[iy] / v[i1], v[iz] / v[i1]);
            let em = Matrix3::from_fn(|r, c| {
                let k = 3 * r + c;
                x * bx[k] + y * by[k] + z * bz[k] + bw[k]
            });
            let n = em.norm();
            if n > 0.0 && n.is_finite() {
                out.push(em / n);
            }
        }
        out
    }
}

impl Estimator for FivePoint {
    type Sample = (DVec2, DVec2);
    type Model = Matrix3<f64>;
    const MIN_SAMPLES: usize = 5;

    fn estimate(pairs: &[(DVec2, DVec2)]) -> Vec<Matrix3<f64>> {
        if pairs.len() < 5 {
            return vec![];
        }
        if pairs.len() == 5 {
            return Self::solve(pairs);
        }
        // Non-minimal (local optimisation): the least-squares E of the 8-point system, projected
        // onto the essential manifold (two equal singular values, one zero).
        let Some(f) = super::fundamental::EightPoint::estimate(pairs)
            .into_iter()
            .next()
        else {
            return Self::solve(&pairs[..5]);
        };
        let svd = f.svd(true, true);
        let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
            return vec![];
        };
        let e = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0)) * vt;
        vec![e / e.norm()]
    }

    fn residuals(e: &Matrix3<f64>, pairs: &[(DVec2, DVec2)], out: &mut Vec<f64>) {
        super::fundamental::EightPoint::residuals(e, pairs, out);
    }
}

/// The four (R, t) an essential matrix factors into, `x2 ~ R x1 + t`, |t| = 1.
pub fn decompose(e: &Matrix3<f64>) -> Vec<(Matrix3<f64>, Vector3<f64>)> {
    let svd = e.svd(true, true);
    let (Some(mut u), Some(mut vt)) = (svd.u, svd.v_t) else {
        return vec![];
    };
    if u.determinant() < 0.0 {
        u = -u;
    }
    if vt.determinant() < 0.0 {
        vt = -vt;
    }
    let w = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let r1 = u * w * vt;
    let r2 = u * w.transpose() * vt;
    let t = u.column(2).into_owned();
    vec![(r1, t), (r1, -t), (r2, t), (r2, -t)]
}

/// Triangulates a normalised correspondence for cameras `[I | 0]` and `[R | t]` (midpoint of
/// the two rays); returns the point in camera 1's frame.
pub fn triangulate_midpoint(
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    a: DVec2,
    b: DVec2,
) -> Option<Vector3<f64>> {
    let d1 = Vector3::new(a.x, a.y, 1.0);
    // Camera 2's centre and ray in camera 1's frame.
    let c2 = -(r.transpose() * t);
    let d2 = r.transpose() * Vector3::new(b.x, b.y, 1.0);
    // Solve s d1 - u d2 = c2 in least squares.
    let m = nalgebra::Matrix3x2::from_columns(&[d1, -d2]);
    let mtm = m.transpose() * m;
    let st = mtm.try_inverse()? * (m.transpose() * c2);
    let p1 = d1 * st[0];
    let p2 = c2 + d2 * st[1];
    Some((p1 + p2) * 0.5)
}

/// The pose among `decompose(e)` with the most correspondences in front of both cameras, and
/// that count.
pub fn recover_pose(
    e: &Matrix3<f64>,
    pairs: &[(DVec2, DVec2)],
) -> Option<(Matrix3<f64>, Vector3<f64>, usize)> {
    decompose(e)
        .into_iter()
        .map(|(r, t)| {
            let n = pairs
                .iter()
                .filter(|(a, b)| {
                    triangulate_midpoint(&r, &t, *a, *b)
                        .is_some_and(|p| p.z > 0.0 && (r * p + t).z > 0.0)
                })
                .count();
            (r, t, n)
        })
        .max_by_key(|c| c.2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DQuat, DVec3};

    /// Normalised correspondences of random points for x2 = R x1 + t.
    fn calibrated(n: usize, seed: u64) -> (Vec<(DVec2, DVec2)>, Matrix3<f64>, Vector3<f64>) {
        let mut s = seed;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let q = DQuat::from_euler(
            glam::EulerRot::XYZ,
            0.1 * r() - 0.05,
            0.3 * r() - 0.15,
            0.2 * r() - 0.1,
        );
        let t = DVec3::new(r() - 0.5, r() - 0.5, 0.3 * (r() - 0.5)).normalize();
        let pairs = (0..n)
            .map(|_| {
                let x = DVec3::new(r() * 4.0 - 2.0, r() * 3.0 - 1.5, 4.0 + r() * 6.0);
                let y = q * x + t;
                (
                    DVec2::new(x.x / x.z, x.y / x.z),
                    DVec2::new(y.x / y.z, y.y / y.z),
                )
            })
            .collect();
        let rm = Matrix3::from_column_slice(&glam::DMat3::from_quat(q).to_cols_array());
        (pairs, rm, Vector3::new(t.x, t.y, t.z))
    }

    #[test]
    fn five_points_recover_the_true_essential_matrix_and_pose() {
        for seed in 0..20 {
            let (pairs, r_true, t_true) = calibrated(30, seed);
            let tx = Matrix3::new(
                0.0, -t_true.z, t_true.y, t_true.z, 0.0, -t_true.x, -t_true.y, t_true.x, 0.0,
            );
            let e_true = tx * r_true;
            let e_true = e_true / e_true.norm();
            let sols = FivePoint::estimate(&pairs[..5]);
            assert!(
                !sols.is_empty() && sols.len() <= 10,
                "seed {seed}: {} solutions",
                sols.len()
            );
            let best = sols
                .iter()
                .map(|e| (e - e_true).norm().min((e + e_true).norm()))
                .fold(f64::INFINITY, f64::min);
            assert!(best < 1e-6, "seed {seed}: closest solution off by {best}");
            // The right solution explains all 30 points; its pose is the true one.
            let e = sols
                .iter()
                .min_by(|a, b| {
                    let d = |e: &Matrix3<f64>| (e - e_true).norm().min((e + e_true).norm());
                    d(a).total_cmp(&d(b))
                })
                .unwrap();
            let (r, t, n) = recover_pose(e, &pairs).unwrap();
            assert_eq!(n, 30, "seed {seed}");
            assert!((r - r_true).norm() < 1e-6, "seed {seed}");
            assert!((t - t_true).norm() < 1e-6, "seed {seed}");
        }
    }

    #[test]
    fn ransac_finds_the_essential_matrix_among_40_percent_outliers() {
        let (mut pairs, r_true, t_true) = calibrated(200, 77);
        let mut s = 5u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let outlier: Vec<bool> = pairs
            .iter_mut()
            .map(|p| {
                if rnd() < 0.4 {
                    p.1 = DVec2::new(rnd() - 0.5, rnd() - 0.5);
                    true
                } else {
                    false
                }
            })
            .collect();
        // 1 px at a focal length of 1000 px.
        let o = super::super::ransac::RansacOptions {
            max_error_px: 1e-3,
            ..Default::default()
        };
        let rep = super::super::ransac::lo_ransac::<FivePoint>(&pairs, &o);
        let e = rep.model.unwrap();
        for (inl, out) in rep.inliers.iter().zip(&outlier) {
            if !out {
                assert!(inl);
            }
        }
        let wrong = rep
            .inliers
            .iter()
            .zip(&outlier)
            .filter(|(i, o)| **i && **o)
            .count();
        assert!(wrong <= 3, "{wrong}");
        let inl: Vec<(DVec2, DVec2)> = pairs
            .iter()
            .zip(&rep.inliers)
            .filter(|(_, i)| **i)
            .map(|(p, _)| *p)
            .collect();
        let (r, t, _) = recover_pose(&e, &inl).unwrap();
        assert!((r - r_true).norm() < 1e-6 && (t - t_true).norm() < 1e-6);
    }
}
