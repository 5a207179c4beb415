//! What a GNSS receiver on the aircraft reports for each exposure: the true camera centre plus
//! the receiver's error, as receivers err (white noise per axis, one bias per flight, a random
//! walk along the flight, a trigger latency), and the accuracy it states, which may differ from
//! what it delivers.

use crate::def::GnssDef;
use crate::noise::derive_seed;
use geometry::DVec3;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};

/// Seed stages of the draws (the per-image white noise keeps the renderer's stage).
const STAGE_BIAS: u64 = 0x6b1a5;
const STAGE_DRIFT: u64 = 0xd21f7;

/// The reported position of each exposure, in flight order. `white(i)` gives image `i`'s three
/// standard-normal draws (the dataset writer's per-image stream).
pub fn reported_centres(
    g: &GnssDef,
    centres: &[DVec3],
    seed: u64,
    white: impl Fn(usize) -> DVec3,
) -> Vec<DVec3> {
    let axes = |xy: f64, z: f64| DVec3::new(xy, xy, z);
    let white_sigma = axes(g.sigma_m, g.sigma_z_m.unwrap_or(g.sigma_m));
    let bias = normal3(&mut StdRng::seed_from_u64(derive_seed(seed, &[STAGE_BIAS])))
        * axes(g.bias_xy_m, g.bias_z_m);
    let drift_rate = axes(g.drift_xy_m_per_sqrt_s, g.drift_z_m_per_sqrt_s);
    let mut drift_rng = StdRng::seed_from_u64(derive_seed(seed, &[STAGE_DRIFT]));
    let mut drift = DVec3::ZERO;
    let mut out = Vec::with_capacity(centres.len());
    for (i, c) in centres.iter().enumerate() {
        if i > 0 {
            let dt = centres[i].distance(centres[i - 1]) / g.speed_m_s;
            drift += normal3(&mut drift_rng) * drift_rate * dt.sqrt();
        }
        // The fix taken latency_s before the shutter: behind the camera along its track.
        let lag = -travel_direction(centres, i) * g.speed_m_s * g.latency_s;
        out.push(*c + white(i) * white_sigma + bias + drift + lag);
    }
    out
}

fn normal3(rng: &mut StdRng) -> DVec3 {
    DVec3::new(
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
    )
}

/// Unit direction of travel at exposure `i` (central difference; zero for a single image).
fn travel_direction(centres: &[DVec3], i: usize) -> DVec3 {
    let prev = centres[i.saturating_sub(1)];
    let next = centres[(i + 1).min(centres.len() - 1)];
    (next - prev).normalize_or_zero()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn def() -> GnssDef {
        GnssDef {
            sigma_m: 0.0,
            ..GnssDef::default()
        }
    }

    fn line(n: usize) -> Vec<DVec3> {
        (0..n)
            .map(|i| DVec3::new(i as f64 * 10.0, 0.0, 100.0))
            .collect()
    }

    #[test]
    fn an_exact_receiver_reports_the_true_centres() {
        let c = line(5);
        assert_eq!(reported_centres(&def(), &c, 1, |_| DVec3::ONE), c);
    }

    #[test]
    fn a_bias_is_one_offset_for_the_whole_flight() {
        let g = GnssDef {
            bias_xy_m: 2.0,
            bias_z_m: 3.0,
            ..def()
        };
        let c = line(6);
        let r = reported_centres(&g, &c, 7, |_| DVec3::ZERO);
        let d0 = r[0] - c[0];
        assert!(d0.length() > 1e-3);
        for (a, b) in r.iter().zip(&c) {
            assert!(((*a - *b) - d0).length() < 1e-12);
        }
    }

    #[test]
    fn latency_puts_the_fix_behind_the_camera_by_speed_times_latency() {
        let g = GnssDef {
            latency_s: 0.1,
            speed_m_s: 8.0,
            ..def()
        };
        let c = line(4);
        let r = reported_centres(&g, &c, 1, |_| DVec3::ZERO);
        for (a, b) in r.iter().zip(&c) {
            assert!(((*a - *b) - DVec3::new(-0.8, 0.0, 0.0)).length() < 1e-12);
        }
    }

    #[test]
    fn drift_grows_like_the_square_root_of_time() {
        let g = GnssDef {
            drift_xy_m_per_sqrt_s: 0.1,
            speed_m_s: 10.0,
            ..def()
        };
        let c = line(401);
        // Over many seeds, the variance of the x error after 400 s is 0.1^2 * 400 = 4 m^2.
        let var: f64 = (0..300)
            .map(|s| {
                let r = reported_centres(&g, &c, s, |_| DVec3::ZERO);
                assert_eq!(r[0], c[0], "no drift at the first exposure");
                (r[400] - c[400]).x.powi(2)
            })
            .sum::<f64>()
            / 300.0;
        assert!((var - 4.0).abs() < 1.0, "variance {var}");
    }
}
