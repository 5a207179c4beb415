//! `evaluate` against answers known in advance: the truth scores perfectly, a known Sim3 is
//! undone, a known perturbation gives its error, and the signed distance agrees with
//! CloudCompare's C2M away from edges while its sign is right at edges and corners.

use crate::common::{closest_on_triangle, dataset, scratch};
use evaluate::distance::MeshDistance;
use evaluate::{Recon, ScoreOptions, Truth};
use geometry::{DQuat, DVec3, PlyData, PlyFormat, Point3D, Point3DId, Reconstruction, Sim3};
use std::process::Command;

fn truth() -> Truth {
    Truth::load(dataset("uas-seed", "ci", 1)).unwrap()
}

/// The true model with every 50th terrain vertex inside the AOI as a 3-D point.
fn truth_with_points(t: &Truth) -> Reconstruction {
    let mut m = t.model.clone();
    for (k, v) in t.mesh.vertices.iter().enumerate().step_by(50) {
        let p = DVec3::from(*v);
        if t.in_aoi(p) {
            m.points3d.insert(
                Point3DId(k as u64 + 1),
                Point3D {
                    xyz: p,
                    color: [0; 3],
                    error: 0.0,
                    track: vec![],
                },
            );
        }
    }
    m
}

fn recon(model: Reconstruction, georegistered: bool) -> Recon {
    Recon {
        model,
        dense: None,
        georegistered,
        run: None,
    }
}

#[test]
fn the_truth_scores_perfectly() {
    let t = truth();
    let md = MeshDistance::new(&t.mesh.vertices, &t.mesh.faces);
    let (r, _) = evaluate::score(
        &t,
        recon(truth_with_points(&t), true),
        &md,
        &ScoreOptions::default(),
    )
    .unwrap();
    assert_eq!((r.registered, r.images), (24, 24));
    assert!(r.camera_center_rmse_m.unwrap() < 1e-9);
    assert!(r.rotation_error_median_deg.unwrap() < 1e-6);
    assert!(
        r.auc.values().all(|a| (*a - 1.0).abs() < 1e-9),
        "{:?}",
        r.auc
    );
    let g = r.georegistered.as_ref().unwrap();
    assert_eq!(g.camera_center_rmse_m, Some(0.0));
    let p = r.point_to_mesh.as_ref().unwrap();
    assert!(
        r.points > 50 && p.all.rmse_m < 1e-9,
        "{} {:?}",
        r.points,
        p.all
    );
    assert!(
        r.intrinsics
            .iter()
            .all(|i| i.focal_error_pct == 0.0 && i.intrinsics_rms_px < 1e-9)
    );
    // Check points triangulate onto themselves (uas-seed has no click noise).
    let c = r.check_points.as_ref().unwrap();
    assert_eq!(c.count, 4);
    assert!(r.check_points_rmse_m.unwrap() < 1e-6, "{c:?}");
    // Every point is on the surface: accuracy 1 at every tolerance.
    assert!(r.surface.iter().all(|s| s.accuracy == 1.0));
    let json = serde_json::to_value(&r).unwrap();
    for key in [
        "images",
        "registered",
        "camera_center_rmse_m",
        "camera_center_median_m",
        "rotation_error_median_deg",
        "auc",
        "points",
        "check_points_rmse_m",
        "gsd_m",
    ] {
        assert!(!json[key].is_null(), "key {key} missing");
    }
    for key in ["mean_m", "std_m", "rmse_m", "median_abs_m"] {
        assert!(
            json["point_to_mesh"][key].is_number(),
            "point_to_mesh.{key}"
        );
    }
}

