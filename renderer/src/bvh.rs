//! Bounding volume hierarchy over triangles: binned SAH build, single-precision boxes for fast
//! traversal, double-precision triangle tests for exact hits.
//!
//! Why hand-written: hits must be exact to well below 10^-6 px after reprojection, which needs
//! the ray–triangle test in f64 (an f32 test at 100 m from the origin is off by ~10 µm, i.e.
//! 10^-3 px at a 1 cm GSD). Box tests stay in f32, with boxes widened outward so that rounding
//! can only add candidates, never lose a hit. `benches/render.rs` measures this against obvhs.

use glam::{DVec3, Vec3A, Vec4};

/// A ray `origin + t * direction`, `t` in `(t_min, t_max)`.
#[derive(Debug, Clone, Copy)]
pub struct Ray {
    pub origin: DVec3,
    /// Unit length, so `t` is a distance in metres.
    pub direction: DVec3,
}

/// The closest hit of a ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray (metres, for a unit direction).
    pub t: f64,
    /// Index of the triangle in the scene's triangle list.
    pub triangle: u32,
    /// Barycentric coordinates of the hit: `p = (1 - b1 - b2) v0 + b1 v1 + b2 v2`.
    pub b1: f64,
    pub b2: f64,
}

/// A node as traversal reads it: two aligned 16-byte lanes, each one SSE load. The fourth
/// lane of `lo` holds the bits of `left_or_first`, that of `hi` the bits of `count`.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(32))]
struct Node {
    lo: Vec4,
    hi: Vec4,
}

impl Node {
    fn pack(b: &BuildNode) -> Node {
        Node {
            lo: Vec4::new(
                b.min[0],
                b.min[1],
                b.min[2],
                f32::from_bits(b.left_or_first),
            ),
            hi: Vec4::new(b.max[0], b.max[1], b.max[2], f32::from_bits(b.count)),
        }
    }
    #[inline(always)]
    fn left_or_first(&self) -> u32 {
        self.lo.w.to_bits()
    }
    #[inline(always)]
    fn count(&self) -> u32 {
        self.hi.w.to_bits()
    }
}

/// A node while the tree is built.
#[derive(Debug, Clone, Copy)]
struct BuildNode {
    min: [f32; 3],
    /// Interior: index of the left child (the right one follows). Leaf: first primitive.
    left_or_first: u32,
    max: [f32; 3],
    /// 0 for an interior node, else the number of primitives in the leaf.
    count: u32,
}

/// Precomputed triangle for the Möller–Trumbore test.
#[derive(Debug, Clone, Copy)]
struct Tri {
    v0: DVec3,
    e1: DVec3,
    e2: DVec3,
    /// Index in the caller's triangle list.
    id: u32,
}

#[derive(Debug, Clone)]
pub struct Bvh {
    nodes: Vec<Node>,
    tris: Vec<Tri>,
}

const BINS: usize = 16;
const MAX_LEAF: usize = 2;
/// Relative SAH cost of a node visit against a triangle test.
const TRAVERSAL_COST: f64 = 1.0;
const INTERSECT_COST: f64 = 3.0;

#[derive(Clone, Copy)]
struct Aabb {
    min: DVec3,
    max: DVec3,
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        min: DVec3::splat(f64::INFINITY),
        max: DVec3::splat(f64::NEG_INFINITY),
    };
    fn grow(&mut self, p: DVec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }
    fn merge(&mut self, o: &Aabb) {
        self.min = self.min.min(o.min);
        self.max = self.max.max(o.max);
    }
    fn area(&self) -> f64 {
        let d = self.max - self.min;
        if d.x < 0.0 {
            return 0.0;
        }
        2.0 * (d.x * d.y + d.y * d.z + d.z * d.x)
    }
}

