//! Signed point-to-mesh distance: the closest point on a triangle mesh through a BVH, and the
//! sign from angle-weighted pseudo-normals (Bærentzen and Aanæs, "Signed distance computation
//! using the angle weighted pseudonormal", IEEE TVCG 2005).
//!
//! The sign is the side of the pseudo-normal of the mesh feature the closest point lies on: the
//! face normal inside a face, the sum of the two face normals on an edge, the sum of the incident
//! face normals weighted by their angles at a vertex. That is right at edges and corners, where
//! taking the nearest face's normal (as CloudCompare's C2M does) picks the wrong side for points
//! off a convex corner. Vertices are welded by exact position first, so faces built separately
//! (the six quads of a box) share their edges.
//!
//! Written by hand: no Rust crate offers closest-point queries with pseudo-normal signs
//! (parry's point projection has no feature-based sign and would be a second geometry stack).

use crate::cloud_tree::{box_distance2, in_morton_order, morton_order};
use glam::DVec3;
use rayon::prelude::*;

/// Which feature of a triangle the closest point lies on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feature {
    Face,
    /// Edge k joins corners k and (k + 1) % 3.
    Edge(u8),
    Vertex(u8),
}

/// The closest mesh point to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    pub triangle: u32,
    pub point: DVec3,
    pub feature: Feature,
    /// Euclidean distance, negative behind the surface (against its pseudo-normal).
    pub signed_distance: f64,
}

/// Closest point on triangle `abc` to `p` and the feature it lies on (Ericson, Real-Time
/// Collision Detection, 5.1.5).
pub fn closest_point_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> (DVec3, Feature) {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, Feature::Vertex(0));
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return (b, Feature::Vertex(1));
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return (a + ab * (d1 / (d1 - d3)), Feature::Edge(0));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return (c, Feature::Vertex(2));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return (a + ac * (d2 / (d2 - d6)), Feature::Edge(2));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return (
            b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))),
            Feature::Edge(1),
        );
    }
    let denom = 1.0 / (va + vb + vc);
    (a + ab * (vb * denom) + ac * (vc * denom), Feature::Face)
}

#[derive(Debug, Clone, Copy)]
struct Node {
    lo: DVec3,
    hi: DVec3,
    /// Leaf: first triangle index in `order`; inner: index of the left child (right = left + 1).
    first: u32,
    /// Triangles in a leaf; 0 for an inner node.
    count: u32,
}

const LEAF_SIZE: usize = 4;

/// A triangle mesh prepared for signed distance queries.
pub struct MeshDistance {
    nodes: Vec<Node>,
    /// Triangles in BVH leaf order, with their original index.
    tris: Vec<[DVec3; 3]>,
    original: Vec<u32>,
    face_normal: Vec<DVec3>,
    /// Pseudo-normal per corner and per edge of each triangle (leaf order).
    vertex_normal: Vec<[DVec3; 3]>,
    edge_normal: Vec<[DVec3; 3]>,
}

