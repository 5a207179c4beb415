//! The sparse cloud's signed error by track length, against the precision its own observations
//! allow: per point, the error ellipsoid of its triangulation from its observations with the
//! reconstruction's cameras held fixed, under the image noise its residuals show (the pooled
//! a-posteriori sigma), taken along the point's mean viewing ray (the depth, which for a surface
//! seen face on is its normal, the direction of the signed distance).
//!
//! Why: a cloud's std mixes how well the observations were measured with how many images see
//! each point and at what angles. A two-view point at a short baseline is several times less
//! precise than one seen in nine images, whatever the matcher; the bound says which part of the
//! std the observations and the flight explain and which part the method adds (mismatches,
//! observations biased together).

use crate::score::{Recon, distance_stats};
use geometry::{DMat3, DVec3, Sim3};
use rayon::prelude::*;
use serde::Serialize;

/// Track-length classes (fewest observations, most; `usize::MAX` open).
pub const TRACK_LENGTH_CLASSES: [(usize, usize); 5] =
    [(2, 2), (3, 3), (4, 5), (6, 8), (9, usize::MAX)];

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TrackLengthClass {
    pub min_views: usize,
    /// `None`: no upper bound.
    pub max_views: Option<usize>,
    pub points: usize,
    /// Std of the class's signed distances to the true surface (m).
    pub std_m: f64,
    /// RMS of the class's predicted depth sigma (m).
    pub predicted_std_m: f64,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SparsePrecision {
    /// Image noise per axis from the residuals of every track, sum of r^2 over sum of (2n - 3)
    /// (px; each point's three coordinates take their degrees of freedom).
    pub sigma_px: f64,
    /// RMS over the cloud of each point's predicted depth sigma (m): the std an unbiased method
    /// with these observations' precision and these tracks would reach.
    pub predicted_std_m: f64,
    pub classes: Vec<TrackLengthClass>,
}

/// One point's observation geometry: its views' Jacobians and residuals.
struct PointGeometry {
    views: usize,
    /// Sum of the squared reprojection residuals (px^2).
    residual_sq: f64,
    /// J^T J of its projections with respect to its position (px^2 / m^2, the model's frame).
    normal: DMat3,
    /// Mean unit ray from the cameras to the point.
    ray: DVec3,
}

/// The precision table of `recon`'s points, whose signed distances (in the scoring frame
/// `frame`, in the order of `recon.model.points3d`) are `signed_m`; `None` without points of
/// two or more views.
pub fn sparse_precision(recon: &Recon, signed_m: &[f64], frame: &Sim3) -> Option<SparsePrecision> {
    let points: Vec<_> = recon.model.points3d.values().collect();
    if points.len() != signed_m.len() {
        return None;
    }
    let geometry: Vec<Option<PointGeometry>> = points
        .par_iter()
        .map(|p| point_geometry(recon, p))
        .collect();
    let (sum_sq, dof) = geometry.iter().flatten().fold((0.0, 0usize), |(s, n), g| {
        (s + g.residual_sq, n + 2 * g.views - 3)
    });
    if dof == 0 {
        return None;
    }
    let sigma_px = (sum_sq / dof as f64).sqrt();
    // Depth sigma per point in the scoring frame: the model's metres times the frame's scale.
    let predicted: Vec<Option<f64>> = geometry
        .iter()
        .map(|g| {
            let g = g.as_ref()?;
            let det = g.normal.determinant();
            (det.is_finite() && det > 0.0).then(|| {
                let var = g.ray.dot(g.normal.inverse() * g.ray);
                sigma_px * var.max(0.0).sqrt() * frame.scale
            })
        })
        .collect();
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
    let mut all = Vec::new();
    let classes = TRACK_LENGTH_CLASSES
        .iter()
        .map(|&(lo, hi)| {
            let (mut d, mut s) = (Vec::new(), Vec::new());
            for ((g, p), &dist) in geometry.iter().zip(&predicted).zip(signed_m) {
                if let (Some(g), Some(p)) = (g, p)
                    && (lo..=hi).contains(&g.views)
                    && dist.is_finite()
                {
                    d.push(dist);
                    s.push(*p);
                }
            }
            all.extend_from_slice(&s);
            TrackLengthClass {
                min_views: lo,
                max_views: (hi != usize::MAX).then_some(hi),
                points: d.len(),
                std_m: distance_stats(&d).map_or(0.0, |s| s.std_m),
                predicted_std_m: rms(&s),
            }
        })
        .collect();
    Some(SparsePrecision {
        sigma_px,
        predicted_std_m: rms(&all),
        classes,
    })
}

/// The observation geometry of `p` with the reconstruction's cameras; `None` with fewer than
/// two usable observations.
fn point_geometry(recon: &Recon, p: &geometry::Point3D) -> Option<PointGeometry> {
    let (mut normal, mut ray, mut residual_sq, mut views) = (DMat3::ZERO, DVec3::ZERO, 0.0, 0);
    for t in &p.track {
        let Some(im) = recon.model.images.get(&t.image_id) else {
            continue;
        };
        let (Some(cam), Some(obs)) = (
            recon.model.cameras.get(&im.camera_id),
            im.points2d.get(t.point2d_idx as usize),
        ) else {
            continue;
        };
        let Some(pr) = cam.project_with_jacobians(im.cam_from_world.transform_point(p.xyz)) else {
            continue;
        };
        let centre = im.cam_from_world.camera_center();
        let depth = (p.xyz - centre).length();
        // d(pixel)/d(world point): the camera frame's rows through the rotation.
        let world_from_cam = im.cam_from_world.rotation.inverse();
        for row in pr.d_xy_d_point {
            let row = world_from_cam * row;
            normal += outer(row, row);
        }
        residual_sq += (pr.xy - obs.xy).length_squared();
        ray += (p.xyz - centre) / depth;
        views += 1;
    }
    (views >= 2).then(|| PointGeometry {
        views,
        residual_sq,
        normal,
        ray: ray.normalize_or_zero(),
    })
}

fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::{
        Camera, CameraId, CameraModel, DQuat, DVec2, Image, ImageId, Point2D, Point3D, Point3DId,
        Reconstruction, Rigid3, TrackElement,
    };

    /// Cameras looking down +z from x = each of `xs` (m), f = 1000 px, and points at depth 10 m
    /// below x = 0 whose observations sit `offset_px` below their projections.
    fn recon(xs: &[f64], tracks: &[&[usize]], offset_px: f64) -> Recon {
        let camera = Camera::new(
            CameraId(1),
            CameraModel::Pinhole,
            2000,
            2000,
            vec![1000.0, 1000.0, 1000.0, 1000.0],
        )
        .unwrap();
        let mut model = Reconstruction {
            cameras: [(CameraId(1), camera.clone())].into(),
            images: Default::default(),
            points3d: Default::default(),
        };
        for (i, &x) in xs.iter().enumerate() {
            let id = ImageId(i as u32 + 1);
            let pose = Rigid3::new(DQuat::IDENTITY, DVec3::new(-x, 0.0, 0.0));
            model.images.insert(
                id,
                Image {
                    id,
                    camera_id: CameraId(1),
                    name: format!("{i}.png"),
                    cam_from_world: pose,
                    points2d: Vec::new(),
                },
            );
        }
        for (pi, views) in tracks.iter().enumerate() {
            let xyz = DVec3::new(0.0, pi as f64, 10.0);
            let pid = Point3DId(pi as u64 + 1);
            let mut track = Vec::new();
            for &v in views.iter() {
                let im = model.images.get_mut(&ImageId(v as u32 + 1)).unwrap();
                let xy = camera
                    .img_from_cam(im.cam_from_world.transform_point(xyz))
                    .unwrap();
                track.push(TrackElement {
                    image_id: im.id,
                    point2d_idx: im.points2d.len() as u32,
                });
                im.points2d.push(Point2D {
                    xy: xy + DVec2::new(0.0, offset_px),
                    point3d_id: Some(pid),
                });
            }
            model.points3d.insert(
                pid,
                Point3D {
                    xyz,
                    color: [0; 3],
                    error: -1.0,
                    track,
                },
            );
        }
        Recon {
            model,
            dense: None,
            georegistered: true,
            run: None,
        }
    }

    /// Two views 2 m apart at 10 m: depth sigma sqrt(2) sigma Z^2 / (f B), sigma from the
    /// residuals (two of 0.5 px over one degree of freedom), times the frame's scale.
    #[test]
    fn a_two_view_point_allows_the_stereo_depth_precision() {
        let r = recon(&[-1.0, 1.0], &[&[0, 1]], 0.5);
        let p = sparse_precision(&r, &[0.03], &Sim3::IDENTITY).unwrap();
        let sigma = (0.5f64 * 0.5 * 2.0).sqrt();
        assert!((p.sigma_px - sigma).abs() < 1e-6, "{}", p.sigma_px);
        let expected = 2f64.sqrt() * sigma * 100.0 / (1000.0 * 2.0);
        assert!(
            (p.predicted_std_m - expected).abs() < 1e-3 * expected,
            "{p:?}"
        );
        assert_eq!(p.classes[0].points, 1);
        let scaled = Sim3::new(2.0, DQuat::IDENTITY, DVec3::ZERO);
        let q = sparse_precision(&r, &[0.03], &scaled).unwrap();
        assert!((q.predicted_std_m - 2.0 * expected).abs() < 1e-3 * expected);
    }

    /// More views on a wider baseline allow a smaller depth error, and each point falls in the
    /// class of its track length with its own signed distances' std.
    #[test]
    fn longer_tracks_are_classed_apart_and_allow_less() {
        let xs = [-2.0, -1.0, 0.0, 1.0, 2.0, -0.5, 0.5, 1.5, -1.5];
        let r = recon(&xs, &[&[5, 6], &[5, 6], &[0, 1, 2, 3, 4, 5, 6, 7, 8]], 0.3);
        let p = sparse_precision(&r, &[0.1, -0.1, 0.0], &Sim3::IDENTITY).unwrap();
        let two = &p.classes[0];
        let nine = &p.classes[4];
        assert_eq!((two.points, nine.points), (2, 1));
        assert!((two.std_m - 0.1).abs() < 1e-12);
        assert_eq!(nine.std_m, 0.0);
        assert!(nine.predicted_std_m < two.predicted_std_m / 5.0, "{p:?}");
        // Distances that do not match the points in number are not paired with them.
        assert!(sparse_precision(&r, &[0.0], &Sim3::IDENTITY).is_none());
    }
}
