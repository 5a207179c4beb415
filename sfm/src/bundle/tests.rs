//! Convergence, weighting, priors, dense against sparse, and robustness on the synthetic problems.

use super::synthetic::observe_all;
use super::*;
use geometry::{Camera, CameraId, CameraModel};
use glam::{DQuat, DVec3};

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

/// A GNSS prior of `sigma_m` at every true camera centre of `truth`.
fn gnss_priors_at_truth(p: &mut Problem, truth: &Problem, sigma_m: f64) {
    for (i, pose) in truth.poses.iter().enumerate() {
        p.position_priors
            .insert(i, PositionPrior::isotropic(pose.camera_center(), sigma_m));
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
    gnss_priors_at_truth(&mut p, &truth, 0.01);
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
    gnss_priors_at_truth(&mut p, &truth, 0.01);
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
    // Poses, intrinsics (focal and radial), GNSS (with their shift) and point priors: every kind of block of
    // the reduced camera system, solved once dense and once sparse.
    let truth = synthetic_problem();
    let mut p = truth.clone();
    perturb(&mut p, 13);
    p.cameras[0].params[4] = 0.0;
    gnss_priors_at_truth(&mut p, &truth, 0.05);
    p.point_priors.insert(3, (truth.points[3], 0.01));
    p.focal_priors.insert(0, (900.0, 45.0));
    p.gnss_shift = Some(GnssShift {
        shift_m: DVec3::new(0.01, 0.0, -0.02),
        prior_sigma_m: DVec3::splat(0.05),
    });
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

#[test]
fn the_focal_covariance_of_a_nadir_block_at_one_height_is_the_priors() {
    // Parallel cameras at one height: scaling every depth and the focal length together
    // leaves each image unchanged, so only the prior knows the focal length. Levenberg-
    // Marquardt's damping must not show up as information the data gave.
    let mut truth = synthetic_block(4, 3, 400);
    truth.cameras[0] = Camera::new(
        CameraId(1),
        CameraModel::SimplePinhole,
        1000,
        800,
        vec![900.0, 500.0, 400.0],
    )
    .unwrap();
    observe_all(&mut truth);
    let mut p = truth.clone();
    perturb(&mut p, 5);
    gnss_priors_at_truth(&mut p, &truth, 0.01);
    let prior_sigma = 45.0;
    p.focal_priors.insert(0, (900.0, prior_sigma));
    // Two steps from the start: as the final adjustment's few passes end, with the damping
    // still well above zero.
    let r = bundle_adjust(
        &mut p,
        &BundleOptions {
            intrinsics: IntrinsicsMode::Focal,
            max_iterations: 2,
            ..Default::default()
        },
    );
    let cov = r.intrinsics_covariance[0].as_ref().expect("focal refined");
    let var = cov[(0, 0)];
    assert!(
        (var / (prior_sigma * prior_sigma) - 1.0).abs() < 0.05,
        "focal variance {var} px^2 against the prior's {}",
        prior_sigma * prior_sigma
    );
}

/// GNSS fixes at the true centres plus one common `bias`, every other observation exact, and
/// three surveyed points: the problem a consumer receiver over GCPs poses.
fn biased_gnss_over_control(bias: DVec3, sigma_m: f64) -> (Problem, Problem) {
    let truth = synthetic_problem();
    let mut p = truth.clone();
    perturb(&mut p, 17);
    for (i, pose) in truth.poses.iter().enumerate() {
        p.position_priors.insert(
            i,
            PositionPrior::isotropic(pose.camera_center() + bias, sigma_m),
        );
    }
    for k in [3, 150, 290] {
        p.point_priors.insert(k, (truth.points[k], 0.005));
    }
    (p, truth)
}

#[test]
fn the_gnss_shift_takes_the_fixes_common_error() {
    // Everything consistent with the true block and a shift of exactly the bias: the adjusted
    // shift must be the bias and the block the truth (a wrong Jacobian or coupling misses).
    let bias = DVec3::new(0.4, -0.3, 1.5);
    let (mut p, truth) = biased_gnss_over_control(bias, 1.0);
    p.gnss_shift = Some(GnssShift {
        shift_m: DVec3::ZERO,
        prior_sigma_m: DVec3::splat(1e6),
    });
    for sparse_above in [usize::MAX, 0] {
        let mut q = p.clone();
        let o = BundleOptions {
            loss: Loss::Trivial,
            max_iterations: 100,
            sparse_above,
            ..Default::default()
        };
        let r = bundle_adjust(&mut q, &o);
        let shift = q.gnss_shift.unwrap().shift_m;
        assert!((shift - bias).length() < 1e-6, "{shift} {r:?}");
        for (a, b) in q.poses.iter().zip(&truth.poses) {
            assert!((a.camera_center() - b.camera_center()).length() < 1e-6);
        }
    }
}

#[test]
fn a_gnss_bias_bends_the_focal_length_less_with_the_shift() {
    // A nadir block at one height trades focal length against flying height; fixes 1.5 m high
    // pull the heights (and the focal length) with them. With the shift (its prior the fixes'
    // sigma) the bias counts once, not once per fix.
    let (p, truth) = biased_gnss_over_control(DVec3::new(0.0, 0.0, 1.5), 1.0);
    let f0 = truth.cameras[0].focal().0;
    let run = |shift: bool| {
        let mut q = p.clone();
        q.focal_priors.insert(0, (f0, 0.05 * f0));
        q.gnss_shift = shift.then_some(GnssShift {
            shift_m: DVec3::ZERO,
            prior_sigma_m: DVec3::splat(1.0),
        });
        bundle_adjust(
            &mut q,
            &BundleOptions {
                intrinsics: IntrinsicsMode::Focal,
                loss: Loss::Trivial,
                max_iterations: 100,
                ..Default::default()
            },
        );
        let centres = q
            .poses
            .iter()
            .zip(&truth.poses)
            .map(|(a, b)| (a.camera_center() - b.camera_center()).length())
            .fold(0.0, f64::max);
        ((q.cameras[0].focal().0 - f0).abs(), centres, q.shift_m())
    };
    let (df_plain, dc_plain, _) = run(false);
    let (df_shift, dc_shift, shift) = run(true);
    assert!(
        df_shift < 0.3 * df_plain && dc_shift < 0.3 * dc_plain,
        "focal {df_plain} -> {df_shift} px, centres {dc_plain} -> {dc_shift} m"
    );
    assert!(shift.z > 0.5 * 1.5, "{shift}");
}