impl Bvh {
    /// Builds over `triangles[i] = [v0, v1, v2]` (world coordinates, metres).
    pub fn build(triangles: &[[DVec3; 3]]) -> Bvh {
        let n = triangles.len();
        let mut bounds = Vec::with_capacity(n);
        let mut centroids = Vec::with_capacity(n);
        for t in triangles {
            let mut b = Aabb::EMPTY;
            for v in t {
                b.grow(*v);
            }
            bounds.push(b);
            centroids.push((t[0] + t[1] + t[2]) / 3.0);
        }
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut nodes = Vec::with_capacity(2 * n.max(1));
        nodes.push(BuildNode {
            min: [0.0; 3],
            left_or_first: 0,
            max: [0.0; 3],
            count: 0,
        });
        if n == 0 {
            nodes[0] = BuildNode {
                min: [1.0; 3],
                left_or_first: 0,
                max: [-1.0; 3],
                count: 0,
            };
            // An empty leaf whose box nothing hits.
            return Bvh {
                nodes: nodes.iter().map(Node::pack).collect(),
                tris: vec![],
            };
        }
        let mut builder = Builder {
            bounds: &bounds,
            centroids: &centroids,
            order: &mut order,
            nodes: &mut nodes,
        };
        builder.subdivide(0, 0, n);
        let tris = order
            .iter()
            .map(|&i| {
                let t = &triangles[i as usize];
                Tri {
                    v0: t[0],
                    e1: t[1] - t[0],
                    e2: t[2] - t[0],
                    id: i,
                }
            })
            .collect();
        Bvh {
            nodes: nodes.iter().map(Node::pack).collect(),
            tris,
        }
    }

    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Closest hit with `t` in `(t_min, t_max)`.
    pub fn intersect(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        self.traverse(ray, t_min, t_max, |tri, t_lim| {
            if let Some((t, b1, b2)) = tri.intersect(ray, t_min, t_lim) {
                best = Some(Hit {
                    t,
                    triangle: tri.id,
                    b1,
                    b2,
                });
                return Visit::Shrink(t);
            }
            Visit::Continue
        });
        best
    }

    /// True when anything lies on the ray with `t` in `(t_min, t_max)` (shadow rays).
    pub fn occluded(&self, ray: &Ray, t_min: f64, t_max: f64) -> bool {
        let mut hit = false;
        self.traverse(ray, t_min, t_max, |tri, t_lim| {
            if tri.intersect(ray, t_min, t_lim).is_some() {
                hit = true;
                return Visit::Stop;
            }
            Visit::Continue
        });
        hit
    }

    #[inline(always)]
    fn traverse(
        &self,
        ray: &Ray,
        t_min: f64,
        t_max: f64,
        mut on_tri: impl FnMut(&Tri, f64) -> Visit,
    ) {
        let origin = Vec3A::new(
            ray.origin.x as f32,
            ray.origin.y as f32,
            ray.origin.z as f32,
        );
        let inv = Vec3A::new(
            (1.0 / ray.direction.x) as f32,
            (1.0 / ray.direction.y) as f32,
            (1.0 / ray.direction.z) as f32,
        );
        let t_min_f = t_min as f32;
        let mut t_lim = t_max;
        // The ray origin was rounded to f32 (<= 2^-24 relative); boxes are widened for that at
        // build time, and the f32 limit is widened here.
        let mut t_lim_f = (t_lim as f32) * (1.0 + 1e-6) + 1e-6;
        let mut stack = [0u32; 64];
        let mut sp = 0usize;
        let mut node_idx = 0u32;
        loop {
            let node = &self.nodes[node_idx as usize];
            if node.count() > 0 {
                let first = node.left_or_first() as usize;
                for tri in &self.tris[first..first + node.count() as usize] {
                    match on_tri(tri, t_lim) {
                        Visit::Continue => {}
                        Visit::Shrink(t) => {
                            t_lim = t;
                            t_lim_f = (t as f32) * (1.0 + 1e-6) + 1e-6;
                        }
                        Visit::Stop => return,
                    }
                }
            } else {
                let l = node.left_or_first();
                let r = l + 1;
                let tl = slab(&self.nodes[l as usize], origin, inv, t_min_f, t_lim_f);
                let tr = slab(&self.nodes[r as usize], origin, inv, t_min_f, t_lim_f);
                match (tl, tr) {
                    (Some(a), Some(b)) => {
                        let (near, far) = if a <= b { (l, r) } else { (r, l) };
                        stack[sp] = far;
                        sp += 1;
                        node_idx = near;
                        continue;
                    }
                    (Some(_), None) => {
                        node_idx = l;
                        continue;
                    }
                    (None, Some(_)) => {
                        node_idx = r;
                        continue;
                    }
                    (None, None) => {}
                }
            }
            if sp == 0 {
                return;
            }
            sp -= 1;
            node_idx = stack[sp];
        }
    }
}

