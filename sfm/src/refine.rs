//! Least-squares track refinement: every observation of a reconstructed point is moved to where
//! its image patch best matches the patch of one reference observation of the same point
//! (photogrammetry's least-squares matching, Gruen 1985; here as inverse-compositional
//! Lucas-Kanade with an affine warp and a gain and offset, Baker and Matthews 2004).
//!
//! Why: a difference-of-Gaussians extremum is located to a fraction of its blur scale, and
//! independently in each image; under the noise of a real (or the paper's) camera that is
//! 0.5-0.7 px at the median on uas-seed. Aligning the patches of a track to one reference makes
//! its observations agree with each other to the precision of an image correlation instead,
//! which is what the adjustment needs. The reference (the observation of finest scale) keeps
//! its detected position; its own error moves the point along the surface, not off the rays.
//!
//! Positions are in input-image pixels with the centre of the top-left pixel at (0.5, 0.5), as
//! everywhere in the workspace. Images come through a loader (the pipeline keeps them in
//! memory as 8-bit grey within a budget): each is asked for twice, once for the templates it
//! holds and once for the observations it refines.

use crate::features::Keypoint;
use crate::image::GrayImage;
use nalgebra::{Matrix6, Vector6};
use rayon::prelude::*;

/// Refinement settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RefineOptions {
    /// Refine the observations of the mapped tracks before the final adjustment.
    pub enabled: bool,
    /// Half width of the patch (px) per unit of the reference keypoint's scale, within
    /// `[min_radius_px, max_radius_px]`. Wide, because image noise, not texture, limits the
    /// fit: on uas-seed ci (the paper's noise, blurred with the image) radii of 5-12 px moved
    /// refined observations to 0.8 px of the truth at the median, 16-20 px to 0.53 px.
    pub radius_per_scale: f64,
    pub min_radius_px: usize,
    pub max_radius_px: usize,
    /// At most this many samples across the patch (wider patches are sampled every 2 or more
    /// pixels; the blur makes neighbouring pixels' noise alike anyway).
    pub max_samples_across: usize,
    /// Gauss-Newton iterations per observation at most.
    pub max_iterations: usize,
    /// The fit has converged when an iteration moves the position less than this (px).
    pub tolerance_px: f64,
    /// An observation is left where it was detected when the match moves it further than this
    /// (px; a different surface point or a diverged fit).
    pub max_shift_px: f64,
    /// ... or when the aligned patches' normalised cross-correlation is below this.
    pub min_correlation: f64,
    /// Keep the images in memory (8-bit grey) for the refinement when they take at most this
    /// many MiB, else read them again (twice: templates, then targets).
    pub keep_images_mib: u64,
    /// Where the images are noisy (the narrow fits' median correlation is below
    /// `wide_below_median_correlation`), tracks with an observation whose fit correlates below
    /// this (noise, not the warp, limits it) are fitted again with wide patches: `wide_radius_factor` times the radius, sampled
    /// at most `wide_samples_across` times across from the image low-passed to that spacing
    /// (sigma half the step). The wide fit replaces the narrow one wherever it succeeds, and only
    /// it can confirm such a track's proposals; a detected observation the wide pass cannot fit
    /// keeps its narrow fit. On uas-seed standard (the paper's noise on smooth aerial texture,
    /// scored against the true correspondences) the narrow fits of those tracks were 2 px or
    /// more off for 12.5 % of the observations both passes fitted and for 45 % of those the wide
    /// pass could not fit, the wide fits for 1.3 % (median 0.45 px against 0.87); where the wide
    /// pass failed on a detected observation its narrow fit was still nearer than the detection
    /// (median 1.65 px against 2.56). 0 turns the wide pass off.
    pub wide_below_correlation: f64,
    /// The images are noisy when the narrow fits' median correlation is below this (a median
    /// signal-to-noise ratio under 5.7): on noise-free images a fit's misfit is the warp's,
    /// which a wider patch only makes worse (facade-orbit standard, median 0.991: wide fits bent
    /// the camera, fx and fy 0.19 px apart, and the centres went from 2.2 to 5.9 mm); uas-seed
    /// standard's is 0.79, low-texture's 0.90.
    pub wide_below_median_correlation: f64,
    pub wide_radius_factor: f64,
    pub wide_samples_across: usize,
}

impl Default for RefineOptions {
    fn default() -> Self {
        RefineOptions {
            enabled: true,
            radius_per_scale: 2.5,
            min_radius_px: 16,
            max_radius_px: 24,
            max_samples_across: 17,
            max_iterations: 30,
            tolerance_px: 0.02,
            max_shift_px: 4.0,
            min_correlation: 0.4,
            keep_images_mib: 2048,
            wide_below_correlation: 0.9,
            wide_below_median_correlation: 0.85,
            wide_radius_factor: 2.0,
            wide_samples_across: 33,
        }
    }
}

/// What the refinement did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RefineReport {
    /// Observations other than the references.
    pub observations: usize,
    /// ... moved to their match.
    pub refined: usize,
    /// Mean distance they moved (px).
    pub mean_shift_px: f64,
    /// Tracks fitted again with wide patches, and observations whose wide fit was kept.
    pub wide_tracks: usize,
    pub wide_refined: usize,
    /// Proposals of those tracks that only the narrow pass fitted, and so not confirmed.
    pub narrow_unconfirmed: usize,
    /// Median correlation of the narrow fits.
    pub narrow_correlation_median: f64,
    /// Width of the widest patch fitted (px): observations closer than this may share image
    /// noise, and so errors (`camera_choice::residual_correlation_inflation`).
    pub widest_patch_px: f64,
    /// Mean Gauss-Newton iterations of the fits that succeeded, narrow and wide.
    pub narrow_iterations_mean: f64,
    pub wide_iterations_mean: f64,
    /// Proposed observations (`crate::extend`) fitted, and those whose fit confirmed them.
    pub proposed: usize,
    pub confirmed: usize,
    /// Points dropped because their proposals were confirmed nowhere (`ExtendOptions`).
    pub refuted_points: usize,
    pub seconds: f64,
}

/// The refinement's result: its report, the proposed observations it confirmed, and the
/// detected observations of noise-limited tracks that the wide pass could not fit (left at
/// their narrow fit or detection), each as (image, keypoint). A track whose reference's wide
/// patch leaves the image has no wide fit at all: all its detected observations are named and
/// none of its proposals is confirmed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Refined {
    pub report: RefineReport,
    pub confirmed: Vec<(usize, usize)>,
    pub unfitted_wide: Vec<(usize, usize)>,
}

