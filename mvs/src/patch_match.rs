//! PatchMatch stereo for one reference image: a depth and a normal per pixel, found by random
//! initialisation, checkerboard propagation of the neighbours' planes and random refinement
//! (Galliani et al. 2015, Gipuma), with ACMH's adaptive sampling of the neighbours and its
//! per-pixel multi-view selection (Xu and Tao 2019), and ACMM's geometric-consistency term
//! (the same paper).
//!
//! The cost of a plane hypothesis against one source is `1 - NCC` over a bilaterally weighted
//! window (COLMAP's `patch_match_stereo`), the reference window lifted to rays once and
//! warped into the source through the plane-induced homography and the source's exact lens.
//! Red pixels read only black ones and vice versa, and every random number is a hash of
//! (seed, image, pixel, iteration, draw), so the maps are the same at any thread count.

use crate::depth_map::DepthMap;
use crate::lens::{Expansion, Lens};
use crate::options::PatchMatchOptions;
use crate::view::{LevelImage, ViewGeometry};
use glam::{Mat3, Vec3};
use rayon::prelude::*;

/// The cost of a hypothesis no source can judge.
pub const MAX_COST: f32 = 2.0;

/// One source image as the reference sees it.
pub struct Source<'a> {
    pub image: &'a LevelImage,
    pub lens: Lens,
    /// `src_from_ref`.
    pub rotation: Mat3,
    pub translation: Vec3,
    /// The source's depth map for the geometric term (with its rays), when there is one.
    pub depth: Option<SourceDepth<'a>>,
}

impl<'a> Source<'a> {
    /// `source` as `reference` sees it (the relative pose composed in f64: world coordinates
    /// may be large, the inner loop's f32 only ever holds camera-frame ones).
    pub fn new(
        reference: &ViewGeometry,
        source: &ViewGeometry,
        image: &'a LevelImage,
        depth: Option<SourceDepth<'a>>,
    ) -> Source<'a> {
        let rr = reference.cam_from_world.rotation_matrix();
        let rs = source.cam_from_world.rotation_matrix();
        let r = rs * rr.transpose();
        let t = source.cam_from_world.translation - r * reference.cam_from_world.translation;
        Source {
            image,
            lens: source.lens,
            rotation: r.as_mat3(),
            translation: t.as_vec3(),
            depth,
        }
    }
}

/// What the geometric term needs of a source: its depth map and its pixels' rays.
pub struct SourceDepth<'a> {
    pub map: &'a DepthMap,
    pub rays: &'a [[f32; 2]],
}

/// One reference image's stereo problem.
pub struct Problem<'a> {
    pub image: &'a LevelImage,
    pub lens: Lens,
    pub rays: &'a [[f32; 2]],
    pub sources: Vec<Source<'a>>,
    /// Depth range of the random hypotheses (m).
    pub depth_range: (f32, f32),
    pub options: &'a PatchMatchOptions,
    /// Hashed with every pixel's draws: the run seed and the view index.
    pub seed: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Hypothesis {
    depth: f32,
    normal: Vec3,
}

/// The reference window around one pixel, lifted to rays `(u, v, 1)`, with its bilateral
/// weights (structure of arrays: the sample loop reads them in order).
struct Window {
    u: Vec<f32>,
    v: Vec<f32>,
    grey: Vec<f32>,
    weight: Vec<f32>,
    sum_w: f32,
    sum_wa: f32,
    sum_waa: f32,
    /// Scratch for the samples' positions in a source, reused by every cost of the window.
    xs: Vec<f32>,
    ys: Vec<f32>,
    /// Scratch of `window`: the samples' pixels and squared offsets, their grey differences.
    keys: Vec<(usize, f32)>,
    diffs: Vec<f32>,
}

impl Window {
    /// An empty window whose buffers every pixel of a row reuses.
    fn new() -> Window {
        let buffer = || Vec::with_capacity(MAX_WINDOW_SAMPLES);
        Window {
            u: buffer(),
            v: buffer(),
            grey: buffer(),
            weight: buffer(),
            sum_w: 0.0,
            sum_wa: 0.0,
            sum_waa: 0.0,
            xs: buffer(),
            ys: buffer(),
            keys: Vec::with_capacity(MAX_WINDOW_SAMPLES),
            diffs: buffer(),
        }
    }
}

