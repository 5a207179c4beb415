//! Rigid and similarity transforms with named frames.
//!
//! A transform is named for what it does, `b_from_a` maps coordinates in frame `a` to frame `b`
//! (`cam_from_world`). Composition reads right to left:
//! `cam_from_world = cam_from_rig * rig_from_world`.
//!
//! Rotations are unit quaternions in Hamilton convention, as COLMAP stores them (`QW QX QY QZ`).

use glam::{DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};
use std::ops::Mul;

/// `p_b = rotation * p_a + translation`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rigid3 {
    pub rotation: DQuat,
    pub translation: DVec3,
}

impl Default for Rigid3 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Rigid3 {
    pub const IDENTITY: Rigid3 = Rigid3 {
        rotation: DQuat::IDENTITY,
        translation: DVec3::ZERO,
    };

    pub fn new(rotation: DQuat, translation: DVec3) -> Self {
        Rigid3 {
            rotation,
            translation,
        }
    }

    pub fn transform_point(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }

    pub fn transform_vector(&self, v: DVec3) -> DVec3 {
        self.rotation * v
    }

    pub fn inverse(&self) -> Rigid3 {
        let r = self.rotation.inverse();
        Rigid3 {
            rotation: r,
            translation: -(r * self.translation),
        }
    }

    pub fn rotation_matrix(&self) -> DMat3 {
        DMat3::from_quat(self.rotation)
    }

    /// For a `cam_from_world` pose: the camera centre in world coordinates.
    pub fn camera_center(&self) -> DVec3 {
        -(self.rotation.inverse() * self.translation)
    }

    /// The `cam_from_world` pose of a camera at `center_world` whose camera axes (x right,
    /// y down, z forward) are the columns of `world_from_cam_rotation`.
    pub fn cam_from_world_from_center(center_world: DVec3, world_from_cam_rotation: DQuat) -> Self {
        Rigid3 {
            rotation: world_from_cam_rotation,
            translation: center_world,
        }
        .inverse()
    }
}

impl Mul for Rigid3 {
    type Output = Rigid3;
    /// `c_from_a = c_from_b * b_from_a`.
    fn mul(self, b_from_a: Rigid3) -> Rigid3 {
        Rigid3 {
            rotation: self.rotation * b_from_a.rotation,
            translation: self.rotation * b_from_a.translation + self.translation,
        }
    }
}

/// `p_b = scale * rotation * p_a + translation`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sim3 {
    pub scale: f64,
    pub rotation: DQuat,
    pub translation: DVec3,
}

impl Default for Sim3 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Sim3 {
    pub const IDENTITY: Sim3 = Sim3 {
        scale: 1.0,
        rotation: DQuat::IDENTITY,
        translation: DVec3::ZERO,
    };

    pub fn new(scale: f64, rotation: DQuat, translation: DVec3) -> Self {
        Sim3 {
            scale,
            rotation,
            translation,
        }
    }

    pub fn transform_point(&self, p: DVec3) -> DVec3 {
        self.scale * (self.rotation * p) + self.translation
    }

    pub fn inverse(&self) -> Sim3 {
        let r = self.rotation.inverse();
        let s = 1.0 / self.scale;
        Sim3 {
            scale: s,
            rotation: r,
            translation: -(s * (r * self.translation)),
        }
    }

    /// Moves a camera pose with the scene: given `cam_from_a` and this `b_from_a`, returns
    /// `cam_from_b` (the camera centre maps through the similarity, the orientation rotates).
    pub fn transform_pose(&self, cam_from_a: &Rigid3) -> Rigid3 {
        let center_b = self.transform_point(cam_from_a.camera_center());
        let rotation = cam_from_a.rotation * self.rotation.inverse();
        Rigid3 {
            rotation,
            translation: -(rotation * center_b),
        }
    }

    /// Least-squares similarity `dst_from_src` with `dst ~ s R src + t` (Umeyama 1991), for
    /// three or more non-collinear correspondences. `None` for fewer points or a degenerate
    /// configuration.
    pub fn umeyama(src: &[DVec3], dst: &[DVec3]) -> Option<Sim3> {
        let n = src.len();
        if n < 3 || n != dst.len() {
            return None;
        }
        let inv_n = 1.0 / n as f64;
        let mean_src = src.iter().copied().sum::<DVec3>() * inv_n;
        let mean_dst = dst.iter().copied().sum::<DVec3>() * inv_n;
        let mut cov = nalgebra::Matrix3::<f64>::zeros();
        let mut var_src = 0.0;
        for (s, d) in src.iter().zip(dst) {
            let a = *s - mean_src;
            let b = *d - mean_dst;
            var_src += a.length_squared();
            cov += nalgebra::Vector3::new(b.x, b.y, b.z)
                * nalgebra::Vector3::new(a.x, a.y, a.z).transpose();
        }
        var_src *= inv_n;
        cov *= inv_n;
        if var_src <= 0.0 {
            return None;
        }
        let svd = cov.svd(true, true);
        let (u, vt) = (svd.u?, svd.v_t?);
        let mut sign = nalgebra::Matrix3::<f64>::identity();
        if (u.determinant() * vt.determinant()) < 0.0 {
            sign[(2, 2)] = -1.0;
        }
        let singular = svd.singular_values;
        // Rank < 2 (collinear points): the rotation about the line is undetermined.
        if singular[1] <= 1e-12 * singular[0].max(f64::MIN_POSITIVE) {
            return None;
        }
        let r = u * sign * vt;
        let trace_ds =
            singular[0] * sign[(0, 0)] + singular[1] * sign[(1, 1)] + singular[2] * sign[(2, 2)];
        let scale = trace_ds / var_src;
        let rot = DMat3::from_cols(
            DVec3::new(r[(0, 0)], r[(1, 0)], r[(2, 0)]),
            DVec3::new(r[(0, 1)], r[(1, 1)], r[(2, 1)]),
            DVec3::new(r[(0, 2)], r[(1, 2)], r[(2, 2)]),
        );
        let rotation = DQuat::from_mat3(&rot).normalize();
        let translation = mean_dst - scale * (rotation * mean_src);
        Some(Sim3 {
            scale,
            rotation,
            translation,
        })
    }
}

