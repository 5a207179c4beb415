//! Bundle adjustment: Levenberg-Marquardt on reprojection errors with analytic Jacobians
//! (`geometry::Camera::project_with_jacobians`), the points eliminated by the Schur complement
//! and the reduced camera system solved by dense Cholesky (nalgebra), robust losses by
//! iteratively reweighted least squares, intrinsics fixed or refined per camera, GNSS
//! camera-centre priors and surveyed (GCP) point priors with their sigmas.
//!
//! Parameterisation: a pose is updated as `R <- exp(dw) R`, `t <- t + dt` (so
//! `d p_cam / d dw = -[R X]x`); points in world coordinates. Residuals are divided by their
//! sigma (pixels for observations, metres for priors), so the cost is dimensionless.

use geometry::{Camera, CameraId, CameraModel, Rigid3};
use glam::{DMat3, DQuat, DVec2, DVec3};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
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
    /// Stop when the relative cost decrease falls below this.
    pub function_tolerance: f64,
    pub initial_lambda: f64,
}

impl Default for BundleOptions {
    fn default() -> Self {
        BundleOptions {
            max_iterations: 50,
            intrinsics: IntrinsicsMode::Fixed,
            loss: Loss::Cauchy { delta: 1.0 },
            observation_sigma_px: 1.0,
            function_tolerance: 1e-10,
            initial_lambda: 1e-4,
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
}

fn skew(v: DVec3) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

fn m3(m: DMat3) -> Matrix3<f64> {
    Matrix3::from_column_slice(&m.to_cols_array())
}

fn v3(v: DVec3) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// The refined parameter indices of a camera under a mode.
fn refined_params(c: &Camera, mode: IntrinsicsMode) -> Vec<usize> {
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
    let (mut c, mut sq, mut n) = (0.0, 0.0, 0);
    for ob in &p.observations {
        let cam = &p.cameras[p.pose_camera[ob.image]];
        let pc = p.poses[ob.image].transform_point(p.points[ob.point]);
        match cam.img_from_cam(pc) {
            Some(xy) => {
                let e2 = (xy - ob.xy).length_squared();
                sq += e2;
                n += 1;
                c += 0.5
                    * o.loss
                        .eval(e2 / (o.observation_sigma_px * o.observation_sigma_px))
                        .0;
            }
            // A point behind a camera costs like a large outlier.
            None => c += 0.5 * o.loss.eval(1e6).0,
        }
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

/// One camera-side Jacobian block of an observation: (offset, 2 x len columns).
type Block = (usize, DMatrix<f64>);

/// Runs Levenberg-Marquardt until convergence or `max_iterations`.
pub fn bundle_adjust(p: &mut Problem, o: &BundleOptions) -> BundleReport {
    let start = std::time::Instant::now();
    let lay = layout(p, o.intrinsics);
    let (c0, sq0, n0) = cost(p, o);
    let mut report = BundleReport {
        iterations: 0,
        initial_cost: c0,
        final_cost: c0,
        initial_rms_px: (sq0 / n0.max(1) as f64).sqrt(),
        final_rms_px: (sq0 / n0.max(1) as f64).sqrt(),
        converged: false,
        seconds: 0.0,
    };
    let npts = p.points.len();
    let mut lambda = o.initial_lambda;
    let mut current = c0;
    let inv_sigma = 1.0 / o.observation_sigma_px;
    for it in 0..o.max_iterations {
        report.iterations = it + 1;
        // Normal equations.
        let nc = lay.size;
        let mut hcc = DMatrix::<f64>::zeros(nc, nc);
        let mut gc = DVector::<f64>::zeros(nc);
        let mut hpp = vec![Matrix3::<f64>::zeros(); npts];
        let mut gp = vec![Vector3::<f64>::zeros(); npts];
        // Per point: camera-side blocks of J_c^T w J_p, keyed by offset.
        let mut w: Vec<BTreeMap<usize, DMatrix<f64>>> = vec![BTreeMap::new(); npts];
        for ob in &p.observations {
            let ci = p.pose_camera[ob.image];
            let cam = &p.cameras[ci];
            let pose = &p.poses[ob.image];
            let x = p.points[ob.point];
            let pc = pose.transform_point(x);
            let Some(pr) = cam.project_with_jacobians(pc) else {
                continue;
            };
            let r = (pr.xy - ob.xy) * inv_sigma;
            let (_, wgt) = o.loss.eval(r.length_squared());
            let dp = nalgebra::Matrix2x3::new(
                pr.d_xy_d_point[0].x,
                pr.d_xy_d_point[0].y,
                pr.d_xy_d_point[0].z,
                pr.d_xy_d_point[1].x,
                pr.d_xy_d_point[1].y,
                pr.d_xy_d_point[1].z,
            ) * inv_sigma;
            let rv = nalgebra::Vector2::new(r.x, r.y);
            let jpt = dp * m3(pose.rotation_matrix());
            let mut blocks: Vec<Block> = Vec::with_capacity(2);
            if let Some(off) = lay.pose_offset[ob.image] {
                let jw = dp * (-skew(pc - pose.translation));
                let mut j = DMatrix::<f64>::zeros(2, 6);
                j.view_mut((0, 0), (2, 3)).copy_from(&jw);
                j.view_mut((0, 3), (2, 3)).copy_from(&dp);
                if let Some((img, axis)) = p.fixed_translation
                    && img == ob.image
                {
                    j.column_mut(3 + axis).fill(0.0);
                }
                blocks.push((off, j));
            }
            if let Some(off) = lay.camera_offset[ci] {
                let ks = &lay.camera_params[ci];
                let mut j = DMatrix::<f64>::zeros(2, ks.len());
                for (c, &k) in ks.iter().enumerate() {
                    j[(0, c)] = pr.d_xy_d_params[k].x * inv_sigma;
                    j[(1, c)] = pr.d_xy_d_params[k].y * inv_sigma;
                }
                blocks.push((off, j));
            }
            for (a, ja) in &blocks {
                gc.rows_mut(*a, ja.ncols())
                    .axpy(wgt, &(ja.transpose() * rv), 1.0);
                for (b, jb) in &blocks {
                    let mut v = hcc.view_mut((*a, *b), (ja.ncols(), jb.ncols()));
                    v += ja.transpose() * jb * wgt;
                }
                let wab = ja.transpose() * jpt * wgt;
                w[ob.point]
                    .entry(*a)
                    .and_modify(|m| *m += &wab)
                    .or_insert_with(|| DMatrix::from_iterator(wab.nrows(), 3, wab.iter().copied()));
            }
            hpp[ob.point] += jpt.transpose() * jpt * wgt;
            gp[ob.point] += jpt.transpose() * rv * wgt;
        }
        for (i, (c0p, s)) in &p.position_priors {
            let Some(off) = lay.pose_offset[*i] else {
                continue;
            };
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
            let mut j = DMatrix::<f64>::zeros(3, 6);
            j.view_mut((0, 0), (3, 3)).copy_from(&jw);
            j.view_mut((0, 3), (3, 3)).copy_from(&jt);
            let mut v = hcc.view_mut((off, off), (6, 6));
            v += j.transpose() * &j;
            gc.rows_mut(off, 6).axpy(1.0, &(j.transpose() * r), 1.0);
        }
        for (i, (x0, s)) in &p.point_priors {
            hpp[*i] += Matrix3::identity() / (s * s);
            gp[*i] += v3((p.points[*i] - *x0) / (s * s));
        }
        for (ci, (f0, s)) in &p.focal_priors {
            let Some(off) = lay.camera_offset[*ci] else {
                continue;
            };
            let names = p.cameras[*ci].model.param_names();
            for (c, &k) in lay.camera_params[*ci].iter().enumerate() {
                if names[k].starts_with('f') {
                    hcc[(off + c, off + c)] += 1.0 / (s * s);
                    gc[off + c] += (p.cameras[*ci].params[k] - f0) / (s * s);
                }
            }
        }
        // Damped Schur complement, retried with more damping until the cost drops.
        let mut accepted = false;
        for _ in 0..10 {
            let mut s = hcc.clone();
            for k in 0..nc {
                s[(k, k)] += lambda * hcc[(k, k)].max(1e-9);
            }
            let mut b = -gc.clone();
            let mut vinv = vec![Matrix3::<f64>::zeros(); npts];
            for pi in 0..npts {
                let mut v = hpp[pi];
                for k in 0..3 {
                    v[(k, k)] += lambda * hpp[pi][(k, k)].max(1e-9);
                }
                let Some(vi) = v.try_inverse() else { continue };
                vinv[pi] = vi;
                let blocks: Vec<(&usize, &DMatrix<f64>)> = w[pi].iter().collect();
                for (a, wa) in &blocks {
                    let wav = *wa * vi;
                    b.rows_mut(**a, wa.nrows()).axpy(1.0, &(&wav * gp[pi]), 1.0);
                    for (bb, wb) in &blocks {
                        let mut view = s.view_mut((**a, **bb), (wa.nrows(), wb.nrows()));
                        view -= &wav * wb.transpose();
                    }
                }
            }
            let Some(chol) = nalgebra::Cholesky::new(s) else {
                lambda *= 10.0;
                continue;
            };
            let dc = chol.solve(&b);
            // Back-substitution for the points.
            let mut dp = vec![Vector3::<f64>::zeros(); npts];
            for pi in 0..npts {
                let mut rhs = -gp[pi];
                for (a, wa) in &w[pi] {
                    rhs -= wa.transpose() * dc.rows(*a, wa.nrows());
                }
                dp[pi] = vinv[pi] * rhs;
            }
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
                *p = trial;
                current = c;
                lambda = (lambda / 3.0).max(1e-12);
                accepted = true;
                // Relative progress stalled, or the residuals are at rounding level.
                if decrease < o.function_tolerance || current < 1e-18 * p.observations.len() as f64
                {
                    report.converged = true;
                }
                break;
            }
            lambda *= 4.0;
        }
        if !accepted || report.converged {
            report.converged = true;
            break;
        }
    }
    let (c, sq, n) = cost(p, o);
    report.final_cost = c;
    report.final_rms_px = (sq / n.max(1) as f64).sqrt();
    report.seconds = start.elapsed().as_secs_f64();
    report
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
    let lcg = |s: &mut u64| {
        *s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*s >> 11) as f64 / (1u64 << 53) as f64
    };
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
    for (i, pose) in p.poses.iter().enumerate() {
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
    p
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub fn lcg(s: &mut u64) -> f64 {
        *s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*s >> 11) as f64 / (1u64 << 53) as f64
    }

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
        let r = bundle_adjust(
            &mut p,
            &BundleOptions {
                intrinsics: IntrinsicsMode::FocalRadial,
                loss: Loss::Trivial,
                ..Default::default()
            },
        );
        assert!(r.initial_rms_px > 5.0, "{r:?}");
        assert!(r.final_rms_px < 1e-6, "{r:?}");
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
