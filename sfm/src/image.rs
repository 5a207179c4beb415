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
