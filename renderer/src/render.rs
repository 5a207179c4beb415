//! The camera, the sampling loop and the film.
//!
//! Every radiance sample's ray goes through the camera model: the sample's pixel position is
//! unprojected with [`geometry::Camera::ray_from_img`] (iterative undistortion for the distorted
//! models), so a distorted image is rendered directly, with no resampling. Ground-truth buffers
//! (depth, normal, triangle and object id) are taken from the ray through the pixel centre.

use crate::bvh::Ray;
use crate::filter::PixelFilter;
use crate::sampler::PixelSamples;
use crate::scene::Scene;
use geometry::{Camera, DMat3, DVec2, DVec3, Rigid3, UndistortError};
use rayon::prelude::*;

/// Marks "no surface" in the id buffers.
pub const NO_HIT: u32 = u32::MAX;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RenderOptions {
    /// Radiance samples per pixel; 1 means a single ray through the pixel centre (no
    /// antialiasing).
    pub samples_per_pixel: u32,
    pub filter: PixelFilter,
    /// Seed of the per-pixel stratified jitter.
    pub seed: u64,
    /// Linear radiance where a ray hits nothing.
    pub background: [f32; 3],
    /// Side of the square tiles rendered in parallel, in pixels (no effect on the output).
    pub tile_size: u32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            samples_per_pixel: 16,
            filter: PixelFilter::Box,
            seed: 0,
            background: [0.0; 3],
            tile_size: 32,
        }
    }
}

impl RenderOptions {
    pub fn check(&self) -> Result<(), String> {
        if self.samples_per_pixel == 0 {
            return Err("samples_per_pixel must be at least 1".into());
        }
        if self.tile_size == 0 {
            return Err("tile_size must be at least 1".into());
        }
        let r = self.filter.radius_px();
        if !(r > 0.0 && r.is_finite()) {
            return Err(format!(
                "pixel filter radius must be positive and finite, got {r}"
            ));
        }
        Ok(())
    }
}

/// Everything one render produces, row-major, `width * height` entries each.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOutput {
    pub width: u32,
    pub height: u32,
    /// Linear radiance (scene-referred; 1.0 is the white point at exposure 1).
    pub radiance: Vec<[f32; 3]>,
    /// Z-depth in metres: the camera-frame z of the surface point seen through the pixel centre;
    /// `f32::INFINITY` where nothing is hit.
    pub depth_m: Vec<f32>,
    /// World-frame unit geometric normal of that surface, facing the camera; zero on a miss.
    pub normal: Vec<[f32; 3]>,
    /// Scene triangle index seen through the pixel centre, or [`NO_HIT`].
    pub triangle_id: Vec<u32>,
    /// Scene object index seen through the pixel centre, or [`NO_HIT`].
    pub object_id: Vec<u32>,
    /// Samples whose pixel position lies outside the camera model's valid domain (rendered as
    /// background). Zero for any well-posed camera.
    pub invalid_samples: u64,
}

/// The camera rays of one posed camera: the one way the renderer makes them. Each ray goes
/// through the camera model (iterative undistortion for the distorted models); a model without
/// distortion takes the direct pinhole inverse, which is the same formula without the call
/// chain.
pub struct CameraRays<'a> {
    camera: &'a Camera,
    origin: DVec3,
    world_from_cam: DMat3,
    /// `(fx, fy, cx, cy)` for the models without distortion.
    pinhole: Option<[f64; 4]>,
}

impl<'a> CameraRays<'a> {
    pub fn new(camera: &'a Camera, world_from_cam: &Rigid3) -> Self {
        let pinhole = (!camera.model.has_distortion()).then(|| {
            let (fx, fy) = camera.focal();
            let c = camera.principal_point();
            [fx, fy, c.x, c.y]
        });
        CameraRays {
            camera,
            origin: world_from_cam.translation,
            world_from_cam: world_from_cam.rotation_matrix(),
            pinhole,
        }
    }

    /// The world-frame ray through pixel position `xy` (COLMAP pixel convention).
    #[inline]
    pub fn ray(&self, xy: DVec2) -> Result<Ray, UndistortError> {
        let d = match self.pinhole {
            Some([fx, fy, cx, cy]) => {
                DVec3::new((xy.x - cx) / fx, (xy.y - cy) / fy, 1.0).normalize()
            }
            None => self.camera.ray_from_img(xy)?,
        };
        Ok(Ray {
            origin: self.origin,
            direction: self.world_from_cam * d,
        })
    }
}

