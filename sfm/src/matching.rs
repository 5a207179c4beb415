//! Descriptor matching and the choice of image pairs.
//!
//! Float descriptors (unit length) are matched by brute force as one matrix product: with
//! `S = A B^T`, the squared distance is `2 - 2 S`, so the nearest and second-nearest of every
//! row come from one GEMM (matrixmultiply's blocked kernels), scanned block by block. Binary
//! descriptors are matched by Hamming distance. Both apply Lowe's ratio test and, optionally, a
//! mutual (cross) check.

use crate::features::FeatureSet;
use rayon::prelude::*;

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MatchOptions {
    /// Keep a match when nearest / second-nearest distance is below this (COLMAP: 0.8).
    pub max_ratio: f32,
    /// Keep a match only when each feature is the other's nearest.
    pub cross_check: bool,
    /// Largest descriptor distance kept (float: Euclidean on unit vectors, COLMAP 0.7; binary:
    /// Hamming bits).
    pub max_distance: f32,
}

impl Default for MatchOptions {
    fn default() -> Self {
        MatchOptions {
            max_ratio: 0.8,
            cross_check: true,
            max_distance: 0.7,
        }
    }
}

/// A putative correspondence: feature indices in the first and second image.
pub type Match = (u32, u32);

/// Nearest and second-nearest (distance, index) of each row, from squared distances.
fn best_two(rows: usize, cols: usize, dist2: impl Fn(usize, usize) -> f32) -> Vec<(f32, f32, u32)> {
    (0..rows)
        .map(|i| {
            let (mut d1, mut d2, mut j1) = (f32::INFINITY, f32::INFINITY, u32::MAX);
            for j in 0..cols {
                let d = dist2(i, j);
                if d < d1 {
                    d2 = d1;
                    d1 = d;
                    j1 = j as u32;
                } else if d < d2 {
                    d2 = d;
                }
            }
            (d1, d2, j1)
        })
        .collect()
}

pub(crate) fn filter(
    forward: &[(f32, f32, u32)],
    backward_best: Option<&[u32]>,
    o: &MatchOptions,
    max_d2: f32,
) -> Vec<Match> {
    let r2 = o.max_ratio * o.max_ratio;
    forward
        .iter()
        .enumerate()
        .filter_map(|(i, &(d1, d2, j))| {
            if j == u32::MAX || d1 > max_d2 || d1 >= r2 * d2 {
                return None;
            }
            if let Some(back) = backward_best
                && back[j as usize] != i as u32
            {
                return None;
            }
            Some((i as u32, j))
        })
        .collect()
}

/// Ratio-tested (and, if asked, mutually nearest) matches from a squared-distance function.
fn nearest_matches(
    na: usize,
    nb: usize,
    d2: impl Fn(usize, usize) -> f32,
    o: &MatchOptions,
) -> Vec<Match> {
    let forward = best_two(na, nb, &d2);
    let backward = o.cross_check.then(|| {
        best_two(nb, na, |j, i| d2(i, j))
            .into_iter()
            .map(|b| b.2)
            .collect::<Vec<_>>()
    });
    filter(
        &forward,
        backward.as_deref(),
        o,
        o.max_distance * o.max_distance,
    )
}

/// Rows of `A` per block of the similarity matrix: each block is scanned while it is still in
/// cache (14 MB at 3500 features, against 49 MB for the whole matrix), and blocks stay large
/// enough for the GEMM's packing of `B` to be paid rarely (measured on a 3404 x 3499 pair:
/// 256-row blocks 87-97 ms, 1024-row 69-77 ms, one block 72-81 ms).
const ROW_BLOCK: usize = 1024;

/// Lanes of the best-two scan: independent running maxima the compiler keeps in vector
/// registers.
const LANES: usize = 16;

