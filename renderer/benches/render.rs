//! Render throughput on the paper's terrain (200 m x 200 m at a 1 m grid: 80,000 triangles) with
//! a sun shadow ray per sample, and the BVH against obvhs's CWBVH on the same rays.
//!
//! `cargo bench -p renderer --bench render`. Throughput is reported in camera samples per second
//! (`render/*`) and rays per second (`bvh/*`); `render/1_thread` is the per-core figure.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::{DQuat, DVec2, DVec3, Vec3A};
use renderer::bvh::{Bvh, Ray};
use renderer::*;
use std::hint::black_box;

fn hills(x: f64, y: f64) -> f64 {
    3.0 * (x / 17.0).sin() * (y / 23.0).cos()
        + 2.0 * (x / 41.0 + y / 29.0).sin()
        + 0.5 * (x / 5.0).cos() * (y / 7.0).sin()
}

fn terrain() -> TriangleMesh {
    TriangleMesh::heightfield(DVec2::new(-100.0, -100.0), 200, 200, 1.0, hills)
}

fn scene() -> Scene {
    let mut b = SceneBuilder::new();
    let texels: Vec<[u8; 3]> = (0..512 * 512)
        .map(|k| {
            let (i, j) = (k % 512, k / 512);
            let v = ((i * 7 + j * 13) ^ (i * j)) % 200 + 30;
            [v as u8, (v / 2 + 60) as u8, (v / 3 + 20) as u8]
        })
        .collect();
    let tex = b.add_texture(Texture::new(
        512,
        512,
        texels,
        TextureFilter::Bilinear,
        TextureWrap::Repeat,
    ));
    let m = b.add_material(Material {
        albedo: Albedo::Layered(vec![TextureLayer {
            texture: tex,
            tiling: [10.0, 10.0],
            alpha: 1.0,
        }]),
        shading: Shading::Lambertian,
    });
    b.add_mesh(&terrain(), m);
    let sun = Sun {
        direction_to_sun: DVec3::new(0.0, -(30f64.to_radians().sin()), 30f64.to_radians().cos()),
        intensity: 1.0,
        color: [1.0; 3],
    };
    b.build(Lighting {
        sun: Some(sun),
        ambient_intensity: 0.25,
        ambient_color: [1.0; 3],
    })
}

/// A nadir camera 60 m above the middle of the terrain, rotated 10 degrees about its axis.
fn camera() -> (geometry::Camera, geometry::Rigid3) {
    let cam = geometry::Camera::pinhole_from_hfov(geometry::CameraId(1), 400, 300, 60.0);
    // Camera z down (nadir), x east, y south.
    let world_from_cam =
        DQuat::from_rotation_z(10f64.to_radians()) * DQuat::from_rotation_x(std::f64::consts::PI);
    (
        cam,
        geometry::Rigid3::cam_from_world_from_center(DVec3::new(3.0, -7.0, 60.0), world_from_cam),
    )
}

fn bench_render(c: &mut Criterion) {
    let scene = scene();
    let (cam, pose) = camera();
    let options = RenderOptions {
        samples_per_pixel: 16,
        ..Default::default()
    };
    let samples = cam.width * cam.height * options.samples_per_pixel as u64;
    let mut g = c.benchmark_group("render");
    g.sample_size(10);
    g.throughput(Throughput::Elements(samples));
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        g.bench_function(format!("{threads}_thread"), |b| {
            b.iter(|| pool.install(|| black_box(render(&scene, &cam, &pose, &options))))
        });
    }
    g.finish();
}

fn bench_bvh(c: &mut Criterion) {
    let mesh = terrain();
    let tris: Vec<[DVec3; 3]> = mesh
        .triangles
        .iter()
        .map(|t| t.map(|i| mesh.positions[i as usize]))
        .collect();
    let (cam, pose) = camera();
    let world_from_cam = pose.inverse();
    let rays: Vec<Ray> = (0..100_000u32)
        .map(|k| {
            let xy = DVec2::new((k % 400) as f64 + 0.5, ((k / 400) % 300) as f64 + 0.5);
            camera_ray(&cam, &world_from_cam, xy).unwrap()
        })
        .collect();
    let ours = Bvh::build(&tris);
    let obv_tris: Vec<obvhs::triangle::Triangle> = tris
        .iter()
        .map(|t| {
            let v = |p: DVec3| Vec3A::new(p.x as f32, p.y as f32, p.z as f32);
            obvhs::triangle::Triangle {
                v0: v(t[0]),
                v1: v(t[1]),
                v2: v(t[2]),
            }
        })
        .collect();
    let cwbvh = obvhs::cwbvh::builder::build_cwbvh_from_tris(
        &obv_tris,
        obvhs::BvhBuildParams::medium_build(),
        &mut std::time::Duration::default(),
    );

    let mut g = c.benchmark_group("bvh");
    g.throughput(Throughput::Elements(rays.len() as u64));
    g.bench_function("ours_closest_hit_f64_triangles", |b| {
        b.iter(|| {
            rays.iter()
                .filter(|r| ours.intersect(r, 0.0, f64::INFINITY).is_some())
                .count()
        })
    });
    g.bench_function("ours_closest_hit_packets_of_4", |b| {
        b.iter(|| {
            rays.chunks_exact(4)
                .map(|c| {
                    ours.intersect4(&[c[0], c[1], c[2], c[3]], 0.0)
                        .iter()
                        .filter(|h| h.is_some())
                        .count()
                })
                .sum::<usize>()
        })
    });
    g.bench_function("obvhs_cwbvh_closest_hit_f32_triangles", |b| {
        b.iter(|| {
            rays.iter()
                .filter(|r| {
                    let o = Vec3A::new(r.origin.x as f32, r.origin.y as f32, r.origin.z as f32);
                    let d = Vec3A::new(
                        r.direction.x as f32,
                        r.direction.y as f32,
                        r.direction.z as f32,
                    );
                    let ray = obvhs::ray::Ray::new_inf(o, d);
                    let mut hit = obvhs::ray::RayHit::none();
                    cwbvh.ray_traverse(ray, &mut hit, |ray, id| {
                        obv_tris[cwbvh.primitive_indices[id] as usize].intersect(ray)
                    })
                })
                .count()
        })
    });
    g.finish();
}

criterion_group!(benches, bench_render, bench_bvh);
criterion_main!(benches);