/// Bilinear sample at a workspace position (pixel centres at half integers); `None` outside
/// the image's pixel centres.
#[inline(always)]
fn sample(img: &GrayImage, x: f64, y: f64) -> Option<f32> {
    let (fx, fy) = (x - 0.5, y - 0.5);
    if fx < 0.0 || fy < 0.0 {
        return None;
    }
    let (x0, y0) = (fx as usize, fy as usize);
    if x0 + 1 >= img.width || y0 + 1 >= img.height {
        return None;
    }
    let (ax, ay) = ((fx - x0 as f64) as f32, (fy - y0 as f64) as f32);
    let row = &img.data[y0 * img.width + x0..];
    let below = &img.data[(y0 + 1) * img.width + x0..];
    let top = row[0] + ax * (row[1] - row[0]);
    let bottom = below[0] + ax * (below[1] - below[0]);
    Some(top + ay * (bottom - top))
}

/// The reference patch of one point: mean-free intensities, their gradients (whence the
/// steepest-descent images of the affine warp) and the inverse of the Gauss-Newton matrix.
/// Per sample arrays (structure of arrays, padded to a multiple of `LANES` with zero-weight
/// samples at the centre), so that a Gauss-Newton pass runs in SIMD lanes.
#[derive(Debug, Clone)]
pub struct Template {
    /// The per sample arrays, `padded` long each, one after the other in one allocation (a
    /// refinement holds every track's template at once): the offsets `U`, `V` from the
    /// reference position (px), the window `WEIGHT`, the mean-free `VALUE`, and from `STEEPEST`
    /// on the steepest-descent images times the window weight, one per warp parameter (the
    /// gradient of the cost is their sum weighted by the residuals).
    samples: Vec<f32>,
    padded: usize,
    /// Sums over the samples of each steepest-descent image, and of it times the values.
    steepest_sum: [f64; 6],
    steepest_values: [f64; 6],
    /// Largest |offset| on either axis (px): the patch's corners.
    extent: f32,
    /// Weighted standard deviation of `values`.
    std: f64,
    h_inv: Matrix6<f64>,
    /// The inverse of `h`'s translation block, for the translation-only first iterations.
    h_inv_translation: nalgebra::Matrix2<f64>,
    /// The reference keypoint's scale and orientation (the warp's starting guess).
    scale: f64,
    orientation: f64,
}

/// Samples per SIMD pass (8 f32 lanes of AVX2).
const LANES: usize = 8;

/// The template's per sample arrays (`Template::samples`).
const U: usize = 0;
const V: usize = 1;
const WEIGHT: usize = 2;
const VALUE: usize = 3;
const STEEPEST: usize = 4;
const COLUMNS: usize = STEEPEST + 6;

/// One pass's sums over the warped patch of x = intensity less a shift (near their mean, so
/// that the f32 sums do not cancel): sum w x, sum w x^2, and per warp parameter
/// sum (w steepest) x.
struct PatchSums {
    s1: f64,
    s2: f64,
    g: [f64; 6],
}

impl Template {
    /// The patch around `kp` in `img` (its own axes and pixels), or `None` where it leaves the
    /// image or has too little texture to fix a position.
    pub fn new(img: &GrayImage, kp: &Keypoint, o: &RefineOptions) -> Option<Template> {
        Template::with_radius(img, kp, narrow_radius(kp, o), o.max_samples_across)
    }

    /// The patch of half width `radius` (px), sampled at most `samples_across` times across.
    pub fn with_radius(
        img: &GrayImage,
        kp: &Keypoint,
        radius: usize,
        samples_across: usize,
    ) -> Option<Template> {
        let step = (2 * radius + 1).div_ceil(samples_across.max(1));
        let half = (radius / step) as i64;
        let sigma_w = 0.5 * radius as f64;
        let (cx, cy) = (kp.x as f64, kp.y as f64);
        let n = ((2 * half + 1) * (2 * half + 1)) as usize;
        let (mut offsets, mut weights, mut values, mut grads) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for j in -half..=half {
            for i in -half..=half {
                let (u, v) = ((i * step as i64) as f64, (j * step as i64) as f64);
                let (x, y) = (cx + u, cy + v);
                let c = sample(img, x, y)?;
                let gx = 0.5 * (sample(img, x + 1.0, y)? - sample(img, x - 1.0, y)?);
                let gy = 0.5 * (sample(img, x, y + 1.0)? - sample(img, x, y - 1.0)?);
                offsets.push([u as f32, v as f32]);
                weights.push((-(u * u + v * v) / (2.0 * sigma_w * sigma_w)).exp() as f32);
                values.push(c);
                grads.push([gx, gy]);
            }
        }
        let wsum: f64 = weights.iter().map(|&w| w as f64).sum();
        let mean = weights
            .iter()
            .zip(&values)
            .map(|(&w, &c)| (w * c) as f64)
            .sum::<f64>()
            / wsum;
        let var = weights
            .iter()
            .zip(&values)
            .map(|(&w, &c)| w as f64 * (c as f64 - mean).powi(2))
            .sum::<f64>()
            / wsum;
        for c in &mut values {
            *c -= mean as f32;
        }
        let mut h = Matrix6::<f64>::zeros();
        for (k, &off) in offsets.iter().enumerate() {
            let sd = steepest(grads[k], off);
            let s = Vector6::from_iterator(sd.iter().map(|&x| x as f64));
            h += s * s.transpose() * weights[k] as f64;
        }
        // The translation block must fix a position: both its eigenvalues clear of zero
        // relative to the patch's contrast (an edge or a flat patch slides).
        let (a, b, d) = (h[(4, 4)], h[(4, 5)], h[(5, 5)]);
        let min_eig = 0.5 * (a + d) - (0.25 * (a - d).powi(2) + b * b).sqrt();
        if var <= 1e-8 || min_eig < 1e-3 * wsum * var {
            return None;
        }
        let h_inv = h.try_inverse()?;
        let h_inv_translation = nalgebra::Matrix2::new(a, b, h[(5, 4)], d).try_inverse()?;
        let padded = offsets.len().div_ceil(LANES) * LANES;
        let mut samples = Vec::with_capacity(COLUMNS * padded);
        let mut column = |f: &dyn Fn(usize) -> f32| {
            samples.extend((0..offsets.len()).map(f));
            samples.resize(samples.len() + padded - offsets.len(), 0.0);
        };
        column(&|k| offsets[k][0]);
        column(&|k| offsets[k][1]);
        column(&|k| weights[k]);
        column(&|k| values[k]);
        for j in 0..6 {
            column(&|k| steepest(grads[k], offsets[k])[j] * weights[k]);
        }
        let sd = |j: usize| &samples[(STEEPEST + j) * padded..(STEEPEST + j + 1) * padded];
        let steepest_sum = std::array::from_fn(|j| sd(j).iter().map(|&x| x as f64).sum());
        let steepest_values = std::array::from_fn(|j| {
            sd(j)
                .iter()
                .zip(&values)
                .map(|(&x, &c)| x as f64 * c as f64)
                .sum()
        });
        Some(Template {
            samples,
            padded,
            steepest_sum,
            steepest_values,
            extent: (half * step as i64) as f32,
            std: var.sqrt(),
            h_inv,
            h_inv_translation,
            scale: kp.scale as f64,
            orientation: kp.orientation as f64,
        })
    }

