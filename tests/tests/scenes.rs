//! Scenes, the flight planner and the dataset writer: the paper's flight numbers, scene file
//! validation, the committed hashes, determinism, atomic writing, the published archive.

use crate::common::{dataset, render, scratch};
use bench_scenes::dataset::{Manifest, RenderRequest, plan_images, render_dataset, verify};
use bench_scenes::def::FlightDef;
use bench_scenes::flight::{Sensor, grid_plan};
use bench_scenes::{SceneFile, catalog, world};
use geometry::{DQuat, DVec3, Reconstruction};
use std::collections::BTreeSet;

const SONY_A5000: Sensor = Sensor {
    width_px: 5456,
    height_px: 3632,
    pixel_pitch_um: 4.2522,
    focal_mm: 16.0,
};

#[test]
fn paper_flight_plan_gives_77_images_on_7_lines() {
    let p = grid_plan(&SONY_A5000, 0.01, 0.75, 0.75, 100.0, 100.0);
    assert!((p.flying_height_m - 37.63).abs() < 0.01, "{p:?}");
    assert!((p.line_spacing_m - 13.64).abs() < 1e-9);
    assert!((p.base_m - 9.08).abs() < 1e-9);
    assert_eq!((p.lines, p.stations_per_line), (7, 11));

    // The uas-seed scene flies that plan at the standard and full presets.
    let scene = catalog::find("uas-seed").unwrap();
    for preset in ["standard", "full"] {
        let mut def = scene.preset(preset).unwrap().clone();
        def.textures.values_mut().for_each(|t| t.texels = 16); // geometry only
        let w = world::build(&def);
        let images = plan_images(&def, &w, 1);
        assert_eq!(images.len(), 77, "{preset}");
        let lines: BTreeSet<u32> = images.iter().map(|i| i.line).collect();
        assert_eq!(lines.len(), 7, "{preset}");
        // Stations 9.08 m apart along a line, lines 13.64 m apart, all nadir and level.
        let c: Vec<DVec3> = images.iter().map(|i| i.planned.camera_center()).collect();
        assert!((c[1] - c[0]).length() - 9.08 < 1e-9);
        assert!(((c[11] - c[10]).truncate().length() - 13.64).abs() < 1e-9);
        for im in &images {
            let axis = im.planned.inverse().rotation * DVec3::Z;
            assert!((axis - -DVec3::Z).length() < 1e-12, "nadir");
        }
        // The paper's pose noise: 1 m and 2 deg (1 sigma) per axis.
        let n = images.len() as f64;
        let pos: f64 = images
            .iter()
            .map(|i| i.pose_noise[..3].iter().map(|d| d * d).sum::<f64>())
            .sum();
        let rot: f64 = images
            .iter()
            .map(|i| i.pose_noise[3..].iter().map(|d| d * d).sum::<f64>())
            .sum();
        let (pos_sigma, rot_sigma) = ((pos / (3.0 * n)).sqrt(), (rot / (3.0 * n)).sqrt());
        assert!(
            (0.8..1.2).contains(&pos_sigma),
            "position sigma {pos_sigma}"
        );
        assert!(
            (1.6..2.4).contains(&rot_sigma),
            "rotation sigma {rot_sigma}"
        );
        for im in &images {
            let moved = (im.cam_from_world.camera_center() - im.planned.camera_center()).length();
            let want = DVec3::from_slice(&im.pose_noise[..3]).length();
            assert!((moved - want).abs() < 1e-9);
        }
        // The sun turns from the zenith to 30 deg about x over the flight.
        assert!((images[0].direction_to_sun - DVec3::Z).length() < 1e-12);
        let last = images.last().unwrap().direction_to_sun;
        assert!((last - DQuat::from_rotation_x(30f64.to_radians()) * DVec3::Z).length() < 1e-12);
    }
}

