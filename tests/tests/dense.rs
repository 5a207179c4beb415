//! Dense stereo on a rendered dataset: the Rust sparse model densified by mvs, scored by
//! evaluate; the same cloud at one and two threads.

use crate::common::{dataset, scratch};
use evaluate::distance::MeshDistance;
use evaluate::{Recon, ScoreOptions, Truth};
use geometry::Reconstruction;

/// The model cut to its `n` images nearest the block's centre (and the points they see), so
/// the test densifies a mutually overlapping block in seconds.
fn central_images(model: &Reconstruction, n: usize) -> Reconstruction {
    let centres = model.camera_centers();
    let mean = centres.values().copied().sum::<glam::DVec3>() / centres.len() as f64;
    let mut ids: Vec<_> = centres.iter().collect();
    ids.sort_by(|a, b| {
        a.1.distance(mean)
            .total_cmp(&b.1.distance(mean))
            .then(a.0.cmp(b.0))
    });
    let keep: std::collections::BTreeSet<_> = ids.iter().take(n).map(|(id, _)| **id).collect();
    let mut cut = model.clone();
    cut.images.retain(|id, _| keep.contains(id));
    for p in cut.points3d.values_mut() {
        p.track.retain(|t| keep.contains(&t.image_id));
    }
    cut.points3d.retain(|_, p| p.track.len() >= 2);
    cut
}

#[test]
fn dense_medium_on_uas_seed_ci_is_accurate_and_the_same_at_one_and_two_threads() {
    let ds = dataset("uas-seed", "ci", 1);
    let dir = scratch("dense-uas-seed-ci");
    let sparse = dir.join("sparse");
    let run = sfm::pipeline::run(ds, &sparse, &sfm::pipeline::Settings::default());
    assert_eq!(run.summary.status, "ok", "{:?}", run.summary.error);
    let model = central_images(&Reconstruction::read(&sparse).unwrap(), 8);
    let options = mvs::presets::find("dense-medium")
        .unwrap()
        .unwrap()
        .options(1);
    let dense_at = |threads: usize| {
        let out = dir.join(format!("dense-{threads}"));
        std::fs::create_dir_all(&out).unwrap();
        model
            .write(&out, geometry::colmap::ModelFormat::Text)
            .unwrap();
        std::fs::copy(sparse.join("run.json"), out.join("run.json")).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let report = pool
            .install(|| {
                mvs::run(
                    ds,
                    &model,
                    &out.join("dense.ply"),
                    &out.join("maps"),
                    &options,
                )
            })
            .unwrap();
        (out, report)
    };
    let (one, report) = dense_at(1);
    let (two, _) = dense_at(2);
    assert_eq!(
        std::fs::read(one.join("dense.ply")).unwrap(),
        std::fs::read(two.join("dense.ply")).unwrap(),
        "the cloud differs between one and two threads"
    );
    assert_eq!(report.images, 8);
    assert!(report.valid_pixel_fraction > 0.8, "{report:?}");
    let truth = Truth::load(ds).unwrap();
    let recon = Recon::load(&one).unwrap();
    let md = MeshDistance::new(&truth.mesh.vertices, &truth.mesh.faces);
    let (r, cloud) = evaluate::score(&truth, recon, &md, &ScoreOptions::default()).unwrap();
    let d = r.dense.expect("a dense score");
    assert_eq!(d.points, report.points);
    // The figures' cloud is the dense one.
    assert_eq!(cloud.points.len(), d.points);
    assert!(d.points > 5000, "{} points", d.points);
    let p = d.point_to_mesh.expect("points on the mesh");
    let gsd = r.gsd_m;
    // Medium is a quarter of the ci images' 600 x 400 px: a depth-map pixel is 4 GSD. The
    // cloud's error is stated in the ci GSD: std within 1 GSD, bias within 0.3 GSD, and 95 %
    // of the points within 5 GSD of the surface.
    assert!(
        p.all.std_m < 1.0 * gsd,
        "std {} m, GSD {gsd} m",
        p.all.std_m
    );
    assert!(
        p.all.mean_m.abs() < 0.3 * gsd,
        "mean {} m, GSD {gsd} m",
        p.all.mean_m
    );
    let at5 = d.surface.iter().find(|s| s.tolerance_gsd == 5.0).unwrap();
    assert!(at5.accuracy > 0.95, "{at5:?}");
}