    /// Aligns the patch to `img` starting from the keypoint `kp` (its position, and its scale
    /// and orientation against the reference's for the warp); the refined position of the
    /// reference's centre and the correlation, or `None` when the fit fails the options'
    /// checks.
    pub fn align(&self, img: &GrayImage, kp: &Keypoint, o: &RefineOptions) -> Option<Fit> {
        let ratio = kp.scale as f64 / self.scale.max(1e-9);
        let (sn, cs) = (kp.orientation as f64 - self.orientation).sin_cos();
        // Warp: template offset (u, v) -> target position A (u, v) + b.
        let mut a = [ratio * cs, -ratio * sn, ratio * sn, ratio * cs];
        let start = [kp.x as f64, kp.y as f64];
        let mut b = start;
        let mut warped = vec![0f32; self.column(VALUE).len()];
        let wsum: f64 = self.column(WEIGHT).iter().map(|&w| w as f64).sum();
        // First the translation alone under the detector's scale and rotation (a full affine
        // step from a position off by a pixel trades shift for shear and then crawls back),
        // then the whole warp.
        let h_inv_t = self.h_inv_translation;
        let mut converged = false;
        let mut iterations = 0;
        let mut affine = false;
        let mut shift = sample(img, b[0], b[1]).unwrap_or(0.5);
        for it in 0..o.max_iterations {
            // At most a quarter of the iterations on the translation alone.
            affine |= it >= o.max_iterations / 4;
            let sums = self.warp(img, &a, &b, shift, &mut warped)?;
            let mean = sums.s1 / wsum;
            let std = (sums.s2 / wsum - mean * mean).max(0.0).sqrt();
            if std <= 1e-6 {
                return None;
            }
            // Gain and offset: the target patch scaled to the template's contrast; the
            // gradient sum (w sd) ((x - mean) gain - value) from the pass's sums.
            let gain = self.std / std;
            let g: [f64; 6] = std::array::from_fn(|j| {
                gain * (sums.g[j] - mean * self.steepest_sum[j]) - self.steepest_values[j]
            });
            shift = (shift as f64 + mean) as f32;
            let dp = if affine {
                self.h_inv * Vector6::from(g)
            } else {
                let t = h_inv_t * nalgebra::Vector2::new(g[4], g[5]);
                Vector6::new(0.0, 0.0, 0.0, 0.0, t.x, t.y)
            };
            // W <- W o W(dp)^-1, with W(dp) = (I + D) x + db.
            let (d11, d12, d21, d22) = (1.0 + dp[0], dp[1], dp[2], 1.0 + dp[3]);
            let det = d11 * d22 - d12 * d21;
            if det.abs() < 1e-6 {
                return None;
            }
            let inv = [d22 / det, -d12 / det, -d21 / det, d11 / det];
            let na = [
                a[0] * inv[0] + a[1] * inv[2],
                a[0] * inv[1] + a[1] * inv[3],
                a[2] * inv[0] + a[3] * inv[2],
                a[2] * inv[1] + a[3] * inv[3],
            ];
            b = [
                b[0] - (na[0] * dp[4] + na[1] * dp[5]),
                b[1] - (na[2] * dp[4] + na[3] * dp[5]),
            ];
            a = na;
            if (b[0] - start[0]).hypot(b[1] - start[1]) > o.max_shift_px {
                return None;
            }
            let moved = (na[0] * dp[4] + na[1] * dp[5]).hypot(na[2] * dp[4] + na[3] * dp[5]);
            if affine && moved < o.tolerance_px {
                converged = true;
                iterations = it + 1;
                break;
            }
            // The translation has settled to a tenth of a pixel: free the whole warp.
            affine |= moved < 0.1;
        }
        if !converged {
            return None;
        }
        // Correlation of the aligned patches (weighted, mean-free).
        let (mean, std) = weighted_mean_std(&warped, self.column(WEIGHT), wsum);
        let cov = warped
            .iter()
            .zip(self.column(VALUE))
            .zip(self.column(WEIGHT))
            .map(|((&t, &s), &w)| w as f64 * (t as f64 - mean) * s as f64)
            .sum::<f64>()
            / wsum;
        let correlation = cov / (std * self.std);
        // The fit's precision (Gruen's least-squares matching): the residuals' variance
        // through the inverse normal matrix's translation block, in target pixels.
        let gain = self.std / std;
        let res = warped
            .iter()
            .zip(self.column(VALUE))
            .zip(self.column(WEIGHT))
            .map(|((&t, &s), &w)| w as f64 * ((t as f64 - mean) * gain - s as f64).powi(2))
            .sum::<f64>()
            / wsum;
        let (p, q, r) = (self.h_inv[(4, 4)], self.h_inv[(4, 5)], self.h_inv[(5, 5)]);
        let max_eig = 0.5 * (p + r) + (0.25 * (p - r).powi(2) + q * q).sqrt();
        let scale = (a[0] * a[3] - a[1] * a[2]).abs().sqrt();
        let sigma_px = (res * max_eig).sqrt() * scale;
        (correlation >= o.min_correlation).then_some(Fit {
            xy: b,
            correlation,
            sigma_px,
            iterations,
        })
    }
}

