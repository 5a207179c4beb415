//! Procedural textures standing in for the paper's photographs, made once per process.
//!
//! Each texel is a pure function of (definition, texel index), computed in parallel rows, so a
//! texture is byte-identical at any thread count. [`texture`] caches by the definition's
//! canonical JSON: the many renders of one suite share one copy (texels are behind an `Arc`).
//!
//! Colours are sRGB-encoded 8-bit, as a photograph's; the renderer decodes them to linear.

use crate::def::{TextureDef, TextureKind};
use crate::noise::{fbm, hash01, mix64, octaves_to_texel, value_noise};
use rayon::prelude::*;
use renderer::Texture;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// The texture of a definition, generated on first use and shared afterwards.
pub fn texture(def: &TextureDef) -> Texture {
    static CACHE: OnceLock<Mutex<HashMap<String, Arc<Vec<[u8; 3]>>>>> = OnceLock::new();
    let key = serde_json::to_string(def).expect("texture definition serialises");
    let (w, h) = (def.texels, def.texels_v.unwrap_or(def.texels));
    let cache = CACHE.get_or_init(Default::default);
    let cached = cache.lock().expect("texture cache").get(&key).cloned();
    let texels = match cached {
        Some(t) => t,
        None => {
            // Generated outside the lock: another thread may make the same one meanwhile,
            // which costs time but not correctness (both are identical).
            let t = Arc::new(generate(def));
            cache
                .lock()
                .expect("texture cache")
                .entry(key)
                .or_insert(t)
                .clone()
        }
    };
    Texture::new(w, h, texels, def.filter, def.wrap)
}

/// The texels of a definition, row-major from the top row.
pub fn generate(def: &TextureDef) -> Vec<[u8; 3]> {
    let (w, h) = (def.texels, def.texels_v.unwrap_or(def.texels));
    let seed = mix64(def.seed ^ kind_salt(def.kind));
    let mut out = vec![[0u8; 3]; (w * h) as usize];
    out.par_chunks_mut(w as usize)
        .enumerate()
        .for_each(|(j, row)| {
            for (i, px) in row.iter_mut().enumerate() {
                // Texel centre in texture coordinates, v up.
                let u = (i as f64 + 0.5) / w as f64;
                let v = 1.0 - (j as f64 + 0.5) / h as f64;
                let c = match def.kind {
                    TextureKind::Aerial => aerial(def, seed, u, v, i as i64, j as i64),
                    TextureKind::Grass => grass(def, seed, u, v, i as i64, j as i64),
                    TextureKind::Rock => rock(def, seed, u, v, i as i64, j as i64),
                    TextureKind::Facade => facade(def, seed, u, v, w, h, i as i64, j as i64),
                    TextureKind::Asphalt => asphalt(def, seed, u, v, w, h, i as i64, j as i64),
                    TextureKind::Speckle => speckle(def, seed, u, v),
                };
                *px = c.map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u8);
            }
        });
    out
}

fn kind_salt(kind: TextureKind) -> u64 {
    match kind {
        TextureKind::Aerial => 0xae,
        TextureKind::Grass => 0x62,
        TextureKind::Rock => 0x70,
        TextureKind::Facade => 0xfa,
        TextureKind::Asphalt => 0xa5,
        TextureKind::Speckle => 0x5e,
    }
}

/// The coarsest noise octave's cycles per texture side a kind gets when its definition states
/// none (for a facade: texels per metre of wall); asphalt has no such scale.
pub fn default_base_cycles(kind: TextureKind) -> Option<f64> {
    match kind {
        TextureKind::Aerial => Some(6.0),
        TextureKind::Grass => Some(8.0),
        TextureKind::Rock => Some(4.0),
        TextureKind::Facade => Some(50.0),
        TextureKind::Asphalt => None,
        TextureKind::Speckle => Some(16.0),
    }
}

/// The definition's base cycles, else its kind's default.
fn base_cycles(def: &TextureDef) -> f64 {
    def.base_cycles
        .or(default_base_cycles(def.kind))
        .expect("every kind that reads base_cycles has a default")
}

