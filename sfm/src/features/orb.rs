//! ORB (Rublee et al. 2011): FAST-9 corners on an image pyramid, ranked by the Harris
//! response, oriented by the intensity centroid, described by 256 steered BRIEF tests on a
//! smoothed patch.
//!
//! The test pattern is drawn once from an isotropic Gaussian over the 31 x 31 patch
//! (sigma 31 / 5, a fixed seed) rather than OpenCV's learned pattern, which is data we do not
//! ship; the descriptor is therefore not bit-compatible with OpenCV's.

use super::{FeatureSet, Keypoint, select};
use crate::image::GrayImage;
use std::sync::OnceLock;

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OrbOptions {
    pub max_features: usize,
    pub levels: usize,
    pub scale_factor: f32,
    /// FAST intensity threshold on [0, 1] images (OpenCV: 20 / 255).
    pub fast_threshold: f32,
    pub grid: usize,
}

impl Default for OrbOptions {
    fn default() -> Self {
        OrbOptions {
            max_features: 4096,
            levels: 8,
            scale_factor: 1.2,
            fast_threshold: 20.0 / 255.0,
            grid: 4,
        }
    }
}

const PATCH_RADIUS: i32 = 15;
const BORDER: usize = 19;
pub const DESCRIPTOR_BITS: usize = 256;

/// The Bresenham circle of radius 3 (16 pixels), clockwise from the top.
const CIRCLE: [(i32, i32); 16] = [
    (0, -3),
    (1, -3),
    (2, -2),
    (3, -1),
    (3, 0),
    (3, 1),
    (2, 2),
    (1, 3),
    (0, 3),
    (-1, 3),
    (-2, 2),
    (-3, 1),
    (-3, 0),
    (-3, -1),
    (-2, -2),
    (-1, -3),
];

/// 256 point pairs in the patch, Gaussian, clipped to the patch radius.
fn pattern() -> &'static [[(f32, f32); 2]; DESCRIPTOR_BITS] {
    static P: OnceLock<[[(f32, f32); 2]; DESCRIPTOR_BITS]> = OnceLock::new();
    P.get_or_init(|| {
        let mut s = 0x0_0b_0b_u64;
        let mut uniform = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64).max(1e-12)
        };
        let sigma = 31.0 / 5.0;
        let mut gauss = move || {
            // Box-Muller; clipped inside the patch.
            let (u, v) = (uniform(), uniform());
            let g = (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos() * sigma;
            g.clamp(-(PATCH_RADIUS as f64 - 2.0), PATCH_RADIUS as f64 - 2.0) as f32
        };
        std::array::from_fn(|_| [(gauss(), gauss()), (gauss(), gauss())])
    })
}

fn resize(img: &GrayImage, w: usize, h: usize) -> GrayImage {
    let (sx, sy) = (img.width as f32 / w as f32, img.height as f32 / h as f32);
    let mut data = Vec::with_capacity(w * h);
    for y in 0..h {
        let fy = ((y as f32 + 0.5) * sy - 0.5).max(0.0);
        let y0 = (fy as usize).min(img.height - 1);
        let y1 = (y0 + 1).min(img.height - 1);
        let ty = fy - y0 as f32;
        for x in 0..w {
            let fx = ((x as f32 + 0.5) * sx - 0.5).max(0.0);
            let x0 = (fx as usize).min(img.width - 1);
            let x1 = (x0 + 1).min(img.width - 1);
            let tx = fx - x0 as f32;
            let a = img.at(x0, y0) + (img.at(x1, y0) - img.at(x0, y0)) * tx;
            let b = img.at(x0, y1) + (img.at(x1, y1) - img.at(x0, y1)) * tx;
            data.push(a + (b - a) * ty);
        }
    }
    GrayImage {
        width: w,
        height: h,
        data,
    }
}

