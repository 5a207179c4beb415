//! The camera model evaluated exactly inside the stereo's inner loop, in f32.
//!
//! Images are never undistorted: the reference's pixels are lifted once to undistorted rays
//! through `geometry::Camera::cam_from_img` (Newton, exact), and points are projected into the
//! source images through the same Brown–Conrady model as `geometry::Camera::distort`, re-written
//! here in f32 because it runs for every window sample of every hypothesis. Undistorting
//! (COLMAP's `image_undistorter`) would resample every image once more and blur it; this way the
//! only resampling is the one bilinear lookup of the photo-consistency itself.

use geometry::Camera;

/// One camera at one level, ready for the inner loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lens {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    /// `[k1, k2, p1, p2, k3, k4, k5, k6]`.
    k: [f32; 8],
    distorted: bool,
    /// Squared radius (normalised, undistorted) beyond which a point is not projected: a
    /// little past the image's corners, so a barrel lens' fold is never reached.
    max_r2: f32,
}

impl Lens {
    /// `camera` (already at this level: see `Camera::scaled`).
    pub fn new(camera: &Camera) -> Lens {
        let (fx, fy) = camera.focal();
        let c = camera.principal_point();
        let k = camera.distortion_coefficients().map(|v| v as f32);
        let mut max_r2 = 0.0f64;
        let (w, h) = (camera.width as f64, camera.height as f64);
        for (x, y) in [
            (0.0, 0.0),
            (w, 0.0),
            (0.0, h),
            (w, h),
            (w / 2.0, 0.0),
            (0.0, h / 2.0),
        ] {
            let uv = camera
                .cam_from_img(glam::DVec2::new(x, y))
                .unwrap_or_else(|_| camera.normalized_from_pixel(glam::DVec2::new(x, y)));
            max_r2 = max_r2.max(uv.length_squared());
        }
        Lens {
            fx: fx as f32,
            fy: fy as f32,
            cx: c.x as f32,
            cy: c.y as f32,
            k,
            distorted: camera.model.has_distortion(),
            max_r2: (max_r2 * 1.44) as f32,
        }
    }

    /// Whether the model has distortion terms (the sample loop has a branch-free path for
    /// the ones without).
    pub fn is_distorted(&self) -> bool {
        self.distorted
    }

    /// Whether the model has the rational terms k4-k6 (FULL_OPENCV's denominator).
    pub fn is_rational(&self) -> bool {
        self.k[5..].iter().any(|&k| k != 0.0)
    }

    /// [`Lens::pixel`] of a distorted lens without a branch: NaN past the valid radius.
    /// `RATIONAL = false` drops the denominator, which is then 1 (see [`Lens::is_rational`]):
    /// the same result without the division.
    #[inline(always)]
    pub fn pixel_distorted_or_nan<const RATIONAL: bool>(&self, u: f32, v: f32) -> (f32, f32) {
        let r2 = u * u + v * v;
        let [k1, k2, p1, p2, k3, k4, k5, k6] = self.k;
        let r4 = r2 * r2;
        let r6 = r4 * r2;
        let numerator = 1.0 + k1 * r2 + k2 * r4 + k3 * r6;
        let radial = if RATIONAL {
            numerator / (1.0 + k4 * r2 + k5 * r4 + k6 * r6)
        } else {
            numerator
        };
        let radial = if r2 > self.max_r2 { f32::NAN } else { radial };
        let ud = u * radial + 2.0 * p1 * u * v + p2 * (r2 + 2.0 * u * u);
        let vd = v * radial + 2.0 * p2 * u * v + p1 * (r2 + 2.0 * v * v);
        (self.fx * ud + self.cx, self.fy * vd + self.cy)
    }

    /// Normalised undistorted coordinates to pixels (corner-based: the first pixel's centre is
    /// (0.5, 0.5)); None past the lens' valid radius.
    #[inline(always)]
    pub fn pixel(&self, u: f32, v: f32) -> Option<(f32, f32)> {
        if !self.distorted {
            return Some((self.fx * u + self.cx, self.fy * v + self.cy));
        }
        let r2 = u * u + v * v;
        if r2 > self.max_r2 {
            return None;
        }
        let [k1, k2, p1, p2, k3, k4, k5, k6] = self.k;
        let r4 = r2 * r2;
        let r6 = r4 * r2;
        let radial = (1.0 + k1 * r2 + k2 * r4 + k3 * r6) / (1.0 + k4 * r2 + k5 * r4 + k6 * r6);
        let ud = u * radial + 2.0 * p1 * u * v + p2 * (r2 + 2.0 * u * u);
        let vd = v * radial + 2.0 * p2 * u * v + p1 * (r2 + 2.0 * v * v);
        Some((self.fx * ud + self.cx, self.fy * vd + self.cy))
    }
}

/// The undistorted normalised coordinates `(u, v)` of every pixel centre of `camera`, row by
/// row: the ray through pixel `(x, y)` is `(u, v, 1)` and a point on it at depth `z` is
/// `z * (u, v, 1)`. NaN where the model cannot be inverted (outside its valid domain).
pub fn ray_table(camera: &Camera) -> Vec<[f32; 2]> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let xy = glam::DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
            out.push(match camera.cam_from_img(xy) {
                Ok(uv) => [uv.x as f32, uv.y as f32],
                Err(_) => [f32::NAN, f32::NAN],
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::{CameraId, CameraModel};

    #[test]
    fn the_f32_model_projects_as_geometry_does() {
        let cams = [
            Camera::new(
                CameraId(1),
                CameraModel::Pinhole,
                640,
                480,
                vec![500.0, 510.0, 321.0, 239.0],
            )
            .unwrap(),
            Camera::new(
                CameraId(1),
                CameraModel::Radial,
                640,
                480,
                vec![500.0, 320.0, 240.0, -0.1, 0.02],
            )
            .unwrap(),
            Camera::new(
                CameraId(1),
                CameraModel::OpenCv,
                640,
                480,
                vec![500.0, 505.0, 318.0, 242.0, -0.08, 0.01, 0.001, -0.0005],
            )
            .unwrap(),
        ];
        for c in &cams {
            let lens = Lens::new(c);
            for &(u, v) in &[(0.0, 0.0), (0.3, -0.2), (-0.5, 0.4), (0.6, 0.45)] {
                let want = c.img_from_cam(glam::DVec3::new(u, v, 1.0)).unwrap();
                let (x, y) = lens.pixel(u as f32, v as f32).unwrap();
                assert!(
                    (x as f64 - want.x).abs() < 1e-3 && (y as f64 - want.y).abs() < 1e-3,
                    "{:?}",
                    c.model
                );
            }
            // The ray table inverts it.
            let rays = ray_table(c);
            let [u, v] = rays[100 * 640 + 50];
            let (x, y) = lens.pixel(u, v).unwrap();
            assert!(
                (x - 50.5).abs() < 1e-3 && (y - 100.5).abs() < 1e-3,
                "{:?}",
                c.model
            );
        }
    }
}
