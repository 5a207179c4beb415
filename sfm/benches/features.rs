//! SIFT extraction and descriptor matching on two overlapping 600 x 400 nadir images of the
//! uas-seed scene (its ci camera), rendered here without degradations: brute force against
//! guided matching (the strongest features' geometry first, then each feature against the
//! candidates on its epipolar segment), both at the default preset's settings.
//!
//! `cargo bench -p sfm --bench features`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec2;
use sfm::features::sift::{SiftOptions, extract};
use sfm::guided::{GuidedImage, PairMatching, match_pair, strongest};
use sfm::image::GrayImage;

fn two_images() -> (GrayImage, GrayImage, geometry::Camera) {
    let scene = bench_scenes::catalog::find("uas-seed").unwrap();
    let mut def = scene.preset("ci").unwrap().clone();
    def.degradations = Default::default();
    def.render.samples_per_pixel = 4;
    let mut world = bench_scenes::world::build(&def);
    let camera = bench_scenes::dataset::camera_of(&def);
    let images = bench_scenes::dataset::plan_images(&def, &world, 1);
    let mut out = Vec::new();
    for im in &images[9..11] {
        world.scene.lighting.sun = Some(renderer::Sun {
            direction_to_sun: im.direction_to_sun,
            intensity: 1.0,
            color: [1.0; 3],
        });
        let opts = renderer::RenderOptions {
            samples_per_pixel: 4,
            ..Default::default()
        };
        let r = renderer::render(&world.scene, &camera, &im.cam_from_world, &opts);
        out.push(GrayImage::from_rgb8(&r.to_srgb8(1.0)));
    }
    let b = out.pop().unwrap();
    (out.pop().unwrap(), b, camera)
}

fn features(c: &mut Criterion) {
    let (a, b, camera) = two_images();
    let o = SiftOptions::default();
    let mut g = c.benchmark_group("sift");
    g.sample_size(10);
    g.throughput(Throughput::Elements((a.width * a.height) as u64));
    g.bench_function("extract_600x400", |bench| bench.iter(|| extract(&a, &o)));
    g.finish();
    let (fa, fb) = (extract(&a, &o), extract(&b, &o));
    let mut g = c.benchmark_group("matching");
    g.throughput(Throughput::Elements((fa.len() * fb.len()) as u64));
    g.bench_function(format!("float_{}x{}", fa.len(), fb.len()), |bench| {
        bench.iter(|| sfm::matching::match_features(&fa, &fb, &Default::default()))
    });
    let s = sfm::settings::Settings::preset("default").unwrap();
    let px = |f: &sfm::features::FeatureSet| -> Vec<Option<DVec2>> {
        f.keypoints
            .iter()
            .map(|k| Some(DVec2::new(k.x as f64, k.y as f64)))
            .collect()
    };
    let norm = |p: &[Option<DVec2>]| -> Vec<Option<DVec2>> {
        p.iter()
            .map(|x| camera.cam_from_img(x.unwrap()).ok())
            .collect()
    };
    let (sa, sb) = (
        strongest(&fa, s.guided.first_pass_features),
        strongest(&fb, s.guided.first_pass_features),
    );
    let (pa, pb) = (px(&fa), px(&fb));
    let (na, nb) = (norm(&pa), norm(&pb));
    let image = |f, st, p, n| GuidedImage {
        features: f,
        strongest: st,
        pixels: p,
        normalised: n,
    };
    let (ia, ib) = (image(&fa, &sa, &pa, &na), image(&fb, &sb, &pb, &nb));
    let focal = 0.5 * (camera.focal().0 + camera.focal().1);
    let first = |seeds: &[sfm::matching::Match]| {
        sfm::two_view::estimate(
            &camera,
            &fa.keypoints,
            &camera,
            &fb.keypoints,
            seeds,
            &s.two_view,
            1,
        )
    };
    let (_, how) = match_pair(&ia, &ib, first, focal, &s.guided, &s.matching);
    assert_eq!(
        how,
        PairMatching::Guided,
        "the pair must be guided to time guidance"
    );
    g.bench_function(format!("guided_{}x{}", fa.len(), fb.len()), |bench| {
        bench.iter(|| match_pair(&ia, &ib, first, focal, &s.guided, &s.matching))
    });
    g.finish();
    let (matches, _) = match_pair(&ia, &ib, first, focal, &s.guided, &s.matching);
    refinement(c, [a, b], [fa.keypoints, fb.keypoints], &matches, &s.refine);
}