fn box_blur5(img: &GrayImage) -> GrayImage {
    let (w, h) = (img.width, img.height);
    let mut tmp = vec![0f32; w * h];
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for d in -2i64..=2 {
                s += img.at((x as i64 + d).clamp(0, w as i64 - 1) as usize, y);
            }
            tmp[y * w + x] = s / 5.0;
        }
    }
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for d in -2i64..=2 {
                s += tmp[(y as i64 + d).clamp(0, h as i64 - 1) as usize * w + x];
            }
            out[y * w + x] = s / 5.0;
        }
    }
    GrayImage {
        width: w,
        height: h,
        data: out,
    }
}

/// FAST-9: nine contiguous circle pixels all brighter than centre + t or all darker than
/// centre - t.
fn is_fast_corner(img: &GrayImage, x: usize, y: usize, t: f32) -> bool {
    let c = img.at(x, y);
    let ring: [f32; 16] = std::array::from_fn(|k| {
        img.at(
            (x as i32 + CIRCLE[k].0) as usize,
            (y as i32 + CIRCLE[k].1) as usize,
        )
    });
    for sign in [1.0f32, -1.0] {
        let mut run = 0;
        for k in 0..32 {
            if sign * (ring[k % 16] - c) > t {
                run += 1;
                if run >= 9 {
                    return true;
                }
            } else {
                run = 0;
            }
        }
    }
    false
}

fn harris(img: &GrayImage, x: usize, y: usize) -> f32 {
    let (mut a, mut b, mut c) = (0.0f32, 0.0f32, 0.0f32);
    for dy in -3i32..=3 {
        for dx in -3i32..=3 {
            let (px, py) = ((x as i32 + dx) as usize, (y as i32 + dy) as usize);
            let gx = img.at(px + 1, py) - img.at(px - 1, py);
            let gy = img.at(px, py + 1) - img.at(px, py - 1);
            a += gx * gx;
            b += gy * gy;
            c += gx * gy;
        }
    }
    a * b - c * c - 0.04 * (a + b) * (a + b)
}

fn orientation(img: &GrayImage, x: usize, y: usize) -> f32 {
    let (mut m01, mut m10) = (0.0f32, 0.0f32);
    let r2 = PATCH_RADIUS * PATCH_RADIUS;
    for dy in -PATCH_RADIUS..=PATCH_RADIUS {
        for dx in -PATCH_RADIUS..=PATCH_RADIUS {
            if dx * dx + dy * dy > r2 {
                continue;
            }
            let v = img.at((x as i32 + dx) as usize, (y as i32 + dy) as usize);
            m10 += dx as f32 * v;
            m01 += dy as f32 * v;
        }
    }
    m01.atan2(m10)
}

fn describe(smooth: &GrayImage, x: usize, y: usize, angle: f32) -> [u8; DESCRIPTOR_BITS / 8] {
    let (s, c) = angle.sin_cos();
    let mut d = [0u8; DESCRIPTOR_BITS / 8];
    let sample = |p: (f32, f32)| {
        let rx = (c * p.0 - s * p.1).round() as i32;
        let ry = (s * p.0 + c * p.1).round() as i32;
        smooth.at((x as i32 + rx) as usize, (y as i32 + ry) as usize)
    };
    for (k, [p, q]) in pattern().iter().enumerate() {
        if sample(*p) < sample(*q) {
            d[k / 8] |= 1 << (k % 8);
        }
    }
    d
}

