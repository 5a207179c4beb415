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
            max_distance_m: 0.0,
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
    };
    (matches, report)
}
