//! Stage 7: the block into the world frame. A Sim3 from the model's camera centres to the
//! GNSS priors, by least median of squares (no threshold: whether the receiver errs by 2 cm or
//! 3 m is what the residuals tell), then, or else, from the control GCPs triangulated in the
//! model to their surveyed coordinates (Umeyama inside RANSAC): with GCPs, they define the
//! frame. Then the priors of the adjustment: GNSS
//! centres (the inliers) weighted by the larger of their stated sigma and the one their
//! residuals show, and control GCPs as points with their surveyed coordinates; without a world
//! frame, the gauge is held by two images.

use super::block::Block;
use super::gnss_accuracy::{self, GnssAccuracy};
use crate::bundle::{Observation, PositionPrior};
use crate::estimators::ransac::{RansacOptions, RansacReport, lo_ransac};
use crate::estimators::sim3::Sim3Estimator;
use crate::gnss_alignment;
use crate::settings::Settings;
use crate::triangulation::{View, triangulate_dlt};
use dataset::{GcpRole, Inputs};
use geometry::{DVec2, DVec3};
use std::collections::BTreeMap;

/// How the model reached the world frame: `gnss` (camera centres to the GNSS priors), `gcp`
/// (the control GCPs, triangulated, to their surveyed coordinates) or `gnss+gcp` (the first,
/// then the second), and how many pairs agreed.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Georegistration {
    pub source: String,
    pub pairs: usize,
    pub inliers: usize,
    /// The inlier bound (m): a pair farther apart under the Sim3 sets no prior.
    pub max_error_m: f64,
    /// With `gnss+gcp`: the control GCPs that agreed with the second Sim3.
    pub gcp_inliers: Option<usize>,
}

/// A GNSS fix of a registered image: problem image, position, stated sigma.
type Fix = (usize, DVec3, Option<[f64; 2]>);

/// A control GCP: surveyed coordinates and (problem image, clicked pixel) observations.
type ControlGcp = (DVec3, Vec<(usize, DVec2)>);

/// Registers `block` in the world frame and sets its priors; `None` when it stays in its own.
pub fn run(
    block: &mut Block,
    inputs: &Inputs,
    s: &Settings,
) -> Result<Option<Georegistration>, String> {
    let names = inputs.image_names();
    let by_name: BTreeMap<&str, &dataset::GnssPrior> =
        inputs.gnss.iter().map(|g| (g.image.as_str(), g)).collect();
    let with_priors: Vec<Fix> = block
        .images
        .iter()
        .filter_map(|i| {
            let g = by_name.get(names[*i].as_str())?;
            Some((block.index[i], g.xyz, g.stated_sigma_m()))
        })
        .collect();
    let control = if s.use_gcps {
        control_gcps(inputs, &block.index)
    } else {
        Vec::new()
    };
    let report = if with_priors.len() >= 3 {
        let control_sigma_m = vec![s.gcp_sigma_m; control.len()];
        let mut r = from_gnss(block, &with_priors, &control_sigma_m, s)?;
        // The GCPs define the frame: a consumer receiver's fixes put the block metres off, where
        // the clicks reproject so far from the surveyed points that the robust loss ignores them.
        if let Some(g) = from_control(block, &control, s) {
            r.source = "gnss+gcp".into();
            r.gcp_inliers = Some(g.inliers);
        }
        Some(r)
    } else {
        from_control(block, &control, s)
    };
    let p = &mut block.problem;
    if report.is_some() {
        add_control_points(block, &control, s.gcp_sigma_m, s.gcp_click_sigma_px);
    } else {
        // No world frame: hold the first pose and the scale.
        p.fixed_poses[0] = true;
        p.fixed_translation = Some((1.min(block.images.len() - 1), 0));
    }
    Ok(report)
}

fn ransac(
    pairs: &[(DVec3, DVec3)],
    max_error_m: f64,
    s: &Settings,
) -> RansacReport<geometry::Sim3> {
    lo_ransac::<Sim3Estimator>(
        pairs,
        &RansacOptions {
            max_error_px: max_error_m,
            seed: s.seed ^ 0x5133,
            ..Default::default()
        },
    )
}