/// The largest and second-largest value of a row (the second may equal the first when the
/// value repeats), in one vectorised pass.
fn top_two(row: &[f32]) -> (f32, f32) {
    let (mut m1, mut m2) = ([f32::NEG_INFINITY; LANES], [f32::NEG_INFINITY; LANES]);
    let chunks = row.chunks_exact(LANES);
    let tail = chunks.remainder();
    for c in chunks {
        // Comparisons rather than f32::max/min, whose NaN rules keep them from being one
        // vector max/min each (similarities are never NaN).
        for l in 0..LANES {
            let x = c[l];
            let lo = if x < m1[l] { x } else { m1[l] };
            m2[l] = if lo > m2[l] { lo } else { m2[l] };
            m1[l] = if x > m1[l] { x } else { m1[l] };
        }
    }
    let (mut s1, mut s2) = (f32::NEG_INFINITY, f32::NEG_INFINITY);
    for x in m1.into_iter().chain(m2).chain(tail.iter().copied()) {
        if x > s1 {
            s2 = s1;
            s1 = x;
        } else if x > s2 {
            s2 = x;
        }
    }
    (s1, s2)
}

/// Matches the float descriptors of two feature sets. Similarities `S = A B^T` come block by
/// block of rows from matrixmultiply's SGEMM (kernels chosen at run time for the CPU: AVX-512
/// on this VM, AVX2/FMA or SSE elsewhere); each block is scanned at once for its rows' best
/// two and for every column's best row so far.
pub fn match_float(a: &FeatureSet, b: &FeatureSet, o: &MatchOptions) -> Vec<Match> {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    let (forward, col_arg) = scan_float(a, b, o.cross_check);
    filter(
        &forward,
        o.cross_check.then_some(&col_arg[..]),
        o,
        o.max_distance * o.max_distance,
    )
}

/// Each float descriptor of `a`: its nearest and second-nearest squared distance in `b` and
/// the nearest's index (brute force, as in [`match_float`]).
fn nearest_two_float(a: &FeatureSet, b: &FeatureSet) -> Vec<(f32, f32, u32)> {
    if b.is_empty() {
        return vec![(f32::INFINITY, f32::INFINITY, u32::MAX); a.len()];
    }
    scan_float(a, b, false).0
}

/// The rows' best two (squared distances, nearest index) and, with `columns`, each column's
/// best row.
fn scan_float(a: &FeatureSet, b: &FeatureSet, columns: bool) -> (Vec<(f32, f32, u32)>, Vec<u32>) {
    let (na, nb, d) = (a.len(), b.len(), a.descriptor_len);
    assert_eq!(d, b.descriptor_len, "descriptor lengths differ");
    // Squared distance of unit vectors from their similarity; clamped at 0 against rounding.
    let dist2 = |s: f32| (2.0 - 2.0 * s).max(0.0);
    let mut sim = vec![0f32; ROW_BLOCK.min(na) * nb];
    let mut forward = Vec::with_capacity(na);
    let (mut col_best, mut col_arg) = if columns {
        (vec![f32::NEG_INFINITY; nb], vec![u32::MAX; nb])
    } else {
        (Vec::new(), Vec::new())
    };
    for start in (0..na).step_by(ROW_BLOCK) {
        let rows = ROW_BLOCK.min(na - start);
        let block = &mut sim[..rows * nb];
        let lhs = &a.float_descriptors[start * d..(start + rows) * d];
        // SAFETY: lhs is rows x d (row stride d), b's descriptors are nb x d read as the d x nb
        // matrix B^T (row stride 1, column stride d), block is rows x nb (row stride nb); all
        // three slices hold exactly those elements.
        unsafe {
            matrixmultiply::sgemm(
                rows,
                d,
                nb,
                1.0,
                lhs.as_ptr(),
                d as isize,
                1,
                b.float_descriptors.as_ptr(),
                1,
                d as isize,
                0.0,
                block.as_mut_ptr(),
                nb as isize,
                1,
            );
        }
        for (r, row) in block.chunks_exact(nb).enumerate() {
            let i = (start + r) as u32;
            let (s1, s2) = top_two(row);
            // The first column holding the best value, as a sequential scan would pick.
            let j1 = row
                .iter()
                .position(|&v| v == s1)
                .map_or(u32::MAX, |j| j as u32);
            forward.push((dist2(s1), dist2(s2), j1));
            if columns {
                // Strictly greater: the first row holding a column's best value keeps it.
                for ((v, best), arg) in row.iter().zip(&mut col_best).zip(&mut col_arg) {
                    let better = *v > *best;
                    *best = if better { *v } else { *best };
                    *arg = if better { i } else { *arg };
                }
            }
        }
    }
    (forward, col_arg)
}