#[test]
fn a_known_sim3_is_undone() {
    let t = truth();
    let md = MeshDistance::new(&t.mesh.vertices, &t.mesh.faces);
    let moved = Sim3::new(
        0.37,
        DQuat::from_euler(glam::EulerRot::ZYX, 0.7, -0.2, 0.4),
        DVec3::new(12.0, -3.0, 100.0),
    );
    let mut m = truth_with_points(&t);
    for im in m.images.values_mut() {
        im.cam_from_world = moved.transform_pose(&im.cam_from_world);
    }
    for p in m.points3d.values_mut() {
        p.xyz = moved.transform_point(p.xyz);
    }
    let (r, _) = evaluate::score(&t, recon(m, false), &md, &ScoreOptions::default()).unwrap();
    let a = r.alignment.as_ref().unwrap();
    assert!((a.scale - 1.0 / 0.37).abs() < 1e-9, "{a:?}");
    assert!(r.camera_center_rmse_m.unwrap() < 1e-9);
    assert!(r.rotation_error_median_deg.unwrap() < 1e-6);
    assert!(r.point_to_mesh.as_ref().unwrap().all.rmse_m < 1e-8);
    assert!(r.check_points_rmse_m.unwrap() < 1e-6);
    assert_eq!(r.surface_frame, "sim3-aligned");
    assert!(r.georegistered.is_none());
}

#[test]
fn a_known_perturbation_gives_its_error_and_unregistered_images_count() {
    let t = truth();
    let md = MeshDistance::new(&t.mesh.vertices, &t.mesh.faces);
    let mut m = t.model.clone();
    // Image 5: centre moved 0.3 m east; image 9: turned 2 deg about its optical axis.
    let im = m.images.values_mut().nth(4).unwrap();
    let c = im.cam_from_world.camera_center() + DVec3::new(0.3, 0.0, 0.0);
    let world_from_cam = im.cam_from_world.inverse().rotation;
    im.cam_from_world = geometry::Rigid3::cam_from_world_from_center(c, world_from_cam);
    let moved_name = im.name.clone();
    let im = m.images.values_mut().nth(8).unwrap();
    im.cam_from_world.rotation =
        DQuat::from_rotation_z(2f64.to_radians()) * im.cam_from_world.rotation;
    im.cam_from_world.translation =
        DQuat::from_rotation_z(2f64.to_radians()) * im.cam_from_world.translation;
    let turned_name = im.name.clone();
    // Four images not registered.
    let drop: Vec<_> = m.images.keys().rev().take(4).copied().collect();
    for id in drop {
        m.images.remove(&id);
    }
    let (r, _) = evaluate::score(&t, recon(m, true), &md, &ScoreOptions::default()).unwrap();
    assert_eq!((r.registered, r.images), (20, 24));
    let g = r.georegistered.as_ref().unwrap();
    for e in &g.per_image {
        if e.name == moved_name {
            assert!((e.center_error_m - 0.3).abs() < 1e-9, "{e:?}");
        } else {
            assert!(e.center_error_m < 1e-9, "{e:?}");
        }
        if e.name == turned_name {
            assert!((e.rotation_error_deg - 2.0).abs() < 1e-9, "{e:?}");
        } else {
            assert!(e.rotation_error_deg < 1e-6, "{e:?}");
        }
    }
    assert!((g.camera_center_rmse_m.unwrap() - (0.09f64 / 20.0).sqrt()).abs() < 1e-9);
    // 19 of 24 images at zero error, one at 0.3 m, four infinite.
    assert!((g.auc["0.2"] - 19.0 / 24.0).abs() < 1e-9, "{:?}", g.auc);
    assert!(
        (g.auc["0.5"] - (19.0 / 24.0 + (1.0 / 24.0) * 0.2 / 0.5)).abs() < 1e-9,
        "{:?}",
        g.auc
    );
}

/// Quads as separate triangles pairs, each quad with its own vertices (welded by position).
fn quads(qs: &[[[f64; 3]; 4]]) -> PlyData {
    let mut mesh = PlyData::default();
    for q in qs {
        let b = mesh.vertices.len() as u32;
        mesh.vertices.extend(q);
        mesh.faces.push([b, b + 1, b + 2]);
        mesh.faces.push([b, b + 2, b + 3]);
    }
    mesh
}