impl Bvh {
    /// Closest hits of four rays traversed together: one node visit tests the node's box
    /// against all four (SIMD lanes), so coherent rays (the samples of one pixel) share the
    /// traversal. Each lane's result equals [`Bvh::intersect`] of that ray.
    pub fn intersect4(&self, rays: &[Ray; 4], t_min: f64) -> [Option<Hit>; 4] {
        let mut best: [Option<Hit>; 4] = [None; 4];
        let lanes = Lanes4::new(rays, t_min);
        let mut t_lim = [f64::INFINITY; 4];
        let mut t_lim4 = Vec4::splat(f32::INFINITY);
        let mut stack = [0u32; 64];
        let mut sp = 0usize;
        let mut node_idx = 0u32;
        loop {
            let node = &self.nodes[node_idx as usize];
            if node.count() > 0 {
                let first = node.left_or_first() as usize;
                for tri in &self.tris[first..first + node.count() as usize] {
                    for k in 0..4 {
                        if let Some((t, b1, b2)) = tri.intersect(&rays[k], t_min, t_lim[k]) {
                            best[k] = Some(Hit {
                                t,
                                triangle: tri.id,
                                b1,
                                b2,
                            });
                            t_lim[k] = t;
                        }
                    }
                }
                let w = |t: f64| (t as f32) * (1.0 + 1e-6) + 1e-6;
                t_lim4 = Vec4::new(w(t_lim[0]), w(t_lim[1]), w(t_lim[2]), w(t_lim[3]));
            } else {
                let l = node.left_or_first();
                let r = l + 1;
                let (ml, tl) = lanes.test(&self.nodes[l as usize], t_lim4);
                let (mr, tr) = lanes.test(&self.nodes[r as usize], t_lim4);
                match (ml != 0, mr != 0) {
                    (true, true) => {
                        let (near, far) = if tl <= tr { (l, r) } else { (r, l) };
                        stack[sp] = far;
                        sp += 1;
                        node_idx = near;
                        continue;
                    }
                    (true, false) => {
                        node_idx = l;
                        continue;
                    }
                    (false, true) => {
                        node_idx = r;
                        continue;
                    }
                    (false, false) => {}
                }
            }
            if sp == 0 {
                return best;
            }
            sp -= 1;
            node_idx = stack[sp];
        }
    }
}

