//! Stage 3: which pairs to match (the nearest by GNSS prior when every image has one, else
//! all) and their descriptor matches: guided by the geometry of the strongest features
//! (guided.rs), or by brute force.

use crate::features::FeatureSet;
use crate::guided::{GuidedImage, PairMatching, match_pair, strongest};
use crate::matching::{Match, PairSelection, match_pairs, select_pairs};
use crate::settings::Settings;
use dataset::Inputs;
use glam::DVec2;
use rayon::prelude::*;
use std::collections::BTreeMap;

/// Matches of image pairs `(i, j)`, `i < j`.
pub type PairMatches = Vec<(usize, usize, Vec<Match>)>;

#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct MatchingReport {
    /// `exhaustive` or `spatial`.
    pub selection: String,
    pub pairs_matched: usize,
    /// Spatial: how far beyond each image's nearest neighbours its pairs reached (m).
    pub widened_m: f64,
    /// Guided matching: pairs matched along their first geometry, and pairs whose strongest
    /// features gave none (matched by brute force).
    pub guided_pairs: usize,
    pub brute_force_pairs: usize,
}

pub fn run(
    inputs: &Inputs,
    features: &[FeatureSet],
    s: &Settings,
) -> (PairMatches, MatchingReport) {
    let by_name: BTreeMap<&str, [f64; 3]> = inputs
        .gnss
        .iter()
        .map(|g| (g.image.as_str(), g.xyz.to_array()))
        .collect();
    let centres: Option<Vec<[f64; 3]>> = inputs
        .images
        .iter()
        .map(|im| by_name.get(im.name.as_str()).copied())
        .collect();
    let selection = match (&centres, s.spatial_neighbors) {
        (Some(_), k) if k > 0 => PairSelection::Spatial {
            neighbors: k,
            widen_m: widen_m(inputs),
        },
        _ => PairSelection::Exhaustive,
    };
    let pairs = select_pairs(features.len(), &selection, centres.as_deref());
    let (matches, guided) = if s.guided.first_pass_features > 0 {
        guided_matches(inputs, features, &pairs, s)
    } else {
        (match_pairs(features, &pairs, &s.matching), 0)
    };
    let report = MatchingReport {
        selection: match selection {
            PairSelection::Spatial { .. } => "spatial",
            _ => "exhaustive",
        }
        .into(),
        pairs_matched: matches.len(),
        widened_m: match selection {
            PairSelection::Spatial { widen_m, .. } => widen_m,
            _ => 0.0,
        },
        guided_pairs: guided,
        brute_force_pairs: pairs.len() - guided,
    };
    (matches, report)
}

/// The seed of a pair's RANSAC draws (the verification's; the first pass salts it).
pub fn pair_seed(i: usize, j: usize, seed: u64) -> u64 {
    (i * 100_003 + j) as u64 ^ seed.wrapping_mul(0x2545_f491_4f6c_dd1d)
}

/// Every pair matched with guidance (in parallel), and how many were guided.
fn guided_matches(
    inputs: &Inputs,
    features: &[FeatureSet],
    pairs: &[(usize, usize)],
    s: &Settings,
) -> (PairMatches, usize) {
    let cam = &inputs.camera;
    let k = s.guided.first_pass_features;
    let subsets: Vec<FeatureSet> = features.par_iter().map(|f| strongest(f, k)).collect();
    let px = |k: &crate::features::Keypoint| DVec2::new(k.x as f64, k.y as f64);
    let pixels: Vec<Vec<Option<DVec2>>> = features
        .iter()
        .map(|f| f.keypoints.iter().map(|k| Some(px(k))).collect())
        .collect();
    let normalised: Vec<Vec<Option<DVec2>>> = features
        .par_iter()
        .map(|f| {
            f.keypoints
                .iter()
                .map(|k| cam.cam_from_img(px(k)).ok())
                .collect()
        })
        .collect();
    let image = |i: usize| GuidedImage {
        features: &features[i],
        strongest: &subsets[i],
        pixels: &pixels[i],
        normalised: &normalised[i],
    };
    let focal = 0.5 * (cam.focal().0 + cam.focal().1);
    let out: Vec<((usize, usize, Vec<Match>), PairMatching)> = pairs
        .par_iter()
        .map(|&(i, j)| {
            let first = |seeds: &[Match]| {
                let seed = pair_seed(i, j, s.seed) ^ 0x6a09_e667_f3bc_c909;
                let (ki, kj) = (&features[i].keypoints, &features[j].keypoints);
                crate::two_view::estimate(cam, ki, cam, kj, seeds, &s.two_view, seed)
            };
            let (m, how) = match_pair(&image(i), &image(j), first, focal, &s.guided, &s.matching);
            ((i, j, m), how)
        })
        .collect();
    let guided = out.iter().filter(|o| o.1 == PairMatching::Guided).count();
    (out.into_iter().map(|o| o.0).collect(), guided)
}

/// How far beyond an image's nearest neighbours its pairs reach: two fixes' horizontal errors
/// differ by sqrt 2 sigma per axis, and the norm of that difference stays under 3.03 times
/// it 99 % of the time (Rayleigh); sigma the median horizontal one priors/gnss.csv states
/// (nothing when it states none).
fn widen_m(inputs: &Inputs) -> f64 {
    let stated = inputs.gnss.iter().filter_map(|g| g.stated_sigma_m());
    crate::stages::gnss_accuracy::median_sigma(stated)
        .map_or(0.0, |[h, _]| 3.03 * std::f64::consts::SQRT_2 * h)
}