/// Detects and describes ORB features of a grey image in [0, 1].
pub fn extract(img: &GrayImage, o: &OrbOptions) -> FeatureSet {
    // Candidates from every level: (harris, level, x, y) in level pixels.
    let mut levels = Vec::new();
    let mut cand: Vec<(f32, usize, usize, usize)> = Vec::new();
    for l in 0..o.levels {
        let scale = o.scale_factor.powi(l as i32);
        let (w, h) = (
            (img.width as f32 / scale).round() as usize,
            (img.height as f32 / scale).round() as usize,
        );
        if w < 2 * BORDER + 4 || h < 2 * BORDER + 4 {
            break;
        }
        let level = if l == 0 {
            img.clone()
        } else {
            resize(img, w, h)
        };
        for y in BORDER..h - BORDER {
            for x in BORDER..w - BORDER {
                if is_fast_corner(&level, x, y, o.fast_threshold) {
                    cand.push((harris(&level, x, y), l, x, y));
                }
            }
        }
        levels.push((scale, box_blur5(&level), level));
    }
    // Non-maximum suppression of 3 x 3 neighbours on the same level, by Harris response.
    let mut by_pos = std::collections::HashMap::new();
    for (i, c) in cand.iter().enumerate() {
        by_pos.insert((c.1, c.2, c.3), i);
    }
    let kept: Vec<&(f32, usize, usize, usize)> = cand
        .iter()
        .filter(|c| {
            (-1i64..=1).all(|dy| {
                (-1i64..=1).all(|dx| {
                    if dx == 0 && dy == 0 {
                        return true;
                    }
                    let key = (c.1, (c.2 as i64 + dx) as usize, (c.3 as i64 + dy) as usize);
                    by_pos.get(&key).is_none_or(|&j| {
                        cand[j].0 < c.0 || (cand[j].0 == c.0 && key > (c.1, c.2, c.3))
                    })
                })
            })
        })
        .collect();
    let mut kept: Vec<&(f32, usize, usize, usize)> = kept;
    kept.sort_by(|a, b| {
        b.0.total_cmp(&a.0)
            .then((a.1, a.3, a.2).cmp(&(b.1, b.3, b.2)))
    });
    let mut keypoints = Vec::with_capacity(kept.len());
    let mut desc = Vec::with_capacity(kept.len() * 32);
    for &&(resp, l, x, y) in &kept {
        let (scale, smooth, level) = &levels[l];
        let angle = orientation(level, x, y);
        keypoints.push(Keypoint {
            x: (x as f32 + 0.5) * scale,
            y: (y as f32 + 0.5) * scale,
            scale: 1.6 * scale,
            orientation: angle,
            response: resp,
        });
        desc.push(describe(smooth, x, y, angle));
    }
    let keep = select(&keypoints, img.width, img.height, o.max_features, o.grid);
    FeatureSet {
        keypoints: keep.iter().map(|&i| keypoints[i]).collect(),
        descriptor_len: DESCRIPTOR_BITS,
        float_descriptors: Vec::new(),
        binary_descriptors: keep.iter().flat_map(|&i| desc[i]).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::matching::{MatchOptions, match_binary};

    /// Random overlapping rectangles: plenty of corners.
    fn rectangles(w: usize, h: usize, seed: u64) -> GrayImage {
        let mut s = seed;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut data = vec![0.5f32; w * h];
        for _ in 0..(w * h / 400) {
            let (x0, y0) = ((r() * w as f32) as usize, (r() * h as f32) as usize);
            let (rw, rh) = (4 + (r() * 30.0) as usize, 4 + (r() * 30.0) as usize);
            let v = r();
            for y in y0..(y0 + rh).min(h) {
                for x in x0..(x0 + rw).min(w) {
                    data[y * w + x] = v;
                }
            }
        }
        GrayImage {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn orb_matches_survive_a_quarter_turn() {
        let img = rectangles(320, 240, 5);
        let (w, h) = (img.width, img.height);
        let mut rot = GrayImage {
            width: h,
            height: w,
            data: vec![0.0; w * h],
        };
        for y in 0..h {
            for x in 0..w {
                rot.data[x * h + (h - 1 - y)] = img.at(x, y);
            }
        }
        let o = OrbOptions::default();
        let a = extract(&img, &o);
        let b = extract(&rot, &o);
        assert!(a.len() > 200, "{}", a.len());
        let m = match_binary(
            &a,
            &b,
            &MatchOptions {
                max_distance: 64.0,
                ..Default::default()
            },
        );
        let good = m
            .iter()
            .filter(|(i, j)| {
                let (p, q) = (a.keypoints[*i as usize], b.keypoints[*j as usize]);
                (q.x - (h as f32 - p.y)).hypot(q.y - p.x) < 3.0
            })
            .count();
        eprintln!(
            "ORB: {} features, {} matches after a quarter turn, {good} correct",
            a.len(),
            m.len()
        );
        assert!(
            m.len() > 50 && good as f32 > 0.9 * m.len() as f32,
            "{good} of {}",
            m.len()
        );
    }
}
