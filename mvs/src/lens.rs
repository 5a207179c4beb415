//! The camera model inside the stereo's inner loop, in f32.
//!
//! Images are never undistorted: the reference's pixels are lifted once to undistorted rays
//! through `geometry::Camera::cam_from_img` (Newton, exact), and points are projected into the
//! source images through the same Brown–Conrady model as `geometry::Camera::distort`, re-written
//! here in f32. Each window is projected through the model expanded to second order at its
//! centre ([`Lens::expanded`]): a first-order map errs the same way on both sides of the
//! centre, and that mean is a bias of the depth, not noise.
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

/// The lens about one point, to second order: a pixel `(du, dv)` (normalised) away is
/// `pixel + J (du, dv) + (h0 du^2 + h1 du dv + h2 dv^2, h3 du^2 + h4 du dv + h5 dv^2)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Expansion {
    pub pixel: (f32, f32),
    /// `[dx/du, dx/dv, dy/du, dy/dv]`.
    pub jacobian: [f32; 4],
    /// The second-order coefficients `[h0 .. h5]` above: half the Hessian, the mixed terms
    /// whole.
    pub half_hessian: [f32; 6],
}

impl Expansion {
    /// The pixel `(du, dv)` away.
    #[inline(always)]
    pub fn at(&self, du: f32, dv: f32) -> (f32, f32) {
        let (j, h) = (self.jacobian, self.half_hessian);
        let (uu, uv, vv) = (du * du, du * dv, dv * dv);
        (
            self.pixel.0 + j[0] * du + j[1] * dv + h[0] * uu + h[1] * uv + h[2] * vv,
            self.pixel.1 + j[2] * du + j[3] * dv + h[3] * uu + h[4] * uv + h[5] * vv,
        )
    }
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

