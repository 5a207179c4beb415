//! Bundle adjustment: Levenberg-Marquardt on reprojection errors with analytic Jacobians
//! (`geometry::Camera::project_with_jacobians`), the points eliminated by the Schur complement
//! and the reduced camera system solved by Cholesky, dense (nalgebra) or, above
//! `BundleOptions::sparse_above` unknowns, sparse (faer), robust losses by
//! iteratively reweighted least squares, intrinsics fixed or refined per camera, GNSS
//! camera-centre priors and surveyed (GCP) point priors with their sigmas.
//!
//! Every block is fixed-size (nalgebra `SMatrix`: 2 x 6 pose Jacobians, 6 x 3 pose-point
//! couplings, intrinsics padded to 12 columns), so an iteration allocates per image and per
//! point, not per observation. The passes run in parallel by owner (each point's blocks, each
//! image's rows of the reduced system) or in fixed chunks of observations whose partial sums
//! are added in chunk order, so the result does not depend on the thread count.
//!
//! Parameterisation: a pose is updated as `R <- exp(dw) R`, `t <- t + dt` (so
//! `d p_cam / d dw = -[R X]x`); points in world coordinates. Residuals are divided by their
//! sigma (pixels for observations, metres for priors), so the cost is dimensionless.

use geometry::{Camera, CameraId, CameraModel, Rigid3};
use glam::{DMat3, DQuat, DVec2, DVec3};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use rayon::prelude::*;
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
    fn eval(&self, s: f64) -> (f64, f64) {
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

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BundleOptions {
    pub max_iterations: usize,
    pub intrinsics: IntrinsicsMode,
    pub loss: Loss,
    /// Observation sigma (px).
    pub observation_sigma_px: f64,
    /// Stop when an accepted step decreases the cost by less than this fraction (Ceres's
    /// `function_tolerance` and its default). 1e-10 let the final adjustment creep on for its
    /// 50 iterations (uas-seed ci: cost 2188.14 -> 2188.09 in the second pass). The pipeline's
    /// final adjustment stops earlier (`Settings::final_function_tolerance`); the mapper's
    /// adjustments need this one (at 1e-4 the `low` preset on uas-seed ci with seed 0
    /// registered 12 of 24 images instead of 24).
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
            observation_sigma_px: 1.0,
            function_tolerance: 1e-6,
            parameter_tolerance: 1e-9,
            initial_lambda: 1e-4,
            sparse_above: 1500,
        }
    }
}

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
    /// GNSS prior on an image's camera centre: (position, sigma m).
    pub position_priors: BTreeMap<usize, (DVec3, f64)>,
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

/// A factored reduced camera system: dense (nalgebra) or sparse (faer).
#[derive(Clone)]
enum Factor {
    Dense(nalgebra::Cholesky<f64, nalgebra::Dyn>),
    Sparse(faer::sparse::linalg::solvers::Llt<usize, f64>),
}

impl Factor {
    fn solve_columns(&self, b: &DMatrix<f64>) -> DMatrix<f64> {
        match self {
            Factor::Dense(c) => c.solve(b),
            Factor::Sparse(l) => {
                use faer::linalg::solvers::Solve;
                let m = faer::Mat::<f64>::from_fn(b.nrows(), b.ncols(), |i, j| b[(i, j)]);
                let x = l.solve(&m);
                DMatrix::from_fn(b.nrows(), b.ncols(), |i, j| x[(i, j)])
            }
        }
    }

    fn solve(&self, b: &DVector<f64>) -> DVector<f64> {
        match self {
            Factor::Dense(c) => c.solve(b),
            Factor::Sparse(_) => {
                let x = self.solve_columns(&DMatrix::from_column_slice(b.len(), 1, b.as_slice()));
                DVector::from_column_slice(x.as_slice())
            }
        }
    }
}

fn skew(v: DVec3) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

fn m3(m: DMat3) -> Matrix3<f64> {
    Matrix3::from_column_slice(&m.to_cols_array())
}

/// A projection's d(pixel)/d(camera-frame point), as a 2 x 3 matrix.
fn d_point(pr: &geometry::Projection) -> nalgebra::Matrix2x3<f64> {
    let [a, b] = pr.d_xy_d_point;
    nalgebra::Matrix2x3::new(a.x, a.y, a.z, b.x, b.y, b.z)
}

fn v3(v: DVec3) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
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

struct Layout {
    pose_offset: Vec<Option<usize>>,
    camera_offset: Vec<Option<usize>>,
    camera_params: Vec<Vec<usize>>,
    size: usize,
}

fn layout(p: &Problem, mode: IntrinsicsMode) -> Layout {
    let mut size = 0;
    let pose_offset = p
        .fixed_poses
        .iter()
        .map(|f| {
            (!f).then(|| {
                size += 6;
                size - 6
            })
        })
        .collect();
    let camera_params: Vec<Vec<usize>> =
        p.cameras.iter().map(|c| refined_params(c, mode)).collect();
    let camera_offset = camera_params
        .iter()
        .map(|k| {
            (!k.is_empty()).then(|| {
                size += k.len();
                size - k.len()
            })
        })
        .collect();
    Layout {
        pose_offset,
        camera_offset,
        camera_params,
        size,
    }
}

/// Cost (0.5 sum of rho) and the sum of squared reprojection errors (px^2).
fn cost(p: &Problem, o: &BundleOptions) -> (f64, f64, usize) {
    // Chunked partial sums, added in chunk order: the same total at any thread count.
    let partial: Vec<(f64, f64, usize)> = p
        .observations
        .par_chunks(CHUNK)
        .map(|chunk| {
            let (mut c, mut sq, mut n) = (0.0, 0.0, 0);
            for ob in chunk {
                let cam = &p.cameras[p.pose_camera[ob.image]];
                let pc = p.poses[ob.image].transform_point(p.points[ob.point]);
                match cam.img_from_cam(pc) {
                    Some(xy) => {
                        let e2 = (xy - ob.xy).length_squared();
                        sq += e2;
                        n += 1;
                        let sigma = p.sigma_px(ob.point, o);
                        c += 0.5 * o.loss.eval(e2 / (sigma * sigma)).0;
                    }
                    // A point behind a camera costs like a large outlier.
                    None => c += 0.5 * o.loss.eval(1e6).0,
                }
            }
            (c, sq, n)
        })
        .collect();
    let (mut c, mut sq, mut n) = (0.0, 0.0, 0);
    for (pc, psq, pn) in partial {
        c += pc;
        sq += psq;
        n += pn;
    }
    for (i, (c0, s)) in &p.position_priors {
        c += 0.5 * ((p.poses[*i].camera_center() - *c0) / *s).length_squared();
    }
    for (i, (x0, s)) in &p.point_priors {
        c += 0.5 * ((p.points[*i] - *x0) / *s).length_squared();
    }
    for (ci, (f0, s)) in &p.focal_priors {
        let cam = &p.cameras[*ci];
        for (k, name) in cam.model.param_names().iter().enumerate() {
            if name.starts_with('f') {
                c += 0.5 * ((cam.params[k] - f0) / s).powi(2);
            }
        }
    }
    (c, sq, n)
}

