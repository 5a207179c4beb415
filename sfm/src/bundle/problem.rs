//! The problem a bundle adjustment solves and what it reports: cameras, poses, points and
//! observations with their priors, the options (intrinsics mode, robust loss, tolerances), and
//! the residual-based sigma estimate.

use geometry::{Camera, Rigid3};
use glam::{DVec2, DVec3};
use nalgebra::DMatrix;
use std::collections::BTreeMap;

/// Which camera parameters the adjustment refines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntrinsicsMode {
    Fixed,
    /// The focal length(s).
    Focal,
    /// Focal length(s) and the radial terms k1, k2 (k for SIMPLE_RADIAL).
    FocalRadial,
    /// Focal length(s) and every distortion parameter (principal point held).
    All,
}

/// Robust loss on the squared residual `s` (in sigma units), with scale `delta` (sigma units).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Loss {
    Trivial,
    Huber { delta: f64 },
    Cauchy { delta: f64 },
}

impl Loss {
    /// The same loss with its scale multiplied by `factor` (to keep it in pixels when the
    /// observation sigma changes by 1 / `factor`).
    pub fn scaled(self, factor: f64) -> Loss {
        match self {
            Loss::Trivial => Loss::Trivial,
            Loss::Huber { delta } => Loss::Huber {
                delta: delta * factor,
            },
            Loss::Cauchy { delta } => Loss::Cauchy {
                delta: delta * factor,
            },
        }
    }

    /// rho(s) and rho'(s).
    pub(super) fn eval(&self, s: f64) -> (f64, f64) {
        match *self {
            Loss::Trivial => (s, 1.0),
            Loss::Huber { delta } => {
                let d2 = delta * delta;
                if s <= d2 {
                    (s, 1.0)
                } else {
                    (2.0 * delta * s.sqrt() - d2, delta / s.sqrt())
                }
            }
            Loss::Cauchy { delta } => {
                let d2 = delta * delta;
                (d2 * (1.0 + s / d2).ln(), 1.0 / (1.0 + s / d2))
            }
        }
    }
}

/// How an adjustment runs: what it refines, its loss, its stopping rules and its solver.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BundleOptions {
    pub max_iterations: usize,
    pub intrinsics: IntrinsicsMode,
    pub loss: Loss,
    /// The robust loss on each GNSS prior's whitened 3-D residual (in sigmas): a fix gone wrong
    /// (multipath, a wrong time tag) pulls with bounded force, as an image blunder does.
    pub prior_loss: Loss,
    /// Observation sigma (px).
    pub observation_sigma_px: f64,
    /// Stop when an accepted step decreases the cost by less than this fraction (Ceres's
    /// `function_tolerance` and its default; the mapper's adjustments stop at 1e-3 and the
    /// pipeline's final adjustment at `Settings::final_function_tolerance`).
    pub function_tolerance: f64,
    /// Stop when an accepted step is this small relative to the parameters (Ceres's
    /// `parameter_tolerance`): |dx| <= tol (|x| + tol). Near the optimum the cost is at
    /// rounding level and its decrease says nothing.
    pub parameter_tolerance: f64,

    pub initial_lambda: f64,
    /// Reduced camera systems larger than this (unknowns) are factored sparse (faer's
    /// Cholesky on the block pattern: images that share no point have no block), smaller ones
    /// dense (nalgebra). About 250 images of 6 unknowns. `cargo bench -p sfm --bench features
    /// -- bundle/`: one iteration on a 20 x 20 image block (2400 unknowns, 12000 points)
    /// takes 1.77 s dense and 0.99 s sparse on the 2-core VM.
    pub sparse_above: usize,
}

impl Default for BundleOptions {
    fn default() -> Self {
        BundleOptions {
            max_iterations: 50,
            intrinsics: IntrinsicsMode::Fixed,
            loss: Loss::Cauchy { delta: 1.0 },
            // Gaussian within 3 sigma, linear beyond.
            prior_loss: Loss::Huber { delta: 3.0 },
            observation_sigma_px: 1.0,
            function_tolerance: 1e-6,
            parameter_tolerance: 1e-9,
            initial_lambda: 1e-4,
            sparse_above: 1500,
        }
    }
}

/// A GNSS fix of an image's camera centre with its sigma per axis (m): east, north, up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionPrior {
    pub centre: DVec3,
    pub sigma_m: DVec3,
}

impl PositionPrior {
    pub fn isotropic(centre: DVec3, sigma_m: f64) -> PositionPrior {
        PositionPrior {
            centre,
            sigma_m: DVec3::splat(sigma_m),
        }
    }

    /// The whitened residual of a camera centre.
    #[inline]
    pub fn whitened(&self, camera_centre: DVec3) -> DVec3 {
        (camera_centre - self.centre) / self.sigma_m
    }
}

/// One offset shared by every GNSS fix (m; east, north, up), adjusted with the block where
/// control points hold the datum. A receiver without RTK errs mostly by one bias for the
/// flight and a slow drift; weighted as independent, 77 fixes would impose that bias on the
/// block at a ninth of their stated sigma, and in a nadir block it bends the focal length
/// against the flying height (Ackermann's GPS-supported aerotriangulation estimates a shift
/// per strip for the same reason). The shift's prior sigma is the fixes' own: a bias is at
/// most what the receiver states, so an RTK fix (2 cm) still holds the heights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssShift {
    /// The fixes' common error: fix = camera centre + shift + noise.
    pub shift_m: DVec3,
    pub prior_sigma_m: DVec3,
}

