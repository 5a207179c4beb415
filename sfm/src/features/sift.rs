//! SIFT (Lowe 2004, with VLFeat's and COLMAP's conventions): difference-of-Gaussians scale
//! space, extrema refined to sub-pixel and sub-scale by a quadratic fit, edge responses
//! rejected, one or more dominant orientations, and the 4 x 4 x 8 gradient-histogram
//! descriptor (trilinear binning, Gaussian window, clamped at 0.2), optionally RootSIFT.
//!
//! Positions follow the workspace convention: the centre of the top-left pixel is (0.5, 0.5).
//! Sample `i` of an octave whose pixels are `2^o` input pixels wide sits at `i 2^o + 0.5`
//! (`o = -1` for the upsampled first octave).

use super::{FeatureSet, Keypoint, select};
use crate::image::GrayImage;

/// SIFT settings (COLMAP's `SiftExtraction` defaults where they exist).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SiftOptions {
    /// Keep at most this many features (strongest DoG response first).
    pub max_features: usize,
    /// -1 doubles the image first (finer features, 4x the work), 0 starts at full resolution.
    pub first_octave: i32,
    /// Scale levels per octave.
    pub levels_per_octave: usize,
    /// Blur of the first level (in its octave's pixels).
    pub sigma0: f32,
    /// Minimum |DoG| at a refined extremum, for images in [0, 1] (COLMAP: 0.02 / levels).
    pub peak_threshold: f32,
    /// Maximum ratio of principal curvatures (Lowe's r).
    pub edge_threshold: f32,
    /// Up to this many orientations per keypoint.
    pub max_orientations: usize,
    /// L1-normalise and square-root the descriptor (Arandjelović and Zisserman 2012).
    pub root_sift: bool,
    /// Keep features spread over a `grid x grid` partition of the image (0 or 1: no grid).
    pub grid: usize,
    /// Features an image should give (0: no adaptation). Where a cell of the `target_grid`
    /// holds fewer than its share above `peak_threshold`, weaker extrema are admitted there,
    /// down to `noise_sigmas` times the image noise's standard deviation in their DoG level.
    pub target_features: usize,
    /// Cells per side of the partition the target is spread over.
    pub target_grid: usize,
    /// The weakest extremum admitted, in standard deviations of the DoG level's noise.
    pub noise_sigmas: f32,
    /// With `first_octave` 0: start over with the upsampled first octave when the image gives
    /// fewer than half the target (small or faint images).
    pub auto_upsample: bool,
}

impl Default for SiftOptions {
    fn default() -> Self {
        SiftOptions {
            max_features: 4096,
            first_octave: 0,
            levels_per_octave: 3,
            sigma0: 1.6,
            peak_threshold: 0.02 / 3.0,
            edge_threshold: 10.0,
            max_orientations: 2,
            root_sift: true,
            grid: 0,
            target_features: 1024,
            target_grid: 4,
            noise_sigmas: 5.0,
            auto_upsample: true,
        }
    }
}

/// Blur assumed already present in the input image (pixels).
const INPUT_SIGMA: f32 = 0.5;
const DESCRIPTOR_CELLS: usize = 4;
const ORIENTATION_BINS: usize = 8;
pub const DESCRIPTOR_LEN: usize = DESCRIPTOR_CELLS * DESCRIPTOR_CELLS * ORIENTATION_BINS;
const PADDED_CELLS: usize = DESCRIPTOR_CELLS + 2;
const PADDED_BINS: usize = ORIENTATION_BINS + 2;

/// Separable Gaussian blur out to 4 sigma, edges clamped. Each pass adds the symmetric tap pairs
/// over a whole row at a time (vectorised), the row padded with its edge values.
pub(crate) fn blur(img: &GrayImage, sigma: f32) -> GrayImage {
    if sigma <= 0.01 {
        return img.clone();
    }
    let r = (4.0 * sigma).ceil() as usize;
    let mut k: Vec<f32> = (0..=2 * r)
        .map(|i| {
            let d = i as f32 - r as f32;
            (-(d * d) / (2.0 * sigma * sigma)).exp()
        })
        .collect();
    let s: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    let (w, h) = (img.width, img.height);
    // The centre tap, then taps t and 2r - t (equal weights) added together.
    #[inline(always)]
    fn accumulate_lanes<'a>(
        k: &[f32],
        r: usize,
        dst: &mut [f32],
        tap: impl Fn(usize) -> &'a [f32],
    ) {
        for (d, c) in dst.iter_mut().zip(tap(r)) {
            *d = k[r] * c;
        }
        for (t, &kv) in k.iter().enumerate().take(r) {
            for ((d, a), b) in dst.iter_mut().zip(tap(t)).zip(tap(2 * r - t)) {
                *d += kv * (a + b);
            }
        }
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn accumulate_avx2<'a>(k: &[f32], r: usize, dst: &mut [f32], tap: impl Fn(usize) -> &'a [f32]) {
        accumulate_lanes(k, r, dst, tap)
    }
    fn accumulate<'a>(k: &[f32], r: usize, dst: &mut [f32], tap: impl Fn(usize) -> &'a [f32]) {
        #[cfg(target_arch = "x86_64")]
        if crate::simd::has_avx2() {
            // SAFETY: the CPU has AVX2.
            return unsafe { accumulate_avx2(k, r, dst, tap) };
        }
        accumulate_lanes(k, r, dst, tap)
    }
    let mut tmp = vec![0f32; w * h];
    let mut padded = vec![0f32; w + 2 * r];
    for y in 0..h {
        let row = &img.data[y * w..(y + 1) * w];
        padded[..r].fill(row[0]);
        padded[r..r + w].copy_from_slice(row);
        padded[r + w..].fill(row[w - 1]);
        accumulate(&k, r, &mut tmp[y * w..(y + 1) * w], |t| &padded[t..t + w]);
    }
    let mut out = vec![0f32; w * h];
    for (y, dst) in out.chunks_exact_mut(w).enumerate() {
        let tmp = &tmp;
        accumulate(&k, r, dst, |t| {
            let sy = (y + t).saturating_sub(r).min(h - 1);
            &tmp[sy * w..(sy + 1) * w]
        });
    }
    GrayImage {
        width: w,
        height: h,
        data: out,
    }
}

