//! Small statistics: mean, variance with its standard error, and least-squares lines with
//! significance tests, for the validation tables.

use serde::Serialize;

/// Sample mean and unbiased variance.
pub fn mean_var(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        f64::NAN
    };
    (m, var)
}

/// Standard error of the sample variance of `v`, from its fourth central moment:
/// `sqrt((m4 - (n - 3) / (n - 1) * s^4) / n)`. Unlike the normal-theory `s^2 sqrt(2 / (n - 1))`
/// this holds for heavy-tailed errors, which corner errors are (a few corners at awkward
/// angles carry much of the variance).
pub fn variance_standard_error(v: &[f64]) -> f64 {
    let n = v.len();
    if n < 4 {
        return f64::INFINITY;
    }
    let (m, var) = mean_var(v);
    let nf = n as f64;
    let m4 = v.iter().map(|x| (x - m).powi(4)).sum::<f64>() / nf;
    ((m4 - (nf - 3.0) / (nf - 1.0) * var * var) / nf)
        .max(0.0)
        .sqrt()
}

/// `dv = slope * iv + bias`, with two-sided p-values of slope = 0 and bias = 0.
#[derive(Debug, Clone, Serialize)]
pub struct LineFit {
    pub independent: String,
    pub dependent: String,
    pub slope: f64,
    pub bias: f64,
    pub slope_p_value: f64,
    pub bias_p_value: f64,
    /// Either p-value below 0.05.
    pub significant_at_5_percent: bool,
}

pub fn fit_line(iv_name: &str, dv_name: &str, x: &[f64], y: &[f64]) -> LineFit {
    let n = x.len() as f64;
    let (mx, _) = mean_var(x);
    let (my, _) = mean_var(y);
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let slope = sxy / sxx;
    let bias = my - slope * mx;
    let rss: f64 = x
        .iter()
        .zip(y)
        .map(|(a, b)| (b - bias - slope * a).powi(2))
        .sum();
    let s2 = rss / (n - 2.0);
    let se_slope = (s2 / sxx).sqrt();
    let se_bias = (s2 * (1.0 / n + mx * mx / sxx)).sqrt();
    // Thousands of points: the t distribution is the normal one to many digits.
    let p = |t: f64| erfc(t.abs() / std::f64::consts::SQRT_2);
    let slope_p_value = p(slope / se_slope);
    let bias_p_value = p(bias / se_bias);
    LineFit {
        independent: iv_name.into(),
        dependent: dv_name.into(),
        slope,
        bias,
        slope_p_value,
        bias_p_value,
        significant_at_5_percent: slope_p_value < 0.05 || bias_p_value < 0.05,
    }
}

/// Complementary error function (W. J. Cody's rational approximations via `erfc(x) = exp(-x^2)
/// * P(x)` in Numerical Recipes' Chebyshev form, relative error < 1.2e-7).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.26551223
            + t * (1.00002368
                + t * (0.37409196
                    + t * (0.09678418
                        + t * (-0.18628806
                            + t * (0.27886807
                                + t * (-1.13520398
                                    + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277)))))))))
            .exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variance_standard_error_matches_normal_theory_for_normal_data() {
        // Deterministic normal quantiles: the kurtosis is 3, so the estimate approaches
        // s^2 sqrt(2 / n).
        let n = 20_000;
        let v: Vec<f64> = (0..n)
            .map(|i| {
                let p = (i as f64 + 0.5) / n as f64;
                // Inverse normal CDF by bisection on erfc.
                let (mut lo, mut hi) = (-10.0f64, 10.0f64);
                for _ in 0..80 {
                    let mid = 0.5 * (lo + hi);
                    if 0.5 * erfc(-mid / std::f64::consts::SQRT_2) < p {
                        lo = mid
                    } else {
                        hi = mid
                    }
                }
                0.5 * (lo + hi)
            })
            .collect();
        let (_, var) = mean_var(&v);
        let se = variance_standard_error(&v);
        let normal = var * (2.0 / n as f64).sqrt();
        assert!((se / normal - 1.0).abs() < 0.05, "{se} vs {normal}");
        // Heavy tails (a few large values) give a larger spread than normal theory says.
        let mut heavy = vec![0.1; 1000];
        heavy.extend([3.0, -3.0]);
        let (_, var) = mean_var(&heavy);
        assert!(variance_standard_error(&heavy) > 3.0 * var * (2.0 / 1001.0f64).sqrt());
    }

    #[test]
    fn erfc_known_values() {
        assert!((erfc(0.0) - 1.0).abs() < 1e-7);
        assert!((erfc(1.0) - 0.157_299_207).abs() < 1e-7);
        assert!((erfc(-1.0) - 1.842_700_793).abs() < 1e-7);
        assert!((erfc(1.959_963_985 / std::f64::consts::SQRT_2) - 0.05).abs() < 1e-6);
    }

    #[test]
    fn line_fit_recovers_slope_and_flags_it() {
        let x: Vec<f64> = (0..1000).map(|i| i as f64).collect();
        let y: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(i, a)| 0.01 * a + 2.0 + if i % 2 == 0 { 0.1 } else { -0.1 })
            .collect();
        let f = fit_line("x", "y", &x, &y);
        assert!((f.slope - 0.01).abs() < 1e-6 && (f.bias - 2.0).abs() < 1e-2);
        assert!(f.significant_at_5_percent);
        let flat: Vec<f64> = (0..1000)
            .map(|i| if i % 2 == 0 { 0.1 } else { -0.1 })
            .collect();
        let f = fit_line("x", "y", &x, &flat);
        assert!(!f.significant_at_5_percent, "{f:?}");
    }
}
