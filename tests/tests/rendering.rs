//! Renderer properties with analytic answers: Lambertian radiance, cast shadows, ground-truth
//! buffers, distortion rendered through the camera model, determinism across thread counts.

use geometry::{Camera, CameraId, CameraModel, DQuat, DVec2, DVec3, Rigid3};
use renderer::*;

fn nadir_pose(center: DVec3) -> Rigid3 {
    // Camera z down, x east, y south.
    Rigid3::cam_from_world_from_center(center, DQuat::from_rotation_x(std::f64::consts::PI))
}

fn plane(albedo: [f32; 3], half_m: f64) -> (TriangleMesh, [f32; 3]) {
    let mesh = TriangleMesh::quad(
        DVec3::new(-half_m, -half_m, 0.0),
        DVec3::new(half_m, -half_m, 0.0),
        DVec3::new(half_m, half_m, 0.0),
        DVec3::new(-half_m, half_m, 0.0),
    );
    (mesh, albedo)
}

fn lit_scene(meshes: &[(TriangleMesh, [f32; 3])], sun: Sun, ambient: f32) -> Scene {
    let mut b = SceneBuilder::new();
    for (mesh, albedo) in meshes {
        let m = b.add_material(Material {
            albedo: Albedo::Constant(*albedo),
            shading: Shading::Lambertian,
        });
        b.add_mesh(mesh, m);
    }
    b.build(Lighting {
        sun: Some(sun),
        ambient_intensity: ambient,
        ambient_color: [1.0; 3],
    })
}

#[test]
fn lambertian_plane_renders_albedo_times_cos_sun_plus_ambient() {
    let albedo = [0.5, 0.3, 0.2];
    for theta_deg in [0.0f64, 30.0, 60.0] {
        let t = theta_deg.to_radians();
        let sun = Sun {
            direction_to_sun: DVec3::new(t.sin(), 0.0, t.cos()),
            intensity: 1.0,
            color: [1.0; 3],
        };
        let scene = lit_scene(&[plane(albedo, 50.0)], sun, 0.25);
        let cam = Camera::pinhole_from_hfov(CameraId(1), 32, 24, 40.0);
        let out = render(
            &scene,
            &cam,
            &nadir_pose(DVec3::new(0.0, 0.0, 10.0)),
            &RenderOptions::default(),
        );
        let expected: Vec<f32> = albedo.iter().map(|a| a * (t.cos() as f32 + 0.25)).collect();
        for l in &out.radiance {
            for c in 0..3 {
                assert!(
                    (l[c] - expected[c]).abs() < 1e-6,
                    "theta {theta_deg}: {l:?} vs {expected:?}"
                );
            }
        }
        // The 8-bit image is the sRGB encoding of that value, within quantisation.
        let img = out.to_srgb8(1.0);
        for p in img.pixels() {
            for c in 0..3 {
                assert_eq!(p[c], linear_to_srgb8(expected[c]));
                let back = srgb_to_linear(p[c]);
                assert!((back - expected[c]).abs() < 0.01);
            }
        }
    }
}

