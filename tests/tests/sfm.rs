//! The Rust pipeline end to end on a rendered dataset, scored by evaluate.

use crate::common::{copy_tree, dataset, scratch};
use evaluate::distance::MeshDistance;
use evaluate::{Recon, ScoreOptions, Truth};

#[test]
fn rust_pipeline_reconstructs_uas_seed_ci() {
    let ds = dataset("uas-seed", "ci", 1);
    let out = scratch("sfm-uas-seed-ci").join("recon");
    let run = sfm::pipeline::run(ds, &out, &sfm::pipeline::Settings::default());
    assert_eq!(run.summary.status, "ok", "{:?}", run.summary.error);
    assert!(run.summary.georegistered);
    assert!(
        run.summary.peak_memory_mib.is_some_and(|m| m > 10.0),
        "{:?}",
        run.summary.peak_memory_mib
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    for stage in [
        "features",
        "matching",
        "verification",
        "mapping",
        "adjustment",
    ] {
        assert!(
            json["seconds"][stage].as_f64().unwrap() > 0.0,
            "stage {stage}"
        );
    }
    assert_eq!(json["status"], "ok");
    // COLMAP's adjustment schedule: local adjustments after most registrations, a global one
    // at each 10 % of growth and one as the model leaves the mapper.
    let (local, global) = (
        json["mapper"]["local_adjustments"].as_u64().unwrap(),
        json["mapper"]["global_adjustments"].as_u64().unwrap(),
    );
    let registered = json["registered"].as_u64().unwrap();
    eprintln!("{local} local and {global} global adjustments, {registered} images");
    assert!(local > 0, "no local adjustment ran");
    assert!(
        global < registered,
        "{global} global adjustments for {registered} images: the schedule did not thin them"
    );
    // Track completion and merging before the global adjustments find work on a flight.
    let (completed, merged) = (
        json["mapper"]["completed_observations"].as_u64().unwrap(),
        json["mapper"]["merged_tracks"].as_u64().unwrap(),
    );
    eprintln!("{completed} observations completed, {merged} tracks merged");
    assert!(completed > 0 && merged > 0);
    let truth = Truth::load(ds).unwrap();
    let recon = Recon::load(&out).unwrap();
    assert!(recon.georegistered, "run.json says georegistered");
    let camera_model = recon.model.cameras.values().next().unwrap().model.name();
    let md = MeshDistance::new(&truth.mesh.vertices, &truth.mesh.faces);
    let (r, _) = evaluate::score(&truth, recon, &md, &ScoreOptions::default()).unwrap();
    eprintln!(
        "rust on uas-seed ci: {}/{} registered, centre RMSE {:.4} m, check points {:.4} m, {} points, reprojection median {:.3} px, {:.1} s",
        r.registered,
        r.images,
        r.camera_center_rmse_m.unwrap(),
        r.check_points_rmse_m.unwrap(),
        r.points,
        r.tracks.as_ref().unwrap().reprojection_error_median_px,
        run.summary.seconds.total
    );
    assert_eq!(r.registered, r.images);
    assert!(
        r.camera_center_rmse_gsd.unwrap() < 0.5,
        "{:?}",
        r.camera_center_rmse_gsd
    );
    assert!(
        r.check_points_rmse_m.unwrap() < r.gsd_m,
        "check points {:?} vs GSD {}",
        r.check_points,
        r.gsd_m
    );
    // The bar, met through the track refinement (0.72 px without it: the paper's image
    // noise limits where a DoG extremum is found).
    let tracks = r.tracks.as_ref().unwrap();
    assert!(
        tracks.reprojection_error_mean_px < 0.5,
        "mean reprojection error {} px",
        tracks.reprojection_error_mean_px
    );
    // The tie points are weighted by the sigma their residuals show: the paper's image noise
    // leaves refined features at a few tenths of a pixel.
    let sigma = run
        .stages
        .final_adjustment
        .observation_sigma_px
        .expect("the sigma was estimated");
    assert!((0.1..0.6).contains(&sigma), "observation sigma {sigma} px");
    let refinement = run.stages.refinement.as_ref().expect("the refinement ran");
    assert!(
        refinement.refined * 2 > refinement.observations,
        "{refinement:?}"
    );
    assert!(r.points > 1000);
    // uas-seed's lens has barrel distortion (k1 -0.04) and tangential terms too small to show
    // at this resolution: the choice keeps a radial model, not a pinhole.
    let choice = run
        .stages
        .final_adjustment
        .camera_model
        .as_ref()
        .expect("the camera model was chosen");
    assert!(
        ["SIMPLE_RADIAL", "RADIAL", "OPENCV"].contains(&choice.chosen.as_str()),
        "{choice:?}"
    );
    assert_eq!(camera_model, choice.chosen);
}

/// At a quarter of the ci resolution (`low`: about 150 px across) no pair has the 100 inliers
/// an initial pair needs; the mapper relaxes its bounds, as COLMAP's does, and still
/// registers the whole flight.
#[test]
fn initial_pair_bounds_relax_on_small_images() {
    let ds = dataset("uas-seed", "ci", 1);
    let out = scratch("sfm-uas-seed-ci-low").join("recon");
    // The fixed-threshold detector: the adaptive one finds enough on these 150 x 100 images
    // (the upsampled octave) that the bounds need not relax.
    let mut settings = sfm::pipeline::Settings::preset("low").unwrap();
    settings.sift.target_features = 0;
    let run = sfm::pipeline::run(ds, &out, &settings);
    assert_eq!(run.summary.status, "ok", "{:?}", run.summary.error);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let bounds = &json["mapper"]["init_bounds"];
    assert!(bounds[0].as_u64().unwrap() < 100, "not relaxed: {bounds}");
    let truth = Truth::load(ds).unwrap();
    let recon = Recon::load(&out).unwrap();
    let md = MeshDistance::new(&truth.mesh.vertices, &truth.mesh.faces);
    let (r, _) = evaluate::score(&truth, recon, &md, &ScoreOptions::default()).unwrap();
    assert_eq!(r.registered, r.images);
    assert!(
        r.camera_center_rmse_gsd.unwrap() < 1.0,
        "{:?}",
        r.camera_center_rmse_gsd
    );
}

#[test]
fn a_featureless_dataset_fails_with_a_reason_not_a_panic() {
    let dir = scratch("sfm-blank");
    std::fs::create_dir_all(dir.join("images")).unwrap();
    std::fs::create_dir_all(dir.join("priors")).unwrap();
    for k in 0..3 {
        image::RgbImage::from_pixel(200, 150, image::Rgb([90, 120, 60]))
            .save(dir.join(format!("images/IMG_{k:04}.png")))
            .unwrap();
    }
    std::fs::write(
        dir.join("priors/cameras.txt"),
        "1 PINHOLE 200 150 180.0 180.0 100.0 75.0\n",
    )
    .unwrap();
    let out = dir.join("recon");
    let run = sfm::pipeline::run(&dir, &out, &sfm::pipeline::Settings::default());
    assert_eq!(run.summary.status, "failed");
    let e = run.summary.error.unwrap();
    assert!(e.contains("no initial pair"), "{e}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(json["status"], "failed");
    // A folder without images: one clear error naming it.
    let run = sfm::pipeline::run(&dir.join("nothing"), &dir.join("r2"), &Default::default());
    assert!(run.summary.error.unwrap().contains("nothing/images"));
}

/// The model written is the same, byte for byte, whatever the thread count (matching,
/// verification and the adjustments run in parallel; their sums are taken in a fixed order).
#[test]
fn reconstruction_is_byte_identical_at_one_and_three_threads() {
    let ds = dataset("uas-seed", "ci", 1);
    let dir = scratch("sfm-threads");
    let settings = sfm::pipeline::Settings::preset("fast").unwrap();
    let run_in = |threads: usize, out: std::path::PathBuf| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| sfm::pipeline::run(ds, &out, &settings))
    };
    let (a, b) = (dir.join("one"), dir.join("three"));
    assert_eq!(run_in(1, a.clone()).summary.status, "ok");
    assert_eq!(run_in(3, b.clone()).summary.status, "ok");
    for f in ["cameras.txt", "images.txt", "points3D.txt"] {
        let (x, y) = (
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
        );
        assert!(x.len() > 100, "{f} is empty");
        assert!(x == y, "{f} differs between 1 and 3 threads");
    }
}

