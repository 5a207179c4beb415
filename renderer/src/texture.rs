//! Image textures and layered albedo.
//!
//! A texture stores 8-bit sRGB texels, as the photographs the paper used do, and is sampled in
//! linear light. Texel (i, j) (column i, row j from the top of the image) covers
//! `u in [i/w, (i+1)/w)`, `v in [1 - (j+1)/h, 1 - j/h)`: v points up the image, as in Blender
//! and OpenGL. Bilinear sampling interpolates between texel centres.

use crate::srgb_to_linear;
use std::sync::Arc;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TextureFilter {
    /// The texel that contains the sample point: full texture resolution, no smoothing.
    Nearest,
    /// Bilinear interpolation between the four nearest texel centres.
    Bilinear,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TextureWrap {
    /// Tile the texture: `u` and `v` are taken modulo 1.
    Repeat,
    /// Clamp to the edge texels.
    Clamp,
}

#[derive(Debug, Clone)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    /// Row-major sRGB-encoded texels, row 0 at the top (v = 1). Shared, so a generated texture
    /// cached once can go into many scenes without a copy.
    pub texels: Arc<Vec<[u8; 3]>>,
    pub filter: TextureFilter,
    pub wrap: TextureWrap,
    /// sRGB code -> linear, held by value so the hot sampling path reads no shared static.
    decode: [f32; 256],
}

impl Texture {
    pub fn new(
        width: u32,
        height: u32,
        texels: impl Into<Arc<Vec<[u8; 3]>>>,
        filter: TextureFilter,
        wrap: TextureWrap,
    ) -> Self {
        let texels = texels.into();
        assert_eq!(
            texels.len(),
            (width * height) as usize,
            "texel count must be width x height"
        );
        assert!(width > 0 && height > 0, "texture must not be empty");
        let decode = std::array::from_fn(|i| srgb_to_linear(i as u8));
        Texture {
            width,
            height,
            texels,
            filter,
            wrap,
            decode,
        }
    }

    /// A `cells x cells` texel checkerboard of black and white texels, the top-left one white.
    pub fn checkerboard(cells: u32, filter: TextureFilter, wrap: TextureWrap) -> Self {
        let texels: Vec<[u8; 3]> = (0..cells * cells)
            .map(|k| {
                if ((k % cells) + (k / cells)) % 2 == 0 {
                    [255; 3]
                } else {
                    [0; 3]
                }
            })
            .collect();
        Texture::new(cells, cells, texels, filter, wrap)
    }

    /// Column or row index `i` and its successor, wrapped or clamped into `[0, n)`: one
    /// integer division per axis, not one per texel fetch.
    #[inline]
    fn wrap_pair(&self, i: i64, n: u32) -> (usize, usize) {
        let n = n as i64;
        match self.wrap {
            TextureWrap::Repeat => {
                let i0 = i.rem_euclid(n);
                (i0 as usize, if i0 + 1 == n { 0 } else { i0 as usize + 1 })
            }
            TextureWrap::Clamp => (
                (i.clamp(0, n - 1)) as usize,
                ((i + 1).clamp(0, n - 1)) as usize,
            ),
        }
    }

    #[inline]
    fn texel_linear(&self, i: usize, j: usize) -> [f32; 3] {
        let t = self.texels[j * self.width as usize + i];
        [
            self.decode[t[0] as usize],
            self.decode[t[1] as usize],
            self.decode[t[2] as usize],
        ]
    }

    /// Linear RGB at texture coordinates `(u, v)`.
    #[inline]
    pub fn sample(&self, u: f64, v: f64) -> [f32; 3] {
        // Continuous texel coordinates: x across, y down from the top row.
        let x = u * self.width as f64;
        let y = (1.0 - v) * self.height as f64;
        match self.filter {
            TextureFilter::Nearest => {
                let (i, _) = self.wrap_pair(floor_i64(x), self.width);
                let (j, _) = self.wrap_pair(floor_i64(y), self.height);
                self.texel_linear(i, j)
            }
            TextureFilter::Bilinear => {
                let (xs, ys) = (x - 0.5, y - 0.5);
                let (x0, y0) = (floor_i64(xs) as f64, floor_i64(ys) as f64);
                let (fx, fy) = ((xs - x0) as f32, (ys - y0) as f32);
                let (i0, i1) = self.wrap_pair(x0 as i64, self.width);
                let (j0, j1) = self.wrap_pair(y0 as i64, self.height);
                let a = self.texel_linear(i0, j0);
                let b = self.texel_linear(i1, j0);
                let c = self.texel_linear(i0, j1);
                let d = self.texel_linear(i1, j1);
                let mut out = [0f32; 3];
                for k in 0..3 {
                    let top = a[k] + (b[k] - a[k]) * fx;
                    let bottom = c[k] + (d[k] - c[k]) * fx;
                    out[k] = top + (bottom - top) * fy;
                }
                out
            }
        }
    }
}

/// `x.floor() as i64` without the libm call that `f64::floor` is on x86-64 before SSE4.1
/// (texture lookups are on the per-sample path). Exact for |x| < 2^53.
#[inline(always)]
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x { t - 1 } else { t }
}

/// Index into [`crate::Scene`]'s texture list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TextureId(pub u32);

/// One layer of a layered albedo: a texture repeated `tiling` times over the mesh's UV range,
/// blended over the layers below with `alpha` (the paper: a grass tile at 0.15 over an aerial
/// image at 1.0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TextureLayer {
    pub texture: TextureId,
    /// Repeats in u and v (10 in the paper's grass layer).
    pub tiling: [f64; 2],
    /// Opacity in [0, 1].
    pub alpha: f32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_matches_std() {
        for x in [
            -2.5,
            -2.0,
            -1e-300,
            -0.0,
            0.0,
            0.3,
            1.0,
            7.999999999,
            1e15 + 0.5,
            -1e15 - 0.5,
        ] {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
    }

    #[test]
    fn nearest_returns_exact_texels() {
        let t = Texture::checkerboard(2, TextureFilter::Nearest, TextureWrap::Repeat);
        assert_eq!(t.sample(0.25, 0.75), [1.0; 3]); // top-left texel, white
        assert_eq!(t.sample(0.75, 0.75), [0.0; 3]);
        assert_eq!(t.sample(0.25, 0.25), [0.0; 3]);
        assert_eq!(t.sample(1.25, 0.75), [1.0; 3], "repeat wraps");
    }

    #[test]
    fn bilinear_interpolates_between_texel_centres() {
        let t = Texture::checkerboard(2, TextureFilter::Bilinear, TextureWrap::Clamp);
        assert_eq!(t.sample(0.25, 0.75), [1.0; 3], "exact at a texel centre");
        let mid = t.sample(0.5, 0.75);
        assert!(
            (mid[0] - 0.5).abs() < 1e-6,
            "halfway between white and black: {mid:?}"
        );
        assert_eq!(t.sample(0.01, 0.99), [1.0; 3], "clamp holds the edge texel");
    }
}