/// Most refined intrinsics of one camera (FULL_OPENCV has 12 parameters).
const MAX_K: usize = 12;
type Mat2x6 = nalgebra::SMatrix<f64, 2, 6>;
type Mat2xK = nalgebra::SMatrix<f64, 2, MAX_K>;
type Mat6 = nalgebra::SMatrix<f64, 6, 6>;
type Mat6x3 = nalgebra::SMatrix<f64, 6, 3>;
type Mat6xK = nalgebra::SMatrix<f64, 6, MAX_K>;
type MatKx3 = nalgebra::SMatrix<f64, MAX_K, 3>;
type MatK = nalgebra::SMatrix<f64, MAX_K, MAX_K>;
type Vec6 = nalgebra::SVector<f64, 6>;
type VecK = nalgebra::SVector<f64, MAX_K>;

/// Observations per chunk of the parallel passes. Fixed, so that every sum is taken in the
/// same order at any thread count (byte-identical output).
const CHUNK: usize = 2048;

/// One observation linearised at the current estimate (residual and Jacobians whitened by
/// the observation sigma; `wgt` the robust loss's IRLS weight).
#[derive(Clone, Copy)]
struct Lin {
    valid: bool,
    r: nalgebra::Vector2<f64>,
    wgt: f64,
    /// d r / d (rotation, translation) of the image's pose (zero when the pose is held).
    j_pose: Mat2x6,
    /// d r / d (refined intrinsics), the first `k` columns.
    j_intr: Mat2xK,
    /// d r / d point.
    j_point: nalgebra::Matrix2x3<f64>,
    /// The camera-point blocks of J^T w J: pose-point and intrinsics-point.
    w_pose: Mat6x3,
    w_intr: MatKx3,
}

/// Observation indices grouped by a key (points or images), in observation order.
struct Groups {
    start: Vec<usize>,
    items: Vec<usize>,
}

impl Groups {
    fn new(n: usize, keys: impl Iterator<Item = usize> + Clone) -> Groups {
        let mut start = vec![0usize; n + 1];
        for k in keys.clone() {
            start[k + 1] += 1;
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut items = vec![0; start[n]];
        for (o, k) in keys.enumerate() {
            items[fill[k]] = o;
            fill[k] += 1;
        }
        Groups { start, items }
    }

    fn of(&self, k: usize) -> &[usize] {
        &self.items[self.start[k]..self.start[k + 1]]
    }
}

/// Linearises every observation (in parallel, in order).
fn linearise(p: &Problem, lay: &Layout, o: &BundleOptions) -> Vec<Lin> {
    p.observations
        .par_iter()
        .with_min_len(CHUNK)
        .map(|ob| {
            let inv_sigma = 1.0 / p.sigma_px(ob.point, o);
            let ci = p.pose_camera[ob.image];
            let cam = &p.cameras[ci];
            let pose = &p.poses[ob.image];
            let pc = pose.transform_point(p.points[ob.point]);
            let mut lin = Lin {
                valid: false,
                r: nalgebra::Vector2::zeros(),
                wgt: 0.0,
                j_pose: Mat2x6::zeros(),
                j_intr: Mat2xK::zeros(),
                j_point: nalgebra::Matrix2x3::zeros(),
                w_pose: Mat6x3::zeros(),
                w_intr: MatKx3::zeros(),
            };
            let Some(pr) = cam.project_with_jacobians(pc) else {
                return lin;
            };
            let r = (pr.xy - ob.xy) * inv_sigma;
            let (_, wgt) = o.loss.eval(r.length_squared());
            let dp = d_point(&pr) * inv_sigma;
            lin.valid = true;
            lin.r = nalgebra::Vector2::new(r.x, r.y);
            lin.wgt = wgt;
            lin.j_point = dp * m3(pose.rotation_matrix());
            if lay.pose_offset[ob.image].is_some() {
                let jw = dp * (-skew(pc - pose.translation));
                lin.j_pose.fixed_view_mut::<2, 3>(0, 0).copy_from(&jw);
                lin.j_pose.fixed_view_mut::<2, 3>(0, 3).copy_from(&dp);
                if let Some((img, axis)) = p.fixed_translation
                    && img == ob.image
                {
                    lin.j_pose.column_mut(3 + axis).fill(0.0);
                }
                lin.w_pose = lin.j_pose.transpose() * lin.j_point * wgt;
            }
            if lay.camera_offset[ci].is_some() {
                for (c, &k) in lay.camera_params[ci].iter().enumerate() {
                    lin.j_intr[(0, c)] = pr.d_xy_d_params[k].x * inv_sigma;
                    lin.j_intr[(1, c)] = pr.d_xy_d_params[k].y * inv_sigma;
                }
                lin.w_intr = lin.j_intr.transpose() * lin.j_point * wgt;
            }
            lin
        })
        .collect()
}

/// The camera side of the normal equations before the points are eliminated: per image the
/// pose block, its coupling to its camera's intrinsics and the gradient; per camera the
/// intrinsics block and gradient (priors included).
struct CameraSide {
    pose: Vec<Mat6>,
    pose_intr: Vec<Mat6xK>,
    g_pose: Vec<Vec6>,
    intr: Vec<MatK>,
    g_intr: Vec<VecK>,
}

fn camera_side(p: &Problem, lay: &Layout, lins: &[Lin], by_image: &Groups) -> CameraSide {
    let per_image: Vec<(Mat6, Mat6xK, Vec6)> = (0..p.poses.len())
        .into_par_iter()
        .map(|i| {
            let (mut h, mut hk, mut g) = (Mat6::zeros(), Mat6xK::zeros(), Vec6::zeros());
            if lay.pose_offset[i].is_none() {
                return (h, hk, g);
            }
            for &ob in by_image.of(i) {
                let l = &lins[ob];
                if !l.valid {
                    continue;
                }
                h += l.j_pose.transpose() * l.j_pose * l.wgt;
                g += l.j_pose.transpose() * l.r * l.wgt;
                if lay.camera_offset[p.pose_camera[i]].is_some() {
                    hk += l.j_pose.transpose() * l.j_intr * l.wgt;
                }
            }
            (h, hk, g)
        })
        .collect();
    let mut side = CameraSide {
        pose: per_image.iter().map(|x| x.0).collect(),
        pose_intr: per_image.iter().map(|x| x.1).collect(),
        g_pose: per_image.iter().map(|x| x.2).collect(),
        intr: vec![MatK::zeros(); p.cameras.len()],
        g_intr: vec![VecK::zeros(); p.cameras.len()],
    };
    // Intrinsics: chunked partial sums, added in chunk order.
    if lay.camera_offset.iter().any(Option::is_some) {
        let partial: Vec<Vec<(MatK, VecK)>> = lins
            .par_chunks(CHUNK)
            .enumerate()
            .map(|(c, chunk)| {
                let mut acc = vec![(MatK::zeros(), VecK::zeros()); p.cameras.len()];
                for (k, l) in chunk.iter().enumerate() {
                    let ci = p.pose_camera[p.observations[c * CHUNK + k].image];
                    if l.valid && lay.camera_offset[ci].is_some() {
                        acc[ci].0 += l.j_intr.transpose() * l.j_intr * l.wgt;
                        acc[ci].1 += l.j_intr.transpose() * l.r * l.wgt;
                    }
                }
                acc
            })
            .collect();
        for acc in partial {
            for (ci, (h, g)) in acc.into_iter().enumerate() {
                side.intr[ci] += h;
                side.g_intr[ci] += g;
            }
        }
    }
    for (i, (c0p, s)) in &p.position_priors {
        if lay.pose_offset[*i].is_none() {
            continue;
        }
        let pose = &p.poses[*i];
        let rt = m3(pose.rotation_matrix()).transpose();
        let r = v3((pose.camera_center() - *c0p) / *s);
        let jw = -(rt * skew(pose.translation)) / *s;
        let mut jt = -rt / *s;
        if let Some((img, axis)) = p.fixed_translation
            && img == *i
        {
            jt.column_mut(axis).fill(0.0);
        }
        let mut j = nalgebra::SMatrix::<f64, 3, 6>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&jw);
        j.fixed_view_mut::<3, 3>(0, 3).copy_from(&jt);
        side.pose[*i] += j.transpose() * j;
        side.g_pose[*i] += j.transpose() * r;
    }
    for (ci, (f0, s)) in &p.focal_priors {
        if lay.camera_offset[*ci].is_none() {
            continue;
        }
        let names = p.cameras[*ci].model.param_names();
        for (c, &k) in lay.camera_params[*ci].iter().enumerate() {
            if names[k].starts_with('f') {
                side.intr[*ci][(c, c)] += 1.0 / (s * s);
                side.g_intr[*ci][c] += (p.cameras[*ci].params[k] - f0) / (s * s);
            }
        }
    }
    side
}

