//! Stage 6: the short tracks extended into the images that should see them (`crate::extend`),
//! then least-squares refinement of every mapped track's observations (`crate::refine`), on
//! the images kept in memory by the extraction, else read again from disk. Proposals the
//! refinement does not confirm leave the tracks and the feature sets. The detected observations
//! its wide pass could not fit are named for the final adjustment, which keeps them for the
//! cameras but not for the points (`Settings::points_from_fitted_observations`).

use super::extraction::{Extracted, load_gray};
use crate::extend::{Proposal, propose};
use crate::features::FeatureSet;
use crate::image::GrayImage;
use crate::mapper::Model;
use crate::refine::{RefineReport, refine_tracks};
use crate::settings::Settings;
use dataset::ImageFile;
use std::collections::BTreeSet;

/// What the stage did, and the detected observations of noise-limited tracks that the wide
/// pass could not fit, as (image, keypoint).
pub struct Refinement {
    pub report: RefineReport,
    pub unfitted_wide: BTreeSet<(usize, usize)>,
}

/// Refines the keypoints of `extracted` that the model's tracks use, in place, and adds the
/// confirmed proposals to both.
pub fn run(
    extracted: &mut Extracted,
    model: &mut Model,
    images: &[ImageFile],
    s: &Settings,
) -> Result<Option<Refinement>, String> {
    if !s.refine.enabled {
        return Ok(None);
    }
    let first_proposal: Vec<usize> = extracted.features.iter().map(|f| f.len()).collect();
    let proposals = propose(model, &extracted.features, &s.extend);
    append(&mut extracted.features, model, &proposals);
    let mut keypoints: Vec<Vec<crate::features::Keypoint>> = extracted
        .features
        .iter_mut()
        .map(|f| std::mem::take(&mut f.keypoints))
        .collect();
    let tracks: Vec<Vec<(usize, usize)>> = model.points.iter().map(|m| m.track.clone()).collect();
    let kept = &extracted.kept;
    let refined = refine_tracks(
        &mut keypoints,
        &tracks,
        &first_proposal,
        &|i| match &kept[i] {
            Some((w, h, data)) => Ok(GrayImage::from_u8(*w, *h, data)),
            None => {
                let g = load_gray(&images[i].path)?;
                Ok(GrayImage::from_u8(g.width, g.height, &g.to_u8()))
            }
        },
        &s.refine,
    )?;
    for (f, k) in extracted.features.iter_mut().zip(keypoints) {
        f.keypoints = k;
    }
    let confirmed: BTreeSet<(usize, usize)> = refined.confirmed.into_iter().collect();
    let mut report = refined.report;
    report.refuted_points = drop_refuted(model, &first_proposal, &confirmed, &s.extend);
    keep_confirmed(&mut extracted.features, model, &first_proposal, &confirmed);
    // Detected keypoints keep their indices: only proposals were renumbered.
    Ok(Some(Refinement {
        report,
        unfitted_wide: refined.unfitted_wide.into_iter().collect(),
    }))
}

/// Each proposal as a new keypoint of its image (with the descriptor of its track's first
/// observation, so that the feature set stays whole) and an observation of its track.
fn append(features: &mut [FeatureSet], model: &mut Model, proposals: &[Proposal]) {
    for p in proposals {
        let track = &mut model.points[p.track].track;
        let &(ri, rk) = track.first().expect("a mapped track has observations");
        let d = features[ri].descriptor_len;
        let float = features[ri].float_descriptors.get(rk * d..(rk + 1) * d);
        let float = float.map(<[f32]>::to_vec).unwrap_or_default();
        let b = d / 8;
        let binary = features[ri].binary_descriptors.get(rk * b..(rk + 1) * b);
        let binary = binary.map(<[u8]>::to_vec).unwrap_or_default();
        let f = &mut features[p.image];
        track.push((p.image, f.keypoints.len()));
        f.keypoints.push(p.keypoint);
        f.float_descriptors.extend_from_slice(&float);
        f.binary_descriptors.extend_from_slice(&binary);
    }
}

/// Drops the points that `o.refuting_proposals` or more proposals found in none of the images
/// that should see them, or that confirm fewer of them than a true point would but with
/// probability `o.refuting_probability`, at the rate this run's proposals are confirmed: a true
/// point's patch is confirmed in most (four in five on uas-seed standard, three in five at
/// full resolution), a point off its surface, a mismatch along an epipolar line, in almost
/// none. Returns how many were dropped.
fn drop_refuted(
    model: &mut Model,
    first_proposal: &[usize],
    confirmed: &BTreeSet<(usize, usize)>,
    o: &crate::extend::ExtendOptions,
) -> usize {
    let proposals = |p: &crate::mapper::MapPoint| {
        let proposed = p.track.iter().filter(|(i, k)| *k >= first_proposal[*i]);
        let n = proposed.clone().count();
        (n, proposed.filter(|o| confirmed.contains(o)).count())
    };
    let (n_all, c_all) = model
        .points
        .iter()
        .map(proposals)
        .fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    // The rate includes the false points' proposals, so it errs low: towards keeping.
    let rate = c_all as f64 / n_all.max(1) as f64;
    let before = model.points.len();
    model.points.retain(|p| {
        let (n, c) = proposals(p);
        let none = o.refuting_proposals > 0 && n >= o.refuting_proposals && c == 0;
        let too_few = crate::extend::binomial_cdf(c, n, rate) < o.refuting_probability;
        !(none || too_few)
    });
    before - model.points.len()
}

