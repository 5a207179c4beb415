//! One registered image at one level: its pixels (grey for matching, colour for the cloud),
//! camera and pose, and the level image's file (the one owner of the format).
//!
//! File: the 8 bytes `MVSLIMG1`, width and height as u32 little-endian, then per pixel in row
//! order the grey value (f32) and the colour (3 x u8). The passes read these instead of the
//! dataset's images: at the paper's 5456 x 3632 px, one PNG decode costs more than a
//! lowest-level depth map, and each image is read by several references and passes.

use crate::lens::Lens;
use crate::raster_file;
use geometry::{Camera, Rigid3};
use std::path::Path;

const MAGIC: &[u8; 8] = b"MVSLIMG1";

/// An image box-filtered by `downscale` per side (each output pixel the mean of a
/// `downscale` x `downscale` block, as Photoscan's quality levels and COLMAP's `max_image_size`
/// resample): `width = floor(w / downscale)`, the last partial block dropped.
#[derive(Debug, Clone, PartialEq)]
pub struct LevelImage {
    pub width: usize,
    pub height: usize,
    /// Luma in [0, 1] (Rec. 601 on the encoded values, as COLMAP's reader).
    pub grey: Vec<f32>,
    pub rgb: Vec<[u8; 3]>,
}

impl LevelImage {
    /// Reads `path` (PNG or JPEG) and downscales it.
    pub fn read(path: &Path, downscale: u32) -> Result<LevelImage, String> {
        let img = image::open(path)
            .map_err(|e| format!("cannot read image {}: {e}", path.display()))?
            .to_rgb8();
        Ok(Self::from_rgb8(&img, downscale))
    }

    pub fn from_rgb8(img: &image::RgbImage, downscale: u32) -> LevelImage {
        let s = downscale.max(1) as usize;
        let (w, h) = (img.width() as usize / s, img.height() as usize / s);
        let raw = img.as_raw();
        let stride = img.width() as usize * 3;
        let mut grey = Vec::with_capacity(w * h);
        let mut rgb = Vec::with_capacity(w * h);
        let n = (s * s) as f32;
        for y in 0..h {
            for x in 0..w {
                let mut sum = [0u32; 3];
                for yy in y * s..(y + 1) * s {
                    let row = &raw[yy * stride..];
                    for xx in x * s..(x + 1) * s {
                        for c in 0..3 {
                            sum[c] += row[xx * 3 + c] as u32;
                        }
                    }
                }
                let mean = sum.map(|v| v as f32 / n);
                rgb.push(mean.map(|v| v.round() as u8));
                grey.push((0.299 * mean[0] + 0.587 * mean[1] + 0.114 * mean[2]) / 255.0);
            }
        }
        LevelImage {
            width: w,
            height: h,
            grey,
            rgb,
        }
    }

    /// Writes the image to `path` through a temporary name, so a killed run leaves no half file.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let mut bytes = raster_file::header(MAGIC, self.width, self.height, 7);
        for (g, c) in self.grey.iter().zip(&self.rgb) {
            bytes.extend_from_slice(&g.to_le_bytes());
            bytes.extend_from_slice(c);
        }
        raster_file::write(path, &bytes)
    }

    /// Reads a file [`LevelImage::write`] wrote.
    pub fn load(path: &Path) -> Result<LevelImage, String> {
        let (width, height, bytes) = raster_file::read(path, MAGIC, "level image", 7)?;
        let (grey, rgb) = bytes
            .chunks_exact(7)
            .map(|p| {
                (
                    f32::from_le_bytes(p[..4].try_into().unwrap()),
                    [p[4], p[5], p[6]],
                )
            })
            .unzip();
        Ok(LevelImage {
            width,
            height,
            grey,
            rgb,
        })
    }

    /// Half the size per side by 2 x 2 means (an odd last row or column dropped): pixel
    /// coordinates scale as `x' = x / 2`, as `Camera::scaled(0.5, ..)` does.
    pub fn half(&self) -> LevelImage {
        let (w, h) = (self.width / 2, self.height / 2);
        let mut grey = Vec::with_capacity(w * h);
        let mut rgb = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let ks = [
                    2 * y * self.width + 2 * x,
                    2 * y * self.width + 2 * x + 1,
                    (2 * y + 1) * self.width + 2 * x,
                    (2 * y + 1) * self.width + 2 * x + 1,
                ];
                grey.push(ks.iter().map(|&k| self.grey[k]).sum::<f32>() / 4.0);
                let c = |i: usize| {
                    (ks.iter().map(|&k| self.rgb[k][i] as u32).sum::<u32>() as f32 / 4.0).round()
                        as u8
                };
                rgb.push([c(0), c(1), c(2)]);
            }
        }
        LevelImage {
            width: w,
            height: h,
            grey,
            rgb,
        }
    }

    /// Bilinear grey value at pixel coordinates `(x, y)` (corner-based), None outside the
    /// centres of the border pixels.
    #[inline(always)]
    pub fn sample(&self, x: f32, y: f32) -> Option<f32> {
        let (fx, fy) = (x - 0.5, y - 0.5);
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        let (x0, y0) = (fx as usize, fy as usize);
        if x0 + 1 >= self.width || y0 + 1 >= self.height {
            return None;
        }
        let (ax, ay) = (fx - x0 as f32, fy - y0 as f32);
        let i = y0 * self.width + x0;
        let g = &self.grey;
        let top = g[i] + ax * (g[i + 1] - g[i]);
        let bottom = g[i + self.width] + ax * (g[i + self.width + 1] - g[i + self.width]);
        Some(top + ay * (bottom - top))
    }
}

/// A registered image's geometry at one level.
#[derive(Debug, Clone)]
pub struct ViewGeometry {
    /// The image's index in the stereo's view list (model order).
    pub index: usize,
    pub name: String,
    /// Which ray table: views sharing a camera share one.
    pub camera_index: usize,
    /// The camera at the level.
    pub camera: Camera,
    pub lens: Lens,
    pub cam_from_world: Rigid3,
    pub width: usize,
    pub height: usize,
}

impl ViewGeometry {
    pub fn center(&self) -> glam::DVec3 {
        self.cam_from_world.camera_center()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_level_image_round_trips_and_a_cut_file_is_refused() {
        let mut img = image::RgbImage::new(6, 4);
        for (i, p) in img.pixels_mut().enumerate() {
            *p = image::Rgb([(i * 7) as u8, (i * 13) as u8, 255 - i as u8]);
        }
        let level = LevelImage::from_rgb8(&img, 2);
        let dir = std::env::temp_dir().join(format!("mvs-limg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.limg");
        level.write(&p).unwrap();
        assert_eq!(LevelImage::load(&p).unwrap(), level);
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 1]).unwrap();
        let e = LevelImage::load(&p).unwrap_err();
        assert!(e.contains("cut short"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
