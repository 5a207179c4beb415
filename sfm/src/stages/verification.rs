//! Stage 4: two-view geometry of every matched pair (E, F or H as COLMAP chooses), in
//! parallel, each pair's RANSAC seeded by the pair and the run's seed.

use super::matching::PairMatches;
use crate::features::FeatureSet;
use crate::settings::Settings;
use crate::two_view::{Configuration, TwoViewGeometry, estimate};
use geometry::Camera;
use rayon::prelude::*;

pub type PairGeometries = Vec<(usize, usize, TwoViewGeometry)>;

#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct VerificationReport {
    pub pairs_verified: usize,
    /// Pairs whose matches admit no geometry (degenerate).
    pub pairs_dropped: usize,
}

pub fn run(
    camera: &Camera,
    features: &[FeatureSet],
    matches: &PairMatches,
    s: &Settings,
) -> (PairGeometries, VerificationReport) {
    let geometries: PairGeometries = matches
        .par_iter()
        .map(|(i, j, m)| {
            let g = estimate(
                camera,
                &features[*i].keypoints,
                camera,
                &features[*j].keypoints,
                m,
                &s.two_view,
                super::matching::pair_seed(*i, *j, s.seed),
            );
            (*i, *j, g)
        })
        .collect();
    let verified = geometries
        .iter()
        .filter(|g| g.2.config != Configuration::Degenerate)
        .count();
    let report = VerificationReport {
        pairs_verified: verified,
        pairs_dropped: geometries.len() - verified,
    };
    (geometries, report)
}
