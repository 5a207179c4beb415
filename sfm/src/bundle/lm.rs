//! The Levenberg-Marquardt driver of the joint adjustment and the structure-only refinement
//! of the points.

use super::factor::Factor;
use super::linearise::{
    Groups, Layout, Lin, Linearised, MAX_K, cost, d_point, layout, linearise, m3, v3,
};
use super::problem::{BundleOptions, BundleReport, Problem};
use super::schur::{NormalEquations, PointsPart, damped_point_inverses};
use glam::{DQuat, DVec3};
use nalgebra::{DVector, Matrix3, Vector3};
use rayon::prelude::*;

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
    let by_point = Groups::new(p.points.len(), p.observations.iter().map(|ob| ob.point));
    let by_image = Groups::new(p.poses.len(), p.observations.iter().map(|ob| ob.image));
    let mut damping = Damping::new(o.initial_lambda);
    let mut current = c0;
    let mut lins = Vec::new();
    for it in 0..o.max_iterations {
        report.iterations = it + 1;
        linearise(p, &lay, o, &mut lins);
        let obs = Linearised {
            p,
            lay: &lay,
            prior_loss: o.prior_loss,
            lins: &lins,
            by_point: &by_point,
            by_image: &by_image,
        };
        let eq = NormalEquations::new(obs, o.sparse_above);
        let Some(step) = damped_step(&eq, o, &mut damping, current) else {
            report.converged = true;
            break;
        };
        *p = step.trial;
        if lay.refines_intrinsics() {
            last_factor = Some(step.factor);
        }
        current = step.cost;
        if step.converged {
            report.converged = true;
            break;
        }
    }
    if let Some(chol) = undamped_factor(p, &lay, o, &by_point, &by_image, &mut lins).or(last_factor)
    {
        report.intrinsics_covariance = chol.intrinsics_covariance(&lay, p.cameras.len());
    }
    let (c, sq, n) = cost(p, o);
    report.final_cost = c;
    report.final_rms_px = (sq / n.max(1) as f64).sqrt();
    report.seconds = start.elapsed().as_secs_f64();
    report
}

/// The Levenberg-Marquardt damping and the factor a rejected step raises it by, doubled at
/// each rejection in a row (Nielsen's schedule; a fixed large factor keeps lambda too high
/// after one rejection in a long curved valley, such as focal length against flying height).
struct Damping {
    lambda: f64,
    nu: f64,
}

impl Damping {
    fn new(lambda: f64) -> Damping {
        Damping { lambda, nu: 2.0 }
    }

    fn accept(&mut self) {
        self.lambda = (self.lambda / 3.0).max(1e-12);
        self.nu = 2.0;
    }

    fn reject(&mut self) {
        self.lambda *= self.nu;
        self.nu *= 2.0;
    }

    /// The damped system was not positive definite.
    fn singular(&mut self) {
        self.lambda *= 10.0;
    }
}

/// An accepted step: the moved problem, its cost, the factor it was solved with, and whether
/// the adjustment has converged.
struct Step {
    trial: Problem,
    cost: f64,
    factor: Factor,
    converged: bool,
}

/// The reduced camera system at the solution without damping, for the intrinsics' covariance:
/// the last step's factor carries Levenberg-Marquardt's `lambda * diag(H)`, which on a
/// direction the data leave free (a nadir block at one height trades focal length against
/// depth) is information the data never gave. `None` when the undamped system is singular
/// (no refined intrinsics, or a gauge the priors leave open).
fn undamped_factor(
    p: &Problem,
    lay: &Layout,
    o: &BundleOptions,
    by_point: &Groups,
    by_image: &Groups,
    lins: &mut Vec<Lin>,
) -> Option<Factor> {
    if !lay.refines_intrinsics() {
        return None;
    }
    linearise(p, lay, o, lins);
    let obs = Linearised {
        p,
        lay,
        prior_loss: o.prior_loss,
        lins,
        by_point,
        by_image,
    };
    let eq = NormalEquations::new(obs, o.sparse_above);
    let vinv = damped_point_inverses(&eq.point_blocks, 0.0);
    let part = PointsPart::new(eq.obs, &vinv);
    Factor::new(&eq, &part, 0.0)
}