fn upsample2(img: &GrayImage) -> GrayImage {
    // Sample j of the result sits at input position j / 2 (bilinear).
    let (w, h) = (img.width * 2, img.height * 2);
    let mut data = vec![0f32; w * h];
    for y in 0..h {
        let fy = y as f32 / 2.0;
        let y0 = (fy.floor() as usize).min(img.height - 1);
        let y1 = (y0 + 1).min(img.height - 1);
        let ty = fy - y0 as f32;
        for x in 0..w {
            let fx = x as f32 / 2.0;
            let x0 = (fx.floor() as usize).min(img.width - 1);
            let x1 = (x0 + 1).min(img.width - 1);
            let tx = fx - x0 as f32;
            let a = img.at(x0, y0) + (img.at(x1, y0) - img.at(x0, y0)) * tx;
            let b = img.at(x0, y1) + (img.at(x1, y1) - img.at(x0, y1)) * tx;
            data[y * w + x] = a + (b - a) * ty;
        }
    }
    GrayImage {
        width: w,
        height: h,
        data,
    }
}

fn downsample2(img: &GrayImage) -> GrayImage {
    let (w, h) = (img.width / 2, img.height / 2);
    let mut data = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            data.push(img.at(2 * x, 2 * y));
        }
    }
    GrayImage {
        width: w,
        height: h,
        data,
    }
}

struct Octave {
    /// Input pixels per octave pixel: 2^o.
    step: f32,
    gauss: Vec<GrayImage>,
    dog: Vec<GrayImage>,
}

fn scale_space(img: &GrayImage, o: &SiftOptions, first_octave: i32) -> Vec<Octave> {
    let s = o.levels_per_octave;
    let (mut base, mut step, input_sigma) = if first_octave < 0 {
        (upsample2(img), 0.5f32, 2.0 * INPUT_SIGMA)
    } else {
        (img.clone(), 1.0f32, INPUT_SIGMA)
    };
    base = blur(
        &base,
        (o.sigma0 * o.sigma0 - input_sigma * input_sigma)
            .max(0.0)
            .sqrt(),
    );
    let k = 2f32.powf(1.0 / s as f32);
    let mut octaves = Vec::new();
    while base.width >= 16 && base.height >= 16 {
        let mut gauss = vec![base];
        for l in 1..s + 3 {
            let prev = o.sigma0 * k.powi(l as i32 - 1);
            let next = prev * k;
            let g = blur(&gauss[l - 1], (next * next - prev * prev).sqrt());
            gauss.push(g);
        }
        let dog = (0..s + 2)
            .map(|l| GrayImage {
                width: gauss[l].width,
                height: gauss[l].height,
                data: gauss[l + 1]
                    .data
                    .iter()
                    .zip(&gauss[l].data)
                    .map(|(a, b)| a - b)
                    .collect(),
            })
            .collect();
        let next_base = downsample2(&gauss[s]);
        octaves.push(Octave { step, gauss, dog });
        base = next_base;
        step *= 2.0;
    }
    octaves
}

/// Standard deviation of the image noise (Immerkær 1996: the mean absolute response to a
/// Laplacian-difference mask that cancels smooth image content), at least the 8-bit
/// quantisation's 1 / (255 sqrt 12). Texture inflates it, which only makes the floor safer.
pub fn noise_sigma(img: &GrayImage) -> f32 {
    const QUANTISATION: f32 = 1.0 / (255.0 * 3.464_101_6);
    let (w, h) = (img.width, img.height);
    if w < 3 || h < 3 {
        return QUANTISATION;
    }
    let mut sum = 0f64;
    for y in 1..h - 1 {
        let (up, row, down) = (
            &img.data[(y - 1) * w..y * w],
            &img.data[y * w..(y + 1) * w],
            &img.data[(y + 1) * w..(y + 2) * w],
        );
        for x in 1..w - 1 {
            let corners = up[x - 1] + up[x + 1] + down[x - 1] + down[x + 1];
            let sides = up[x] + down[x] + row[x - 1] + row[x + 1];
            sum += (corners - 2.0 * sides + 4.0 * row[x]).abs() as f64;
        }
    }
    let sigma =
        (std::f64::consts::FRAC_PI_2.sqrt() * sum / (6.0 * ((w - 2) * (h - 2)) as f64)) as f32;
    sigma.max(QUANTISATION)
}

/// Standard deviation of DoG level `l` of an octave whose pixels are `step` input pixels wide,
/// for white input noise of unit standard deviation: the difference of two Gaussians of blur
/// a and b (input pixels, the blur assumed present in the input taken off, since the noise
/// did not go through it) has energy 1 / (4 pi a^2) + 1 / (4 pi b^2) - 1 / (pi (a^2 + b^2)).
fn dog_noise(o: &SiftOptions, step: f32, l: usize) -> f32 {
    let k = 2f32.powf(1.0 / o.levels_per_octave as f32);
    let blur = |level: usize| {
        let total = o.sigma0 * k.powi(level as i32) * step;
        (total * total - INPUT_SIGMA * INPUT_SIGMA).max(0.25)
    };
    let (a2, b2) = (blur(l), blur(l + 1));
    let pi = std::f32::consts::PI;
    (1.0 / (4.0 * pi * a2) + 1.0 / (4.0 * pi * b2) - 1.0 / (pi * (a2 + b2)))
        .max(0.0)
        .sqrt()
}

/// A refined extremum in octave coordinates.
struct Extremum {
    octave: usize,
    x: f32,
    y: f32,
    /// Fractional level in [0, s + 1].
    level: f32,
    response: f32,
    /// |response| over the standard deviation of the image noise in this DoG level.
    snr: f32,
}

fn is_extremum(dog: &[GrayImage], l: usize, x: usize, y: usize) -> bool {
    let v = dog[l].at(x, y);
    let (mut is_max, mut is_min) = (true, true);
    // The sample's own level first: most candidates fail against their 8 neighbours there.
    for d in [&dog[l], &dog[l - 1], &dog[l + 1]] {
        for dy in 0..3 {
            for dx in 0..3 {
                let u = d.at(x + dx - 1, y + dy - 1);
                if std::ptr::eq(d, &dog[l]) && dx == 1 && dy == 1 {
                    continue;
                }
                is_max &= v > u;
                is_min &= v < u;
            }
        }
        if !is_max && !is_min {
            return false;
        }
    }
    is_max || is_min
}