/// The world-frame ray through pixel position `xy` of a camera at `world_from_cam`; see
/// [`CameraRays`].
pub fn camera_ray(
    camera: &Camera,
    world_from_cam: &Rigid3,
    xy: DVec2,
) -> Result<Ray, UndistortError> {
    CameraRays::new(camera, world_from_cam).ray(xy)
}

/// Renders `scene` as seen by `camera` at `cam_from_world`.
pub fn render(
    scene: &Scene,
    camera: &Camera,
    cam_from_world: &Rigid3,
    options: &RenderOptions,
) -> RenderOutput {
    options.check().expect("invalid render options");
    let (w, h) = (camera.width as u32, camera.height as u32);
    let world_from_cam = cam_from_world.inverse();
    let ts = options.tile_size;
    let tiles: Vec<(u32, u32)> = (0..h.div_ceil(ts))
        .flat_map(|ty| (0..w.div_ceil(ts)).map(move |tx| (tx * ts, ty * ts)))
        .collect();

    let rendered: Vec<Tile> = tiles
        .par_iter()
        .map(|&(x0, y0)| {
            render_tile(
                scene,
                camera,
                cam_from_world,
                &world_from_cam,
                options,
                x0,
                y0,
                (x0 + ts).min(w),
                (y0 + ts).min(h),
            )
        })
        .collect();

    let n = (w * h) as usize;
    let mut out = RenderOutput {
        width: w,
        height: h,
        radiance: vec![[0.0; 3]; n],
        depth_m: vec![f32::INFINITY; n],
        normal: vec![[0.0; 3]; n],
        triangle_id: vec![NO_HIT; n],
        object_id: vec![NO_HIT; n],
        invalid_samples: 0,
    };
    for t in rendered {
        out.invalid_samples += t.invalid_samples;
        let tw = (t.x1 - t.x0) as usize;
        for (row, y) in (t.y0..t.y1).enumerate() {
            let dst = (y * w + t.x0) as usize;
            let src = row * tw;
            out.radiance[dst..dst + tw].copy_from_slice(&t.radiance[src..src + tw]);
            out.depth_m[dst..dst + tw].copy_from_slice(&t.depth_m[src..src + tw]);
            out.normal[dst..dst + tw].copy_from_slice(&t.normal[src..src + tw]);
            out.triangle_id[dst..dst + tw].copy_from_slice(&t.triangle_id[src..src + tw]);
            out.object_id[dst..dst + tw].copy_from_slice(&t.object_id[src..src + tw]);
        }
    }
    out
}

struct Tile {
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
    radiance: Vec<[f32; 3]>,
    depth_m: Vec<f32>,
    normal: Vec<[f32; 3]>,
    triangle_id: Vec<u32>,
    object_id: Vec<u32>,
    invalid_samples: u64,
}

