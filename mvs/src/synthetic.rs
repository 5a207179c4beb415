//! Small scenes with exact depth for the stereo's tests and benchmarks: pinhole views of a
//! textured plane and a textured sphere, ray-cast with 4 x 4 samples per pixel, the texture a
//! sum of sines in world coordinates (no preferred direction, content at every scale from a
//! pixel to a few).

use crate::lens::{self, Lens};
use crate::view::{LevelImage, ViewGeometry};
use geometry::{Camera, CameraId, CameraModel, DQuat, DVec3, Rigid3};

/// A surface: the plane `n . X = c` or a sphere.
#[derive(Debug, Clone, Copy)]
pub enum Surface {
    Plane { normal: DVec3, offset: f64 },
    Sphere { center: DVec3, radius: f64 },
}

impl Surface {
    /// The nearest hit along `origin + t dir`, t > 0.
    pub fn hit(&self, origin: DVec3, dir: DVec3) -> Option<f64> {
        match *self {
            Surface::Plane { normal, offset } => {
                let den = normal.dot(dir);
                if den.abs() < 1e-12 {
                    return None;
                }
                let t = (offset - normal.dot(origin)) / den;
                (t > 0.0).then_some(t)
            }
            Surface::Sphere { center, radius } => {
                let oc = origin - center;
                let b = oc.dot(dir);
                let c = oc.length_squared() - radius * radius;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let t = -b - disc.sqrt();
                (t > 0.0).then_some(t)
            }
        }
    }
}

/// Grey texture in [0.1, 0.9] at a world point.
pub fn texture(p: DVec3) -> f64 {
    let waves: [(f64, f64, f64, f64); 8] = [
        (1.0, 0.3, 0.2, 9.0),
        (-0.4, 1.0, 0.7, 13.0),
        (0.8, -0.9, 0.1, 21.0),
        (0.2, 0.5, -1.0, 31.0),
        (-1.0, -0.2, 0.6, 43.0),
        (0.6, 0.6, 0.6, 57.0),
        (0.1, -1.0, 0.3, 71.0),
        (-0.7, 0.4, -0.4, 5.0),
    ];
    let mut s = 0.0;
    for (k, (a, b, c, f)) in waves.iter().enumerate() {
        let d = DVec3::new(*a, *b, *c).normalize();
        s += (f * d.dot(p) + k as f64).sin();
    }
    0.5 + 0.4 * (s / 8.0f64.sqrt()).tanh()
}

/// A pinhole camera of `width x height` px with focal `f` px.
pub fn pinhole(width: u64, height: u64, f: f64) -> Camera {
    Camera::new(
        CameraId(1),
        CameraModel::Pinhole,
        width,
        height,
        vec![f, f, width as f64 / 2.0, height as f64 / 2.0],
    )
    .expect("valid camera")
}

/// A camera at `center` looking at `target` (image x along world x where it can).
pub fn look_at(center: DVec3, target: DVec3) -> Rigid3 {
    let z = (target - center).normalize();
    let up = if z.cross(DVec3::X).length() > 1e-6 {
        DVec3::X
    } else {
        DVec3::Y
    };
    let y = z.cross(up).normalize();
    let x = y.cross(z);
    let world_from_cam = glam::DMat3::from_cols(x, y, z);
    Rigid3::cam_from_world_from_center(center, DQuat::from_mat3(&world_from_cam))
}

/// Renders `surfaces` (nearest hit wins; a ray that hits nothing sees a flat 0.5) and returns
/// the image and the true depth (0 where nothing is hit).
pub fn render(camera: &Camera, pose: &Rigid3, surfaces: &[Surface]) -> (LevelImage, Vec<f32>) {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let world_from_cam = pose.inverse();
    let center = pose.camera_center();
    let cast = |x: f64, y: f64| -> (f64, f64) {
        let uv = camera
            .cam_from_img(glam::DVec2::new(x, y))
            .expect("pinhole");
        let ray_cam = DVec3::new(uv.x, uv.y, 1.0);
        let dir = world_from_cam.transform_vector(ray_cam).normalize();
        let hit = surfaces
            .iter()
            .filter_map(|s| s.hit(center, dir))
            .fold(f64::INFINITY, f64::min);
        if hit.is_finite() {
            let p = center + dir * hit;
            (texture(p), pose.transform_point(p).z)
        } else {
            (0.5, 0.0)
        }
    };
    let mut grey = Vec::with_capacity(w * h);
    let mut depth = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let mut g = 0.0;
            for sy in 0..4 {
                for sx in 0..4 {
                    g += cast(
                        x as f64 + (sx as f64 + 0.5) / 4.0,
                        y as f64 + (sy as f64 + 0.5) / 4.0,
                    )
                    .0;
                }
            }
            grey.push((g / 16.0) as f32);
            depth.push(cast(x as f64 + 0.5, y as f64 + 0.5).1 as f32);
        }
    }
    let rgb = grey
        .iter()
        .map(|g| [(g * 255.0).round() as u8; 3])
        .collect();
    (
        LevelImage {
            width: w,
            height: h,
            grey,
            rgb,
        },
        depth,
    )
}

/// A view's geometry for `camera` at `pose`.
pub fn view(index: usize, camera: &Camera, pose: Rigid3) -> ViewGeometry {
    ViewGeometry {
        index,
        name: format!("{index:03}.png"),
        camera_index: 0,
        lens: Lens::new(camera),
        camera: camera.clone(),
        cam_from_world: pose,
        width: camera.width as usize,
        height: camera.height as usize,
    }
}

/// The ray table of `camera` (re-exported for the tests).
pub fn rays(camera: &Camera) -> Vec<[f32; 2]> {
    lens::ray_table(camera)
}
