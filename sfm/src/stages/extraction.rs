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
                let mut g = load_gray(&im.path)?;
                let kept = keep_images.then(|| (g.width, g.height, g.to_u8()));
                for _ in 0..s.downsample {
                    g = g.half();
                }
                let (mut f, d) = match s.features {
                    FeatureKind::Sift => extract_with_detection(&g, &s.sift),
                    FeatureKind::Orb => (
                        crate::features::orb::extract(&g, &s.orb),
                        Detection::default(),
                    ),
                };
                if s.downsample > 0 {
                    f.scale_positions((1u32 << s.downsample) as f32);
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