impl Bvh {
    /// Shadow rays of four samples traversed together: lane k is true when anything lies on
    /// `rays[k]` with `t` in `(t_min, t_max)`, exactly as [`Bvh::occluded`] says. Lanes not
    /// `active` are not traced (false). A lane drops out of the box tests at its first hit,
    /// and the traversal ends when every lane is decided.
    pub fn occluded4(
        &self,
        rays: &[Ray; 4],
        t_min: f64,
        t_max: f64,
        active: [bool; 4],
    ) -> [bool; 4] {
        let mut hit = [false; 4];
        let mut live = active;
        if !live.iter().any(|&l| l) {
            return hit;
        }
        let lanes = Lanes4::new(rays, t_min);
        // A decided (or inactive) lane gets a limit of -inf, so no box passes for it.
        let open = (t_max as f32) * (1.0 + 1e-6) + 1e-6;
        let mut lim = [f32::NEG_INFINITY; 4];
        for k in 0..4 {
            if live[k] {
                lim[k] = open;
            }
        }
        let mut t_lim4 = Vec4::from_array(lim);
        let mut stack = [0u32; 64];
        let mut sp = 0usize;
        let mut node_idx = 0u32;
        loop {
            let node = &self.nodes[node_idx as usize];
            if node.count() > 0 {
                let first = node.left_or_first() as usize;
                let mut changed = false;
                for tri in &self.tris[first..first + node.count() as usize] {
                    for k in 0..4 {
                        if live[k] && tri.intersect(&rays[k], t_min, t_max).is_some() {
                            hit[k] = true;
                            live[k] = false;
                            lim[k] = f32::NEG_INFINITY;
                            changed = true;
                        }
                    }
                }
                if changed {
                    if !live.iter().any(|&l| l) {
                        return hit;
                    }
                    t_lim4 = Vec4::from_array(lim);
                }
            } else {
                let l = node.left_or_first();
                let r = l + 1;
                let (ml, tl) = lanes.test(&self.nodes[l as usize], t_lim4);
                let (mr, tr) = lanes.test(&self.nodes[r as usize], t_lim4);
                match (ml != 0, mr != 0) {
                    (true, true) => {
                        let (near, far) = if tl <= tr { (l, r) } else { (r, l) };
                        stack[sp] = far;
                        sp += 1;
                        node_idx = near;
                        continue;
                    }
                    (true, false) => {
                        node_idx = l;
                        continue;
                    }
                    (false, true) => {
                        node_idx = r;
                        continue;
                    }
                    (false, false) => {}
                }
            }
            if sp == 0 {
                return hit;
            }
            sp -= 1;
            node_idx = stack[sp];
        }
    }
}

/// Four rays as SIMD lanes (f32 origins and inverse directions) for box tests: one node visit
/// tests the node's box against all four.
struct Lanes4 {
    ox: Vec4,
    oy: Vec4,
    oz: Vec4,
    ix: Vec4,
    iy: Vec4,
    iz: Vec4,
    t_min4: Vec4,
}

impl Lanes4 {
    fn new(rays: &[Ray; 4], t_min: f64) -> Lanes4 {
        let lane =
            |f: &dyn Fn(&Ray) -> f32| Vec4::new(f(&rays[0]), f(&rays[1]), f(&rays[2]), f(&rays[3]));
        Lanes4 {
            ox: lane(&|r| r.origin.x as f32),
            oy: lane(&|r| r.origin.y as f32),
            oz: lane(&|r| r.origin.z as f32),
            ix: lane(&|r| (1.0 / r.direction.x) as f32),
            iy: lane(&|r| (1.0 / r.direction.y) as f32),
            iz: lane(&|r| (1.0 / r.direction.z) as f32),
            t_min4: Vec4::splat(t_min as f32),
        }
    }

    /// The lanes whose slab interval meets the box within `(t_min, t_lim4)` (a bit mask), and
    /// the nearest entry distance among all four (for ordering children).
    #[inline(always)]
    fn test(&self, node: &Node, t_lim4: Vec4) -> (u32, f32) {
        let (lo, hi) = (node.lo, node.hi);
        let tx0 = (Vec4::splat(lo.x) - self.ox) * self.ix;
        let tx1 = (Vec4::splat(hi.x) - self.ox) * self.ix;
        let ty0 = (Vec4::splat(lo.y) - self.oy) * self.iy;
        let ty1 = (Vec4::splat(hi.y) - self.oy) * self.iy;
        let tz0 = (Vec4::splat(lo.z) - self.oz) * self.iz;
        let tz1 = (Vec4::splat(hi.z) - self.oz) * self.iz;
        let near = tx0
            .min(tx1)
            .max(ty0.min(ty1))
            .max(tz0.min(tz1))
            .max(self.t_min4);
        let far = tx0.max(tx1).min(ty0.max(ty1)).min(tz0.max(tz1)).min(t_lim4);
        (near.cmple(far).bitmask(), near.min_element())
    }
}

