//! Harris corner detector with sub-pixel refinement, the detector of the paper's section 3.1.
//!
//! Gradients by central differences on the grey image (pixel centres at +0.5, the COLMAP
//! convention, so a corner at pixel index (i, j) is at (i + 0.5, j + 0.5)); structure tensor
//! smoothed by a Gaussian of `integration_sigma_px`; response `det M - k (trace M)^2`; local
//! maxima in a `(2 r + 1)^2` window above a fraction of the strongest response. Each maximum is
//! then refined to sub-pixel accuracy by Förstner's gradient-orthogonality estimate (as
//! OpenCV's `cornerSubPix` and Matlab's checkerboard detector do): the corner `q` minimises
//! `sum_p w_p (g_p . (p - q))^2` over a window, since every edge gradient `g_p` is orthogonal to
//! the line from the corner to its pixel `p`. The vertex of a quadratic fitted to the Harris
//! response, the textbook alternative, is biased by up to half a pixel at X-corners whose
//! edges are not axis-aligned, which is why it is not used.

use imageproc::filter::gaussian_blur_f32;

#[derive(Debug, Clone, Copy)]
pub struct HarrisOptions {
    /// Gaussian smoothing of the image before differentiation (px); 0 for none.
    pub derivative_sigma_px: f32,
    /// Gaussian window of the structure tensor (px).
    pub integration_sigma_px: f32,
    /// Harris' k.
    pub k: f32,
    /// Half-size of the non-maximum suppression window (px).
    pub nms_radius_px: u32,
    /// Keep maxima above this fraction of the image's strongest response.
    pub relative_threshold: f32,
    /// Ignore maxima this close to the image border (px).
    pub border_px: u32,
    /// Half-size of the sub-pixel refinement window (px); must be smaller than half the
    /// spacing of neighbouring corners.
    pub refine_radius_px: u32,
}

impl Default for HarrisOptions {
    fn default() -> Self {
        HarrisOptions {
            derivative_sigma_px: 0.7,
            integration_sigma_px: 1.5,
            k: 0.04,
            nms_radius_px: 4,
            relative_threshold: 0.05,
            border_px: 8,
            refine_radius_px: 5,
        }
    }
}

/// Detected corners in pixel coordinates (COLMAP convention).
pub fn detect(gray: &[f32], width: u32, height: u32, options: &HarrisOptions) -> Vec<[f64; 2]> {
    let (w, h) = (width as usize, height as usize);
    let img =
        image::ImageBuffer::<image::Luma<f32>, Vec<f32>>::from_raw(width, height, gray.to_vec())
            .expect("gray buffer is width x height");
    let img = if options.derivative_sigma_px > 0.0 {
        gaussian_blur_f32(&img, options.derivative_sigma_px)
    } else {
        img
    };
    let px = |x: usize, y: usize| img.as_raw()[y * w + x];
    let mut ixx = vec![0f32; w * h];
    let mut iyy = vec![0f32; w * h];
    let mut ixy = vec![0f32; w * h];
    let mut gx_img = vec![0f32; w * h];
    let mut gy_img = vec![0f32; w * h];
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let gx = 0.5 * (px(x + 1, y) - px(x - 1, y));
            let gy = 0.5 * (px(x, y + 1) - px(x, y - 1));
            gx_img[y * w + x] = gx;
            gy_img[y * w + x] = gy;
            ixx[y * w + x] = gx * gx;
            iyy[y * w + x] = gy * gy;
            ixy[y * w + x] = gx * gy;
        }
    }
    let blur = |v: Vec<f32>| {
        gaussian_blur_f32(
            &image::ImageBuffer::<image::Luma<f32>, Vec<f32>>::from_raw(width, height, v).unwrap(),
            options.integration_sigma_px,
        )
        .into_raw()
    };
    let (sxx, syy, sxy) = (blur(ixx), blur(iyy), blur(ixy));
    let response: Vec<f32> = (0..w * h)
        .map(|i| {
            let det = sxx[i] * syy[i] - sxy[i] * sxy[i];
            let tr = sxx[i] + syy[i];
            det - options.k * tr * tr
        })
        .collect();
    let max_r = response.iter().copied().fold(0f32, f32::max);
    if max_r <= 0.0 {
        return vec![];
    }
    let threshold = options.relative_threshold * max_r;
    let r = options.nms_radius_px as i64;
    let b = options.border_px.max(options.nms_radius_px + 1) as usize;
    let mut out = Vec::new();
    if w <= 2 * b || h <= 2 * b {
        return out;
    }
    for y in b..h - b {
        for x in b..w - b {
            let v = response[y * w + x];
            if v < threshold {
                continue;
            }
            let mut is_max = true;
            'window: for dy in -r..=r {
                for dx in -r..=r {
                    if dx == 0 && dy == 0 {
                        continue;
                    }
                    let u = response[(y as i64 + dy) as usize * w + (x as i64 + dx) as usize];
                    // Ties broken by raster order so a plateau yields one maximum.
                    if u > v || (u == v && (dy < 0 || (dy == 0 && dx < 0))) {
                        is_max = false;
                        break 'window;
                    }
                }
            }
            if !is_max {
                continue;
            }
            if let Some(q) = refine(
                &gx_img,
                &gy_img,
                w,
                h,
                [x as f64 + 0.5, y as f64 + 0.5],
                options.refine_radius_px,
            ) {
                out.push(q);
            }
        }
    }
    out
}

