//! LO-RANSAC (Chum, Matas and Kittler 2003): random minimal samples, and each time a sample
//! beats the best so far, local optimisation by least squares on its inliers (repeated while
//! the support grows). The number of iterations adapts to the inlier ratio at the requested
//! confidence. Seeded: the same inputs and seed give the same model.

use super::Estimator;
use rand::SeedableRng;
use rand::rngs::StdRng;

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RansacOptions {
    /// Inlier threshold on the residual (px; compared squared).
    pub max_error_px: f64,
    /// Probability of having drawn one all-inlier sample when stopping.
    pub confidence: f64,
    pub min_iterations: usize,
    pub max_iterations: usize,
    /// Least-squares refits per local optimisation.
    pub local_iterations: usize,
    pub seed: u64,
}

impl Default for RansacOptions {
    fn default() -> Self {
        RansacOptions {
            max_error_px: 4.0,
            confidence: 0.999,
            min_iterations: 50,
            max_iterations: 10_000,
            local_iterations: 4,
            seed: 0,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct RansacReport<M> {
    pub model: Option<M>,
    pub inliers: Vec<bool>,
    pub num_inliers: usize,
    pub iterations: usize,
}

fn support<E: Estimator>(
    m: &E::Model,
    pairs: &[E::Sample],
    t2: f64,
    r: &mut Vec<f64>,
) -> (usize, f64) {
    E::residuals(m, pairs, r);
    let (mut n, mut cost) = (0, 0.0);
    for e in r.iter() {
        // MSAC cost: inliers pay their residual, outliers the threshold.
        if *e <= t2 {
            n += 1;
            cost += e;
        } else {
            cost += t2;
        }
    }
    (n, cost)
}

/// Iterations needed to draw an all-inlier sample of `k` with probability `p`.
fn needed(inlier_ratio: f64, k: usize, p: f64) -> usize {
    let good = inlier_ratio.powi(k as i32);
    if good <= 0.0 {
        return usize::MAX;
    }
    if good >= 1.0 {
        return 1;
    }
    ((1.0 - p).ln() / (1.0 - good).ln()).ceil() as usize
}

/// Robustly fits `E` to `pairs`.
pub fn lo_ransac<E: Estimator>(pairs: &[E::Sample], o: &RansacOptions) -> RansacReport<E::Model> {
    let n = pairs.len();
    let mut report = RansacReport {
        model: None,
        inliers: vec![false; n],
        num_inliers: 0,
        iterations: 0,
    };
    if n < E::MIN_SAMPLES {
        return report;
    }
    let t2 = o.max_error_px * o.max_error_px;
    let mut rng = StdRng::seed_from_u64(o.seed);
    let mut r = Vec::with_capacity(n);
    let mut best_cost = f64::INFINITY;
    let mut best: Option<E::Model> = None;
    let mut sample = Vec::with_capacity(E::MIN_SAMPLES);
    let mut limit = o.max_iterations;
    let mut it = 0;
    while it < limit.max(o.min_iterations).min(o.max_iterations) {
        it += 1;
        sample.clear();
        for i in rand::seq::index::sample(&mut rng, n, E::MIN_SAMPLES) {
            sample.push(pairs[i]);
        }
        for m in E::estimate(&sample) {
            let (k, cost) = support::<E>(&m, pairs, t2, &mut r);
            if cost >= best_cost {
                continue;
            }
            // Local optimisation: refit on the inliers while it lowers the cost.
            let (mut m, mut k, mut cost) = (m, k, cost);
            for _ in 0..o.local_iterations {
                let inl: Vec<E::Sample> = pairs
                    .iter()
                    .zip(&r)
                    .filter(|(_, e)| **e <= t2)
                    .map(|(p, _)| *p)
                    .collect();
                let Some(m2) = E::estimate(&inl).into_iter().next() else {
                    break;
                };
                let (k2, c2) = support::<E>(&m2, pairs, t2, &mut r);
                if c2 >= cost {
                    // Restore the residuals of the kept model.
                    support::<E>(&m, pairs, t2, &mut r);
                    break;
                }
                (m, k, cost) = (m2, k2, c2);
            }
            best_cost = cost;
            best = Some(m);
            limit = needed(k as f64 / n as f64, E::MIN_SAMPLES, o.confidence);
        }
    }
    report.iterations = it;
    if let Some(m) = best {
        E::residuals(&m, pairs, &mut r);
        for (flag, e) in report.inliers.iter_mut().zip(&r) {
            *flag = *e <= t2;
        }
        report.num_inliers = report.inliers.iter().filter(|f| **f).count();
        report.model = Some(m);
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimators::fundamental::EightPoint;
    use crate::estimators::homography::FourPoint;
    use crate::estimators::tests::two_view;
    use glam::DVec2;

    /// Replaces 40 % of the correspondences by random pixels; returns the outlier mask.
    fn corrupt(pairs: &mut [(DVec2, DVec2)], seed: u64) -> Vec<bool> {
        let mut s = seed;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        pairs
            .iter_mut()
            .map(|p| {
                if r() < 0.4 {
                    p.1 = DVec2::new(r() * 1000.0, r() * 800.0);
                    true
                } else {
                    false
                }
            })
            .collect()
    }

    #[test]
    fn ransac_finds_the_fundamental_matrix_among_40_percent_outliers() {
        let (mut pairs, f_true) = two_view(200, 5);
        let outlier = corrupt(&mut pairs, 9);
        let rep = lo_ransac::<EightPoint>(
            &pairs,
            &RansacOptions {
                max_error_px: 1.0,
                ..Default::default()
            },
        );
        let f = rep.model.unwrap();
        let ft = f_true / f_true.norm();
        assert!((f - ft).norm().min((f + ft).norm()) < 1e-6, "{f} vs {ft}");
        // The mask is right, but for outliers that fell on their epipolar line by chance.
        for (i, (inl, out)) in rep.inliers.iter().zip(&outlier).enumerate() {
            if !out {
                assert!(inl, "inlier {i} rejected");
            }
        }
        let wrong = rep
            .inliers
            .iter()
            .zip(&outlier)
            .filter(|(i, o)| **i && **o)
            .count();
        assert!(wrong <= 3, "{wrong} outliers accepted");
        // Seeded: the same again.
        let again = lo_ransac::<EightPoint>(
            &pairs,
            &RansacOptions {
                max_error_px: 1.0,
                ..Default::default()
            },
        );
        assert_eq!(again, rep);
    }

    #[test]
    fn ransac_finds_a_homography_among_40_percent_outliers() {
        let h_true = nalgebra::Matrix3::new(0.9, 0.1, 30.0, -0.05, 1.05, 12.0, 2e-4, 1e-4, 1.0);
        let mut pairs: Vec<(DVec2, DVec2)> = (0..150)
            .map(|k| {
                let p = DVec2::new((k * 53 % 700) as f64 + 0.25, (k * 29 % 500) as f64 + 0.5);
                let q = h_true * nalgebra::Vector3::new(p.x, p.y, 1.0);
                (p, DVec2::new(q.x / q.z, q.y / q.z))
            })
            .collect();
        let outlier = corrupt(&mut pairs, 4);
        let rep = lo_ransac::<FourPoint>(
            &pairs,
            &RansacOptions {
                max_error_px: 1.0,
                ..Default::default()
            },
        );
        assert_eq!(rep.inliers, outlier.iter().map(|o| !o).collect::<Vec<_>>());
        let h = rep.model.unwrap();
        let ht = h_true / h_true.norm();
        assert!((h - ht).norm().min((h + ht).norm()) < 1e-9);
    }
}