#[test]
fn oblique_crosshatch_and_orbit_plans() {
    let grid = |pitch: f64, crosshatch: bool| FlightDef::Grid {
        gsd_m: 0.01,
        forward_overlap: 0.75,
        sidelap: 0.75,
        aoi_center_m: [0.0, 0.0],
        aoi_size_m: [100.0, 100.0],
        heading_deg: 0.0,
        gimbal_pitch_deg: pitch,
        crosshatch,
        ground_z_m: None,
    };
    let s = bench_scenes::flight::stations(&grid(30.0, true), &SONY_A5000, 0.0, 1);
    assert_eq!(s.len(), 2 * 77, "a cross-hatch flies the grid twice");
    for st in &s {
        let axis = st.cam_from_world.inverse().rotation * DVec3::Z;
        assert!(
            (axis.z + 30f64.to_radians().cos()).abs() < 1e-12,
            "30 deg off nadir"
        );
    }
    let orbit = FlightDef::Orbit {
        center_m: [1.0, 2.0, 3.0],
        rings: vec![bench_scenes::def::RingDef {
            radius_m: 10.0,
            height_m: 5.0,
            count: 12,
        }],
        start_deg: 0.0,
    };
    let s = bench_scenes::flight::stations(&orbit, &SONY_A5000, 0.0, 1);
    assert_eq!(s.len(), 12);
    for st in &s {
        let c = st.cam_from_world.camera_center();
        let target = DVec3::new(1.0, 2.0, 3.0);
        assert!(((c - target).truncate().length() - 10.0).abs() < 1e-9);
        let axis = st.cam_from_world.inverse().rotation * DVec3::Z;
        assert!(
            (axis - (target - c).normalize()).length() < 1e-12,
            "looks at the centre"
        );
    }
}

#[test]
fn every_scene_has_presets_and_a_small_ci_preset() {
    let scenes = catalog::all().unwrap();
    let ids: Vec<&str> = scenes.iter().map(|s| s.id()).collect();
    for want in [
        "uas-seed",
        "checker-room",
        "facade-orbit",
        "corridor",
        "low-texture",
        "repetitive-texture",
        "turntable",
    ] {
        assert!(ids.contains(&want), "scene {want} missing from {ids:?}");
    }
    for s in &scenes {
        for p in ["ci", "standard", "full"] {
            s.preset(p).unwrap();
        }
        let mut def = s.preset("ci").unwrap().clone();
        def.textures.values_mut().for_each(|t| t.texels = 16);
        let w = world::build(&def);
        let n = plan_images(&def, &w, 1).len();
        let cam = bench_scenes::dataset::camera_of(&def);
        assert!((8..=25).contains(&n), "{}: {n} images at ci", s.id());
        assert!(
            cam.width * cam.height <= 300_000,
            "{}: {} x {}",
            s.id(),
            cam.width,
            cam.height
        );
        // The full preset is the paper's sensor.
        let full = bench_scenes::dataset::camera_of(s.preset("full").unwrap());
        assert_eq!((full.width, full.height), (5456, 3632), "{}", s.id());
    }
    // `bench list --json` rows: every scene with its version and a sha256.
    let rows = bench::scenes::listings().unwrap();
    let json = serde_json::to_value(&rows).unwrap();
    assert_eq!(json.as_array().unwrap().len(), scenes.len());
    for r in json.as_array().unwrap() {
        assert!(r["version"].as_u64().unwrap() >= 1);
        assert_eq!(r["hash"].as_str().unwrap().len(), 64);
        assert!(!r["description"].as_str().unwrap().is_empty());
    }
}

