//! The camera model inside the stereo's inner loop, in f32.
//!
//! Images are never undistorted: the reference's pixels are lifted once to undistorted rays
//! through `geometry::Camera::cam_from_img` (Newton, exact), and points are projected into the
//! source images through the same Brown–Conrady model as `geometry::Camera::distort`, re-written
//! here in f32. Each window is projected through the model linearised at its centre
//! ([`Lens::linearised`]), which across a window is within hundredths of a pixel of the model.
//! Undistorting (COLMAP's `image_undistorter`) would resample every image once more and blur
//! it; this way the only resampling is the one bilinear lookup of the photo-consistency itself.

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
    /// Whether the rational terms k4-k6 (FULL_OPENCV's denominator) are non-zero.
    rational: bool,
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
            rational: k[5..].iter().any(|&k| k != 0.0),
            max_r2: (max_r2 * 1.44) as f32,
        }
    }

    /// The lens to first order about normalised undistorted `(u, v)`: its pixel `(x, y)` and
    /// Jacobian `[dx/du, dx/dv, dy/du, dy/dv]`; None past the valid radius. Across one
    /// matching window the second-order term is hundredths of a pixel (see the tests), and a
    /// sample then costs four multiply-adds instead of the model.
    #[inline(always)]
    pub fn linearised(&self, u: f32, v: f32) -> Option<((f32, f32), [f32; 4])> {
        if !self.distorted {
            return Some((
                (self.fx * u + self.cx, self.fy * v + self.cy),
                [self.fx, 0.0, 0.0, self.fy],
            ));
        }
        let r2 = u * u + v * v;
        if r2 > self.max_r2 {
            return None;
        }
        let [k1, k2, p1, p2, k3, k4, k5, k6] = self.k;
        let r4 = r2 * r2;
        let numerator = 1.0 + k1 * r2 + k2 * r4 + k3 * r4 * r2;
        // d(radial) / d(r^2); a lens without the rational terms skips their division.
        let dn = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4;
        let (radial, dr) = if self.rational {
            let denominator = 1.0 + k4 * r2 + k5 * r4 + k6 * r4 * r2;
            let dd = k4 + 2.0 * k5 * r2 + 3.0 * k6 * r4;
            let inv = 1.0 / denominator;
            (numerator * inv, (dn - numerator * inv * dd) * inv)
        } else {
            (numerator, dn)
        };
        let ud = u * radial + 2.0 * p1 * u * v + p2 * (r2 + 2.0 * u * u);
        let vd = v * radial + 2.0 * p2 * u * v + p1 * (r2 + 2.0 * v * v);
        let du_du = radial + 2.0 * u * u * dr + 2.0 * p1 * v + 6.0 * p2 * u;
        let du_dv = 2.0 * u * v * dr + 2.0 * p1 * u + 2.0 * p2 * v;
        let dv_du = 2.0 * u * v * dr + 2.0 * p2 * v + 2.0 * p1 * u;
        let dv_dv = radial + 2.0 * v * v * dr + 2.0 * p2 * u + 6.0 * p1 * v;
        Some((
            (self.fx * ud + self.cx, self.fy * vd + self.cy),
            [
                self.fx * du_du,
                self.fx * du_dv,
                self.fy * dv_du,
                self.fy * dv_dv,
            ],
        ))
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
            Camera::new(
                CameraId(1),
                CameraModel::FullOpenCv,
                640,
                480,
                vec![
                    500.0, 505.0, 318.0, 242.0, -0.08, 0.01, 0.001, -0.0005, 0.002, 0.05, -0.01,
                    0.003,
                ],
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
            // The Jacobian is the model's: half a pixel away the linear map is within 0.002 px
            // (f32). Across a 13 x 13 window at a focal of 500 px it is within 0.03 px even at
            // the corners of these lenses (the second-order term grows as the window's side
            // squared over the focal).
            for &(u, v) in &[(0.0, 0.0), (0.3, -0.2), (-0.5, 0.4), (0.6, 0.45)] {
                let ((x0, y0), j) = lens.linearised(u, v).unwrap();
                for (offset_px, within_px) in [(0.5, 0.002), (6.0, 0.03)] {
                    for &(du, dv) in &[
                        (1.0, 1.0),
                        (-1.0, 1.0),
                        (1.0, -1.0),
                        (-1.0, -1.0),
                        (1.0, 0.0),
                    ] {
                        let (du, dv) = (du * offset_px / 500.0, dv * offset_px / 500.0);
                        let (x, y) = lens.pixel(u + du, v + dv).unwrap();
                        let (lx, ly) = (x0 + j[0] * du + j[1] * dv, y0 + j[2] * du + j[3] * dv);
                        let err = ((x - lx).powi(2) + (y - ly).powi(2)).sqrt();
                        assert!(err < within_px, "{:?} at ({u}, {v}): {err} px", c.model);
                    }
                }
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
