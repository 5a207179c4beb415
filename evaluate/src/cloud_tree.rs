//! A point cloud in Morton (z-curve) order, and a box tree over it for nearest-point queries
//! bounded by a distance (completeness: each surface sample's distance to the cloud).
//!
//! The order is the one the signed distance visits points in, so a dense cloud is sorted once
//! and both passes run on it. In that order a run of consecutive points is a compact patch, so
//! the tree is built in one linear pass: boxes of `LEAF` consecutive points, then boxes of pairs
//! of boxes up to the root. kiddo's k-d tree answers the same queries, but at tens of millions
//! of points its median-split build took 5 s of the 8 s completeness cost (2 cores, 34 M points)
//! and held a second copy of the cloud; this one builds in a fraction of a second and holds 6
//! bytes a point.

use glam::DVec3;
use rayon::prelude::*;

/// Interleaves the low 21 bits of x, y, z (Morton code).
fn morton3(x: u64, y: u64, z: u64) -> u64 {
    fn spread(mut v: u64) -> u64 {
        v &= 0x1f_ffff;
        v = (v | v << 32) & 0x1f00000000ffff;
        v = (v | v << 16) & 0x1f0000ff0000ff;
        v = (v | v << 8) & 0x100f00f00f00f00f;
        v = (v | v << 4) & 0x10c30c30c30c30c3;
        (v | v << 2) & 0x1249249249249249
    }
    spread(x) | spread(y) << 1 | spread(z) << 2
}

/// The box of two boxes, or of a box and a point (`lo == hi`). Per axis by `f64::min`/`max`,
/// which skip a NaN, so a point not finite leaves the box of the others as it was.
fn union((lo, hi): (DVec3, DVec3), (l, h): (DVec3, DVec3)) -> (DVec3, DVec3) {
    let (min, max) = (|a: f64, b: f64| a.min(b), |a: f64, b: f64| a.max(b));
    (
        DVec3::new(min(lo.x, l.x), min(lo.y, l.y), min(lo.z, l.z)),
        DVec3::new(max(hi.x, h.x), max(hi.y, h.y), max(hi.z, h.z)),
    )
}

const EMPTY: (DVec3, DVec3) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));

/// The Morton code of each point on a 2^21 grid over the points' bounding cube.
fn morton_key(points: &[DVec3]) -> impl Fn(DVec3) -> u64 + Sync + use<> {
    let (lo, hi) = points.par_iter().map(|p| (*p, *p)).reduce(|| EMPTY, union);
    let lo = if lo.is_finite() { lo } else { DVec3::ZERO };
    let scale = (hi - lo).max_element();
    let scale = if scale.is_finite() && scale > 0.0 {
        scale
    } else {
        1.0
    };
    move |p: DVec3| {
        let q = ((p - lo) / scale * 2097151.0).clamp(DVec3::ZERO, DVec3::splat(2097151.0));
        morton3(q.x as u64, q.y as u64, q.z as u64)
    }
}

/// `(Morton code, index)` of every point, sorted: the points' Morton order, ties by index.
pub fn morton_order(points: &[DVec3]) -> Vec<(u64, u32)> {
    let key = morton_key(points);
    let mut order: Vec<(u64, u32)> = points
        .par_iter()
        .enumerate()
        .map(|(i, p)| (key(*p), i as u32))
        .collect();
    order.par_sort_unstable();
    order
}

/// Are the points in Morton order already?
pub fn in_morton_order(points: &[DVec3]) -> bool {
    let key = morton_key(points);
    points.par_windows(2).all(|w| key(w[0]) <= key(w[1]))
}