/// The committed versions and hashes: a scene whose definition or generated output changed
/// must have its version bumped (and the record updated) in the same change.
#[test]
fn committed_hashes_match() {
    let record: serde_json::Value = serde_json::from_str(catalog::HASHES_JSON).unwrap();
    let mut problems = Vec::new();
    let mut fresh = serde_json::Map::new();
    for s in catalog::all().unwrap() {
        let hash = s.content_hash();
        let fp = bench_scenes::dataset::fingerprint(&s).unwrap();
        fresh.insert(
            s.id().to_string(),
            serde_json::json!({ "version": s.base.version, "hash": hash, "fingerprint": fp }),
        );
        let r = &record["scenes"][s.id()];
        if r.is_null() {
            problems.push(format!(
                "{}: not recorded in bench-scenes/scenes/hashes.json",
                s.id()
            ));
            continue;
        }
        let same = r["hash"] == hash.as_str() && r["fingerprint"] == fp.as_str();
        let same_version = r["version"] == s.base.version;
        if !same && same_version {
            problems.push(format!(
                "{}: what it renders changed but its version is still {}: bump `version` in its .toml and record the new hash",
                s.id(),
                s.base.version
            ));
        } else if !same || !same_version {
            problems.push(format!("{}: record its new version and hash", s.id()));
        }
    }
    assert!(
        problems.is_empty(),
        "{}\nthe current record would be:\n{}",
        problems.join("\n"),
        serde_json::to_string_pretty(&serde_json::json!({
            "generator_version": bench_scenes::GENERATOR_VERSION,
            "scenes": fresh
        }))
        .unwrap()
    );
}

fn scene_text() -> String {
    catalog::SCENE_FILES
        .iter()
        .find(|(n, _)| *n == "uas-seed.toml")
        .unwrap()
        .1
        .to_string()
}

fn parse_err(text: &str) -> String {
    SceneFile::parse("x.toml", text).unwrap_err().to_string()
}

#[test]
fn bad_scene_files_are_rejected_naming_file_key_and_range() {
    let good = scene_text();
    SceneFile::parse("x.toml", &good).unwrap();

    let e = parse_err(&good.replace("[terrain]\n", "[terrain]\nrelif_m = 3.0\n"));
    assert!(
        e.starts_with("scene file x.toml:") && e.contains("relif_m") && e.contains("line"),
        "{e}"
    );

    let e = parse_err(&good.replace("sidelap = 0.75", "sidelap = 1.2"));
    assert!(
        e.contains("`flight.sidelap` = 1.2") && e.contains("[0, 0.95]"),
        "{e}"
    );

    let e = parse_err(&good.replace(
        "camera.scale = 0.11",
        "camera.scale = 0.11\ncamera.focus = 1",
    ));
    assert!(e.contains("[presets.ci]") && e.contains("focus"), "{e}");

    let e = parse_err(&good.replace("camera.scale = 0.25", "camera.scale = 3.0"));
    assert!(
        e.contains("[presets.standard]")
            && e.contains("`camera.scale` = 3")
            && e.contains("(0, 1]"),
        "{e}"
    );

    let e = parse_err(&good.replace("[presets.full]", "[presets.other]"));
    assert!(e.contains("missing preset `[presets.full]`"), "{e}");

    let e = parse_err(&good.replace("texture = \"rock\"", "texture = \"rocks\""));
    assert!(
        e.contains("boxes[0].surface.layers[0].texture") && e.contains("rock"),
        "{e}"
    );

    let e = parse_err(&good.replace(
        "distortion = [-0.04, 0.008, 0.0002, -0.0001]",
        "distortion = [-0.04]",
    ));
    assert!(
        e.contains("camera.distortion") && e.contains("exactly 4") && e.contains("k1, k2, p1, p2"),
        "{e}"
    );

    let e = parse_err(&good.replace("check = [2, 5, 6, 9]", "check = [2, 11]"));
    assert!(e.contains("gcps.check") && e.contains("1..=10"), "{e}");

    let e = catalog::find("no-such-scene").unwrap_err().to_string();
    assert!(e.contains("no-such-scene") && e.contains("uas-seed"), "{e}");
    let e = catalog::find("/nonexistent/scene.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/nonexistent/scene.toml") && e.contains("cannot read"),
        "{e}"
    );
}