fn from_gnss(
    block: &mut Block,
    fixes: &[Fix],
    control_sigma_m: &[f64],
    s: &Settings,
) -> Result<Georegistration, String> {
    let pairs: Vec<(DVec3, DVec3)> = fixes
        .iter()
        .map(|(a, c, _)| (block.problem.poses[*a].camera_center(), *c))
        .collect();
    let stated = gnss_accuracy::median_sigma(fixes.iter().filter_map(|f| f.2));
    let fit = gnss_alignment::align(
        &pairs,
        stated,
        s.georegistration_max_error_m,
        s.seed ^ 0x5133,
    )?;
    block.apply_sim3(&fit.world_from_model);
    let kept: Vec<&Fix> = fixes
        .iter()
        .zip(&fit.inliers)
        .filter(|(_, k)| **k)
        .map(|(f, _)| f)
        .collect();
    // The first pass weights each fix as its file states, else at the larger of
    // gnss_initial_sigma_m and the fit's robust scale; the final adjustment's passes then
    // re-estimate it from the adjusted residuals. The scale holds the unadjusted block's bend
    // too (0.9 m vertically on uas-seed standard at the fast preset, with exact GNSS), which
    // the later passes take out; but fixes 3 m off weighted at 5 cm bend the block onto their
    // noise in the first pass and make their residuals look small (uas-seed ci, no GCPs:
    // centres 11.9 cm against 4.6 cm without the fixes).
    let floor = gnss_accuracy::floor_m(s.gnss_min_sigma_m, control_sigma_m, kept.len());
    for (a, c, own) in &kept {
        let first = own.unwrap_or([s.gnss_initial_sigma_m.max(fit.scale_m); 2]);
        let sigma = gnss_accuracy::used(Some(first), None, floor);
        block.problem.position_priors.insert(
            *a,
            PositionPrior {
                centre: *c,
                sigma_m: gnss_accuracy::axes(sigma),
            },
        );
        if let Some(own) = own {
            block.stated_gnss_sigma.insert(*a, *own);
        }
    }
    block.gnss = Some(GnssAccuracy {
        stated_sigma_m: stated,
        estimated_sigma_m: Vec::new(),
        used_sigma_m: gnss_accuracy::median_sigma(kept.iter().map(|(a, ..)| {
            let s = block.problem.position_priors[a].sigma_m;
            [s.x, s.z]
        })),
        shift_m: None,
        priors: kept.len(),
        dropped: fixes.len() - kept.len(),
    });
    Ok(Georegistration {
        source: "gnss".into(),
        pairs: pairs.len(),
        inliers: kept.len(),
        max_error_m: fit.max_error_m,
        gcp_inliers: None,
    })
}

fn from_control(
    block: &mut Block,
    control: &[ControlGcp],
    s: &Settings,
) -> Option<Georegistration> {
    let p = &block.problem;
    let pairs: Vec<(DVec3, DVec3)> = control
        .iter()
        .filter_map(|(surveyed, mine)| {
            let views: Vec<View> = mine
                .iter()
                .map(|&(a, xy)| View {
                    camera: &p.cameras[0],
                    cam_from_world: &p.poses[a],
                    xy,
                })
                .collect();
            triangulate_dlt(&views).map(|x| (x, *surveyed))
        })
        .collect();
    if pairs.len() < 3 {
        return None;
    }
    let rep = ransac(&pairs, s.georegistration_max_error_m, s);
    let sim = rep.model.filter(|_| rep.num_inliers >= 3)?;
    block.apply_sim3(&sim);
    Some(Georegistration {
        source: "gcp".into(),
        pairs: pairs.len(),
        inliers: rep.num_inliers,
        max_error_m: s.georegistration_max_error_m,
        gcp_inliers: None,
    })
}

/// The control GCPs (surveyed coordinates) with their observations in the registered images
/// (`index`: image -> problem image), in the files' order; check points are never read.
fn control_gcps(inputs: &Inputs, index: &BTreeMap<usize, usize>) -> Vec<ControlGcp> {
    let by_name: BTreeMap<&str, usize> = inputs
        .images
        .iter()
        .enumerate()
        .map(|(i, im)| (im.name.as_str(), i))
        .collect();
    inputs
        .gcps
        .iter()
        .filter(|g| g.role == GcpRole::Control)
        .filter_map(|g| {
            let mine: Vec<(usize, DVec2)> = inputs
                .observations
                .iter()
                .filter(|o| o.label == g.label)
                .filter_map(|o| Some((*index.get(by_name.get(o.image.as_str())?)?, o.xy)))
                .collect();
            (!mine.is_empty()).then(|| (g.xyz, mine))
        })
        .collect()
}

/// Control GCPs as points with priors at their surveyed coordinates (sigma m), observed where
/// the dataset says they were clicked.
fn add_control_points(block: &mut Block, control: &[ControlGcp], sigma: f64, click_sigma_px: f64) {
    let p = &mut block.problem;
    for (surveyed, mine) in control {
        let pi = p.points.len();
        p.points.push(*surveyed);
        p.point_priors.insert(pi, (*surveyed, sigma));
        p.point_sigma_px.insert(pi, click_sigma_px);
        for &(a, xy) in mine {
            p.observations.push(Observation {
                image: a,
                point: pi,
                xy,
            });
        }
    }
}