/// Runs Levenberg-Marquardt until convergence or `max_iterations`.
///
/// Each iteration linearises every observation once (in parallel), then for each damping
/// tried: the points' 3 x 3 blocks are inverted, the reduced camera system
/// `S = H_cc - W V^-1 W^T` is assembled row block by row block (each image's pose rows from
/// the points it sees, in parallel; the intrinsics rows from chunked sums) and solved by
/// Cholesky (dense, or sparse above `sparse_above` unknowns), and the points are recovered by
/// back-substitution.
pub fn bundle_adjust(p: &mut Problem, o: &BundleOptions) -> BundleReport {
    let start = std::time::Instant::now();
    let lay = layout(p, o.intrinsics);
    assert!(
        lay.camera_params.iter().all(|k| k.len() <= MAX_K),
        "more than {MAX_K} refined intrinsics"
    );
    let (c0, sq0, n0) = cost(p, o);
    let mut report = BundleReport {
        iterations: 0,
        initial_cost: c0,
        final_cost: c0,
        initial_rms_px: (sq0 / n0.max(1) as f64).sqrt(),
        final_rms_px: (sq0 / n0.max(1) as f64).sqrt(),
        converged: false,
        seconds: 0.0,
        intrinsics_covariance: vec![None; p.cameras.len()],
    };
    // The factor of the reduced camera system at the last accepted step (kept only when
    // intrinsics are refined, for their covariance).
    let mut last_factor: Option<Factor> = None;
    let npts = p.points.len();
    let by_point = Groups::new(npts, p.observations.iter().map(|ob| ob.point));
    let by_image = Groups::new(p.poses.len(), p.observations.iter().map(|ob| ob.image));
    let refined_camera = |ci: usize| lay.camera_offset[ci].is_some();
    let mut lambda = o.initial_lambda;
    // The factor a rejected step raises lambda by, doubled at each rejection in a row
    // (Nielsen's schedule; a fixed large factor keeps lambda too high after one rejection in a
    // long curved valley, such as focal length against flying height).
    let mut nu = 2.0;
    let mut current = c0;
    for it in 0..o.max_iterations {
        report.iterations = it + 1;
        let nc = lay.size;
        let lins = linearise(p, &lay, o);
        let side = camera_side(p, &lay, &lins, &by_image);
        // Point blocks and gradients (observations, then the surveyed-point priors).
        let mut point_blocks: Vec<(Matrix3<f64>, Vector3<f64>)> = (0..npts)
            .into_par_iter()
            .with_min_len(256)
            .map(|pi| {
                let (mut h, mut g) = (Matrix3::zeros(), Vector3::zeros());
                for &ob in by_point.of(pi) {
                    let l = &lins[ob];
                    if l.valid {
                        h += l.j_point.transpose() * l.j_point * l.wgt;
                        g += l.j_point.transpose() * l.r * l.wgt;
                    }
                }
                (h, g)
            })
            .collect();
        for (i, (x0, s)) in &p.point_priors {
            point_blocks[*i].0 += Matrix3::identity() / (s * s);
            point_blocks[*i].1 += v3((p.points[*i] - *x0) / (s * s));
        }
        // The undamped camera Hessian (block diagonal: poses, their coupling to their camera's
        // intrinsics, the intrinsics), entry by entry; dense for the dense solver.
        let sparse = nc > o.sparse_above;
        let hcc_entries = |f: &mut dyn FnMut(usize, usize, f64)| {
            for (i, off) in lay.pose_offset.iter().enumerate() {
                let Some(a) = *off else { continue };
                for r in 0..6 {
                    for c in 0..6 {
                        f(a + r, a + c, side.pose[i][(r, c)]);
                    }
                }
                let ci = p.pose_camera[i];
                if let Some(co) = lay.camera_offset[ci] {
                    for r in 0..6 {
                        for c in 0..lay.camera_params[ci].len() {
                            let v = side.pose_intr[i][(r, c)];
                            f(a + r, co + c, v);
                            f(co + c, a + r, v);
                        }
                    }
                }
            }
            for (ci, off) in lay.camera_offset.iter().enumerate() {
                let Some(co) = *off else { continue };
                let k = lay.camera_params[ci].len();
                for r in 0..k {
                    for c in 0..k {
                        f(co + r, co + c, side.intr[ci][(r, c)]);
                    }
                }
            }
        };
        let mut hcc =
            DMatrix::<f64>::zeros(if sparse { 0 } else { nc }, if sparse { 0 } else { nc });
        if !sparse {
            hcc_entries(&mut |r, c, v| hcc[(r, c)] = v);
        }
        let mut gc = DVector::<f64>::zeros(nc);
        for (i, off) in lay.pose_offset.iter().enumerate() {
            let Some(a) = *off else { continue };
            gc.fixed_rows_mut::<6>(a).copy_from(&side.g_pose[i]);
        }
        for (ci, off) in lay.camera_offset.iter().enumerate() {
            let Some(c) = *off else { continue };
            let k = lay.camera_params[ci].len();
            gc.rows_mut(c, k).copy_from(&side.g_intr[ci].rows(0, k));
        }
        // Damped Schur complement, retried with more damping until the cost drops.
        let mut accepted = false;
        let nimg = p.poses.len();
        let ncam = p.cameras.len();
        let any_intr = lay.camera_offset.iter().any(Option::is_some);
        // sum over observations of W_ob x[point] into the camera rows (W_ob = J_c^T w J_p):
        // pose rows per image in parallel, intrinsics rows in chunks added in order.
        let w_times = |x: &[Vector3<f64>]| -> DVector<f64> {
            let mut out = DVector::<f64>::zeros(nc);
            let per_image: Vec<Vec6> = (0..nimg)
                .into_par_iter()
                .map(|i| {
                    let mut v = Vec6::zeros();
                    if lay.pose_offset[i].is_some() {
                        for &ob in by_image.of(i) {
                            v += lins[ob].w_pose * x[p.observations[ob].point];
                        }
                    }
                    v
                })
                .collect();
            for (i, v) in per_image.iter().enumerate() {
                if let Some(a) = lay.pose_offset[i] {
                    let mut r = out.fixed_rows_mut::<6>(a);
                    r += v;
                }
            }
            if any_intr {
                let partial: Vec<Vec<VecK>> = lins
                    .par_chunks(CHUNK)
                    .enumerate()
                    .map(|(c, chunk)| {
                        let mut acc = vec![VecK::zeros(); ncam];
                        for (k, l) in chunk.iter().enumerate() {
                            let ob = &p.observations[c * CHUNK + k];
                            let ci = p.pose_camera[ob.image];
                            if refined_camera(ci) {
                                acc[ci] += l.w_intr * x[ob.point];
                            }
                        }
                        acc
                    })
                    .collect();
                for acc in partial {
                    for (ci, v) in acc.iter().enumerate() {
                        if let Some(c) = lay.camera_offset[ci] {
                            let k = lay.camera_params[ci].len();
                            let mut r = out.rows_mut(c, k);
                            r += v.rows(0, k);
                        }
                    }
                }
            }
            out
        };
        // Per point, sum over its observations of W_ob^T y (y on the camera rows).
        let wt_times = |y: &DVector<f64>| -> Vec<Vector3<f64>> {
            (0..npts)
                .into_par_iter()
                .with_min_len(256)
                .map(|pi| {
                    let mut v = Vector3::zeros();
                    for &ob in by_point.of(pi) {
                        let l = &lins[ob];
                        let i = p.observations[ob].image;
                        if let Some(a) = lay.pose_offset[i] {
                            v += l.w_pose.transpose() * y.fixed_rows::<6>(a);
                        }
                        let ci = p.pose_camera[i];
                        if let Some(c) = lay.camera_offset[ci] {
                            let k = lay.camera_params[ci].len();
                            v += l.w_intr.rows(0, k).transpose() * y.rows(c, k);
                        }
                    }
                    v
                })
                .collect()
        };
        for _ in 0..10 {
            // Inverses of the damped point blocks (None: singular, the point stays).
            let vinv: Vec<Option<Matrix3<f64>>> = point_blocks
                .par_iter()
                .with_min_len(256)
                .map(|(h, _)| {
                    let mut v = *h;
                    for k in 0..3 {
                        v[(k, k)] += lambda * h[(k, k)].max(1e-9);
                    }
                    v.try_inverse()
                })
                .collect();
            // Pose rows: each image's blocks against every image and camera its points see.
            type PoseRow = (BTreeMap<usize, Mat6>, BTreeMap<usize, Mat6xK>);
            let rows: Vec<PoseRow> = (0..nimg)
                .into_par_iter()
                .map(|i| {
                    let mut row: BTreeMap<usize, Mat6> = BTreeMap::new();
                    let mut to_intr: BTreeMap<usize, Mat6xK> = BTreeMap::new();
                    if lay.pose_offset[i].is_none() {
                        return (row, to_intr);
                    }
                    for &ob in by_image.of(i) {
                        let pi = p.observations[ob].point;
                        let Some(vi) = vinv[pi] else { continue };
                        if !lins[ob].valid {
                            continue;
                        }
                        let t = lins[ob].w_pose * vi;
                        for &ob2 in by_point.of(pi) {
                            let l2 = &lins[ob2];
                            if !l2.valid {
                                continue;
                            }
                            let j = p.observations[ob2].image;
                            if lay.pose_offset[j].is_some() {
                                *row.entry(j).or_insert_with(Mat6::zeros) +=
                                    t * l2.w_pose.transpose();
                            }
                            let c2 = p.pose_camera[j];
                            if refined_camera(c2) {
                                *to_intr.entry(c2).or_insert_with(Mat6xK::zeros) +=
                                    t * l2.w_intr.transpose();
                            }
                        }
                    }
                    (row, to_intr)
                })
                .collect();
            // Intrinsics rows against intrinsics (every camera pair a point couples): chunked
            // over points, added in chunk order.
            let mut intr_rows: BTreeMap<(usize, usize), MatK> = BTreeMap::new();
            if any_intr {
                let partial: Vec<BTreeMap<(usize, usize), MatK>> = (0..npts)
                    .collect::<Vec<_>>()
                    .par_chunks(CHUNK)
                    .map(|pts| {
                        let mut acc: BTreeMap<(usize, usize), MatK> = BTreeMap::new();
                        for &pi in pts {
                            let Some(vi) = vinv[pi] else { continue };
                            for &ob in by_point.of(pi) {
                                let ci = p.pose_camera[p.observations[ob].image];
                                if !lins[ob].valid || !refined_camera(ci) {
                                    continue;
                                }
                                let t = lins[ob].w_intr * vi;
                                for &ob2 in by_point.of(pi) {
                                    let c2 = p.pose_camera[p.observations[ob2].image];
                                    if lins[ob2].valid && refined_camera(c2) {
                                        *acc.entry((ci, c2)).or_insert_with(MatK::zeros) +=
                                            t * lins[ob2].w_intr.transpose();
                                    }
                                }
                            }
                        }
                        acc
                    })
                    .collect();
                for h in partial {
                    for (key, m) in h {
                        *intr_rows.entry(key).or_insert_with(MatK::zeros) += m;
                    }
                }
            }
            // The damped camera Hessian less the points' part: the reduced camera system,
            // dense, or as the lower triangle's entries for the sparse factorization.
            let factor = if sparse {
                let mut t: Vec<faer::sparse::Triplet<usize, usize, f64>> = Vec::new();
                let mut push = |r: usize, c: usize, v: f64| {
                    if r >= c {
                        t.push(faer::sparse::Triplet::new(r, c, v));
                    }
                };
                hcc_entries(&mut |r, c, v| {
                    push(r, c, if r == c { v + lambda * v.max(1e-9) } else { v })
                });
                for (i, (row, to_intr)) in rows.iter().enumerate() {
                    let Some(a) = lay.pose_offset[i] else {
                        continue;
                    };
                    for (j, blk) in row {
                        let bj = lay.pose_offset[*j].expect("only adjusted poses have blocks");
                        for r in 0..6 {
                            for c in 0..6 {
                                push(a + r, bj + c, -blk[(r, c)]);
                            }
                        }
                    }
                    for (c2, blk) in to_intr {
                        let co = lay.camera_offset[*c2].expect("only refined cameras have blocks");
                        for r in 0..6 {
                            for c in 0..lay.camera_params[*c2].len() {
                                push(a + r, co + c, -blk[(r, c)]);
                                push(co + c, a + r, -blk[(r, c)]);
                            }
                        }
                    }
                }
                for ((c1, c2), h) in &intr_rows {
                    let (Some(o1), Some(o2)) = (lay.camera_offset[*c1], lay.camera_offset[*c2])
                    else {
                        continue;
                    };
                    for r in 0..lay.camera_params[*c1].len() {
                        for c in 0..lay.camera_params[*c2].len() {
                            push(o1 + r, o2 + c, -h[(r, c)]);
                        }
                    }
                }
                faer::sparse::SparseColMat::<usize, f64>::try_new_from_triplets(nc, nc, &t)
                    .ok()
                    .and_then(|m| m.as_ref().sp_cholesky(faer::Side::Lower).ok())
                    .map(Factor::Sparse)
            } else {
                let mut s = hcc.clone();
                for k in 0..nc {
                    s[(k, k)] += lambda * hcc[(k, k)].max(1e-9);
                }
                for (i, (row, to_intr)) in rows.iter().enumerate() {
                    let Some(a) = lay.pose_offset[i] else {
                        continue;
                    };
                    for (j, blk) in row {
                        let bj = lay.pose_offset[*j].expect("only adjusted poses have blocks");
                        let mut v = s.fixed_view_mut::<6, 6>(a, bj);
                        v -= blk;
                    }
                    for (c2, blk) in to_intr {
                        let c = lay.camera_offset[*c2].expect("only refined cameras have blocks");
                        let k = lay.camera_params[*c2].len();
                        let blk = blk.columns(0, k);
                        let mut v = s.view_mut((a, c), (6, k));
                        v -= blk;
                        let mut v = s.view_mut((c, a), (k, 6));
                        v -= blk.transpose();
                    }
                }
                for ((c1, c2), h) in &intr_rows {
                    let (o1, o2) = (lay.camera_offset[*c1], lay.camera_offset[*c2]);
                    let (Some(o1), Some(o2)) = (o1, o2) else {
                        continue;
                    };
                    let (k1, k2) = (lay.camera_params[*c1].len(), lay.camera_params[*c2].len());
                    let mut v = s.view_mut((o1, o2), (k1, k2));
                    v -= h.view((0, 0), (k1, k2));
                }
                nalgebra::Cholesky::new(s).map(Factor::Dense)
            };
            let Some(chol) = factor else {
                lambda *= 10.0;
                continue;
            };
            // Solves the damped system [A W; W^T V] [dc; dp] = [bc; bp] through S.
            let solve = |bc: &DVector<f64>, bp: &[Vector3<f64>]| {
                let vb: Vec<Vector3<f64>> = bp
                    .iter()
                    .zip(&vinv)
                    .map(|(b, vi)| vi.map_or(Vector3::zeros(), |vi| vi * b))
                    .collect();
                let dc = chol.solve(&(bc - w_times(&vb)));
                let wt = wt_times(&dc);
                let dp: Vec<Vector3<f64>> = (0..npts)
                    .map(|pi| vinv[pi].map_or(Vector3::zeros(), |vi| vi * (bp[pi] - wt[pi])))
                    .collect();
                (dc, dp)
            };
            let bc = -&gc;
            let bp: Vec<Vector3<f64>> = point_blocks.iter().map(|(_, g)| -g).collect();
            let (dc, dp) = solve(&bc, &bp);
            let mut trial = p.clone();
            for (i, off) in lay.pose_offset.iter().enumerate() {
                let Some(off) = off else { continue };
                let dw = DVec3::new(dc[*off], dc[off + 1], dc[off + 2]);
                let mut dt = DVec3::new(dc[off + 3], dc[off + 4], dc[off + 5]);
                if let Some((img, axis)) = p.fixed_translation
                    && img == i
                {
                    dt[axis] = 0.0;
                }
                let pose = &mut trial.poses[i];
                pose.rotation = (DQuat::from_scaled_axis(dw) * pose.rotation).normalize();
                pose.translation += dt;
            }
            for (ci, off) in lay.camera_offset.iter().enumerate() {
                let Some(off) = off else { continue };
                for (c, &k) in lay.camera_params[ci].iter().enumerate() {
                    trial.cameras[ci].params[k] += dc[off + c];
                }
            }
            for (pi, d) in dp.iter().enumerate() {
                trial.points[pi] += DVec3::new(d.x, d.y, d.z);
            }
            let (c, _, _) = cost(&trial, o);
            if c < current {
                let decrease = (current - c) / current.max(1e-300);
                let step =
                    (dc.norm_squared() + dp.iter().map(|d| d.norm_squared()).sum::<f64>()).sqrt();
                let size = (p
                    .poses
                    .iter()
                    .map(|q| q.translation.length_squared())
                    .sum::<f64>()
                    + p.points.iter().map(|x| x.length_squared()).sum::<f64>()
                    + (0..p.cameras.len())
                        .flat_map(|ci| lay.camera_params[ci].iter().map(move |&k| (ci, k)))
                        .map(|(ci, k)| p.cameras[ci].params[k].powi(2))
                        .sum::<f64>())
                .sqrt();
                *p = trial;
                if any_intr {
                    last_factor = Some(chol);
                }
                current = c;
                lambda = (lambda / 3.0).max(1e-12);
                nu = 2.0;
                accepted = true;
                // Relative progress stalled, the step is negligible, or the residuals are at
                // rounding level.
                if decrease < o.function_tolerance
                    || step <= o.parameter_tolerance * (size + o.parameter_tolerance)
                    || current < 1e-18 * p.observations.len() as f64
                {
                    report.converged = true;
                }
                break;
            }
            lambda *= nu;
            nu *= 2.0;
        }
        if !accepted || report.converged {
            report.converged = true;
            break;
        }
    }
    if let Some(chol) = last_factor {
        for (ci, off) in lay.camera_offset.iter().enumerate() {
            let Some(c) = *off else { continue };
            let k = lay.camera_params[ci].len();
            let mut e = DMatrix::<f64>::zeros(lay.size, k);
            for j in 0..k {
                e[(c + j, j)] = 1.0;
            }
            let x = chol.solve_columns(&e);
            report.intrinsics_covariance[ci] = Some(x.rows(c, k).into_owned());
        }
    }
    let (c, sq, n) = cost(p, o);
    report.final_cost = c;
    report.final_rms_px = (sq / n.max(1) as f64).sqrt();
    report.seconds = start.elapsed().as_secs_f64();
    report
}