/// Förstner refinement from `start` (pixel coordinates); `None` if it does not settle within
/// one pixel of the start or the window is degenerate.
fn refine(
    gx: &[f32],
    gy: &[f32],
    w: usize,
    h: usize,
    start: [f64; 2],
    radius: u32,
) -> Option<[f64; 2]> {
    let r = radius as i64;
    let sigma = radius as f64 / 2.0;
    let mut q = start;
    for _ in 0..20 {
        // Pixel whose centre is nearest to q.
        let (cx, cy) = (q[0].floor() as i64, q[1].floor() as i64);
        if cx - r < 1 || cy - r < 1 || cx + r >= w as i64 - 1 || cy + r >= h as i64 - 1 {
            return None;
        }
        let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0f64, 0f64, 0f64, 0f64, 0f64);
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let d2 = (px - q[0]).powi(2) + (py - q[1]).powi(2);
                let wgt = (-d2 / (2.0 * sigma * sigma)).exp();
                let i = y as usize * w + x as usize;
                let (g1, g2) = (gx[i] as f64, gy[i] as f64);
                a11 += wgt * g1 * g1;
                a12 += wgt * g1 * g2;
                a22 += wgt * g2 * g2;
                b1 += wgt * (g1 * g1 * px + g1 * g2 * py);
                b2 += wgt * (g1 * g2 * px + g2 * g2 * py);
            }
        }
        let det = a11 * a22 - a12 * a12;
        if det <= 1e-12 * (a11 + a22).powi(2) {
            return None;
        }
        let next = [(a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det];
        let step = (next[0] - q[0]).hypot(next[1] - q[1]);
        q = next;
        if (q[0] - start[0]).abs() > 1.5 || (q[1] - start[1]).abs() > 1.5 {
            return None;
        }
        if step < 1e-4 {
            return Some(q);
        }
    }
    Some(q)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An axis-aligned checkerboard corner at a sub-pixel position, drawn by exact area
    /// coverage: the detector must find it to a few hundredths of a pixel.
    #[test]
    fn finds_an_exact_corner_to_sub_pixel_accuracy() {
        let (w, h) = (64u32, 64u32);
        for &(cx, cy) in &[(32.0, 32.0), (31.3, 32.8), (30.55, 29.45)] {
            let cover =
                |a0: f64, a1: f64, c: f64| ((a1.min(c) - a0).max(0.0), (a1 - a0.max(c)).max(0.0));
            let mut g = vec![0f32; (w * h) as usize];
            for y in 0..h {
                for x in 0..w {
                    let (xl, xr) = cover(x as f64, x as f64 + 1.0, cx);
                    let (yt, yb) = cover(y as f64, y as f64 + 1.0, cy);
                    g[(y * w + x) as usize] = (xl * yt + xr * yb) as f32;
                }
            }
            let found = detect(&g, w, h, &HarrisOptions::default());
            assert_eq!(found.len(), 1, "{found:?}");
            let e = ((found[0][0] - cx).powi(2) + (found[0][1] - cy).powi(2)).sqrt();
            assert!(e < 0.05, "corner at ({cx}, {cy}) found at {:?}", found[0]);
        }
    }
}
