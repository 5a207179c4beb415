//! The AVX2 builds of the vectorised loops give the bits of the baseline builds (`sfm::simd`):
//! SIFT features of a textured image, extracted both ways, and patches aligned both ways by
//! the track refinement. Its own test binary, and one test, because the switch holds for the
//! whole process. (On a CPU without AVX2 both runs take the baseline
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
fn avx2_and_baseline_builds_extract_and_align_the_same_bits() {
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
    alignments_are_the_same_bits(&img);
}

/// Patches of `img` aligned to `img` shifted by a fraction of a pixel, with both builds: the
/// same fits to the bit, most of them found, one near the border so that its samples are
/// checked one by one.
fn alignments_are_the_same_bits(img: &GrayImage) {
    use sfm::features::Keypoint;
    use sfm::refine::{RefineOptions, Template};
    let shifted = GrayImage {
        width: img.width,
        height: img.height,
        data: (0..img.data.len())
            .map(|k| {
                let (x, y) = (k % img.width, k / img.width);
                let at = |x: usize, y: usize| {
                    img.data[y.min(img.height - 1) * img.width + x.min(img.width - 1)]
                };
                // Half a pixel right, a quarter down (bilinear).
                let (a, b, c, d) = (at(x, y), at(x + 1, y), at(x, y + 1), at(x + 1, y + 1));
                0.75 * (0.5 * a + 0.5 * b) + 0.25 * (0.5 * c + 0.5 * d)
            })
            .collect(),
    };
    let o = RefineOptions::default();
    let kp = |x: f32, y: f32| Keypoint {
        x,
        y,
        scale: 3.0,
        orientation: 0.3,
        response: 1.0,
    };
    let starts: Vec<(f32, f32)> = (0..6)
        .flat_map(|i| (0..4).map(move |j| (40.0 + 45.0 * i as f32, 40.0 + 50.0 * j as f32)))
        .chain([(17.5, 120.0)])
        .collect();
    let fits = || -> Vec<Option<[u64; 4]>> {
        starts
            .iter()
            .map(|&(x, y)| {
                let t = Template::new(img, &kp(x, y), &o)?;
                let f = t.align(&shifted, &kp(x - 0.3, y - 0.5), &o)?;
                Some([f.xy[0], f.xy[1], f.correlation, f.sigma_px].map(f64::to_bits))
            })
            .collect()
    };
    let fast = fits();
    sfm::simd::set_baseline_only(true);
    let baseline = fits();
    sfm::simd::set_baseline_only(false);
    let found = fast.iter().filter(|f| f.is_some()).count();
    assert!(
        found >= starts.len() / 2,
        "{found} of {} patches aligned",
        starts.len()
    );
    assert_eq!(fast, baseline, "the builds align differently");
}
