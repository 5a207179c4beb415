//! COLMAP's camera models, with COLMAP's names, ids, parameter order and semantics.
//!
//! A point in the camera frame `(X, Y, Z)` (z forward) is projected as
//! `(u, v) = (X / Z, Y / Z)` (normalised image coordinates), distorted to `(u_d, v_d)` by the
//! model's lens distortion, then mapped to pixels `x = fx * u_d + cx`, `y = fy * v_d + cy`.
//! Pixel coordinates follow COLMAP: the centre of the top-left pixel is at (0.5, 0.5), so a
//! principal point in the middle of a `w x h` image is `(w / 2, h / 2)`.
//!
//! The distortion of every model here is the Brown–Conrady form COLMAP uses
//! (`src/colmap/sensor/models.h`):
//!
//! ```text
//! r2 = u^2 + v^2
//! R  = (1 + k1 r2 + k2 r2^2 + k3 r2^3) / (1 + k4 r2 + k5 r2^2 + k6 r2^3)
//! u_d = u R + 2 p1 u v + p2 (r2 + 2 u^2)
//! v_d = v R + 2 p2 u v + p1 (r2 + 2 v^2)
//! ```
//!
//! with the coefficients a model does not have set to zero.

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};
use std::fmt;

/// COLMAP camera id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct CameraId(pub u32);

/// The camera models COLMAP defines that this suite supports, with COLMAP's numeric model ids.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum CameraModel {
    /// `f, cx, cy`
    #[serde(rename = "SIMPLE_PINHOLE")]
    SimplePinhole,
    /// `fx, fy, cx, cy`
    #[serde(rename = "PINHOLE")]
    Pinhole,
    /// `f, cx, cy, k`
    #[serde(rename = "SIMPLE_RADIAL")]
    SimpleRadial,
    /// `f, cx, cy, k1, k2`
    #[serde(rename = "RADIAL")]
    Radial,
    /// `fx, fy, cx, cy, k1, k2, p1, p2`
    #[serde(rename = "OPENCV")]
    OpenCv,
    /// `fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6`
    #[serde(rename = "FULL_OPENCV")]
    FullOpenCv,
}

impl CameraModel {
    pub const ALL: [CameraModel; 6] = [
        CameraModel::SimplePinhole,
        CameraModel::Pinhole,
        CameraModel::SimpleRadial,
        CameraModel::Radial,
        CameraModel::OpenCv,
        CameraModel::FullOpenCv,
    ];

    /// COLMAP's model name, as written in `cameras.txt`.
    pub fn name(self) -> &'static str {
        match self {
            CameraModel::SimplePinhole => "SIMPLE_PINHOLE",
            CameraModel::Pinhole => "PINHOLE",
            CameraModel::SimpleRadial => "SIMPLE_RADIAL",
            CameraModel::Radial => "RADIAL",
            CameraModel::OpenCv => "OPENCV",
            CameraModel::FullOpenCv => "FULL_OPENCV",
        }
    }

    /// COLMAP's numeric model id, as written in `cameras.bin`.
    pub fn id(self) -> i32 {
        match self {
            CameraModel::SimplePinhole => 0,
            CameraModel::Pinhole => 1,
            CameraModel::SimpleRadial => 2,
            CameraModel::Radial => 3,
            CameraModel::OpenCv => 4,
            CameraModel::FullOpenCv => 6,
        }
    }

    pub fn from_id(id: i32) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.id() == id)
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    /// Number of parameters, in COLMAP's order.
    pub fn num_params(self) -> usize {
        match self {
            CameraModel::SimplePinhole => 3,
            CameraModel::Pinhole => 4,
            CameraModel::SimpleRadial => 4,
            CameraModel::Radial => 5,
            CameraModel::OpenCv => 8,
            CameraModel::FullOpenCv => 12,
        }
    }

    /// COLMAP's parameter names, in order.
    pub fn param_names(self) -> &'static [&'static str] {
        match self {
            CameraModel::SimplePinhole => &["f", "cx", "cy"],
            CameraModel::Pinhole => &["fx", "fy", "cx", "cy"],
            CameraModel::SimpleRadial => &["f", "cx", "cy", "k"],
            CameraModel::Radial => &["f", "cx", "cy", "k1", "k2"],
            CameraModel::OpenCv => &["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"],
            CameraModel::FullOpenCv => &[
                "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6",
            ],
        }
    }

    pub fn has_distortion(self) -> bool {
        !matches!(self, CameraModel::SimplePinhole | CameraModel::Pinhole)
    }
}

