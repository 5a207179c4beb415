//! PatchMatch and fusion against surfaces of known depth: a level and a slanted plane, a
//! sphere on a plane; the same maps at one and two threads.

use geometry::DVec3;
use mvs::depth_map::DepthMap;
use mvs::fusion::{FusionView, fuse_view};
use mvs::patch_match::{self, Problem, Source, SourceDepth};
use mvs::synthetic::{self, Surface};
use mvs::view::{LevelImage, ViewGeometry};
use mvs::{FusionOptions, PatchMatchOptions};

struct Scene {
    views: Vec<ViewGeometry>,
    images: Vec<LevelImage>,
    truth: Vec<Vec<f32>>,
    rays: Vec<[f32; 2]>,
}

/// Five nadir views 10 m above z = 0: the reference and four 2 m off it (11 degrees).
fn scene(surfaces: &[Surface]) -> Scene {
    let cam = synthetic::pinhole(160, 120, 200.0);
    let centers = [(0.0, 0.0), (2.0, 0.0), (-2.0, 0.0), (0.0, 2.0), (0.0, -2.0)];
    let (mut views, mut images, mut truth) = (Vec::new(), Vec::new(), Vec::new());
    for (k, (x, y)) in centers.iter().enumerate() {
        let c = DVec3::new(*x, *y, 10.0);
        let pose = synthetic::look_at(c, DVec3::new(*x, *y, 0.0));
        let (img, depth) = synthetic::render(&cam, &pose, surfaces);
        views.push(synthetic::view(k, &cam, pose));
        images.push(img);
        truth.push(depth);
    }
    Scene {
        views,
        images,
        truth,
        rays: synthetic::rays(&cam),
    }
}

fn problem<'a>(
    s: &'a Scene,
    reference: usize,
    o: &'a PatchMatchOptions,
    maps: Option<&'a [DepthMap]>,
) -> Problem<'a> {
    let sources = (0..s.views.len())
        .filter(|j| *j != reference)
        .map(|j| {
            let depth = maps.map(|m| SourceDepth {
                map: &m[j],
                rays: &s.rays,
            });
            Source::new(&s.views[reference], &s.views[j], &s.images[j], depth)
        })
        .collect();
    Problem {
        image: &s.images[reference],
        lens: s.views[reference].lens,
        rays: &s.rays,
        sources,
        depth_range: (5.0, 14.0),
        options: o,
        seed: 7 + reference as u64,
    }
}

/// Fraction of the interior pixels with a depth within `rel` of the truth, and the median
/// relative error of those with a depth.
fn accuracy(map: &DepthMap, truth: &[f32], rel: f32) -> (f64, f64) {
    let (mut good, mut all, mut errs) = (0usize, 0usize, Vec::new());
    for y in 10..map.height - 10 {
        for x in 10..map.width - 10 {
            let k = y * map.width + x;
            if truth[k] <= 0.0 {
                continue;
            }
            all += 1;
            if map.depth[k] > 0.0 {
                let e = (map.depth[k] - truth[k]).abs() / truth[k];
                errs.push(e as f64);
                if e < rel {
                    good += 1;
                }
            }
        }
    }
    errs.sort_by(f64::total_cmp);
    (good as f64 / all as f64, errs[errs.len() / 2])
}

#[test]
fn a_level_and_a_slanted_plane_are_recovered_to_a_fraction_of_a_pixel() {
    let o = PatchMatchOptions::default();
    for normal in [DVec3::Z, DVec3::new(0.35, -0.2, 1.0).normalize()] {
        let s = scene(&[Surface::Plane {
            normal,
            offset: 0.0,
        }]);
        let map = patch_match::estimate(&problem(&s, 0, &o, None), None, o.iterations, 0);
        let (within, median) = accuracy(&map, &s.truth[0], 0.005);
        // 0.5 % of 10 m is 5 cm, a third of a pixel of disparity at this baseline.
        assert!(
            within > 0.9,
            "normal {normal}: {within} within 0.5 %, median {median}"
        );
        assert!(
            median < 0.002,
            "normal {normal}: median relative error {median}"
        );
        // The normals agree with the plane's (in the reference frame; it faces the camera).
        let n_cam = s.views[0].cam_from_world.transform_vector(normal);
        let mut angles: Vec<f64> = map
            .normal
            .iter()
            .zip(&map.depth)
            .filter(|(_, d)| **d > 0.0)
            .map(|(n, _)| {
                let n = DVec3::new(n[0] as f64, n[1] as f64, n[2] as f64);
                n.dot(n_cam).clamp(-1.0, 1.0).acos().to_degrees()
            })
            .collect();
        angles.sort_by(f64::total_cmp);
        assert!(
            angles[angles.len() / 2] < 5.0,
            "median normal error {} deg",
            angles[angles.len() / 2]
        );
    }
}

