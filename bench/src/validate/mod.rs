//! `bench validate`: the renderer validation of the paper's section 3, as code.
//!
//! * Projection accuracy (Tables 1–3): a 10 m cube centred at the origin with a 10 x 10
//!   checkerboard on each inner wall, the five cameras of Table 2, poses drawn as in Table 1;
//!   Harris corners matched to the true projected corners by nearest neighbour (kiddo).
//! * Detector control (Table 4): analytically drawn, randomly warped checkerboards (no renderer)
//!   through the same detector, so the renderer's error can be told from the detector's. The
//!   warps are perspective views of a checker plane with the renders' range of distances and
//!   obliquities, so both see corners of the same shapes.
//! * Round trip: mesh vertices and random surface points projected with the camera model, the
//!   renderer's ray cast through that pixel position, and the hit reprojected, for every camera
//!   model including distorted ones.
//! * Point spread (Figure 2): a disc inside the central pixel's viewing volume.
//! * Texture resolution (Figure 3): a 1 x 1-texel checkerboard, 10 cm texels, 100 x 100 px each.

pub mod harris;
pub mod stats;

use geometry::{Camera, CameraId, CameraModel, DQuat, DVec2, DVec3, Rigid3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use renderer::{
    Albedo, Lighting, Material, PixelFilter, RenderOptions, Scene, SceneBuilder, Shading, Texture,
    TextureFilter, TextureLayer, TextureWrap, TriangleMesh, camera_ray, render,
};
use serde::Serialize;
use stats::{LineFit, fit_line, mean_var, variance_standard_error};
use std::path::{Path, PathBuf};

/// The five cameras of the paper's Table 2: horizontal field of view and sensor pixels.
pub const PAPER_CAMERAS: [(f64, u64, u64); 5] = [
    (11.5, 5184, 3456),
    (29.0, 3264, 2448),
    (36.3, 5456, 3632),
    (36.9, 4608, 3456),
    (46.8, 4000, 3000),
];

#[derive(Debug, Clone)]
pub struct ValidateOptions {
    /// Fraction of the paper's pixel counts per axis (1.0 with `--full`).
    pub pixel_scale: f64,
    /// Rendered images per camera (the paper: 100); more are drawn, in batches of
    /// `IMAGE_BATCH`, until the camera has `min_corners_per_camera` matched corners or
    /// `max_images_per_camera` images (a narrow field of view sees few corners per image).
    pub images_per_camera: usize,
    pub min_corners_per_camera: usize,
    pub max_images_per_camera: usize,
    /// Radiance samples per pixel of the projection renders (box filter).
    pub samples_per_pixel: u32,
    /// Warped checkerboards of the detector control per camera (the paper drew 1000 in all;
    /// a narrow field of view sees few corners per board, so each camera gets this many).
    pub control_images: usize,
    pub seed: u64,
    /// Where the figures go; `None` writes none.
    pub figures_dir: Option<PathBuf>,
}

impl ValidateOptions {
    /// A run of a few minutes on 2 cores.
    pub fn quick() -> Self {
        ValidateOptions {
            pixel_scale: 0.0625,
            images_per_camera: 16,
            min_corners_per_camera: 150,
            max_images_per_camera: 200,
            samples_per_pixel: 64,
            control_images: 1000,
            seed: 1,
            figures_dir: None,
        }
    }

    /// The paper's sizes: full sensors, 100 images per camera, 1000 control boards.
    pub fn full() -> Self {
        ValidateOptions {
            pixel_scale: 1.0,
            images_per_camera: 100,
            min_corners_per_camera: 300,
            max_images_per_camera: 400,
            samples_per_pixel: 64,
            control_images: 1000,
            seed: 1,
            figures_dir: None,
        }
    }
}

/// Corner error statistics of one camera (Table 2 row) or of the detector control (Table 4).
#[derive(Debug, Clone, Serialize)]
pub struct CornerStats {
    pub hfov_deg: f64,
    pub width: u64,
    pub height: u64,
    pub images: usize,
    pub corners: usize,
    pub mean_dx_px: f64,
    pub mean_dy_px: f64,
    pub var_dx_px2: f64,
    pub var_dy_px2: f64,
    /// Standard errors of the two variances (their sampling spread, from the fourth moment).
    pub var_dx_se_px2: f64,
    pub var_dy_se_px2: f64,
    /// Table 3: dx and dy against x, y (from the principal point) and radius.
    pub regressions: Vec<LineFit>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Psf {
    pub no_aa_center_fraction: f64,
    pub box_aa_center_fraction: f64,
    pub mitchell_aa_center_fraction: f64,
    pub gaussian_aa_center_fraction: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct TextureCheck {
    pub texel_size_m: f64,
    pub pixels_per_texel: u32,
    /// Pixels compared (those whose footprint is at least one pixel away from a texel edge).
    pub compared_pixels: usize,
    pub nearest_mismatched_pixels: usize,
    pub bilinear_mismatched_pixels: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Check {
    pub name: String,
    pub passed: bool,
    pub detail: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct ValidationReport {
    pub pixel_scale: f64,
    pub samples_per_pixel: u32,
    pub seed: u64,
    pub projection: Vec<CornerStats>,
    pub detector_control: CornerStats,
    /// The control per camera: boards drawn with each projection camera, the reference for
    /// that camera's variance check.
    pub detector_control_per_camera: Vec<CornerStats>,
    /// Largest |reprojected hit - pixel| over all round-trip points and camera models.
    pub roundtrip_max_px: f64,
    /// Largest distance between a ray's hit and the surface point it was cast at (m).
    pub roundtrip_max_hit_error_m: f64,
    pub roundtrip_points: usize,
    pub roundtrip_models: Vec<String>,
    pub psf: Psf,
    pub texture: TextureCheck,
    pub checks: Vec<Check>,
    pub passed: bool,
}

/// Number of progress lines [`run`] reports: one per camera, the control, the round trip, the
/// point spread, the texture check and the figures.
pub const STAGES: usize = PAPER_CAMERAS.len() + 5;

/// Runs every experiment, reporting one line per finished stage to `log`.
pub fn run(options: &ValidateOptions, log: &mut dyn FnMut(&str)) -> ValidationReport {
    let room = checker_room();
    let cameras = paper_cameras(options.pixel_scale);
    let (projection, figure1) = projection_experiments(&room, &cameras, options, log);
    let (control, control_per_camera) = detector_control(options, &cameras);
    log(&format!(
        "detector control: {} corners in {} boards, mean dx {:+.4} dy {:+.4} px, var dx {:.4} dy {:.4} px^2",
        control.corners,
        control.images,
        control.mean_dx_px,
        control.mean_dy_px,
        control.var_dx_px2,
        control.var_dy_px2
    ));
    let rt = roundtrip(&room, options.seed);
    log(&format!(
        "round trip: {} points over {} camera models, max {:.3e} px, max hit error {:.3e} m",
        rt.points,
        rt.models.len(),
        rt.max_px,
        rt.max_hit_m
    ));
    let (psf, psf_images) = point_spread();
    log(&format!(
        "point spread: centre pixel holds {:.4} (no AA), {:.4} (box AA), {:.4} (Mitchell), {:.4} (Gaussian) of the energy",
        psf.no_aa_center_fraction,
        psf.box_aa_center_fraction,
        psf.mitchell_aa_center_fraction,
        psf.gaussian_aa_center_fraction
    ));
    let (texture, texture_images) = texture_resolution();
    log(&format!(
        "texture: {} pixels compared, {} differ with nearest, {} with bilinear sampling",
        texture.compared_pixels,
        texture.nearest_mismatched_pixels,
        texture.bilinear_mismatched_pixels
    ));

    let checks = pass_criteria(&projection, &control_per_camera, &rt, &psf, &texture);
    let passed = checks.iter().all(|c| c.passed);

    if let Some(dir) = &options.figures_dir {
        if let Err(e) = write_figures(dir, figure1, &psf_images, &texture_images) {
            log(&format!(
                "warning: could not write figures to {}: {e}",
                dir.display()
            ));
        } else {
            log(&format!("figures written to {}", dir.display()));
        }
    } else {
        log("figures: none requested");
    }

    ValidationReport {
        pixel_scale: options.pixel_scale,
        samples_per_pixel: options.samples_per_pixel,
        seed: options.seed,
        projection,
        detector_control: control,
        detector_control_per_camera: control_per_camera,
        roundtrip_max_px: rt.max_px,
        roundtrip_max_hit_error_m: rt.max_hit_m,
        roundtrip_points: rt.points,
        roundtrip_models: rt.models,
        psf,
        texture,
        checks,
        passed,
    }
}

/// The cameras of Table 2 at `pixel_scale` of their pixel counts (at least 16 px a side).
fn paper_cameras(pixel_scale: f64) -> Vec<Camera> {
    PAPER_CAMERAS
        .iter()
        .enumerate()
        .map(|(k, &(hfov, w, h))| {
            let width = ((w as f64 * pixel_scale).round() as u64).max(16);
            let height = ((h as f64 * pixel_scale).round() as u64).max(16);
            Camera::pinhole_from_hfov(CameraId(k as u32 + 1), width, height, hfov)
        })
        .collect()
}

/// Table 2: the projection experiment with each camera, one log line per camera; Figure 1 is
/// the widest camera's first image with corners in view.
fn projection_experiments(
    room: &Scene,
    cameras: &[Camera],
    options: &ValidateOptions,
    log: &mut dyn FnMut(&str),
) -> (Vec<CornerStats>, Option<Figure1>) {
    let mut projection = Vec::new();
    let mut figure1 = None;
    for (k, camera) in cameras.iter().enumerate() {
        let (hfov, width, height) = (PAPER_CAMERAS[k].0, camera.width, camera.height);
        let (stats, fig) = projection_experiment(room, camera, options, k as u64);
        log(&format!(
            "projection: hFOV {:>4.1} deg {}x{}: {} corners in {} images, mean dx {:+.4} dy {:+.4} px, var dx {:.4} dy {:.4} px^2",
            hfov,
            width,
            height,
            stats.corners,
            stats.images,
            stats.mean_dx_px,
            stats.mean_dy_px,
            stats.var_dx_px2,
            stats.var_dy_px2
        ));
        if k == PAPER_CAMERAS.len() - 1 {
            figure1 = Some(fig);
        }
        projection.push(stats);
    }
    (projection, figure1)
}

/// The pass criteria of section 3, one [`Check`] each.
fn pass_criteria(
    projection: &[CornerStats],
    control_per_camera: &[CornerStats],
    rt: &RoundTrip,
    psf: &Psf,
    texture: &TextureCheck,
) -> Vec<Check> {
    let mut checks = Vec::new();
    for (s, control) in projection.iter().zip(control_per_camera) {
        let ok = s.corners > 0 && s.mean_dx_px.abs() <= 0.02 && s.mean_dy_px.abs() <= 0.02;
        checks.push(Check {
            name: format!("projection bias hFOV {:.1}", s.hfov_deg),
            passed: ok,
            detail: format!(
                "|mean dx| {:.4}, |mean dy| {:.4} px over {} corners (limit 0.02 px)",
                s.mean_dx_px.abs(),
                s.mean_dy_px.abs(),
                s.corners
            ),
        });
        // "No larger than the control's by more than its sampling spread": the difference
        // must be within three standard errors of the two variance estimates combined,
        // against the control drawn with the same camera.
        let lim_x = control.var_dx_px2
            + 3.0 * (control.var_dx_se_px2.powi(2) + s.var_dx_se_px2.powi(2)).sqrt();
        let lim_y = control.var_dy_px2
            + 3.0 * (control.var_dy_se_px2.powi(2) + s.var_dy_se_px2.powi(2)).sqrt();
        checks.push(Check {
            name: format!("projection variance hFOV {:.1}", s.hfov_deg),
            passed: s.var_dx_px2 <= lim_x && s.var_dy_px2 <= lim_y,
            detail: format!(
                "var dx {:.4} (control {:.4}, limit {:.4}), var dy {:.4} (control {:.4}, limit {:.4}) px^2",
                s.var_dx_px2, control.var_dx_px2, lim_x, s.var_dy_px2, control.var_dy_px2, lim_y
            ),
        });
    }
    checks.push(Check {
        name: "round trip".into(),
        passed: rt.points > 0 && rt.max_px <= 1e-6,
        detail: format!(
            "max {:.3e} px over {} points (limit 1e-6 px)",
            rt.max_px, rt.points
        ),
    });
    checks.push(Check {
        name: "point spread without antialiasing".into(),
        passed: psf.no_aa_center_fraction == 1.0,
        detail: format!("centre fraction {}", psf.no_aa_center_fraction),
    });
    checks.push(Check {
        name: "point spread with box antialiasing".into(),
        passed: psf.box_aa_center_fraction == 1.0,
        detail: format!("centre fraction {}", psf.box_aa_center_fraction),
    });
    checks.push(Check {
        name: "texture resolution with nearest sampling".into(),
        passed: texture.nearest_mismatched_pixels == 0 && texture.compared_pixels > 0,
        detail: format!(
            "{} of {} pixels differ from their texel",
            texture.nearest_mismatched_pixels, texture.compared_pixels
        ),
    });
    checks
}

// ------------------------------------------------------------------------- the checker room

/// Half the side of the validation cube (m).
const ROOM_HALF_M: f64 = 5.0;
/// Checker squares per wall side.
const ROOM_CELLS: u32 = 10;

/// The six inner walls of a 10 m cube centred at the origin, each a 10 x 10 grid of 1 m cells
/// (so the mesh vertices are the checker corners) with a 10 x 10-texel checker texture sampled
/// nearest, shadeless: the same room as the `checker-room` benchmark scene.
fn checker_room() -> Scene {
    bench_scenes::world::checker_room(ROOM_HALF_M, ROOM_CELLS)
}

/// Each wall as (corner, u edge, v edge), 10 m edges.
fn room_walls() -> Vec<(DVec3, DVec3, DVec3)> {
    bench_scenes::world::room_wall_frames(ROOM_HALF_M)
}

/// A pose as in the paper's Table 1: centre uniform in [-4, 4]^3 m, orientation from Euler
/// angles theta, phi uniform in [0, 360) deg and omega in [0, 180) deg, composed as
/// `world_from_cam = Rz(theta) Ry(omega) Rz(phi)` (z-y-z, which reaches every orientation).
fn table1_pose(rng: &mut StdRng) -> Rigid3 {
    let c = DVec3::new(
        rng.random_range(-4.0..4.0),
        rng.random_range(-4.0..4.0),
        rng.random_range(-4.0..4.0),
    );
    let theta = rng.random_range(0.0..360.0f64).to_radians();
    let phi = rng.random_range(0.0..360.0f64).to_radians();
    let omega = rng.random_range(0.0..180.0f64).to_radians();
    let world_from_cam =
        DQuat::from_rotation_z(theta) * DQuat::from_rotation_y(omega) * DQuat::from_rotation_z(phi);
    Rigid3::cam_from_world_from_center(c, world_from_cam)
}

/// Image corners eligible for matching: projected inside the detector's border, seen at less
/// than 75 deg from the wall normal, and at least `MIN_SPACING_PX` from their grid neighbours
/// (closer corners blur together at the detector's scale).
const MIN_SPACING_PX: f64 = 12.0;
const MATCH_RADIUS_PX: f64 = 1.5;
const IMAGE_BATCH: usize = 8;

fn true_corners(camera: &Camera, cam_from_world: &Rigid3, border_px: f64) -> Vec<[f64; 2]> {
    let center = cam_from_world.camera_center();
    let mut out = Vec::new();
    let n = ROOM_CELLS as i64;
    for (origin, du, dv) in room_walls() {
        let normal = du.cross(dv).normalize();
        let point =
            |i: i64, j: i64| origin + du * (i as f64 / n as f64) + dv * (j as f64 / n as f64);
        let project = |p: DVec3| camera.img_from_cam(cam_from_world.transform_point(p));
        for j in 1..n {
            for i in 1..n {
                let p = point(i, j);
                let Some(xy) = project(p) else { continue };
                if xy.x < border_px
                    || xy.y < border_px
                    || xy.x > camera.width as f64 - border_px
                    || xy.y > camera.height as f64 - border_px
                {
                    continue;
                }
                let view = (p - center).normalize();
                if view.dot(normal).abs() < 75f64.to_radians().cos() {
                    continue;
                }
                let spaced = [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().all(|(a, b)| {
                    project(point(i + a, j + b))
                        .is_some_and(|q| (q - xy).length() >= MIN_SPACING_PX)
                });
                if spaced {
                    out.push([xy.x, xy.y]);
                }
            }
        }
    }
    out
}

/// Errors `detected - true` of the one-to-one nearest-neighbour matches within the match
/// radius, with the true position: `(dx, dy, x, y)`.
fn match_corners(truth: &[[f64; 2]], detected: &[[f64; 2]]) -> Vec<[f64; 4]> {
    if truth.is_empty() {
        return vec![];
    }
    let tree: ImmutableKdTree<f64, 2> =
        ImmutableKdTree::new_from_slice(truth).expect("non-empty point set");
    let mut best: Vec<Option<(f64, usize)>> = vec![None; truth.len()];
    for (k, d) in detected.iter().enumerate() {
        let nn = tree
            .query(d)
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        let i = nn.item as usize;
        if nn.distance <= MATCH_RADIUS_PX * MATCH_RADIUS_PX
            && best[i].is_none_or(|(dist, _)| nn.distance < dist)
        {
            best[i] = Some((nn.distance, k));
        }
    }
    best.iter()
        .enumerate()
        .filter_map(|(i, b)| {
            b.map(|(_, k)| {
                [
                    detected[k][0] - truth[i][0],
                    detected[k][1] - truth[i][1],
                    truth[i][0],
                    truth[i][1],
                ]
            })
        })
        .collect()
}

fn gray_from_srgb8(img: &image::RgbImage) -> Vec<f32> {
    img.pixels()
        .map(|p| (p[0] as f32 + p[1] as f32 + p[2] as f32) / (3.0 * 255.0))
        .collect()
}

fn corner_stats(
    hfov_deg: f64,
    width: u64,
    height: u64,
    images: usize,
    principal: DVec2,
    matches: &[[f64; 4]],
) -> CornerStats {
    let dx: Vec<f64> = matches.iter().map(|m| m[0]).collect();
    let dy: Vec<f64> = matches.iter().map(|m| m[1]).collect();
    let x: Vec<f64> = matches.iter().map(|m| m[2] - principal.x).collect();
    let y: Vec<f64> = matches.iter().map(|m| m[3] - principal.y).collect();
    let r: Vec<f64> = x.iter().zip(&y).map(|(a, b)| a.hypot(*b)).collect();
    let (mean_dx, var_dx) = mean_var(&dx);
    let (mean_dy, var_dy) = mean_var(&dy);
    let mut regressions = Vec::new();
    if matches.len() > 2 {
        for (iv, xs) in [("x", &x), ("y", &y), ("r", &r)] {
            regressions.push(fit_line(iv, "dx", xs, &dx));
        }
        for (iv, xs) in [("x", &x), ("y", &y), ("r", &r)] {
            regressions.push(fit_line(iv, "dy", xs, &dy));
        }
    }
    CornerStats {
        hfov_deg,
        width,
        height,
        images,
        corners: matches.len(),
        mean_dx_px: mean_dx,
        mean_dy_px: mean_dy,
        var_dx_px2: var_dx,
        var_dy_px2: var_dy,
        var_dx_se_px2: variance_standard_error(&dx),
        var_dy_se_px2: variance_standard_error(&dy),
        regressions,
    }
}

struct Figure1 {
    image: image::RgbImage,
    truth: Vec<[f64; 2]>,
    detected: Vec<[f64; 2]>,
}

fn projection_experiment(
    room: &Scene,
    camera: &Camera,
    options: &ValidateOptions,
    camera_index: u64,
) -> (CornerStats, Figure1) {
    let harris_options = harris::HarrisOptions::default();
    let border = harris_options.border_px as f64 + 2.0;
    let mut rng = StdRng::seed_from_u64(options.seed.wrapping_mul(1000).wrapping_add(camera_index));
    let render_options = RenderOptions {
        samples_per_pixel: options.samples_per_pixel,
        filter: PixelFilter::Box,
        seed: options.seed,
        ..Default::default()
    };
    let mut matches = Vec::new();
    let mut figure = None;
    let mut images = 0;
    while images < options.max_images_per_camera
        && (images < options.images_per_camera || matches.len() < options.min_corners_per_camera)
    {
        // A fixed batch size keeps the set of images independent of the thread count.
        let batch: Vec<(usize, Rigid3)> = (images
            ..(images + IMAGE_BATCH).min(options.max_images_per_camera))
            .map(|k| (k, table1_pose(&mut rng)))
            .collect();
        images += batch.len();
        let results: Vec<_> = batch
            .par_iter()
            .map(|(k, pose)| {
                let out = render(
                    room,
                    camera,
                    pose,
                    &RenderOptions {
                        seed: render_options.seed ^ *k as u64,
                        ..render_options
                    },
                );
                let img = out.to_srgb8(1.0);
                let detected = harris::detect(
                    &gray_from_srgb8(&img),
                    out.width,
                    out.height,
                    &harris_options,
                );
                let truth = true_corners(camera, pose, border);
                let m = match_corners(&truth, &detected);
                (img, truth, detected, m)
            })
            .collect();
        for (img, truth, detected, m) in results {
            matches.extend(m);
            if figure.is_none() && !truth.is_empty() {
                figure = Some(Figure1 {
                    image: img,
                    truth,
                    detected,
                });
            }
        }
    }
    let stats = corner_stats(
        camera.hfov_deg(),
        camera.width,
        camera.height,
        images,
        camera.principal_point(),
        &matches,
    );
    let figure = figure.unwrap_or(Figure1 {
        image: image::RgbImage::new(1, 1),
        truth: vec![],
        detected: vec![],
    });
    (stats, figure)
}

// ------------------------------------------------------------------------- detector control

/// Subsamples per axis used to integrate a pixel's coverage of the board (a regular grid: the
/// coverage is exact to 1/256, finer than the 8-bit quantisation that follows).
const CONTROL_SUPERSAMPLING: u32 = 16;

/// A checkerboard plane seen in perspective, warped as the rendered walls are: 1 m squares on a
/// plane 1–9 m ahead, tilted up to 75 deg from the optical axis in a random direction, with a
/// random in-plane rotation and offset, through one of the projection experiment's cameras
/// (same fields of view and pixel counts, so the corners have the same sizes in pixels).
/// Everything is in the camera frame.
struct ControlBoard {
    camera: Camera,
    /// A point of the plane on the optical axis.
    origin: DVec3,
    normal: DVec3,
    /// In-plane unit axes of the checker squares.
    e1: DVec3,
    e2: DVec3,
}

impl ControlBoard {
    fn random(rng: &mut StdRng, camera: &Camera) -> Self {
        let camera = camera.clone();
        let distance = rng.random_range(1.0..9.0);
        let cos_tilt = rng.random_range(75f64.to_radians().cos()..1.0);
        let azimuth = rng.random_range(0.0..std::f64::consts::TAU);
        let sin_tilt = (1.0 - cos_tilt * cos_tilt).sqrt();
        // Facing the camera: the normal points back along -z, tilted by the drawn angle.
        let normal = DVec3::new(
            sin_tilt * azimuth.cos(),
            sin_tilt * azimuth.sin(),
            -cos_tilt,
        );
        let a = normal.any_orthonormal_vector();
        let b = normal.cross(a);
        let spin = rng.random_range(0.0..std::f64::consts::TAU);
        let e1 = a * spin.cos() + b * spin.sin();
        let e2 = normal.cross(e1);
        let offset = DVec2::new(rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
        let origin = DVec3::new(0.0, 0.0, distance) - e1 * offset.x - e2 * offset.y;
        ControlBoard {
            camera,
            origin,
            normal,
            e1,
            e2,
        }
    }

    /// Board coordinates (in squares) where the ray through normalised image point `(u, v)`
    /// meets the plane, or `None` past the horizon.
    fn board_at(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        let ray = DVec3::new(u, v, 1.0);
        let t = self.normal.dot(self.origin) / self.normal.dot(ray);
        if !(t > 0.0) {
            return None;
        }
        let d = ray * t - self.origin;
        Some((d.dot(self.e1), d.dot(self.e2)))
    }

    fn corner(&self, i: i64, j: i64) -> DVec3 {
        self.origin + self.e1 * i as f64 + self.e2 * j as f64
    }

    /// The board drawn by exact (supersampled) area coverage, 8-bit sRGB encoded as the
    /// renders are, as grey in [0, 1]. Past the horizon: mid grey.
    fn draw(&self) -> Vec<f32> {
        let (w, h) = (self.camera.width as u32, self.camera.height as u32);
        let n = CONTROL_SUPERSAMPLING;
        let (f, _) = self.camera.focal();
        let c = self.camera.principal_point();
        let mut gray = vec![0f32; (w * h) as usize];
        for y in 0..h {
            for x in 0..w {
                // Pixels whose 3 x 3 probe points agree lie inside one square (squares that
                // could hide between probes are far below the corner spacing used): only the
                // others are integrated.
                let class = |px: f64, py: f64| match self.board_at((px - c.x) / f, (py - c.y) / f) {
                    Some((a, b)) => {
                        ((a.floor() as i64 + b.floor() as i64).rem_euclid(2) == 0) as u8
                    }
                    None => 2,
                };
                let first = class(x as f64, y as f64);
                let uniform = (0..9).all(|k| {
                    class(
                        x as f64 + (k % 3) as f64 * 0.5,
                        y as f64 + (k / 3) as f64 * 0.5,
                    ) == first
                });
                let (mut white, mut sky) = (0u32, 0u32);
                if uniform {
                    match first {
                        1 => white = n * n,
                        2 => sky = n * n,
                        _ => {}
                    }
                } else {
                    for sy in 0..n {
                        for sx in 0..n {
                            let px = x as f64 + (sx as f64 + 0.5) / n as f64;
                            let py = y as f64 + (sy as f64 + 0.5) / n as f64;
                            match class(px, py) {
                                1 => white += 1,
                                2 => sky += 1,
                                _ => {}
                            }
                        }
                    }
                }
                let linear = (white as f32 + 0.5 * sky as f32) / (n * n) as f32;
                gray[(y * w + x) as usize] = renderer::linear_to_srgb8(linear) as f32 / 255.0;
            }
        }
        gray
    }

    /// True corners eligible by the same rules as the rendered ones.
    fn true_corners(&self, border_px: f64) -> Vec<[f64; 2]> {
        let cam = &self.camera;
        let project = |p: DVec3| cam.img_from_cam(p);
        let mut out = Vec::new();
        // Board extent covering the image: from the image corners' board coordinates, bounded
        // (near the horizon the board runs to infinity, and its corners there are too dense).
        let (f, _) = cam.focal();
        let c = cam.principal_point();
        let mut range = (i64::MAX, i64::MIN, i64::MAX, i64::MIN);
        let (w, h) = (cam.width as f64, cam.height as f64);
        for k in 0..=16 {
            for (x, y) in [
                (w * k as f64 / 16.0, 0.0),
                (w * k as f64 / 16.0, h),
                (0.0, h * k as f64 / 16.0),
                (w, h * k as f64 / 16.0),
            ] {
                if let Some((a, b)) = self.board_at((x - c.x) / f, (y - c.y) / f) {
                    range = (
                        range.0.min(a.floor() as i64),
                        range.1.max(a.ceil() as i64),
                        range.2.min(b.floor() as i64),
                        range.3.max(b.ceil() as i64),
                    );
                }
            }
        }
        let clamp = |v: i64| v.clamp(-200, 200);
        for j in clamp(range.2)..=clamp(range.3) {
            for i in clamp(range.0)..=clamp(range.1) {
                let p = self.corner(i, j);
                let Some(xy) = project(p) else { continue };
                if xy.x < border_px
                    || xy.y < border_px
                    || xy.x > w - border_px
                    || xy.y > h - border_px
                {
                    continue;
                }
                if p.normalize().dot(self.normal).abs() < 75f64.to_radians().cos() {
                    continue;
                }
                let spaced = [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().all(|(a, b)| {
                    project(self.corner(i + a, j + b))
                        .is_some_and(|q| (q - xy).length() >= MIN_SPACING_PX)
                });
                if spaced {
                    out.push([xy.x, xy.y]);
                }
            }
        }
        out
    }
}

/// The control over all boards (Table 4), and per camera (the boards drawn with that camera,
/// one in five): the detector's own error depends on the corners' sizes in pixels, so each
/// camera's renders are compared with the control of the same camera.
fn detector_control(
    options: &ValidateOptions,
    cameras: &[Camera],
) -> (CornerStats, Vec<CornerStats>) {
    let harris_options = harris::HarrisOptions::default();
    let border = harris_options.border_px as f64 + 2.0;
    let mut rng = StdRng::seed_from_u64(options.seed.wrapping_add(0xC0_47_01));
    let boards: Vec<ControlBoard> = (0..options.control_images * cameras.len())
        .map(|k| ControlBoard::random(&mut rng, &cameras[k % cameras.len()]))
        .collect();
    let per_board: Vec<Vec<[f64; 4]>> = boards
        .par_iter()
        .map(|board| {
            let (w, h) = (board.camera.width as u32, board.camera.height as u32);
            let detected = harris::detect(&board.draw(), w, h, &harris_options);
            // Positions relative to the principal point, as for the renders.
            let c = board.camera.principal_point();
            let centred: Vec<[f64; 2]> = board
                .true_corners(border)
                .iter()
                .map(|t| [t[0], t[1]])
                .collect();
            match_corners(&centred, &detected)
                .into_iter()
                .map(|m| [m[0], m[1], m[2] - c.x, m[3] - c.y])
                .collect()
        })
        .collect();
    let per_camera = cameras
        .iter()
        .enumerate()
        .map(|(c, camera)| {
            let m: Vec<[f64; 4]> = per_board
                .iter()
                .skip(c)
                .step_by(cameras.len())
                .flatten()
                .copied()
                .collect();
            let images = per_board.iter().skip(c).step_by(cameras.len()).count();
            corner_stats(
                camera.hfov_deg(),
                camera.width,
                camera.height,
                images,
                DVec2::ZERO,
                &m,
            )
        })
        .collect();
    let matches: Vec<[f64; 4]> = per_board.into_iter().flatten().collect();
    (
        corner_stats(f64::NAN, 0, 0, boards.len(), DVec2::ZERO, &matches),
        per_camera,
    )
}

// ------------------------------------------------------------------------- round trip

struct RoundTrip {
    max_px: f64,
    max_hit_m: f64,
    points: usize,
    models: Vec<String>,
}

/// Every camera model at the widest paper camera (46.8 deg, 4000 x 3000 scaled to 800 x 600),
/// with distortion where the model has it.
fn roundtrip_cameras() -> Vec<Camera> {
    let base = Camera::pinhole_from_hfov(CameraId(1), 800, 600, 46.8);
    let f = base.focal().0;
    let (cx, cy) = (400.0, 300.0);
    let id = CameraId(1);
    vec![
        Camera::new(id, CameraModel::SimplePinhole, 800, 600, vec![f, cx, cy]).unwrap(),
        Camera::new(
            id,
            CameraModel::Pinhole,
            800,
            600,
            vec![f, f * 1.001, cx + 0.7, cy - 0.4],
        )
        .unwrap(),
        Camera::new(
            id,
            CameraModel::SimpleRadial,
            800,
            600,
            vec![f, cx, cy, -0.08],
        )
        .unwrap(),
        Camera::new(
            id,
            CameraModel::Radial,
            800,
            600,
            vec![f, cx, cy, -0.08, 0.01],
        )
        .unwrap(),
        Camera::new(
            id,
            CameraModel::OpenCv,
            800,
            600,
            vec![f, f, cx, cy, -0.1, 0.02, 5e-4, -3e-4],
        )
        .unwrap(),
        Camera::new(
            id,
            CameraModel::FullOpenCv,
            800,
            600,
            vec![
                f, f, cx, cy, -0.1, 0.02, 5e-4, -3e-4, 1e-3, 0.01, 2e-3, 1e-4,
            ],
        )
        .unwrap(),
    ]
}

fn roundtrip(room: &Scene, seed: u64) -> RoundTrip {
    let mut rng = StdRng::seed_from_u64(seed.wrapping_add(0x52_54));
    let mut rt = RoundTrip {
        max_px: 0.0,
        max_hit_m: 0.0,
        points: 0,
        models: vec![],
    };
    for camera in roundtrip_cameras() {
        rt.models.push(camera.model.name().to_string());
        for _ in 0..5 {
            let cam_from_world = table1_pose(&mut rng);
            let world_from_cam = cam_from_world.inverse();
            // Mesh vertices, then random points on random triangles.
            let mut targets: Vec<DVec3> = (0..room.triangle_count() as u32)
                .flat_map(|t| room.triangle(t))
                .collect();
            for _ in 0..2000 {
                let t = room.triangle(rng.random_range(0..room.triangle_count() as u32));
                let (mut a, mut b) = (rng.random_range(0.0..1.0f64), rng.random_range(0.0..1.0f64));
                if a + b > 1.0 {
                    (a, b) = (1.0 - a, 1.0 - b);
                }
                targets.push(t[0] + (t[1] - t[0]) * a + (t[2] - t[0]) * b);
            }
            for p in targets {
                let Some(xy) = camera.img_from_cam(cam_from_world.transform_point(p)) else {
                    continue;
                };
                if !camera.contains(xy) {
                    continue;
                }
                let ray = camera_ray(&camera, &world_from_cam, xy)
                    .expect("pixel inside the image is in the valid domain");
                let Some(hit) = room.intersect(&ray) else {
                    continue;
                };
                let h = room.hit_point(&hit);
                let back = camera
                    .img_from_cam(cam_from_world.transform_point(h))
                    .expect("hit is in front of the camera");
                rt.max_px = rt.max_px.max((back - xy).length());
                rt.max_hit_m = rt.max_hit_m.max((h - p).length());
                rt.points += 1;
            }
        }
    }
    rt
}

// ------------------------------------------------------------------------- point spread

/// 11 x 11 px camera looking at a white shadeless disc 10 m away whose image (radius 0.45 px)
/// lies inside the central pixel's viewing volume.
fn point_spread() -> (Psf, Vec<(String, Vec<f32>)>) {
    let camera = Camera::pinhole_from_hfov(CameraId(1), 11, 11, 5.0);
    let f = camera.focal().0;
    let distance = 10.0;
    let mut b = SceneBuilder::new();
    let m = b.add_material(Material {
        albedo: Albedo::Constant([1.0; 3]),
        shading: Shading::Shadeless,
    });
    b.add_mesh(
        &TriangleMesh::disc(
            DVec3::new(0.0, 0.0, distance),
            DVec3::NEG_Z,
            0.45 * distance / f,
            64,
        ),
        m,
    );
    let scene = b.build(Lighting {
        sun: None,
        ambient_intensity: 0.0,
        ambient_color: [0.0; 3],
    });
    let pose = Rigid3::IDENTITY;
    let centre = (5 * 11 + 5) as usize;
    let fraction = |options: RenderOptions| {
        let out = render(&scene, &camera, &pose, &options);
        let l = out.luminance_mean();
        let total: f64 = l.iter().map(|v| v.abs() as f64).sum();
        (l[centre] as f64 / total, l)
    };
    let (no_aa, img0) = fraction(RenderOptions {
        samples_per_pixel: 1,
        ..Default::default()
    });
    let (boxed, img1) = fraction(RenderOptions {
        samples_per_pixel: 1024,
        filter: PixelFilter::Box,
        ..Default::default()
    });
    let (mitchell, img2) = fraction(RenderOptions {
        samples_per_pixel: 1024,
        filter: PixelFilter::mitchell(),
        ..Default::default()
    });
    let (gauss, img3) = fraction(RenderOptions {
        samples_per_pixel: 1024,
        filter: PixelFilter::gaussian(0.5),
        ..Default::default()
    });
    (
        Psf {
            no_aa_center_fraction: no_aa,
            box_aa_center_fraction: boxed,
            mitchell_aa_center_fraction: mitchell,
            gaussian_aa_center_fraction: gauss,
        },
        vec![
            ("no AA".into(), img0),
            ("box".into(), img1),
            ("Mitchell".into(), img2),
            ("Gaussian".into(), img3),
        ],
    )
}

// ------------------------------------------------------------------------- texture resolution

/// A 4 x 4 texel checkerboard of 10 cm texels on a plane, seen from 1 m by a nadir camera with
/// f = 1000 px so each texel covers exactly 100 x 100 px.
fn texture_resolution() -> (TextureCheck, Vec<image::RgbImage>) {
    const TEXELS: u32 = 4;
    const TEXEL_M: f64 = 0.1;
    const PX_PER_TEXEL: u32 = 100;
    let size = (TEXELS * PX_PER_TEXEL) as u64;
    let camera = Camera::new(
        CameraId(1),
        CameraModel::Pinhole,
        size,
        size,
        vec![1000.0, 1000.0, size as f64 / 2.0, size as f64 / 2.0],
    )
    .unwrap();
    // Camera 1 m above the plane centre, looking down; camera x = world x, y = world -y.
    let pose = Rigid3::cam_from_world_from_center(
        DVec3::new(0.0, 0.0, 1.0),
        DQuat::from_rotation_x(std::f64::consts::PI),
    );
    let half = TEXELS as f64 * TEXEL_M / 2.0;
    let mut check = TextureCheck {
        texel_size_m: TEXEL_M,
        pixels_per_texel: PX_PER_TEXEL,
        compared_pixels: 0,
        nearest_mismatched_pixels: 0,
        bilinear_mismatched_pixels: 0,
    };
    let mut images = Vec::new();
    for filter in [TextureFilter::Nearest, TextureFilter::Bilinear] {
        let mut b = SceneBuilder::new();
        let tex = b.add_texture(Texture::checkerboard(TEXELS, filter, TextureWrap::Clamp));
        let m = b.add_material(Material {
            albedo: Albedo::Layered(vec![TextureLayer {
                texture: tex,
                tiling: [1.0, 1.0],
                alpha: 1.0,
            }]),
            shading: Shading::Shadeless,
        });
        b.add_mesh(
            &TriangleMesh::quad(
                DVec3::new(-half, -half, 0.0),
                DVec3::new(half, -half, 0.0),
                DVec3::new(half, half, 0.0),
                DVec3::new(-half, half, 0.0),
            ),
            m,
        );
        let scene = b.build(Lighting {
            sun: None,
            ambient_intensity: 0.0,
            ambient_color: [0.0; 3],
        });
        let out = render(
            &scene,
            &camera,
            &pose,
            &RenderOptions {
                samples_per_pixel: 16,
                ..Default::default()
            },
        );
        let img = out.to_srgb8(1.0);
        // Image column i sees world x = (i + 0.5 - 200) / 1000 m; image row j sees world
        // y = (200 - j - 0.5) / 1000 m, i.e. texture row j / 100 from the top.
        let mut compared = 0;
        let mut mismatched = 0;
        for j in 0..size as u32 {
            for i in 0..size as u32 {
                let (ti, tj) = (i % PX_PER_TEXEL, j % PX_PER_TEXEL);
                if ti == 0 || tj == 0 || ti == PX_PER_TEXEL - 1 || tj == PX_PER_TEXEL - 1 {
                    continue; // pixels touching a texel edge
                }
                let expected = if ((i / PX_PER_TEXEL) + (j / PX_PER_TEXEL)) % 2 == 0 {
                    255
                } else {
                    0
                };
                compared += 1;
                if img.get_pixel(i, j).0 != [expected; 3] {
                    mismatched += 1;
                }
            }
        }
        check.compared_pixels = compared;
        match filter {
            TextureFilter::Nearest => check.nearest_mismatched_pixels = mismatched,
            TextureFilter::Bilinear => check.bilinear_mismatched_pixels = mismatched,
        }
        images.push(img);
    }
    (check, images)
}

// ------------------------------------------------------------------------- figures

fn write_figures(
    dir: &Path,
    figure1: Option<Figure1>,
    psf: &[(String, Vec<f32>)],
    texture: &[image::RgbImage],
) -> std::io::Result<()> {
    use imageproc::drawing::{draw_cross_mut, draw_hollow_circle_mut};
    std::fs::create_dir_all(dir)?;
    let save = |img: &image::RgbImage, name: &str| -> std::io::Result<()> {
        let path = dir.join(name);
        let tmp = dir.join(format!("{name}.tmp"));
        img.save_with_format(&tmp, image::ImageFormat::Png)
            .map_err(std::io::Error::other)?;
        std::fs::rename(tmp, path)
    };
    // Figure 1: a rendered checker-room image, true corners (green crosses) and detections
    // (red circles).
    if let Some(f) = figure1 {
        let mut img = f.image;
        for t in &f.truth {
            draw_cross_mut(&mut img, image::Rgb([0, 200, 0]), t[0] as i32, t[1] as i32);
        }
        for d in &f.detected {
            draw_hollow_circle_mut(
                &mut img,
                (d[0] as i32, d[1] as i32),
                4,
                image::Rgb([230, 0, 0]),
            );
        }
        save(&img, "figure1_projection.png")?;
    }
    // Figure 2: the point-spread renders side by side, each pixel drawn 24 x 24.
    let z = 24u32;
    let gap = 8u32;
    let mut fig2 = image::RgbImage::from_pixel(
        psf.len() as u32 * (11 * z + gap) - gap,
        11 * z,
        image::Rgb([60, 60, 160]),
    );
    for (k, (_, l)) in psf.iter().enumerate() {
        let peak = l.iter().copied().fold(0f32, f32::max).max(1e-6);
        for y in 0..11 * z {
            for x in 0..11 * z {
                let v = renderer::linear_to_srgb8(l[((y / z) * 11 + x / z) as usize] / peak);
                fig2.put_pixel(k as u32 * (11 * z + gap) + x, y, image::Rgb([v; 3]));
            }
        }
    }
    save(&fig2, "figure2_point_spread.png")?;
    // Figure 3: the texel checkerboard with nearest (left) and bilinear (right) sampling.
    if texture.len() == 2 {
        let (w, h) = texture[0].dimensions();
        let mut fig3 = image::RgbImage::from_pixel(2 * w + gap, h, image::Rgb([60, 60, 160]));
        image::imageops::overlay(&mut fig3, &texture[0], 0, 0);
        image::imageops::overlay(&mut fig3, &texture[1], (w + gap) as i64, 0);
        save(&fig3, "figure3_texture.png")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matching_is_one_to_one_within_the_radius() {
        let truth = [[10.0, 10.0], [30.0, 10.0]];
        let detected = [[10.2, 10.1], [10.5, 10.0], [30.0, 12.0], [50.0, 50.0]];
        let m = match_corners(&truth, &detected);
        assert_eq!(m.len(), 1);
        assert!((m[0][0] - 0.2).abs() < 1e-12 && (m[0][1] - 0.1).abs() < 1e-12);
    }

    #[test]
    fn room_vertices_are_the_checker_corners() {
        let room = checker_room();
        assert_eq!(room.triangle_count(), 6 * 200);
        // The corner between four cells of the floor, seen from the centre of the room.
        let cam = Camera::pinhole_from_hfov(CameraId(1), 101, 101, 30.0);
        let pose = Rigid3::cam_from_world_from_center(
            DVec3::ZERO,
            DQuat::from_rotation_x(std::f64::consts::PI),
        );
        let truth = true_corners(&cam, &pose, 0.0);
        assert!(
            truth
                .iter()
                .any(|t| (t[0] - 50.5).abs() < 1e-9 && (t[1] - 50.5).abs() < 1e-9),
            "{truth:?}"
        );
    }
}

/// The report as the paper's tables, in Markdown.
pub fn format_tables(r: &ValidationReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "## Table 2: projection accuracy (pixel scale {}, {} spp, box filter)\n",
        r.pixel_scale, r.samples_per_pixel
    );
    let _ = writeln!(
        s,
        "| hFOV (deg) | width | height | images | corners | mean dx | mean dy | var dx | var dy |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    let row = |s: &mut String, name: String, c: &CornerStats| {
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} | {} | {:+.4} | {:+.4} | {:.4} | {:.4} |",
            if c.width == 0 {
                "all".to_string()
            } else {
                c.width.to_string()
            },
            if c.height == 0 {
                "all".to_string()
            } else {
                c.height.to_string()
            },
            c.images,
            c.corners,
            c.mean_dx_px,
            c.mean_dy_px,
            c.var_dx_px2,
            c.var_dy_px2
        );
    };
    for c in &r.projection {
        row(&mut s, format!("{:.1}", c.hfov_deg), c);
    }
    let _ = writeln!(
        s,
        "\n## Table 4: detector control (warped checkerboards, no renderer)\n"
    );
    let _ = writeln!(
        s,
        "| name | width | height | boards | corners | mean dx | mean dy | var dx | var dy |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    row(&mut s, "warped imagery, all".into(), &r.detector_control);
    for c in &r.detector_control_per_camera {
        row(&mut s, format!("warped imagery, hFOV {:.1}", c.hfov_deg), c);
    }
    let _ = writeln!(
        s,
        "\n## Table 3: error against image position (all cameras; p-values of slope and bias)\n"
    );
    let _ = writeln!(
        s,
        "| hFOV | IV | DV | slope (px/px) | bias (px) | p slope | p bias | different from 0? |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for c in &r.projection {
        for f in &c.regressions {
            let _ = writeln!(
                s,
                "| {:.1} | {} | {} | {:+.2e} | {:+.4} | {:.3} | {:.3} | {} |",
                c.hfov_deg,
                f.independent,
                f.dependent,
                f.slope,
                f.bias,
                f.slope_p_value,
                f.bias_p_value,
                if f.significant_at_5_percent {
                    "yes"
                } else {
                    "no"
                }
            );
        }
    }
    let _ = writeln!(s, "\n## Exact checks\n");
    let _ = writeln!(
        s,
        "- round trip: {} points, {} models, max {:.3e} px, max hit error {:.3e} m",
        r.roundtrip_points,
        r.roundtrip_models.join("/"),
        r.roundtrip_max_px,
        r.roundtrip_max_hit_error_m
    );
    let _ = writeln!(
        s,
        "- point spread, energy in the centre pixel: no AA {:.4}, box {:.4}, Mitchell {:.4}, Gaussian {:.4}",
        r.psf.no_aa_center_fraction,
        r.psf.box_aa_center_fraction,
        r.psf.mitchell_aa_center_fraction,
        r.psf.gaussian_aa_center_fraction
    );
    let _ = writeln!(
        s,
        "- texture ({} px per 10 cm texel): {} compared pixels, {} differ with nearest, {} with bilinear",
        r.texture.pixels_per_texel,
        r.texture.compared_pixels,
        r.texture.nearest_mismatched_pixels,
        r.texture.bilinear_mismatched_pixels
    );
    let _ = writeln!(s, "\n## Checks\n");
    for c in &r.checks {
        let _ = writeln!(
            s,
            "- [{}] {}: {}",
            if c.passed { "pass" } else { "FAIL" },
            c.name,
            c.detail
        );
    }
    s
}