/// The octave count for `base` cycles, shortened by the definition's `detail`.
fn octaves(def: &TextureDef, base: f64, texels: u32) -> u32 {
    let full = octaves_to_texel(base, texels);
    ((full as f64 * def.detail).round() as u32).max(1)
}

fn lerp3(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t)
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Deviation from `mean` scaled by the contrast.
fn contrast(def: &TextureDef, c: [f64; 3], mean: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|k| mean[k] + (c[k] - mean[k]) * def.contrast)
}

fn rgb(r: u8, g: u8, b: u8) -> [f64; 3] {
    [r as f64 / 255.0, g as f64 / 255.0, b as f64 / 255.0]
}

/// Land cover from a coarse field (meadow, dry grass, soil, shrub patches, a few paths), with
/// brightness detail at every finer scale down to the texel.
fn aerial(def: &TextureDef, seed: u64, u: f64, v: f64, i: i64, j: i64) -> [f64; 3] {
    let base = base_cycles(def);
    let n = octaves(def, base, def.texels);
    let cover = fbm(seed, u, v, base, 5.min(n), 0.55, false);
    let moisture = fbm(seed ^ 1, u, v, base * 1.7, 4.min(n), 0.5, false);
    let meadow = rgb(96, 118, 60);
    let dry = rgb(160, 148, 98);
    let soil = rgb(128, 100, 74);
    let shrub = rgb(46, 64, 34);
    let mut c = lerp3(meadow, dry, smoothstep(-0.15, 0.25, moisture));
    c = lerp3(c, soil, smoothstep(0.25, 0.45, cover));
    c = lerp3(c, shrub, smoothstep(-0.3, -0.5, cover));
    // Paths: narrow bands along a level set of a separate low-frequency field.
    let path = value_noise(seed ^ 2, u * base * 0.8, v * base * 0.8, None);
    c = lerp3(
        c,
        rgb(182, 168, 140),
        1.0 - smoothstep(0.0, 0.025, path.abs()),
    );
    let detail_base = base * 8.0;
    let d = if n > 3 {
        fbm(
            seed ^ 3,
            u,
            v,
            detail_base,
            octaves(def, detail_base, def.texels),
            0.62,
            false,
        )
    } else {
        0.0
    };
    let speck = if def.detail >= 1.0 {
        hash01(seed ^ 4, i, j) - 0.5
    } else {
        0.0
    };
    // Aerial photographs have strong local contrast (plants, stones, their shadows).
    let b = 1.0 + 1.1 * d + 0.3 * speck;
    let c = c.map(|x| x * b);
    contrast(def, c, rgb(118, 116, 76))
}

/// Seamless grass: fine periodic noise, greener and darker in clumps, with short bright blades.
fn grass(def: &TextureDef, seed: u64, u: f64, v: f64, i: i64, j: i64) -> [f64; 3] {
    let base = base_cycles(def);
    let n = octaves(def, base, def.texels);
    let clump = fbm(seed, u, v, base, 3.min(n), 0.5, true);
    let fine = fbm(
        seed ^ 5,
        u,
        v,
        base * 8.0,
        octaves(def, base * 8.0, def.texels),
        0.7,
        true,
    );
    // Blades: noise stretched along a direction that turns slowly over the tile.
    let blades = fbm(seed ^ 6, u, v * 0.25 + 0.0, base * 16.0, 3, 0.5, true);
    let mut c = lerp3(rgb(70, 104, 40), rgb(128, 150, 66), 0.5 + 0.5 * clump);
    let b = 1.0 + 0.4 * fine + 0.25 * blades;
    c = c.map(|x| x * b);
    let _ = (i, j);
    contrast(def, c, rgb(98, 126, 52))
}

