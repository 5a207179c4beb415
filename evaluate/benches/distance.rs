//! Signed point-to-mesh distance throughput against the uas-seed mesh (200 m x 200 m hills at a
//! 1 m grid, the cube, ten GCP targets: 80k triangles), for points within half a metre of the
//! surface, as a reconstruction's are. Goal: 2 million points per second on 2 cores.
//!
//! `cargo bench -p evaluate --bench distance`; `UAS_CLOUD=path.xyz` also writes the cloud as
//! text, for timing CloudCompare's C2M on the same points and mesh.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use evaluate::distance::MeshDistance;
use glam::DVec3;

fn uas_mesh() -> geometry::PlyData {
    let scene = bench_scenes::catalog::find("uas-seed").unwrap();
    let mut def = scene.preset("ci").unwrap().clone();
    // Geometry only: tiny textures.
    def.textures.values_mut().for_each(|t| t.texels = 16);
    bench_scenes::world::build(&def).mesh
}

fn points_near(mesh: &geometry::PlyData, n: usize) -> Vec<DVec3> {
    let mut s = 1u64;
    let mut r = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let f = mesh.faces[(r() * mesh.faces.len() as f64) as usize % mesh.faces.len()];
            let [a, b, c] = f.map(|i| DVec3::from(mesh.vertices[i as usize]));
            let (u, v) = (r(), r());
            let (u, v) = if u + v > 1.0 {
                (1.0 - u, 1.0 - v)
            } else {
                (u, v)
            };
            a + (b - a) * u + (c - a) * v + DVec3::new(r() - 0.5, r() - 0.5, r() - 0.5)
        })
        .collect()
}

fn distance(c: &mut Criterion) {
    let mesh = uas_mesh();
    let md = MeshDistance::new(&mesh.vertices, &mesh.faces);
    let pts = points_near(&mesh, 1_000_000);
    if let Ok(path) = std::env::var("UAS_CLOUD") {
        let text: String = pts
            .iter()
            .map(|p| format!("{:.6} {:.6} {:.6}\n", p.x, p.y, p.z))
            .collect();
        std::fs::write(&path, text).unwrap();
        mesh.write(
            std::path::Path::new(&format!("{path}.mesh.ply")),
            geometry::PlyFormat::BinaryLittleEndian,
        )
        .unwrap();
    }
    let mut g = c.benchmark_group("signed_distance");
    g.sample_size(10);
    g.throughput(Throughput::Elements(pts.len() as u64));
    g.bench_function("uas_seed_1M_points_all_threads", |b| {
        b.iter(|| md.signed_distances(&pts))
    });
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    g.bench_function("uas_seed_1M_points_1_thread", |b| {
        b.iter(|| one.install(|| md.signed_distances(&pts)))
    });
    g.finish();
    c.bench_function("bvh_build_uas_seed", |b| {
        b.iter(|| MeshDistance::new(&mesh.vertices, &mesh.faces))
    });
}

/// The whole dense score (signed distances, their statistics, accuracy, completeness and
/// F-score at five tolerances, overall and in the AOI) of a 20 M point cloud within half a
/// metre of the uas-seed mesh at the paper's 1 cm GSD, every face seen: the size of a
/// full-resolution medium-to-high dense cloud, put in Morton order first as `score` does.
/// Goal: seconds, not minutes.
fn dense_score(c: &mut Criterion) {
    let mesh = uas_mesh();
    let md = MeshDistance::new(&mesh.vertices, &mesh.faces);
    let seen: std::collections::BTreeMap<u32, u32> =
        (0..mesh.faces.len() as u32).map(|f| (f, 1)).collect();
    let truth = evaluate::truth::Truth {
        dir: "uas-seed".into(),
        gsd_m: 0.01,
        aoi_m: Some([-50.0, -50.0, 50.0, 50.0]),
        model: Default::default(),
        mesh: mesh.clone(),
        gcps: vec![],
        observations: vec![],
        visibility: [("a".to_string(), seen.clone()), ("b".to_string(), seen)]
            .into_iter()
            .collect(),
        objects: vec![],
    };
    let opts = evaluate::score::ScoreOptions::default();
    let pts = points_near(&mesh, 20_000_000);
    let mut g = c.benchmark_group("dense_score");
    g.sample_size(10);
    g.throughput(Throughput::Elements(pts.len() as u64));
    g.bench_function("uas_seed_20M_points_1cm_gsd", |b| {
        b.iter(|| {
            let samples = evaluate::score::completeness_samples(
                &truth,
                opts.completeness_spacing_gsd * truth.gsd_m,
                opts.max_completeness_samples,
            );
            let cloud = evaluate::cloud_tree::into_morton_order(pts.clone());
            evaluate::score::cloud_score(&truth, &cloud, &md, &samples, &opts)
        })
    });
    g.finish();
}

criterion_group!(benches, distance, dense_score);
criterion_main!(benches);