/// The faces of a 4 m box from z = 0 to 4, wound outwards, without the bottom.
fn box_sides_and_top() -> Vec<[[f64; 3]; 4]> {
    let (l, h) = (-2.0, 2.0);
    vec![
        [[l, l, 4.], [h, l, 4.], [h, h, 4.], [l, h, 4.]],
        [[l, l, 0.], [h, l, 0.], [h, l, 4.], [l, l, 4.]],
        [[h, l, 0.], [h, h, 0.], [h, h, 4.], [h, l, 4.]],
        [[h, h, 0.], [l, h, 0.], [l, h, 4.], [h, h, 4.]],
        [[l, h, 0.], [l, l, 0.], [l, l, 4.], [l, h, 4.]],
    ]
}

fn lcg(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*state >> 11) as f64 / (1u64 << 53) as f64
}

fn brute_distance(mesh: &PlyData, p: DVec3) -> f64 {
    mesh.faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| DVec3::from(mesh.vertices[i as usize]));
            (closest_on_triangle(p, a, b, c) - p).length()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn signs_are_right_at_edges_and_corners_of_a_closed_box() {
    let (l, h) = (-2.0, 2.0);
    let mut faces = box_sides_and_top();
    faces.push([[l, l, 0.], [l, h, 0.], [h, h, 0.], [h, l, 0.]]);
    let mesh = quads(&faces);
    let md = MeshDistance::new(&mesh.vertices, &mesh.faces);
    let mut s = 11u64;
    let (mut at_features, mut n) = (0, 0);
    for _ in 0..20000 {
        let p = DVec3::new(
            lcg(&mut s) * 6.0 - 3.0,
            lcg(&mut s) * 6.0 - 3.0,
            lcg(&mut s) * 6.0 - 1.0,
        );
        let near = md.nearest(p);
        let brute = brute_distance(&mesh, p);
        assert!((near.signed_distance.abs() - brute).abs() < 1e-12, "{p}");
        if brute < 1e-9 {
            continue;
        }
        // The brute-force sign: inside the solid box is behind the surface.
        let inside = p.x.abs() < 2.0 && p.y.abs() < 2.0 && p.z > 0.0 && p.z < 4.0;
        assert_eq!(near.signed_distance < 0.0, inside, "{p}: {near:?}");
        if !matches!(near.feature, evaluate::distance::Feature::Face) {
            at_features += 1;
        }
        n += 1;
    }
    // Most points outside a box see an edge or a corner, where a face normal alone misleads.
    assert!(at_features > n / 4, "{at_features} of {n}");
}