/// The points in Morton order: sorted with their codes beside them (32 bytes a point beside
/// the cloud; an index order and a gathered copy take 40), then written back where they were.
/// Moving them along the permutation's cycles instead holds nothing more, but it is a chain
/// of dependent cache misses: 5 s more at 34 M points.
pub fn into_morton_order(mut points: Vec<DVec3>) -> Vec<DVec3> {
    let key = morton_key(&points);
    let mut keyed: Vec<(u64, DVec3)> = points.par_iter().map(|p| (key(*p), *p)).collect();
    // Ties broken by position, so the order is the same whatever the sort's path.
    let position = |p: &DVec3| p.to_array().map(f64::to_bits);
    keyed.par_sort_unstable_by(|a, b| {
        a.0.cmp(&b.0)
            .then_with(|| position(&a.1).cmp(&position(&b.1)))
    });
    points
        .par_iter_mut()
        .zip(keyed.par_iter())
        .for_each(|(p, k)| *p = k.1);
    points
}

pub(crate) fn box_distance2(lo: DVec3, hi: DVec3, p: DVec3) -> f64 {
    let d = (lo - p).max(DVec3::ZERO).max(p - hi);
    d.length_squared()
}

/// Points a leaf box holds.
const LEAF: usize = 16;

/// Boxes over a cloud: `levels[0][i]` bounds points `LEAF * i ..`, `levels[k + 1][j]` bounds
/// `levels[k][2 j]` and `levels[k][2 j + 1]`; the last level is the root. Any order of points
/// gives right answers; Morton order gives tight boxes, hence fast ones.
pub struct CloudTree<'a> {
    points: &'a [DVec3],
    levels: Vec<Vec<(DVec3, DVec3)>>,
}

