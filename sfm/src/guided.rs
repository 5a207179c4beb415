//! Guided matching: every feature compared only with the features its pair's geometry allows.
//!
//! Brute force compares each feature of one image with each of the other (3500 x 3500
//! descriptors per pair at the standard preset). Here the strongest features of both images are
//! matched by brute force first and their two-view geometry is estimated; then every feature is
//! compared only with the other image's features within `max_error_px` of its epipolar line (E
//! on normalised coordinates, or F in pixels) or, for a panoramic pair, of its transfer by H.
//! Lowe's ratio test and the cross check are taken among those candidates, as in COLMAP's
//! guided matching. A pair whose first pass finds no geometry, or only one that cannot guide
//! (planar-or-panoramic without calibration), is matched by brute force on all its features,
//! so a hard pair loses nothing.

use crate::features::FeatureSet;
use crate::matching::{Match, MatchOptions, filter, match_features};
use crate::two_view::{Configuration, TwoViewGeometry};
use glam::DVec2;
use nalgebra::{Matrix3, Vector3};

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuidedOptions {
    /// The first pass matches this many of each image's strongest features (0: no guided
    /// matching, brute force on all).
    pub first_pass_features: usize,
    /// Candidates lie within this distance (px) of the epipolar line or the transfer: wider
    /// than the verification's threshold, as the first geometry rests on a fraction of the
    /// matches.
    pub max_error_px: f64,
    /// Calibrated pairs: candidates lie on the part of the epipolar line between the least and
    /// the greatest depth of the first pass's points, widened by this fraction (inverse depths
    /// `(1 - m) lo` to `(1 + m) hi`).
    pub depth_margin: f64,
}

impl Default for GuidedOptions {
    fn default() -> Self {
        GuidedOptions {
            first_pass_features: 1024,
            max_error_px: 6.0,
            depth_margin: 0.25,
        }
    }
}

/// The constraint a pair's first geometry puts on a match `(x1, x2)`, in the coordinates of
/// the points it is applied to.
#[derive(Debug, Clone, Copy)]
pub enum Guide {
    /// `x2^T G x1 = 0`: x2 lies on the line `G x1`.
    Epipolar(Matrix3<f64>),
    /// `x2 ~ G x1`.
    Transfer(Matrix3<f64>),
    /// `x2 ~ R x1 + rho t`, `rho` in `rho1` (inverse depths in camera 1, in units of the
    /// baseline): the epipolar line cut to the segment the scene's depth range allows; `rho2`
    /// is the range in camera 2, for the reverse search.
    Segment {
        r: Matrix3<f64>,
        t: Vector3<f64>,
        rho1: (f64, f64),
        rho2: (f64, f64),
    },
}

impl Guide {
    /// The same constraint with the images swapped; `None` for a singular transfer.
    fn reversed(&self) -> Option<Guide> {
        match self {
            Guide::Epipolar(g) => Some(Guide::Epipolar(g.transpose())),
            Guide::Transfer(g) => g.try_inverse().map(Guide::Transfer),
            Guide::Segment { r, t, rho1, rho2 } => Some(Guide::Segment {
                r: r.transpose(),
                t: -(r.transpose() * t),
                rho1: *rho2,
                rho2: *rho1,
            }),
        }
    }
}

/// Whether a guide uses normalised (undistorted, focal-divided) coordinates or pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Space {
    Normalised,
    Pixels,
}

/// The guide of a first geometry, and the space it works in: for calibrated and planar pairs
/// (a terrain that H explains to 80 % still has relief, which a transfer would cut off) the
/// relative pose with the depth range of the inliers (`pa`, `pb`: normalised positions), or E
/// without one; H for panoramic ones (no baseline: E is undefined, H exact), F for
/// uncalibrated ones.
pub fn guide_of(
    g: &TwoViewGeometry,
    pa: &[Option<DVec2>],
    pb: &[Option<DVec2>],
    depth_margin: f64,
) -> Option<(Guide, Space)> {
    match g.config {
        Configuration::Calibrated | Configuration::Planar => {
            let segment = g.relative_pose.and_then(|(r, t)| {
                let (rho1, rho2) = depth_ranges(&r, &t, &g.inliers, pa, pb, depth_margin)?;
                Some(Guide::Segment { r, t, rho1, rho2 })
            });
            segment
                .or(g.e.map(Guide::Epipolar))
                .map(|guide| (guide, Space::Normalised))
        }
        Configuration::Panoramic => g.h.map(|h| (Guide::Transfer(h), Space::Pixels)),
        Configuration::Uncalibrated => g.f.map(|f| (Guide::Epipolar(f), Space::Pixels)),
        Configuration::PlanarOrPanoramic | Configuration::Degenerate => None,
    }
}