impl fmt::Display for CameraModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a pixel could not be unprojected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UndistortError {
    /// Newton's method did not reach the tolerance in the iteration budget: the distorted point
    /// has no preimage in the monotone part of the distortion (for example beyond the fold
    /// radius of a strong barrel distortion).
    NotConverged { residual: f64 },
    /// The iteration converged to a point where the distortion map folds over (Jacobian
    /// determinant <= 0) or its rational denominator vanishes: outside the model's valid domain.
    OutsideValidDomain,
}

impl fmt::Display for UndistortError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            UndistortError::NotConverged { residual } => write!(
                f,
                "undistortion did not converge (residual {residual:.3e} in normalised units): the pixel lies outside the camera model's valid domain"
            ),
            UndistortError::OutsideValidDomain => write!(
                f,
                "the pixel maps to a point where the lens distortion folds over: outside the camera model's valid domain"
            ),
        }
    }
}

impl std::error::Error for UndistortError {}

/// A camera: COLMAP's `Camera { camera_id, model, width, height, params }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub id: CameraId,
    pub model: CameraModel,
    /// Image width in pixels.
    pub width: u64,
    /// Image height in pixels.
    pub height: u64,
    /// Parameters in COLMAP's order for `model` (see [`CameraModel::param_names`]); focal
    /// lengths and principal point in pixels, distortion coefficients dimensionless.
    pub params: Vec<f64>,
}

/// Brown–Conrady coefficients in the unified form of the module documentation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Distortion {
    k1: f64,
    k2: f64,
    k3: f64,
    k4: f64,
    k5: f64,
    k6: f64,
    p1: f64,
    p2: f64,
}

/// Undistortion stops when the distorted residual is below this (normalised units; at a focal
/// length of 10^4 px it is 10^-9 px).
const UNDISTORT_TOLERANCE: f64 = 1e-13;
const UNDISTORT_MAX_ITERATIONS: usize = 100;

impl Camera {
    /// A camera with validated parameter count.
    pub fn new(
        id: CameraId,
        model: CameraModel,
        width: u64,
        height: u64,
        params: Vec<f64>,
    ) -> Result<Self, String> {
        let camera = Camera {
            id,
            model,
            width,
            height,
            params,
        };
        camera.check()?;
        Ok(camera)
    }

    /// A pinhole camera (PINHOLE) with the principal point at the image centre and the focal
    /// length that gives horizontal field of view `hfov_deg` over `width` pixels.
    pub fn pinhole_from_hfov(id: CameraId, width: u64, height: u64, hfov_deg: f64) -> Self {
        let f = focal_from_hfov(hfov_deg, width);
        Camera {
            id,
            model: CameraModel::Pinhole,
            width,
            height,
            params: vec![f, f, width as f64 / 2.0, height as f64 / 2.0],
        }
    }