impl MeshDistance {
    /// Builds the BVH and the pseudo-normals of a mesh (`faces` index `vertices`).
    pub fn new(vertices: &[[f64; 3]], faces: &[[u32; 3]]) -> Self {
        // Weld by exact position: vertices sorted by their bits, each run of equal ones one
        // id (a sort rather than a hash map: the truth meshes have millions of vertices).
        let keys: Vec<[u64; 3]> = vertices
            .iter()
            .map(|v| v.map(|c| (c + 0.0).to_bits()))
            .collect();
        let mut by_key: Vec<u32> = (0..vertices.len() as u32).collect();
        by_key.par_sort_unstable_by_key(|&i| (keys[i as usize], i));
        let mut welded = vec![0u32; vertices.len()];
        let mut n_welded = 0u32;
        for (r, &i) in by_key.iter().enumerate() {
            if r > 0 && keys[by_key[r - 1] as usize] != keys[i as usize] {
                n_welded += 1;
            }
            welded[i as usize] = n_welded;
        }
        let n_welded = if vertices.is_empty() {
            0
        } else {
            n_welded as usize + 1
        };
        let faces_w: Vec<[u32; 3]> = faces
            .iter()
            .map(|f| f.map(|i| welded[i as usize]))
            .collect();
        let pos = |i: u32| DVec3::from(vertices[i as usize]);
        let tris: Vec<[DVec3; 3]> = faces.iter().map(|f| f.map(pos)).collect();
        let normals: Vec<DVec3> = tris
            .iter()
            .map(|t| (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero())
            .collect();
        // Angle-weighted vertex pseudo-normals and edge pseudo-normals over welded ids.
        let mut vsum = vec![DVec3::ZERO; n_welded];
        for (f, (t, n)) in faces_w.iter().zip(tris.iter().zip(&normals)) {
            for k in 0..3 {
                let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
                let angle = (b - a).angle_between(c - a);
                if angle.is_finite() {
                    vsum[f[k] as usize] += angle * *n;
                }
            }
        }
        let vertex_normal: Vec<[DVec3; 3]> = faces_w
            .iter()
            .map(|f| f.map(|i| vsum[i as usize]))
            .collect();
        // An edge's pseudo-normal sums its faces' normals: the face edges sorted by their
        // welded ends (then by face, so each sum adds in face order), each run summed and
        // handed back to its face edges.
        let edge = |slot: usize| {
            let f = faces_w[slot / 3];
            let (i, j) = (f[slot % 3], f[(slot % 3 + 1) % 3]);
            (i.min(j), i.max(j))
        };
        let mut by_edge: Vec<u32> = (0..3 * faces_w.len() as u32).collect();
        by_edge.par_sort_unstable_by_key(|&s| (edge(s as usize), s));
        let mut edge_normal = vec![[DVec3::ZERO; 3]; faces_w.len()];
        let mut start = 0;
        while start < by_edge.len() {
            let key = edge(by_edge[start] as usize);
            let mut end = start;
            let mut sum = DVec3::ZERO;
            while end < by_edge.len() && edge(by_edge[end] as usize) == key {
                sum += normals[by_edge[end] as usize / 3];
                end += 1;
            }
            for &s in &by_edge[start..end] {
                edge_normal[s as usize / 3][s as usize % 3] = sum;
            }
            start = end;
        }

        // BVH: median split of centroids on the widest axis.
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let centroid: Vec<DVec3> = tris.iter().map(|t| (t[0] + t[1] + t[2]) / 3.0).collect();
        let mut nodes = Vec::with_capacity(2 * tris.len() / LEAF_SIZE + 1);
        nodes.push(Node {
            lo: DVec3::ZERO,
            hi: DVec3::ZERO,
            first: 0,
            count: 0,
        });
        let mut stack = vec![(0usize, 0usize, tris.len())];
        while let Some((node, start, end)) = stack.pop() {
            let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
            let (mut clo, mut chi) = (lo, hi);
            for &t in &order[start..end] {
                for v in &tris[t as usize] {
                    lo = lo.min(*v);
                    hi = hi.max(*v);
                }
                clo = clo.min(centroid[t as usize]);
                chi = chi.max(centroid[t as usize]);
            }
            nodes[node].lo = lo;
            nodes[node].hi = hi;
            let extent = chi - clo;
            if end - start <= LEAF_SIZE || extent.max_element() == 0.0 {
                nodes[node].first = start as u32;
                nodes[node].count = (end - start) as u32;
                continue;
            }
            let axis = if extent.x >= extent.y && extent.x >= extent.z {
                0
            } else if extent.y >= extent.z {
                1
            } else {
                2
            };
            let mid = (start + end) / 2;
            order[start..end].select_nth_unstable_by(mid - start, |a, b| {
                centroid[*a as usize][axis]
                    .total_cmp(&centroid[*b as usize][axis])
                    .then(a.cmp(b))
            });
            let left = nodes.len();
            nodes[node].first = left as u32;
            nodes[node].count = 0;
            for _ in 0..2 {
                nodes.push(Node {
                    lo: DVec3::ZERO,
                    hi: DVec3::ZERO,
                    first: 0,
                    count: 0,
                });
            }
            stack.push((left, start, mid));
            stack.push((left + 1, mid, end));
        }
        let pick = |v: &Vec<DVec3>| order.iter().map(|&t| v[t as usize]).collect::<Vec<_>>();
        MeshDistance {
            nodes,
            tris: order.iter().map(|&t| tris[t as usize]).collect(),
            face_normal: pick(&normals),
            vertex_normal: order.iter().map(|&t| vertex_normal[t as usize]).collect(),
            edge_normal: order.iter().map(|&t| edge_normal[t as usize]).collect(),
            original: order,
        }
    }

    pub fn triangle_count(&self) -> usize {
        self.tris.len()
    }

    /// The closest mesh point to `p`, with its signed distance. Ties between triangles go to the
    /// lower original triangle index, so the answer is the same whatever the traversal.
    pub fn nearest(&self, p: DVec3) -> Nearest {
        self.nearest_from(p, None).0
    }

    /// [`Self::nearest`], starting from the distance to triangle `hint` (a leaf-order index,
    /// from the previous query of a nearby point) so most of the tree is pruned at once. The
    /// answer does not depend on the hint: it is the minimum of (distance, original index) over
    /// all triangles, and only nodes farther than a found distance are skipped.
    fn nearest_from(&self, p: DVec3, hint: Option<u32>) -> (Nearest, u32) {
        let mut best_d2 = f64::INFINITY;
        let mut best: Option<(u32, DVec3, Feature)> = None;
        if let Some(k) = hint {
            let [a, b, c] = self.tris[k as usize];
            let (q, f) = closest_point_on_triangle(p, a, b, c);
            best_d2 = (q - p).length_squared();
            best = Some((k, q, f));
        }
        let mut stack: [u32; 64] = [0; 64];
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            let node = &self.nodes[stack[sp] as usize];
            if box_distance2(node.lo, node.hi, p) > best_d2 {
                continue;
            }
            if node.count > 0 {
                for k in node.first..node.first + node.count {
                    let [a, b, c] = self.tris[k as usize];
                    let (q, f) = closest_point_on_triangle(p, a, b, c);
                    let d2 = (q - p).length_squared();
                    let better = d2 < best_d2
                        || (d2 == best_d2
                            && best.is_some_and(|(bk, _, _)| {
                                self.original[k as usize] < self.original[bk as usize]
                            }));
                    if better {
                        best_d2 = d2;
                        best = Some((k, q, f));
                    }
                }
                continue;
            }
            let (l, r) = (node.first, node.first + 1);
            let dl = box_distance2(self.nodes[l as usize].lo, self.nodes[l as usize].hi, p);
            let dr = box_distance2(self.nodes[r as usize].lo, self.nodes[r as usize].hi, p);
            // Push the farther child first so the nearer is visited next.
            let (near, far, dfar) = if dl <= dr { (l, r, dr) } else { (r, l, dl) };
            if dfar <= best_d2 {
                stack[sp] = far;
                sp += 1;
            }
            stack[sp] = near;
            sp += 1;
        }
        let (k, q, feature) = best.expect("the mesh has triangles");
        let n = match feature {
            Feature::Face => self.face_normal[k as usize],
            Feature::Edge(e) => self.edge_normal[k as usize][e as usize],
            Feature::Vertex(v) => self.vertex_normal[k as usize][v as usize],
        };
        let d = best_d2.sqrt();
        let side = (p - q).dot(n);
        (
            Nearest {
                triangle: self.original[k as usize],
                point: q,
                feature,
                signed_distance: if side < 0.0 { -d } else { d },
            },
            k,
        )
    }