/// uas-seed with an extra `tiny` preset: 4 images of 64 x 43 px, for writer tests.
fn tiny() -> SceneFile {
    let text = scene_text()
        + "\n[presets.tiny]\ncamera.scale = 0.0118\nflight.aoi_size_m = [28.0, 19.0]\nrender.samples_per_pixel = 2\n\
           textures.aerial.texels = 512\ntextures.grass.texels = 64\ntextures.rock.texels = 64\n";
    SceneFile::parse("uas-seed+tiny", &text).unwrap()
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn rendering_is_byte_identical_twice_and_at_one_and_two_threads() {
    let scene = tiny();
    let dir = scratch("determinism");
    let a = in_pool(2, || render(&scene, "tiny", 7, &dir.join("a")));
    let b = in_pool(1, || render(&scene, "tiny", 7, &dir.join("b")));
    let c = in_pool(2, || render(&scene, "tiny", 7, &dir.join("c")));
    assert_eq!(a.images, 4);
    assert_eq!(a, b, "1 thread vs 2");
    assert_eq!(a, c, "twice");
    for m in [&a, &b] {
        assert!(m.files.contains_key("images/IMG_0001.png"));
        assert!(m.files.contains_key("gt/depth/IMG_0004.npy"));
    }
    let other = render(&scene, "tiny", 8, &dir.join("d"));
    assert_ne!(
        a.files["images/IMG_0001.png"], other.files["images/IMG_0001.png"],
        "seed matters"
    );
}

#[test]
fn writer_is_atomic_refuses_existing_folders_and_archives() {
    let scene = tiny();
    let dir = scratch("atomic");
    let out = dir.join("ds");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    let req = |force, archive| RenderRequest {
        scene: &scene,
        preset: "tiny",
        seed: 1,
        out: &out,
        force,
        archive,
    };
    let e = render_dataset(&req(false, false), &mut |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("already exists") && e.contains("--force"), "{e}");
    assert_eq!(
        std::fs::read_to_string(out.join("keep.txt")).unwrap(),
        "mine"
    );
    // A bad preset fails before anything is written.
    let bad = RenderRequest {
        preset: "huge",
        ..req(true, false)
    };
    let e = render_dataset(&bad, &mut |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("no preset `huge`") && e.contains("tiny"), "{e}");
    assert!(out.join("keep.txt").exists());

    // What a killed render left (its process is gone: no pid is this large) is swept away; the
    // partial folder of a live process (pid 1) is not.
    let dead = dir.join(".ds.partial-999999999");
    let dead_archive = dir.join(".ds.tar.gz.partial-999999999");
    let live = dir.join(".ds.partial-1");
    std::fs::create_dir_all(&dead).unwrap();
    std::fs::write(&dead_archive, "half").unwrap();
    std::fs::create_dir_all(&live).unwrap();

    let m = render_dataset(&req(true, true), &mut |_, _| {}).unwrap();
    assert!(
        !out.join("keep.txt").exists(),
        "--force replaced the folder"
    );
    assert!(
        !dead.exists() && !dead_archive.exists(),
        "abandoned partials removed"
    );
    assert!(live.exists(), "a live render's partial folder is kept");
    std::fs::remove_dir_all(&live).unwrap();
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    assert_eq!(
        leftovers.iter().filter(|n| n.starts_with('.')).count(),
        0,
        "no temporary folders left: {leftovers:?}"
    );
    assert!(verify(&out).unwrap().is_empty());

    // The archive holds every file of the manifest, with the same checksums.
    let gz = std::fs::File::open(dir.join("ds.tar.gz")).unwrap();
    let mut tar = tar::Archive::new(flate2::read::GzDecoder::new(gz));
    let mut seen = BTreeSet::new();
    for entry in tar.entries().unwrap() {
        let mut entry = entry.unwrap();
        let path = entry.path().unwrap().to_string_lossy().to_string();
        let rel = path.strip_prefix("ds/").unwrap().to_string();
        let mut bytes = Vec::new();
        std::io::Read::read_to_end(&mut entry, &mut bytes).unwrap();
        if rel != "manifest.json" {
            assert_eq!(
                m.files[&rel],
                bench_scenes::def::sha256_hex(&bytes),
                "{rel}"
            );
        }
        seen.insert(rel);
    }
    assert!(seen.contains("manifest.json"));
    assert_eq!(seen.len(), m.files.len() + 1);

    // A changed file is caught by the manifest.
    std::fs::write(out.join("gcp/gcps.csv"), "tampered").unwrap();
    let problems = verify(&out).unwrap();
    assert_eq!(
        problems,
        vec!["gcp/gcps.csv: sha256 differs from the manifest".to_string()]
    );
}

/// Reads a float32 `.npy` written by the dataset writer.
fn read_npy(path: &std::path::Path) -> (usize, usize, Vec<f32>) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..8], b"\x93NUMPY\x01\x00");
    let hl = u16::from_le_bytes([b[8], b[9]]) as usize;
    assert_eq!((10 + hl) % 64, 0, "header aligned");
    let header = std::str::from_utf8(&b[10..10 + hl]).unwrap();
    assert!(header.contains("'descr': '<f4'"));
    let shape = header
        .split("'shape': (")
        .nth(1)
        .unwrap()
        .split(')')
        .next()
        .unwrap();
    let dims: Vec<usize> = shape
        .split(',')
        .map(|s| s.trim().parse().unwrap())
        .collect();
    let data = b[10 + hl..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect::<Vec<_>>();
    assert_eq!(data.len(), dims[0] * dims[1]);
    (dims[0], dims[1], data)
}

