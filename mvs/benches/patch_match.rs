//! The stereo's inner loop: one PatchMatch iteration (a red and a black half-sweep) on a
//! 160 x 120 view of a slanted textured plane against four sources, and its per-pixel rate.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use geometry::DVec3;
use mvs::PatchMatchOptions;
use mvs::patch_match::{self, Problem, Source};
use mvs::synthetic::{self, Surface};

fn bench(c: &mut Criterion) {
    let cam = synthetic::pinhole(160, 120, 200.0);
    let plane = [Surface::Plane {
        normal: DVec3::new(0.2, 0.1, 1.0).normalize(),
        offset: 0.0,
    }];
    let views: Vec<_> = [(0.0, 0.0), (2.0, 0.0), (-2.0, 0.0), (0.0, 2.0), (0.0, -2.0)]
        .iter()
        .enumerate()
        .map(|(k, (x, y))| {
            let pose = synthetic::look_at(DVec3::new(*x, *y, 10.0), DVec3::new(*x, *y, 0.0));
            let (img, _) = synthetic::render(&cam, &pose, &plane);
            (synthetic::view(k, &cam, pose), img)
        })
        .collect();
    let rays = synthetic::rays(&cam);
    let o = PatchMatchOptions::default();
    let problem = Problem {
        image: &views[0].1,
        lens: views[0].0.lens,
        rays: &rays,
        sources: views[1..]
            .iter()
            .map(|(v, img)| Source::new(&views[0].0, v, img, None))
            .collect(),
        depth_range: (5.0, 14.0),
        options: &o,
        seed: 1,
    };
    let mut g = c.benchmark_group("patch_match");
    g.throughput(Throughput::Elements(160 * 120));
    g.sample_size(10);
    g.bench_function("one_iteration_160x120_4_sources", |b| {
        b.iter(|| patch_match::estimate(&problem, None, 1, 0))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
