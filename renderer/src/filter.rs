//! Pixel reconstruction filters.
//!
//! A pixel's value is the filter-weighted mean of the radiance samples drawn over the filter's
//! support around the pixel centre. The box filter's support is the pixel itself, so nothing of
//! one pixel's footprint leaks into another (the photogrammetric default: the point spread is a
//! unit impulse). Mitchell–Netravali and Gaussian reach into the neighbours and blur, as
//! Blender's default antialiasing does in the paper's Figure 2.

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PixelFilter {
    /// Uniform weight over the pixel, [-0.5, 0.5]^2 px around its centre.
    Box,
    /// Separable Mitchell–Netravali cubic with parameters `b`, `c` (1/3, 1/3 is the
    /// recommended pair) over [-radius, radius]^2 px.
    MitchellNetravali { radius_px: f64, b: f64, c: f64 },
    /// Separable Gaussian of standard deviation `sigma_px`, truncated at `radius_px` and shifted
    /// to reach zero there (as pbrt does).
    Gaussian { sigma_px: f64, radius_px: f64 },
}

impl Default for PixelFilter {
    fn default() -> Self {
        PixelFilter::Box
    }
}

impl PixelFilter {
    /// Mitchell–Netravali with B = C = 1/3 and a 2 px radius.
    pub fn mitchell() -> Self {
        PixelFilter::MitchellNetravali {
            radius_px: 2.0,
            b: 1.0 / 3.0,
            c: 1.0 / 3.0,
        }
    }

    /// Gaussian with the given sigma, truncated at 3 sigma.
    pub fn gaussian(sigma_px: f64) -> Self {
        PixelFilter::Gaussian {
            sigma_px,
            radius_px: 3.0 * sigma_px,
        }
    }

    /// Half-width of the square support in pixels.
    pub fn radius_px(&self) -> f64 {
        match *self {
            PixelFilter::Box => 0.5,
            PixelFilter::MitchellNetravali { radius_px, .. }
            | PixelFilter::Gaussian { radius_px, .. } => radius_px,
        }
    }

    /// Weight of a sample at offset `(dx, dy)` px from the pixel centre.
    pub fn weight(&self, dx: f64, dy: f64) -> f64 {
        match *self {
            PixelFilter::Box => {
                if dx.abs() <= 0.5 && dy.abs() <= 0.5 {
                    1.0
                } else {
                    0.0
                }
            }
            PixelFilter::MitchellNetravali { radius_px, b, c } => {
                mitchell_1d(2.0 * dx / radius_px, b, c) * mitchell_1d(2.0 * dy / radius_px, b, c)
            }
            PixelFilter::Gaussian {
                sigma_px,
                radius_px,
            } => {
                let g = |x: f64| {
                    if x.abs() >= radius_px {
                        0.0
                    } else {
                        (-x * x / (2.0 * sigma_px * sigma_px)).exp()
                            - (-radius_px * radius_px / (2.0 * sigma_px * sigma_px)).exp()
                    }
                };
                g(dx) * g(dy)
            }
        }
    }
}

/// The Mitchell–Netravali cubic on [-2, 2].
fn mitchell_1d(x: f64, b: f64, c: f64) -> f64 {
    let x = x.abs();
    if x < 1.0 {
        ((12.0 - 9.0 * b - 6.0 * c) * x * x * x
            + (-18.0 + 12.0 * b + 6.0 * c) * x * x
            + (6.0 - 2.0 * b))
            / 6.0
    } else if x < 2.0 {
        ((-b - 6.0 * c) * x * x * x
            + (6.0 * b + 30.0 * c) * x * x
            + (-12.0 * b - 48.0 * c) * x
            + (8.0 * b + 24.0 * c))
            / 6.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Integral of the filter over its support, by the midpoint rule.
    fn integral(f: &PixelFilter) -> f64 {
        let r = f.radius_px();
        let n = 400;
        let h = 2.0 * r / n as f64;
        let mut s = 0.0;
        for j in 0..n {
            for i in 0..n {
                s += f.weight(-r + (i as f64 + 0.5) * h, -r + (j as f64 + 0.5) * h);
            }
        }
        s * h * h
    }

    #[test]
    fn mitchell_integrates_to_one_and_vanishes_past_its_radius() {
        // The 1-D cubic integrates to 1 over [-2, 2]; scaled to radius r it integrates to r/2
        // per axis.
        let f = PixelFilter::mitchell();
        assert!((integral(&f) - 1.0).abs() < 1e-4, "{}", integral(&f));
        assert_eq!(f.weight(2.0, 0.0), 0.0);
        assert_eq!(f.weight(0.0, 2.5), 0.0);
        assert!(f.weight(1.5, 0.0) < 0.0, "negative lobe");
    }

    #[test]
    fn box_is_confined_to_the_pixel() {
        let f = PixelFilter::Box;
        assert!((integral(&f) - 1.0).abs() < 1e-9);
        assert_eq!(f.weight(0.51, 0.0), 0.0);
    }

    #[test]
    fn gaussian_is_zero_at_its_radius() {
        let f = PixelFilter::gaussian(0.5);
        assert_eq!(f.weight(1.5, 0.0), 0.0);
        assert!(f.weight(1.0, 0.0) > 0.0);
    }
}