impl Template {
    /// One of the per sample arrays (`U`, `V`, `WEIGHT`, `VALUE`, `STEEPEST + j`).
    #[inline(always)]
    fn column(&self, c: usize) -> &[f32] {
        &self.samples[c * self.padded..(c + 1) * self.padded]
    }

    /// The target image sampled at the template's offsets under the affine warp `(a, b)`, into
    /// `out`, and the pass's sums of those intensities less `shift`; `None` where the patch
    /// leaves the image. Positions are taken in f32 from the pixel below `b` (the patch spans
    /// tens of pixels, so a millionth of a pixel is kept). The warped square is convex, so when
    /// its four corners lie a pixel inside so does every sample, which is then read without a
    /// check.
    fn warp(
        &self,
        img: &GrayImage,
        a: &[f64; 4],
        b: &[f64; 2],
        shift: f32,
        out: &mut [f32],
    ) -> Option<PatchSums> {
        let af = a.map(|x| x as f32);
        let (bx, by) = ((b[0] - 0.5).floor(), (b[1] - 0.5).floor());
        let r = [(b[0] - 0.5 - bx) as f32, (b[1] - 0.5 - by) as f32];
        let base = [bx as i64, by as i64];
        let e = self.extent;
        let (w, h) = (img.width as i64, img.height as i64);
        let mut inside = true;
        for (u, v) in [(-e, -e), (e, -e), (-e, e), (e, e)] {
            let (lx, ly) = (af[0] * u + af[1] * v + r[0], af[2] * u + af[3] * v + r[1]);
            if lx.abs().max(ly.abs()) > MAX_LOCAL_PX {
                return None;
            }
            let (x0, y0) = (
                base[0] + floor_local(lx) as i64,
                base[1] + floor_local(ly) as i64,
            );
            inside &= x0 >= 1 && y0 >= 1 && x0 + 3 <= w && y0 + 3 <= h;
        }
        let warp = Warp {
            a: af,
            r,
            base,
            shift,
        };
        #[cfg(target_arch = "x86_64")]
        if crate::simd::has_avx2() {
            #[target_feature(enable = "avx2")]
            fn lanes_avx2<const CHECKED: bool>(
                t: &Template,
                img: &GrayImage,
                warp: &Warp,
                out: &mut [f32],
            ) -> Option<PatchSums> {
                t.warp_lanes::<CHECKED>(img, warp, out)
            }
            // SAFETY: the CPU has AVX2.
            return unsafe {
                if inside {
                    lanes_avx2::<false>(self, img, &warp, out)
                } else {
                    lanes_avx2::<true>(self, img, &warp, out)
                }
            };
        }
        if inside {
            self.warp_lanes::<false>(img, &warp, out)
        } else {
            self.warp_lanes::<true>(img, &warp, out)
        }
    }

    /// `warp`'s pass, `LANES` samples at a time; `CHECKED` tests every sample against the
    /// image's bounds.
    #[inline(always)]
    fn warp_lanes<const CHECKED: bool>(
        &self,
        img: &GrayImage,
        warp: &Warp,
        out: &mut [f32],
    ) -> Option<PatchSums> {
        let Warp { a, r, base, shift } = *warp;
        let (w, h) = (img.width as i64, img.height as i64);
        let width = img.width;
        let (mut s1, mut s2) = ([0f32; LANES], [0f32; LANES]);
        let mut g = [[0f32; LANES]; 6];
        for c in (0..self.padded).step_by(LANES) {
            let chunk = |x: &[f32]| -> [f32; LANES] { x[c..c + LANES].try_into().expect("padded") };
            let (u, v) = (chunk(self.column(U)), chunk(self.column(V)));
            let (mut lx, mut ly) = ([0f32; LANES], [0f32; LANES]);
            for l in 0..LANES {
                lx[l] = a[0] * u[l] + a[1] * v[l] + r[0];
                ly[l] = a[2] * u[l] + a[3] * v[l] + r[1];
            }
            let (mut fx, mut fy) = ([0f32; LANES], [0f32; LANES]);
            for l in 0..LANES {
                (fx[l], fy[l]) = (floor_local(lx[l]), floor_local(ly[l]));
            }
            let mut p = [[0f32; LANES]; 4];
            for l in 0..LANES {
                let (x0, y0) = (base[0] + fx[l] as i64, base[1] + fy[l] as i64);
                if CHECKED && (x0 < 0 || y0 < 0 || x0 + 1 >= w || y0 + 1 >= h) {
                    return None;
                }
                let i = (y0 * w + x0) as usize;
                let (top, bottom) = (&img.data[i..i + 2], &img.data[i + width..i + width + 2]);
                (p[0][l], p[1][l], p[2][l], p[3][l]) = (top[0], top[1], bottom[0], bottom[1]);
            }
            let mut x = [0f32; LANES];
            for l in 0..LANES {
                let (ax, ay) = (lx[l] - fx[l], ly[l] - fy[l]);
                let top = p[0][l] + ax * (p[1][l] - p[0][l]);
                let bottom = p[2][l] + ax * (p[3][l] - p[2][l]);
                x[l] = top + ay * (bottom - top);
            }
            out[c..c + LANES].copy_from_slice(&x);
            let wt = chunk(self.column(WEIGHT));
            for l in 0..LANES {
                let xs = x[l] - shift;
                s1[l] += wt[l] * xs;
                s2[l] += wt[l] * xs * xs;
                x[l] = xs;
            }
            for (j, gj) in g.iter_mut().enumerate() {
                let sdj = chunk(self.column(STEEPEST + j));
                for l in 0..LANES {
                    gj[l] += sdj[l] * x[l];
                }
            }
        }
        let total = |lanes: &[f32; LANES]| lanes.iter().map(|&x| x as f64).sum::<f64>();
        Some(PatchSums {
            s1: total(&s1),
            s2: total(&s2),
            g: std::array::from_fn(|j| total(&g[j])),
        })
    }
}

/// An affine warp in f32 about the pixel `base`: sample (u, v) lands at
/// `base + a (u, v) + r` in pixel-corner coordinates; intensities are summed less `shift`.
#[derive(Clone, Copy)]
struct Warp {
    a: [f32; 4],
    r: [f32; 2],
    base: [i64; 2],
    shift: f32,
}