    /// The lens to second order about normalised undistorted `(u, v)`: its pixel, Jacobian
    /// and halved Hessian ([`Expansion`]); None past the valid radius. A window's samples sit
    /// on both sides of its centre, so a first-order map errs the same way at all of them: by
    /// half the Hessian times the window's spread, a bias of the match and so of the depth
    /// (0.005 px at lowest on uas-seed, 4 mm at the image centre). The second-order term
    /// takes that mean out; the third-order rest is odd about the centre and cancels.
    #[inline(always)]
    pub fn expanded(&self, u: f32, v: f32) -> Option<Expansion> {
        if !self.distorted {
            return Some(Expansion {
                pixel: (self.fx * u + self.cx, self.fy * v + self.cy),
                jacobian: [self.fx, 0.0, 0.0, self.fy],
                half_hessian: [0.0; 6],
            });
        }
        let r2 = u * u + v * v;
        if r2 > self.max_r2 {
            return None;
        }
        let [k1, k2, p1, p2, k3, k4, k5, k6] = self.k;
        let r4 = r2 * r2;
        let numerator = 1.0 + k1 * r2 + k2 * r4 + k3 * r4 * r2;
        // The radial factor R and its first two derivatives in r^2; a lens without the
        // rational terms skips their division.
        let dn = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4;
        let ddn = 2.0 * k2 + 6.0 * k3 * r2;
        let (radial, dr, ddr) = if self.rational {
            let denominator = 1.0 + k4 * r2 + k5 * r4 + k6 * r4 * r2;
            let dd = k4 + 2.0 * k5 * r2 + 3.0 * k6 * r4;
            let ddd = 2.0 * k5 + 6.0 * k6 * r2;
            let inv = 1.0 / denominator;
            let radial = numerator * inv;
            let dr = (dn - radial * dd) * inv;
            (radial, dr, (ddn - 2.0 * dr * dd - radial * ddd) * inv)
        } else {
            (numerator, dn, ddn)
        };
        let ud = u * radial + 2.0 * p1 * u * v + p2 * (r2 + 2.0 * u * u);
        let vd = v * radial + 2.0 * p2 * u * v + p1 * (r2 + 2.0 * v * v);
        let du_du = radial + 2.0 * u * u * dr + 2.0 * p1 * v + 6.0 * p2 * u;
        let du_dv = 2.0 * u * v * dr + 2.0 * p1 * u + 2.0 * p2 * v;
        let dv_du = 2.0 * u * v * dr + 2.0 * p2 * v + 2.0 * p1 * u;
        let dv_dv = radial + 2.0 * v * v * dr + 2.0 * p2 * u + 6.0 * p1 * v;
        let (uu, vv) = (u * u, v * v);
        let x_uu = 6.0 * u * dr + 4.0 * uu * u * ddr + 6.0 * p2;
        let x_uv = 2.0 * v * dr + 4.0 * uu * v * ddr + 2.0 * p1;
        let x_vv = 2.0 * u * dr + 4.0 * u * vv * ddr + 2.0 * p2;
        let y_uu = 2.0 * v * dr + 4.0 * uu * v * ddr + 2.0 * p1;
        let y_uv = 2.0 * u * dr + 4.0 * u * vv * ddr + 2.0 * p2;
        let y_vv = 6.0 * v * dr + 4.0 * vv * v * ddr + 6.0 * p1;
        Some(Expansion {
            pixel: (self.fx * ud + self.cx, self.fy * vd + self.cy),
            jacobian: [
                self.fx * du_du,
                self.fx * du_dv,
                self.fy * dv_du,
                self.fy * dv_dv,
            ],
            half_hessian: [
                0.5 * self.fx * x_uu,
                self.fx * x_uv,
                0.5 * self.fx * x_vv,
                0.5 * self.fy * y_uu,
                self.fy * y_uv,
                0.5 * self.fy * y_vv,
            ],
        })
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
    fn a_window_projected_through_the_expansion_has_no_mean_offset() {
        // uas-seed's lens at lowest (a focal of 235 px) and a 5 x 5 window of +-6 px: the
        // first-order map's mean offset there is 0.005 px, which is 4 mm of depth.
        let c = Camera::new(
            CameraId(1),
            CameraModel::OpenCv,
            341,
            227,
            vec![235.17, 235.17, 170.5, 113.5, -0.04, 0.008, 0.0002, -0.0001],
        )
        .unwrap();
        let lens = Lens::new(&c);
        for &(u, v) in &[(0.4, 0.0), (0.3, -0.25), (-0.45, 0.3)] {
            let e = lens.expanded(u, v).unwrap();
            let (mut mean, mut first_order) = ((0.0f64, 0.0f64), (0.0f64, 0.0f64));
            for dy in [-6.0f32, -3.0, 0.0, 3.0, 6.0] {
                for dx in [-6.0f32, -3.0, 0.0, 3.0, 6.0] {
                    let (du, dv) = (dx / 235.17, dy / 235.17);
                    let (x, y) = lens.pixel(u + du, v + dv).unwrap();
                    let (ex, ey) = e.at(du, dv);
                    let j = e.jacobian;
                    let (lx, ly) = (
                        e.pixel.0 + j[0] * du + j[1] * dv,
                        e.pixel.1 + j[2] * du + j[3] * dv,
                    );
                    mean.0 += (ex - x) as f64 / 25.0;
                    mean.1 += (ey - y) as f64 / 25.0;
                    first_order.0 += (lx - x) as f64 / 25.0;
                    first_order.1 += (ly - y) as f64 / 25.0;
                }
            }
            let norm = |p: (f64, f64)| (p.0 * p.0 + p.1 * p.1).sqrt();
            assert!(norm(first_order) > 0.002, "{:?}", first_order);
            assert!(norm(mean) < 1e-4, "at ({u}, {v}): mean offset {mean:?} px");
        }
    }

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
            // The expansion is the model's: half a pixel away it is within 0.002 px (f32), and
            // across a 13 x 13 window at a focal of 500 px within 0.003 px even at the corners
            // of these lenses (the rest is third order).
            for &(u, v) in &[(0.0, 0.0), (0.3, -0.2), (-0.5, 0.4), (0.6, 0.45)] {
                let e = lens.expanded(u, v).unwrap();
                for (offset_px, within_px) in [(0.5, 0.002), (6.0, 0.003)] {
                    for &(du, dv) in &[
                        (1.0, 1.0),
                        (-1.0, 1.0),
                        (1.0, -1.0),
                        (-1.0, -1.0),
                        (1.0, 0.0),
                        (0.0, -1.0),
                    ] {
                        let (du, dv) = (du * offset_px / 500.0, dv * offset_px / 500.0);
                        let (x, y) = lens.pixel(u + du, v + dv).unwrap();
                        let (ex, ey) = e.at(du, dv);
                        let err = ((x - ex).powi(2) + (y - ey).powi(2)).sqrt();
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