    /// Rejects a parameter vector of the wrong length, non-finite values, non-positive focal
    /// lengths or an empty image.
    pub fn check(&self) -> Result<(), String> {
        let n = self.model.num_params();
        if self.params.len() != n {
            return Err(format!(
                "camera {}: model {} takes {} parameters ({}), got {}",
                self.id.0,
                self.model,
                n,
                self.model.param_names().join(", "),
                self.params.len()
            ));
        }
        if let Some(i) = self.params.iter().position(|p| !p.is_finite()) {
            return Err(format!(
                "camera {}: parameter {} is not finite",
                self.id.0,
                self.model.param_names()[i]
            ));
        }
        let (fx, fy) = self.focal();
        if fx <= 0.0 || fy <= 0.0 {
            return Err(format!(
                "camera {}: focal length must be positive",
                self.id.0
            ));
        }
        if self.width == 0 || self.height == 0 {
            return Err(format!("camera {}: image size must be positive", self.id.0));
        }
        Ok(())
    }

    /// Focal lengths `(fx, fy)` in pixels.
    pub fn focal(&self) -> (f64, f64) {
        let p = &self.params;
        match self.model {
            CameraModel::SimplePinhole | CameraModel::SimpleRadial | CameraModel::Radial => {
                (p[0], p[0])
            }
            CameraModel::Pinhole | CameraModel::OpenCv | CameraModel::FullOpenCv => (p[0], p[1]),
        }
    }

    /// Principal point `(cx, cy)` in pixels.
    pub fn principal_point(&self) -> DVec2 {
        let p = &self.params;
        match self.model {
            CameraModel::SimplePinhole | CameraModel::SimpleRadial | CameraModel::Radial => {
                DVec2::new(p[1], p[2])
            }
            CameraModel::Pinhole | CameraModel::OpenCv | CameraModel::FullOpenCv => {
                DVec2::new(p[2], p[3])
            }
        }
    }

    fn distortion(&self) -> Distortion {
        let p = &self.params;
        match self.model {
            CameraModel::SimplePinhole | CameraModel::Pinhole => Distortion::default(),
            CameraModel::SimpleRadial => Distortion {
                k1: p[3],
                ..Default::default()
            },
            CameraModel::Radial => Distortion {
                k1: p[3],
                k2: p[4],
                ..Default::default()
            },
            CameraModel::OpenCv => Distortion {
                k1: p[4],
                k2: p[5],
                p1: p[6],
                p2: p[7],
                ..Default::default()
            },
            CameraModel::FullOpenCv => Distortion {
                k1: p[4],
                k2: p[5],
                p1: p[6],
                p2: p[7],
                k3: p[8],
                k4: p[9],
                k5: p[10],
                k6: p[11],
            },
        }
    }

    /// The Brown–Conrady coefficients of the unified model, `[k1, k2, p1, p2, k3, k4, k5, k6]`
    /// (zero where the model has none): what a fast re-implementation of [`Camera::distort`]
    /// (in f32, for dense stereo's inner loop) needs.
    pub fn distortion_coefficients(&self) -> [f64; 8] {
        let d = self.distortion();
        [d.k1, d.k2, d.p1, d.p2, d.k3, d.k4, d.k5, d.k6]
    }

    /// The same camera for the image resampled by `factor` per side (0.25: a quarter of the
    /// width and height): focal lengths and principal point scale (corner-based pixel
    /// coordinates, so `x' = x * factor`), distortion does not.
    pub fn scaled(&self, factor: f64, width: u64, height: u64) -> Camera {
        let mut c = self.clone();
        c.width = width;
        c.height = height;
        let n = match self.model {
            CameraModel::SimplePinhole | CameraModel::SimpleRadial | CameraModel::Radial => 3,
            CameraModel::Pinhole | CameraModel::OpenCv | CameraModel::FullOpenCv => 4,
        };
        for p in &mut c.params[..n] {
            *p *= factor;
        }
        c
    }

    /// Horizontal field of view in degrees (of the pinhole part; distortion not included).
    pub fn hfov_deg(&self) -> f64 {
        2.0 * (self.width as f64 / 2.0 / self.focal().0)
            .atan()
            .to_degrees()
    }

    /// Applies lens distortion to normalised image coordinates.
    pub fn distort(&self, uv: DVec2) -> DVec2 {
        if !self.model.has_distortion() {
            return uv;
        }
        self.distortion().apply(uv).0
    }