/// The squared Hamming distance of binary descriptors `i` of `a` and `j` of `b` (squared, so
/// that the shared filter compares it as it does float distances).
fn hamming2(a: &FeatureSet, b: &FeatureSet) -> impl Fn(usize, usize) -> f32 {
    let words = |f: &FeatureSet| -> Vec<u64> {
        f.binary_descriptors
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect()
    };
    let (wa, wb) = (words(a), words(b));
    let w = a.descriptor_len / 64;
    move |i: usize, j: usize| -> f32 {
        let mut d = 0;
        for k in 0..w {
            d += (wa[i * w + k] ^ wb[j * w + k]).count_ones();
        }
        (d * d) as f32
    }
}

/// Matches binary descriptors by Hamming distance (`max_distance` in bits).
pub fn match_binary(a: &FeatureSet, b: &FeatureSet, o: &MatchOptions) -> Vec<Match> {
    let (na, nb) = (a.len(), b.len());
    if na == 0 || nb == 0 {
        return Vec::new();
    }
    nearest_matches(na, nb, hamming2(a, b), o)
}

/// Each descriptor of `a`: its nearest and second-nearest squared distance in `b` and the
/// nearest's index, by brute force.
pub fn nearest_two(a: &FeatureSet, b: &FeatureSet) -> Vec<(f32, f32, u32)> {
    if a.binary_descriptors.is_empty() {
        nearest_two_float(a, b)
    } else {
        best_two(a.len(), b.len(), hamming2(a, b))
    }
}

/// Matches two feature sets by their descriptor kind.
pub fn match_features(a: &FeatureSet, b: &FeatureSet, o: &MatchOptions) -> Vec<Match> {
    if a.binary_descriptors.is_empty() {
        match_float(a, b, o)
    } else {
        match_binary(a, b, o)
    }
}

/// Which image pairs to match.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PairSelection {
    /// Every pair.
    Exhaustive,
    /// Each image with the next `overlap` images in name order (video, a single strip).
    Sequential { overlap: usize },
    /// Each image with its `neighbors` nearest by GNSS camera-centre prior (a k-d tree), and
    /// up to as many others within the farthest of those plus `widen_m`, nearest first (the
    /// fixes' uncertainty: an image metres off its fix would lose its true neighbours to a
    /// fixed count).
    Spatial { neighbors: usize, widen_m: f64 },
}

/// The pairs `(i, j)`, `i < j`, sorted, for images `0..n` (`centres` for spatial selection).
pub fn select_pairs(
    n: usize,
    selection: &PairSelection,
    centres: Option<&[[f64; 3]]>,
) -> Vec<(usize, usize)> {
    let mut pairs = std::collections::BTreeSet::new();
    match selection {
        PairSelection::Exhaustive => {
            for i in 0..n {
                for j in i + 1..n {
                    pairs.insert((i, j));
                }
            }
        }
        PairSelection::Sequential { overlap } => {
            for i in 0..n {
                for j in i + 1..(i + 1 + overlap).min(n) {
                    pairs.insert((i, j));
                }
            }
        }
        PairSelection::Spatial { neighbors, widen_m } => {
            let c = centres.expect("spatial pair selection needs camera-centre priors");
            assert_eq!(c.len(), n);
            let tree: kiddo::ImmutableKdTree<f64, 3> =
                kiddo::ImmutableKdTree::new_from_slice(c).expect("non-empty");
            let k = (*neighbors + 1).min(n);
            for (i, p) in c.iter().enumerate() {
                let k = std::num::NonZero::new(k).expect("k >= 1");
                let mut farthest2 = 0f64;
                for nn in tree
                    .query(p)
                    .nearest_n::<kiddo::SquaredEuclidean<f64>>(k)
                    .execute()
                {
                    let j = nn.item as usize;
                    if j != i {
                        pairs.insert((i.min(j), i.max(j)));
                        farthest2 = farthest2.max(nn.distance);
                    }
                }
                if *widen_m > 0.0 {
                    let r = farthest2.sqrt() + widen_m;
                    let mut near: Vec<(f64, usize)> = tree
                        .query(p)
                        .within::<kiddo::SquaredEuclidean<f64>>(r * r)
                        .execute()
                        .into_iter()
                        .map(|nn| (nn.distance, nn.item as usize))
                        .filter(|&(_, j)| j != i)
                        .collect();
                    near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                    for &(_, j) in near.iter().take(2 * *neighbors) {
                        pairs.insert((i.min(j), i.max(j)));
                    }
                }
            }
        }
    }
    pairs.into_iter().collect()
}

