//! SIFT extraction and descriptor matching on two overlapping 600 x 400 nadir images of the
//! uas-seed scene (its ci camera), rendered here without degradations.
//!
//! `cargo bench -p sfm --bench features`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sfm::features::sift::{SiftOptions, extract};
use sfm::image::GrayImage;

fn two_images() -> (GrayImage, GrayImage) {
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
    (out.pop().unwrap(), b)
}

fn features(c: &mut Criterion) {
    let (a, b) = two_images();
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