enum Visit {
    Continue,
    Shrink(f64),
    Stop,
}

#[inline(always)]
fn slab(node: &Node, origin: Vec3A, inv: Vec3A, t_min: f32, t_max: f32) -> Option<f32> {
    let t0 = (Vec3A::from_vec4(node.lo) - origin) * inv;
    let t1 = (Vec3A::from_vec4(node.hi) - origin) * inv;
    let lo = t0.min(t1);
    let hi = t0.max(t1);
    // Plain comparisons (maxss/minss) instead of f32::max/min, whose NaN handling costs extra
    // instructions on this hot path. A NaN slab (0 * inf, ray in a box face's plane) makes the
    // comparison false and keeps the other operand: the box is kept, never wrongly culled.
    let fmax = |a: f32, b: f32| if a > b { a } else { b };
    let fmin = |a: f32, b: f32| if a < b { a } else { b };
    let near = fmax(fmax(fmax(lo.x, lo.y), lo.z), t_min);
    let far = fmin(fmin(fmin(hi.x, hi.y), hi.z), t_max);
    (near <= far).then_some(near)
}

impl Tri {
    /// Möller–Trumbore in f64; `(t, b1, b2)` for a hit with `t` in `(t_min, t_max)`. Two-sided.
    #[inline(always)]
    fn intersect(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<(f64, f64, f64)> {
        // Division-free rejection: barycentrics and t are compared as numerators against the
        // determinant (sign-normalised); the one division happens only for a hit.
        let p = ray.direction.cross(self.e2);
        let det = self.e1.dot(p);
        if det == 0.0 {
            return None;
        }
        let (det_abs, sign) = if det > 0.0 { (det, 1.0) } else { (-det, -1.0) };
        let s = ray.origin - self.v0;
        let u = s.dot(p) * sign;
        if u < 0.0 || u > det_abs {
            return None;
        }
        let q = s.cross(self.e1);
        let v = ray.direction.dot(q) * sign;
        if v < 0.0 || u + v > det_abs {
            return None;
        }
        let t_num = self.e2.dot(q) * sign;
        if !(t_num > t_min * det_abs && t_num < t_max * det_abs) {
            return None;
        }
        let inv = 1.0 / det_abs;
        let t = t_num * inv;
        (t > t_min && t < t_max).then_some((t, u * inv, v * inv))
    }
}

struct Builder<'a> {
    bounds: &'a [Aabb],
    centroids: &'a [DVec3],
    order: &'a mut [u32],
    nodes: &'a mut Vec<BuildNode>,
}

