//! Stage 9: the adjusted block as a COLMAP text model (points from the features only, not the
//! GCPs; each point's error its mean reprojection error).

use super::block::Block;
use crate::features::FeatureSet;
use geometry::{DVec2, Image, ImageId, Point2D, Point3D, Point3DId, Reconstruction, TrackElement};
use std::collections::BTreeMap;
use std::path::Path;

pub fn to_reconstruction(
    block: &Block,
    features: &[FeatureSet],
    names: &[String],
) -> Reconstruction {
    let p = &block.problem;
    let mut rec = Reconstruction::default();
    for c in &p.cameras {
        rec.cameras.insert(c.id, c.clone());
    }
    let mut points2d: BTreeMap<usize, Vec<Point2D>> = BTreeMap::new();
    for (pi, m) in block.points.iter().enumerate() {
        let mut track = Vec::new();
        let mut error_sum = 0.0;
        for &(i, k) in &m.track {
            let kp = &features[i].keypoints[k];
            let list = points2d.entry(i).or_default();
            track.push(TrackElement {
                image_id: ImageId(i as u32 + 1),
                point2d_idx: list.len() as u32,
            });
            let xy = DVec2::new(kp.x as f64, kp.y as f64);
            let a = block.index[&i];
            error_sum += p.cameras[p.pose_camera[a]]
                .img_from_cam(p.poses[a].transform_point(p.points[pi]))
                .map_or(0.0, |q| (q - xy).length());
            list.push(Point2D {
                xy,
                point3d_id: Some(Point3DId(pi as u64 + 1)),
            });
        }
        let error = error_sum / m.track.len().max(1) as f64;
        rec.points3d.insert(
            Point3DId(pi as u64 + 1),
            Point3D {
                xyz: p.points[pi],
                color: [128; 3],
                error,
                track,
            },
        );
    }
    for (a, i) in block.images.iter().enumerate() {
        let id = ImageId(*i as u32 + 1);
        rec.images.insert(
            id,
            Image {
                id,
                camera_id: p.cameras[p.pose_camera[a]].id,
                name: names[*i].clone(),
                cam_from_world: p.poses[a],
                points2d: points2d.remove(i).unwrap_or_default(),
            },
        );
    }
    rec
}

pub fn run(
    block: &Block,
    features: &[FeatureSet],
    names: &[String],
    out: &Path,
) -> Result<(), String> {
    to_reconstruction(block, features, names)
        .write_text(out)
        .map_err(|e| format!("cannot write the model into {}: {e}", out.display()))
}