/// The inverse depths (in units of the baseline) the inliers' triangulated points span in
/// each camera, widened to `(1 - margin) lo, (1 + margin) hi`; `None` from fewer than 8
/// points in front of both cameras.
fn depth_ranges(
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    inliers: &[Match],
    pa: &[Option<DVec2>],
    pb: &[Option<DVec2>],
    margin: f64,
) -> Option<((f64, f64), (f64, f64))> {
    let (mut r1, mut r2) = ((f64::INFINITY, 0f64), (f64::INFINITY, 0f64));
    let mut n = 0;
    for &(i, j) in inliers {
        let (Some(a), Some(b)) = (pa[i as usize], pb[j as usize]) else {
            continue;
        };
        let Some(p) = crate::estimators::essential::triangulate_midpoint(r, t, a, b) else {
            continue;
        };
        let z2 = (r * p + t).z;
        if p.z <= 0.0 || z2 <= 0.0 {
            continue;
        }
        n += 1;
        r1 = (r1.0.min(1.0 / p.z), r1.1.max(1.0 / p.z));
        r2 = (r2.0.min(1.0 / z2), r2.1.max(1.0 / z2));
    }
    let widen = |(lo, hi): (f64, f64)| ((1.0 - margin).max(0.0) * lo, (1.0 + margin) * hi);
    (n >= 8).then(|| (widen(r1), widen(r2)))
}

/// The first `n` features of a set (the strongest: sets are ordered strongest first).
pub fn strongest(f: &FeatureSet, n: usize) -> FeatureSet {
    let k = n.min(f.len());
    let d = f.descriptor_len;
    FeatureSet {
        keypoints: f.keypoints[..k].to_vec(),
        descriptor_len: d,
        float_descriptors: f.float_descriptors[..(k * d).min(f.float_descriptors.len())].to_vec(),
        binary_descriptors: f.binary_descriptors[..(k * d / 8).min(f.binary_descriptors.len())]
            .to_vec(),
    }
}

/// Points binned in square cells (compressed rows: `start[c]..start[c + 1]` of `items`).
struct Grid {
    min: DVec2,
    cell: f64,
    cols: usize,
    rows: usize,
    start: Vec<u32>,
    items: Vec<u32>,
}

