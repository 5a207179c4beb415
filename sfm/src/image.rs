//! Grey images for feature extraction.

/// A row-major grey image with values in [0, 1].
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl GrayImage {
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Luma of an 8-bit sRGB image (Rec. 601 weights on the encoded values, as COLMAP's
    /// reader converts to grey).
    pub fn from_rgb8(img: &image::RgbImage) -> GrayImage {
        let data = img
            .pixels()
            .map(|p| {
                (0.299 * p.0[0] as f32 + 0.587 * p.0[1] as f32 + 0.114 * p.0[2] as f32) / 255.0
            })
            .collect();
        GrayImage {
            width: img.width() as usize,
            height: img.height() as usize,
            data,
        }
    }

    /// Halves both sides by averaging 2 x 2 blocks (an odd last row or column is dropped).
    /// Positions scale as `x' = x / 2` in the pixel-centre convention.
    pub fn half(&self) -> GrayImage {
        let (w, h) = (self.width / 2, self.height / 2);
        let mut data = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let s = self.at(2 * x, 2 * y)
                    + self.at(2 * x + 1, 2 * y)
                    + self.at(2 * x, 2 * y + 1)
                    + self.at(2 * x + 1, 2 * y + 1);
                data.push(0.25 * s);
            }
        }
        GrayImage {
            width: w,
            height: h,
            data,
        }
    }

    /// The image resampled to `width x height` with a triangle filter widened to the scale
    /// (area-weighted, so shrinking does not alias). Positions scale as `x' = x * width /
    /// self.width` in the pixel-centre convention. Consumes the image: its buffer is the
    /// resampler's input, not copied.
    pub fn resized(self, width: usize, height: usize) -> GrayImage {
        let buf: image::ImageBuffer<image::Luma<f32>, Vec<f32>> =
            image::ImageBuffer::from_raw(self.width as u32, self.height as u32, self.data)
                .expect("the buffer holds width x height samples");
        let out = image::imageops::resize(
            &buf,
            width as u32,
            height as u32,
            image::imageops::FilterType::Triangle,
        );
        GrayImage {
            width,
            height,
            data: out.into_raw(),
        }
    }

    /// The image quantised to 8 bits (what the track refinement keeps in memory).
    pub fn to_u8(&self) -> Vec<u8> {
        self.data
            .iter()
            .map(|&v| (v * 255.0).round().clamp(0.0, 255.0) as u8)
            .collect()
    }

    /// An image from 8-bit values (row-major, `width * height`).
    pub fn from_u8(width: usize, height: usize, data: &[u8]) -> GrayImage {
        GrayImage {
            width,
            height,
            data: data.iter().map(|&v| v as f32 / 255.0).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A Gaussian blob of `sigma` px centred at (cx, cy) in the pixel-centre convention.
    fn blob(width: usize, height: usize, cx: f32, cy: f32, sigma: f32) -> GrayImage {
        let data = (0..width * height)
            .map(|i| {
                let (x, y) = ((i % width) as f32 + 0.5 - cx, (i / width) as f32 + 0.5 - cy);
                (-(x * x + y * y) / (2.0 * sigma * sigma)).exp()
            })
            .collect();
        GrayImage {
            width,
            height,
            data,
        }
    }

    fn centroid(g: &GrayImage) -> (f32, f32) {
        let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
        for y in 0..g.height {
            for x in 0..g.width {
                let v = g.at(x, y);
                sx += v * (x as f32 + 0.5);
                sy += v * (y as f32 + 0.5);
                s += v;
            }
        }
        (sx / s, sy / s)
    }

    #[test]
    fn resizing_scales_positions_in_the_pixel_centre_convention() {
        let g = blob(400, 300, 123.3, 201.7, 6.0);
        let r = g.clone().resized(235, 176);
        let (x, y) = centroid(&r);
        assert!((x - 123.3 * 235.0 / 400.0).abs() < 0.02, "x {x}");
        assert!((y - 201.7 * 176.0 / 300.0).abs() < 0.02, "y {y}");
        // Shrinking averages: the blob's mass per area is kept, not sampled.
        let mass = |g: &GrayImage| g.data.iter().sum::<f32>() / (g.width * g.height) as f32;
        assert!((mass(&r) / mass(&g) - 1.0).abs() < 0.01);
    }
}