fn refine(
    oct: &Octave,
    oi: usize,
    l0: usize,
    x0: usize,
    y0: usize,
    o: &SiftOptions,
    threshold: f32,
) -> Option<Extremum> {
    let dog = &oct.dog;
    let (w, h) = (dog[0].width, dog[0].height);
    let (mut x, mut y, mut l) = (x0, y0, l0);
    for _ in 0..5 {
        let d = |dl: i32, dx: i32, dy: i32| {
            dog[(l as i32 + dl) as usize].at((x as i32 + dx) as usize, (y as i32 + dy) as usize)
        };
        let v = d(0, 0, 0);
        let g = [
            0.5 * (d(0, 1, 0) - d(0, -1, 0)),
            0.5 * (d(0, 0, 1) - d(0, 0, -1)),
            0.5 * (d(1, 0, 0) - d(-1, 0, 0)),
        ];
        let hxx = d(0, 1, 0) + d(0, -1, 0) - 2.0 * v;
        let hyy = d(0, 0, 1) + d(0, 0, -1) - 2.0 * v;
        let hss = d(1, 0, 0) + d(-1, 0, 0) - 2.0 * v;
        let hxy = 0.25 * (d(0, 1, 1) - d(0, 1, -1) - d(0, -1, 1) + d(0, -1, -1));
        let hxs = 0.25 * (d(1, 1, 0) - d(1, -1, 0) - d(-1, 1, 0) + d(-1, -1, 0));
        let hys = 0.25 * (d(1, 0, 1) - d(1, 0, -1) - d(-1, 0, 1) + d(-1, 0, -1));
        let hm = nalgebra::Matrix3::new(hxx, hxy, hxs, hxy, hyy, hys, hxs, hys, hss);
        let off = hm
            .lu()
            .solve(&nalgebra::Vector3::new(-g[0], -g[1], -g[2]))?;
        if !off.iter().all(|c| c.is_finite()) {
            return None;
        }
        // Move to the neighbouring sample when the extremum lies closer to it.
        let (mx, my, ml) = (
            off[0].round() as i32,
            off[1].round() as i32,
            off[2].round() as i32,
        );
        if mx == 0 && my == 0 && ml == 0 {
            let response = v + 0.5 * (g[0] * off[0] + g[1] * off[1] + g[2] * off[2]);
            if response.abs() < threshold {
                return None;
            }
            let (tr, det) = (hxx + hyy, hxx * hyy - hxy * hxy);
            let r = o.edge_threshold;
            if det <= 0.0 || tr * tr * r >= (r + 1.0) * (r + 1.0) * det {
                return None;
            }
            return Some(Extremum {
                octave: oi,
                x: x as f32 + off[0],
                y: y as f32 + off[1],
                level: l as f32 + off[2],
                response,
                snr: 0.0,
            });
        }
        let (nx, ny, nl) = (x as i32 + mx, y as i32 + my, l as i32 + ml);
        if nx < 1
            || ny < 1
            || nx >= w as i32 - 1
            || ny >= h as i32 - 1
            || nl < 1
            || nl > dog.len() as i32 - 2
        {
            return None;
        }
        (x, y, l) = (nx as usize, ny as usize, nl as usize);
    }
    None
}

/// atan2 to within 2e-5 rad (Abramowitz and Stegun 4.4.49 on [0, 1] after octant reduction), several
/// times faster than libm's; orientations are binned in 10 and 45 degree bins.
#[inline(always)]
fn fast_atan2(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = (ax.min(ay), ax.max(ay));
    if hi == 0.0 {
        return 0.0;
    }
    let a = lo / hi;
    let s = a * a;
    let mut r = ((((0.0208351 * s - 0.085133) * s + 0.180141) * s - 0.3302995) * s + 0.999866) * a;
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 { -r } else { r }
}

/// Gradient magnitude and angle (radians, (-pi, pi]) of one Gaussian level, per pixel,
/// interleaved (a window reads both, so one cache line serves both); zero on the one-pixel
/// border, which orientation and descriptor windows skip.
struct Gradients {
    width: usize,
    height: usize,
    magnitude_angle: Vec<[f32; 2]>,
}

impl Gradients {
    fn of(g: &GrayImage) -> Self {
        #[cfg(target_arch = "x86_64")]
        if crate::simd::has_avx2() {
            #[target_feature(enable = "avx2")]
            fn of_avx2(g: &GrayImage) -> Gradients {
                Gradients::of_lanes(g)
            }
            // SAFETY: the CPU has AVX2.
            return unsafe { of_avx2(g) };
        }
        Gradients::of_lanes(g)
    }

    #[inline(always)]
    fn of_lanes(g: &GrayImage) -> Self {
        let (w, h) = (g.width, g.height);
        let mut magnitude_angle = vec![[0f32; 2]; w * h];
        for y in 1..h - 1 {
            let (up, row, down) = (
                &g.data[(y - 1) * w..y * w],
                &g.data[y * w..(y + 1) * w],
                &g.data[(y + 1) * w..(y + 2) * w],
            );
            for x in 1..w - 1 {
                let dx = 0.5 * (row[x + 1] - row[x - 1]);
                let dy = 0.5 * (down[x] - up[x]);
                magnitude_angle[y * w + x] = [(dx * dx + dy * dy).sqrt(), fast_atan2(dy, dx)];
            }
        }
        Gradients {
            width: w,
            height: h,
            magnitude_angle,
        }
    }

    #[inline]
    fn at(&self, x: usize, y: usize) -> (f32, f32) {
        let [m, a] = self.magnitude_angle[y * self.width + x];
        (m, a)
    }
}

/// The gradients of the Gaussian levels that keypoints use, per octave and level.
type OctaveGradients = Vec<Vec<Option<Gradients>>>;

/// The Gaussian level a keypoint's orientation and descriptor are measured on.
fn gradient_level(e: &Extremum, levels: usize) -> usize {
    (e.level.round() as usize).min(levels - 1)
}

/// exp(-(i - c)^2 / (2 sigma^2)) for each sample i of a window's row or column.
fn gaussian_weights(samples: std::ops::RangeInclusive<i64>, c: f32, sigma: f32) -> Vec<f32> {
    samples
        .map(|i| {
            let f = i as f32 - c;
            (-(f * f) / (2.0 * sigma * sigma)).exp()
        })
        .collect()
}