/// A warped patch reaches at most this far from its centre (px); beyond it the fit diverged.
const MAX_LOCAL_PX: f32 = 1000.0;

/// The floor of `x` for |x| <= `MAX_LOCAL_PX`, exact in f32 (the rounding trick: adding and
/// taking away 1.5 x 2^23 rounds to the nearest integer, which both SIMD builds do alike and
/// without a library call).
#[inline(always)]
fn floor_local(x: f32) -> f32 {
    const MAGIC: f32 = 12_582_912.0;
    let nearest = (x + MAGIC) - MAGIC;
    if nearest > x { nearest - 1.0 } else { nearest }
}

/// An aligned observation: the refined position of the reference's centre and the aligned
/// patches' normalised cross-correlation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    pub xy: [f64; 2],
    pub correlation: f64,
    /// The position's standard deviation along its weakest direction (px), from the residuals.
    pub sigma_px: f64,
    /// Gauss-Newton iterations it took.
    pub iterations: usize,
}

/// The steepest-descent row of the affine warp at template offset `(u, v)`.
#[inline(always)]
fn steepest([gx, gy]: [f32; 2], [u, v]: [f32; 2]) -> [f32; 6] {
    [gx * u, gx * v, gy * u, gy * v, gx, gy]
}

/// The narrow patch's half width for `kp` (px).
fn narrow_radius(kp: &Keypoint, o: &RefineOptions) -> usize {
    ((kp.scale as f64 * o.radius_per_scale).ceil() as usize)
        .clamp(o.min_radius_px, o.max_radius_px.max(o.min_radius_px))
}

/// Weighted mean and standard deviation in one pass (sums in f64: intensities are in [0, 1],
/// so E[x^2] - E[x]^2 loses nothing that matters at patch sizes).
fn weighted_mean_std(x: &[f32], w: &[f32], wsum: f64) -> (f64, f64) {
    let (mut s1, mut s2) = (0f64, 0f64);
    for (&x, &w) in x.iter().zip(w) {
        let wx = (w * x) as f64;
        s1 += wx;
        s2 += wx * x as f64;
    }
    let mean = s1 / wsum;
    (mean, (s2 / wsum - mean * mean).max(0.0).sqrt())
}

/// Refines the observations of `tracks` (per point, its (image, keypoint) pairs) in place in
/// `keypoints` (per image), reading image `i` with `load(i)`. Per track the observation of
/// finest scale is the reference and keeps its position; each other observation moves to its
/// aligned position when the fit passes the checks, fitted first with a narrow patch and, for
/// the tracks whose narrow fits are noise-limited, again with a wide one (`RefineOptions`).
/// Keypoints of image `i` from `first_proposal[i]` on are proposals (`crate::extend`): never a
/// reference, kept only where their fit confirms them.
/// The result does not depend on the thread count (each observation is refined on its own).
pub fn refine_tracks(
    keypoints: &mut [Vec<Keypoint>],
    tracks: &[Vec<(usize, usize)>],
    first_proposal: &[usize],
    load: &(dyn Fn(usize) -> Result<GrayImage, String> + Sync),
    o: &RefineOptions,
) -> Result<Refined, String> {
    let start = std::time::Instant::now();
    let mut report = RefineReport::default();
    let proposed = |(i, k): (usize, usize)| k >= first_proposal[i];
    let reference: Vec<Option<(usize, usize)>> = tracks
        .iter()
        .map(|t| {
            let detected = t.iter().copied().filter(|&o| !proposed(o));
            track_reference(detected, |(i, k)| keypoints[i][k].scale)
        })
        .collect();
    report.proposed = tracks.iter().flatten().filter(|&&o| proposed(o)).count();
    report.observations = tracks
        .iter()
        .map(|t| t.len().saturating_sub(1))
        .sum::<usize>()
        - report.proposed;
    let kps: &[Vec<Keypoint>] = keypoints;
    let narrow = Pass {
        radius: &|kp| narrow_radius(kp, o),
        samples_across: o.max_samples_across,
        load,
    };
    let all = vec![true; tracks.len()];
    let mut best = narrow.fit(kps, tracks, &reference, &all, o)?;
    report.narrow_iterations_mean = iterations_mean(&best);
    let mut correlations: Vec<f64> = best
        .iter()
        .flatten()
        .filter_map(|(_, _, f)| f.map(|f| f.correlation))
        .collect();
    correlations.sort_by(f64::total_cmp);
    report.narrow_correlation_median = correlations
        .get(correlations.len() / 2)
        .copied()
        .unwrap_or(0.0);
    let noisy = report.narrow_correlation_median < o.wide_below_median_correlation;
    // Noise-limited tracks: a fit below the correlation bound, or none at all.
    let mut wide_track = vec![false; tracks.len()];
    for list in &best {
        for (pi, _, fit) in list {
            wide_track[*pi] |= noisy
                && o.wide_below_correlation > 0.0
                && fit.is_none_or(|f| f.correlation < o.wide_below_correlation);
        }
    }
    report.wide_tracks = wide_track.iter().filter(|&&w| w).count();
    let max_narrow = o.max_radius_px.max(o.min_radius_px);
    report.widest_patch_px = (2 * max_narrow + 1) as f64;
    let mut unfitted_wide = Vec::new();
    if report.wide_tracks > 0 {
        let wide_radius =
            |kp: &Keypoint| (narrow_radius(kp, o) as f64 * o.wide_radius_factor).round() as usize;
        let max_wide = (max_narrow as f64 * o.wide_radius_factor).round() as usize;
        report.widest_patch_px = report.widest_patch_px.max((2 * max_wide + 1) as f64);
        // Samples `step` px apart see the image low-passed to that spacing (sigma half the
        // step): a sparse sample then carries the information of all its pixels, not aliased
        // noise.
        let step = (2 * max_wide + 1).div_ceil(o.wide_samples_across.max(1));
        let sigma = if step > 1 { 0.5 * step as f32 } else { 0.0 };
        let smoothed = |i: usize| load(i).map(|img| crate::features::sift::blur(&img, sigma));
        let wide = Pass {
            radius: &wide_radius,
            samples_across: o.wide_samples_across,
            load: &smoothed,
        };
        let wide_fits = wide.fit(kps, tracks, &reference, &wide_track, o)?;
        report.wide_iterations_mean = iterations_mean(&wide_fits);
        for (i, (list, wide_list)) in best.iter_mut().zip(wide_fits).enumerate() {
            let by_key: std::collections::HashMap<(usize, usize), Option<Fit>> = wide_list
                .into_iter()
                .map(|(pi, k, f)| ((pi, k), f))
                .collect();
            for (pi, k, fit) in list.iter_mut().filter(|(pi, _, _)| wide_track[*pi]) {
                let w = by_key.get(&(*pi, *k)).copied().flatten();
                if w.is_some() {
                    report.wide_refined += 1;
                    *fit = w;
                } else if !proposed((i, *k)) {
                    unfitted_wide.push((i, *k));
                } else if fit.is_some() {
                    report.narrow_unconfirmed += 1;
                    *fit = None;
                }
            }
        }
    }
    let mut shift_sum = 0.0;
    let mut confirmed = Vec::new();
    for (i, list) in best.into_iter().enumerate() {
        for (_, k, fit) in list {
            let Some(f) = fit else { continue };
            let kp = &mut keypoints[i][k];
            if proposed((i, k)) {
                confirmed.push((i, k));
            } else {
                shift_sum += (f.xy[0] - kp.x as f64).hypot(f.xy[1] - kp.y as f64);
                report.refined += 1;
            }
            kp.x = f.xy[0] as f32;
            kp.y = f.xy[1] as f32;
        }
    }
    report.confirmed = confirmed.len();
    report.mean_shift_px = shift_sum / report.refined.max(1) as f64;
    report.seconds = start.elapsed().as_secs_f64();
    Ok(Refined {
        report,
        confirmed,
        unfitted_wide,
    })
}

