//! How much the GNSS priors are trusted: what `priors/gnss.csv` states, what their residuals
//! show (variance component estimation, as the tie points' sigma is estimated), and the larger
//! of the two, never below the best a receiver delivers. A receiver that claims 2 cm and
//! delivers 1 m is weighted as 1 m; one that states nothing is weighted as it behaves.

use geometry::DVec3;

/// The GNSS priors' accuracy, stated, estimated and used (per axis: horizontal, vertical; m).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct GnssAccuracy {
    /// Median over the priors that state one; `None` when the file states none.
    pub stated_sigma_m: Option<[f64; 2]>,
    /// Each estimate from the residuals, one per re-weighting in the final adjustment.
    pub estimated_sigma_m: Vec<[f64; 2]>,
    /// The sigma the last pass weighted the priors by (median over the priors).
    pub used_sigma_m: Option<[f64; 2]>,
    /// The fixes' common error the final adjustment estimated (m; east, north, up), where
    /// control points let it (`bundle::GnssShift`).
    pub shift_m: Option<[f64; 3]>,
    /// Priors in the last pass.
    pub priors: usize,
    /// Priors dropped for disagreeing with the block beyond the outlier bound (the
    /// georegistration's and the final adjustment's).
    pub dropped: usize,
}

/// Median of a 2-D Gaussian's norm (Rayleigh: sigma sqrt(2 ln 2)) and of a 1-D one's
/// absolute value, in sigmas.
const RAYLEIGH_MEDIAN: f64 = 1.177_410_022_5;
const HALF_NORMAL_MEDIAN: f64 = 0.674_489_750_2;

/// Robust per-axis sigma (horizontal, vertical) of the priors' residuals, corrected for the
/// `absorbed` unknowns the adjustment fitted to them (7 when they alone hold the datum).
/// `None` below five residuals.
pub fn estimate(residuals: &[DVec3], absorbed: usize) -> Option<[f64; 2]> {
    let n = residuals.len();
    if n < 5 {
        return None;
    }
    let median = |mut v: Vec<f64>| {
        let mid = v.len() / 2;
        *v.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    let h = median(residuals.iter().map(|r| r.truncate().length()).collect());
    let v = median(residuals.iter().map(|r| r.z.abs()).collect());
    let dof = (3 * n) as f64 / (3 * n).saturating_sub(absorbed).max(1) as f64;
    Some([
        h / RAYLEIGH_MEDIAN * dof.sqrt(),
        v / HALF_NORMAL_MEDIAN * dof.sqrt(),
    ])
}

/// The sigma a prior gets: per axis, the larger of what its file states and what the residuals
/// show, and at least `floor_m`.
pub fn used(stated: Option<[f64; 2]>, estimated: Option<[f64; 2]>, floor_m: f64) -> [f64; 2] {
    let mut s = [floor_m; 2];
    for k in 0..2 {
        for v in [stated.map(|x| x[k]), estimated.map(|x| x[k])]
            .into_iter()
            .flatten()
        {
            s[k] = s[k].max(v);
        }
    }
    s
}

/// The least sigma a GNSS prior may have: `min_sigma_m` (the best a receiver delivers), and
/// where control GCPs are adjusted (`control_sigma_m`, one per GCP), as much as keeps the
/// `priors` GNSS fixes together from weighing more on the datum than the GCPs: the GCPs define
/// the frame, the GNSS only helps. Fixed camera heights with a focal length a few 0.01 % off
/// put the ground centimetres off the GCPs; the rule leaves the GCPs in charge of the ground.
pub fn floor_m(min_sigma_m: f64, control_sigma_m: &[f64], priors: usize) -> f64 {
    if control_sigma_m.is_empty() || priors == 0 {
        return min_sigma_m;
    }
    let info: f64 = control_sigma_m.iter().map(|s| 1.0 / (s * s)).sum();
    min_sigma_m.max((priors as f64 / info).sqrt())
}

/// Per-axis sigma as the bundle adjustment takes it (east, north, up).
pub fn axes(s: [f64; 2]) -> DVec3 {
    DVec3::new(s[0], s[0], s[1])
}

/// Median per axis of a set of sigmas (horizontal and vertical, or east, north and up).
pub fn median_sigma<const N: usize>(sigmas: impl Iterator<Item = [f64; N]>) -> Option<[f64; N]> {
    let mut all: Vec<[f64; N]> = sigmas.collect();
    if all.is_empty() {
        return None;
    }
    let mid = all.len() / 2;
    Some(std::array::from_fn(|k| {
        all.sort_by(|a, b| a[k].total_cmp(&b[k]));
        all[mid][k]
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_recovers_per_axis_sigmas() {
        let mut s = 5u64;
        let mut gauss = || {
            let (u, v) = (crate::bundle::lcg(&mut s), crate::bundle::lcg(&mut s));
            (-2.0 * u.max(1e-12).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let r: Vec<DVec3> = (0..2000)
            .map(|_| DVec3::new(1.5 * gauss(), 1.5 * gauss(), 3.0 * gauss()))
            .collect();
        let [h, v] = estimate(&r, 0).unwrap();
        assert!((h - 1.5).abs() < 0.08 && (v - 3.0).abs() < 0.15, "{h} {v}");
        assert!(estimate(&r[..4], 0).is_none());
    }

    #[test]
    fn a_prior_is_never_trusted_more_than_the_data_support() {
        // Claims 2 cm, delivers a metre: weighted as a metre.
        assert_eq!(used(Some([0.02, 0.03]), Some([1.0, 2.0]), 0.01), [1.0, 2.0]);
        // States 3 m, behaves at 5 cm: the statement stands.
        assert_eq!(used(Some([3.0, 3.0]), Some([0.05, 0.05]), 0.01), [3.0, 3.0]);
        // Exact positions: the floor.
        assert_eq!(used(None, Some([0.001, 0.002]), 0.01), [0.01, 0.01]);
        assert_eq!(used(None, None, 0.01), [0.01, 0.01]);
    }

    #[test]
    fn with_control_gcps_the_gnss_never_outweighs_them() {
        assert_eq!(floor_m(0.01, &[], 77), 0.01);
        // 64 fixes against four GCPs at 1 cm: each fix at least 4 cm.
        assert!((floor_m(0.01, &[0.01; 4], 64) - 0.04).abs() < 1e-12);
        assert_eq!(floor_m(0.05, &[0.01; 4], 4), 0.05);
    }
}
