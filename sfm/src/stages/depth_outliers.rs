//! Points whose depth disagrees with their neighbours' in the images that see them. A mismatch
//! that passed the two-view geometry lies anywhere along its epipolar line, and in a two-view
//! track no reprojection error shows it: it lands tens of metres off the surface. Judged as
//! Photoscan's gradual selection and the MVS filters judge points: against the depths of the
//! points next to it in each image, on the scale the image's own residuals show.

use crate::bundle::Problem;
use crate::features::FeatureSet;
use crate::mapper::MapPoint;
use rayon::prelude::*;
use std::collections::BTreeMap;

/// Neighbours (in pixels) a point's depth is compared with in each image.
const NEIGHBOURS: usize = 8;

/// Log-depth scale below which an image's residuals are not trusted (0.1 % of the depth):
/// a flat, noise-free ground would otherwise call a millimetre an outlier.
const MIN_SCALE: f64 = 1e-3;

/// Per model point (`points[i]` is `p.points[i]`), whether it is a depth outlier: its log depth
/// lies outside the range of its `NEIGHBOURS` nearest points' (less the lowest and the
/// highest) by more than `fence_sigmas`
/// robust standard deviations (1.4826 MAD of that image's differences from the neighbours'
/// median) in more than half of the images that could judge it (those seeing more than
/// `NEIGHBOURS` points), or it is behind one of them. Outside the range, not off the median: a
/// roof corner with most of its neighbours on the ground is still within them.
pub fn depth_outliers(
    p: &Problem,
    points: &[MapPoint],
    features: &[FeatureSet],
    index: &BTreeMap<usize, usize>,
    fence_sigmas: f64,
) -> Vec<bool> {
    // Per problem image: (point, pixel, log depth) of what it sees.
    let mut seen: Vec<Vec<(usize, [f64; 2], f64)>> = vec![Vec::new(); p.poses.len()];
    let mut behind = vec![false; points.len()];
    for (pi, m) in points.iter().enumerate() {
        for &(i, k) in &m.track {
            let a = index[&i];
            let z = p.poses[a].transform_point(p.points[pi]).z;
            if z <= 0.0 {
                behind[pi] = true;
                continue;
            }
            let kp = &features[i].keypoints[k];
            seen[a].push((pi, [kp.x as f64, kp.y as f64], z.ln()));
        }
    }
    let votes: Vec<Vec<usize>> = seen
        .par_iter()
        .map(|obs| image_votes(obs, fence_sigmas))
        .collect();
    let mut count = vec![0usize; points.len()];
    for v in votes.iter().flatten() {
        count[*v] += 1;
    }
    let mut judges = vec![0usize; points.len()];
    for obs in seen.iter().filter(|obs| obs.len() > NEIGHBOURS) {
        obs.iter().for_each(|o| judges[o.0] += 1);
    }
    (0..points.len())
        .map(|pi| behind[pi] || (judges[pi] > 0 && 2 * count[pi] > judges[pi]))
        .collect()
}

/// The points of one image whose log depth is beyond the fence.
fn image_votes(obs: &[(usize, [f64; 2], f64)], fence_sigmas: f64) -> Vec<usize> {
    if obs.len() <= NEIGHBOURS {
        return Vec::new();
    }
    let xy: Vec<[f64; 2]> = obs.iter().map(|o| o.1).collect();
    let tree: kiddo::ImmutableKdTree<f64, 2> =
        kiddo::ImmutableKdTree::new_from_slice(&xy).expect("non-empty");
    let k = std::num::NonZero::new(NEIGHBOURS + 1).expect("k >= 1");
    // Per point: off the neighbours' median, and outside their range.
    let (off_median, outside): (Vec<f64>, Vec<f64>) = obs
        .iter()
        .enumerate()
        .map(|(j, o)| {
            let mut near: Vec<f64> = tree
                .query(&o.1)
                .nearest_n::<kiddo::SquaredEuclidean<f64>>(k)
                .execute()
                .into_iter()
                .filter(|nn| nn.item as usize != j)
                .map(|nn| obs[nn.item as usize].2)
                .collect();
            near.sort_by(f64::total_cmp);
            // The range less its extremes: one neighbour that is itself an outlier must not
            // stretch it.
            let (lo, hi) = (near[1], near[near.len() - 2]);
            (
                o.2 - median_sorted(&near),
                (lo - o.2).max(o.2 - hi).max(0.0),
            )
        })
        .unzip();
    let mut abs: Vec<f64> = off_median.iter().map(|r| r.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let scale = (1.4826 * median_sorted(&abs)).max(MIN_SCALE);
    outside
        .iter()
        .zip(obs)
        .filter(|(r, _)| **r > fence_sigmas * scale)
        .map(|(_, o)| o.0)
        .collect()
}

fn median_sorted(v: &[f64]) -> f64 {
    let n = v.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::Keypoint;
    use geometry::{DVec3, Rigid3};

    /// Points on a plane 40 m below two nadir cameras with a 3 x 3 m roof 3 m above it, one point
    /// moved 30 m along the first camera's ray (where a mismatch on the epipolar line puts it):
    /// only that one is flagged, the roof's edges and corners are not.
    #[test]
    fn a_point_off_its_neighbours_depth_is_flagged_and_the_plane_is_not() {
        let mut p = crate::bundle::synthetic_problem();
        let nadir = glam::DQuat::from_rotation_x(std::f64::consts::PI);
        p.poses = vec![
            Rigid3::cam_from_world_from_center(DVec3::new(0.0, 0.0, 40.0), nadir),
            Rigid3::cam_from_world_from_center(DVec3::new(8.0, 0.0, 40.0), nadir),
        ];
        let cam = p.cameras[0].clone();
        let mut points = Vec::new();
        let mut xyz = Vec::new();
        let mut features = vec![FeatureSet::default(), FeatureSet::default()];
        let mut s = 7u64;
        for gy in 0..20 {
            for gx in 0..20 {
                let roof = (12..15).contains(&gx) && (4..7).contains(&gy);
                let height = 0.1 * crate::bundle::lcg(&mut s) + if roof { 3.0 } else { 0.0 };
                let ground = DVec3::new(gx as f64 * 1.5 - 10.0, gy as f64 * 1.5 - 14.0, height);
                let x = if gx == 7 && gy == 9 {
                    // 30 m towards the first camera, along its ray.
                    let c = p.poses[0].camera_center();
                    ground + (c - ground).normalize() * 30.0
                } else {
                    ground
                };
                let mut track = Vec::new();
                for (a, f) in features.iter_mut().enumerate() {
                    // The observation of the true ground point (what was matched).
                    let q = cam
                        .img_from_cam(p.poses[a].transform_point(ground))
                        .unwrap();
                    track.push((a, f.keypoints.len()));
                    f.keypoints.push(Keypoint {
                        x: q.x as f32,
                        y: q.y as f32,
                        scale: 1.0,
                        orientation: 0.0,
                        response: 1.0,
                    });
                }
                points.push(MapPoint { xyz: x, track });
                xyz.push(x);
            }
        }
        p.points = xyz;
        let index: BTreeMap<usize, usize> = [(0, 0), (1, 1)].into_iter().collect();
        let out = depth_outliers(&p, &points, &features, &index, 5.0);
        let flagged: Vec<usize> = (0..out.len()).filter(|&i| out[i]).collect();
        assert_eq!(flagged, vec![9 * 20 + 7]);
    }
}
