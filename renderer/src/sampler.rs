//! Deterministic stratified sampling.
//!
//! Every random number is a hash of (seed, pixel, sample index, dimension): a pixel's samples
//! never depend on the order pixels are rendered in, so output is identical at any thread count.

/// SplitMix64 finaliser: a fast, well-mixed 64-bit hash.
#[inline(always)]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform number in [0, 1) from a hash of the given keys.
#[inline(always)]
pub fn hash_uniform(seed: u64, a: u64, b: u64, c: u64) -> f64 {
    let h = mix64(
        seed ^ mix64(
            a.wrapping_mul(0x9E37_79B9_7F4A_7C15)
                ^ mix64(b ^ mix64(c.wrapping_add(0x632B_E59B_D9B4_E019))),
        ),
    );
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Offset in [0, 1)^2 of sample `k` of `n` for pixel `(px, py)`: jittered strata on a
/// `gx x gy` grid with `gx = ceil(sqrt(n))`. A single sample sits at the centre (0.5, 0.5),
/// which is rendering without antialiasing.
#[inline]
pub fn stratified_offset(seed: u64, px: u32, py: u32, k: u32, n: u32) -> (f64, f64) {
    if n <= 1 {
        return (0.5, 0.5);
    }
    let gx = (n as f64).sqrt().ceil() as u32;
    let gy = n.div_ceil(gx);
    let (sx, sy) = (k % gx, k / gx);
    let pixel = ((py as u64) << 32) | px as u64;
    let jx = hash_uniform(seed, pixel, k as u64, 0);
    let jy = hash_uniform(seed, pixel, k as u64, 1);
    ((sx as f64 + jx) / gx as f64, (sy as f64 + jy) / gy as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_sample_per_stratum() {
        let n = 16;
        let mut seen = [false; 16];
        for k in 0..n {
            let (x, y) = stratified_offset(3, 10, 20, k, n);
            assert!((0.0..1.0).contains(&x) && (0.0..1.0).contains(&y));
            let cell = (y * 4.0) as usize * 4 + (x * 4.0) as usize;
            assert!(!seen[cell]);
            seen[cell] = true;
        }
    }

    #[test]
    fn depends_on_seed_and_pixel() {
        assert_ne!(
            stratified_offset(1, 0, 0, 0, 4),
            stratified_offset(2, 0, 0, 0, 4)
        );
        assert_ne!(
            stratified_offset(1, 0, 0, 0, 4),
            stratified_offset(1, 1, 0, 0, 4)
        );
        assert_eq!(
            stratified_offset(1, 5, 6, 2, 4),
            stratified_offset(1, 5, 6, 2, 4)
        );
    }
}