impl<'a> CloudTree<'a> {
    /// The tree over `points`; a point not finite is never anyone's nearest.
    pub fn new(points: &'a [DVec3]) -> CloudTree<'a> {
        let mut levels: Vec<Vec<(DVec3, DVec3)>> = vec![
            points
                .par_chunks(LEAF)
                .map(|c| c.iter().map(|p| (*p, *p)).fold(EMPTY, union))
                .collect(),
        ];
        while levels.last().is_some_and(|l| l.len() > 1) {
            let next = levels
                .last()
                .expect("a level")
                .par_chunks(2)
                .map(|b| b.iter().copied().fold(EMPTY, union))
                .collect();
            levels.push(next);
        }
        CloudTree { points, levels }
    }

    /// The distance from `p` to its nearest cloud point, where that is at most `max_m` (>= 0,
    /// or infinite).
    pub fn nearest_within(&self, p: DVec3, max_m: f64) -> Option<f64> {
        let top = self.levels.len().checked_sub(1)?;
        if self.levels[top].is_empty() {
            return None;
        }
        // Boxes are pruned a rounding past the bound, so the test at the end decides alone.
        let limit2 = max_m * max_m * (1.0 + 1e-12);
        let mut best2 = f64::INFINITY;
        // (level, box) packed in a u64: the path searched and a sibling a level at most, and
        // levels are fewer than 40 below 2^40 points.
        let pack = |level: usize, i: usize| ((level as u64) << 48) | i as u64;
        let mut stack = [0u64; 96];
        stack[0] = pack(top, 0);
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let (level, i) = (
                (stack[sp] >> 48) as usize,
                (stack[sp] & ((1 << 48) - 1)) as usize,
            );
            let (lo, hi) = self.levels[level][i];
            if box_distance2(lo, hi, p) > best2.min(limit2) {
                continue;
            }
            if level == 0 {
                let end = (LEAF * (i + 1)).min(self.points.len());
                for q in &self.points[LEAF * i..end] {
                    best2 = best2.min((*q - p).length_squared());
                }
                continue;
            }
            let below = &self.levels[level - 1];
            let (l, r) = (2 * i, 2 * i + 1);
            if r >= below.len() {
                stack[sp] = pack(level - 1, l);
                sp += 1;
                continue;
            }
            let dl = box_distance2(below[l].0, below[l].1, p);
            let dr = box_distance2(below[r].0, below[r].1, p);
            // The farther child below the nearer, so the nearer is searched first.
            let (near, far) = if dl <= dr { (l, r) } else { (r, l) };
            stack[sp] = pack(level - 1, far);
            stack[sp + 1] = pack(level - 1, near);
            sp += 2;
        }
        let d = best2.sqrt();
        (d <= max_m).then_some(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(s: &mut u64) -> f64 {
        *s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*s >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn morton_codes_interleave_x_then_y_then_z() {
        assert_eq!(morton3(1, 0, 0), 1);
        assert_eq!(morton3(0, 1, 0), 2);
        assert_eq!(morton3(0, 0, 1), 4);
        assert_eq!(morton3(3, 0, 0), 9);
    }

    #[test]
    fn nearest_within_equals_brute_force_in_any_order() {
        let mut s = 7u64;
        // A patchy cloud: clusters with empty space between, so bounded queries miss.
        let cloud: Vec<DVec3> = (0..5000)
            .map(|k| {
                let c = DVec3::new((k % 5) as f64 * 10.0, (k % 3) as f64 * 10.0, 0.0);
                c + DVec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * 2.0
            })
            .collect();
        let sorted = into_morton_order(cloud.clone());
        assert!(in_morton_order(&sorted) && !in_morton_order(&cloud));
        let probes: Vec<DVec3> = (0..2000)
            .map(|_| {
                DVec3::new(
                    lcg(&mut s) * 50.0,
                    lcg(&mut s) * 30.0,
                    lcg(&mut s) * 4.0 - 2.0,
                )
            })
            .collect();
        let (mut hit, mut miss) = (0, 0);
        for points in [&cloud, &sorted] {
            let tree = CloudTree::new(points);
            for q in &probes {
                let brute = cloud
                    .iter()
                    .map(|c| (*c - *q).length_squared())
                    .fold(f64::INFINITY, f64::min);
                assert_eq!(tree.nearest_within(*q, f64::INFINITY), Some(brute.sqrt()));
                match tree.nearest_within(*q, 1.5) {
                    Some(d) => {
                        assert_eq!(d, brute.sqrt());
                        hit += 1;
                    }
                    None => {
                        assert!(brute > 1.5 * 1.5, "{brute}");
                        miss += 1;
                    }
                }
            }
        }
        assert!(hit > 200 && miss > 200, "{hit} within, {miss} beyond");
    }

    #[test]
    fn degenerate_clouds_and_bounds() {
        let q = DVec3::new(3.0, 4.0, 0.0);
        assert_eq!(CloudTree::new(&[]).nearest_within(q, 1.0), None);
        let one = [DVec3::ZERO];
        assert_eq!(
            CloudTree::new(&one).nearest_within(q, f64::INFINITY),
            Some(5.0)
        );
        assert_eq!(CloudTree::new(&one).nearest_within(q, 5.0), Some(5.0));
        assert_eq!(CloudTree::new(&one).nearest_within(q, 4.9), None);
        assert_eq!(
            CloudTree::new(&one).nearest_within(DVec3::ZERO, 0.0),
            Some(0.0)
        );
        let same = vec![DVec3::splat(1.0); 100];
        assert!(in_morton_order(&same));
        assert_eq!(into_morton_order(same.clone()), same);
        assert_eq!(
            CloudTree::new(&same).nearest_within(DVec3::splat(1.0), 0.0),
            Some(0.0)
        );
        // A point not finite is skipped, in any leaf position, and the others still answer.
        for at in [0, 7, 15, 16, 40] {
            let mut cloud: Vec<DVec3> = (0..50).map(|k| DVec3::new(k as f64, 0.0, 0.0)).collect();
            cloud[at] = DVec3::new(f64::NAN, 0.0, 0.0);
            let tree = CloudTree::new(&cloud);
            for k in (0..50).filter(|k| *k != at) {
                let d = tree.nearest_within(DVec3::new(k as f64, 0.5, 0.0), 1.0);
                assert_eq!(d, Some(0.5), "NaN at {at}, query {k}");
            }
        }
    }
}