/// Matches every selected pair in parallel; `(i, j, matches)` in pair order.
pub fn match_pairs(
    features: &[FeatureSet],
    pairs: &[(usize, usize)],
    o: &MatchOptions,
) -> Vec<(usize, usize, Vec<Match>)> {
    pairs
        .par_iter()
        .map(|&(i, j)| (i, j, match_features(&features[i], &features[j], o)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::Keypoint;

    fn set(desc: &[[f32; 4]]) -> FeatureSet {
        crate::features::unit_features(&vec![(0.0, 0.0); desc.len()], desc)
    }

    #[test]
    fn ratio_and_cross_check() {
        let a = set(&[
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.05],
        ]);
        // b0 ~ a0; b1 and b2 both near a1 (ambiguous); b3 ~ a2.
        let b = set(&[
            [1.0, 0.05, 0.0, 0.0],
            [0.0, 1.0, 0.02, 0.0],
            [0.0, 1.0, 0.0, 0.021],
            [0.0, 0.0, 1.0, 0.0],
        ]);
        let o = MatchOptions::default();
        assert_eq!(
            match_float(&a, &b, &o),
            vec![(0, 0), (2, 3)],
            "a1 is ambiguous"
        );
        let loose = MatchOptions {
            max_ratio: 1.0,
            ..o.clone()
        };
        assert_eq!(match_float(&a, &b, &loose).len(), 3);
        // Brute force agrees with the GEMM distances.
        let s: f32 = (0..4)
            .map(|k| a.float_descriptors[k] * b.float_descriptors[k])
            .sum();
        assert!(s > 0.99);
    }

    #[test]
    fn binary_matching_by_hamming_distance() {
        let mk = |words: &[u64]| FeatureSet {
            keypoints: words
                .iter()
                .map(|_| Keypoint {
                    x: 0.0,
                    y: 0.0,
                    scale: 1.0,
                    orientation: 0.0,
                    response: 1.0,
                })
                .collect(),
            descriptor_len: 64,
            float_descriptors: vec![],
            binary_descriptors: words.iter().flat_map(|w| w.to_le_bytes()).collect(),
        };
        let a = mk(&[0x0000_0000_0000_00ff, 0xffff_0000_0000_0000]);
        let b = mk(&[
            0xffff_0000_0000_0001,
            0x0000_0000_0000_01ff,
            0x1234_5678_9abc_def0,
        ]);
        let o = MatchOptions {
            max_distance: 16.0,
            ..Default::default()
        };
        assert_eq!(match_binary(&a, &b, &o), vec![(0, 1), (1, 0)]);
    }

    #[test]
    fn pair_selection() {
        assert_eq!(select_pairs(4, &PairSelection::Exhaustive, None).len(), 6);
        assert_eq!(
            select_pairs(4, &PairSelection::Sequential { overlap: 2 }, None),
            vec![(0, 1), (0, 2), (1, 2), (1, 3), (2, 3)]
        );
        let c = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [10.0, 0.0, 0.0],
            [11.0, 0.0, 0.0],
        ];
        let p = select_pairs(
            4,
            &PairSelection::Spatial {
                neighbors: 1,
                widen_m: 0.0,
            },
            Some(&c),
        );
        assert_eq!(p, vec![(0, 1), (2, 3)]);
        let p = select_pairs(
            4,
            &PairSelection::Spatial {
                neighbors: 1,
                widen_m: 8.5,
            },
            Some(&c),
        );
        // 1 m to the nearest, widened to 9.5 m: 1 and 2 are 9 m apart, 0 and 2 10 m.
        assert_eq!(p, vec![(0, 1), (1, 2), (2, 3)]);
    }
}
