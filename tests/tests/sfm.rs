//! The Rust pipeline end to end on a rendered dataset, scored by evaluate.

use crate::common::{dataset, scratch};
use evaluate::distance::MeshDistance;
use evaluate::{Recon, ScoreOptions, Truth};

#[test]
fn rust_pipeline_reconstructs_uas_seed_ci() {
    let ds = dataset("uas-seed", "ci", 1);
    let out = scratch("sfm-uas-seed-ci").join("recon");
    let run = sfm::pipeline::run(ds, &out, &sfm::pipeline::Settings::default());
    assert_eq!(run.status, "ok", "{:?}", run.error);
    assert!(run.georegistered);
    let truth = Truth::load(ds).unwrap();
    let recon = Recon::load(&out).unwrap();
    assert!(recon.georegistered, "run.json says georegistered");
    let md = MeshDistance::new(&truth.mesh.vertices, &truth.mesh.faces);
    let (r, _) = evaluate::score(&truth, &recon, &md, &ScoreOptions::default()).unwrap();
    eprintln!(
        "rust on uas-seed ci: {}/{} registered, centre RMSE {:.4} m, check points {:.4} m, {} points, reprojection median {:.3} px, {:.1} s",
        r.registered,
        r.images,
        r.camera_center_rmse_m.unwrap(),
        r.check_points_rmse_m.unwrap(),
        r.points,
        r.tracks.as_ref().unwrap().reprojection_error_median_px,
        run.seconds.total
    );
    assert_eq!(r.registered, r.images);
    assert!(r.camera_center_rmse_gsd.unwrap() < 0.5, "{:?}", r.camera_center_rmse_gsd);
    assert!(r.check_points_rmse_m.unwrap() < r.gsd_m, "check points {:?} vs GSD {}", r.check_points, r.gsd_m);
    assert!(r.tracks.as_ref().unwrap().reprojection_error_median_px < 1.0);
    assert!(r.points > 1000);
}