/// Window samples at most (11 x 11 at step 1, or 21 x 21 at step 2); options beyond are
/// refused before a run.
pub const MAX_WINDOW_SAMPLES: usize = 128;

/// SplitMix64 of a key: the per-pixel random numbers.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

struct Draws(u64);

impl Draws {
    fn new(seed: u64, pixel: usize, iteration: usize) -> Draws {
        Draws(mix(seed ^ mix(pixel as u64 ^ mix(iteration as u64 + 1))))
    }
    /// Uniform in [0, 1).
    fn next(&mut self) -> f32 {
        self.0 = mix(self.0);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

impl<'a> Problem<'a> {
    fn width(&self) -> usize {
        self.image.width
    }

    fn ray(&self, k: usize) -> Vec3 {
        let [u, v] = self.rays[k];
        Vec3::new(u, v, 1.0)
    }

    /// Fills `win` with the window around pixel `(x, y)`; false where fewer than 4 of its
    /// samples lie in the image and have rays.
    fn window(&self, x: usize, y: usize, win: &mut Window) -> bool {
        let o = self.options;
        let (w, h) = (self.image.width as i64, self.image.height as i64);
        let r = o.window_radius_px as i64;
        let step = o.window_step_px.max(1) as i64;
        let centre = self.image.grey[y * self.width() + x];
        win.keys.clear();
        let mut dy = -r;
        while dy <= r {
            let mut dx = -r;
            while dx <= r {
                let (qx, qy) = (x as i64 + dx, y as i64 + dy);
                if qx >= 0 && qy >= 0 && qx < w && qy < h {
                    let k = (qy * w + qx) as usize;
                    let [u, v] = self.rays[k];
                    if u.is_finite() && v.is_finite() {
                        win.keys.push((k, (dx * dx + dy * dy) as f32));
                    }
                }
                dx += step;
            }
            dy += step;
        }
        let n = win.keys.len();
        if n < 4 {
            return false;
        }
        let sc = 2.0 * self.colour_sigma(centre, &win.keys, &mut win.diffs).powi(2);
        let ss = 2.0 * o.sigma_spatial_px * o.sigma_spatial_px;
        for buffer in [&mut win.u, &mut win.v, &mut win.grey, &mut win.weight] {
            buffer.clear();
        }
        (win.sum_w, win.sum_wa, win.sum_waa) = (0.0, 0.0, 0.0);
        for &(k, d2) in &win.keys {
            let [u, v] = self.rays[k];
            let a = self.image.grey[k];
            let wt = (-d2 / ss - (a - centre) * (a - centre) / sc).exp();
            win.u.push(u);
            win.v.push(v);
            win.grey.push(a);
            win.weight.push(wt);
            win.sum_w += wt;
            win.sum_wa += wt * a;
            win.sum_waa += wt * a * a;
        }
        win.xs.resize(n, 0.0);
        win.ys.resize(n, 0.0);
        true
    }

    /// The bilateral weight's colour sigma at a window: `sigma_color`, or narrower where the
    /// window's own texture is finer, `sigma_color_texture` times the median grey difference
    /// of its samples from the centre (so a sample off by far more than the surface's own
    /// texture, another surface's colour, weighs little), at least `sigma_color_min`.
    fn colour_sigma(&self, centre: f32, keys: &[(usize, f32)], diffs: &mut Vec<f32>) -> f32 {
        let o = self.options;
        if o.sigma_color_texture <= 0.0 {
            return o.sigma_color;
        }
        diffs.clear();
        diffs.extend(
            keys.iter()
                .map(|&(k, _)| (self.image.grey[k] - centre).abs()),
        );
        let mid = diffs.len() / 2;
        let (_, median, _) = diffs.select_nth_unstable_by(mid, f32::total_cmp);
        (o.sigma_color_texture * *median).clamp(o.sigma_color_min, o.sigma_color)
    }

    /// `1 - NCC` of hypothesis `h` at pixel `k` against source `s`.
    fn photometric_cost(&self, win: &mut Window, k: usize, s: &Source, h: &Hypothesis) -> f32 {
        let x0 = self.ray(k) * h.depth;
        let c = h.normal.dot(x0);
        if c >= 0.0 {
            return MAX_COST;
        }
        // X on the plane n.X = c maps to R X + t = (R + t n^T / c) X; written out in scalars
        // because this loop is the stereo's time.
        let m = s.rotation.to_cols_array();
        let (t, n) = (s.translation, h.normal / c);
        let (h00, h01, h02) = (m[0] + t.x * n.x, m[3] + t.x * n.y, m[6] + t.x * n.z);
        let (h10, h11, h12) = (m[1] + t.y * n.x, m[4] + t.y * n.y, m[7] + t.y * n.z);
        let (h20, h21, h22) = (m[2] + t.z * n.x, m[5] + t.z * n.y, m[8] + t.z * n.z);
        // First the window's positions in the source (no branches, so it vectorises; NaN
        // where a sample does not project), then the lookups. The lens is expanded to second
        // order about the window's centre (evaluated once per cost, not per sample): exact for
        // a pinhole, and without the first order's bias for a distorted lens (see
        // `Lens::expanded`).
        let homography = [h00, h01, h02, h10, h11, h12, h20, h21, h22];
        let [uc, vc] = self.rays[k];
        let pz = h20 * uc + h21 * vc + h22;
        if !(pz > 0.0) {
            return MAX_COST;
        }
        let centre = (
            (h00 * uc + h01 * vc + h02) / pz,
            (h10 * uc + h11 * vc + h12) / pz,
        );
        let Some(mut expansion) = s.lens.expanded(centre.0, centre.1) else {
            return MAX_COST;
        };
        // Corner-based pixels less a half: the bilinear lookup's grid.
        expansion.pixel = (expansion.pixel.0 - 0.5, expansion.pixel.1 - 0.5);
        project(
            centre,
            &expansion,
            &homography,
            &win.u,
            &win.v,
            &mut win.xs,
            &mut win.ys,
        );
        let img = s.image;
        let (wmax, hmax) = ((img.width - 1) as f32, (img.height - 1) as f32);
        let (stride, g) = (img.width, &img.grey[..]);
        // Reference sums over the whole window, less the samples that miss the source.
        let (mut miss_w, mut miss_wa, mut miss_waa) = (0.0f32, 0.0, 0.0);
        let (mut swb, mut swbb, mut swab) = (0.0f32, 0.0, 0.0);
        let samples = win
            .xs
            .iter()
            .zip(&win.ys)
            .zip(win.weight.iter().zip(&win.grey));
        for ((&fx, &fy), (&wt, &a)) in samples {
            if !(fx >= 0.0 && fy >= 0.0 && fx < wmax && fy < hmax) {
                miss_w += wt;
                miss_wa += wt * a;
                miss_waa += wt * a * a;
                continue;
            }
            // 0 <= fx < width - 1 and 0 <= fy < height - 1 were just checked, so the
            // truncations are floors that fit, and the four reads are in bounds.
            let (x0, y0) = unsafe { (fx.to_int_unchecked::<u32>(), fy.to_int_unchecked::<u32>()) };
            let (ax, ay) = (fx - x0 as f32, fy - y0 as f32);
            let q = y0 as usize * stride + x0 as usize;
            let (g00, g01, g10, g11) = unsafe {
                (
                    *g.get_unchecked(q),
                    *g.get_unchecked(q + 1),
                    *g.get_unchecked(q + stride),
                    *g.get_unchecked(q + stride + 1),
                )
            };
            let top = g00 + ax * (g01 - g00);
            let bottom = g10 + ax * (g11 - g10);
            let b = top + ay * (bottom - top);
            let wb = wt * b;
            swb += wb;
            swbb += wb * b;
            swab += wb * a;
        }
        let sw = win.sum_w - miss_w;
        let swa = win.sum_wa - miss_wa;
        let swaa = win.sum_waa - miss_waa;
        // Most of the window must land inside the source.
        if sw < 0.75 * win.sum_w {
            return MAX_COST;
        }
        let var_a = swaa - swa * swa / sw;
        let var_b = swbb - swb * swb / sw;
        let cov = swab - swa * swb / sw;
        let floor = 1e-5 * sw;
        if var_a < floor || var_b < floor {
            return MAX_COST;
        }
        (1.0 - cov / (var_a * var_b).sqrt()).clamp(0.0, MAX_COST)
    }

    /// Forward-backward reprojection error (px) of hypothesis `h` at pixel `(x, y)` through
    /// source `s`'s depth map, clipped.
    fn geometric_error(&self, x: usize, y: usize, s: &Source, h: &Hypothesis) -> f32 {
        let max = self.options.geometric_max_error_px;
        let Some(d) = &s.depth else {
            return 0.0;
        };
        let k = y * self.width() + x;
        let p_src = s.rotation * (self.ray(k) * h.depth) + s.translation;
        if p_src.z <= 0.0 {
            return max;
        }
        let Some((qx, qy)) = s.lens.pixel(p_src.x / p_src.z, p_src.y / p_src.z) else {
            return max;
        };
        if !(qx >= 0.0 && qy >= 0.0) {
            return max;
        }
        let (ix, iy) = (qx as usize, qy as usize);
        if ix >= d.map.width || iy >= d.map.height {
            return max;
        }
        let q = iy * d.map.width + ix;
        let depth = d.map.depth[q];
        if !(depth > 0.0) {
            return max;
        }
        let [u, v] = d.rays[q];
        let back_src = Vec3::new(u, v, 1.0) * depth;
        // ref_from_src = R^T (X - t).
        let back = s.rotation.transpose() * (back_src - s.translation);
        if back.z <= 0.0 {
            return max;
        }
        match self.lens.pixel(back.x / back.z, back.y / back.z) {
            Some((bx, by)) => {
                let (ex, ey) = (bx - (x as f32 + 0.5), by - (y as f32 + 0.5));
                (ex * ex + ey * ey).sqrt().min(max)
            }
            None => max,
        }
    }

    /// The cost of `h` against every source (photometric plus, where the source has a depth
    /// map, the weighted geometric error).
    /// Sources whose `only` weight is zero are skipped (their cost NaN, which the view
    /// weights and the weighted cost pass over).
    #[allow(clippy::too_many_arguments)]
    fn costs(
        &self,
        win: &mut Window,
        x: usize,
        y: usize,
        h: &Hypothesis,
        only: Option<&[f32]>,
        known_errors: Option<&[f32]>,
        out: &mut [f32],
    ) {
        for (j, s) in self.sources.iter().enumerate() {
            out[j] = if only.is_some_and(|w| w[j] == 0.0) {
                f32::NAN
            } else {
                self.cost(win, x, y, s, h, known_errors.map(|e| e[j]))
            };
        }
    }

    /// The cost of `h` at pixel `(x, y)` against source `s`: photometric plus, where the source
    /// has a depth map, the weighted geometric error (`known_error` if given). Never negative.
    fn cost(
        &self,
        win: &mut Window,
        x: usize,
        y: usize,
        s: &Source,
        h: &Hypothesis,
        known_error: Option<f32>,
    ) -> f32 {
        let mut c = self.photometric_cost(win, y * self.width() + x, s, h);
        if s.depth.is_some() {
            let e = known_error.unwrap_or_else(|| self.geometric_error(x, y, s, h));
            c += self.options.geometric_weight * e;
        }
        c
    }

    /// [`weighted`] of `h`'s costs under `weights`, or None as soon as the sources costed so
    /// far show it is not below `bound`. Costs are never negative, so the partial sum only
    /// grows (float addition of a non-negative term is monotone too): the same choice as
    /// costing every source, for fewer costs.
    #[allow(clippy::too_many_arguments)]
    fn weighted_cost_below(
        &self,
        win: &mut Window,
        x: usize,
        y: usize,
        h: &Hypothesis,
        weights: &[f32],
        total_weight: f32,
        bound: f32,
    ) -> Option<f32> {
        if total_weight.is_nan() || total_weight <= 0.0 {
            return (MAX_COST < bound).then_some(MAX_COST);
        }
        let mut sum = 0.0f32;
        for (s, &wt) in self.sources.iter().zip(weights) {
            if wt > 0.0 {
                sum += self.cost(win, x, y, s, h, None) * wt;
                if sum / total_weight >= bound {
                    return None;
                }
            }
        }
        let c = sum / total_weight;
        (c < bound).then_some(c)
    }

    /// The plane of `h` at pixel `from` as a hypothesis at pixel `to`: its normal, and the
    /// depth where `to`'s ray meets it (Gipuma's and COLMAP's propagation: a slanted surface's
    /// plane carries over exactly, its depth does not); `h` itself where the ray misses.
    fn propagated(&self, h: Hypothesis, from: usize, to: usize) -> Hypothesis {
        let plane = h.normal.dot(self.ray(from) * h.depth);
        let depth = plane / h.normal.dot(self.ray(to));
        let (lo, hi) = self.depth_range;
        if depth >= lo && depth <= hi {
            Hypothesis { depth, ..h }
        } else {
            h
        }
    }

    fn random_hypothesis(&self, k: usize, draws: &mut Draws) -> Hypothesis {
        let (lo, hi) = self.depth_range;
        Hypothesis {
            depth: lo + (hi - lo) * draws.next(),
            normal: self.random_normal(k, draws),
        }
    }

    /// A unit normal facing the camera at pixel `k`, not grazing.
    fn random_normal(&self, k: usize, draws: &mut Draws) -> Vec3 {
        let view = self.ray(k).normalize();
        for _ in 0..8 {
            let z = 2.0 * draws.next() - 1.0;
            let phi = std::f32::consts::TAU * draws.next();
            let r = (1.0 - z * z).max(0.0).sqrt();
            let mut n = Vec3::new(r * phi.cos(), r * phi.sin(), z);
            if n.dot(view) > 0.0 {
                n = -n;
            }
            if n.dot(view) < -0.1 {
                return n;
            }
        }
        -view
    }

    fn perturbed_normal(&self, k: usize, n: Vec3, scale: f32, draws: &mut Draws) -> Vec3 {
        let view = self.ray(k).normalize();
        let d =
            Vec3::new(draws.next() - 0.5, draws.next() - 0.5, draws.next() - 0.5) * (2.0 * scale);
        let m = (n + d).normalize_or(n);
        if m.dot(view) < -0.1 { m } else { n }
    }
}

/// The window's rays `(u, v, 1)` through the plane-induced `homography` (row-major) and the
/// lens expanded about normalised undistorted `centre` into source pixel positions; NaN where
/// a sample does not project. Free of branches, so the loop vectorises.
#[inline(always)]
fn project(
    centre: (f32, f32),
    lens: &Expansion,
    homography: &[f32; 9],
    us: &[f32],
    vs: &[f32],
    xs: &mut [f32],
    ys: &mut [f32],
) {
    let [h00, h01, h02, h10, h11, h12, h20, h21, h22] = *homography;
    let (u0, v0) = centre;
    for ((xo, yo), (&u, &v)) in xs.iter_mut().zip(ys.iter_mut()).zip(us.iter().zip(vs)) {
        let pz = h20 * u + h21 * v + h22;
        let iz = if pz > 0.0 { 1.0 / pz } else { f32::NAN };
        let (du, dv) = (
            (h00 * u + h01 * v + h02) * iz - u0,
            (h10 * u + h11 * v + h12) * iz - v0,
        );
        (*xo, *yo) = lens.at(du, dv);
    }
}

/// ACMH's view weights from the cost matrix of the candidate hypotheses (rows) against the
/// sources (columns): a source counts where enough candidates match well in it and few badly.
fn view_weights(costs: &[f32], n_sources: usize, iteration: usize, out: &mut [f32]) {
    let rows = costs.len() / n_sources;
    let good_below = 0.8 * (-((iteration * iteration) as f32) / 90.0).exp();
    let bad_above = 1.2;
    let beta2 = 2.0 * 0.3 * 0.3;
    let mut any = false;
    for j in 0..n_sources {
        let (mut good, mut bad, mut conf) = (0usize, 0usize, 0.0f32);
        for h in 0..rows {
            let c = costs[h * n_sources + j];
            if c < good_below {
                good += 1;
                conf += (-c * c / beta2).exp();
            } else if c > bad_above {
                bad += 1;
            }
        }
        out[j] = if good >= 2 && bad < 3 {
            any = true;
            conf / good as f32
        } else {
            0.0
        };
    }
    if !any {
        // No source is trusted: the two with the best candidate, equally.
        let mut best: Vec<(f32, usize)> = (0..n_sources)
            .map(|j| {
                (
                    (0..rows)
                        .map(|h| costs[h * n_sources + j])
                        .fold(MAX_COST, f32::min),
                    j,
                )
            })
            .collect();
        best.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        for (_, j) in best.iter().take(2) {
            out[*j] = 1.0;
        }
    }
}

fn weighted(costs: &[f32], weights: &[f32]) -> f32 {
    let (mut s, mut w) = (0.0, 0.0);
    for (c, wt) in costs.iter().zip(weights) {
        if *wt > 0.0 {
            s += c * wt;
            w += wt;
        }
    }
    if w > 0.0 { s / w } else { MAX_COST }
}

/// ACMH's adaptive checkerboard: four near V-shaped areas and four far strips, each giving
/// its best (lowest-cost) pixel of the other colour. Offsets for "up"; the others are turns.
const NEAR_UP: [(i32, i32); 6] = [(0, -1), (-1, -2), (1, -2), (0, -3), (-2, -3), (2, -3)];
const FAR_UP: [(i32, i32); 10] = [
    (0, -5),
    (0, -7),
    (0, -9),
    (0, -11),
    (0, -13),
    (0, -15),
    (0, -17),
    (0, -19),
    (0, -21),
    (0, -23),
];

fn turn(o: (i32, i32), quarter: usize) -> (i32, i32) {
    match quarter {
        0 => o,
        1 => (-o.1, o.0),
        2 => (-o.0, -o.1),
        _ => (o.1, -o.0),
    }
}

/// Estimates the depth map of `p`, starting from `init` (the photometric pass' map, for the
/// geometric pass) or from random hypotheses. Panics on options `PatchMatchOptions::check`
/// refuses.
pub fn estimate(
    p: &Problem,
    init: Option<&DepthMap>,
    iterations: usize,
    first_iteration: usize,
) -> DepthMap {
    let mut map = estimate_unfiltered(p, init, iterations, first_iteration);
    drop_costly(&mut map, p.options.filter_max_cost);
    map
}

/// Drops (depth 0) every pixel whose cost is not below `max_cost`.
pub fn drop_costly(map: &mut DepthMap, max_cost: f32) {
    for k in 0..map.depth.len() {
        if !(map.cost[k] < max_cost) {
            map.depth[k] = 0.0;
        }
    }
}

/// [`estimate`] without the final cost filter: every pixel keeps its best hypothesis (the
/// coarse level of coarse-to-fine hands all of them on).
pub fn estimate_unfiltered(
    p: &Problem,
    init: Option<&DepthMap>,
    iterations: usize,
    first_iteration: usize,
) -> DepthMap {
    if let Err(e) = p.options.check() {
        panic!("{e}");
    }
    let (w, h) = (p.image.width, p.image.height);
    let n = p.sources.len();
    let mut map = match init {
        Some(m) => m.clone(),
        None => DepthMap::empty(w, h),
    };
    if n == 0 {
        map.depth.iter_mut().for_each(|d| *d = 0.0);
        return map;
    }
    if init.is_none() {
        // Random hypotheses, each scored by its best two sources.
        let rows: Vec<Vec<(f32, [f32; 3], f32)>> = (0..h)
            .into_par_iter()
            .map(|y| {
                let mut costs = vec![0.0f32; n];
                let mut win = Window::new();
                (0..w)
                    .map(|x| {
                        let k = y * w + x;
                        let mut draws = Draws::new(p.seed, k, 0);
                        let hyp = p.random_hypothesis(k, &mut draws);
                        let cost = if p.window(x, y, &mut win) && p.ray(k).is_finite() {
                            p.costs(&mut win, x, y, &hyp, None, None, &mut costs);
                            costs.sort_by(f32::total_cmp);
                            costs.iter().take(2).sum::<f32>() / n.min(2) as f32
                        } else {
                            MAX_COST
                        };
                        (hyp.depth, hyp.normal.to_array(), cost)
                    })
                    .collect()
            })
            .collect();
        for (y, row) in rows.into_iter().enumerate() {
            for (x, (d, nrm, c)) in row.into_iter().enumerate() {
                let k = y * w + x;
                map.depth[k] = d;
                map.normal[k] = nrm;
                map.cost[k] = c;
            }
        }
    }
    for t in first_iteration..first_iteration + iterations {
        for colour in 0..2 {
            half_sweep(p, &mut map, t, colour);
        }
    }
    map
}

/// `coarse` (a map of the same camera at half the size, with its rays) as the starting state
/// at full size: each pixel takes its coarse pixel's plane, its depth where its own ray meets
/// that plane.
pub fn upsample(
    coarse: &DepthMap,
    coarse_rays: &[[f32; 2]],
    rays: &[[f32; 2]],
    width: usize,
    height: usize,
) -> DepthMap {
    let mut out = DepthMap::empty(width, height);
    for y in 0..height {
        for x in 0..width {
            let (cx, cy) = (
                (x / 2).min(coarse.width - 1),
                (y / 2).min(coarse.height - 1),
            );
            let c = cy * coarse.width + cx;
            let k = y * width + x;
            let d = coarse.depth[c];
            let n = Vec3::from_array(coarse.normal[c]);
            let [cu, cv] = coarse_rays[c];
            let [u, v] = rays[k];
            let plane = n.dot(Vec3::new(cu, cv, 1.0) * d);
            let along = n.dot(Vec3::new(u, v, 1.0));
            let depth = plane / along;
            out.depth[k] = if depth.is_finite() && depth > 0.0 {
                depth
            } else {
                d
            };
            out.normal[k] = coarse.normal[c];
            out.cost[k] = coarse.cost[c];
        }
    }
    out
}

/// Updates every pixel of one colour from the other colour's hypotheses.
fn half_sweep(p: &Problem, map: &mut DepthMap, t: usize, colour: usize) {
    let (w, h) = (map.width, map.height);
    let n = p.sources.len();
    let state = &*map;
    let updates: Vec<Vec<(usize, Hypothesis, f32)>> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut out = Vec::with_capacity(w / 2 + 1);
            let mut scratch = Scratch::new(n);
            let mut x = (y + colour) % 2;
            while x < w {
                if let Some(u) = update_pixel(p, state, x, y, t, &mut scratch) {
                    out.push(u);
                }
                x += 2;
            }
            out
        })
        .collect();
    for row in updates {
        for (k, hyp, cost) in row {
            map.depth[k] = hyp.depth;
            map.normal[k] = hyp.normal.to_array();
            map.cost[k] = cost;
        }
    }
}