fn orientations(g: &Gradients, e: &Extremum, o: &SiftOptions) -> Vec<f32> {
    let s = o.levels_per_octave as f32;
    let sigma = o.sigma0 * 2f32.powf(e.level / s);
    let ws = 1.5 * sigma;
    let r = (3.0 * ws).ceil() as i64;
    let (cx, cy) = (e.x.round() as i64, e.y.round() as i64);
    let mut hist = [0f32; 36];
    // The Gaussian weight is separable: one exp per row and column, not per sample.
    let (wx, wy) = (
        gaussian_weights(cx - r..=cx + r, e.x, ws),
        gaussian_weights(cy - r..=cy + r, e.y, ws),
    );
    for dy in -r..=r {
        for dx in -r..=r {
            let (x, y) = (cx + dx, cy + dy);
            if x < 1 || y < 1 || x >= g.width as i64 - 1 || y >= g.height as i64 - 1 {
                continue;
            }
            let (fx, fy) = (x as f32 - e.x, y as f32 - e.y);
            let r2 = fx * fx + fy * fy;
            if r2 > (r * r) as f32 {
                continue;
            }
            let (m, a) = g.at(x as usize, y as usize);
            let wgt = wx[(dx + r) as usize] * wy[(dy + r) as usize];
            // In [0, 36]: truncation is the floor, and 36 is bin 0.
            let bin = ((a + std::f32::consts::PI) / std::f32::consts::TAU * 36.0) as i32 as usize;
            hist[if bin >= 36 { bin - 36 } else { bin }] += wgt * m;
        }
    }
    for _ in 0..6 {
        let prev = hist;
        for b in 0..36 {
            hist[b] = (prev[(b + 35) % 36] + prev[b] + prev[(b + 1) % 36]) / 3.0;
        }
    }
    let max = hist.iter().copied().fold(0.0, f32::max);
    let mut peaks: Vec<(f32, f32)> = Vec::new();
    for b in 0..36 {
        let (l, c, rr) = (hist[(b + 35) % 36], hist[b], hist[(b + 1) % 36]);
        if c > l && c > rr && c >= 0.8 * max {
            let off = 0.5 * (l - rr) / (l - 2.0 * c + rr);
            let angle =
                (b as f32 + 0.5 + off) / 36.0 * std::f32::consts::TAU - std::f32::consts::PI;
            peaks.push((c, angle));
        }
    }
    peaks.sort_by(|a, b| b.0.total_cmp(&a.0));
    peaks
        .into_iter()
        .take(o.max_orientations)
        .map(|p| p.1)
        .collect()
}

fn descriptor(g: &Gradients, e: &Extremum, angle: f32, o: &SiftOptions) -> [f32; DESCRIPTOR_LEN] {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::has_avx2() {
        #[target_feature(enable = "avx2")]
        fn descriptor_avx2(
            g: &Gradients,
            e: &Extremum,
            angle: f32,
            o: &SiftOptions,
        ) -> [f32; DESCRIPTOR_LEN] {
            descriptor_lanes(g, e, angle, o)
        }
        // SAFETY: the CPU has AVX2.
        return unsafe { descriptor_avx2(g, e, angle, o) };
    }
    descriptor_lanes(g, e, angle, o)
}

