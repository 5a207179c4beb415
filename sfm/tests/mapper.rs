//! The incremental mapper on a synthetic grid flight whose lens distortion the nominal camera
//! leaves out, as EXIF does: without help the block bends as it grows; GNSS fixes held by the
//! global adjustments, or the distortion refined in them, keep it straight.

use geometry::{Camera, CameraId, CameraModel, DQuat, DVec2, DVec3, Rigid3, Sim3};
use rand::{RngExt, SeedableRng, rngs::StdRng};
use sfm::bundle::IntrinsicsMode;
use sfm::features::{FeatureSet, Keypoint};
use sfm::mapper::{MapperGnss, MapperOptions, reconstruct};
use sfm::two_view::{Configuration, TwoViewGeometry};
use std::collections::BTreeMap;

/// A nadir camera at `centre`: image x along world x, image y along world -y.
fn nadir(centre: DVec3) -> Rigid3 {
    let rotation = DQuat::from_rotation_x(std::f64::consts::PI);
    Rigid3::new(rotation, -(rotation * centre))
}

struct Flight {
    centres: Vec<DVec3>,
    features: Vec<FeatureSet>,
    pairs: Vec<(usize, usize, TwoViewGeometry)>,
    nominal: Camera,
}

/// 5 lines of 14 images at 30 m over gently rolling ground, a 640 x 480 px camera with a
/// barrel distortion of about 10 px at the corners, features at 0.2 px of noise.
fn flight() -> Flight {
    let (w, h, f) = (640, 480, 500.0);
    let lens = Camera::new(
        CameraId(1),
        CameraModel::Radial,
        w,
        h,
        vec![f, 320.0, 240.0, -0.06, 0.0],
    )
    .unwrap();
    let nominal = Camera::new(
        CameraId(1),
        CameraModel::SimpleRadial,
        w,
        h,
        vec![f, 320.0, 240.0, 0.0],
    )
    .unwrap();
    let centres: Vec<DVec3> = (0..5)
        .flat_map(|line| (0..14).map(move |k| DVec3::new(6.0 * k as f64, 12.0 * line as f64, 30.0)))
        .collect();
    let mut rng = StdRng::seed_from_u64(7);
    let ground: Vec<DVec3> = (0..6000)
        .map(|_| {
            let (x, y) = (
                rng.random_range(-20.0..100.0),
                rng.random_range(-16.0..64.0),
            );
            DVec3::new(x, y, 1.5 * (0.05 * x).sin() * (0.07 * y).cos())
        })
        .collect();
    // Per image: the ground points it sees, as features.
    let mut features = Vec::new();
    let mut seen: Vec<BTreeMap<usize, u32>> = Vec::new();
    for c in &centres {
        let pose = nadir(*c);
        let mut keypoints = Vec::new();
        let mut mine = BTreeMap::new();
        for (pi, x) in ground.iter().enumerate() {
            let Some(q) = lens.img_from_cam(pose.transform_point(*x)) else {
                continue;
            };
            if q.x < 1.0 || q.y < 1.0 || q.x > w as f64 - 1.0 || q.y > h as f64 - 1.0 {
                continue;
            }
            let noise = DVec2::new(rng.random_range(-0.35..0.35), rng.random_range(-0.35..0.35));
            mine.insert(pi, keypoints.len() as u32);
            keypoints.push(Keypoint {
                x: (q.x + noise.x) as f32,
                y: (q.y + noise.y) as f32,
                scale: 1.0,
                orientation: 0.0,
                response: 1.0,
            });
        }
        features.push(FeatureSet {
            keypoints,
            descriptor_len: 0,
            float_descriptors: Vec::new(),
            binary_descriptors: Vec::new(),
        });
        seen.push(mine);
    }
    let mut pairs = Vec::new();
    for i in 0..centres.len() {
        for j in i + 1..centres.len() {
            let inliers: Vec<(u32, u32)> = seen[i]
                .iter()
                .filter_map(|(pi, a)| seen[j].get(pi).map(|b| (*a, *b)))
                .collect();
            if inliers.len() < 50 {
                continue;
            }
            // Camera j from camera i: both nadir, so only the baseline.
            let t = nadir(centres[j]).translation - nadir(centres[i]).translation;
            let t = t / t.length();
            let baseline = (centres[j] - centres[i]).length();
            pairs.push((
                i,
                j,
                TwoViewGeometry {
                    config: Configuration::Calibrated,
                    num_e_inliers: inliers.len(),
                    inliers,
                    e: None,
                    f: None,
                    h: None,
                    relative_pose: Some((
                        nalgebra::Matrix3::identity(),
                        nalgebra::Vector3::new(t.x, t.y, t.z),
                    )),
                    median_triangulation_angle_deg: (baseline / 30.0).atan().to_degrees(),
                    num_f_inliers: 0,
                    num_h_inliers: 0,
                },
            ));
        }
    }
    Flight {
        centres,
        features,
        pairs,
        nominal,
    }
}

/// RMS distance (m) of the model's camera centres from the truth after the best similarity:
/// the block's bend, whatever its frame.
fn bend_m(flight: &Flight, options: &MapperOptions) -> f64 {
    let (models, report) = reconstruct(&flight.features, &flight.pairs, &flight.nominal, options);
    let model = &models[0];
    assert_eq!(model.poses.len(), flight.centres.len(), "{report:?}");
    let (mine, truth): (Vec<DVec3>, Vec<DVec3>) = model
        .poses
        .iter()
        .map(|(i, p)| (p.camera_center(), flight.centres[*i]))
        .unzip();
    let sim = Sim3::umeyama(&mine, &truth).unwrap();
    let sq: f64 = mine
        .iter()
        .zip(&truth)
        .map(|(m, t)| (sim.transform_point(*m) - *t).length_squared())
        .sum();
    (sq / mine.len() as f64).sqrt()
}

#[test]
fn held_gnss_fixes_or_refined_distortion_keep_a_growing_block_straight() {
    let flight = flight();
    let bare = MapperOptions {
        gnss_priors: false,
        global_intrinsics: IntrinsicsMode::Fixed,
        seed: 3,
        ..Default::default()
    };
    let fixes = MapperGnss {
        fixes: flight
            .centres
            .iter()
            .enumerate()
            .map(|(i, c)| (i, (*c, Some([0.02, 0.02]))))
            .collect(),
        initial_sigma_m: 0.05,
        min_sigma_m: 0.01,
        min_max_error_m: 3.0,
    };
    let bent = bend_m(&flight, &bare);
    let refine = MapperOptions {
        global_intrinsics: IntrinsicsMode::FocalRadial,
        ..bare.clone()
    };
    let refined = bend_m(&flight, &refine);
    let held = bend_m(
        &flight,
        &MapperOptions {
            gnss_priors: true,
            gnss: fixes,
            ..refine.clone()
        },
    );
    assert!(
        bent > 0.3,
        "the unmodelled distortion bends the block: {bent} m"
    );
    assert!(
        refined < 0.5 * bent,
        "refined distortion: {refined} m against {bent} m"
    );
    assert!(
        held < 0.1 * refined,
        "held fixes: {held} m against {refined} m"
    );
}
