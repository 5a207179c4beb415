//! Stage 7: the block into the world frame. A Sim3 from the model's camera centres to the
//! GNSS priors, else from the control GCPs triangulated in the model to their surveyed
//! coordinates; Umeyama inside RANSAC either way (a GNSS fix gone wrong gets no prior). Then
//! the priors of the adjustment: GNSS centres (the inliers) and control GCPs as points with
//! their surveyed coordinates; without a world frame, the gauge is held by two images.

use super::block::Block;
use crate::bundle::Observation;
use crate::estimators::ransac::{RansacOptions, RansacReport, lo_ransac};
use crate::estimators::sim3::Sim3Estimator;
use crate::settings::Settings;
use crate::triangulation::{View, triangulate_dlt};
use dataset::{GcpRole, Inputs};
use geometry::{DVec2, DVec3};
use std::collections::BTreeMap;

/// How the model reached the world frame: `gnss` (camera centres to the GNSS priors) or `gcp`
/// (the control GCPs, triangulated, to their surveyed coordinates), and how many pairs agreed.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Georegistration {
    pub source: String,
    pub pairs: usize,
    pub inliers: usize,
}

/// A control GCP: surveyed coordinates and (problem image, clicked pixel) observations.
type ControlGcp = (DVec3, Vec<(usize, DVec2)>);

/// Registers `block` in the world frame and sets its priors; `None` when it stays in its own.
pub fn run(
    block: &mut Block,
    inputs: &Inputs,
    s: &Settings,
) -> Result<Option<Georegistration>, String> {
    let names = inputs.image_names();
    let by_name: BTreeMap<&str, DVec3> = inputs
        .gnss
        .iter()
        .map(|g| (g.image.as_str(), g.xyz))
        .collect();
    let with_priors: Vec<(usize, DVec3)> = block
        .images
        .iter()
        .filter_map(|i| {
            by_name
                .get(names[*i].as_str())
                .map(|c| (block.index[i], *c))
        })
        .collect();
    let control = if s.use_gcps {
        control_gcps(inputs, &block.index)
    } else {
        Vec::new()
    };
    let report = if with_priors.len() >= 3 {
        Some(from_gnss(block, &with_priors, s)?)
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

fn ransac(pairs: &[(DVec3, DVec3)], s: &Settings) -> RansacReport<geometry::Sim3> {
    lo_ransac::<Sim3Estimator>(
        pairs,
        &RansacOptions {
            max_error_px: s.georegistration_max_error_m,
            seed: s.seed ^ 0x5133,
            ..Default::default()
        },
    )
}

fn from_gnss(
    block: &mut Block,
    with_priors: &[(usize, DVec3)],
    s: &Settings,
) -> Result<Georegistration, String> {
    let pairs: Vec<(DVec3, DVec3)> = with_priors
        .iter()
        .map(|(a, c)| (block.problem.poses[*a].camera_center(), *c))
        .collect();
    let rep = ransac(&pairs, s);
    let sim = rep.model.filter(|_| rep.num_inliers >= 3).ok_or_else(|| {
        format!(
            "the GNSS priors are degenerate (collinear or coincident) or fewer than 3 agree \
             with the model within georegistration_max_error_m = {} m",
            s.georegistration_max_error_m
        )
    })?;
    block.apply_sim3(&sim);
    for ((a, c), inlier) in with_priors.iter().zip(&rep.inliers) {
        if *inlier {
            block
                .problem
                .position_priors
                .insert(*a, (*c, s.gnss_sigma_m));
        }
    }
    Ok(Georegistration {
        source: "gnss".into(),
        pairs: pairs.len(),
        inliers: rep.num_inliers,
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
    let rep = ransac(&pairs, s);
    let sim = rep.model.filter(|_| rep.num_inliers >= 3)?;
    block.apply_sim3(&sim);
    Some(Georegistration {
        source: "gcp".into(),
        pairs: pairs.len(),
        inliers: rep.num_inliers,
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