impl Builder<'_> {
    fn subdivide(&mut self, node_idx: usize, first: usize, count: usize) {
        let mut bb = Aabb::EMPTY;
        let mut cb = Aabb::EMPTY;
        for &i in &self.order[first..first + count] {
            bb.merge(&self.bounds[i as usize]);
            cb.grow(self.centroids[i as usize]);
        }
        let (min, max) = widen(&bb);
        self.nodes[node_idx] = BuildNode {
            min,
            max,
            left_or_first: first as u32,
            count: count as u32,
        };
        if count <= 1 {
            return;
        }
        // Binned SAH over the centroid bounds.
        let mut best = (f64::INFINITY, 0usize, 0usize);
        let extent = cb.max - cb.min;
        for axis in 0..3 {
            if extent[axis] <= 0.0 {
                continue;
            }
            let mut bin_bounds = [Aabb::EMPTY; BINS];
            let mut bin_count = [0usize; BINS];
            let scale = BINS as f64 / extent[axis];
            for &i in &self.order[first..first + count] {
                let b = (((self.centroids[i as usize][axis] - cb.min[axis]) * scale) as usize)
                    .min(BINS - 1);
                bin_count[b] += 1;
                bin_bounds[b].merge(&self.bounds[i as usize]);
            }
            let mut left_area = [0.0; BINS];
            let mut left_count = [0usize; BINS];
            let mut acc = Aabb::EMPTY;
            let mut n = 0;
            for b in 0..BINS - 1 {
                acc.merge(&bin_bounds[b]);
                n += bin_count[b];
                left_area[b] = acc.area();
                left_count[b] = n;
            }
            let mut acc = Aabb::EMPTY;
            let mut n = 0;
            for b in (1..BINS).rev() {
                acc.merge(&bin_bounds[b]);
                n += bin_count[b];
                let cost = left_area[b - 1] * left_count[b - 1] as f64 + acc.area() * n as f64;
                if left_count[b - 1] > 0 && n > 0 && cost < best.0 {
                    best = (cost, axis, b);
                }
            }
        }
        let leaf_cost = INTERSECT_COST * count as f64;
        let split_cost =
            TRAVERSAL_COST + INTERSECT_COST * best.0 / bb.area().max(f64::MIN_POSITIVE);
        if best.0.is_infinite() {
            // All centroids coincide: no binned split exists.
            if count > MAX_LEAF {
                self.split_at(node_idx, first, count, count / 2);
            }
            return;
        }
        if count <= MAX_LEAF && split_cost >= leaf_cost {
            return;
        }
        let (axis, split_bin) = (best.1, best.2);
        let scale = BINS as f64 / extent[axis];
        let centroids = self.centroids;
        let slice = &mut self.order[first..first + count];
        let mut i = 0;
        let mut j = slice.len();
        while i < j {
            let b = (((centroids[slice[i] as usize][axis] - cb.min[axis]) * scale) as usize)
                .min(BINS - 1);
            if b < split_bin {
                i += 1;
            } else {
                j -= 1;
                slice.swap(i, j);
            }
        }
        self.split_at(node_idx, first, count, i);
    }

    fn split_at(&mut self, node_idx: usize, first: usize, count: usize, left_count: usize) {
        let left = self.nodes.len();
        let dummy = BuildNode {
            min: [0.0; 3],
            left_or_first: 0,
            max: [0.0; 3],
            count: 0,
        };
        self.nodes.push(dummy);
        self.nodes.push(dummy);
        self.nodes[node_idx].left_or_first = left as u32;
        self.nodes[node_idx].count = 0;
        self.subdivide(left, first, left_count);
        self.subdivide(left + 1, first + left_count, count - left_count);
    }
}

