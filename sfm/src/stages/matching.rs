//! Stage 3: which pairs to match (the nearest by GNSS prior when every image has one, else
//! all) and their descriptor matches.

use crate::features::FeatureSet;
use crate::matching::{Match, PairSelection, match_pairs, select_pairs};
use crate::settings::Settings;
use dataset::Inputs;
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
    let matches = match_pairs(features, &pairs, &s.matching);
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
    };
    (matches, report)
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
