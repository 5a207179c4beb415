//! The block the last stages adjust: the mapped model as a bundle-adjustment [`Problem`]
//! (registered images in index order, the model's points, their observations from the
//! refined keypoints), with the model's tracks beside it so that a filter can drop both.

use crate::bundle::{Observation, Problem};
use crate::features::FeatureSet;
use crate::mapper::{MapPoint, Model};
use crate::settings::Settings;
use geometry::{Camera, CameraModel, DVec2, Sim3};
use std::collections::BTreeMap;

pub struct Block {
    pub problem: Problem,
    /// Image index (in the dataset's name order) of each problem image.
    pub images: Vec<usize>,
    /// Problem image of each registered image index.
    pub index: BTreeMap<usize, usize>,
    /// The model's points (`problem.points[..points.len()]`; GCP points follow them there).
    pub points: Vec<MapPoint>,
    /// The sigma (horizontal, vertical) priors/gnss.csv states for a problem image's fix.
    pub stated_gnss_sigma: BTreeMap<usize, [f64; 2]>,
    /// How the GNSS priors are weighted, once georegistered from them.
    pub gnss: Option<super::gnss_accuracy::GnssAccuracy>,
}

impl Block {
    pub fn new(model: Model, features: &[FeatureSet], s: &Settings) -> Result<Block, String> {
        let mut camera = model.camera.clone();
        if camera.model != CameraModel::from_name(&s.camera_model).unwrap_or(camera.model) {
            camera = widen_camera(&camera, &s.camera_model)?;
        }
        let images: Vec<usize> = model.poses.keys().copied().collect();
        let index: BTreeMap<usize, usize> =
            images.iter().enumerate().map(|(a, b)| (*b, a)).collect();
        let mut p = Problem {
            cameras: vec![camera],
            poses: images.iter().map(|i| model.poses[i]).collect(),
            pose_camera: vec![0; images.len()],
            points: model.points.iter().map(|m| m.xyz).collect(),
            fixed_poses: vec![false; images.len()],
            ..Default::default()
        };
        for (pi, m) in model.points.iter().enumerate() {
            for &(i, k) in &m.track {
                let kp = &features[i].keypoints[k];
                p.observations.push(Observation {
                    image: index[&i],
                    point: pi,
                    xy: DVec2::new(kp.x as f64, kp.y as f64),
                });
            }
        }
        Ok(Block {
            problem: p,
            images,
            index,
            points: model.points,
            stated_gnss_sigma: BTreeMap::new(),
            gnss: None,
        })
    }

    pub fn apply_sim3(&mut self, s: &Sim3) {
        let p = &mut self.problem;
        for pose in p.poses.iter_mut() {
            *pose = s.transform_pose(pose);
        }
        for x in p.points.iter_mut() {
            *x = s.transform_point(*x);
        }
    }
}

/// `c` as another model: the same focal length(s) and principal point, zero distortion (the
/// start of a self-calibration).
pub fn widen_camera(c: &Camera, model: &str) -> Result<Camera, String> {
    let m = CameraModel::from_name(model).ok_or_else(|| {
        format!(
            "unknown camera model `{model}` in the settings; use one of SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV"
        )
    })?;
    let (fx, fy) = c.focal();
    let pp = c.principal_point();
    let mut params = match m.param_names()[0] {
        "f" => vec![0.5 * (fx + fy)],
        _ => vec![fx, fy],
    };
    params.extend([pp.x, pp.y]);
    params.resize(m.num_params(), 0.0);
    Camera::new(c.id, m, c.width, c.height, params)
}
