//! Stage 2: features per image (SIFT or ORB), in parallel; the images kept as 8-bit grey for
//! the track refinement when they fit in its budget.

use crate::features::FeatureSet;
use crate::features::sift::{Detection, extract_with_detection};
use crate::image::GrayImage;
use crate::settings::{FeatureKind, Settings};
use dataset::ImageFile;
use rayon::prelude::*;
use std::path::Path;

/// An image kept for the track refinement: width, height, 8-bit grey.
pub type KeptImage = (usize, usize, Vec<u8>);

pub struct Extracted {
    pub features: Vec<FeatureSet>,
    /// Per image, when the refinement keeps the images in memory.
    pub kept: Vec<Option<KeptImage>>,
}

#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ExtractionReport {
    pub features_mean: f64,
    /// SIFT: extrema per image admitted below the peak threshold to reach the target (before
    /// the count cap).
    pub weak_features_mean: f64,
    /// SIFT: images detected again on the upsampled first octave to reach the target.
    pub upsampled_images: usize,
    /// SIFT: the median over the images of their estimated noise ([0, 1] scale).
    pub noise_sigma_median: f64,
}

pub fn load_gray(p: &Path) -> Result<GrayImage, String> {
    let img = image::open(p)
        .map_err(|e| format!("cannot read {}: {e}", p.display()))?
        .into_rgb8();
    Ok(GrayImage::from_rgb8(&img))
}

/// The size an image of `width x height` is shrunk to so its longer side is at most
/// `max_side` (0: no bound), its aspect kept to the nearest pixel.
pub fn extraction_size(width: usize, height: usize, max_side: usize) -> (usize, usize) {
    let long = width.max(height);
    if max_side == 0 || long <= max_side {
        return (width, height);
    }
    let scale = max_side as f64 / long as f64;
    let side = |n: usize| ((n as f64 * scale).round() as usize).clamp(1, max_side);
    (side(width), side(height))
}

/// The image features are extracted from: halved `downsample` times, then shrunk to
/// `max_side` ([`extraction_size`]); with the factors that map its positions back to `g`'s.
pub fn extraction_image(
    mut g: GrayImage,
    downsample: u32,
    max_side: usize,
) -> (GrayImage, f32, f32) {
    // Halving maps x to x / 2 exactly (an odd last row or column is dropped).
    let f = (1u32 << downsample) as f32;
    for _ in 0..downsample {
        g = g.half();
    }
    let (w, h) = extraction_size(g.width, g.height, max_side);
    if (w, h) == (g.width, g.height) {
        return (g, f, f);
    }
    let (fx, fy) = (
        f * g.width as f32 / w as f32,
        f * g.height as f32 / h as f32,
    );
    (g.resized(w, h), fx, fy)
}

pub fn run(images: &[ImageFile], s: &Settings) -> Result<(Extracted, ExtractionReport), String> {
    // The track refinement reads the images again: from memory (8-bit grey, read while the
    // features are extracted) when they fit in its budget, else from disk, quantised the same
    // way, so the results do not depend on the budget.
    let bytes: u64 = images.iter().map(|i| i.width * i.height).sum();
    let keep_images = s.refine.enabled && bytes <= s.refine.keep_images_mib * 1024 * 1024;
    let (per_image, kept): (Vec<(FeatureSet, Detection)>, Vec<Option<KeptImage>>) = images
        .par_iter()
        .map(
            |im| -> Result<((FeatureSet, Detection), Option<KeptImage>), String> {
                let g = load_gray(&im.path)?;
                let kept = keep_images.then(|| (g.width, g.height, g.to_u8()));
                let (g, fx, fy) = extraction_image(g, s.downsample, s.max_image_size);
                let (mut f, d) = match s.features {
                    FeatureKind::Sift => extract_with_detection(&g, &s.sift),
                    FeatureKind::Orb => (
                        crate::features::orb::extract(&g, &s.orb),
                        Detection::default(),
                    ),
                };
                if (fx, fy) != (1.0, 1.0) {
                    f.scale_positions(fx, fy);
                }
                Ok(((f, d), kept))
            },
        )
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .unzip();
    let (features, detections): (Vec<FeatureSet>, Vec<Detection>) = per_image.into_iter().unzip();
    let n = features.len().max(1) as f64;
    let mut noise: Vec<f64> = detections.iter().map(|d| d.noise_sigma as f64).collect();
    noise.sort_by(f64::total_cmp);
    let report = ExtractionReport {
        features_mean: features.iter().map(|f| f.len()).sum::<usize>() as f64 / n,
        weak_features_mean: detections.iter().map(|d| d.weak).sum::<usize>() as f64 / n,
        upsampled_images: detections.iter().filter(|d| d.upsampled).count(),
        noise_sigma_median: noise.get(noise.len() / 2).copied().unwrap_or(0.0),
    };
    Ok((Extracted { features, kept }, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn images_are_shrunk_to_the_bound_on_their_longer_side_keeping_the_aspect() {
        assert_eq!(extraction_size(5456, 3632, 3200), (3200, 2130));
        assert_eq!(extraction_size(3632, 5456, 3200), (2130, 3200));
        assert_eq!(extraction_size(1364, 908, 3200), (1364, 908));
        assert_eq!(extraction_size(3200, 3200, 3200), (3200, 3200));
        assert_eq!(extraction_size(5456, 3632, 0), (5456, 3632));
        assert_eq!(extraction_size(10000, 3, 100), (100, 1));
    }

    /// A bright square's centre, found in the extraction image and mapped back with its
    /// factors, lands where it is in the input, halved and shrunk or not.
    #[test]
    fn positions_in_the_extraction_image_map_back_to_the_input() {
        let (w, h, cx, cy) = (1001usize, 603usize, 611.0f32, 222.0f32);
        let data = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32 + 0.5, (i / w) as f32 + 0.5);
                ((x - cx).abs() < 40.0 && (y - cy).abs() < 40.0) as u8 as f32
            })
            .collect();
        let g = GrayImage {
            width: w,
            height: h,
            data,
        };
        for (downsample, max_side) in [(0, 0), (1, 0), (0, 640), (1, 320), (2, 3200)] {
            let (e, fx, fy) = extraction_image(g.clone(), downsample, max_side);
            assert!(max_side == 0 || e.width.max(e.height) <= max_side);
            let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
            for (i, &v) in e.data.iter().enumerate() {
                sx += v * ((i % e.width) as f32 + 0.5);
                sy += v * ((i / e.width) as f32 + 0.5);
                s += v;
            }
            let (x, y) = (sx / s * fx, sy / s * fy);
            assert!(
                (x - cx).abs() < 0.05 && (y - cy).abs() < 0.05,
                "{downsample} {max_side}: {x} {y}"
            );
        }
    }
}
