//! What the sparse model says about each reference image: its source images and its depth
//! range.
//!
//! Sources are ranked by the sparse points they share, each weighted by its triangulation
//! angle θ with the piecewise Gaussian of MVSNet's view selection (Yao et al. 2018: peak at
//! θ0 = 5°, σ 1° below and 10° above), points under the minimum angle not counted: a source
//! that sees much of the same surface at a useful baseline ranks first.

use geometry::{ImageId, Reconstruction};
use glam::DVec3;
use std::collections::BTreeMap;

/// One reference image's neighbourhood.
#[derive(Debug, Clone, PartialEq)]
pub struct Neighbourhood {
    /// Source views (indices into the view list), best first.
    pub sources: Vec<usize>,
    /// Depth range (m along the optical axis) for the random initialisation; None when the
    /// image observes no sparse point in front of it.
    pub depth_range: Option<(f64, f64)>,
}

fn angle_weight(theta_deg: f64) -> f64 {
    let (theta0, sigma) = if theta_deg <= 5.0 {
        (5.0, 1.0)
    } else {
        (5.0, 10.0)
    };
    (-(theta_deg - theta0).powi(2) / (2.0 * sigma * sigma)).exp()
}

/// Neighbourhoods of `ids` (the views, in this order) from `model`'s tracks.
pub fn neighbourhoods(
    model: &Reconstruction,
    ids: &[ImageId],
    max_sources: usize,
    min_angle_deg: f64,
    depth_quantile: f64,
    depth_margin: f64,
) -> Vec<Neighbourhood> {
    let index: BTreeMap<ImageId, usize> = ids.iter().enumerate().map(|(k, id)| (*id, k)).collect();
    let centers: Vec<DVec3> = ids
        .iter()
        .map(|id| model.images[id].cam_from_world.camera_center())
        .collect();
    let n = ids.len();
    let mut score = vec![BTreeMap::<usize, f64>::new(); n];
    let mut depths = vec![Vec::<f64>::new(); n];
    for p in model.points3d.values() {
        let seen: Vec<usize> = p
            .track
            .iter()
            .filter_map(|t| index.get(&t.image_id).copied())
            .collect();
        for &i in &seen {
            let z = model.images[&ids[i]]
                .cam_from_world
                .transform_point(p.xyz)
                .z;
            if z > 0.0 {
                depths[i].push(z);
            }
            let ri = (p.xyz - centers[i]).normalize();
            for &j in &seen {
                if j == i {
                    continue;
                }
                let rj = (p.xyz - centers[j]).normalize();
                let theta = ri.dot(rj).clamp(-1.0, 1.0).acos().to_degrees();
                if theta >= min_angle_deg {
                    *score[i].entry(j).or_insert(0.0) += angle_weight(theta);
                }
            }
        }
    }
    (0..n)
        .map(|i| {
            let mut ranked: Vec<(usize, f64)> = score[i].iter().map(|(j, s)| (*j, *s)).collect();
            // Best first; ties to the lower index, so the order never depends on the map.
            ranked.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            let sources = ranked.iter().take(max_sources).map(|r| r.0).collect();
            let d = &mut depths[i];
            d.sort_by(f64::total_cmp);
            let depth_range = (!d.is_empty()).then(|| {
                let q = |f: f64| d[((d.len() - 1) as f64 * f).round() as usize];
                let (lo, hi) = (q(depth_quantile), q(1.0 - depth_quantile));
                let pad = (hi - lo).max(0.05 * hi) * depth_margin;
                ((lo - pad).max(0.01 * lo), hi + pad)
            });
            Neighbourhood {
                sources,
                depth_range,
            }
        })
        .collect()
}

/// Each view's neighbours made symmetric (its sources and the views it is a source of), in
/// index order: the fusion checks agreement both ways.
pub fn symmetric(neighbourhoods: &[Neighbourhood]) -> Vec<Vec<usize>> {
    let mut out = vec![Vec::new(); neighbourhoods.len()];
    for (i, nb) in neighbourhoods.iter().enumerate() {
        for &j in &nb.sources {
            out[i].push(j);
            out[j].push(i);
        }
    }
    for v in &mut out {
        v.sort_unstable();
        v.dedup();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_angle_weight_peaks_at_five_degrees() {
        assert_eq!(angle_weight(5.0), 1.0);
        assert!(angle_weight(1.0) < 1e-3);
        assert!(angle_weight(15.0) > 0.5 && angle_weight(15.0) < 0.7);
    }
}