    /// Signed distances of many points, in parallel (the order of `points` is kept). Points
    /// are visited in Morton (z-curve) order in chunks, each query starting from the previous
    /// point's triangle: neighbours share most of their traversal and their cache lines. The
    /// values are those of [`Self::nearest`], whatever the thread count.
    pub fn signed_distances(&self, points: &[DVec3]) -> Vec<f64> {
        let visit = |run: &[DVec3]| {
            let mut hint = None;
            run.iter()
                .map(move |p| {
                    let (n, k) = self.nearest_from(*p, hint);
                    hint = Some(k);
                    n.signed_distance
                })
                .collect::<Vec<f64>>()
        };
        // A cloud sorted beforehand (`cloud_tree::into_morton_order`) is answered in place.
        if in_morton_order(points) {
            return points.par_chunks(1024).flat_map_iter(visit).collect();
        }
        let order = morton_order(points);
        let mut out = vec![0.0; points.len()];
        for chunk in order.chunks(1 << 16) {
            let run: Vec<DVec3> = chunk.iter().map(|&(_, i)| points[i as usize]).collect();
            let d: Vec<f64> = run.par_chunks(1024).flat_map_iter(visit).collect();
            for (&(_, i), d) in chunk.iter().zip(d) {
                out[i as usize] = d;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A closed unit cube from six quads with their own vertices (welded by position).
    fn cube() -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        let mut v = Vec::new();
        let mut f = Vec::new();
        let faces: [[[f64; 3]; 4]; 6] = [
            [[0., 0., 0.], [0., 1., 0.], [1., 1., 0.], [1., 0., 0.]],
            [[0., 0., 1.], [1., 0., 1.], [1., 1., 1.], [0., 1., 1.]],
            [[0., 0., 0.], [1., 0., 0.], [1., 0., 1.], [0., 0., 1.]],
            [[0., 1., 0.], [0., 1., 1.], [1., 1., 1.], [1., 1., 0.]],
            [[0., 0., 0.], [0., 0., 1.], [0., 1., 1.], [0., 1., 0.]],
            [[1., 0., 0.], [1., 1., 0.], [1., 1., 1.], [1., 0., 1.]],
        ];
        for q in faces {
            let b = v.len() as u32;
            v.extend(q);
            f.push([b, b + 1, b + 2]);
            f.push([b, b + 2, b + 3]);
        }
        (v, f)
    }

    fn brute(v: &[[f64; 3]], f: &[[u32; 3]], p: DVec3) -> f64 {
        f.iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| DVec3::from(v[i as usize]));
                (closest_point_on_triangle(p, a, b, c).0 - p).length()
            })
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn cube_signs_are_right_at_faces_edges_and_corners() {
        let (v, f) = cube();
        let md = MeshDistance::new(&v, &f);
        let mut state = 12345u64;
        let mut rnd = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..20000 {
            let p = DVec3::new(rnd(), rnd(), rnd()) * 3.0 - DVec3::splat(1.0);
            let n = md.nearest(p);
            let inside = p.cmpgt(DVec3::ZERO).all() && p.cmplt(DVec3::ONE).all();
            let d = brute(&v, &f, p);
            assert!((n.signed_distance.abs() - d).abs() < 1e-12, "{p}");
            if d > 1e-9 {
                assert_eq!(n.signed_distance < 0.0, inside, "{p} {n:?}");
            }
        }
        // Off a corner along the diagonal, and off an edge: outside, where the nearest face's
        // normal alone would be ambiguous.
        let n = md.nearest(DVec3::new(1.1, 1.1, 1.1));
        assert!(matches!(n.feature, Feature::Vertex(_)), "{n:?}");
        assert!(n.signed_distance > 0.0);
        let n = md.nearest(DVec3::new(1.05, 0.5, 1.05));
        assert!(matches!(n.feature, Feature::Edge(_)) && n.signed_distance > 0.0);
    }

