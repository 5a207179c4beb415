//! Stage 6: least-squares refinement of every mapped track's observations (`crate::refine`),
//! on the images kept in memory by the extraction, else read again from disk.

use super::extraction::{Extracted, load_gray};
use crate::image::GrayImage;
use crate::mapper::Model;
use crate::refine::{RefineReport, refine_tracks};
use crate::settings::Settings;
use dataset::ImageFile;

/// Refines the keypoints of `extracted` that the model's tracks use, in place.
pub fn run(
    extracted: &mut Extracted,
    model: &Model,
    images: &[ImageFile],
    s: &Settings,
) -> Result<Option<RefineReport>, String> {
    if !s.refine.enabled {
        return Ok(None);
    }
    let mut keypoints: Vec<Vec<crate::features::Keypoint>> = extracted
        .features
        .iter_mut()
        .map(|f| std::mem::take(&mut f.keypoints))
        .collect();
    let tracks: Vec<Vec<(usize, usize)>> = model.points.iter().map(|m| m.track.clone()).collect();
    let kept = &extracted.kept;
    let refined = refine_tracks(
        &mut keypoints,
        &tracks,
        &|i| match &kept[i] {
            Some((w, h, data)) => Ok(GrayImage::from_u8(*w, *h, data)),
            None => {
                let g = load_gray(&images[i].path)?;
                Ok(GrayImage::from_u8(g.width, g.height, &g.to_u8()))
            }
        },
        &s.refine,
    );
    for (f, k) in extracted.features.iter_mut().zip(keypoints) {
        f.keypoints = k;
    }
    refined.map(Some)
}
