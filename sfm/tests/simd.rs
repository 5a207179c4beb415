//! The AVX2 builds of the vectorised loops give the bits of the baseline builds (`sfm::simd`):
//! SIFT features of a textured image, extracted both ways. Its own test binary, because the
//! switch holds for the whole process. (On a CPU without AVX2 both runs take the baseline
//! build; the x86-64 machines this suite runs on have it.)

use sfm::features::sift::{SiftOptions, extract};
use sfm::image::GrayImage;

/// Smooth random texture with fine detail: blobs of several sizes on a gradient.
fn texture(w: usize, h: usize) -> GrayImage {
    let mut s = 5u64;
    let blobs: Vec<(f32, f32, f32, f32)> = (0..300)
        .map(|_| {
            let mut r = || sfm::bundle::lcg(&mut s) as f32;
            (r() * w as f32, r() * h as f32, 1.5 + 6.0 * r(), r() - 0.5)
        })
        .collect();
    let mut data = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let (fx, fy) = (x as f32 + 0.5, y as f32 + 0.5);
            let v: f32 = blobs
                .iter()
                .map(|&(bx, by, sg, a)| {
                    a * (-((fx - bx).powi(2) + (fy - by).powi(2)) / (2.0 * sg * sg)).exp()
                })
                .sum();
            data.push((0.3 + 0.2 * fx / w as f32 + 0.4 * v).clamp(0.0, 1.0));
        }
    }
    GrayImage {
        width: w,
        height: h,
        data,
    }
}

#[test]
fn avx2_and_baseline_builds_extract_the_same_bits() {
    let img = texture(320, 240);
    let o = SiftOptions::default();
    let fast = extract(&img, &o);
    sfm::simd::set_baseline_only(true);
    let baseline = extract(&img, &o);
    sfm::simd::set_baseline_only(false);
    assert!(
        fast.len() > 100,
        "{} features: too few to compare",
        fast.len()
    );
    assert_eq!(fast.len(), baseline.len());
    for (a, b) in fast.keypoints.iter().zip(&baseline.keypoints) {
        assert_eq!(
            [a.x, a.y, a.scale, a.orientation, a.response].map(f32::to_bits),
            [b.x, b.y, b.scale, b.orientation, b.response].map(f32::to_bits)
        );
    }
    let bits = |f: &sfm::features::FeatureSet| -> Vec<u32> {
        f.float_descriptors.iter().map(|v| v.to_bits()).collect()
    };
    assert!(bits(&fast) == bits(&baseline), "descriptors differ");
}