/// Structure only: each point re-estimated with the cameras held (Gauss-Newton under the
/// options' loss, `iterations` steps at most, a step kept only if it lowers the point's cost).
/// Run after the observations moved (track refinement), so that the joint adjustment starts
/// from points that fit them instead of spending its iterations on 3-parameter blocks.
/// Returns the points whose cost dropped.
pub fn adjust_points(p: &mut Problem, o: &BundleOptions, iterations: usize) -> usize {
    let by_point = Groups::new(p.points.len(), p.observations.iter().map(|ob| ob.point));
    let point_cost = |p: &Problem, pi: usize, x: DVec3| -> f64 {
        let inv_s2 = p.sigma_px(pi, o).powi(-2);
        by_point
            .of(pi)
            .iter()
            .map(|&ob| {
                let ob = &p.observations[ob];
                let cam = &p.cameras[p.pose_camera[ob.image]];
                match cam.img_from_cam(p.poses[ob.image].transform_point(x)) {
                    Some(xy) => o.loss.eval((xy - ob.xy).length_squared() * inv_s2).0,
                    None => o.loss.eval(1e6).0,
                }
            })
            .sum::<f64>()
            + p.point_priors
                .get(&pi)
                .map_or(0.0, |(x0, s)| ((x - *x0) / *s).length_squared())
    };
    let updated: Vec<Option<DVec3>> = (0..p.points.len())
        .into_par_iter()
        .with_min_len(256)
        .map(|pi| {
            let mut x = p.points[pi];
            let inv_s2 = p.sigma_px(pi, o).powi(-2);
            let mut current = point_cost(p, pi, x);
            let mut moved = false;
            for _ in 0..iterations {
                let (mut h, mut g) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros());
                for &ob in by_point.of(pi) {
                    let ob = &p.observations[ob];
                    let cam = &p.cameras[p.pose_camera[ob.image]];
                    let pose = &p.poses[ob.image];
                    let Some(pr) = cam.project_with_jacobians(pose.transform_point(x)) else {
                        continue;
                    };
                    let r = pr.xy - ob.xy;
                    let (_, w) = o.loss.eval(r.length_squared() * inv_s2);
                    let dp = d_point(&pr) * m3(pose.rotation_matrix());
                    let wr = w * inv_s2;
                    h += dp.transpose() * dp * wr;
                    g += dp.transpose() * nalgebra::Vector2::new(r.x, r.y) * wr;
                }
                if let Some((x0, s)) = p.point_priors.get(&pi) {
                    h += Matrix3::identity() / (s * s);
                    g += v3((x - *x0) / (s * s));
                }
                let Some(step) = h.try_inverse().map(|hi| -(hi * g)) else {
                    break;
                };
                let trial = x + DVec3::new(step.x, step.y, step.z);
                let c = point_cost(p, pi, trial);
                if c >= current {
                    break;
                }
                let small = step.norm() <= 1e-9 * (x.length() + 1e-9);
                x = trial;
                current = c;
                moved = true;
                if small {
                    break;
                }
            }
            moved.then_some(x)
        })
        .collect();
    let mut n = 0;
    for (x, u) in p.points.iter_mut().zip(updated) {
        if let Some(u) = u {
            *x = u;
            n += 1;
        }
    }
    n
}