    /// True where the distortion map is locally one-to-one and orientation preserving
    /// (Jacobian determinant > 0, positive radial factor): the model's valid domain. Points
    /// outside it (beyond the fold radius of a barrel lens) must not be projected, because they
    /// would land back inside the image at a wrong place.
    pub fn is_in_valid_domain(&self, uv: DVec2) -> bool {
        if !self.model.has_distortion() {
            return true;
        }
        let (_, jac, radial) = self.distortion().apply_with_jacobian(uv);
        radial > 0.0 && jac.determinant() > 0.0
    }

    /// Inverts [`Camera::distort`] by Newton's method with the analytic Jacobian, started at
    /// the distorted point. Fails with a clear error when it does not converge or converges
    /// outside the valid domain.
    pub fn undistort(&self, uv_distorted: DVec2) -> Result<DVec2, UndistortError> {
        if !self.model.has_distortion() {
            return Ok(uv_distorted);
        }
        let d = self.distortion();
        let tolerance = UNDISTORT_TOLERANCE * (1.0 + uv_distorted.length());
        let mut uv = uv_distorted;
        let mut residual_norm = f64::INFINITY;
        for _ in 0..UNDISTORT_MAX_ITERATIONS {
            let (distorted, jac, radial) = d.apply_with_jacobian(uv);
            let residual = distorted - uv_distorted;
            residual_norm = residual.length();
            if !residual_norm.is_finite() {
                break;
            }
            if residual_norm <= tolerance {
                if radial > 0.0 && jac.determinant() > 0.0 {
                    return Ok(uv);
                }
                return Err(UndistortError::OutsideValidDomain);
            }
            let det = jac.determinant();
            if det.abs() < 1e-300 {
                return Err(UndistortError::OutsideValidDomain);
            }
            uv -= jac.inverse() * residual;
        }
        Err(UndistortError::NotConverged {
            residual: residual_norm,
        })
    }

    /// Normalised (distorted) image coordinates to pixels.
    pub fn pixel_from_normalized(&self, uv_distorted: DVec2) -> DVec2 {
        let (fx, fy) = self.focal();
        let c = self.principal_point();
        DVec2::new(fx * uv_distorted.x + c.x, fy * uv_distorted.y + c.y)
    }

    /// Pixels to normalised (distorted) image coordinates.
    pub fn normalized_from_pixel(&self, xy: DVec2) -> DVec2 {
        let (fx, fy) = self.focal();
        let c = self.principal_point();
        DVec2::new((xy.x - c.x) / fx, (xy.y - c.y) / fy)
    }

    /// Projects a point in the camera frame to pixel coordinates. `None` when the point is not
    /// in front of the camera or lies outside the distortion model's valid domain. The result
    /// may lie outside the image; see [`Camera::contains`].
    pub fn img_from_cam(&self, p_cam: DVec3) -> Option<DVec2> {
        if p_cam.z <= 0.0 {
            return None;
        }
        let uv = DVec2::new(p_cam.x / p_cam.z, p_cam.y / p_cam.z);
        if !self.is_in_valid_domain(uv) {
            return None;
        }
        Some(self.pixel_from_normalized(self.distort(uv)))
    }

    /// Unprojects pixel coordinates to undistorted normalised coordinates `(u, v)`; the viewing
    /// ray in the camera frame is `(u, v, 1)`.
    pub fn cam_from_img(&self, xy: DVec2) -> Result<DVec2, UndistortError> {
        self.undistort(self.normalized_from_pixel(xy))
    }

    /// Unit viewing ray in the camera frame through pixel coordinates `xy`.
    pub fn ray_from_img(&self, xy: DVec2) -> Result<DVec3, UndistortError> {
        let uv = self.cam_from_img(xy)?;
        Ok(DVec3::new(uv.x, uv.y, 1.0).normalize())
    }

