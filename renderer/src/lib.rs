//! A photogrammetrically exact ray tracer.
//!
//! * [`scene`]: [`TriangleMesh`] (positions, UVs, triangles), [`Material`] (constant or layered
//!   textured [`Albedo`]; [`Shading::Lambertian`] or [`Shading::Shadeless`]), [`Lighting`] (a
//!   [`Sun`] with ray-traced cast shadows plus an ambient term), assembled by [`SceneBuilder`]
//!   into a [`Scene`] with its BVH.
//! * [`texture`]: 8-bit sRGB [`Texture`]s sampled nearest or bilinear, repeat or clamp, tiled
//!   and alpha-blended in layers.
//! * [`bvh`]: binned-SAH BVH, f32 boxes, f64 ray–triangle tests (exact hits).
//! * [`sampler`] and [`filter`]: seeded stratified samples per pixel, hashed from (seed, pixel,
//!   sample), and the pixel filter ([`PixelFilter::Box`] confined to the pixel by default;
//!   Mitchell–Netravali and Gaussian spread into neighbours).
//! * [`render`](mod@render): [`render()`] a camera of any [`geometry::CameraModel`] with rays
//!   through the camera model (distortion included), parallel over tiles with rayon, to a
//!   [`RenderOutput`]: linear radiance, z-depth (m), normals, triangle and object ids.
//!
//! The renderer knows nothing of reconstruction or scoring.
//!
//! # Radiometry and the 8-bit output
//! Radiance is linear and scene-referred: a white Lambertian surface facing a sun of intensity 1
//! at the zenith, with ambient 0.25, has radiance 1.25 (it clips). [`RenderOutput::to_srgb8`]
//! multiplies by an exposure, clamps to [0, 1] and applies the IEC 61966-2-1 sRGB transfer
//! function (linear below 0.0031308, `1.055 c^(1/2.4) - 0.055` above), then rounds.

pub mod bvh;
pub mod filter;
pub mod render;
pub mod sampler;
pub mod scene;
pub mod texture;

pub use bvh::{Hit, Ray};
pub use filter::PixelFilter;
pub use render::{NO_HIT, RenderOptions, RenderOutput, camera_ray, render};
pub use scene::{
    Albedo, Lighting, Material, MaterialId, ObjectId, Scene, SceneBuilder, Shading, Sun,
    TriangleMesh,
};
pub use texture::{Texture, TextureFilter, TextureId, TextureLayer, TextureWrap};

use std::sync::LazyLock;

static SRGB_TO_LINEAR: LazyLock<[f32; 256]> = LazyLock::new(|| {
    let mut t = [0f32; 256];
    for (i, v) in t.iter_mut().enumerate() {
        let c = i as f64 / 255.0;
        *v = if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        } as f32;
    }
    t
});

/// Decodes an 8-bit sRGB code to linear [0, 1].
#[inline]
pub fn srgb_to_linear(code: u8) -> f32 {
    SRGB_TO_LINEAR[code as usize]
}

/// Encodes linear light to an 8-bit sRGB code (clamped to [0, 1], rounded to nearest).
#[inline]
pub fn linear_to_srgb8(linear: f32) -> u8 {
    let c = linear.clamp(0.0, 1.0) as f64;
    let s = if c <= 0.0031308 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0).round() as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_round_trips_every_code() {
        for code in 0..=255u8 {
            assert_eq!(linear_to_srgb8(srgb_to_linear(code)), code);
        }
        assert_eq!(linear_to_srgb8(-1.0), 0);
        assert_eq!(linear_to_srgb8(2.0), 255);
    }
}
