//! Seeded procedural noise: integer hashing, value noise (optionally periodic, for seamless
//! tiles) and fractal sums. Pure functions of (seed, coordinates), so a texture is the same
//! whatever the thread count or the order texels are made in.

/// SplitMix64's finaliser: a bijective 64-bit mix with full avalanche.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A hash of a seed and a list of words (order matters), for deriving independent seeds:
/// `derive_seed(seed, &[image_index, STAGE])`.
pub fn derive_seed(seed: u64, words: &[u64]) -> u64 {
    let mut h = mix64(seed ^ 0x9e37_79b9_7f4a_7c15);
    for &w in words {
        h = mix64(h ^ w.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    }
    h
}

/// Uniform in [-1, 1) from a lattice point.
#[inline]
fn lattice(seed: u64, x: i64, y: i64) -> f64 {
    let h = mix64(seed ^ mix64((x as u64).wrapping_mul(0x632b_e59b_d9b4_e019) ^ (y as u64)));
    (h >> 11) as f64 * (2.0 / (1u64 << 53) as f64) - 1.0
}

#[inline]
fn fade(t: f64) -> f64 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// Value noise in [-1, 1] at `(x, y)` (lattice spacing 1) with a quintic fade. With
/// `period = Some(p)` the lattice wraps every `p` cells in both axes, so the noise tiles.
#[inline]
pub fn value_noise(seed: u64, x: f64, y: f64, period: Option<i64>) -> f64 {
    let (xf, yf) = (x.floor(), y.floor());
    let (tx, ty) = (fade(x - xf), fade(y - yf));
    let (mut x0, mut y0) = (xf as i64, yf as i64);
    let (mut x1, mut y1) = (x0 + 1, y0 + 1);
    if let Some(p) = period {
        x0 = x0.rem_euclid(p);
        y0 = y0.rem_euclid(p);
        x1 = x1.rem_euclid(p);
        y1 = y1.rem_euclid(p);
    }
    let a = lattice(seed, x0, y0);
    let b = lattice(seed, x1, y0);
    let c = lattice(seed, x0, y1);
    let d = lattice(seed, x1, y1);
    let top = a + (b - a) * tx;
    let bottom = c + (d - c) * tx;
    top + (bottom - top) * ty
}

/// Fractal sum of `octaves` value noises at frequencies `base * 2^k` with amplitudes `gain^k`,
/// normalised to [-1, 1]. `(u, v)` in texture units; with `periodic`, `base` must be an integer
/// and the sum tiles over the unit square.
pub fn fbm(seed: u64, u: f64, v: f64, base: f64, octaves: u32, gain: f64, periodic: bool) -> f64 {
    let (mut sum, mut norm, mut amp, mut freq) = (0.0, 0.0, 1.0, base);
    for k in 0..octaves {
        let period = periodic.then(|| freq.round() as i64);
        sum += amp
            * value_noise(
                seed.wrapping_add(k as u64 * 0x51_7cc1),
                u * freq,
                v * freq,
                period,
            );
        norm += amp;
        amp *= gain;
        freq *= 2.0;
    }
    if norm > 0.0 { sum / norm } else { 0.0 }
}

/// The number of octaves from `base` cycles per unit up to about two texels per cycle on a
/// texture of `texels` across.
pub fn octaves_to_texel(base: f64, texels: u32) -> u32 {
    ((texels as f64 / (2.0 * base)).log2().floor().max(0.0) as u32) + 1
}

/// Uniform in [0, 1) from (seed, i, j): per-texel speckle.
#[inline]
pub fn hash01(seed: u64, i: i64, j: i64) -> f64 {
    (lattice(seed, i, j) + 1.0) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_noise_is_bounded_and_continuous() {
        for k in 0..2000 {
            let x = k as f64 * 0.0137 - 7.0;
            let y = k as f64 * 0.0291 + 3.0;
            let n = value_noise(5, x, y, None);
            assert!((-1.0..=1.0).contains(&n));
            let m = value_noise(5, x + 1e-7, y, None);
            assert!((n - m).abs() < 1e-5, "continuous at {x} {y}");
        }
    }

    #[test]
    fn periodic_noise_tiles() {
        for k in 0..200 {
            let (u, v) = (k as f64 * 0.00731, k as f64 * 0.0047);
            let a = fbm(9, u, v, 4.0, 6, 0.5, true);
            let b = fbm(9, u + 1.0, v - 1.0, 4.0, 6, 0.5, true);
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn seeds_decorrelate() {
        let n = 4000;
        let (mut sab, mut saa) = (0.0, 0.0);
        for k in 0..n {
            let (x, y) = (k as f64 * 0.37, k as f64 * 0.11);
            let a = value_noise(1, x, y, None);
            let b = value_noise(2, x, y, None);
            sab += a * b;
            saa += a * a;
        }
        assert!((sab / saa).abs() < 0.1, "correlation {}", sab / saa);
        assert_ne!(derive_seed(1, &[2, 3]), derive_seed(1, &[3, 2]));
    }
}
