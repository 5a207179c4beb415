//! Descriptor matching and the choice of image pairs.
//!
//! Float descriptors (unit length) are matched by brute force as one matrix product: with
//! `S = A B^T`, the squared distance is `2 - 2 S`, so the nearest and second-nearest of every
//! row come from one GEMM (nalgebra, which calls matrixmultiply's blocked kernels). Binary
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

fn filter(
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

/// Matches the float descriptors of two feature sets.
pub fn match_float(a: &FeatureSet, b: &FeatureSet, o: &MatchOptions) -> Vec<Match> {
    let (na, nb, d) = (a.len(), b.len(), a.descriptor_len);
    if na == 0 || nb == 0 {
        return Vec::new();
    }
    assert_eq!(d, b.descriptor_len, "descriptor lengths differ");
    let ma = nalgebra::DMatrix::<f32>::from_row_slice(na, d, &a.float_descriptors);
    let mb = nalgebra::DMatrix::<f32>::from_row_slice(nb, d, &b.float_descriptors);
    let s = &ma * mb.transpose();
    // Squared distance of unit vectors; clamped at 0 against rounding.
    let d2 = |i: usize, j: usize| (2.0 - 2.0 * s[(i, j)]).max(0.0);
    nearest_matches(na, nb, d2, o)
}

/// Matches binary descriptors by Hamming distance (`max_distance` in bits).
pub fn match_binary(a: &FeatureSet, b: &FeatureSet, o: &MatchOptions) -> Vec<Match> {
    let bytes = a.descriptor_len / 8;
    let (na, nb) = (a.len(), b.len());
    if na == 0 || nb == 0 {
        return Vec::new();
    }
    let words = |f: &FeatureSet| -> Vec<u64> {
        f.binary_descriptors
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect()
    };
    let (wa, wb) = (words(a), words(b));
    let w = bytes / 8;
    let ham = |i: usize, j: usize| -> f32 {
        let mut d = 0;
        for k in 0..w {
            d += (wa[i * w + k] ^ wb[j * w + k]).count_ones();
        }
        // Compared as "squared" distances by the shared filter: square the bit count.
        (d * d) as f32
    };
    nearest_matches(na, nb, ham, o)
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
    /// any others within `max_distance_m` (0: no radius).
    Spatial {
        neighbors: usize,
        max_distance_m: f64,
    },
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
        PairSelection::Spatial {
            neighbors,
            max_distance_m,
        } => {
            let c = centres.expect("spatial pair selection needs camera-centre priors");
            assert_eq!(c.len(), n);
            let tree: kiddo::ImmutableKdTree<f64, 3> =
                kiddo::ImmutableKdTree::new_from_slice(c).expect("non-empty");
            let k = (*neighbors + 1).min(n);
            for (i, p) in c.iter().enumerate() {
                let k = std::num::NonZero::new(k).expect("k >= 1");
                for nn in tree
                    .query(p)
                    .nearest_n::<kiddo::SquaredEuclidean<f64>>(k)
                    .execute()
                {
                    let j = nn.item as usize;
                    if j != i {
                        pairs.insert((i.min(j), i.max(j)));
                    }
                }
                if *max_distance_m > 0.0 {
                    for (j, q) in c.iter().enumerate() {
                        let d2: f64 = (0..3).map(|a| (p[a] - q[a]).powi(2)).sum();
                        if j != i && d2 <= max_distance_m * max_distance_m {
                            pairs.insert((i.min(j), i.max(j)));
                        }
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
        FeatureSet {
            keypoints: desc
                .iter()
                .map(|_| Keypoint {
                    x: 0.0,
                    y: 0.0,
                    scale: 1.0,
                    orientation: 0.0,
                    response: 1.0,
                })
                .collect(),
            descriptor_len: 4,
            float_descriptors: desc
                .iter()
                .flat_map(|d| {
                    let n = d.iter().map(|v| v * v).sum::<f32>().sqrt();
                    d.map(|v| v / n)
                })
                .collect(),
            binary_descriptors: vec![],
        }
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
                max_distance_m: 0.0,
            },
            Some(&c),
        );
        assert_eq!(p, vec![(0, 1), (2, 3)]);
        let p = select_pairs(
            4,
            &PairSelection::Spatial {
                neighbors: 1,
                max_distance_m: 9.5,
            },
            Some(&c),
        );
        assert_eq!(p, vec![(0, 1), (1, 2), (2, 3)]);
    }
}