/// Point `point` seen at pixel `xy` of image `image`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub image: usize,
    pub point: usize,
    pub xy: DVec2,
}

/// A bundle adjustment problem; adjusted in place.
#[derive(Debug, Clone, Default)]
pub struct Problem {
    pub cameras: Vec<Camera>,
    pub poses: Vec<Rigid3>,
    /// Camera index of each image.
    pub pose_camera: Vec<usize>,
    pub points: Vec<DVec3>,
    pub observations: Vec<Observation>,
    /// Images whose pose is held.
    pub fixed_poses: Vec<bool>,
    /// Hold translation coordinate `axis` of image `image` (fixes the scale gauge).
    pub fixed_translation: Option<(usize, usize)>,
    /// GNSS prior on an image's camera centre.
    pub position_priors: BTreeMap<usize, PositionPrior>,
    /// The fixes' common offset, adjusted when set (`GnssShift`).
    pub gnss_shift: Option<GnssShift>,
    /// Surveyed coordinates of a point (a control GCP): (position, sigma m).
    pub point_priors: BTreeMap<usize, (DVec3, f64)>,
    /// Prior on a camera's focal length(s) (`f`, `fx`, `fy`): (nominal px, sigma px). Nadir
    /// images of flat ground with GNSS but no GCPs leave focal length and ground height
    /// coupled (parallax f B / Z is all they see); the lens's nominal focal length resolves it.
    pub focal_priors: BTreeMap<usize, (f64, f64)>,
    /// Image-observation sigma (px) of the points whose observations are not the options'
    /// `observation_sigma_px`: a GCP's clicks are less precise than matched features.
    pub point_sigma_px: BTreeMap<usize, f64>,
}

impl Problem {
    /// The whitened residual of image `i`'s GNSS prior: its camera centre, plus the fixes'
    /// common shift, less the fix.
    #[inline]
    pub fn prior_residual(&self, i: usize, prior: &PositionPrior) -> DVec3 {
        prior.whitened(self.poses[i].camera_center() + self.shift_m())
    }

    /// The adjusted GNSS shift, zero when none is adjusted.
    #[inline]
    pub fn shift_m(&self) -> DVec3 {
        self.gnss_shift.map_or(DVec3::ZERO, |s| s.shift_m)
    }

    /// The sigma (px) of point `point`'s image observations under options `o`.
    #[inline]
    pub fn sigma_px(&self, point: usize, o: &BundleOptions) -> f64 {
        if self.point_sigma_px.is_empty() {
            return o.observation_sigma_px;
        }
        self.point_sigma_px
            .get(&point)
            .copied()
            .unwrap_or(o.observation_sigma_px)
    }
}

/// Robust per-axis sigma (px) of the reprojection errors of the observations under the options'
/// own sigma (those of `point_sigma_px` points left out): the median of a 2-D Gaussian's norm
/// is 1.1774 sigma, and the adjusted parameters absorb part of the noise, so the residuals are
/// smaller than the errors by the degrees of freedom left (2 n residuals, 3 per point, 6 per
/// adjusted pose, `extra_unknowns` more). `None` without observations.
pub fn residual_sigma_px(p: &Problem, extra_unknowns: usize) -> Option<(f64, usize)> {
    let mut norms: Vec<f64> = p
        .observations
        .iter()
        .filter(|ob| !p.point_sigma_px.contains_key(&ob.point))
        .filter_map(|ob| {
            let cam = &p.cameras[p.pose_camera[ob.image]];
            cam.img_from_cam(p.poses[ob.image].transform_point(p.points[ob.point]))
                .map(|xy| (xy - ob.xy).length())
        })
        .collect();
    if norms.is_empty() {
        return None;
    }
    norms.sort_by(f64::total_cmp);
    let n = norms.len();
    let unknowns = 3 * p.points.len() + 6 * p.fixed_poses.iter().filter(|f| !**f).count();
    let dof = (2 * n).saturating_sub(unknowns + extra_unknowns).max(1);
    Some((
        (norms[n / 2] / 1.1774 * ((2 * n) as f64 / dof as f64).sqrt()).max(1e-6),
        n,
    ))
}

/// What an adjustment did: iterations, cost and RMS before and after, the intrinsics' covariance.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BundleReport {
    pub iterations: usize,
    pub initial_cost: f64,
    pub final_cost: f64,
    /// RMS reprojection error over the observations (px), before and after.
    pub initial_rms_px: f64,
    pub final_rms_px: f64,
    pub converged: bool,
    pub seconds: f64,
    /// Per camera, the covariance of its refined intrinsics (in `refined_params` order; in
    /// squared units of the parameters per squared observation sigma): their block of the
    /// inverse reduced camera system at the last accepted step. Scaled by the residuals'
    /// variance it is the parameters' covariance; the camera-model choice tests with it.
    #[serde(skip)]
    pub intrinsics_covariance: Vec<Option<DMatrix<f64>>>,
}

/// The refined parameter indices of a camera under a mode.
pub fn refined_params(c: &Camera, mode: IntrinsicsMode) -> Vec<usize> {
    c.model
        .param_names()
        .iter()
        .enumerate()
        .filter(|(_, n)| match mode {
            IntrinsicsMode::Fixed => false,
            IntrinsicsMode::Focal => n.starts_with('f'),
            IntrinsicsMode::FocalRadial => {
                n.starts_with('f') || **n == "k" || **n == "k1" || **n == "k2"
            }
            IntrinsicsMode::All => !n.starts_with('c'),
        })
        .map(|(i, _)| i)
        .collect()
}