/// Without GNSS priors the control GCPs, triangulated in the model, give the world frame
/// (Umeyama inside RANSAC), and the adjustment with them puts the check points within a GSD.
#[test]
fn control_gcps_georegister_a_flight_without_gnss() {
    let ds = dataset("uas-seed", "ci", 1);
    let dir = scratch("sfm-no-gnss").join("ds");
    copy_tree(ds, &dir);
    std::fs::remove_file(dir.join("priors/gnss.csv")).unwrap();
    let out = dir.with_file_name("recon");
    let run = sfm::pipeline::run(&dir, &out, &sfm::pipeline::Settings::default());
    assert_eq!(run.summary.status, "ok", "{:?}", run.summary.error);
    let geo = run.stages.georegistration.as_ref().expect("georegistered");
    assert_eq!(geo.source, "gcp");
    assert!(geo.inliers >= 3, "{geo:?}");
    let truth = Truth::load(&dir).unwrap();
    let recon = Recon::load(&out).unwrap();
    let md = MeshDistance::new(&truth.mesh.vertices, &truth.mesh.faces);
    let (r, _) = evaluate::score(&truth, recon, &md, &ScoreOptions::default()).unwrap();
    assert!(
        r.check_points_rmse_m.unwrap() < r.gsd_m,
        "check points {:?} vs GSD {}",
        r.check_points,
        r.gsd_m
    );
}