/// Mean iterations of the fits of `fits` that succeeded (0 without any).
fn iterations_mean(fits: &Fits) -> f64 {
    let (n, sum) = fits
        .iter()
        .flatten()
        .filter_map(|(_, _, f)| f.map(|f| f.iterations))
        .fold((0usize, 0usize), |(n, s), it| (n + 1, s + it));
    sum as f64 / n.max(1) as f64
}

/// A track's reference among `observations` (image, keypoint): the one of smallest `scale`,
/// then of lowest image index.
pub fn track_reference(
    observations: impl Iterator<Item = (usize, usize)>,
    scale: impl Fn((usize, usize)) -> f32,
) -> Option<(usize, usize)> {
    observations.min_by(|&a, &b| scale(a).total_cmp(&scale(b)).then(a.0.cmp(&b.0)))
}

/// Per target image, each observation's (track, keypoint, fit); observations whose track has
/// no template (it leaves the image, or too little texture) are absent.
type Fits = Vec<Vec<(usize, usize, Option<Fit>)>>;

/// One fitting pass: patch size and the images it reads.
struct Pass<'a> {
    radius: &'a (dyn Fn(&Keypoint) -> usize + Sync),
    samples_across: usize,
    load: &'a (dyn Fn(usize) -> Result<GrayImage, String> + Sync),
}