/// Seamless rock: ridged periodic noise (cracks dark), grey-brown grains.
fn rock(def: &TextureDef, seed: u64, u: f64, v: f64, i: i64, j: i64) -> [f64; 3] {
    let base = base_cycles(def);
    let n = octaves(def, base, def.texels);
    let grain = fbm(seed, u, v, base, n, 0.6, true);
    let ridge = 1.0 - fbm(seed ^ 7, u, v, base * 2.0, 4.min(n), 0.5, true).abs() * 3.0;
    let crack = smoothstep(0.75, 1.0, ridge);
    let tint = fbm(seed ^ 8, u, v, base, 2.min(n), 0.5, true);
    let mut c = lerp3(rgb(120, 112, 104), rgb(150, 128, 100), 0.5 + 0.5 * tint);
    c = c.map(|x| x * (1.0 + 0.5 * grain) * (1.0 - 0.6 * crack));
    let _ = (i, j);
    contrast(def, c, rgb(130, 118, 102))
}

/// Brick courses with per-brick colour, mortar joints, and a grid of windows; u across the wall
/// and v up it, `w x h` texels.
#[allow(clippy::too_many_arguments)]
fn facade(def: &TextureDef, seed: u64, u: f64, v: f64, w: u32, h: u32, i: i64, j: i64) -> [f64; 3] {
    // Brick 0.25 m x 0.075 m with the texel density implied by base_cycles (texels per metre).
    let texels_per_m = base_cycles(def);
    let (x_m, y_m) = (u * w as f64 / texels_per_m, v * h as f64 / texels_per_m);
    let course = (y_m / 0.075).floor();
    let offset = if course as i64 % 2 == 0 { 0.0 } else { 0.125 };
    let brick = ((x_m + offset) / 0.25).floor();
    let (bx, by) = ((x_m + offset) / 0.25 - brick, y_m / 0.075 - course);
    let mortar = bx < 0.06 || by < 0.14;
    let r = hash01(seed, brick as i64, course as i64);
    let brick_c = lerp3(rgb(150, 70, 52), rgb(190, 120, 86), r);
    let grime = fbm(seed ^ 9, x_m / 20.0, y_m / 20.0, 2.0, 6, 0.6, false);
    let mut c = if mortar { rgb(180, 176, 168) } else { brick_c };
    // Windows: 1.2 m x 1.5 m on a 3 m x 3 m grid, 0.9 m above each floor.
    let (wx, wy) = (x_m.rem_euclid(3.0), y_m.rem_euclid(3.0));
    if (0.9..2.1).contains(&wx) && (0.9..2.4).contains(&wy) {
        let frame = wx < 0.97 || wx > 2.03 || wy < 0.97 || wy > 2.33 || (wx - 1.5).abs() < 0.03;
        let pane = hash01(
            seed ^ 10,
            (x_m / 3.0).floor() as i64,
            (y_m / 3.0).floor() as i64,
        );
        c = if frame {
            rgb(230, 230, 225)
        } else {
            lerp3(
                rgb(40, 52, 66),
                rgb(92, 110, 128),
                pane * 0.7 + 0.3 * (wy - 0.9) / 1.5,
            )
        };
    }
    let speck = hash01(seed ^ 11, i, j) - 0.5;
    let c = c.map(|x| x * (1.0 + 0.25 * grime + 0.08 * speck));
    contrast(def, c, rgb(160, 100, 80))
}

/// Asphalt (u across, v along): fine grey grain, tyre-worn bands, a dashed centre line.
#[allow(clippy::too_many_arguments)]
fn asphalt(
    def: &TextureDef,
    seed: u64,
    u: f64,
    v: f64,
    w: u32,
    h: u32,
    i: i64,
    j: i64,
) -> [f64; 3] {
    let aspect = h as f64 / w as f64;
    let grain = fbm(seed, u, v * aspect, 4.0, octaves(def, 4.0, w), 0.65, false);
    let patches = fbm(seed ^ 12, u, v * aspect, 1.0, 3, 0.5, false);
    let wear = 1.0
        - 0.12 * (-((u - 0.3).powi(2)) / 0.004).exp()
        - 0.12 * (-((u - 0.7).powi(2)) / 0.004).exp();
    let g = 0.33 * (1.0 + 0.35 * grain + 0.3 * patches) * wear;
    let mut c = [g, g, g * 1.02];
    let dash = (v * aspect * 2.0).rem_euclid(1.0) < 0.5;
    if (u - 0.5).abs() < 0.02 && dash {
        c = rgb(235, 232, 220);
    }
    if (u - 0.04).abs() < 0.012 || (u - 0.96).abs() < 0.012 {
        c = rgb(225, 222, 210);
    }
    let speck = hash01(seed ^ 13, i, j) - 0.5;
    let c = c.map(|x| x * (1.0 + 0.15 * speck));
    contrast(def, c, [0.33; 3])
}