#[test]
fn gcp_observations_agree_with_the_depth_maps_and_true_cameras() {
    let ds = dataset("uas-seed", "ci", 1);
    let gt = Reconstruction::read_text(&ds.join("gt")).unwrap();
    let camera = gt.cameras.values().next().unwrap();
    let by_name: std::collections::BTreeMap<&str, &geometry::Image> =
        gt.images.values().map(|i| (i.name.as_str(), i)).collect();
    let gcps: std::collections::BTreeMap<u32, DVec3> =
        std::fs::read_to_string(ds.join("gt/gcps.csv"))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (
                    f[0].parse().unwrap(),
                    DVec3::new(
                        f[1].parse().unwrap(),
                        f[2].parse().unwrap(),
                        f[3].parse().unwrap(),
                    ),
                )
            })
            .collect();
    assert_eq!(gcps.len(), 10);
    let obs = std::fs::read_to_string(ds.join("gcp/observations.csv")).unwrap();
    let mut per_gcp = std::collections::BTreeMap::<u32, usize>::new();
    for l in obs.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        let im = by_name[f[0]];
        let id: u32 = f[1].parse().unwrap();
        let (u, v): (f64, f64) = (f[2].parse().unwrap(), f[3].parse().unwrap());
        *per_gcp.entry(id).or_default() += 1;
        // The depth through the pixel holding the observation is the GCP's camera-frame z.
        let (h, w, depth) =
            read_npy(&ds.join(format!("gt/depth/{}", f[0].replace(".png", ".npy"))));
        assert_eq!((w as u64, h as u64), (camera.width, camera.height));
        let p_cam = im.cam_from_world.transform_point(gcps[&id]);
        let (px, py) = (u.floor() as usize, v.floor() as usize);
        let d = depth[py * w + px] as f64;
        // Within the pixel the top face is flat and level, the camera nearly nadir.
        assert!(
            (d - p_cam.z).abs() < 0.05,
            "{}: gcp {id} depth {d} vs {}",
            f[0],
            p_cam.z
        );
    }
    // Every GCP of the ci flight is seen from several images.
    for id in 1..=10 {
        assert!(
            per_gcp.get(&id).copied().unwrap_or(0) >= 2,
            "gcp {id}: {per_gcp:?}"
        );
    }
    let manifest: Manifest =
        serde_json::from_str(&std::fs::read_to_string(ds.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest.images, 24);
    assert!((manifest.gsd_m / manifest.nominal_gsd_m.unwrap() - 1.0).abs() < 0.05);
    assert!(verify(ds).unwrap().is_empty());
}