#[inline(always)]
fn descriptor_lanes(
    g: &Gradients,
    e: &Extremum,
    angle: f32,
    o: &SiftOptions,
) -> [f32; DESCRIPTOR_LEN] {
    let s = o.levels_per_octave as f32;
    let sigma = o.sigma0 * 2f32.powf(e.level / s);
    let cell = 3.0 * sigma;
    let n = DESCRIPTOR_CELLS as f32;
    let radius = (cell * (n + 1.0) * std::f32::consts::FRAC_1_SQRT_2).ceil() as i64;
    let (sin, cos) = angle.sin_cos();
    // The histogram with a cell of padding on every side and two orientation bins past the
    // last, so that each sample's eight trilinear updates need no bounds checks or wrap
    // (OpenCV's layout); the padding is dropped and the bins wrapped once at the end.
    let mut hist = [0f32; PADDED_CELLS * PADDED_CELLS * PADDED_BINS];
    let (cx, cy) = (e.x.round() as i64, e.y.round() as i64);
    let win = n / 2.0;
    // The window's Gaussian (sigma: half the descriptor's width), separable as in orientations.
    let (wx, wy) = (
        gaussian_weights(cx - radius..=cx + radius, e.x, win * cell),
        gaussian_weights(cy - radius..=cy + radius, e.y, win * cell),
    );
    let (mut bus, mut bvs, mut rels, mut wgts) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for dy in -radius..=radius {
        let y = cy + dy;
        if y < 1 || y >= g.height as i64 - 1 {
            continue;
        }
        // The samples of this row inside the rotated window: bu and bv are linear in x, so
        // the window cuts an interval of the row (widened by one sample each way against
        // rounding; the test below still decides). Half of the square is outside the window.
        let fy = y as f32 - e.y;
        let (mut lo, mut hi) = (f32::NEG_INFINITY, f32::INFINITY);
        for (c, k) in [(cos, sin * fy), (-sin, cos * fy)] {
            // (c fx + k) / cell + win - 0.5 in (-1, n) <=> c fx in (a0, a1).
            let (a0, a1) = ((-0.5 - win) * cell - k, (n - win + 0.5) * cell - k);
            if c.abs() < 1e-6 {
                if !(a0 < 0.0 && a1 > 0.0) {
                    hi = f32::NEG_INFINITY;
                }
                continue;
            }
            let (l, h) = if c > 0.0 {
                (a0 / c, a1 / c)
            } else {
                (a1 / c, a0 / c)
            };
            lo = lo.max(l);
            hi = hi.min(h);
        }
        if hi < lo {
            continue;
        }
        let x_lo = ((e.x + lo).floor() as i64 - 1).max(cx - radius).max(1);
        let x_hi = ((e.x + hi).ceil() as i64 + 1)
            .min(cx + radius)
            .min(g.width as i64 - 2);
        // Per sample of the row first (a loop the compiler vectorises): its bin coordinates,
        // orientation bin and weight; then the trilinear updates, one sample at a time.
        if x_hi < x_lo {
            continue;
        }
        let len = (x_hi + 1 - x_lo) as usize;
        for buf in [&mut bus, &mut bvs, &mut rels, &mut wgts] {
            buf.clear();
            buf.resize(len, 0.0);
        }
        let row = &g.magnitude_angle[y as usize * g.width..(y as usize + 1) * g.width];
        let samples = &row[x_lo as usize..(x_hi + 1) as usize];
        let wxs = &wx[(x_lo - cx + radius) as usize..(x_hi - cx + radius + 1) as usize];
        let wyv = wy[(dy + radius) as usize];
        for (k, ((&[m, a], &wxv), (((bu, bv), rel), wgt))) in samples
            .iter()
            .zip(wxs)
            .zip(
                bus.iter_mut()
                    .zip(bvs.iter_mut())
                    .zip(rels.iter_mut())
                    .zip(wgts.iter_mut()),
            )
            .enumerate()
        {
            let fx = (x_lo + k as i64) as f32 - e.x;
            // Rotate into the keypoint frame, in cell units, bins centred at half integers.
            let u = (cos * fx + sin * fy) / cell;
            let v = (-sin * fx + cos * fy) / cell;
            (*bu, *bv) = (u + win - 0.5, v + win - 0.5);
            *wgt = wxv * wyv * m;
            // a and angle are in [-pi, pi], so one turn added or taken wraps the difference
            // into [0, 2 pi) (cheaper than rem_euclid's fmod).
            let mut turn = a - angle;
            if turn < 0.0 {
                turn += std::f32::consts::TAU;
            }
            if turn >= std::f32::consts::TAU {
                turn -= std::f32::consts::TAU;
            }
            *rel = turn / std::f32::consts::TAU * ORIENTATION_BINS as f32;
        }
        for k in 0..len {
            let (bu, bv, rel, wgt) = (bus[k], bvs[k], rels[k], wgts[k]);
            if bu <= -1.0 || bv <= -1.0 || bu >= n || bv >= n {
                continue;
            }
            // Trilinear binning into the padded histogram: cell indices shifted by one (the
            // floors are -1..=3, truncation of bu + 1 > 0), orientation bins unwrapped.
            // (Through i32: a saturating cast to usize costs several instructions more.)
            let (cu, cv, co) = (
                (bu + 1.0) as i32 as usize,
                (bv + 1.0) as i32 as usize,
                rel as i32 as usize,
            );
            let (tu, tv, to) = (bu + 1.0 - cu as f32, bv + 1.0 - cv as f32, rel - co as f32);
            let base = (cv * PADDED_CELLS + cu) * PADDED_BINS + co;
            let (w0, w1) = (wgt * (1.0 - tv), wgt * tv);
            for (off, w) in [
                (0, w0 * (1.0 - tu)),
                (PADDED_BINS, w0 * tu),
                (PADDED_CELLS * PADDED_BINS, w1 * (1.0 - tu)),
                ((PADDED_CELLS + 1) * PADDED_BINS, w1 * tu),
            ] {
                hist[base + off] += w * (1.0 - to);
                hist[base + off + 1] += w * to;
            }
        }
    }
    let mut d = [0f32; DESCRIPTOR_LEN];
    for cv in 0..DESCRIPTOR_CELLS {
        for cu in 0..DESCRIPTOR_CELLS {
            let src = ((cv + 1) * PADDED_CELLS + cu + 1) * PADDED_BINS;
            let dst = (cv * DESCRIPTOR_CELLS + cu) * ORIENTATION_BINS;
            d[dst..dst + ORIENTATION_BINS].copy_from_slice(&hist[src..src + ORIENTATION_BINS]);
            // The unwrapped bins 8 and 9 are bins 0 and 1.
            d[dst] += hist[src + ORIENTATION_BINS];
            d[dst + 1] += hist[src + ORIENTATION_BINS + 1];
        }
    }
    normalize_descriptor(&mut d, o.root_sift);
    d
}

/// L2-normalise, clamp at 0.2, renormalise; RootSIFT then takes the square root of the
/// L1-normalised vector. The result has unit L2 norm either way.
fn normalize_descriptor(d: &mut [f32; DESCRIPTOR_LEN], root: bool) {
    let norm = d.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
    for v in d.iter_mut() {
        *v = (*v / norm).min(0.2);
    }
    let norm = d.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
    d.iter_mut().for_each(|v| *v /= norm);
    if root {
        let l1 = d.iter().sum::<f32>().max(1e-12);
        d.iter_mut().for_each(|v| *v = (*v / l1).sqrt());
    }
}

/// What the detector did on one image.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Detection {
    /// The image noise's estimated standard deviation ([0, 1] scale).
    pub noise_sigma: f32,
    /// Extrema admitted from the weaker scan to reach the target (before the count cap; each
    /// may give up to `max_orientations` features).
    pub weak: usize,
    /// Whether the upsampled first octave was used to reach the target.
    pub upsampled: bool,
}

/// Detects and describes SIFT features of a grey image in [0, 1].
pub fn extract(img: &GrayImage, o: &SiftOptions) -> FeatureSet {
    extract_with_detection(img, o).0
}

/// [`extract`], and what the detector did to reach the target.
pub fn extract_with_detection(img: &GrayImage, o: &SiftOptions) -> (FeatureSet, Detection) {
    let noise = noise_sigma(img);
    let (f, d) = extract_from(img, o, o.first_octave, noise);
    let target = o.target_features.min(o.max_features);
    if o.auto_upsample && o.first_octave == 0 && f.len() < target / 2 {
        let (g, e) = extract_from(img, o, -1, noise);
        if g.len() > f.len() {
            return (
                g,
                Detection {
                    upsampled: true,
                    ..e
                },
            );
        }
    }
    (f, d)
}