/// A consumer receiver (metres of bias and drift, uas-consumer-gnss) with ten GCPs: the
/// priors are weighted as the residuals show them, not as the centimetres a fixed sigma would
/// claim, so the GCPs hold the ground within a GSD; the same flight with the receiver claiming
/// 2 cm gets the same weighting.
#[test]
fn metre_level_drifting_gnss_is_weighted_as_it_behaves() {
    let ds = dataset("uas-consumer-gnss", "ci", 1);
    let claims = scratch("sfm-gnss-claims").join("ds");
    copy_tree(ds, &claims);
    // The same fixes, stated as RTK-grade.
    let gnss = std::fs::read_to_string(ds.join("priors/gnss.csv")).unwrap();
    let lied: String = gnss
        .lines()
        .map(|l| match l.rsplitn(3, ',').nth(2) {
            Some(head) if !l.starts_with("image") => format!("{head},0.02,0.03\n"),
            _ => format!("{l}\n"),
        })
        .collect();
    std::fs::write(claims.join("priors/gnss.csv"), lied).unwrap();
    let fast = sfm::pipeline::Settings::preset("fast").unwrap();
    let runs = [
        (ds, sfm::pipeline::Settings::default()),
        (claims.as_path(), sfm::pipeline::Settings::default()),
        (ds, fast),
    ];
    let outs = scratch("sfm-gnss-recons");
    for (k, (dir, settings)) in runs.iter().enumerate() {
        let dir = *dir;
        let out = outs.join(format!("recon-{k}"));
        let run = sfm::pipeline::run(dir, &out, settings);
        assert_eq!(run.summary.status, "ok", "{:?}", run.summary.error);
        // The GCPs define the frame, the metres-off fixes only help.
        let geo = run.stages.georegistration.as_ref().expect("georegistered");
        assert_eq!(geo.source, "gnss+gcp", "{geo:?}");
        // Pairs reach past the nearest neighbours by the stated error (never by the lie).
        if k == 0 {
            assert!(
                run.stages.matching.widened_m > 5.0,
                "{:?}",
                run.stages.matching
            );
        }
        let g = run
            .stages
            .final_adjustment
            .gnss
            .as_ref()
            .expect("GNSS weighting reported");
        let [h, v] = g.used_sigma_m.unwrap();
        assert!(
            h > 0.3 && v > 0.3,
            "{}: priors at {h} / {v} m for metres of error",
            dir.display()
        );
        let truth = Truth::load(dir).unwrap();
        let recon = Recon::load(&out).unwrap();
        let md = MeshDistance::new(&truth.mesh.vertices, &truth.mesh.faces);
        let (r, _) = evaluate::score(&truth, recon, &md, &ScoreOptions::default()).unwrap();
        let check = r.check_points_rmse_m.unwrap();
        eprintln!(
            "{}: check points {check:.4} m, priors at {h:.3} / {v:.3} m",
            dir.display()
        );
        assert!(
            check < r.gsd_m,
            "check points {check} m against GSD {} m",
            r.gsd_m
        );
    }
}

