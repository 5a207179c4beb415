//! The `truth:ceiling` reference row on a rendered dataset: its error grows with the feature
//! noise it is given, it is far below what a method reaches, it is the same on a rerun, and a
//! dataset without true depth maps gets one clear error.

use crate::common::{copy_tree, dataset, scratch};
use bench::ceiling::{self, CeilingPreset};
use evaluate::distance::MeshDistance;
use evaluate::{Recon, ScoreOptions, Truth};
use std::path::Path;

/// The ceiling at `sigma_px` into `out`, scored: (centre RMSE, check-point RMSE) in GSD.
fn ceiling_at(ds: &Path, out: &Path, sigma_px: f64) -> (f64, f64) {
    let preset = CeilingPreset {
        sigma_px,
        ..CeilingPreset::load("ceiling").unwrap()
    };
    let inputs = dataset::Inputs::read(ds).unwrap();
    std::fs::create_dir_all(out).unwrap();
    let json = ceiling::run_preset(ds, &inputs, out, "ceiling", &preset, 1);
    assert_eq!(json.status, "ok", "{:?}", json.error);
    assert_eq!(json.registered, 24);
    let truth = Truth::load(ds).unwrap();
    let md = MeshDistance::new(&truth.mesh.vertices, &truth.mesh.faces);
    let (r, _) = evaluate::score(
        &truth,
        Recon::load(out).unwrap(),
        &md,
        &ScoreOptions::default(),
    )
    .unwrap();
    let gsd = truth.gsd_m;
    (
        r.camera_center_rmse_gsd.unwrap(),
        r.check_points_rmse_m.unwrap() / gsd,
    )
}

#[test]
fn the_ceiling_grows_with_the_feature_noise_and_reruns_identically() {
    let ds = dataset("uas-seed", "ci", 1);
    let dir = scratch("ceiling-uas-seed-ci");
    let (centre, check) = ceiling_at(ds, &dir.join("a"), 0.05);
    eprintln!("ceiling at 0.05 px: centres {centre:.4} GSD, check points {check:.4} GSD");
    // rust:default reaches 0.16 GSD on the centres and 0.1 GSD on the check points here; the
    // ceiling's only error is 0.05 px of feature noise and the GCP clicks.
    assert!(centre < 0.05, "centres {centre} GSD");
    assert!(check < 0.1, "check points {check} GSD");
    let (noisy, _) = ceiling_at(ds, &dir.join("b"), 0.5);
    eprintln!("ceiling at 0.5 px: centres {noisy:.4} GSD");
    assert!(noisy > 3.0 * centre, "{noisy} against {centre}");
    let (again, _) = ceiling_at(ds, &dir.join("c"), 0.05);
    assert_eq!(again, centre);
    for f in ["cameras.txt", "images.txt", "points3D.txt"] {
        assert_eq!(
            std::fs::read(dir.join("a").join(f)).unwrap(),
            std::fs::read(dir.join("c").join(f)).unwrap(),
            "{f} differs on a rerun"
        );
    }
}

#[test]
fn a_dataset_without_true_depth_maps_gets_one_clear_error() {
    let ds = dataset("uas-seed", "ci", 1);
    let dir = scratch("ceiling-no-depth");
    let copy = dir.join("ds");
    copy_tree(ds, &copy);
    std::fs::remove_dir_all(copy.join("gt/depth")).unwrap();
    let inputs = dataset::Inputs::read(&copy).unwrap();
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let json = ceiling::run(&copy, &inputs, &out, "ceiling", 1);
    assert_eq!(json.status, "failed");
    let e = json.error.unwrap();
    assert!(e.contains("gt/depth") && e.contains(".npy"), "{e}");
    assert!(
        !out.join("images.txt").exists(),
        "a failed ceiling writes no model"
    );
}