/// The refined extrema of every octave: those above `peak_threshold` (found as without a
/// target), then, where a cell of the target grid is short of its share, the weaker ones the
/// target admits there (a second scan, only of what the first did not start from).
fn detect(
    octaves: &[Octave],
    o: &SiftOptions,
    noise: f32,
    width: usize,
    height: usize,
) -> (Vec<Extremum>, usize) {
    let pre = 0.8 * o.peak_threshold;
    let strong = scan(octaves, o, noise, |_| o.peak_threshold, |v, _| v > pre);
    if o.target_features == 0 {
        return (strong, 0);
    }
    let g = o.target_grid.max(1);
    let share = o.target_features.div_ceil(g * g);
    let cell = |x: f32, y: f32| {
        let cx = ((x / width as f32 * g as f32) as usize).min(g - 1);
        let cy = ((y / height as f32 * g as f32) as usize).min(g - 1);
        cy * g + cx
    };
    let steps: Vec<f32> = octaves.iter().map(|oct| oct.step).collect();
    let cell_of = |e: &Extremum| cell(e.x * steps[e.octave] + 0.5, e.y * steps[e.octave] + 0.5);
    let mut count = vec![0usize; g * g];
    strong.iter().for_each(|e| count[cell_of(e)] += 1);
    if strong.len() >= o.target_features && count.iter().all(|&c| c >= share) {
        return (strong, 0);
    }
    let short: Vec<bool> = count.iter().map(|&c| c < share).collect();
    let floor = |sd: f32| (o.noise_sigmas * sd).min(o.peak_threshold);
    // The cell column of each sample column and the cell row of each sample row, per octave
    // (`cell`'s own arithmetic, tabulated; the column table without its row term).
    let tables: Vec<(Vec<usize>, Vec<usize>)> = octaves
        .iter()
        .map(|oct| {
            let (w, h, step) = (oct.dog[0].width, oct.dog[0].height, oct.step);
            let column = (0..w)
                .map(|x| cell(x as f32 * step + 0.5, 0.5) % g)
                .collect();
            let row = (0..h)
                .map(|y| cell(0.5, y as f32 * step + 0.5) / g * g)
                .collect();
            (column, row)
        })
        .collect();
    let weak = scan(octaves, o, noise, floor, |v, (oi, x, y)| {
        v <= pre && short[tables[oi].1[y] + tables[oi].0[x]]
    });
    let mut found = strong;
    let admitted = admit(&mut found, &mut count, weak, share, cell_of);
    (found, admitted)
}

/// The extrema refined to at least `threshold(noise sd of the level)` from the samples that
/// `start(|DoG|, (octave, x, y))` accepts and whose |DoG| is above 0.8 times that bound.
fn scan(
    octaves: &[Octave],
    o: &SiftOptions,
    noise: f32,
    threshold: impl Fn(f32) -> f32,
    start: impl Fn(f32, (usize, usize, usize)) -> bool,
) -> Vec<Extremum> {
    let mut found = Vec::new();
    for (oi, oct) in octaves.iter().enumerate() {
        let (w, h) = (oct.dog[0].width, oct.dog[0].height);
        for l in 1..oct.dog.len() - 1 {
            let sd = noise * dog_noise(o, oct.step, l);
            let t = threshold(sd);
            let floor = 0.8 * t;
            for y in 1..h - 1 {
                let row = &oct.dog[l].data[y * w..(y + 1) * w];
                let mut x = 1;
                while x < w - 1 {
                    // Most samples are below the bound: 8 at a time (a vectorised test).
                    if x + 8 < w
                        && !row[x..x + 8]
                            .iter()
                            .fold(false, |any, v| any | (v.abs() > floor))
                    {
                        x += 8;
                        continue;
                    }
                    let v = row[x].abs();
                    if v > floor
                        && start(v, (oi, x, y))
                        && is_extremum(&oct.dog, l, x, y)
                        && let Some(mut e) = refine(oct, oi, l, x, y, o, t)
                    {
                        e.snr = e.response.abs() / sd.max(f32::MIN_POSITIVE);
                        found.push(e);
                    }
                    x += 1;
                }
            }
        }
    }
    found
}

/// Admits weak extrema (highest signal-to-noise first) into the cells that hold fewer than
/// `share` (`count` per cell, `cell_of` an extremum's), up to the share; how many it admitted.
fn admit(
    found: &mut Vec<Extremum>,
    count: &mut [usize],
    mut weak: Vec<Extremum>,
    share: usize,
    cell_of: impl Fn(&Extremum) -> usize,
) -> usize {
    weak.sort_by(|a, b| {
        b.snr
            .total_cmp(&a.snr)
            .then(a.octave.cmp(&b.octave))
            .then(a.y.total_cmp(&b.y))
            .then(a.x.total_cmp(&b.x))
    });
    let mut admitted = 0;
    for e in weak {
        let c = cell_of(&e);
        if count[c] < share {
            count[c] += 1;
            found.push(e);
            admitted += 1;
        }
    }
    admitted
}