/// Track refinement of the guided matches (tracks of two) on the pair with Gaussian noise of
/// sigma 0.05 added (narrow fits correlating about 0.8 at the median, as on uas-seed standard): narrow fits, then the wide pass on the
/// noise-limited tracks, as the default preset runs it on uas-seed.
fn refinement(
    c: &mut Criterion,
    images: [GrayImage; 2],
    keypoints: [Vec<sfm::features::Keypoint>; 2],
    matches: &[sfm::matching::Match],
    o: &sfm::refine::RefineOptions,
) {
    let mut state = 7u64;
    let images = images.map(|mut img| {
        for v in &mut img.data {
            let (u, w) = (sfm::bundle::lcg(&mut state), sfm::bundle::lcg(&mut state));
            let g = (-2.0 * u.max(1e-12).ln()).sqrt() * (std::f64::consts::TAU * w).cos();
            *v += (0.05 * g) as f32;
        }
        img
    });
    let tracks: Vec<Vec<(usize, usize)>> = matches
        .iter()
        .map(|&(i, j)| vec![(0, i as usize), (1, j as usize)])
        .collect();
    let load = |i: usize| Ok(images[i].clone());
    let run = || {
        let mut kps = keypoints.to_vec();
        sfm::refine::refine_tracks(&mut kps, &tracks, &[usize::MAX; 2], &load, o)
            .unwrap()
            .report
    };
    let report = run();
    assert!(
        report.wide_tracks > 0,
        "the bench must time the wide pass: {report:?}"
    );
    let mut g = c.benchmark_group("refine");
    g.sample_size(10);
    g.throughput(Throughput::Elements(tracks.len() as u64));
    g.bench_function(
        format!("tracks_{}_wide_{}", tracks.len(), report.wide_tracks),
        |bench| bench.iter(run),
    );
    g.finish();
}

criterion_group!(benches, features);

fn bundle(c: &mut Criterion) {
    let truth = sfm::bundle::synthetic_problem();
    let mut start = truth.clone();
    start.fixed_poses[0] = true;
    start.fixed_translation = Some((1, 0));
    for x in start.points.iter_mut() {
        x.z += 0.05;
    }
    let o = sfm::bundle::BundleOptions {
        max_iterations: 1,
        intrinsics: sfm::bundle::IntrinsicsMode::FocalRadial,
        ..Default::default()
    };
    let mut g = c.benchmark_group("bundle");
    g.throughput(Throughput::Elements(start.observations.len() as u64));
    g.bench_function(
        format!(
            "one_iteration_8_images_{}_observations",
            start.observations.len()
        ),
        |b| {
            b.iter(|| {
                let mut p = start.clone();
                sfm::bundle::bundle_adjust(&mut p, &o)
            })
        },
    );
    // The reduced camera system dense and sparse, on a block of 20 x 20 images (2400
    // unknowns): where `sparse_above` should sit.
    let mut block = sfm::bundle::synthetic_block(20, 20, 12000);
    block.fixed_poses[0] = true;
    block.fixed_translation = Some((1, 0));
    for x in block.points.iter_mut() {
        x.z += 0.05;
    }
    for (name, sparse_above) in [("dense", usize::MAX), ("sparse", 0)] {
        let o = sfm::bundle::BundleOptions {
            max_iterations: 1,
            sparse_above,
            ..Default::default()
        };
        g.bench_function(format!("one_iteration_400_images_{name}"), |b| {
            b.iter(|| {
                let mut p = block.clone();
                sfm::bundle::bundle_adjust(&mut p, &o)
            })
        });
    }
    g.finish();
}

criterion_group!(ba, bundle);
criterion_main!(benches, ba);
