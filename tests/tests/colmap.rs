//! The exported ground truth read by real COLMAP (3.8, Debian's package; `.ci/run` installs it):
//! `model_converter` reads gt/ as it is, and COLMAP's own SIFT, matcher and triangulator with the
//! true poses put points on the true surface. This is what proves the exported conventions
//! (pose direction, quaternion order, pixel centres, distortion parameters) match an external
//! tool.

use crate::common::{MeshDistance, dataset, scratch};
use geometry::{ImageId, PlyData, Reconstruction};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

fn colmap(args: &[&str], log: &Path) {
    let out = Command::new("colmap")
        .args(args)
        .env("QT_QPA_PLATFORM", "offscreen")
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot run `colmap` ({e}): install it (`apt-get install -y colmap`; .ci/run does)"
            )
        });
    std::fs::write(log, [&out.stdout[..], &out.stderr[..]].concat()).unwrap();
    assert!(
        out.status.success(),
        "colmap {} failed; log in {}:\n{}",
        args[0],
        log.display(),
        String::from_utf8_lossy(&out.stderr)
            .lines()
            .rev()
            .take(15)
            .collect::<Vec<_>>()
            .join("\n")
    );
}

#[test]
fn model_converter_reads_the_ground_truth() {
    let ds = dataset("uas-seed", "ci", 1);
    let work = scratch("model-converter");
    let out = work.join("bin");
    std::fs::create_dir_all(&out).unwrap();
    colmap(
        &[
            "model_converter",
            "--input_path",
            ds.join("gt").to_str().unwrap(),
            "--output_path",
            out.to_str().unwrap(),
            "--output_type",
            "BIN",
        ],
        &work.join("model_converter.log"),
    );
    // COLMAP's binary export is what we wrote as text: the same cameras and names exactly, the
    // same poses to rounding (COLMAP renormalises each quaternion as it reads it).
    let ours = Reconstruction::read_text(&ds.join("gt")).unwrap();
    let theirs = Reconstruction::read_binary(&out).unwrap();
    assert_eq!(ours.cameras, theirs.cameras);
    assert_eq!(ours.images.len(), theirs.images.len());
    for (id, a) in &ours.images {
        let b = &theirs.images[id];
        assert_eq!(
            (a.name.as_str(), a.camera_id),
            (b.name.as_str(), b.camera_id)
        );
        let dq = (a.cam_from_world.rotation - b.cam_from_world.rotation).length();
        let dt = (a.cam_from_world.translation - b.cam_from_world.translation).length();
        assert!(dq < 1e-14 && dt == 0.0, "image {}: {dq} {dt}", a.name);
    }
}

/// The image ids COLMAP's feature extractor gave each image name (it numbers them in the order
/// its reader threads finish, not by name), read from its SQLite database.
fn database_image_ids(db: &Path) -> BTreeMap<String, u32> {
    let out = Command::new("python3")
        .args([
            "-c",
            "import sqlite3,sys\nfor i,n in sqlite3.connect(sys.argv[1]).execute('select image_id,name from images'): print(i,n)",
            db.to_str().unwrap(),
        ])
        .output()
        .expect("python3 (for its sqlite3 module) must be installed");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| {
            let (id, name) = l.split_once(' ').unwrap();
            (name.to_string(), id.parse().unwrap())
        })
        .collect()
}