#[test]
fn a_sphere_on_a_plane_is_recovered_and_the_geometric_pass_does_not_lose_it() {
    let o = PatchMatchOptions::default();
    let s = scene(&[
        Surface::Sphere {
            center: DVec3::new(0.0, 0.0, 0.0),
            radius: 2.5,
        },
        Surface::Plane {
            normal: DVec3::Z,
            offset: -1.0,
        },
    ]);
    let photometric: Vec<DepthMap> = (0..s.views.len())
        .map(|i| patch_match::estimate(&problem(&s, i, &o, None), None, o.iterations, 0))
        .collect();
    let (within, median) = accuracy(&photometric[0], &s.truth[0], 0.005);
    assert!(within > 0.8, "{within} within 0.5 %, median {median}");
    assert!(median < 0.003, "median relative error {median}");
    let geometric = patch_match::estimate(
        &problem(&s, 0, &o, Some(&photometric)),
        Some(&photometric[0]),
        o.geometric_iterations,
        o.iterations,
    );
    let (within_g, median_g) = accuracy(&geometric, &s.truth[0], 0.005);
    assert!(
        within_g >= within - 0.02,
        "geometric {within_g} against photometric {within}"
    );
    assert!(median_g < 0.003, "median relative error {median_g}");
}

#[test]
fn the_maps_are_the_same_at_one_and_two_threads() {
    let o = PatchMatchOptions::default();
    let s = scene(&[Surface::Plane {
        normal: DVec3::new(0.2, 0.1, 1.0).normalize(),
        offset: 0.0,
    }]);
    let at = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| patch_match::estimate(&problem(&s, 0, &o, None), None, 2, 0))
    };
    assert_eq!(at(1), at(2));
}

#[test]
fn fusion_emits_each_surface_point_once_per_owner_on_the_surface() {
    let o = PatchMatchOptions::default();
    let plane = DVec3::new(0.1, 0.25, 1.0).normalize();
    let s = scene(&[Surface::Plane {
        normal: plane,
        offset: 0.0,
    }]);
    let maps: Vec<DepthMap> = (0..s.views.len())
        .map(|i| patch_match::estimate(&problem(&s, i, &o, None), None, o.iterations, 0))
        .collect();
    let fuse = |fo: &FusionOptions| {
        let mut points = Vec::new();
        for i in 0..s.views.len() {
            let fv = |j: usize| FusionView {
                view: &s.views[j],
                map: &maps[j],
                rays: &s.rays,
                relative_noise: 0.0,
            };
            let others: Vec<FusionView> = (0..s.views.len()).filter(|j| *j != i).map(fv).collect();
            points.extend(fuse_view(&fv(i), &s.images[i].rgb, &others, fo).0);
        }
        points
    };
    let pixels = 160 * 120;
    // Five overlapping views, each surface patch emitted once: about one image's worth.
    let once = fuse(&FusionOptions {
        owners: 1,
        ..Default::default()
    });
    assert!(
        once.len() > pixels / 2 && once.len() < 2 * pixels,
        "{} points",
        once.len()
    );
    // By its first three agreeing images: about three times as many.
    let fo = FusionOptions::default();
    assert_eq!(fo.owners, 3);
    let points = fuse(&fo);
    let ratio = points.len() as f64 / once.len() as f64;
    assert!((2.0..=3.2).contains(&ratio), "{ratio}");
    let mut dist: Vec<f64> = points.iter().map(|p| plane.dot(p.xyz).abs()).collect();
    dist.sort_by(f64::total_cmp);
    // The median within 1 cm (a fifth of a pixel's footprint), 95 % within 5 cm.
    assert!(
        dist[dist.len() / 2] < 0.01,
        "median {} m",
        dist[dist.len() / 2]
    );
    assert!(
        dist[dist.len() * 95 / 100] < 0.05,
        "95th percentile {} m",
        dist[dist.len() * 95 / 100]
    );
}

#[test]
fn a_coarse_plane_upsamples_to_the_fine_pixels_depths() {
    let fine_cam = synthetic::pinhole(160, 120, 200.0);
    let coarse_cam = fine_cam.scaled(0.5, 80, 60);
    let normal = DVec3::new(0.3, -0.2, 1.0).normalize();
    let plane = [Surface::Plane {
        normal,
        offset: 0.0,
    }];
    let pose = synthetic::look_at(DVec3::new(0.0, 0.0, 10.0), DVec3::ZERO);
    let (_, coarse_depth) = synthetic::render(&coarse_cam, &pose, &plane);
    let (_, fine_depth) = synthetic::render(&fine_cam, &pose, &plane);
    let n_cam = pose.transform_vector(normal);
    let mut coarse = DepthMap::empty(80, 60);
    for k in 0..80 * 60 {
        coarse.depth[k] = coarse_depth[k];
        coarse.normal[k] = [n_cam.x as f32, n_cam.y as f32, n_cam.z as f32];
    }
    let fine = patch_match::upsample(
        &coarse,
        &synthetic::rays(&coarse_cam),
        &synthetic::rays(&fine_cam),
        160,
        120,
    );
    for k in 0..160 * 120 {
        let e = (fine.depth[k] - fine_depth[k]).abs() / fine_depth[k];
        assert!(
            e < 1e-4,
            "pixel {k}: {} against {}",
            fine.depth[k],
            fine_depth[k]
        );
    }
}