#[test]
fn signed_distance_agrees_with_cloudcompare_c2m_away_from_edges() {
    // A 4 m box standing on a 20 m square of ground.
    let mut faces = vec![[
        [-10., -10., 0.],
        [10., -10., 0.],
        [10., 10., 0.],
        [-10., 10., 0.],
    ]];
    faces.extend(box_sides_and_top());
    let mesh = quads(&faces);
    let md = MeshDistance::new(&mesh.vertices, &mesh.faces);
    let mut s = 7u64;
    let pts: Vec<DVec3> = (0..5000)
        .map(|_| {
            DVec3::new(
                lcg(&mut s) * 16.0 - 8.0,
                lcg(&mut s) * 16.0 - 8.0,
                lcg(&mut s) * 7.0 - 1.0,
            )
        })
        .collect();
    let ours = md.signed_distances(&pts);
    let dir = scratch("cloudcompare");
    let theirs = cloudcompare_c2m(&mesh, &pts, &dir.join("box"));
    let (mut compared, mut worst, mut sign_differs) = (0, 0.0f64, 0);
    for ((p, a), b) in pts.iter().zip(&ours).zip(&theirs) {
        // Away from edges: the nearest point lies inside a face, at least 5 cm from its edges
        // and from the mesh's edges (x, y or z at a box or ground boundary).
        let q = md.nearest(*p).point;
        let margin = |v: f64, edges: &[f64]| edges.iter().all(|e| (v - e).abs() > 0.05);
        let away = margin(q.x, &[-10.0, -2.0, 2.0, 10.0])
            && margin(q.y, &[-10.0, -2.0, 2.0, 10.0])
            && margin(q.z, &[0.0, 4.0])
            || (q.z.abs() < 1e-12
                && margin(q.x, &[-10.0, -2.0, 2.0, 10.0])
                && margin(q.y, &[-10.0, -2.0, 2.0, 10.0]))
            || ((q.z - 4.0).abs() < 1e-12
                && margin(q.x, &[-2.0, 2.0])
                && margin(q.y, &[-2.0, 2.0]));
        if away {
            worst = worst.max((a - b).abs());
            compared += 1;
        } else if (a < &0.0) != (b < &0.0) {
            sign_differs += 1;
        }
    }
    eprintln!(
        "CloudCompare C2M: {compared} points away from edges, worst difference {worst:.2e} m; \
         near edges its sign differs from ours at {sign_differs} points"
    );
    assert!(compared > 1000, "{compared}");
    assert!(worst < 1e-5, "worst difference {worst} m");

    // The uas-seed mesh (hills, cube, GCP targets) with points within half a metre of it.
    let t = truth();
    let md = MeshDistance::new(&t.mesh.vertices, &t.mesh.faces);
    let pts: Vec<DVec3> = (0..5000)
        .map(|_| {
            let f = t.mesh.faces[(lcg(&mut s) * t.mesh.faces.len() as f64) as usize];
            let [a, b, c] = f.map(|i| DVec3::from(t.mesh.vertices[i as usize]));
            let (u, v) = (lcg(&mut s), lcg(&mut s));
            let (u, v) = if u + v > 1.0 {
                (1.0 - u, 1.0 - v)
            } else {
                (u, v)
            };
            a + (b - a) * u
                + (c - a) * v
                + DVec3::new(lcg(&mut s) - 0.5, lcg(&mut s) - 0.5, lcg(&mut s) - 0.5)
        })
        .collect();
    let theirs = cloudcompare_c2m(&t.mesh, &pts, &dir.join("uas"));
    let (mut compared, mut worst) = (0, 0.0f64);
    for (p, b) in pts.iter().zip(&theirs) {
        let n = md.nearest(*p);
        if matches!(n.feature, evaluate::distance::Feature::Face) {
            worst = worst.max((n.signed_distance - b).abs());
            compared += 1;
        }
    }
    eprintln!(
        "CloudCompare C2M on the uas-seed mesh: {compared} points inside faces, worst difference {worst:.2e} m"
    );
    assert!(worst < 1e-5, "worst difference {worst} m");
}

/// CloudCompare's signed C2M distances of `pts` to `mesh`, in `dir`.
fn cloudcompare_c2m(mesh: &PlyData, pts: &[DVec3], dir: &std::path::Path) -> Vec<f64> {
    std::fs::create_dir_all(dir).unwrap();
    mesh.write(&dir.join("mesh.ply"), PlyFormat::BinaryLittleEndian)
        .unwrap();
    let cloud: String = pts
        .iter()
        .map(|p| format!("{:.9} {:.9} {:.9}\n", p.x, p.y, p.z))
        .collect();
    std::fs::write(dir.join("cloud.xyz"), cloud).unwrap();
    let out = Command::new("CloudCompare")
        .current_dir(dir)
        .env("QT_QPA_PLATFORM", "offscreen")
        .args([
            "-SILENT",
            "-AUTO_SAVE",
            "OFF",
            "-C_EXPORT_FMT",
            "ASC",
            "-PREC",
            "12",
        ])
        .args([
            "-O",
            "cloud.xyz",
            "-O",
            "mesh.ply",
            "-C2M_DIST",
            "-SAVE_CLOUDS",
            "FILE",
            "c2m.asc",
        ])
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run CloudCompare ({e}): apt-get install -y cloudcompare (.ci/run does)")
        });
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let text = std::fs::read_to_string(dir.join("c2m.asc")).unwrap();
    let d: Vec<f64> = text
        .lines()
        .map(|l| l.split_whitespace().nth(3).unwrap().parse().unwrap())
        .collect();
    assert_eq!(d.len(), pts.len());
    d
}