#[test]
fn shadow_of_a_box_falls_where_geometry_says() {
    // A 2 m tall square pillar (1 m x 1 m) on a plane, sun 45 deg from the zenith towards +x:
    // the shadow is the pillar's footprint shifted by up to 2 m towards -x.
    let s = 45f64.to_radians();
    let sun = Sun {
        direction_to_sun: DVec3::new(s.sin(), 0.0, s.cos()),
        intensity: 1.0,
        color: [1.0; 3],
    };
    let (x0, x1, y0, y1, h) = (-0.5, 0.5, -0.5, 0.5, 2.0);
    let p = |x, y, z| DVec3::new(x, y, z);
    let pillar = vec![
        TriangleMesh::quad(p(x0, y0, h), p(x1, y0, h), p(x1, y1, h), p(x0, y1, h)),
        TriangleMesh::quad(p(x0, y0, 0.0), p(x1, y0, 0.0), p(x1, y0, h), p(x0, y0, h)),
        TriangleMesh::quad(p(x1, y0, 0.0), p(x1, y1, 0.0), p(x1, y1, h), p(x1, y0, h)),
        TriangleMesh::quad(p(x1, y1, 0.0), p(x0, y1, 0.0), p(x0, y1, h), p(x1, y1, h)),
        TriangleMesh::quad(p(x0, y1, 0.0), p(x0, y0, 0.0), p(x0, y0, h), p(x0, y1, h)),
    ];
    let mut meshes = vec![plane([1.0; 3], 20.0)];
    meshes.extend(pillar.into_iter().map(|m| (m, [1.0f32; 3])));
    let scene = lit_scene(&meshes, sun, 0.25);
    let cam = Camera::pinhole_from_hfov(CameraId(1), 200, 200, 60.0);
    let pose = nadir_pose(DVec3::new(0.0, 0.0, 30.0));
    let out = render(
        &scene,
        &cam,
        &pose,
        &RenderOptions {
            samples_per_pixel: 1,
            ..Default::default()
        },
    );
    let world_from_cam = pose.inverse();
    let (mut checked_shadow, mut checked_lit) = (0, 0);
    for y in 0..200u32 {
        for x in 0..200u32 {
            let i = (y * 200 + x) as usize;
            if out.object_id[i] != 0 {
                continue; // not the ground plane
            }
            let ray = camera_ray(
                &cam,
                &world_from_cam,
                DVec2::new(x as f64 + 0.5, y as f64 + 0.5),
            )
            .unwrap();
            let g = ray.origin + ray.direction * scene.intersect(&ray).unwrap().t;
            // Analytic shadow: the ground point's ray to the sun passes through the pillar.
            let in_shadow_at = |g: DVec3| {
                (0..=400).any(|k| {
                    let q = g + sun.direction_to_sun * (h * k as f64 / 400.0 / s.cos());
                    q.x > x0 && q.x < x1 && q.y > y0 && q.y < y1
                })
            };
            let in_shadow = in_shadow_at(g);
            // Skip pixels within 2 cm of the shadow's edge, where the centre sampling decides.
            let near_edge = [DVec3::X, -DVec3::X, DVec3::Y, -DVec3::Y]
                .iter()
                .any(|d| in_shadow_at(g + *d * 0.02) != in_shadow);
            if near_edge {
                continue;
            }
            let l = out.radiance[i][0];
            if in_shadow {
                assert!(
                    (l - 0.25).abs() < 1e-6,
                    "pixel ({x}, {y}) at {g} should be shadowed, radiance {l}"
                );
                checked_shadow += 1;
            } else {
                assert!(
                    (l - (s.cos() as f32 + 0.25)).abs() < 1e-6,
                    "pixel ({x}, {y}) at {g} should be lit, radiance {l}"
                );
                checked_lit += 1;
            }
        }
    }
    assert!(
        checked_shadow > 50 && checked_lit > 1000,
        "{checked_shadow} shadowed, {checked_lit} lit pixels checked"
    );
}

#[test]
fn depth_normal_and_id_buffers_are_exact() {
    // A tilted plane z = 0.2 x seen from above: depth is the camera-frame z of the hit.
    let mut mesh = TriangleMesh::quad(
        DVec3::new(-20.0, -20.0, -4.0),
        DVec3::new(20.0, -20.0, 4.0),
        DVec3::new(20.0, 20.0, 4.0),
        DVec3::new(-20.0, 20.0, -4.0),
    );
    mesh.uvs = None;
    let sun = Sun {
        direction_to_sun: DVec3::Z,
        intensity: 1.0,
        color: [1.0; 3],
    };
    let scene = lit_scene(&[(mesh, [0.5; 3])], sun, 0.0);
    let cam = Camera::pinhole_from_hfov(CameraId(1), 40, 30, 50.0);
    let pose = nadir_pose(DVec3::new(1.0, 2.0, 15.0));
    let out = render(&scene, &cam, &pose, &RenderOptions::default());
    let n = DVec3::new(-0.2, 0.0, 1.0).normalize();
    let world_from_cam = pose.inverse();
    for y in 0..30u32 {
        for x in 0..40u32 {
            let i = (y * 40 + x) as usize;
            let ray = camera_ray(
                &cam,
                &world_from_cam,
                DVec2::new(x as f64 + 0.5, y as f64 + 0.5),
            )
            .unwrap();
            // Analytic intersection with z = 0.2 x.
            let t = (0.2 * ray.origin.x - ray.origin.z) / (ray.direction.z - 0.2 * ray.direction.x);
            let z_cam = pose.transform_point(ray.origin + ray.direction * t).z;
            assert!(
                (out.depth_m[i] as f64 - z_cam).abs() < 1e-5,
                "depth {} vs {z_cam}",
                out.depth_m[i]
            );
            let got = DVec3::new(
                out.normal[i][0] as f64,
                out.normal[i][1] as f64,
                out.normal[i][2] as f64,
            );
            assert!((got - n).length() < 1e-6, "normal {got} vs {n}");
            assert!(out.triangle_id[i] < 2 && out.object_id[i] == 0);
            // Lit by the zenith sun at cos = n.z.
            assert!((out.radiance[i][0] - 0.5 * n.z as f32).abs() < 1e-6);
        }
    }
}