/// The seeded generator of the synthetic problems (a 64-bit LCG, uniform in [0, 1)).
pub fn lcg(s: &mut u64) -> f64 {
    *s = s
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*s >> 11) as f64 / (1u64 << 53) as f64
}

/// Every point of `p` observed, exactly, in every image (of its camera) it projects into;
/// every pose free.
pub(crate) fn observe_all(p: &mut Problem) {
    p.observations.clear();
    for (i, pose) in p.poses.iter().enumerate() {
        let cam = &p.cameras[p.pose_camera[i]];
        for (j, x) in p.points.iter().enumerate() {
            if let Some(xy) = cam.img_from_cam(pose.transform_point(*x))
                && cam.contains(xy)
            {
                p.observations.push(Observation {
                    image: i,
                    point: j,
                    xy,
                });
            }
        }
    }
    p.fixed_poses = vec![false; p.poses.len()];
}

/// A noise-free problem for tests and benchmarks: eight nadir cameras (OPENCV, 1000 x 800)
/// over 300 points on wavy ground, every visible point observed.
pub fn synthetic_problem() -> Problem {
    let cam = Camera::new(
        CameraId(1),
        CameraModel::OpenCv,
        1000,
        800,
        vec![900.0, 900.0, 500.0, 400.0, -0.03, 0.005, 0.0005, -0.0003],
    )
    .unwrap();
    let mut s = 1u64;
    let mut p = Problem {
        cameras: vec![cam.clone()],
        ..Default::default()
    };
    for k in 0..8 {
        let c = DVec3::new((k % 4) as f64 * 4.0, (k / 4) as f64 * 5.0, 20.0);
        let rot =
            DQuat::from_rotation_x(std::f64::consts::PI) * DQuat::from_rotation_z(0.1 * k as f64);
        p.poses.push(Rigid3::cam_from_world_from_center(c, rot));
        p.pose_camera.push(0);
    }
    for _ in 0..300 {
        let x = DVec3::new(lcg(&mut s) * 24.0 - 6.0, lcg(&mut s) * 20.0 - 5.0, 0.0);
        let x = DVec3::new(x.x, x.y, (x.x * 0.3).sin() + (x.y * 0.2).cos());
        p.points.push(x);
    }
    observe_all(&mut p);
    p
}