impl Mul for Sim3 {
    type Output = Sim3;
    /// `c_from_a = c_from_b * b_from_a`.
    fn mul(self, b_from_a: Sim3) -> Sim3 {
        Sim3 {
            scale: self.scale * b_from_a.scale,
            rotation: self.rotation * b_from_a.rotation,
            translation: self.scale * (self.rotation * b_from_a.translation) + self.translation,
        }
    }
}

/// Angle of the rotation `a^-1 b` in degrees: the rotation error between two orientations.
pub fn rotation_angle_deg(a: DQuat, b: DQuat) -> f64 {
    let d = (a.inverse() * b).normalize();
    (2.0 * d.w.abs().min(1.0).acos()).to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose() -> Rigid3 {
        Rigid3::new(
            DQuat::from_euler(glam::EulerRot::ZYX, 0.3, -0.2, 1.1),
            DVec3::new(1.0, -2.0, 3.0),
        )
    }

    #[test]
    fn inverse_and_composition() {
        let b_from_a = pose();
        let p = DVec3::new(0.4, 5.0, -1.0);
        let a = b_from_a
            .inverse()
            .transform_point(b_from_a.transform_point(p));
        assert!((a - p).length() < 1e-12);
        let c_from_b = Rigid3::new(DQuat::from_rotation_x(0.7), DVec3::new(0.0, 1.0, 0.0));
        let c_from_a = c_from_b * b_from_a;
        let direct = c_from_b.transform_point(b_from_a.transform_point(p));
        assert!((c_from_a.transform_point(p) - direct).length() < 1e-12);
    }

    #[test]
    fn camera_center_maps_to_origin() {
        let cam_from_world = pose();
        let c = cam_from_world.camera_center();
        assert!(cam_from_world.transform_point(c).length() < 1e-12);
    }

    #[test]
    fn umeyama_recovers_known_similarity() {
        let truth = Sim3::new(
            2.5,
            DQuat::from_euler(glam::EulerRot::XYZ, 0.1, 0.9, -0.4),
            DVec3::new(10.0, -3.0, 7.0),
        );
        let src: Vec<DVec3> = (0..20)
            .map(|i| {
                let t = i as f64;
                DVec3::new((t * 1.3).sin() * 4.0, (t * 0.7).cos() * 3.0, t * 0.2)
            })
            .collect();
        let dst: Vec<DVec3> = src.iter().map(|p| truth.transform_point(*p)).collect();
        let est = Sim3::umeyama(&src, &dst).unwrap();
        assert!((est.scale - truth.scale).abs() < 1e-12);
        assert!(rotation_angle_deg(est.rotation, truth.rotation) < 1e-9);
        assert!((est.translation - truth.translation).length() < 1e-10);
        let inv = est.inverse() * est;
        assert!((inv.transform_point(DVec3::ONE) - DVec3::ONE).length() < 1e-12);
    }

    #[test]
    fn umeyama_rejects_collinear_points() {
        let src: Vec<DVec3> = (0..5).map(|i| DVec3::X * i as f64).collect();
        assert!(Sim3::umeyama(&src, &src).is_none());
    }

    #[test]
    fn sim3_moves_poses_with_the_scene() {
        let world_from_a = Sim3::new(0.5, DQuat::from_rotation_z(0.3), DVec3::new(1.0, 2.0, 3.0));
        let cam_from_a = pose();
        let p_a = DVec3::new(3.0, -1.0, 8.0);
        let cam_from_world = world_from_a.transform_pose(&cam_from_a);
        // The same point seen in the same direction from the moved camera.
        let ray_a = cam_from_a.transform_point(p_a).normalize();
        let ray_w = cam_from_world
            .transform_point(world_from_a.transform_point(p_a))
            .normalize();
        assert!((ray_a - ray_w).length() < 1e-12);
    }
}