fn extract_from(
    img: &GrayImage,
    o: &SiftOptions,
    first_octave: i32,
    noise: f32,
) -> (FeatureSet, Detection) {
    let octaves = scale_space(img, o, first_octave);
    let (mut found, weak) = detect(&octaves, o, noise, img.width, img.height);
    // Strongest first (ties by position, so the order is total), then the grid and count cap.
    found.sort_by(|a, b| {
        b.response
            .abs()
            .total_cmp(&a.response.abs())
            .then(a.octave.cmp(&b.octave))
            .then(a.y.total_cmp(&b.y))
            .then(a.x.total_cmp(&b.x))
    });
    // Gradients of the levels the keypoints sit on, computed once per level (windows overlap);
    // the scale space itself is no longer needed.
    let mut grads: OctaveGradients = octaves
        .iter()
        .map(|oct| (0..oct.gauss.len()).map(|_| None).collect())
        .collect();
    for e in &found {
        let oct = &octaves[e.octave];
        let l = gradient_level(e, oct.gauss.len());
        grads[e.octave][l].get_or_insert_with(|| Gradients::of(&oct.gauss[l]));
    }
    let steps: Vec<f32> = octaves.iter().map(|oct| oct.step).collect();
    drop(octaves);
    let gradients_of = |e: &Extremum| {
        let levels = &grads[e.octave];
        levels[gradient_level(e, levels.len())]
            .as_ref()
            .expect("gradients computed for every extremum's level")
    };
    // Orientations (one keypoint each), then the grid and count cap, then descriptors of the
    // kept keypoints only. Without a grid the cap keeps the first `max_features`, so the
    // orientations of weaker extrema are not even needed.
    let s = o.levels_per_octave as f32;
    let mut keypoints = Vec::new();
    let mut sources: Vec<(usize, f32)> = Vec::new();
    for (i, e) in found.iter().enumerate() {
        if o.grid <= 1 && keypoints.len() >= o.max_features {
            break;
        }
        let step = steps[e.octave];
        for angle in orientations(gradients_of(e), e, o) {
            keypoints.push(Keypoint {
                x: e.x * step + 0.5,
                y: e.y * step + 0.5,
                scale: o.sigma0 * 2f32.powf(e.level / s) * step,
                orientation: angle,
                response: e.response.abs(),
            });
            sources.push((i, angle));
        }
    }
    let keep = select(&keypoints, img.width, img.height, o.max_features, o.grid);
    // Descriptors computed level by level in raster order (neighbouring windows share cache
    // lines of the gradient maps), stored in the kept order.
    let mut order: Vec<usize> = (0..keep.len()).collect();
    order.sort_by_key(|&n| {
        let e = &found[sources[keep[n]].0];
        let level = gradient_level(e, grads[e.octave].len());
        (e.octave, level, e.y.to_bits(), e.x.to_bits(), n)
    });
    let mut descriptors = vec![[0f32; DESCRIPTOR_LEN]; keep.len()];
    for n in order {
        let (i, angle) = sources[keep[n]];
        let e = &found[i];
        descriptors[n] = descriptor(gradients_of(e), e, angle, o);
    }
    let float_descriptors: Vec<f32> = descriptors.into_iter().flatten().collect();
    let features = FeatureSet {
        keypoints: keep.iter().map(|&i| keypoints[i]).collect(),
        descriptor_len: DESCRIPTOR_LEN,
        float_descriptors,
        binary_descriptors: Vec::new(),
    };
    let detection = Detection {
        noise_sigma: noise,
        weak,
        upsampled: first_octave < 0,
    };
    (features, detection)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob_image(w: usize, h: usize, blobs: &[(f32, f32, f32, f32)]) -> GrayImage {
        let mut data = vec![0.2f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                for &(bx, by, s, a) in blobs {
                    let r2 = (px - bx).powi(2) + (py - by).powi(2);
                    data[y * w + x] += a * (-r2 / (2.0 * s * s)).exp();
                }
            }
        }
        GrayImage {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn fast_atan2_is_within_2e5_rad_of_libm_in_every_octant() {
        let mut worst = 0f32;
        for i in 0..720 {
            let t = i as f32 / 720.0 * std::f32::consts::TAU;
            for r in [1e-3f32, 1.0, 250.0] {
                let (y, x) = (r * t.sin(), r * t.cos());
                let d = (fast_atan2(y, x) - y.atan2(x)).abs();
                // pi and -pi are the same direction.
                worst = worst.max(d.min((d - std::f32::consts::TAU).abs()));
            }
        }
        assert!(worst < 2e-5, "worst error {worst} rad");
        assert_eq!(fast_atan2(0.0, 0.0), 0.0);
        assert_eq!(fast_atan2(0.0, 2.0), 0.0);
        assert!((fast_atan2(3.0, 0.0) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        assert!((fast_atan2(-3.0, 0.0) + std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    }

    #[test]
    fn blur_keeps_a_constant_image_and_the_mass_of_an_impulse() {
        let flat = GrayImage {
            width: 40,
            height: 30,
            data: vec![0.25; 1200],
        };
        let b = blur(&flat, 2.3);
        assert!(b.data.iter().all(|v| (v - 0.25).abs() < 1e-6));
        // An impulse far from the edges spreads into a Gaussian of the same mass and sigma.
        let mut imp = GrayImage {
            width: 64,
            height: 64,
            data: vec![0.0; 64 * 64],
        };
        imp.data[32 * 64 + 20] = 1.0;
        let b = blur(&imp, 2.0);
        let mass: f32 = b.data.iter().sum();
        assert!((mass - 1.0).abs() < 1e-5, "{mass}");
        let var_x: f32 = b
            .data
            .iter()
            .enumerate()
            .map(|(i, v)| v * ((i % 64) as f32 - 20.0).powi(2))
            .sum();
        assert!((var_x - 4.0).abs() < 0.01, "{var_x}");
        assert_eq!(b.at(20, 32 - 3), b.at(20, 32 + 3));
        assert_eq!(b.at(20 - 5, 32), b.at(20 + 5, 32));
    }

    /// A target grid finer than the image is tall: the weak scan's cell tables must still
    /// give each sample its own cell (a column table that carried a row term read past the
    /// cells here).
    #[test]
    fn a_target_grid_finer_than_the_image_keeps_the_weak_scan_in_its_cells() {
        let blobs: Vec<(f32, f32, f32, f32)> = (0..24)
            .map(|i| (4.0 + 5.0 * i as f32, 4.0 + (i % 3) as f32 * 4.0, 1.2, 0.02))
            .collect();
        let img = blob_image(128, 16, &blobs);
        let o = SiftOptions {
            target_grid: 32,
            target_features: 4096,
            ..Default::default()
        };
        let f = extract(&img, &o);
        assert!(!f.is_empty(), "no features");
    }

    #[test]
    fn a_gaussian_blob_is_found_at_its_centre_and_scale() {
        let img = blob_image(96, 96, &[(40.3, 51.7, 4.0, 0.6)]);
        let f = extract(&img, &SiftOptions::default());
        let k = f
            .keypoints
            .iter()
            .min_by(|a, b| {
                ((a.x - 40.3).hypot(a.y - 51.7)).total_cmp(&(b.x - 40.3).hypot(b.y - 51.7))
            })
            .unwrap();
        assert!(
            (k.x - 40.3).abs() < 0.15 && (k.y - 51.7).abs() < 0.15,
            "{k:?}"
        );
        // The scale-normalised DoG of a Gaussian blob of sigma s peaks near sigma = s.
        assert!((k.scale / 4.0 - 1.0).abs() < 0.25, "{k:?}");
    }

    /// A deterministic textured image: many blobs of mixed sizes and signs.
    pub(crate) fn texture(w: usize, h: usize, seed: u64) -> GrayImage {
        let mut s = seed;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        let blobs: Vec<(f32, f32, f32, f32)> = (0..(w * h / 150))
            .map(|_| {
                (
                    r() * w as f32,
                    r() * h as f32,
                    1.5 + 5.0 * r() * r(),
                    0.6 * (r() - 0.5),
                )
            })
            .collect();
        blob_image(w, h, &blobs)
    }

    /// Seeded Gaussian noise of `sigma` added to `img`.
    fn noisy(img: &GrayImage, sigma: f32, seed: u64) -> GrayImage {
        let mut s = seed;
        let mut u = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64).max(1e-12)
        };
        let data = img
            .data
            .iter()
            .map(|v| {
                let (a, b) = (u(), u());
                v + sigma * ((-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()) as f32
            })
            .collect();
        GrayImage {
            width: img.width,
            height: img.height,
            data,
        }
    }

    #[test]
    fn the_noise_estimate_and_the_dog_noise_model_match_white_noise() {
        let flat = GrayImage {
            width: 200,
            height: 160,
            data: vec![0.5; 200 * 160],
        };
        let img = noisy(&flat, 0.02, 11);
        let est = noise_sigma(&img);
        assert!((est / 0.02 - 1.0).abs() < 0.05, "{est}");
        // A noise-free image is at the 8-bit quantisation's noise.
        assert!((noise_sigma(&flat) - 1.0 / (255.0 * 12f32.sqrt())).abs() < 1e-6);
        // Each DoG level's standard deviation as the model predicts (octaves 0 and 1).
        let o = SiftOptions::default();
        let octaves = scale_space(&img, &o, 0);
        for (oi, oct) in octaves.iter().take(2).enumerate() {
            for l in 1..3 {
                let d = &oct.dog[l];
                let (w, h) = (d.width, d.height);
                // Away from the clamped edges.
                let inner: Vec<f32> = (10..h - 10)
                    .flat_map(|y| (10..w - 10).map(move |x| (x, y)))
                    .map(|(x, y)| d.at(x, y))
                    .collect();
                let sd = (inner.iter().map(|v| v * v).sum::<f32>() / inner.len() as f32).sqrt();
                let model = 0.02 * dog_noise(&o, oct.step, l);
                assert!(
                    (sd / model - 1.0).abs() < 0.15,
                    "octave {oi} level {l}: {sd} vs {model}"
                );
            }
        }
    }

    #[test]
    fn a_faint_image_reaches_the_target_and_a_strong_one_is_detected_as_without_it() {
        let strong = texture(320, 240, 5);
        let fixed = SiftOptions {
            target_features: 0,
            ..SiftOptions::default()
        };
        let adaptive = SiftOptions {
            target_features: 256,
            ..SiftOptions::default()
        };
        // Every cell holds its share of a target of 64: nothing changes.
        let met = SiftOptions {
            target_features: 64,
            ..SiftOptions::default()
        };
        let (a, d) = extract_with_detection(&strong, &met);
        assert_eq!((d.weak, d.upsampled), (0, false));
        assert_eq!(a, extract(&strong, &fixed));
        // The same texture at 5 % of its contrast, with noise of 0.002.
        let faint = noisy(
            &GrayImage {
                data: strong.data.iter().map(|v| 0.5 + 0.05 * (v - 0.2)).collect(),
                ..strong.clone()
            },
            0.002,
            3,
        );
        let before = extract(&faint, &fixed).len();
        let (b, d) = extract_with_detection(&faint, &adaptive);
        eprintln!(
            "faint: {before} features at the fixed threshold, {} adapted ({d:?})",
            b.len()
        );
        assert!(before < 64, "{before}");
        assert!(b.len() >= 200 && d.weak > 0, "{} {d:?}", b.len());
        // Spread: every cell of the 4 x 4 target grid holds some.
        let mut cells = [0usize; 16];
        for k in &b.keypoints {
            let (cx, cy) = ((k.x / 320.0 * 4.0) as usize, (k.y / 240.0 * 4.0) as usize);
            cells[cy.min(3) * 4 + cx.min(3)] += 1;
        }
        assert!(cells.iter().all(|&c| c > 0), "{cells:?}");
    }

    #[test]
    fn features_survive_a_quarter_turn() {
        let img = texture(256, 192, 3);
        // Rotate 90 degrees clockwise: (x, y) -> (h - y, x) in continuous coordinates.
        let (w, h) = (img.width, img.height);
        let mut rot = GrayImage {
            width: h,
            height: w,
            data: vec![0.0; w * h],
        };
        for y in 0..h {
            for x in 0..w {
                rot.data[x * h + (h - 1 - y)] = img.at(x, y);
            }
        }
        let o = SiftOptions::default();
        let a = extract(&img, &o);
        let b = extract(&rot, &o);
        assert!(a.keypoints.len() > 100, "{}", a.keypoints.len());
        let mut repeated = 0;
        let mut matched = 0;
        for (i, k) in a.keypoints.iter().enumerate() {
            let (tx, ty) = (h as f32 - k.y, k.x);
            let near = b
                .keypoints
                .iter()
                .enumerate()
                .filter(|(_, q)| {
                    (q.x - tx).hypot(q.y - ty) < 0.5 && (q.scale / k.scale - 1.0).abs() < 0.2
                })
                .map(|(j, _)| j)
                .collect::<Vec<_>>();
            if near.is_empty() {
                continue;
            }
            repeated += 1;
            // The nearest descriptor in b is one of those.
            let da = &a.float_descriptors[i * 128..(i + 1) * 128];
            let best = (0..b.keypoints.len())
                .min_by(|&p, &q| {
                    let d = |j: usize| {
                        b.float_descriptors[j * 128..(j + 1) * 128]
                            .iter()
                            .zip(da)
                            .map(|(x, y)| (x - y) * (x - y))
                            .sum::<f32>()
                    };
                    d(p).total_cmp(&d(q))
                })
                .unwrap();
            if near.contains(&best) {
                matched += 1;
            }
        }
        let n = a.keypoints.len() as f32;
        eprintln!(
            "{} keypoints, {repeated} repeated after a quarter turn, {matched} matched by descriptor",
            a.keypoints.len()
        );
        assert!(repeated as f32 > 0.6 * n, "repeatability {repeated} / {n}");
        assert!(
            matched as f32 > 0.9 * repeated as f32,
            "descriptor matches {matched} / {repeated}"
        );
        for k in 0..a.keypoints.len() {
            let norm: f32 = a.float_descriptors[k * 128..(k + 1) * 128]
                .iter()
                .map(|v| v * v)
                .sum();
            assert!((norm - 1.0).abs() < 1e-4);
        }
    }
}
