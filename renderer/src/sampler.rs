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

/// Offset in [0, 1)^2 of sample `k` of `n` for pixel `(px, py)`: the first `n` points of the
/// two-dimensional Sobol sequence, Owen-scrambled per pixel by a hash of (seed, pixel) (Burley,
/// "Practical hash-based Owen scrambling", JCGT 2020). For `n` a power of two the points form a
/// (0, m, 2)-net: exactly one sample in every elementary interval of area 1/n (every cell of an
/// `a x b` grid with `a b = n`, so `4 x 4`, `16 x 1` and `1 x 16` at once), which estimates a
/// pixel's coverage by an edge far better than a jittered grid. A single sample sits at the
/// centre (0.5, 0.5), which is rendering without antialiasing.
#[inline]
pub fn stratified_offset(seed: u64, px: u32, py: u32, k: u32, n: u32) -> (f64, f64) {
    PixelSamples::new(seed, px, py).offset(k, n)
}

/// The sample pattern of one pixel (its scrambling hashed once), see [`stratified_offset`].
#[derive(Debug, Clone, Copy)]
pub struct PixelSamples {
    scramble: u64,
}

impl PixelSamples {
    #[inline]
    pub fn new(seed: u64, px: u32, py: u32) -> Self {
        PixelSamples {
            scramble: mix64(seed ^ mix64(((py as u64) << 32) | px as u64)),
        }
    }

    /// Offset in [0, 1)^2 of sample `k` of `n`.
    #[inline]
    pub fn offset(&self, k: u32, n: u32) -> (f64, f64) {
        if n <= 1 {
            return (0.5, 0.5);
        }
        let x = owen_scramble(k.reverse_bits(), self.scramble as u32);
        let y = owen_scramble(sobol_dimension_1(k), (self.scramble >> 32) as u32);
        let to_unit = |v: u32| (v as f64 + 0.5) * (1.0 / 4_294_967_296.0);
        (to_unit(x), to_unit(y))
    }
}

/// The second dimension of the Sobol sequence (primitive polynomial x + 1): direction numbers
/// `v_1 = 2^31`, `v_{j+1} = v_j ^ (v_j >> 1)`.
#[inline]
fn sobol_dimension_1(mut index: u32) -> u32 {
    let mut v = 1u32 << 31;
    let mut out = 0;
    while index != 0 {
        if index & 1 != 0 {
            out ^= v;
        }
        index >>= 1;
        v ^= v >> 1;
    }
    out
}

/// Nested uniform (Owen) scrambling of a 32-bit fixed-point value in [0, 1): each bit is
/// flipped by a hash of the bits above it. Preserves the net properties of the sequence.
#[inline]
fn owen_scramble(x: u32, seed: u32) -> u32 {
    let mut v = x.reverse_bits();
    // Laine–Karras style permutation: output bit i depends only on input bits <= i.
    v = v.wrapping_add(seed);
    v ^= v.wrapping_mul(0x6c50_b47c);
    v ^= v.wrapping_mul(0xb82f_1e52);
    v ^= v.wrapping_mul(0xc7af_e638);
    v ^= v.wrapping_mul(0x8d22_f6e6);
    v.reverse_bits()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_sample_in_every_elementary_interval() {
        for (seed, px, py) in [(3, 10, 20), (0, 0, 0), (99, 7, 1)] {
            for m in 1..=8u32 {
                let n = 1u32 << m;
                let pts: Vec<(f64, f64)> = (0..n)
                    .map(|k| stratified_offset(seed, px, py, k, n))
                    .collect();
                for &(x, y) in &pts {
                    assert!((0.0..1.0).contains(&x) && (0.0..1.0).contains(&y));
                }
                // Every a x b grid with a * b = n holds one point per cell.
                for a_log in 0..=m {
                    let (a, b) = (1usize << a_log, 1usize << (m - a_log));
                    let mut seen = vec![false; n as usize];
                    for &(x, y) in &pts {
                        let cell = (y * b as f64) as usize * a + (x * a as f64) as usize;
                        assert!(!seen[cell], "n {n}: two points in cell {cell} of {a} x {b}");
                        seen[cell] = true;
                    }
                }
            }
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