/// What one row's pixel updates reuse: the window, the candidates, their cost matrix
/// (candidates x sources), the view weights, one row of costs, geometric errors.
struct Scratch {
    win: Window,
    candidates: Vec<Hypothesis>,
    matrix: Vec<f32>,
    weights: Vec<f32>,
    row: Vec<f32>,
    /// The current hypothesis' geometric error per source (the geometric pass).
    errors: Vec<f32>,
}

impl Scratch {
    fn new(sources: usize) -> Scratch {
        Scratch {
            win: Window::new(),
            candidates: Vec::with_capacity(9),
            matrix: vec![0.0; 9 * sources],
            weights: vec![0.0; sources],
            row: vec![0.0; sources],
            errors: vec![0.0; sources],
        }
    }
}

fn update_pixel(
    p: &Problem,
    state: &DepthMap,
    x: usize,
    y: usize,
    t: usize,
    scratch: &mut Scratch,
) -> Option<(usize, Hypothesis, f32)> {
    let Scratch {
        win,
        candidates,
        matrix,
        weights,
        row,
        errors,
    } = scratch;
    let (w, h) = (state.width as i32, state.height as i32);
    let n = p.sources.len();
    let k = y * state.width + x;
    if !p.ray(k).is_finite() {
        return None;
    }
    let at = |k: usize| Hypothesis {
        depth: state.depth[k],
        normal: Vec3::from_array(state.normal[k]),
    };
    // The geometric pass leaves a pixel whose hypothesis the sources' maps already confirm
    // (and keeps the current hypothesis' errors for its costs).
    let keep = p.options.geometric_keep_views;
    let known_errors =
        keep > 0 && state.depth[k] > 0.0 && p.sources.iter().any(|s| s.depth.is_some());
    if known_errors {
        let h = at(k);
        let limit = p.options.geometric_keep_error_px;
        for (e, s) in errors.iter_mut().zip(&p.sources) {
            *e = p.geometric_error(x, y, s, &h);
        }
        let agreeing = p
            .sources
            .iter()
            .zip(errors.iter())
            .filter(|(s, e)| s.depth.is_some() && **e < limit)
            .count();
        if agreeing >= keep {
            return None;
        }
    }
    if !p.window(x, y, win) {
        return None;
    }
    // The current hypothesis and the best of each area.
    candidates.clear();
    candidates.push(at(k));
    for quarter in 0..4 {
        for area in [&NEAR_UP[..], &FAR_UP[..]] {
            let mut best: Option<(f32, usize)> = None;
            for &o in area {
                let (dx, dy) = turn(o, quarter);
                let (qx, qy) = (x as i32 + dx, y as i32 + dy);
                if qx < 0 || qy < 0 || qx >= w || qy >= h {
                    continue;
                }
                let q = (qy * w + qx) as usize;
                let c = state.cost[q];
                if state.depth[q] > 0.0 && best.is_none_or(|b| c < b.0) {
                    best = Some((c, q));
                }
            }
            // A neighbour's plane, at this pixel; one propagated from several areas is
            // evaluated once.
            if let Some((_, q)) = best {
                let cand = p.propagated(at(q), q, k);
                if !candidates.contains(&cand) {
                    candidates.push(cand);
                }
            }
        }
    }
    let rows = candidates.len();
    // The current hypothesis against every source; after the first iteration the others
    // only against the sources it matches best (the rest cannot gain a view weight).
    let current_errors = known_errors.then_some(&errors[..]);
    p.costs(
        win,
        x,
        y,
        &candidates[0],
        None,
        current_errors,
        &mut matrix[..n],
    );
    let k_best = p.options.candidate_sources;
    let only = if t > 0 && k_best > 0 && k_best < n {
        // A source's rank: the sources that beat it (ties to the lower index).
        for j in 0..n {
            let rank = (0..n)
                .filter(|&i| matrix[i].total_cmp(&matrix[j]).then(i.cmp(&j)).is_lt())
                .count();
            row[j] = if rank < k_best { 1.0 } else { 0.0 };
        }
        Some(&row[..])
    } else {
        None
    };
    for (r, cand) in candidates.iter().enumerate().skip(1) {
        p.costs(win, x, y, cand, only, None, &mut matrix[r * n..(r + 1) * n]);
    }
    view_weights(&matrix[..rows * n], n, t + 1, weights);
    let total_weight = weights.iter().filter(|w| **w > 0.0).sum::<f32>();
    let (mut best, mut best_cost) = (candidates[0], f32::INFINITY);
    for (r, cand) in candidates.iter().enumerate() {
        let c = weighted(&matrix[r * n..(r + 1) * n], weights);
        if c < best_cost {
            best = *cand;
            best_cost = c;
        }
    }
    // Refinement: random and perturbed depths and normals around the best.
    let mut draws = Draws::new(p.seed, k, t + 1);
    let random = p.random_hypothesis(k, &mut draws);
    let scale = 0.5f32.powi(t as i32);
    let (lo, hi) = p.depth_range;
    let perturbed_depth =
        (best.depth * (1.0 + 0.04 * scale * (2.0 * draws.next() - 1.0))).clamp(lo, hi);
    let perturbed_normal = p.perturbed_normal(k, best.normal, 0.15 * scale, &mut draws);
    let kept_depth = [
        Hypothesis {
            depth: best.depth,
            normal: random.normal,
        },
        Hypothesis {
            depth: perturbed_depth,
            normal: best.normal,
        },
        Hypothesis {
            depth: best.depth,
            normal: perturbed_normal,
        },
        Hypothesis {
            depth: perturbed_depth,
            normal: perturbed_normal,
        },
    ];
    let random_depth = [
        Hypothesis {
            depth: random.depth,
            normal: best.normal,
        },
        random,
    ];
    // Random depths serve the search from scratch: a map started from a solved one (a finer
    // scale, the geometric pass) knows its depths to within the perturbation, but not always
    // its normals, whose perturbation has shrunk by then.
    let from_scratch = t < p.options.iterations || !p.options.random_depths_coarse_only;
    let trials = kept_depth
        .iter()
        .chain(random_depth.iter().filter(|_| from_scratch));
    for &trial in trials {
        if let Some(c) = p.weighted_cost_below(win, x, y, &trial, weights, total_weight, best_cost)
        {
            best = trial;
            best_cost = c;
        }
    }
    Some((k, best, best_cost))
}
