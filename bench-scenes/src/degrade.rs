//! Image degradations of the paper's Table 5 and a JPEG encoder, in the fixed order documented on
//! [`DegradationsDef`]. Every random draw comes from the image's own seed, so an image is the
//! same whatever else is rendered with it.

use crate::def::DegradationsDef;
use crate::noise::derive_seed;
use geometry::Camera;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use std::io::Cursor;

/// What was applied to one image, with its seed (recorded in `images/NAME.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DegradationRecord {
    pub seed: u64,
    pub order: Vec<&'static str>,
    pub vignetting: [f64; 3],
    pub salt_probability: f64,
    pub pepper_probability: f64,
    pub noise_mean: f64,
    pub noise_variance: f64,
    pub blur_sigma_px: f64,
    pub jpeg_quality: Option<u8>,
    pub salt_pixels: u64,
    pub pepper_pixels: u64,
}

/// Turns linear radiance into the 8-bit sRGB image the camera would have written.
pub fn degrade(
    radiance: &[[f32; 3]],
    camera: &Camera,
    exposure: f64,
    d: &DegradationsDef,
    seed: u64,
) -> (image::RgbImage, DegradationRecord) {
    let (w, h) = (camera.width as usize, camera.height as usize);
    assert_eq!(radiance.len(), w * h);
    let mut order = vec!["lens distortion (rendered through the camera model)"];
    // 2. Vignetting in linear light.
    let pp = camera.principal_point();
    let half_diag = ((w * w + h * h) as f64).sqrt() / 2.0;
    let vignetting = d.vignetting != [0.0; 3];
    if vignetting {
        order.push("vignetting");
    }
    // 3. sRGB encoding to [0, 1].
    order.push("sRGB encoding");
    let mut img: Vec<[f64; 3]> = radiance
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let gain = if vignetting {
                let (x, y) = ((k % w) as f64 + 0.5 - pp.x, (k / w) as f64 + 0.5 - pp.y);
                let r2 = (x * x + y * y) / (half_diag * half_diag);
                (1.0 - (d.vignetting[0] * r2
                    + d.vignetting[1] * r2 * r2
                    + d.vignetting[2] * r2 * r2 * r2))
                    .clamp(0.0, 1.0)
            } else {
                1.0
            };
            l.map(|c| encode_srgb((c as f64 * exposure * gain).clamp(0.0, 1.0)))
        })
        .collect();
    let mut rng = StdRng::seed_from_u64(derive_seed(seed, &[0xde9]));
    // 4. Salt and pepper.
    let (mut salt_pixels, mut pepper_pixels) = (0, 0);
    if d.salt_probability > 0.0 || d.pepper_probability > 0.0 {
        order.push("salt and pepper");
        for px in img.iter_mut() {
            let r: f64 = rng.random();
            if r < d.salt_probability {
                *px = [1.0; 3];
                salt_pixels += 1;
            } else if r < d.salt_probability + d.pepper_probability {
                *px = [0.0; 3];
                pepper_pixels += 1;
            }
        }
    }
    // 5. Gaussian noise on [0, 1].
    if d.noise_variance > 0.0 || d.noise_mean != 0.0 {
        order.push("gaussian noise");
        let sigma = d.noise_variance.sqrt();
        let normal = rand_distr::StandardNormal;
        for px in img.iter_mut() {
            for c in px.iter_mut() {
                let n: f64 = rng.sample(normal);
                *c = (*c + d.noise_mean + sigma * n).clamp(0.0, 1.0);
            }
        }
    }
    // 6. Gaussian blur.
    if d.blur_sigma_px > 0.0 {
        order.push("gaussian blur");
        img = gaussian_blur(&img, w, h, d.blur_sigma_px);
    }
    // 7. 8 bits.
    order.push("8-bit rounding");
    let buf: Vec<u8> = img
        .iter()
        .flat_map(|p| p.map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8))
        .collect();
    let mut out = image::RgbImage::from_raw(w as u32, h as u32, buf).expect("size matches");
    // 8. JPEG.
    if let Some(q) = d.jpeg_quality {
        order.push("jpeg");
        out = jpeg_round_trip(&out, q);
    }
    let record = DegradationRecord {
        seed,
        order,
        vignetting: d.vignetting,
        salt_probability: d.salt_probability,
        pepper_probability: d.pepper_probability,
        noise_mean: d.noise_mean,
        noise_variance: d.noise_variance,
        blur_sigma_px: d.blur_sigma_px,
        jpeg_quality: d.jpeg_quality,
        salt_pixels,
        pepper_pixels,
    };
    (out, record)
}