#[allow(clippy::too_many_arguments)]
fn render_tile(
    scene: &Scene,
    camera: &Camera,
    cam_from_world: &Rigid3,
    world_from_cam: &Rigid3,
    options: &RenderOptions,
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
) -> Tile {
    let n = ((x1 - x0) * (y1 - y0)) as usize;
    let mut t = Tile {
        x0,
        y0,
        x1,
        y1,
        radiance: Vec::with_capacity(n),
        depth_m: Vec::with_capacity(n),
        normal: Vec::with_capacity(n),
        triangle_id: Vec::with_capacity(n),
        object_id: Vec::with_capacity(n),
        invalid_samples: 0,
    };
    let spp = options.samples_per_pixel;
    let radius = options.filter.radius_px();
    let rays = CameraRays::new(camera, world_from_cam);
    for py in y0..y1 {
        for px in x0..x1 {
            let centre = DVec2::new(px as f64 + 0.5, py as f64 + 0.5);
            let pixel_samples = PixelSamples::new(options.seed, px, py);
            // Ground-truth buffers from the pixel-centre ray.
            let mut centre_radiance = None;
            match rays.ray(centre) {
                Ok(ray) => match scene.intersect(&ray) {
                    Some(hit) => {
                        let p = scene.hit_point(&hit);
                        t.depth_m.push(cam_from_world.transform_point(p).z as f32);
                        let nrm = scene.facing_normal(hit.triangle, ray.direction);
                        t.normal.push([nrm.x as f32, nrm.y as f32, nrm.z as f32]);
                        t.triangle_id.push(hit.triangle);
                        t.object_id.push(scene.object_of_triangle(hit.triangle).0);
                        if spp == 1 {
                            centre_radiance = Some(scene.shade(&ray, &hit));
                        }
                    }
                    None => push_miss(&mut t),
                },
                Err(_) => push_miss(&mut t),
            }
            if spp == 1 {
                let l = centre_radiance.unwrap_or(options.background);
                t.radiance.push(l);
                continue;
            }
            let mut sum = [0f64; 3];
            let mut wsum = 0f64;
            let mut accumulate = |wgt: f64, l: [f32; 3]| {
                for c in 0..3 {
                    sum[c] += wgt * l[c] as f64;
                }
                wsum += wgt;
            };
            // Samples go in packets of four through the BVH (a pixel's rays are coherent);
            // each lane's hit is exactly the single-ray hit, and the weighted sum runs in
            // sample order, so the pixel value does not depend on the packing.
            let mut k = 0;
            while k < spp {
                let lanes = (spp - k).min(4);
                let mut sample = [(0f64, Err(UndistortError::OutsideValidDomain)); 4];
                for (j, s) in sample.iter_mut().enumerate().take(lanes as usize) {
                    let (ox, oy) = pixel_samples.offset(k + j as u32, spp);
                    let (dx, dy) = ((2.0 * ox - 1.0) * radius, (2.0 * oy - 1.0) * radius);
                    *s = (
                        options.filter.weight(dx, dy),
                        rays.ray(centre + DVec2::new(dx, dy)),
                    );
                }
                k += lanes;
                if lanes == 4 && sample.iter().all(|(_, r)| r.is_ok()) {
                    let packet: [Ray; 4] =
                        std::array::from_fn(|j| *sample[j].1.as_ref().expect("checked"));
                    let hits = scene.intersect4(&packet);
                    // The four shadow rays go through the BVH as a packet as well.
                    let l = scene.shade4(&packet, &hits, options.background);
                    for j in 0..4 {
                        let wgt = sample[j].0;
                        if wgt != 0.0 {
                            accumulate(wgt, l[j]);
                        }
                    }
                    continue;
                }
                for (wgt, ray) in sample.iter().take(lanes as usize) {
                    if *wgt == 0.0 {
                        continue;
                    }
                    let l = match ray {
                        Ok(ray) => scene
                            .intersect(ray)
                            .map_or(options.background, |hit| scene.shade(ray, &hit)),
                        Err(_) => {
                            t.invalid_samples += 1;
                            options.background
                        }
                    };
                    accumulate(*wgt, l);
                }
            }
            let inv = if wsum != 0.0 { 1.0 / wsum } else { 0.0 };
            t.radiance.push([
                (sum[0] * inv) as f32,
                (sum[1] * inv) as f32,
                (sum[2] * inv) as f32,
            ]);
        }
    }
    t
}

fn push_miss(t: &mut Tile) {
    t.depth_m.push(f32::INFINITY);
    t.normal.push([0.0; 3]);
    t.triangle_id.push(NO_HIT);
    t.object_id.push(NO_HIT);
}

impl RenderOutput {
    /// 8-bit sRGB image: each linear value is multiplied by `exposure`, clamped to [0, 1],
    /// encoded with the IEC 61966-2-1 sRGB transfer function and rounded to the nearest code.
    pub fn to_srgb8(&self, exposure: f32) -> image::RgbImage {
        let mut buf = Vec::with_capacity(self.radiance.len() * 3);
        for l in &self.radiance {
            for c in l {
                buf.push(crate::linear_to_srgb8(c * exposure));
            }
        }
        image::RgbImage::from_raw(self.width, self.height, buf).expect("buffer size matches")
    }

    /// Mean of the three channels of linear radiance, per pixel.
    pub fn luminance_mean(&self) -> Vec<f32> {
        self.radiance
            .iter()
            .map(|l| (l[0] + l[1] + l[2]) / 3.0)
            .collect()
    }
}