    /// Projects a camera-frame point with the analytic Jacobians bundle adjustment needs:
    /// `d(pixel)/d(p_cam)` (two rows) and `d(pixel)/d(params)` (one column per parameter, in
    /// COLMAP's order). `None` behind the camera or outside the valid domain.
    pub fn project_with_jacobians(&self, p_cam: DVec3) -> Option<Projection> {
        if p_cam.z <= 0.0 {
            return None;
        }
        let iz = 1.0 / p_cam.z;
        let uv = DVec2::new(p_cam.x * iz, p_cam.y * iz);
        let d = self.distortion();
        let (dist, jd, _) = if self.model.has_distortion() {
            if !self.is_in_valid_domain(uv) {
                return None;
            }
            d.apply_with_jacobian(uv)
        } else {
            (uv, glam::DMat2::IDENTITY, 1.0)
        };
        let (fx, fy) = self.focal();
        let xy = self.pixel_from_normalized(dist);
        // d(uv)/d(p): rows (1/z, 0, -x/z^2) and (0, 1/z, -y/z^2).
        let du = DVec3::new(iz, 0.0, -uv.x * iz);
        let dv = DVec3::new(0.0, iz, -uv.y * iz);
        // jd columns are d/du and d/dv; rows of d(dist)/d(p) = jd * d(uv)/d(p).
        let ddx = du * jd.x_axis.x + dv * jd.y_axis.x;
        let ddy = du * jd.x_axis.y + dv * jd.y_axis.y;
        let d_xy_d_point = [ddx * fx, ddy * fy];
        let (u, v) = (uv.x, uv.y);
        let r2 = u * u + v * v;
        let (r4, r6) = (r2 * r2, r2 * r2 * r2);
        let mut cols = Vec::with_capacity(self.params.len());
        let f1 = |c: &mut Vec<DVec2>| {
            c.push(dist);
            c.push(DVec2::X);
            c.push(DVec2::Y);
        };
        match self.model {
            CameraModel::SimplePinhole => f1(&mut cols),
            CameraModel::SimpleRadial | CameraModel::Radial => {
                f1(&mut cols);
                cols.push(DVec2::new(u, v) * (r2 * fx));
                if self.model == CameraModel::Radial {
                    cols.push(DVec2::new(u, v) * (r4 * fx));
                }
            }
            CameraModel::Pinhole | CameraModel::OpenCv | CameraModel::FullOpenCv => {
                cols.push(DVec2::new(dist.x, 0.0));
                cols.push(DVec2::new(0.0, dist.y));
                cols.push(DVec2::X);
                cols.push(DVec2::Y);
                if self.model != CameraModel::Pinhole {
                    let (num, den) = (
                        1.0 + d.k1 * r2 + d.k2 * r4 + d.k3 * r6,
                        1.0 + d.k4 * r2 + d.k5 * r4 + d.k6 * r6,
                    );
                    let s = |g: f64| DVec2::new(fx * u * g, fy * v * g);
                    cols.push(s(r2 / den));
                    cols.push(s(r4 / den));
                    cols.push(DVec2::new(fx * 2.0 * u * v, fy * (r2 + 2.0 * v * v)));
                    cols.push(DVec2::new(fx * (r2 + 2.0 * u * u), fy * 2.0 * u * v));
                    if self.model == CameraModel::FullOpenCv {
                        let dd = -num / (den * den);
                        cols.push(s(r6 / den));
                        cols.push(s(r2 * dd));
                        cols.push(s(r4 * dd));
                        cols.push(s(r6 * dd));
                    }
                }
            }
        }
        Some(Projection {
            xy,
            d_xy_d_point,
            d_xy_d_params: cols,
        })
    }

    /// True when pixel coordinates lie on the sensor, [0, width] x [0, height].
    pub fn contains(&self, xy: DVec2) -> bool {
        xy.x >= 0.0 && xy.y >= 0.0 && xy.x <= self.width as f64 && xy.y <= self.height as f64
    }
}