#[test]
fn colmap_triangulates_onto_the_true_surface_with_the_true_poses() {
    let ds = dataset("uas-seed", "ci", 1);
    let work = scratch("colmap-triangulation");
    let gt = Reconstruction::read_text(&ds.join("gt")).unwrap();
    let camera = gt.cameras.values().next().unwrap();
    let params = camera
        .params
        .iter()
        .map(|p| format!("{p:?}"))
        .collect::<Vec<_>>()
        .join(",");
    let db = work.join("database.db");
    let db_s = db.to_str().unwrap();
    colmap(
        &[
            "feature_extractor",
            "--database_path",
            db_s,
            "--image_path",
            ds.join("images").to_str().unwrap(),
            "--ImageReader.camera_model",
            camera.model.name(),
            "--ImageReader.single_camera",
            "1",
            "--ImageReader.camera_params",
            &params,
            "--SiftExtraction.use_gpu",
            "0",
            "--SiftExtraction.max_num_features",
            "2048",
        ],
        &work.join("feature_extractor.log"),
    );
    colmap(
        &[
            "exhaustive_matcher",
            "--database_path",
            db_s,
            "--SiftMatching.use_gpu",
            "0",
        ],
        &work.join("exhaustive_matcher.log"),
    );
    // The true model renumbered to the database's image ids, as COLMAP's FAQ prescribes for
    // "reconstruct from known poses".
    let ids = database_image_ids(&db);
    assert_eq!(ids.len(), gt.images.len(), "every image extracted");
    let mut known = gt.clone();
    known.images = gt
        .images
        .values()
        .map(|im| {
            let id = ImageId(ids[&im.name]);
            let mut im = im.clone();
            im.id = id;
            (id, im)
        })
        .collect();
    let known_dir = work.join("known");
    known.write_text(&known_dir).unwrap();
    let tri = work.join("triangulated");
    std::fs::create_dir_all(&tri).unwrap();
    colmap(
        &[
            "point_triangulator",
            "--database_path",
            db_s,
            "--image_path",
            ds.join("images").to_str().unwrap(),
            "--input_path",
            known_dir.to_str().unwrap(),
            "--output_path",
            tri.to_str().unwrap(),
            // Keep the true poses and intrinsics: triangulate only.
            "--Mapper.ba_refine_focal_length",
            "0",
            "--Mapper.ba_refine_principal_point",
            "0",
            "--Mapper.ba_refine_extra_params",
            "0",
        ],
        &work.join("point_triangulator.log"),
    );
    let rec = Reconstruction::read(&tri).unwrap();
    assert!(
        rec.points3d.len() >= 500,
        "COLMAP triangulated only {} points",
        rec.points3d.len()
    );
    let mesh = PlyData::read(&ds.join("gt/mesh.ply")).unwrap();
    let md = MeshDistance::new(&mesh, 2.0);
    let mut d: Vec<f64> = rec.points3d.values().map(|p| md.distance(p.xyz)).collect();
    d.sort_by(f64::total_cmp);
    let median = d[d.len() / 2];
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ds.join("manifest.json")).unwrap()).unwrap();
    let gsd = manifest["gsd_m"].as_f64().unwrap();
    eprintln!(
        "COLMAP triangulated {} points; median distance to the true mesh {:.4} m = {:.3} GSD (90th percentile {:.4} m)",
        d.len(),
        median,
        median / gsd,
        d[d.len() * 9 / 10]
    );
    assert!(
        median < 2.0 * gsd,
        "median point-to-mesh distance {median} m is not within 2 GSD ({gsd} m)"
    );
}

/// COLMAP's dense preset: where COLMAP has no CUDA (Debian's), the row is skipped at once with
/// the reason, before any sparse work; where it has, the row writes a dense cloud.
#[test]
fn colmap_dense_is_skipped_without_cuda_and_says_why() {
    use bench::run::methods::{self, Job, colmap_has_cuda};
    let ds = dataset("uas-seed", "ci", 1);
    let dir = scratch("colmap-dense");
    let spec = bench::run::job::MethodSpec::parse("colmap:dense-lowest").unwrap();
    let out = dir.join("out");
    let run = methods::reconstruct(
        &spec,
        &Job {
            dataset: ds,
            out: &out,
            work: &dir.join("work"),
            seed: 1,
            deadline: std::time::Instant::now() + std::time::Duration::from_secs(600),
            sparse: None,
        },
    );
    if colmap_has_cuda() {
        assert_eq!(run.status, bench::run::job::Status::Ok, "{:?}", run.error);
        assert!(
            !PlyData::read(&out.join("dense.ply"))
                .unwrap()
                .vertices
                .is_empty()
        );
    } else {
        assert_eq!(run.status, bench::run::job::Status::Skipped);
        let why = run.error.unwrap();
        assert!(
            why.contains("no CUDA") && why.contains("rust:dense"),
            "{why}"
        );
        assert_eq!(run.seconds.total, 0.0, "no stage ran");
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
        assert_eq!(json["status"], "skipped");
    }
}