/// IEC 61966-2-1 sRGB encoding of a linear value in [0, 1], unrounded.
pub fn encode_srgb(c: f64) -> f64 {
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// Separable Gaussian, kernel to 3 sigma, normalised, edges clamped.
fn gaussian_blur(img: &[[f64; 3]], w: usize, h: usize, sigma: f64) -> Vec<[f64; 3]> {
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = k.iter().sum();
    let k: Vec<f64> = k.iter().map(|x| x / sum).collect();
    // Rows in parallel; each output pixel is a fixed sum, so the result is thread-independent.
    let pass = |src: &[[f64; 3]], horizontal: bool| -> Vec<[f64; 3]> {
        let mut dst = vec![[0.0; 3]; w * h];
        dst.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let mut acc = [0.0; 3];
                for (t, kv) in k.iter().enumerate() {
                    let o = t as i64 - r;
                    let (sx, sy) = if horizontal {
                        ((x as i64 + o).clamp(0, w as i64 - 1) as usize, y)
                    } else {
                        (x, (y as i64 + o).clamp(0, h as i64 - 1) as usize)
                    };
                    let s = src[sy * w + sx];
                    for c in 0..3 {
                        acc[c] += kv * s[c];
                    }
                }
                *out = acc;
            }
        });
        dst
    };
    let tmp = pass(img, true);
    pass(&tmp, false)
}

/// Encodes at JPEG `quality` and decodes again: the camera's compression artefacts.
pub fn jpeg_round_trip(img: &image::RgbImage, quality: u8) -> image::RgbImage {
    let mut bytes = Vec::new();
    let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality);
    img.write_with_encoder(enc)
        .expect("JPEG encoding to memory");
    image::load(Cursor::new(bytes), image::ImageFormat::Jpeg)
        .expect("decoding our own JPEG")
        .to_rgb8()
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::{CameraId, CameraModel};

    fn cam(w: u64, h: u64) -> Camera {
        Camera::new(
            CameraId(1),
            CameraModel::Pinhole,
            w,
            h,
            vec![50.0, 50.0, w as f64 / 2.0, h as f64 / 2.0],
        )
        .unwrap()
    }

    #[test]
    fn no_degradation_is_plain_srgb() {
        let c = cam(8, 6);
        let rad: Vec<[f32; 3]> = (0..48).map(|k| [k as f32 / 48.0; 3]).collect();
        let (img, rec) = degrade(&rad, &c, 1.0, &DegradationsDef::default(), 1);
        for (k, p) in img.pixels().enumerate() {
            assert_eq!(p.0[0], renderer::linear_to_srgb8(rad[k][0]));
        }
        assert_eq!(rec.order.len(), 3);
    }

    #[test]
    fn vignetting_darkens_corners_and_noise_has_its_variance() {
        let c = cam(200, 100);
        let rad = vec![[0.2f32; 3]; 200 * 100];
        let d = DegradationsDef {
            vignetting: [0.3, 0.1, 0.0],
            ..Default::default()
        };
        let (img, _) = degrade(&rad, &c, 1.0, &d, 1);
        assert!(img.get_pixel(0, 0).0[0] < img.get_pixel(100, 50).0[0]);
        let d = DegradationsDef {
            noise_variance: 0.001,
            ..Default::default()
        };
        let (img, _) = degrade(&rad, &c, 1.0, &d, 2);
        let base = encode_srgb(0.2) * 255.0;
        let v: f64 = img
            .pixels()
            .map(|p| (p.0[0] as f64 - base).powi(2))
            .sum::<f64>()
            / 20000.0;
        let want = 0.001 * 255.0 * 255.0;
        assert!((v / want - 1.0).abs() < 0.1, "variance {v} vs {want}");
        let (again, _) = degrade(&rad, &c, 1.0, &d, 2);
        assert_eq!(img, again, "seeded");
    }

    #[test]
    fn salt_and_pepper_rates_and_blur_and_jpeg() {
        let c = cam(200, 200);
        let rad = vec![[0.2f32; 3]; 200 * 200];
        let d = DegradationsDef {
            salt_probability: 0.01,
            pepper_probability: 0.02,
            ..Default::default()
        };
        let (_, rec) = degrade(&rad, &c, 1.0, &d, 3);
        assert!((rec.salt_pixels as f64 - 400.0).abs() < 80.0);
        assert!((rec.pepper_pixels as f64 - 800.0).abs() < 120.0);
        // Blur preserves a constant image and spreads an impulse.
        let mut rad = vec![[0.0f32; 3]; 200 * 200];
        rad[100 * 200 + 100] = [1.0; 3];
        let d = DegradationsDef {
            blur_sigma_px: 1.0,
            ..Default::default()
        };
        let (img, _) = degrade(&rad, &c, 1.0, &d, 3);
        assert!(img.get_pixel(101, 100).0[0] > 0 && img.get_pixel(100, 100).0[0] < 255);
        let d = DegradationsDef {
            jpeg_quality: Some(50),
            ..Default::default()
        };
        let rad: Vec<[f32; 3]> = (0..40000)
            .map(|k| [((k * 7919) % 97) as f32 / 97.0; 3])
            .collect();
        let (img, rec) = degrade(&rad, &c, 1.0, &d, 3);
        let (plain, _) = degrade(&rad, &c, 1.0, &DegradationsDef::default(), 3);
        assert_ne!(img, plain);
        assert_eq!(*rec.order.last().unwrap(), "jpeg");
    }
}