impl Grid {
    /// Cells of about two points each, and never narrower than the search distance `t`.
    fn new(pts: &[Option<DVec2>], t: f64) -> Grid {
        let valid = || pts.iter().flatten();
        let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        for p in valid() {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let n = valid().count().max(1);
        let size = (hi - lo).max(DVec2::splat(1e-12));
        let cell = (2.0 * size.x * size.y / n as f64).sqrt().max(t).max(1e-12);
        let cols = ((size.x / cell) as usize + 1).min(4096);
        let rows = ((size.y / cell) as usize + 1).min(4096);
        let cell = cell.max(size.x / cols as f64).max(size.y / rows as f64);
        let index = |p: DVec2| {
            let c = (((p.x - lo.x) / cell) as usize).min(cols - 1);
            let r = (((p.y - lo.y) / cell) as usize).min(rows - 1);
            r * cols + c
        };
        let mut start = vec![0u32; cols * rows + 1];
        for p in valid() {
            start[index(*p) + 1] += 1;
        }
        for c in 0..cols * rows {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut items = vec![0u32; start[cols * rows] as usize];
        for (i, p) in pts.iter().enumerate() {
            if let Some(p) = p {
                let c = index(*p);
                items[fill[c] as usize] = i as u32;
                fill[c] += 1;
            }
        }
        Grid {
            min: lo,
            cell,
            cols,
            rows,
            start,
            items,
        }
    }

    fn cell_items(&self, r: usize, c: usize) -> &[u32] {
        let k = r * self.cols + c;
        &self.items[self.start[k] as usize..self.start[k + 1] as usize]
    }

    /// Cell index range covering `[a, b]` along one axis with `n` cells from `origin`.
    fn span(&self, a: f64, b: f64, origin: f64, n: usize) -> Option<(usize, usize)> {
        let (lo, hi) = ((a - origin) / self.cell, (b - origin) / self.cell);
        if hi < 0.0 || lo >= n as f64 || lo.is_nan() || hi.is_nan() {
            return None;
        }
        Some((lo.max(0.0) as usize, (hi as usize).min(n - 1)))
    }

    /// Points within `t` of the line `l` (`l . (x, y, 1) = 0`), appended to `out`.
    fn near_line(&self, pts: &[Option<DVec2>], l: Vector3<f64>, t: f64, out: &mut Vec<u32>) {
        let norm = (l.x * l.x + l.y * l.y).sqrt();
        if !(norm > 0.0) {
            return;
        }
        let (a, b, c) = (l.x / norm, l.y / norm, l.z / norm);
        let mut take = |r: usize, col: usize| {
            for &i in self.cell_items(r, col) {
                let p = pts[i as usize].expect("gridded points are valid");
                if (a * p.x + b * p.y + c).abs() <= t {
                    out.push(i);
                }
            }
        };
        // Walk the cells along the line's longer extent: per column of cells for a line
        // nearer horizontal, per row for one nearer vertical.
        if b.abs() >= a.abs() {
            let half = t / b.abs();
            for col in 0..self.cols {
                let x0 = self.min.x + col as f64 * self.cell;
                let (y0, y1) = (-(a * x0 + c) / b, -(a * (x0 + self.cell) + c) / b);
                let span = self.span(y0.min(y1) - half, y0.max(y1) + half, self.min.y, self.rows);
                if let Some((r0, r1)) = span {
                    (r0..=r1).for_each(|r| take(r, col));
                }
            }
        } else {
            let half = t / a.abs();
            for r in 0..self.rows {
                let y0 = self.min.y + r as f64 * self.cell;
                let (x0, x1) = (-(b * y0 + c) / a, -(b * (y0 + self.cell) + c) / a);
                let span = self.span(x0.min(x1) - half, x0.max(x1) + half, self.min.x, self.cols);
                if let Some((c0, c1)) = span {
                    (c0..=c1).for_each(|col| take(r, col));
                }
            }
        }
    }

    /// Points within `t` of the segment `p0 p1` (of the point where they coincide), appended
    /// to `out`.
    fn near_segment(
        &self,
        pts: &[Option<DVec2>],
        p0: DVec2,
        p1: DVec2,
        t: f64,
        out: &mut Vec<u32>,
    ) {
        let (lo, hi) = (p0.min(p1), p0.max(p1));
        let (Some((c0, c1)), Some((r0, r1))) = (
            self.span(lo.x - t, hi.x + t, self.min.x, self.cols),
            self.span(lo.y - t, hi.y + t, self.min.y, self.rows),
        ) else {
            return;
        };
        let d = p1 - p0;
        let len2 = d.length_squared();
        for r in r0..=r1 {
            for c in c0..=c1 {
                for &i in self.cell_items(r, c) {
                    let q = pts[i as usize].expect("gridded points are valid");
                    let s = if len2 > 0.0 {
                        ((q - p0).dot(d) / len2).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    if (p0 + d * s).distance_squared(q) <= t * t {
                        out.push(i);
                    }
                }
            }
        }
    }

    /// The candidates of a point `x` of the other image under `guide`.
    fn candidates(
        &self,
        pts: &[Option<DVec2>],
        guide: &Guide,
        x: DVec2,
        t: f64,
        out: &mut Vec<u32>,
    ) {
        out.clear();
        let h = Vector3::new(x.x, x.y, 1.0);
        match guide {
            Guide::Epipolar(g) => self.near_line(pts, g * h, t, out),
            Guide::Transfer(g) => {
                let y = g * h;
                if y.z.abs() > 1e-12 {
                    let q = DVec2::new(y.x / y.z, y.y / y.z);
                    self.near_segment(pts, q, q, t, out);
                }
            }
            Guide::Segment { r, t: b, rho1, .. } => {
                let y = r * h;
                let (y0, y1) = (y + b * rho1.0, y + b * rho1.1);
                if y0.z > 1e-9 && y1.z > 1e-9 {
                    let p = |v: Vector3<f64>| DVec2::new(v.x / v.z, v.y / v.z);
                    self.near_segment(pts, p(y0), p(y1), t, out);
                } else {
                    // The depth range reaches behind camera 2: the whole epipolar line.
                    let e = Matrix3::new(0.0, -b.z, b.y, b.z, 0.0, -b.x, -b.y, b.x, 0.0) * r;
                    self.near_line(pts, e * h, t, out);
                }
            }
        }
    }
}

/// Squared descriptor distance between feature `i` of `a` and `j` of `b`: `2 - 2 a.b` for
/// unit float descriptors, the squared Hamming distance for binary ones (as brute force).
fn dist2(a: &FeatureSet, i: usize, b: &FeatureSet, j: usize) -> f32 {
    let d = a.descriptor_len;
    if a.binary_descriptors.is_empty() {
        let (x, y) = (
            &a.float_descriptors[i * d..(i + 1) * d],
            &b.float_descriptors[j * d..(j + 1) * d],
        );
        // Eight independent sums the compiler keeps in vector lanes.
        let mut acc = [0f32; 8];
        for (cx, cy) in x.chunks_exact(8).zip(y.chunks_exact(8)) {
            for l in 0..8 {
                acc[l] += cx[l] * cy[l];
            }
        }
        let tail: f32 = x
            .chunks_exact(8)
            .remainder()
            .iter()
            .zip(y.chunks_exact(8).remainder())
            .map(|(p, q)| p * q)
            .sum();
        (2.0 - 2.0 * (acc.iter().sum::<f32>() + tail)).max(0.0)
    } else {
        let w = d / 8;
        let (x, y) = (
            &a.binary_descriptors[i * w..(i + 1) * w],
            &b.binary_descriptors[j * w..(j + 1) * w],
        );
        let bits: u32 = x.iter().zip(y).map(|(p, q)| (p ^ q).count_ones()).sum();
        (bits * bits) as f32
    }
}

/// Nearest and second-nearest squared distance and the nearest's index among `cands`.
fn best_two(a: &FeatureSet, i: usize, b: &FeatureSet, cands: &[u32]) -> (f32, f32, u32) {
    let (mut d1, mut d2, mut j1) = (f32::INFINITY, f32::INFINITY, u32::MAX);
    for &j in cands {
        let d = dist2(a, i, b, j as usize);
        // Candidates come in cell order; ties go to the lower index, as in brute force.
        if d < d1 || (d == d1 && j < j1) {
            d2 = d1;
            d1 = d;
            j1 = j;
        } else if d < d2 {
            d2 = d;
        }
    }
    (d1, d2, j1)
}

/// Matches of `a` and `b` under `guide`, with `pa` and `pb` the features' positions in the
/// guide's space (`None`: outside the camera's domain) and `t` the distance in that space.
///
/// Lowe's ratio test needs distractors: among a handful of candidates on a short segment the
/// second nearest is far, and a feature whose true match was not detected takes the best of
/// them (on uas-seed standard such two-view-consistent mismatches were a third of the points).
/// `distractors` is a large subset of `b` (the strongest features): the second nearest is the
/// nearer of the candidates' and, by brute force, that subset's (excluding the match itself),
/// as against all of `b` in brute force. The subset only ever lowers the second distance, so
/// it is searched for the matches that pass every other test only (a fraction of `a`).
#[allow(clippy::too_many_arguments)]
pub fn match_guided(
    a: &FeatureSet,
    b: &FeatureSet,
    pa: &[Option<DVec2>],
    pb: &[Option<DVec2>],
    guide: &Guide,
    t: f64,
    distractors: Option<&FeatureSet>,
    o: &MatchOptions,
) -> Vec<Match> {
    let (grid_b, grid_a) = (Grid::new(pb, t), Grid::new(pa, t));
    let back_guide = guide.reversed();
    let mut cands = Vec::new();
    let mut forward: Vec<(f32, f32, u32)> = (0..a.len())
        .map(|i| match pa[i] {
            Some(x) => {
                grid_b.candidates(pb, guide, x, t, &mut cands);
                best_two(a, i, b, &cands)
            }
            None => (f32::INFINITY, f32::INFINITY, u32::MAX),
        })
        .collect();
    // The cross check: each feature of b that is some feature's nearest, its own nearest in
    // a among its candidates there.
    let backward = o.cross_check.then(|| {
        let mut back = vec![u32::MAX; b.len()];
        let mut done = vec![false; b.len()];
        for &(_, _, j) in &forward {
            if j == u32::MAX || done[j as usize] {
                continue;
            }
            let j = j as usize;
            done[j] = true;
            if let (Some(x), Some(g)) = (pb[j], back_guide.as_ref()) {
                grid_a.candidates(pa, g, x, t, &mut cands);
                back[j] = best_two(b, j, a, &cands).2;
            }
        }
        back
    });
    let max_d2 = o.max_distance * o.max_distance;
    if let Some(subset) = distractors {
        let passing: Vec<u32> = filter(&forward, backward.as_deref(), o, max_d2)
            .into_iter()
            .map(|(i, _)| i)
            .collect();
        let nearest = crate::matching::nearest_two(&a.subset(&passing), subset);
        for (&i, (e1, e2, k)) in passing.iter().zip(nearest) {
            let (_, d2, j) = &mut forward[i as usize];
            *d2 = d2.min(if k == *j { e2 } else { e1 });
        }
    }
    filter(&forward, backward.as_deref(), o, max_d2)
}

/// How one pair was matched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairMatching {
    Guided,
    /// No usable first geometry: brute force on all features.
    BruteForce,
}

/// One image's features for guided matching: all of them, the strongest subset the first pass
/// matches, and their positions in pixels and normalised coordinates (`None` outside the
/// camera's domain).
pub struct GuidedImage<'a> {
    pub features: &'a FeatureSet,
    pub strongest: &'a FeatureSet,
    pub pixels: &'a [Option<DVec2>],
    pub normalised: &'a [Option<DVec2>],
}

/// A pair matched with guidance from its strongest features' geometry, which `first`
/// estimates from their brute-force matches (indices of the subsets are those of the sets).
pub fn match_pair(
    a: &GuidedImage,
    b: &GuidedImage,
    first: impl FnOnce(&[Match]) -> TwoViewGeometry,
    focal_px: f64,
    go: &GuidedOptions,
    o: &MatchOptions,
) -> (Vec<Match>, PairMatching) {
    let seeds = match_features(a.strongest, b.strongest, o);
    let geometry = first(&seeds);
    let Some((guide, space)) = guide_of(&geometry, a.normalised, b.normalised, go.depth_margin)
    else {
        return (
            match_features(a.features, b.features, o),
            PairMatching::BruteForce,
        );
    };
    let (pa, pb, t) = match space {
        Space::Pixels => (a.pixels, b.pixels, go.max_error_px),
        Space::Normalised => (a.normalised, b.normalised, go.max_error_px / focal_px),
    };
    (
        match_guided(
            a.features,
            b.features,
            pa,
            pb,
            &guide,
            t,
            Some(b.strongest),
            o,
        ),
        PairMatching::Guided,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Features at `pos` with descriptors `desc`, and their positions.
    fn set(pos: &[(f64, f64)], desc: &[[f32; 4]]) -> (FeatureSet, Vec<Option<DVec2>>) {
        let p = pos.iter().map(|&(x, y)| Some(DVec2::new(x, y))).collect();
        (crate::features::unit_features(pos, desc), p)
    }

    /// A pure horizontal translation: epipolar lines are the rows (`x2^T [e]x x1` with the
    /// epipole at infinity along x).
    fn rows_guide() -> Guide {
        // l = E x1 = (0, -1, y1): the row y = y1.
        Guide::Epipolar(Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0))
    }

    #[test]
    fn the_epipolar_band_decides_an_ambiguity_brute_force_cannot() {
        // a0's descriptor is as near to b0 (on its row) as to b1 (40 px off it): brute force
        // rejects a0 by the ratio test, the guide keeps b0 only.
        let d = [1.0, 0.2, 0.0, 0.0];
        let (a, pa) = set(&[(100.0, 50.0), (300.0, 200.0)], &[d, [0.0, 0.0, 1.0, 0.0]]);
        let (b, pb) = set(
            &[(140.0, 51.0), (120.0, 90.0), (330.0, 199.0)],
            &[
                [1.0, 0.2, 0.02, 0.0],
                [1.0, 0.2, 0.0, 0.02],
                [0.0, 0.05, 1.0, 0.0],
            ],
        );
        let o = MatchOptions::default();
        assert_eq!(
            match_features(&a, &b, &o),
            vec![(1, 2)],
            "a0 is ambiguous by brute force"
        );
        let m = match_guided(&a, &b, &pa, &pb, &rows_guide(), 4.0, None, &o);
        assert_eq!(m, vec![(0, 0), (1, 2)]);
        // A band too narrow for b0's 1 px offset leaves a0 unmatched.
        let m = match_guided(&a, &b, &pa, &pb, &rows_guide(), 0.5, None, &o);
        assert_eq!(m, vec![]);
        // With all of b as distractors the ratio test rejects a0 as brute force does.
        let m = match_guided(&a, &b, &pa, &pb, &rows_guide(), 4.0, Some(&b), &o);
        assert_eq!(m, vec![(1, 2)]);
    }

    #[test]
    fn the_cross_check_runs_within_the_reverse_band() {
        // b0 is a0's nearest; a1 is nearer to b0 in descriptor but off b0's row, so b0 still
        // picks a0.
        let (a, pa) = set(
            &[(10.0, 10.0), (60.0, 80.0)],
            &[[1.0, 0.3, 0.0, 0.0], [1.0, 0.1, 0.0, 0.0]],
        );
        let (b, pb) = set(&[(50.0, 10.5)], &[[1.0, 0.1, 0.0, 0.0]]);
        let o = MatchOptions::default();
        assert_eq!(
            match_guided(&a, &b, &pa, &pb, &rows_guide(), 2.0, None, &o),
            vec![(0, 0)]
        );
        assert_eq!(match_features(&a, &b, &o), vec![(1, 0)]);
    }

    #[test]
    fn a_transfer_guide_searches_a_disc_and_the_grid_finds_every_point_in_it() {
        // 400 points on a lattice; the transfer is a shift by (3, -2): each point's candidates
        // are exactly the lattice points within t of its image, found as by brute force.
        let pos: Vec<(f64, f64)> = (0..400)
            .map(|k| ((k % 20) as f64 * 7.3, (k / 20) as f64 * 5.1))
            .collect();
        let pts: Vec<Option<DVec2>> = pos.iter().map(|&(x, y)| Some(DVec2::new(x, y))).collect();
        let h = Matrix3::new(1.0, 0.0, 3.0, 0.0, 1.0, -2.0, 0.0, 0.0, 1.0);
        let grid = Grid::new(&pts, 6.0);
        let mut out = Vec::new();
        for &(x, y) in pos.iter().step_by(7) {
            let x = DVec2::new(x, y);
            grid.candidates(&pts, &Guide::Transfer(h), x, 6.0, &mut out);
            out.sort();
            let p = DVec2::new(x.x + 3.0, x.y - 2.0);
            let want: Vec<u32> = (0..pts.len() as u32)
                .filter(|&i| pts[i as usize].unwrap().distance(p) <= 6.0)
                .collect();
            assert_eq!(out, want);
            // A line through the lattice at 30 degrees: the band found as by brute force.
            let l = Vector3::new(0.5, -(3f64.sqrt() / 2.0), x.y * 0.1);
            out.clear();
            grid.near_line(&pts, l, 2.5, &mut out);
            out.sort();
            let want: Vec<u32> = (0..pts.len() as u32)
                .filter(|&i| {
                    let q = pts[i as usize].unwrap();
                    (l.x * q.x + l.y * q.y + l.z).abs() <= 2.5
                })
                .collect();
            assert_eq!(out, want);
            assert!(!want.is_empty());
        }
    }
}