impl Pass<'_> {
    /// `f(image, index, item)` for every item of `groups[i]`, image `i` read once and only
    /// when its group is not empty; images in parallel.
    fn each_image<T: Sync, U: Send>(
        &self,
        groups: &[Vec<T>],
        f: impl Fn(&GrayImage, usize, &T) -> U + Sync,
    ) -> Result<Vec<Vec<U>>, String> {
        (0..groups.len())
            .into_par_iter()
            .map(|i| {
                if groups[i].is_empty() {
                    return Ok(Vec::new());
                }
                let img = (self.load)(i)?;
                Ok(groups[i].iter().map(|item| f(&img, i, item)).collect())
            })
            .collect()
    }

    /// The templates of the tracks `which` selects, image by image of their references, then
    /// every other observation aligned to its track's template, image by image.
    fn fit(
        &self,
        kps: &[Vec<Keypoint>],
        tracks: &[Vec<(usize, usize)>],
        reference: &[Option<(usize, usize)>],
        which: &[bool],
        o: &RefineOptions,
    ) -> Result<Fits, String> {
        let nimg = kps.len();
        let mut by_ref: Vec<Vec<usize>> = vec![Vec::new(); nimg];
        for (pi, r) in reference.iter().enumerate() {
            if let (Some((i, _)), true) = (r, which[pi]) {
                by_ref[*i].push(pi);
            }
        }
        // Each image's patches in raster order: neighbouring patches share cache lines.
        let raster = |i: usize, k: usize| {
            let kp = &kps[i][k];
            (kp.y.to_bits(), kp.x.to_bits())
        };
        for (i, list) in by_ref.iter_mut().enumerate() {
            list.sort_by_key(|&pi| (raster(i, reference[pi].expect("grouped").1), pi));
        }
        let per_image = self.each_image(&by_ref, |img, i, &pi| {
            let (_, k) = reference[pi].expect("grouped by reference");
            let kp = &kps[i][k];
            let t = Template::with_radius(img, kp, (self.radius)(kp), self.samples_across);
            (pi, t)
        })?;
        let mut templates: Vec<Option<Template>> = vec![None; tracks.len()];
        for list in per_image {
            for (pi, t) in list {
                templates[pi] = t;
            }
        }
        let mut by_target: Vec<Vec<(usize, usize)>> = vec![Vec::new(); nimg];
        for (pi, t) in tracks.iter().enumerate() {
            if templates[pi].is_none() {
                continue;
            }
            for &(i, k) in t {
                if Some((i, k)) != reference[pi] {
                    by_target[i].push((pi, k));
                }
            }
        }
        for (i, list) in by_target.iter_mut().enumerate() {
            list.sort_by_key(|&(pi, k)| (raster(i, k), pi));
        }
        self.each_image(&by_target, |img, i, &(pi, k)| {
            let t = templates[pi].as_ref().expect("filtered");
            (pi, k, t.align(img, &kps[i][k], o))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth random texture: a sum of Gaussian blobs, evaluated at any position.
    struct Texture(Vec<(f64, f64, f64, f64)>);

    impl Texture {
        fn new(seed: u64, n: usize, size: f64) -> Texture {
            let mut s = seed;
            let mut r = || crate::bundle::lcg(&mut s);
            Texture(
                (0..n)
                    .map(|_| (r() * size, r() * size, 1.0 + 3.0 * r(), r() - 0.5))
                    .collect(),
            )
        }
        fn at(&self, x: f64, y: f64) -> f64 {
            0.5 + self
                .0
                .iter()
                .map(|&(bx, by, s, a)| {
                    a * (-((x - bx).powi(2) + (y - by).powi(2)) / (2.0 * s * s)).exp()
                })
                .sum::<f64>()
        }
        /// The image whose pixel centre (x, y) shows the texture at `f(x, y)`.
        fn render(&self, w: usize, h: usize, f: impl Fn(f64, f64) -> (f64, f64)) -> GrayImage {
            let mut data = Vec::with_capacity(w * h);
            for y in 0..h {
                for x in 0..w {
                    let (u, v) = f(x as f64 + 0.5, y as f64 + 0.5);
                    data.push(self.at(u, v) as f32);
                }
            }
            GrayImage {
                width: w,
                height: h,
                data,
            }
        }
    }

    /// `img` with seeded Gaussian noise of sigma `amplitude` (Box-Muller over `lcg`).
    fn add_noise(mut img: GrayImage, amplitude: f64, state: &mut u64) -> GrayImage {
        for v in &mut img.data {
            let (u, w) = (crate::bundle::lcg(state), crate::bundle::lcg(state));
            let g = (-2.0 * u.max(1e-12).ln()).sqrt() * (std::f64::consts::TAU * w).cos();
            *v += (amplitude * g) as f32;
        }
        img
    }

    fn kp(x: f64, y: f64, scale: f64, orientation: f64) -> Keypoint {
        Keypoint {
            x: x as f32,
            y: y as f32,
            scale: scale as f32,
            orientation: orientation as f32,
            response: 1.0,
        }
    }

    #[test]
    fn alignment_recovers_a_rotated_scaled_shifted_patch() {
        let tex = Texture::new(3, 400, 100.0);
        let reference = tex.render(100, 100, |x, y| (x, y));
        // The target sees texture point q at A (q - q0) + p0: rotated 30 deg, scaled 1.2.
        let (ang, s) = (30f64.to_radians(), 1.2);
        let (q0, p0) = ((50.0, 50.0), (60.3, 47.7));
        let mut target = tex.render(120, 100, |x, y| {
            let (dx, dy) = ((x - p0.0) / s, (y - p0.1) / s);
            let (sn, cs) = ang.sin_cos();
            (q0.0 + cs * dx + sn * dy, q0.1 - sn * dx + cs * dy)
        });
        // Another exposure: gain and offset.
        for v in &mut target.data {
            *v = 0.2 + 0.6 * *v;
        }
        let o = RefineOptions::default();
        let t = Template::new(&reference, &kp(q0.0, q0.1, 2.0, 0.1), &o).expect("textured");
        // Detected 0.8 px off, with its scale and orientation as a detector would give them.
        let start = kp(p0.0 + 0.6, p0.1 - 0.5, 2.0 * s, 0.1 + ang);
        let xy = t.align(&target, &start, &o).expect("converges").xy;
        let err = (xy[0] - p0.0).hypot(xy[1] - p0.1);
        // Bilinear interpolation of point samples leaves a few hundredths of a pixel.
        assert!(
            err < 0.05,
            "refined position {xy:?} is {err} px from the truth {p0:?}"
        );
    }

    /// A proposed observation near its point is confirmed and moved onto it; one where the
    /// image shows other texture is not; neither becomes a track's reference.
    #[test]
    fn proposals_are_confirmed_where_the_patch_is_found_and_only_there() {
        let tex = Texture::new(3, 400, 100.0);
        let other = Texture::new(8, 400, 100.0);
        let shifted =
            |t: &Texture, (dx, dy): (f64, f64)| t.render(100, 100, |x, y| (x - dx, y - dy));
        let images = [
            shifted(&tex, (0.0, 0.0)),
            shifted(&tex, (0.37, -0.21)),
            shifted(&tex, (-0.5, 0.4)),
            shifted(&other, (0.0, 0.0)),
        ];
        let (a, b) = ((50.0, 50.0), (45.0, 55.0));
        let mut kps = vec![
            vec![kp(a.0, a.1, 2.0, 0.0), kp(b.0, b.1, 2.0, 0.0)],
            vec![
                kp(a.0 + 0.37, a.1 - 0.21, 2.0, 0.0),
                kp(b.0 + 0.37, b.1 - 0.21, 2.0, 0.0),
            ],
            // A proposal 0.8 px off, at a finer scale than the detections.
            vec![kp(a.0 - 0.5 + 0.6, a.1 + 0.4 - 0.5, 1.0, 0.0)],
            vec![kp(b.0, b.1, 1.0, 0.0)],
        ];
        let tracks = vec![vec![(0, 0), (1, 0), (2, 0)], vec![(0, 1), (1, 1), (3, 0)]];
        let first_proposal = [usize::MAX, usize::MAX, 0, 0];
        let o = RefineOptions::default();
        let refined = refine_tracks(
            &mut kps,
            &tracks,
            &first_proposal,
            &|i| Ok(images[i].clone()),
            &o,
        )
        .unwrap();
        assert_eq!(refined.confirmed, [(2, 0)]);
        let r = &refined.report;
        assert_eq!(
            (r.proposed, r.confirmed, r.observations),
            (2, 1, 2),
            "{r:?}"
        );
        let k = kps[2][0];
        let err = (k.x as f64 - a.0 + 0.5).hypot(k.y as f64 - a.1 - 0.4);
        assert!(
            err < 0.05,
            "the confirmed proposal is {err} px from the truth"
        );
        // The references kept their positions: the detections in image 0.
        assert_eq!((kps[0][0].x, kps[0][1].y), (a.0 as f32, b.1 as f32));
    }

    /// Under heavy noise a proposal whose wide patch leaves the image is not confirmed by its
    /// narrow fit alone: on noisy images the narrow fits of noise-limited tracks are often
    /// another optimum, so only the wide pass may confirm. With the wide pass off the same
    /// narrow fit confirms it. A detected observation there keeps its narrow fit.
    #[test]
    fn a_noise_limited_tracks_proposal_is_confirmed_by_its_wide_fit_alone() {
        let tex = Texture::new(21, 1200, 200.0);
        let mut noise = 9u64;
        let mut noisy = |img: GrayImage| add_noise(img, 0.3, &mut noise);
        // The target sees the reference's texture 60 px to the left.
        let images = [
            noisy(tex.render(200, 200, |x, y| (x, y))),
            noisy(tex.render(200, 200, |x, y| (x + 60.0, y))),
        ];
        // Eight tracks inside both images, then a detection and a proposal 20 px from the
        // target's left edge: room for the narrow patch (16 px) but not for the wide one (32 px).
        let mut refs: Vec<(f64, f64)> = (0..8)
            .map(|k| (100.0 + 25.0 * (k % 4) as f64, 70.0 + 50.0 * (k / 4) as f64))
            .collect();
        refs.push((80.0, 60.0));
        refs.push((80.0, 100.0));
        let run = |o: &RefineOptions| {
            let mut kps = vec![
                refs.iter()
                    .map(|&(x, y)| kp(x, y, 2.0, 0.0))
                    .collect::<Vec<_>>(),
                refs.iter()
                    .map(|&(x, y)| kp(x - 60.0 + 0.4, y - 0.3, 2.0, 0.0))
                    .collect(),
            ];
            let tracks: Vec<Vec<(usize, usize)>> =
                (0..refs.len()).map(|k| vec![(0, k), (1, k)]).collect();
            let refined = refine_tracks(
                &mut kps,
                &tracks,
                &[usize::MAX, refs.len() - 1],
                &|i| Ok(images[i].clone()),
                o,
            )
            .unwrap();
            (refined, kps[1][8])
        };
        let (narrow_only, narrow_fit) = run(&RefineOptions {
            wide_below_correlation: 0.0,
            ..Default::default()
        });
        assert_eq!(narrow_only.confirmed, [(1, 9)], "{:?}", narrow_only.report);
        let (both, kept) = run(&RefineOptions::default());
        let r = &both.report;
        assert!(r.wide_tracks > 0 && r.narrow_unconfirmed == 1, "{r:?}");
        assert!(both.confirmed.is_empty(), "{:?} {r:?}", both.confirmed);
        // ... and is named for the final adjustment, which keeps it out of its point.
        assert!(
            both.unfitted_wide.contains(&(1, 8)),
            "{:?}",
            both.unfitted_wide
        );
        assert!(
            both.unfitted_wide.iter().all(|&(_, k)| k < 9),
            "no proposal"
        );
        assert!(narrow_only.unfitted_wide.is_empty());
        // The detection by the edge: moved by its narrow fit, and to the same place either way.
        let (x, y) = refs[8];
        assert!((narrow_fit.x as f64 - x + 59.6).hypot(narrow_fit.y as f64 - y + 0.3) > 0.01);
        assert_eq!((kept.x, kept.y), (narrow_fit.x, narrow_fit.y));
    }

    /// Smooth texture under heavy noise: the narrow fits are noise-limited, the wide pass
    /// takes over and lands nearer the truth.
    #[test]
    fn noisy_tracks_are_fitted_again_with_wide_patches() {
        let mut s = 11u64;
        let tex = Texture(
            (0..700)
                .map(|_| {
                    let mut r = || crate::bundle::lcg(&mut s);
                    (
                        r() * 170.0 - 5.0,
                        r() * 170.0 - 5.0,
                        3.0 + 5.0 * r(),
                        r() - 0.5,
                    )
                })
                .collect(),
        );
        let shift = (0.37, -0.21);
        let mut noise = 5u64;
        let mut noisy = |img: GrayImage, amplitude: f64| add_noise(img, amplitude, &mut noise);
        let mut pair = |amplitude: f64| {
            [
                noisy(tex.render(160, 160, |x, y| (x, y)), amplitude),
                noisy(
                    tex.render(160, 160, |x, y| (x - shift.0, y - shift.1)),
                    amplitude,
                ),
            ]
        };
        let (images, clean) = (pair(0.3), pair(0.0));
        let grid: Vec<(f64, f64)> = (0..9)
            .map(|k| (50.0 + 30.0 * (k % 3) as f64, 50.0 + 30.0 * (k / 3) as f64))
            .collect();
        let error = |o: &RefineOptions, images: &[GrayImage; 2]| {
            let mut kps = vec![
                grid.iter()
                    .map(|&(x, y)| kp(x, y, 2.0, 0.0))
                    .collect::<Vec<_>>(),
                grid.iter()
                    .map(|&(x, y)| kp(x + shift.0 + 0.6, y + shift.1 - 0.5, 2.0, 0.0))
                    .collect(),
            ];
            let tracks: Vec<Vec<(usize, usize)>> =
                (0..grid.len()).map(|k| vec![(0, k), (1, k)]).collect();
            let report = refine_tracks(
                &mut kps,
                &tracks,
                &[usize::MAX; 2],
                &|i| Ok(images[i].clone()),
                o,
            )
            .unwrap()
            .report;
            let sq: f64 = grid
                .iter()
                .zip(&kps[1])
                .map(|(&(x, y), k)| {
                    (k.x as f64 - x - shift.0).powi(2) + (k.y as f64 - y - shift.1).powi(2)
                })
                .sum();
            (report, (sq / grid.len() as f64).sqrt())
        };
        let (narrow, narrow_err) = error(
            &RefineOptions {
                wide_below_correlation: 0.0,
                ..Default::default()
            },
            &images,
        );
        let (wide, wide_err) = error(&RefineOptions::default(), &images);
        assert_eq!(narrow.wide_tracks, 0);
        // Noise-free images: the narrow fits correlate near 1, no wide pass.
        let (clean_report, _) = error(&RefineOptions::default(), &clean);
        assert!(
            clean_report.narrow_correlation_median > 0.99 && clean_report.wide_tracks == 0,
            "{clean_report:?}"
        );
        assert!(wide.wide_tracks > 0 && wide.wide_refined > 0, "{wide:?}");
        // Iterations are counted per pass; noise slows the narrow fits' convergence.
        let max = RefineOptions::default().max_iterations as f64;
        assert!(narrow.wide_iterations_mean == 0.0 && wide.wide_iterations_mean >= 1.0);
        assert!(wide.wide_iterations_mean <= max, "{wide:?}");
        assert!(
            clean_report.narrow_iterations_mean >= 1.0
                && clean_report.narrow_iterations_mean < narrow.narrow_iterations_mean
                && narrow.narrow_iterations_mean <= max,
            "{clean_report:?} {narrow:?}"
        );
        assert!(
            wide_err < 0.7 * narrow_err,
            "wide patches {wide_err} px from the truth, narrow ones {narrow_err} px"
        );
    }
}
