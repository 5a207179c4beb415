//! Seeded synthetic problems for tests and benchmarks: noise-free nadir blocks over wavy
//! ground, every visible point observed.

use super::problem::{Observation, Problem};
use geometry::{Camera, CameraId, CameraModel, Rigid3};
use glam::{DQuat, DVec3};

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