/// Drops the proposals not in `confirmed` from the tracks and the feature sets, renumbering
/// the kept ones (the keypoints of image `i` from `first_proposal[i]` on are proposals).
fn keep_confirmed(
    features: &mut [FeatureSet],
    model: &mut Model,
    first_proposal: &[usize],
    confirmed: &BTreeSet<(usize, usize)>,
) {
    // New index of each kept proposal, per image.
    let mut renumbered: Vec<Vec<Option<usize>>> = Vec::with_capacity(features.len());
    for (i, f) in features.iter_mut().enumerate() {
        let first = first_proposal[i];
        let mut kept: Vec<u32> = (0..first as u32).collect();
        let map: Vec<Option<usize>> = (first..f.len())
            .map(|k| {
                confirmed.contains(&(i, k)).then(|| {
                    kept.push(k as u32);
                    kept.len() - 1
                })
            })
            .collect();
        if kept.len() < f.len() {
            *f = f.subset(&kept);
        }
        renumbered.push(map);
    }
    for p in &mut model.points {
        p.track.retain_mut(|(i, k)| {
            let first = first_proposal[*i];
            if *k < first {
                return true;
            }
            match renumbered[*i][*k - first] {
                Some(new) => {
                    *k = new;
                    true
                }
                None => false,
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::Keypoint;
    use crate::mapper::MapPoint;
    use glam::DVec3;

    fn set(xs: &[f32]) -> FeatureSet {
        FeatureSet {
            keypoints: xs
                .iter()
                .map(|&x| Keypoint {
                    x,
                    y: 0.0,
                    scale: 1.0,
                    orientation: 0.0,
                    response: 1.0,
                })
                .collect(),
            descriptor_len: 2,
            float_descriptors: xs.iter().flat_map(|&x| [x, -x]).collect(),
            binary_descriptors: Vec::new(),
        }
    }

    /// Unconfirmed proposals leave the tracks and the feature sets, the confirmed ones are
    /// renumbered with their descriptors, and a point refuted everywhere is dropped.
    #[test]
    fn only_confirmed_proposals_stay_and_refuted_points_go() {
        // Image 1 holds detections 0-1 and proposals 2-4 (x = 12, 13, 14).
        let mut features = vec![set(&[0.0]), set(&[10.0, 11.0, 12.0, 13.0, 14.0])];
        let point = |track: Vec<(usize, usize)>| MapPoint {
            xyz: DVec3::ZERO,
            track,
        };
        let mut model = Model {
            camera: geometry::Camera::pinhole_from_hfov(geometry::CameraId(1), 10, 10, 60.0),
            poses: Default::default(),
            points: vec![
                point(vec![(0, 0), (1, 0), (1, 2)]),
                point(vec![(0, 0), (1, 1), (1, 3), (1, 4)]),
            ],
            bundle_reports: Vec::new(),
        };
        let first = [1, 2];
        let confirmed: BTreeSet<(usize, usize)> = [(1, 4)].into();
        let o = crate::extend::ExtendOptions::default();
        // The first point's only proposal failed: one is not enough to refute it.
        assert_eq!(drop_refuted(&mut model, &first, &confirmed, &o), 0);
        keep_confirmed(&mut features, &mut model, &first, &confirmed);
        assert_eq!(model.points[0].track, [(0, 0), (1, 0)]);
        assert_eq!(model.points[1].track, [(0, 0), (1, 1), (1, 2)]);
        let xs: Vec<f32> = features[1].keypoints.iter().map(|k| k.x).collect();
        assert_eq!(xs, [10.0, 11.0, 14.0]);
        assert_eq!(
            features[1].float_descriptors,
            [10.0, -10.0, 11.0, -11.0, 14.0, -14.0]
        );
        // Two proposals, neither confirmed: the point goes.
        model.points.push(point(vec![(0, 0), (1, 3), (1, 4)]));
        let first = [1, 3];
        assert_eq!(drop_refuted(&mut model, &first, &BTreeSet::new(), &o), 1);
        assert_eq!(model.points.len(), 2);
    }

    /// A point confirmed in one of nine images that should see it goes, where the run's
    /// proposals are confirmed nine times in ten; one confirmed in seven of nine stays.
    #[test]
    fn points_confirmed_far_below_the_runs_rate_are_refuted() {
        let first = [1; 10];
        // Point j's proposal in image i is keypoint j + 1 there.
        let point = |j: usize| MapPoint {
            xyz: DVec3::ZERO,
            track: std::iter::once((0, 0))
                .chain((1..10).map(|i| (i, j + 1)))
                .collect(),
        };
        let mut confirmed = BTreeSet::new();
        for j in 0..8 {
            confirmed.extend((1..10).map(|i| (i, j + 1)));
        }
        confirmed.insert((4, 9));
        confirmed.extend((1..8).map(|i| (i, 10)));
        let mut model = Model {
            camera: geometry::Camera::pinhole_from_hfov(geometry::CameraId(1), 10, 10, 60.0),
            poses: Default::default(),
            points: (0..10).map(point).collect(),
            bundle_reports: Vec::new(),
        };
        let o = crate::extend::ExtendOptions::default();
        assert_eq!(drop_refuted(&mut model, &first, &confirmed, &o), 1);
        let kept: Vec<usize> = model.points.iter().map(|p| p.track[1].1 - 1).collect();
        assert_eq!(kept, [0, 1, 2, 3, 4, 5, 6, 7, 9]);
        // Without the test only a point confirmed nowhere would go.
        let mut model = Model {
            points: (0..10).map(point).collect(),
            ..model
        };
        let o = crate::extend::ExtendOptions {
            refuting_probability: 0.0,
            ..o
        };
        assert_eq!(drop_refuted(&mut model, &first, &confirmed, &o), 0);
    }
}