/// f32 box that contains the f64 box with margin for the f32 rounding of ray origins.
fn widen(b: &Aabb) -> ([f32; 3], [f32; 3]) {
    let mut min = [0f32; 3];
    let mut max = [0f32; 3];
    for k in 0..3 {
        let margin = 1e-6 * (1.0 + b.min[k].abs().max(b.max[k].abs()));
        min[k] = (b.min[k] - margin) as f32;
        max[k] = (b.max[k] + margin) as f32;
    }
    (min, max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Splitmix64, for test geometry only.
    fn rng(state: &mut u64) -> f64 {
        *state = state.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// `n` triangles of up to 2 m across, scattered in a 20 m cube.
    fn random_triangles(s: &mut u64, n: usize) -> Vec<[DVec3; 3]> {
        (0..n)
            .map(|_| {
                let c = DVec3::new(rng(s), rng(s), rng(s)) * 20.0 - 10.0;
                let mut d = || DVec3::new(rng(s), rng(s), rng(s)) * 2.0 - 1.0;
                [c + d(), c + d(), c + d()]
            })
            .collect()
    }

    #[test]
    fn four_ray_packets_match_single_rays() {
        let mut s = 11u64;
        let tris = random_triangles(&mut s, 300);
        let bvh = Bvh::build(&tris);
        for _ in 0..500 {
            // Coherent and incoherent packets alike.
            let base = DVec3::new(rng(&mut s), rng(&mut s), rng(&mut s)) * 30.0 - 15.0;
            let spread = if rng(&mut s) < 0.5 { 0.01 } else { 1.0 };
            let rays: [Ray; 4] = std::array::from_fn(|_| Ray {
                origin: base + DVec3::new(rng(&mut s), rng(&mut s), rng(&mut s)) * spread,
                direction: (DVec3::new(rng(&mut s), rng(&mut s), rng(&mut s)) * 2.0 - 1.0)
                    .normalize(),
            });
            let packet = bvh.intersect4(&rays, 0.0);
            for k in 0..4 {
                assert_eq!(packet[k], bvh.intersect(&rays[k], 0.0, f64::INFINITY));
            }
        }
    }

    #[test]
    fn four_shadow_ray_packets_match_single_rays() {
        let mut s = 13u64;
        let tris = random_triangles(&mut s, 3000);
        let bvh = Bvh::build(&tris);
        let mut occluded = 0;
        for _ in 0..500 {
            let base = DVec3::new(rng(&mut s), rng(&mut s), rng(&mut s)) * 30.0 - 15.0;
            let spread = if rng(&mut s) < 0.5 { 0.01 } else { 1.0 };
            // One direction for the packet (a sun), or one each.
            let shared =
                (DVec3::new(rng(&mut s), rng(&mut s), rng(&mut s)) * 2.0 - 1.0).normalize();
            let same = rng(&mut s) < 0.5;
            let rays: [Ray; 4] = std::array::from_fn(|_| Ray {
                origin: base + DVec3::new(rng(&mut s), rng(&mut s), rng(&mut s)) * spread,
                direction: if same {
                    shared
                } else {
                    (DVec3::new(rng(&mut s), rng(&mut s), rng(&mut s)) * 2.0 - 1.0).normalize()
                },
            });
            let active: [bool; 4] = std::array::from_fn(|_| rng(&mut s) < 0.8);
            let t_max = if rng(&mut s) < 0.5 {
                f64::INFINITY
            } else {
                10.0
            };
            let packet = bvh.occluded4(&rays, 0.0, t_max, active);
            for k in 0..4 {
                let single = active[k] && bvh.occluded(&rays[k], 0.0, t_max);
                assert_eq!(packet[k], single);
                occluded += single as usize;
            }
        }
        // Both outcomes occur, so the comparison means something.
        assert!(occluded > 100 && occluded < 1500, "{occluded}");
    }

    #[test]
    fn matches_brute_force_on_random_triangles() {
        let mut s = 7u64;
        let tris = random_triangles(&mut s, 500);
        let bvh = Bvh::build(&tris);
        for _ in 0..2000 {
            let origin = DVec3::new(rng(&mut s), rng(&mut s), rng(&mut s)) * 30.0 - 15.0;
            let direction =
                (DVec3::new(rng(&mut s), rng(&mut s), rng(&mut s)) * 2.0 - 1.0).normalize();
            let ray = Ray { origin, direction };
            let mut best: Option<(f64, u32)> = None;
            for (i, t) in tris.iter().enumerate() {
                let tri = Tri {
                    v0: t[0],
                    e1: t[1] - t[0],
                    e2: t[2] - t[0],
                    id: i as u32,
                };
                if let Some((th, _, _)) = tri.intersect(&ray, 0.0, f64::INFINITY) {
                    if best.is_none_or(|b| th < b.0) {
                        best = Some((th, i as u32));
                    }
                }
            }
            let got = bvh.intersect(&ray, 0.0, f64::INFINITY);
            assert_eq!(got.map(|h| (h.t, h.triangle)), best);
            assert_eq!(bvh.occluded(&ray, 0.0, f64::INFINITY), best.is_some());
        }
    }
}