/// The damped Schur-complement step from `eq`, retried with more damping (ten tries at most)
/// until the cost drops below `current`; `None` when none did.
fn damped_step(
    eq: &NormalEquations,
    o: &BundleOptions,
    damping: &mut Damping,
    current: f64,
) -> Option<Step> {
    let (p, lay) = (eq.obs.p, eq.obs.lay);
    for _ in 0..10 {
        let vinv = damped_point_inverses(&eq.point_blocks, damping.lambda);
        let part = PointsPart::new(eq.obs, &vinv);
        let Some(chol) = Factor::new(eq, &part, damping.lambda) else {
            damping.singular();
            continue;
        };
        let (dc, dp) = eq.solve(&chol, &vinv);
        let trial = stepped(p, lay, &dc, &dp);
        let (c, _, _) = cost(&trial, o);
        if c < current {
            let converged = converged(p, lay, o, (current, c), &dc, &dp);
            damping.accept();
            return Some(Step {
                trial,
                cost: c,
                factor: chol,
                converged,
            });
        }
        damping.reject();
    }
    None
}

/// `p` moved by the step (`dc` on the camera rows, `dp` per point): a pose as
/// `R <- exp(dw) R`, `t <- t + dt` (the held translation coordinate kept).
fn stepped(p: &Problem, lay: &Layout, dc: &DVector<f64>, dp: &[Vector3<f64>]) -> Problem {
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
    if let (Some(so), Some(s)) = (lay.shift_offset, trial.gnss_shift.as_mut()) {
        s.shift_m += DVec3::new(dc[so], dc[so + 1], dc[so + 2]);
    }
    for (pi, d) in dp.iter().enumerate() {
        trial.points[pi] += DVec3::new(d.x, d.y, d.z);
    }
    trial
}

/// Whether the step accepted from `p` (cost `before` to `after`) ends the adjustment:
/// relative progress stalled, the step is negligible, or the residuals are at rounding level.
fn converged(
    p: &Problem,
    lay: &Layout,
    o: &BundleOptions,
    (before, after): (f64, f64),
    dc: &DVector<f64>,
    dp: &[Vector3<f64>],
) -> bool {
    let decrease = (before - after) / before.max(1e-300);
    let step = (dc.norm_squared() + dp.iter().map(|d| d.norm_squared()).sum::<f64>()).sqrt();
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
    decrease < o.function_tolerance
        || step <= o.parameter_tolerance * (size + o.parameter_tolerance)
        || after < 1e-18 * p.observations.len() as f64
}

/// The RMS reprojection error (px) of the observations that project, as a pass reports it.
pub fn rms_px(p: &Problem, o: &BundleOptions) -> f64 {
    let (_, sq, n) = cost(p, o);
    (sq / n.max(1) as f64).sqrt()
}

/// Structure only: each point re-estimated with the cameras held (Gauss-Newton under the
/// options' loss, `iterations` steps at most, a step kept only if it lowers the point's cost).
/// Run after the observations moved (track refinement), so that the joint adjustment starts
/// from points that fit them instead of spending its iterations on 3-parameter blocks.
/// Returns the points whose cost dropped.
pub fn adjust_points(p: &mut Problem, o: &BundleOptions, iterations: usize) -> usize {
    let by_point = Groups::new(p.points.len(), p.observations.iter().map(|ob| ob.point));
    let updated: Vec<Option<DVec3>> = (0..p.points.len())
        .into_par_iter()
        .with_min_len(256)
        .map(|pi| refined_point(p, o, &by_point, pi, iterations))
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

/// Point `pi` at `x`: its observations' robust cost and its survey prior's.
fn point_cost(p: &Problem, o: &BundleOptions, by_point: &Groups, pi: usize, x: DVec3) -> f64 {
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
}

/// Point `pi` after Gauss-Newton steps with the cameras held; `None` when no step lowered
/// its cost.
fn refined_point(
    p: &Problem,
    o: &BundleOptions,
    by_point: &Groups,
    pi: usize,
    iterations: usize,
) -> Option<DVec3> {
    let mut x = p.points[pi];
    let inv_s2 = p.sigma_px(pi, o).powi(-2);
    let mut current = point_cost(p, o, by_point, pi, x);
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
        let c = point_cost(p, o, by_point, pi, trial);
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
}