/// A projection with its Jacobians (see [`Camera::project_with_jacobians`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Projection {
    pub xy: DVec2,
    /// Rows: d(x)/d(p_cam) and d(y)/d(p_cam).
    pub d_xy_d_point: [DVec3; 2],
    /// Columns: d(x, y)/d(param k).
    pub d_xy_d_params: Vec<DVec2>,
}

/// Focal length in pixels for a horizontal field of view over `width` pixels.
pub fn focal_from_hfov(hfov_deg: f64, width: u64) -> f64 {
    width as f64 / 2.0 / (hfov_deg.to_radians() / 2.0).tan()
}

impl Distortion {
    /// Radial factor R(r2) and its derivative dR/dr2.
    fn radial(&self, r2: f64) -> (f64, f64) {
        let r4 = r2 * r2;
        let r6 = r4 * r2;
        let num = 1.0 + self.k1 * r2 + self.k2 * r4 + self.k3 * r6;
        let den = 1.0 + self.k4 * r2 + self.k5 * r4 + self.k6 * r6;
        let dnum = self.k1 + 2.0 * self.k2 * r2 + 3.0 * self.k3 * r4;
        let dden = self.k4 + 2.0 * self.k5 * r2 + 3.0 * self.k6 * r4;
        if den <= 0.0 {
            // Past a pole of the rational model: no valid value.
            return (f64::NAN, f64::NAN);
        }
        (num / den, (dnum * den - num * dden) / (den * den))
    }

    fn apply(&self, uv: DVec2) -> (DVec2, f64) {
        let (u, v) = (uv.x, uv.y);
        let r2 = u * u + v * v;
        let (r, _) = self.radial(r2);
        let ud = u * r + 2.0 * self.p1 * u * v + self.p2 * (r2 + 2.0 * u * u);
        let vd = v * r + 2.0 * self.p2 * u * v + self.p1 * (r2 + 2.0 * v * v);
        (DVec2::new(ud, vd), r)
    }