/// Multi-coloured blobs at several scales (a turntable mat or calibration speckle).
fn speckle(def: &TextureDef, seed: u64, u: f64, v: f64) -> [f64; 3] {
    let base = base_cycles(def);
    let n = octaves(def, base, def.texels);
    let a = fbm(seed, u, v, base, n, 0.65, false);
    let b = fbm(seed ^ 14, u, v, base, n, 0.65, false);
    let c = fbm(seed ^ 15, u, v, base, n, 0.65, false);
    let c = [0.5 + 1.2 * a, 0.5 + 1.2 * b, 0.5 + 1.2 * c];
    contrast(def, c, [0.5; 3])
}

#[cfg(test)]
mod tests {
    use super::*;
    use renderer::{TextureFilter, TextureWrap};

    fn def(kind: TextureKind, texels: u32) -> TextureDef {
        TextureDef {
            kind,
            texels,
            texels_v: None,
            contrast: 1.0,
            base_cycles: None,
            detail: 1.0,
            seed: 3,
            filter: TextureFilter::Bilinear,
            wrap: TextureWrap::Repeat,
        }
    }

    fn std_dev(t: &[[u8; 3]]) -> f64 {
        let g: Vec<f64> = t
            .iter()
            .map(|c| (c[0] as f64 + c[1] as f64 + c[2] as f64) / 3.0)
            .collect();
        let m = g.iter().sum::<f64>() / g.len() as f64;
        (g.iter().map(|x| (x - m).powi(2)).sum::<f64>() / g.len() as f64).sqrt()
    }

    #[test]
    fn tiles_are_seamless() {
        for kind in [TextureKind::Grass, TextureKind::Rock] {
            let n = 128;
            let t = generate(&def(kind, n));
            let n = n as usize;
            // The jump across the wrap seam is no bigger than between neighbours inside.
            let (mut seam, mut inside) = (0.0, 0.0);
            for j in 0..n {
                let a = t[j * n + n - 1];
                let b = t[j * n];
                let c = t[j * n + n / 2];
                let d = t[j * n + n / 2 + 1];
                seam += (0..3)
                    .map(|k| (a[k] as f64 - b[k] as f64).abs())
                    .sum::<f64>();
                inside += (0..3)
                    .map(|k| (c[k] as f64 - d[k] as f64).abs())
                    .sum::<f64>();
            }
            assert!(
                seam < 1.6 * inside + 50.0,
                "{kind:?}: seam {seam} inside {inside}"
            );
        }
    }

    #[test]
    fn contrast_and_detail_control_texture() {
        let full = generate(&def(TextureKind::Aerial, 256));
        let mut low = def(TextureKind::Aerial, 256);
        low.contrast = 0.1;
        let low = generate(&low);
        assert!(std_dev(&low) < 0.2 * std_dev(&full));
        assert_eq!(
            full,
            generate(&def(TextureKind::Aerial, 256)),
            "deterministic"
        );
        let mut other = def(TextureKind::Aerial, 256);
        other.seed = 4;
        assert_ne!(full, generate(&other));
    }

    #[test]
    fn cache_returns_the_same_texels() {
        let d = def(TextureKind::Speckle, 64);
        let a = texture(&d);
        let b = texture(&d);
        assert!(Arc::ptr_eq(&a.texels, &b.texels));
        assert_eq!(*a.texels, generate(&d));
    }
}