    #[test]
    fn batched_distances_equal_single_queries() {
        let (v, f) = cube();
        let md = MeshDistance::new(&v, &f);
        let pts: Vec<DVec3> = (0..5000)
            .map(|k| {
                let t = k as f64 * 0.618034;
                DVec3::new(
                    (t * 7.1).sin() * 2.0,
                    (t * 3.3).cos() * 2.0,
                    (t * 1.7).sin() * 2.0,
                )
            })
            .collect();
        let batch = md.signed_distances(&pts);
        for (p, d) in pts.iter().zip(&batch) {
            assert_eq!(*d, md.nearest(*p).signed_distance);
        }
        // Sorted beforehand, the points are answered in place.
        let sorted = crate::cloud_tree::into_morton_order(pts.clone());
        assert_ne!(sorted, pts);
        for (p, d) in sorted.iter().zip(md.signed_distances(&sorted)) {
            assert_eq!(d, md.nearest(*p).signed_distance);
        }
    }

    #[test]
    fn bvh_nearest_equals_brute_force_on_a_random_soup() {
        let mut state = 99u64;
        let mut rnd = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut v = Vec::new();
        let mut f = Vec::new();
        for k in 0..500u32 {
            let c = [rnd() * 10.0, rnd() * 10.0, rnd() * 2.0];
            for _ in 0..3 {
                v.push([c[0] + rnd() - 0.5, c[1] + rnd() - 0.5, c[2] + rnd() - 0.5]);
            }
            f.push([3 * k, 3 * k + 1, 3 * k + 2]);
        }
        let md = MeshDistance::new(&v, &f);
        for _ in 0..2000 {
            let p = DVec3::new(rnd() * 12.0 - 1.0, rnd() * 12.0 - 1.0, rnd() * 4.0 - 1.0);
            let n = md.nearest(p);
            assert!((n.signed_distance.abs() - brute(&v, &f, p)).abs() < 1e-12);
            let [a, b, c] = f[n.triangle as usize].map(|i| DVec3::from(v[i as usize]));
            assert!((closest_point_on_triangle(p, a, b, c).0 - n.point).length() < 1e-12);
        }
    }
}