/// A camera per image: every image gets its own in the model, each fitted near the one true
/// camera, and the flight stays within a GSD at the check points.
#[test]
fn per_image_intrinsics_give_every_image_its_own_camera() {
    let ds = dataset("uas-seed", "ci", 1);
    let out = scratch("sfm-per-image").join("recon");
    let settings = sfm::pipeline::Settings::preset("per-image-intrinsics").unwrap();
    let run = sfm::pipeline::run(ds, &out, &settings);
    assert_eq!(run.summary.status, "ok", "{:?}", run.summary.error);
    let truth = Truth::load(ds).unwrap();
    let recon = Recon::load(&out).unwrap();
    assert_eq!(recon.model.cameras.len(), recon.model.images.len());
    let ids: std::collections::BTreeSet<_> =
        recon.model.images.values().map(|i| i.camera_id).collect();
    assert_eq!(ids.len(), recon.model.images.len(), "images share a camera");
    let images = recon.model.images.len();
    let md = MeshDistance::new(&truth.mesh.vertices, &truth.mesh.faces);
    let (r, _) = evaluate::score(&truth, recon, &md, &ScoreOptions::default()).unwrap();
    assert_eq!(r.intrinsics.len(), images);
    for e in &r.intrinsics {
        assert!(e.focal_error_pct < 1.0, "{e:?}");
    }
    assert!(
        r.check_points_rmse_m.unwrap() < r.gsd_m,
        "check points {:?} vs GSD {}",
        r.check_points,
        r.gsd_m
    );
}

/// Without GCPs, fixes 3 m off (white, stating no accuracy) may not bend the block: its
/// camera centres after a Sim3 are within 1.25x of the same flight's without
/// `priors/gnss.csv`. A first pass weighting them at centimetres bent it to 2.6x on this seed.
#[test]
fn metres_off_gnss_does_not_bend_a_block_without_gcps() {
    let file = bench_scenes::catalog::find("uas-seed").unwrap();
    let noisy = bench_scenes::sweep::variant(&file, "ci", "gnss", 3.0).unwrap();
    let dir = scratch("sfm-gnss-3m");
    let with = dir.join("with");
    crate::common::render(
        &noisy,
        &bench_scenes::sweep::variant_name("ci", "gnss", 3.0),
        1,
        &with,
    );
    let without = dir.join("without");
    copy_tree(&with, &without);
    std::fs::remove_file(without.join("priors/gnss.csv")).unwrap();
    let mut settings = sfm::pipeline::Settings::preset("no-gcp").unwrap();
    settings.seed = 1;
    let centres = |ds: &std::path::Path| {
        let out = ds.with_extension("recon");
        let run = sfm::pipeline::run(ds, &out, &settings);
        assert_eq!(run.summary.status, "ok", "{:?}", run.summary.error);
        let truth = Truth::load(ds).unwrap();
        let recon = Recon::load(&out).unwrap();
        let md = MeshDistance::new(&truth.mesh.vertices, &truth.mesh.faces);
        let (r, _) = evaluate::score(&truth, recon, &md, &ScoreOptions::default()).unwrap();
        r.camera_center_rmse_m.expect("registered")
    };
    let (a, b) = (centres(&with), centres(&without));
    assert!(
        a <= 1.25 * b,
        "centres {a} m with the 3 m fixes, {b} m without"
    );
}