#[test]
fn a_distorted_camera_sees_each_point_where_its_model_projects_it() {
    // A grid of small white discs; in the OPENCV render each disc's centroid of brightness lies
    // at the distorted projection of its centre (rendered through the model, not resampled).
    let cam = Camera::new(
        CameraId(1),
        CameraModel::OpenCv,
        320,
        240,
        vec![250.0, 250.0, 160.0, 120.0, -0.15, 0.03, 1e-3, -5e-4],
    )
    .unwrap();
    let pose = nadir_pose(DVec3::new(0.0, 0.0, 10.0));
    let mut b = SceneBuilder::new();
    let white = b.add_material(Material {
        albedo: Albedo::Constant([1.0; 3]),
        shading: Shading::Shadeless,
    });
    let mut centres = vec![];
    for j in -3..=3 {
        for i in -4..=4 {
            let c = DVec3::new(i as f64 * 1.5, j as f64 * 1.5, 0.0);
            b.add_mesh(&TriangleMesh::disc(c, DVec3::Z, 0.15, 48), white);
            centres.push(c);
        }
    }
    let scene = b.build(Lighting {
        sun: None,
        ambient_intensity: 0.0,
        ambient_color: [0.0; 3],
    });
    let out = render(
        &scene,
        &cam,
        &pose,
        &RenderOptions {
            samples_per_pixel: 64,
            ..Default::default()
        },
    );
    assert_eq!(out.invalid_samples, 0);
    let l = out.luminance_mean();
    for c in centres {
        let xy = cam.img_from_cam(pose.transform_point(c)).unwrap();
        let (x0, y0) = ((xy.x - 8.0).max(0.0) as u32, (xy.y - 8.0).max(0.0) as u32);
        let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
        for y in y0..(y0 + 16).min(240) {
            for x in x0..(x0 + 16).min(320) {
                let v = l[(y * 320 + x) as usize] as f64;
                sx += v * (x as f64 + 0.5);
                sy += v * (y as f64 + 0.5);
                s += v;
            }
        }
        assert!(s > 1.0, "disc at {c} not seen");
        let centroid = DVec2::new(sx / s, sy / s);
        // The image of a small disc is nearly an ellipse around the projected centre; its
        // centroid differs from it by the distortion's curvature, well under 0.05 px here.
        assert!(
            (centroid - xy).length() < 0.05,
            "disc {c}: centroid {centroid}, projection {xy}"
        );
    }
}

#[test]
fn output_is_identical_at_one_and_two_threads() {
    let t = 30f64.to_radians();
    let sun = Sun {
        direction_to_sun: DVec3::new(0.0, t.sin(), t.cos()),
        intensity: 1.0,
        color: [1.0, 0.9, 0.8],
    };
    let hills = TriangleMesh::heightfield(DVec2::new(-30.0, -30.0), 60, 60, 1.0, |x, y| {
        2.0 * (x / 7.0).sin() * (y / 5.0).cos()
    });
    let scene = lit_scene(&[(hills, [0.6, 0.5, 0.4])], sun, 0.25);
    let cam = Camera::new(
        CameraId(1),
        CameraModel::FullOpenCv,
        97,
        61,
        vec![
            80.0, 81.0, 48.0, 31.0, -0.1, 0.01, 1e-3, 2e-4, 1e-3, 0.01, 1e-3, 1e-4,
        ],
    )
    .unwrap();
    let pose = nadir_pose(DVec3::new(0.5, 0.3, 25.0));
    let options = RenderOptions {
        samples_per_pixel: 9,
        filter: PixelFilter::mitchell(),
        seed: 42,
        tile_size: 16,
        ..Default::default()
    };
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| render(&scene, &cam, &pose, &options))
    };
    let one = run(1);
    let two = run(2);
    assert_eq!(one, two);
    // Tile size changes scheduling only.
    let other_tiles = render(
        &scene,
        &cam,
        &pose,
        &RenderOptions {
            tile_size: 7,
            ..options
        },
    );
    assert_eq!(one, other_tiles);
    // The seed does change the jitter.
    let reseeded = render(
        &scene,
        &cam,
        &pose,
        &RenderOptions {
            seed: 43,
            ..options
        },
    );
    assert_ne!(one.radiance, reseeded.radiance);
}