/// A larger noise-free problem for benchmarks: `cols x rows` nadir cameras 4 m apart at 20 m
/// (the synthetic problem's camera), over wavy ground with `points` points spread over the
/// block, every visible point observed. Neighbouring images share points, distant ones none:
/// the reduced camera system is banded, the case the sparse factorization is for.
pub fn synthetic_block(cols: usize, rows: usize, points: usize) -> Problem {
    let cam = synthetic_problem().cameras[0].clone();
    let mut s = 3u64;
    let mut p = Problem {
        cameras: vec![cam.clone()],
        ..Default::default()
    };
    for k in 0..cols * rows {
        let c = DVec3::new((k % cols) as f64 * 4.0, (k / cols) as f64 * 4.0, 20.0);
        let rot = DQuat::from_rotation_x(std::f64::consts::PI);
        p.poses.push(Rigid3::cam_from_world_from_center(c, rot));
        p.pose_camera.push(0);
    }
    let (w, h) = (cols as f64 * 4.0 + 8.0, rows as f64 * 4.0 + 8.0);
    for _ in 0..points {
        let (x, y) = (lcg(&mut s) * w - 6.0, lcg(&mut s) * h - 6.0);
        p.points
            .push(DVec3::new(x, y, (x * 0.3).sin() + (y * 0.2).cos()));
    }
    observe_all(&mut p);
    p
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn perturb(p: &mut Problem, seed: u64) {
        let mut s = seed;
        for pose in p.poses.iter_mut() {
            let dw = DVec3::new(lcg(&mut s) - 0.5, lcg(&mut s) - 0.5, lcg(&mut s) - 0.5) * 0.01;
            pose.rotation = (DQuat::from_scaled_axis(dw) * pose.rotation).normalize();
            pose.translation +=
                DVec3::new(lcg(&mut s) - 0.5, lcg(&mut s) - 0.5, lcg(&mut s) - 0.5) * 0.3;
        }
        for x in p.points.iter_mut() {
            *x += DVec3::new(lcg(&mut s) - 0.5, lcg(&mut s) - 0.5, lcg(&mut s) - 0.5) * 0.2;
        }
    }

    /// Adjusts focal lengths and radial terms by least squares from a start more than 5 px
    /// off to an exact fit.
    fn converge_focal_radial(p: &mut Problem) -> BundleReport {
        let r = bundle_adjust(
            p,
            &BundleOptions {
                intrinsics: IntrinsicsMode::FocalRadial,
                loss: Loss::Trivial,
                ..Default::default()
            },
        );
        assert!(r.initial_rms_px > 5.0, "{r:?}");
        assert!(r.final_rms_px < 1e-6, "{r:?}");
        r
    }

    #[test]
    fn converges_from_a_perturbed_start_to_the_truth() {
        let truth = synthetic_problem();
        let mut p = truth.clone();
        // Gauge: the first pose and one translation coordinate of the second held.
        p.fixed_poses[0] = true;
        p.fixed_translation = Some((1, 0));
        perturb(&mut p, 7);
        p.poses[0] = truth.poses[0];
        p.poses[1].translation.x = truth.poses[1].translation.x;
        p.cameras[0].params[0] *= 1.01;
        p.cameras[0].params[1] *= 1.01;
        p.cameras[0].params[4] = 0.0;
        let r = converge_focal_radial(&mut p);
        for (a, b) in p.poses.iter().zip(&truth.poses) {
            assert!((a.camera_center() - b.camera_center()).length() < 1e-6);
        }
        // Focal length and flying height trade off over nearly flat ground: looser, but exact
        // to 1e-7 relative.
        assert!(
            (p.cameras[0].params[0] / 900.0 - 1.0).abs() < 1e-6,
            "{:?} {r:?}",
            p.cameras[0].params
        );
        assert!((p.cameras[0].params[4] + 0.03).abs() < 1e-6);
        assert!(r.converged && r.iterations < 50, "{r:?}");
    }

    #[test]
    fn per_image_intrinsics_converge_to_each_images_own_camera() {
        // Eight images, each its own camera: focal lengths 880..950 px and radial terms that
        // differ. Started from one shared camera, each must reach its own.
        let mut truth = synthetic_problem();
        let base = truth.cameras[0].clone();
        truth.cameras = (0..8)
            .map(|k| {
                let mut c = base.clone();
                c.id = CameraId(k as u32 + 1);
                c.params[0] = 880.0 + 10.0 * k as f64;
                c.params[1] = c.params[0];
                c.params[4] = -0.03 + 0.005 * k as f64;
                c
            })
            .collect();
        truth.pose_camera = (0..8).collect();
        observe_all(&mut truth);
        let mut p = truth.clone();
        perturb(&mut p, 5);
        for (i, pose) in truth.poses.iter().enumerate() {
            p.position_priors.insert(i, (pose.camera_center(), 0.01));
        }
        for c in p.cameras.iter_mut() {
            c.params[..2].fill(900.0);
            c.params[4] = -0.03;
        }
        let r = converge_focal_radial(&mut p);
        // Exact to 1e-6 relative, as the shared camera's test (focal length and flying height
        // trade off over nearly flat ground); the cameras are 10 px and 0.005 apart.
        for (a, b) in p.cameras.iter().zip(&truth.cameras) {
            assert!(
                (a.params[0] / b.params[0] - 1.0).abs() < 1e-6,
                "{a:?} {b:?}"
            );
            assert!((a.params[4] - b.params[4]).abs() < 1e-6, "{a:?} {b:?}");
        }
        assert_eq!(r.intrinsics_covariance.len(), 8);
    }

    #[test]
    fn a_points_own_sigma_sets_the_weight_of_its_observations() {
        // One point's observation in image 3 is 2 px off. Weighted as the others (1 px) it
        // pulls image 3's pose; as a point with sigma 100 px (a GCP's clicks), 10^4 times less.
        let truth = synthetic_problem();
        let shift = |sigma: Option<f64>| {
            let mut p = truth.clone();
            p.fixed_poses[0] = true;
            p.fixed_translation = Some((1, 0));
            let k = p
                .observations
                .iter()
                .position(|o| o.image == 3)
                .expect("image 3 sees points");
            let point = p.observations[k].point;
            p.observations[k].xy.x += 2.0;
            if let Some(s) = sigma {
                p.point_sigma_px.insert(point, s);
            }
            bundle_adjust(
                &mut p,
                &BundleOptions {
                    loss: Loss::Trivial,
                    ..Default::default()
                },
            );
            (p.poses[3].camera_center() - truth.poses[3].camera_center()).length()
        };
        let (equal, loose) = (shift(None), shift(Some(100.0)));
        assert!(equal > 1e-5, "{equal}");
        assert!(loose < equal * 1e-3, "{loose} vs {equal}");
    }

    #[test]
    fn priors_put_the_solution_in_the_world_frame() {
        let truth = synthetic_problem();
        let mut p = truth.clone();
        perturb(&mut p, 11);
        for (i, pose) in truth.poses.iter().enumerate() {
            p.position_priors.insert(i, (pose.camera_center(), 0.01));
        }
        p.point_priors.insert(5, (truth.points[5], 0.005));
        let r = bundle_adjust(&mut p, &BundleOptions::default());
        assert!(r.final_rms_px < 1e-6, "{r:?}");
        for (a, b) in p.poses.iter().zip(&truth.poses) {
            assert!((a.camera_center() - b.camera_center()).length() < 1e-6);
        }
    }

    #[test]
    fn a_focal_prior_pulls_the_focal_length_where_the_images_cannot() {
        // With every observation exact, a prior 50 px away with sigma 0.05 px outweighs the
        // images: the adjusted focal length must land on the prior (a wrong gradient sign or a
        // missing Hessian term would leave it at 900 or diverge).
        let truth = synthetic_problem();
        let mut p = truth.clone();
        p.fixed_poses[0] = true;
        p.fixed_translation = Some((1, 0));
        p.focal_priors.insert(0, (950.0, 0.05));
        let r = bundle_adjust(
            &mut p,
            &BundleOptions {
                intrinsics: IntrinsicsMode::Focal,
                loss: Loss::Trivial,
                max_iterations: 100,
                ..Default::default()
            },
        );
        let (fx, fy) = p.cameras[0].focal();
        assert!(
            (fx - 950.0).abs() < 1.0 && (fy - 950.0).abs() < 1.0,
            "{fx} {fy} {r:?}"
        );
        // And a prior at the truth keeps it there.
        let mut q = truth.clone();
        q.fixed_poses[0] = true;
        q.fixed_translation = Some((1, 0));
        perturb(&mut q, 3);
        q.poses[0] = truth.poses[0];
        q.poses[1].translation.x = truth.poses[1].translation.x;
        q.focal_priors.insert(0, (900.0, 1.0));
        bundle_adjust(
            &mut q,
            &BundleOptions {
                intrinsics: IntrinsicsMode::Focal,
                loss: Loss::Trivial,
                ..Default::default()
            },
        );
        assert!((q.cameras[0].focal().0 - 900.0).abs() < 1e-3);
    }

    #[test]
    fn the_sparse_factorization_takes_the_dense_ones_steps() {
        // Poses, intrinsics (focal and radial), GNSS and point priors: every kind of block of
        // the reduced camera system, solved once dense and once sparse.
        let truth = synthetic_problem();
        let mut p = truth.clone();
        perturb(&mut p, 13);
        p.cameras[0].params[4] = 0.0;
        for (i, pose) in truth.poses.iter().enumerate() {
            p.position_priors.insert(i, (pose.camera_center(), 0.05));
        }
        p.point_priors.insert(3, (truth.points[3], 0.01));
        p.focal_priors.insert(0, (900.0, 45.0));
        let o = BundleOptions {
            intrinsics: IntrinsicsMode::FocalRadial,
            max_iterations: 8,
            ..Default::default()
        };
        let mut dense = p.clone();
        let rd = bundle_adjust(
            &mut dense,
            &BundleOptions {
                sparse_above: usize::MAX,
                ..o.clone()
            },
        );
        let mut sparse = p.clone();
        let rs = bundle_adjust(
            &mut sparse,
            &BundleOptions {
                sparse_above: 0,
                ..o.clone()
            },
        );
        assert_eq!(rd.iterations, rs.iterations);
        assert!(rs.final_rms_px < 0.01 * rs.initial_rms_px, "{rs:?}");
        assert!(
            (rd.final_cost - rs.final_cost).abs() <= 1e-9 * rd.initial_cost,
            "{rd:?} {rs:?}"
        );
        for (a, b) in dense.poses.iter().zip(&sparse.poses) {
            assert!((a.camera_center() - b.camera_center()).length() < 1e-9);
        }
        for (a, b) in dense.cameras[0]
            .params
            .iter()
            .zip(&sparse.cameras[0].params)
        {
            assert!((a - b).abs() < 1e-9 * a.abs().max(1.0), "{a} {b}");
        }
        let (cd, cs) = (
            rd.intrinsics_covariance[0].as_ref().unwrap(),
            rs.intrinsics_covariance[0].as_ref().unwrap(),
        );
        // Focal length against flying height makes this block ill-conditioned (variances of
        // 231 px^2 against 6e-5): the two orderings of the factorization agree to 1e-6.
        assert!((cd - cs).norm() < 1e-5 * cd.norm(), "{cd} {cs}");
    }

    #[test]
    fn a_robust_loss_resists_outliers() {
        let truth = synthetic_problem();
        let mut p = truth.clone();
        p.fixed_poses[0] = true;
        p.fixed_translation = Some((1, 0));
        // Every 20th observation 30 px off.
        for (k, ob) in p.observations.iter_mut().enumerate() {
            if k % 20 == 0 {
                ob.xy.x += 30.0;
            }
        }
        let mut plain = p.clone();
        bundle_adjust(
            &mut p,
            &BundleOptions {
                loss: Loss::Cauchy { delta: 1.0 },
                ..Default::default()
            },
        );
        bundle_adjust(
            &mut plain,
            &BundleOptions {
                loss: Loss::Trivial,
                ..Default::default()
            },
        );
        let err = |q: &Problem| {
            q.poses
                .iter()
                .zip(&truth.poses)
                .map(|(a, b)| (a.camera_center() - b.camera_center()).length())
                .fold(0.0, f64::max)
        };
        assert!(
            err(&p) < 0.2 * err(&plain),
            "robust {} vs plain {}",
            err(&p),
            err(&plain)
        );
    }
}