/// The verified matches of every pair of uas-seed ci under `s`, scored against the true
/// correspondences (each match's first keypoint back-projected at its true depth and seen in
/// the second image): (true matches, mismatches, pairs matched with guidance).
fn matches_against_truth(s: &sfm::pipeline::Settings) -> (usize, usize, usize) {
    use sfm::stages::{extraction, matching, verification};
    let ds = dataset("uas-seed", "ci", 1);
    let inputs = dataset::Inputs::read(ds).unwrap();
    let truth = Truth::load(ds).unwrap();
    let (extracted, _) = extraction::run(&inputs.images, s).unwrap();
    let features = &extracted.features;
    let (matches, report) = matching::run(&inputs, features, s);
    let (geometries, _) = verification::run(&inputs.camera, features, &matches, s);
    let by_name: std::collections::BTreeMap<&str, &geometry::colmap::Image> = truth
        .model
        .images
        .values()
        .map(|im| (im.name.as_str(), im))
        .collect();
    let view = |i: usize| by_name[inputs.images[i].name.as_str()];
    let camera = truth.model.cameras.values().next().unwrap();
    let depths: Vec<(usize, usize, Vec<f32>)> = inputs
        .images
        .iter()
        .map(|im| truth.depth(&im.name).unwrap())
        .collect();
    let (mut good, mut bad) = (0, 0);
    for (i, j, g) in &geometries {
        for &(a, b) in &g.inliers {
            let (ka, kb) = (
                features[*i].keypoints[a as usize],
                features[*j].keypoints[b as usize],
            );
            let (w, _, d) = &depths[*i];
            let z = d[ka.y as usize * w + ka.x as usize] as f64;
            let Ok(uv) = camera.cam_from_img(geometry::DVec2::new(ka.x as f64, ka.y as f64)) else {
                continue;
            };
            let world = view(*i)
                .cam_from_world
                .inverse()
                .transform_point(geometry::DVec3::new(uv.x * z, uv.y * z, z));
            let Some(seen) = camera.img_from_cam(view(*j).cam_from_world.transform_point(world))
            else {
                continue;
            };
            if seen.distance(geometry::DVec2::new(kb.x as f64, kb.y as f64)) <= 2.0 {
                good += 1;
            } else {
                bad += 1;
            }
        }
    }
    (good, bad, report.guided_pairs)
}

/// Guided matching (the default) finds as many true matches as brute force on every pair of
/// uas-seed ci, and no larger share of mismatches: the ratio test still sees distractors.
#[test]
fn guided_matching_is_as_true_as_brute_force() {
    let guided = sfm::pipeline::Settings::default();
    let mut brute = guided.clone();
    brute.guided.first_pass_features = 0;
    let (g_good, g_bad, g_pairs) = matches_against_truth(&guided);
    let (b_good, b_bad, b_pairs) = matches_against_truth(&brute);
    assert!(g_pairs > 0 && b_pairs == 0, "{g_pairs} {b_pairs}");
    let rate = |good: usize, bad: usize| bad as f64 / (good + bad).max(1) as f64;
    assert!(
        g_good as f64 >= 0.95 * b_good as f64,
        "guided {g_good} true matches, brute force {b_good}"
    );
    assert!(
        rate(g_good, g_bad) <= rate(b_good, b_bad) + 0.01,
        "mismatches: guided {g_bad} of {}, brute force {b_bad} of {}",
        g_good + g_bad,
        b_good + b_bad
    );
}
