//! Fusion of the depth maps into one cloud (COLMAP's `stereo_fusion`, made order-free).
//!
//! A pixel's point is kept where at least `min_views` maps agree on it: in depth, reprojection
//! and normal, its own map included. Each surface point is emitted once, by the lowest-indexed
//! image among those that agree on it, so every image is fused independently (in parallel,
//! the same cloud at any thread count) and one map plus its neighbours' is all that is held.
//! The point lies on the pixel's ray at the mean of the agreeing maps' depths, each map's depth
//! taken where the ray meets its local plane, so agreeing maps average out their noise without
//! smearing the point sideways.

use crate::depth_map::DepthMap;
use crate::options::FusionOptions;
use crate::view::ViewGeometry;
use glam::{DMat3, DVec3};
use rayon::prelude::*;

/// One image's map with what fusion needs of it.
pub struct FusionView<'a> {
    pub view: &'a ViewGeometry,
    pub map: &'a DepthMap,
    pub rays: &'a [[f32; 2]],
}

/// A fused point: position (world), unit normal (world), colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusedPoint {
    pub xyz: DVec3,
    pub normal: [f32; 3],
    pub color: [u8; 3],
}

struct Frame {
    world_from_cam: DMat3,
    cam_from_world: DMat3,
    center: DVec3,
    translation: DVec3,
}

fn frame(v: &ViewGeometry) -> Frame {
    let r = v.cam_from_world.rotation_matrix();
    Frame {
        world_from_cam: r.transpose(),
        cam_from_world: r,
        center: v.center(),
        translation: v.cam_from_world.translation,
    }
}

/// The points of reference `me` (its colours `rgb`), agreed on by its `neighbours`.
pub fn fuse_view(
    me: &FusionView,
    rgb: &[[u8; 3]],
    neighbours: &[FusionView],
    o: &FusionOptions,
) -> Vec<FusedPoint> {
    let fi = frame(me.view);
    let fj: Vec<Frame> = neighbours.iter().map(|n| frame(n.view)).collect();
    let cos_max = (o.max_normal_error_deg as f64).to_radians().cos();
    let (w, h) = (me.map.width, me.map.height);
    let rows: Vec<Vec<FusedPoint>> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut out = Vec::new();
            for x in 0..w {
                let k = y * w + x;
                let d = me.map.depth[k] as f64;
                if !(d > 0.0) {
                    continue;
                }
                let [u, v] = me.rays[k];
                let dir = fi.world_from_cam * DVec3::new(u as f64, v as f64, 1.0);
                let xw = fi.center + dir * d;
                let n_i = (fi.world_from_cam * DVec3::from(me.map.normal[k].map(|c| c as f64))).normalize();
                let (mut depth_sum, mut normal_sum, mut count) = (d, n_i, 1usize);
                let mut owned_lower = false;
                for (nb, f) in neighbours.iter().zip(&fj) {
                    let pj = f.cam_from_world * xw + f.translation;
                    if pj.z <= 0.0 {
                        continue;
                    }
                    let Some((qx, qy)) = nb.view.lens.pixel((pj.x / pj.z) as f32, (pj.y / pj.z) as f32) else {
                        continue;
                    };
                    if qx < 0.0 || qy < 0.0 {
                        continue;
                    }
                    let (ix, iy) = (qx as usize, qy as usize);
                    if ix >= nb.map.width || iy >= nb.map.height {
                        continue;
                    }
                    let q = iy * nb.map.width + ix;
                    let dj = nb.map.depth[q] as f64;
                    if !(dj > 0.0) || ((pj.z - dj) / dj).abs() > o.max_depth_error as f64 {
                        continue;
                    }
                    let n_j = (f.world_from_cam * DVec3::from(nb.map.normal[q].map(|c| c as f64))).normalize();
                    if n_j.dot(n_i) < cos_max {
                        continue;
                    }
                    let [uj, vj] = nb.rays[q];
                    let yw = f.center + f.world_from_cam * (DVec3::new(uj as f64, vj as f64, 1.0) * dj);
                    let back = fi.cam_from_world * yw + fi.translation;
                    if back.z <= 0.0 {
                        continue;
                    }
                    let Some((bx, by)) = me.view.lens.pixel((back.x / back.z) as f32, (back.y / back.z) as f32) else {
                        continue;
                    };
                    let (ex, ey) = (bx - (x as f32 + 0.5), by - (y as f32 + 0.5));
                    if (ex * ex + ey * ey).sqrt() > o.max_reprojection_error_px {
                        continue;
                    }
                    if nb.view.index < me.view.index {
                        owned_lower = true;
                        break;
                    }
                    // Where this pixel's ray meets the neighbour's local plane.
                    let denom = n_j.dot(dir);
                    if denom.abs() < 1e-6 {
                        continue;
                    }
                    depth_sum += n_j.dot(yw - fi.center) / denom;
                    normal_sum += n_j;
                    count += 1;
                }
                if owned_lower || count < o.min_views {
                    continue;
                }
                let n = normal_sum.normalize();
                out.push(FusedPoint {
                    xyz: fi.center + dir * (depth_sum / count as f64),
                    normal: [n.x as f32, n.y as f32, n.z as f32],
                    color: rgb[k],
                });
            }
            out
        })
        .collect();
    rows.into_iter().flatten().collect()
}