#[test]
fn completeness_samples_cover_seen_faces_and_nearest_matches_brute_force() {
    let t = truth();
    let spacing = t.gsd_m;
    let samples = evaluate::score::completeness_samples(&t, spacing, usize::MAX);
    // The seen area divided by the sample area, within the rounding of whole subdivisions.
    let mut seen = std::collections::BTreeMap::<u32, u32>::new();
    for f in t.visibility.values() {
        for k in f.keys() {
            *seen.entry(*k).or_default() += 1;
        }
    }
    let area: f64 = seen
        .iter()
        .filter(|(_, n)| **n >= 2)
        .map(|(f, _)| {
            let [a, b, c] =
                t.mesh.faces[*f as usize].map(|i| DVec3::from(t.mesh.vertices[i as usize]));
            0.5 * (b - a).cross(c - a).length()
        })
        .sum();
    let ratio = samples.points.len() as f64 * spacing * spacing / area;
    assert!((1.0..2.5).contains(&ratio), "{ratio}");
    // Each sample carries its share of its face: together, the seen area.
    let carried: f64 = samples.area_m2.iter().sum();
    assert!(
        (carried - area).abs() < 1e-9 * area,
        "{carried} against {area}"
    );
    // Nearest cloud distance equals brute force.
    let mut s = 3u64;
    let cloud: Vec<DVec3> = (0..400)
        .map(|_| {
            DVec3::new(
                lcg(&mut s) * 40.0 - 20.0,
                lcg(&mut s) * 40.0 - 20.0,
                lcg(&mut s) * 4.0 - 2.0,
            )
        })
        .collect();
    let probe = &samples.points[..2000.min(samples.points.len())];
    let fast = evaluate::score::nearest_cloud_distance(&cloud, probe, f64::INFINITY);
    let brute: Vec<f64> = probe
        .iter()
        .map(|q| {
            cloud
                .iter()
                .map(|c| (*c - *q).length())
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    // Bounded at the median distance: the same distance within it, infinity beyond.
    let mut sorted = brute.clone();
    sorted.sort_by(f64::total_cmp);
    let bound = sorted[sorted.len() / 2];
    let bounded = evaluate::score::nearest_cloud_distance(&cloud, probe, bound);
    let (mut within, mut beyond) = (0, 0);
    for ((b, d), x) in brute.iter().zip(&fast).zip(&bounded) {
        assert!((b - d).abs() < 1e-9);
        if *b <= bound {
            within += 1;
            assert!((b - x).abs() < 1e-9, "{b} against {x}");
        } else {
            beyond += 1;
            assert_eq!(*x, f64::INFINITY, "{b}");
        }
    }
    assert!(
        within > 100 && beyond > 100,
        "{within} within, {beyond} beyond"
    );
}

#[test]
fn figures_are_written_for_a_scored_cloud() {
    let t = truth();
    let md = MeshDistance::new(&t.mesh.vertices, &t.mesh.faces);
    let mut m = truth_with_points(&t);
    // Lift every other point by 5 cm so the maps and histogram have something to show.
    for (k, p) in m.points3d.values_mut().enumerate() {
        if k % 2 == 0 {
            p.xyz.z += 0.05;
        }
    }
    let (r, cloud) = evaluate::score(&t, recon(m, true), &md, &ScoreOptions::default()).unwrap();
    let p = r.point_to_mesh.as_ref().unwrap();
    assert!((p.all.mean_m - 0.025).abs() < 0.003, "{:?}", p.all);
    let dir = scratch("figures");
    bench::score::write_figures(
        &t,
        &r,
        &cloud,
        bench::score::Cell::Metres(2.0),
        "rust:default",
        &dir,
    )
    .unwrap();
    for name in ["elevation", "signed_error", "point_count", "error_std"] {
        let img = image::open(dir.join(format!("map_{name}.png"))).unwrap();
        assert!(img.width() > 100 && img.height() > 100, "{name}");
    }
    for name in ["histogram.svg", "profile_cube.svg"] {
        let svg = std::fs::read_to_string(dir.join(name)).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("</svg>"), "{name}");
    }
    // Histograms of several reconstructions overlay in one chart.
    let h = p.histogram.clone();
    evaluate::figures::write_histograms(
        &[("a".into(), h.clone()), ("b".into(), h)],
        "overlay",
        &dir.join("overlay.svg"),
    )
    .unwrap();
    let svg = std::fs::read_to_string(dir.join("overlay.svg")).unwrap();
    assert!(
        svg.matches("<polyline").count() >= 2,
        "one line per reconstruction"
    );
}

#[test]
fn track_diagnostics_and_intrinsics_errors_are_what_was_put_in() {
    let t = truth();
    let md = MeshDistance::new(&t.mesh.vertices, &t.mesh.faces);
    let mut m = t.model.clone();
    let camera = m.cameras.values().next().unwrap().clone();
    // Terrain vertices in the AOI, observed where they project into an image and the depth map
    // says nothing is in front: exact tracks.
    let depths: std::collections::BTreeMap<geometry::ImageId, (usize, usize, Vec<f32>)> = m
        .images
        .values()
        .map(|im| (im.id, t.depth(&im.name).unwrap()))
        .collect();
    let mut next = 1u64;
    for v in t.mesh.vertices.iter().step_by(13) {
        let p = DVec3::from(*v);
        if !t.in_aoi(p) {
            continue;
        }
        let mut track = Vec::new();
        for im in m.images.values_mut() {
            let pc = im.cam_from_world.transform_point(p);
            let Some(xy) = camera.img_from_cam(pc) else {
                continue;
            };
            if !camera.contains(xy) {
                continue;
            }
            let (w, _, d) = &depths[&im.id];
            let z = d[xy.y as usize * w + xy.x as usize] as f64;
            if (z - pc.z).abs() > 0.05 {
                continue;
            }
            im.points2d.push(geometry::Point2D {
                xy,
                point3d_id: Some(Point3DId(next)),
            });
            track.push(geometry::TrackElement {
                image_id: im.id,
                point2d_idx: im.points2d.len() as u32 - 1,
            });
        }
        if track.len() >= 2 {
            m.points3d.insert(
                Point3DId(next),
                Point3D {
                    xyz: p,
                    color: [0; 3],
                    error: 0.0,
                    track,
                },
            );
            next += 1;
        }
    }
    let (r, _) =
        evaluate::score(&t, recon(m.clone(), true), &md, &ScoreOptions::default()).unwrap();
    let tr = r.tracks.as_ref().unwrap();
    assert!(tr.tracks > 100, "{tr:?}");
    assert_eq!(tr.consistent_fraction, Some(1.0), "{tr:?}");
    assert!(tr.reprojection_error_p95_px < 1e-6, "{tr:?}");
    // Exact observations: no image noise, and every point in the class of its track length.
    let sp = r.sparse_precision.as_ref().unwrap();
    assert!(sp.sigma_px < 1e-6, "{sp:?}");
    let classed: usize = sp.classes.iter().map(|c| c.points).sum();
    assert_eq!(classed, tr.tracks, "{sp:?}");

    // Every 4th track gets one observation of another point 10 m away: those are inconsistent.
    let ids: Vec<Point3DId> = m.points3d.keys().copied().collect();
    let mut bad = 0;
    for (k, id) in ids.iter().enumerate().step_by(4) {
        let p = m.points3d[id].xyz;
        let far = ids
            .iter()
            .find(|o| (m.points3d[*o].xyz - p).length() > 10.0)
            .copied();
        let Some(far) = far else { continue };
        let te = m.points3d[&far].track[0];
        m.points3d.get_mut(id).unwrap().track[0] = te;
        bad += 1;
        let _ = k;
    }
    let (r, _) =
        evaluate::score(&t, recon(m.clone(), true), &md, &ScoreOptions::default()).unwrap();
    let tr = r.tracks.as_ref().unwrap();
    let want = 1.0 - bad as f64 / tr.tracks as f64;
    assert!(
        (tr.consistent_fraction.unwrap() - want).abs() < 1e-9,
        "{:?} vs {want}",
        tr.consistent_fraction
    );

    // A focal length 1 % long: 1 % focal error, the same principal point.
    let c = m.cameras.values_mut().next().unwrap();
    c.params[0] *= 1.01;
    c.params[1] *= 1.01;
    let (r, _) = evaluate::score(&t, recon(m, true), &md, &ScoreOptions::default()).unwrap();
    let i = &r.intrinsics[0];
    assert!((i.focal_error_pct - 1.0).abs() < 1e-9, "{i:?}");
    assert!(i.principal_point_error_px < 1e-12);
    // The field moves by up to 1 % of the distance from the centre (at most ~3.6 px here).
    assert!(
        i.intrinsics_rms_px > 0.5 && i.intrinsics_rms_px < 3.6,
        "{i:?}"
    );
}

/// A dataset made by hand in the documented layout, as a user outside the project would: no
/// depth maps, no visibility, no objects, GCPs labelled with text. It scores; the metrics that
/// need what is missing say so (track purity `null`).
#[test]
fn a_hand_made_dataset_without_depth_maps_and_with_text_labels_scores() {
    use geometry::{Camera, CameraId, CameraModel, DVec2, Image, ImageId, Rigid3};
    let dir = scratch("hand-made-dataset");
    let camera = Camera::new(
        CameraId(1),
        CameraModel::Pinhole,
        640,
        480,
        vec![500.0, 500.0, 320.0, 240.0],
    )
    .unwrap();
    // Four nadir images 50 m above a flat 200 m square (camera z down, x east, y south).
    let down = DQuat::from_rotation_x(std::f64::consts::PI);
    let centres = [(-10.0, -10.0), (10.0, -10.0), (-10.0, 10.0), (10.0, 10.0)];
    let mut gt = Reconstruction::default();
    gt.cameras.insert(camera.id, camera.clone());
    for (k, (x, y)) in centres.iter().enumerate() {
        let c = DVec3::new(*x, *y, 50.0);
        let pose = Rigid3::new(down, -(down * c));
        let id = ImageId(k as u32 + 1);
        gt.images.insert(
            id,
            Image {
                id,
                camera_id: camera.id,
                name: format!("DJI_{:04}.JPG", k + 1),
                cam_from_world: pose,
                points2d: vec![],
            },
        );
    }
    gt.write_text(&dir.join("gt")).unwrap();
    let mesh = PlyData {
        vertices: vec![
            [-100.0, -100.0, 0.0],
            [100.0, -100.0, 0.0],
            [100.0, 100.0, 0.0],
            [-100.0, 100.0, 0.0],
        ],
        normals: None,
        colors: None,
        faces: vec![[0, 1, 2], [0, 2, 3]],
    };
    mesh.write(&dir.join("gt/mesh.ply"), PlyFormat::BinaryLittleEndian)
        .unwrap();
    std::fs::write(dir.join("manifest.json"), r#"{"gsd_m": 0.1}"#).unwrap();
    let gcps = [
        ("GCP01", -5.0, -5.0, "control"),
        ("GCP02", 5.0, -5.0, "control"),
        ("GCP03", 0.0, 5.0, "control"),
        ("CP-A", 2.0, 1.0, "check"),
    ];
    std::fs::create_dir_all(dir.join("gcp")).unwrap();
    let mut surveyed = String::from("label,x_m,y_m,z_m,role\n");
    let mut truth_csv = String::from("label,x_m,y_m,z_m\n");
    let mut obs = String::from("image,label,u_px,v_px\n");
    for (label, x, y, role) in gcps {
        surveyed += &format!("{label},{x},{y},0.01,{role}\n");
        truth_csv += &format!("{label},{x},{y},0\n");
        for im in gt.images.values() {
            let xy: DVec2 = camera
                .img_from_cam(im.cam_from_world.transform_point(DVec3::new(x, y, 0.0)))
                .unwrap();
            obs += &format!("{},{label},{},{}\n", im.name, xy.x, xy.y);
        }
    }
    std::fs::write(dir.join("gcp/gcps.csv"), surveyed).unwrap();
    std::fs::write(dir.join("gt/gcps.csv"), truth_csv).unwrap();
    std::fs::write(dir.join("gcp/observations.csv"), obs).unwrap();

    let truth = Truth::load_checked(&dir, true).unwrap();
    assert_eq!(truth.gcps.len(), 4);
    assert_eq!(truth.gcps[3].label, "CP-A");
    // The reconstruction: the true poses and points on the surface, observed in two images.
    let recon_dir = dir.join("recon");
    let mut model = gt.clone();
    for (k, p) in [DVec3::new(1.0, 2.0, 0.0), DVec3::new(-3.0, 4.0, 0.0)]
        .iter()
        .enumerate()
    {
        let mut track = Vec::new();
        for id in [ImageId(1), ImageId(4)] {
            let im = model.images.get_mut(&id).unwrap();
            let xy = camera
                .img_from_cam(im.cam_from_world.transform_point(*p))
                .unwrap();
            track.push(geometry::TrackElement {
                image_id: id,
                point2d_idx: im.points2d.len() as u32,
            });
            im.points2d.push(geometry::Point2D {
                xy,
                point3d_id: Some(Point3DId(k as u64 + 1)),
            });
        }
        model.points3d.insert(
            Point3DId(k as u64 + 1),
            Point3D {
                xyz: *p,
                color: [0; 3],
                error: 0.0,
                track,
            },
        );
    }
    model.write_text(&recon_dir).unwrap();
    let recon = Recon::load(&recon_dir).unwrap();
    let md = MeshDistance::new(&truth.mesh.vertices, &truth.mesh.faces);
    let (r, _) = evaluate::score(&truth, recon, &md, &ScoreOptions::default()).unwrap();
    assert_eq!((r.registered, r.images, r.unknown_images), (4, 4, 0));
    assert!(r.camera_center_rmse_m.unwrap() < 1e-9);
    assert!(
        r.check_points_rmse_m.unwrap() < 1e-6,
        "{:?}",
        r.check_points
    );
    assert_eq!(r.check_points.as_ref().unwrap().count, 1);
    let tracks = r.tracks.as_ref().unwrap();
    assert_eq!(tracks.consistent_fraction, None);
    let json = serde_json::to_value(&r).unwrap();
    assert!(json["tracks"]["consistent_fraction"].is_null());
    assert_eq!(json["gcp_points"][3]["label"], "CP-A");
    let text = bench::score::summary(&r);
    assert!(text.contains("not available: no gt/depth"), "{text}");
    // The surveyor's per-point table and the ASPRS figures.
    assert!(
        text.contains("CP-A") && text.contains("check") && text.contains("GCP01"),
        "{text}"
    );
    assert!(
        text.contains("RMSE_H") && text.contains("at least 30"),
        "{text}"
    );
    assert!(
        r.gcp_points
            .iter()
            .all(|p| p.reprojection_px < 1e-6 && p.observations == 4)
    );
}
