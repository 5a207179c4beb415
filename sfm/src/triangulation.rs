//! Multi-view triangulation: the linear (DLT) point from two or more posed views, accepted when
//! it lies in front of every camera, the largest ray angle reaches a minimum (a point seen
//! along nearly parallel rays has no depth) and every reprojection is within a bound.

use geometry::{Camera, Rigid3};
use glam::{DVec2, DVec3};

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TriangulationOptions {
    /// Largest angle between any two rays must reach this (deg; COLMAP: 1.5).
    pub min_angle_deg: f64,
    /// Every observation must reproject within this (px; COLMAP: 4).
    pub max_reprojection_px: f64,
}

impl Default for TriangulationOptions {
    fn default() -> Self {
        TriangulationOptions {
            min_angle_deg: 1.5,
            max_reprojection_px: 4.0,
        }
    }
}

/// One observation: camera intrinsics, pose and the observed pixel.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    pub camera: &'a Camera,
    pub cam_from_world: &'a Rigid3,
    pub xy: DVec2,
}

/// Why a point was not triangulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    TooFewViews,
    Degenerate,
    BehindCamera,
    SmallAngle,
    LargeReprojection,
}

/// The DLT point of the views (normalised image coordinates, one 2-row block per view, solved
/// by the smallest eigenvector of the 4 x 4 normal matrix).
pub fn triangulate_dlt(views: &[View]) -> Option<DVec3> {
    if views.len() < 2 {
        return None;
    }
    let mut ata = nalgebra::Matrix4::<f64>::zeros();
    for v in views {
        let n = v.camera.cam_from_img(v.xy).ok()?;
        let r = v.cam_from_world.rotation_matrix();
        let t = v.cam_from_world.translation;
        // Rows of P = [R | t].
        let p = |i: usize| nalgebra::RowVector4::new(r.row(i).x, r.row(i).y, r.row(i).z, t[i]);
        for row in [p(0) - p(2) * n.x, p(1) - p(2) * n.y] {
            // Each row normalised, so every view weighs the same.
            let norm = row.norm();
            if norm > 0.0 {
                let row = row / norm;
                ata += row.transpose() * row;
            }
        }
    }
    let eig = ata.symmetric_eigen();
    let (mut k, mut min) = (0, f64::INFINITY);
    for (i, e) in eig.eigenvalues.iter().enumerate() {
        if *e < min {
            min = *e;
            k = i;
        }
    }
    let x = eig.eigenvectors.column(k);
    if x[3].abs() < 1e-12 {
        return None;
    }
    Some(DVec3::new(x[0] / x[3], x[1] / x[3], x[2] / x[3]))
}

/// Triangulates and checks a point.
pub fn triangulate(views: &[View], o: &TriangulationOptions) -> Result<DVec3, Rejection> {
    if views.len() < 2 {
        return Err(Rejection::TooFewViews);
    }
    let x = triangulate_dlt(views).ok_or(Rejection::Degenerate)?;
    let mut centres = Vec::with_capacity(views.len());
    for v in views {
        let pc = v.cam_from_world.transform_point(x);
        if pc.z <= 0.0 {
            return Err(Rejection::BehindCamera);
        }
        let Some(xy) = v.camera.img_from_cam(pc) else {
            return Err(Rejection::BehindCamera);
        };
        if (xy - v.xy).length() > o.max_reprojection_px {
            return Err(Rejection::LargeReprojection);
        }
        centres.push(v.cam_from_world.camera_center());
    }
    if max_ray_angle_deg(x, &centres) < o.min_angle_deg {
        return Err(Rejection::SmallAngle);
    }
    Ok(x)
}

/// The largest angle (deg) between the rays from the camera centres `centres` to `x`: a
/// point's depth is only as good as this angle is large.
pub fn max_ray_angle_deg(x: DVec3, centres: &[DVec3]) -> f64 {
    let rays: Vec<DVec3> = centres.iter().map(|c| (x - *c).normalize()).collect();
    let mut max_angle = 0.0f64;
    for i in 0..rays.len() {
        for j in i + 1..rays.len() {
            max_angle = max_angle.max(rays[i].angle_between(rays[j]));
        }
    }
    max_angle.to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::{CameraId, CameraModel};
    use glam::DQuat;

    #[test]
    fn points_are_recovered_and_bad_ones_rejected() {
        let cam = Camera::new(
            CameraId(1),
            CameraModel::OpenCv,
            800,
            600,
            vec![700.0, 700.0, 400.0, 300.0, -0.05, 0.01, 0.001, -0.001],
        )
        .unwrap();
        let poses: Vec<Rigid3> = (0..4)
            .map(|k| {
                let c = DVec3::new(k as f64 * 1.5, 0.2 * k as f64, 0.0);
                Rigid3::cam_from_world_from_center(c, DQuat::from_rotation_y(-0.05 * k as f64))
            })
            .collect();
        let x = DVec3::new(2.0, 0.5, 12.0);
        let views: Vec<View> = poses
            .iter()
            .map(|p| View {
                camera: &cam,
                cam_from_world: p,
                xy: cam.img_from_cam(p.transform_point(x)).unwrap(),
            })
            .collect();
        let o = TriangulationOptions::default();
        let y = triangulate(&views, &o).unwrap();
        assert!((y - x).length() < 1e-9, "{y}");
        assert_eq!(triangulate(&views[..1], &o), Err(Rejection::TooFewViews));
        // A 10 px wrong observation.
        let mut bad = views.clone();
        bad[2].xy += DVec2::new(10.0, 0.0);
        assert_eq!(triangulate(&bad, &o), Err(Rejection::LargeReprojection));
        // Two views from (almost) the same place: no depth.
        let near = Rigid3::cam_from_world_from_center(DVec3::new(0.01, 0.0, 0.0), DQuat::IDENTITY);
        let v2 = [
            views[0],
            View {
                camera: &cam,
                cam_from_world: &near,
                xy: cam.img_from_cam(near.transform_point(x)).unwrap(),
            },
        ];
        assert_eq!(triangulate(&v2, &o), Err(Rejection::SmallAngle));
    }
}
