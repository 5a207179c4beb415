//! Least median of squares (Rousseeuw 1984): the model whose median squared residual is
//! smallest over random minimal samples, and the noise scale that median implies. It needs no
//! inlier threshold, which is what the georegistration lacks: whether a receiver errs by 2 cm
//! or 3 m is what it must find out from the data. Breaks down beyond half outliers.

use super::Estimator;
use rand::SeedableRng;
use rand::rngs::StdRng;

/// The LMedS fit: the least-squares refit on the inliers, which pairs they are, and the
/// robust scale of the residuals.
#[derive(Debug, Clone, PartialEq)]
pub struct LmedsReport<M> {
    pub model: M,
    pub inliers: Vec<bool>,
    pub num_inliers: usize,
    /// Robust residual scale (the residuals' units): from the best median, with Rousseeuw's
    /// small-sample factor, for residuals with `dims` Gaussian components per sample.
    pub scale: f64,
    /// Inlier bound used: `cutoff` x scale, at least the caller's floor.
    pub max_error: f64,
}

/// Median of the chi-square distribution with 1, 2 and 3 degrees of freedom: the median
/// squared residual of a `dims`-component Gaussian is sigma^2 times this.
fn chi2_median(dims: usize) -> f64 {
    match dims {
        1 => 0.454_936,
        2 => 1.386_294,
        _ => 2.365_974,
    }
}

/// Fits `E` to `samples` by least median of squares over `iterations` seeded minimal samples;
/// inliers are those within `cutoff` robust scales (or `min_max_error`, if larger), refitted
/// by least squares. `None` when fewer than `E::MIN_SAMPLES + 1` samples or every sample is
/// degenerate.
pub fn lmeds<E: Estimator>(
    samples: &[E::Sample],
    dims: usize,
    cutoff: f64,
    min_max_error: f64,
    iterations: usize,
    seed: u64,
) -> Option<LmedsReport<E::Model>> {
    let n = samples.len();
    if n <= E::MIN_SAMPLES {
        return None;
    }
    let mut rng = StdRng::seed_from_u64(seed);
    let mut r = Vec::with_capacity(n);
    let mut best: Option<(f64, E::Model)> = None;
    let mut minimal = Vec::with_capacity(E::MIN_SAMPLES);
    for _ in 0..iterations {
        minimal.clear();
        minimal.extend(
            rand::seq::index::sample(&mut rng, n, E::MIN_SAMPLES)
                .into_iter()
                .map(|i| samples[i]),
        );
        for m in E::estimate(&minimal) {
            let med = median_of::<E>(&m, samples, &mut r);
            if best.as_ref().is_none_or(|(b, _)| med < *b) {
                best = Some((med, m));
            }
        }
    }
    let (med, model) = best?;
    let correction = 1.0 + 5.0 / (n - E::MIN_SAMPLES) as f64;
    let scale = correction * (med / chi2_median(dims)).sqrt();
    let max_error = (cutoff * scale).max(min_max_error);
    E::residuals(&model, samples, &mut r);
    let inliers: Vec<bool> = r.iter().map(|e| e.sqrt() <= max_error).collect();
    let kept: Vec<E::Sample> = samples
        .iter()
        .zip(&inliers)
        .filter(|(_, i)| **i)
        .map(|(s, _)| *s)
        .collect();
    let model = E::estimate(&kept).into_iter().next().unwrap_or(model);
    Some(LmedsReport {
        num_inliers: kept.len(),
        model,
        inliers,
        scale,
        max_error,
    })
}

fn median_of<E: Estimator>(m: &E::Model, samples: &[E::Sample], r: &mut Vec<f64>) -> f64 {
    E::residuals(m, samples, r);
    let mid = r.len() / 2;
    *r.select_nth_unstable_by(mid, f64::total_cmp).1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimators::sim3::Sim3Estimator;
    use geometry::Sim3;
    use glam::{DQuat, DVec3};

    #[test]
    fn finds_the_similarity_and_the_noise_scale_without_a_threshold() {
        let truth = Sim3::new(
            20.0,
            DQuat::from_rotation_z(0.4),
            DVec3::new(50.0, 10.0, 100.0),
        );
        let mut s = 3u64;
        let mut gauss = || {
            // Box-Muller from the suite's LCG.
            let (u, v) = (crate::bundle::lcg(&mut s), crate::bundle::lcg(&mut s));
            (-2.0 * u.max(1e-12).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        for sigma in [0.02, 2.0] {
            let mut pairs = Vec::new();
            for k in 0..80 {
                let a = DVec3::new((k % 10) as f64, (k / 10) as f64, 0.05 * (k % 7) as f64);
                let mut b =
                    truth.transform_point(a) + DVec3::new(gauss(), gauss(), gauss()) * sigma;
                if k % 10 == 3 {
                    b += DVec3::new(0.0, 0.0, 40.0 * sigma); // blunders
                }
                pairs.push((a, b));
            }
            let rep = lmeds::<Sim3Estimator>(&pairs, 3, 3.4, 0.0, 300, 1).unwrap();
            assert!(
                (rep.scale / sigma - 1.0).abs() < 0.3,
                "sigma {sigma}: scale {}",
                rep.scale
            );
            for (k, inlier) in rep.inliers.iter().enumerate() {
                if k % 10 == 3 {
                    assert!(!inlier, "sigma {sigma}: blunder {k} kept");
                }
            }
            assert!(rep.num_inliers >= 65, "{}", rep.num_inliers);
            let c = rep.model.transform_point(DVec3::ZERO) - truth.transform_point(DVec3::ZERO);
            assert!(c.length() < 0.5 * sigma, "sigma {sigma}: {c}");
        }
    }
}