    /// Distorted point, Jacobian d(distorted)/d(undistorted) and radial factor.
    fn apply_with_jacobian(&self, uv: DVec2) -> (DVec2, glam::DMat2, f64) {
        let (u, v) = (uv.x, uv.y);
        let r2 = u * u + v * v;
        let (r, dr) = self.radial(r2);
        let ud = u * r + 2.0 * self.p1 * u * v + self.p2 * (r2 + 2.0 * u * u);
        let vd = v * r + 2.0 * self.p2 * u * v + self.p1 * (r2 + 2.0 * v * v);
        let dud_du = r + 2.0 * u * u * dr + 2.0 * self.p1 * v + 6.0 * self.p2 * u;
        let dud_dv = 2.0 * u * v * dr + 2.0 * self.p1 * u + 2.0 * self.p2 * v;
        let dvd_du = 2.0 * u * v * dr + 2.0 * self.p2 * v + 2.0 * self.p1 * u;
        let dvd_dv = r + 2.0 * v * v * dr + 2.0 * self.p2 * u + 6.0 * self.p1 * v;
        // glam matrices are column-major: columns are d/du and d/dv.
        let jac = glam::DMat2::from_cols(DVec2::new(dud_du, dvd_du), DVec2::new(dud_dv, dvd_dv));
        (DVec2::new(ud, vd), jac, r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cameras() -> Vec<Camera> {
        let id = CameraId(1);
        vec![
            Camera::new(
                id,
                CameraModel::SimplePinhole,
                640,
                480,
                vec![500.0, 320.0, 240.0],
            )
            .unwrap(),
            Camera::new(
                id,
                CameraModel::Pinhole,
                640,
                480,
                vec![500.0, 510.0, 321.0, 239.0],
            )
            .unwrap(),
            Camera::new(
                id,
                CameraModel::SimpleRadial,
                640,
                480,
                vec![500.0, 320.0, 240.0, -0.1],
            )
            .unwrap(),
            Camera::new(
                id,
                CameraModel::Radial,
                640,
                480,
                vec![500.0, 320.0, 240.0, -0.1, 0.02],
            )
            .unwrap(),
            Camera::new(
                id,
                CameraModel::OpenCv,
                640,
                480,
                vec![500.0, 505.0, 322.0, 238.0, -0.12, 0.03, 1e-3, -2e-3],
            )
            .unwrap(),
            Camera::new(
                id,
                CameraModel::FullOpenCv,
                640,
                480,
                vec![
                    500.0, 505.0, 322.0, 238.0, -0.12, 0.03, 1e-3, -2e-3, 0.001, 0.01, 0.002,
                    0.0005,
                ],
            )
            .unwrap(),
        ]
    }

    #[test]
    fn colmap_ids_and_names_match() {
        let expected = [
            ("SIMPLE_PINHOLE", 0, 3),
            ("PINHOLE", 1, 4),
            ("SIMPLE_RADIAL", 2, 4),
            ("RADIAL", 3, 5),
            ("OPENCV", 4, 8),
            ("FULL_OPENCV", 6, 12),
        ];
        for (model, (name, id, n)) in CameraModel::ALL.iter().zip(expected) {
            assert_eq!(model.name(), name);
            assert_eq!(model.id(), id);
            assert_eq!(model.num_params(), n);
            assert_eq!(model.param_names().len(), n);
            assert_eq!(CameraModel::from_id(id), Some(*model));
            assert_eq!(CameraModel::from_name(name), Some(*model));
        }
        assert_eq!(
            CameraModel::from_id(5),
            None,
            "OPENCV_FISHEYE is not supported"
        );
    }

    #[test]
    fn top_left_pixel_centre_is_at_half_pixel() {
        // A centred principal point of a 640 x 480 image is (320, 240), the corner between the
        // four middle pixels; the ray through the centre of pixel (0, 0) is at (0.5, 0.5).
        let cam = Camera::pinhole_from_hfov(CameraId(1), 640, 480, 60.0);
        let f = cam.focal().0;
        let ray = cam.cam_from_img(DVec2::new(0.5, 0.5)).unwrap();
        assert!((ray.x - (0.5 - 320.0) / f).abs() < 1e-15);
        assert!((ray.y - (0.5 - 240.0) / f).abs() < 1e-15);
        let optical_axis = cam.img_from_cam(DVec3::new(0.0, 0.0, 5.0)).unwrap();
        assert_eq!(optical_axis, DVec2::new(320.0, 240.0));
        // x right, y down: a point right of and below the axis lands right of and below centre.
        let p = cam.img_from_cam(DVec3::new(1.0, 1.0, 5.0)).unwrap();
        assert!(p.x > 320.0 && p.y > 240.0);
    }

    #[test]
    fn hfov_round_trip() {
        let cam = Camera::pinhole_from_hfov(CameraId(1), 5456, 3632, 36.3);
        assert!((cam.hfov_deg() - 36.3).abs() < 1e-12);
    }

    #[test]
    fn project_unproject_round_trip_every_model() {
        for cam in cameras() {
            for j in 0..=24 {
                for i in 0..=32 {
                    let xy = DVec2::new(i as f64 * 20.0, j as f64 * 20.0);
                    let uv = cam
                        .cam_from_img(xy)
                        .unwrap_or_else(|e| panic!("{}: {xy}: {e}", cam.model));
                    let depth = 3.7;
                    let back = cam
                        .img_from_cam(DVec3::new(uv.x, uv.y, 1.0) * depth)
                        .unwrap();
                    assert!((back - xy).length() < 1e-9, "{}: {xy} -> {back}", cam.model);
                }
            }
        }
    }

    #[test]
    fn undistortion_inverts_distortion_across_the_image() {
        for cam in cameras().into_iter().filter(|c| c.model.has_distortion()) {
            // Sample the undistorted field that covers the whole sensor, then check that
            // undistort(distort(p)) == p.
            for j in 0..=30 {
                for i in 0..=40 {
                    let uv = DVec2::new(-0.7 + 1.4 * i as f64 / 40.0, -0.5 + 1.0 * j as f64 / 30.0);
                    let d = cam.distort(uv);
                    let back = cam.undistort(d).unwrap();
                    assert!((back - uv).length() < 1e-12, "{}: {uv}", cam.model);
                }
            }
        }
    }

    #[test]
    fn undistortion_fails_clearly_beyond_the_fold() {
        // r_d = r (1 + k r^2) with k = -0.5 peaks at r = sqrt(2/3), r_d = 0.544: larger distorted
        // radii have no preimage.
        let cam = Camera::new(
            CameraId(1),
            CameraModel::SimpleRadial,
            100,
            100,
            vec![100.0, 50.0, 50.0, -0.5],
        )
        .unwrap();
        assert!(cam.undistort(DVec2::new(0.5, 0.0)).is_ok());
        let err = cam.undistort(DVec2::new(0.6, 0.0)).unwrap_err();
        assert!(matches!(
            err,
            UndistortError::NotConverged { .. } | UndistortError::OutsideValidDomain
        ));
        assert!(err.to_string().contains("valid domain"));
        // A point beyond the fold is not projected (it would fold back into the image).
        assert!(!cam.is_in_valid_domain(DVec2::new(1.0, 0.0)));
        assert_eq!(cam.img_from_cam(DVec3::new(1.0, 0.0, 1.0)), None);
    }

    #[test]
    fn projection_jacobians_match_finite_differences() {
        for cam in cameras() {
            let p = DVec3::new(0.31, -0.22, 1.7);
            let j = cam.project_with_jacobians(p).unwrap();
            assert!((j.xy - cam.img_from_cam(p).unwrap()).length() < 1e-12);
            let h = 1e-6;
            for a in 0..3 {
                let mut dp = DVec3::ZERO;
                dp[a] = h;
                let num = (cam.img_from_cam(p + dp).unwrap() - cam.img_from_cam(p - dp).unwrap())
                    / (2.0 * h);
                let ana = DVec2::new(j.d_xy_d_point[0][a], j.d_xy_d_point[1][a]);
                assert!(
                    (num - ana).length() < 1e-5 * (1.0 + ana.length()),
                    "{:?} point {a}: {num} {ana}",
                    cam.model
                );
            }
            assert_eq!(j.d_xy_d_params.len(), cam.params.len());
            for k in 0..cam.params.len() {
                let (mut a, mut b) = (cam.clone(), cam.clone());
                a.params[k] += h;
                b.params[k] -= h;
                let num = (a.img_from_cam(p).unwrap() - b.img_from_cam(p).unwrap()) / (2.0 * h);
                let ana = j.d_xy_d_params[k];
                assert!(
                    (num - ana).length() < 1e-5 * (1.0 + ana.length()),
                    "{:?} param {k}: {num} {ana}",
                    cam.model
                );
            }
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let cam = &cameras()[5];
        let d = cam.distortion();
        let uv = DVec2::new(0.31, -0.22);
        let (_, jac, _) = d.apply_with_jacobian(uv);
        let h = 1e-6;
        for (k, dir) in [DVec2::X, DVec2::Y].into_iter().enumerate() {
            let fd = (d.apply(uv + dir * h).0 - d.apply(uv - dir * h).0) / (2.0 * h);
            assert!((jac.col(k) - fd).length() < 1e-8);
        }
    }

    #[test]
    fn rejects_wrong_parameter_count() {
        let err = Camera::new(CameraId(3), CameraModel::OpenCv, 10, 10, vec![1.0; 4]).unwrap_err();
        assert!(err.contains("OPENCV takes 8 parameters"), "{err}");
    }
}
