//! Fusion of the depth maps into one cloud (COLMAP's `stereo_fusion`, made order-free).
//!
//! A pixel's point is kept where at least `min_views` maps agree on it: in depth, reprojection
//! and normal, its own map included. Each surface point is emitted by the `owners`
//! lowest-indexed images among those that agree on it (each at its own pixel: samplings on
//! offset grids), so every image is fused independently (in parallel, the same cloud at any
//! thread count) and one map plus its neighbours' is all that is held.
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
    /// The map's relative depth noise (`depth_filter`); 0 where unknown.
    pub relative_noise: f32,
}

/// Why pixels were or were not fused (counts over pixels with a depth; the per-neighbour
/// checks count each failed comparison).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FusionStats {
    pub pixels: usize,
    pub points: usize,
    /// Pixels `owners` lower-indexed agreeing images emit already.
    pub owned_elsewhere: usize,
    /// Pixels with fewer agreeing maps than `min_views`.
    pub too_few_views: usize,
    pub outside_neighbour: usize,
    pub depth_disagrees: usize,
    pub normal_disagrees: usize,
    pub reprojection_disagrees: usize,
}

impl FusionStats {
    pub fn add(&mut self, o: &FusionStats) {
        self.pixels += o.pixels;
        self.points += o.points;
        self.owned_elsewhere += o.owned_elsewhere;
        self.too_few_views += o.too_few_views;
        self.outside_neighbour += o.outside_neighbour;
        self.depth_disagrees += o.depth_disagrees;
        self.normal_disagrees += o.normal_disagrees;
        self.reprojection_disagrees += o.reprojection_disagrees;
    }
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
) -> (Vec<FusedPoint>, FusionStats) {
    let fi = frame(me.view);
    let fj: Vec<Frame> = neighbours.iter().map(|n| frame(n.view)).collect();
    let cos_max = (o.max_normal_error_deg as f64).to_radians().cos();
    // Two maps agree in depth within `max_depth_deviations` of their combined noise, and
    // never beyond `max_depth_error`.
    let tolerances: Vec<f64> = neighbours
        .iter()
        .map(|nb| {
            let sigma = (me.relative_noise as f64).hypot(nb.relative_noise as f64);
            if sigma > 0.0 {
                (o.max_depth_deviations as f64 * sigma).min(o.max_depth_error as f64)
            } else {
                o.max_depth_error as f64
            }
        })
        .collect();
    let (w, h) = (me.map.width, me.map.height);
    let rows: Vec<(Vec<FusedPoint>, FusionStats)> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut out = Vec::new();
            let mut st = FusionStats::default();
            for x in 0..w {
                let k = y * w + x;
                let d = me.map.depth[k] as f64;
                if !(d > 0.0) {
                    continue;
                }
                st.pixels += 1;
                let [u, v] = me.rays[k];
                let dir = fi.world_from_cam * DVec3::new(u as f64, v as f64, 1.0);
                let xw = fi.center + dir * d;
                let n_i = (fi.world_from_cam * DVec3::from(me.map.normal[k].map(|c| c as f64)))
                    .normalize();
                let (mut depth_sum, mut normal_sum, mut count) = (d, n_i, 1usize);
                let mut lower_owners = 0;
                for ((nb, f), &max_depth_error) in neighbours.iter().zip(&fj).zip(&tolerances) {
                    let pj = f.cam_from_world * xw + f.translation;
                    let Some(q) = (pj.z > 0.0)
                        .then(|| {
                            nb.view
                                .lens
                                .pixel((pj.x / pj.z) as f32, (pj.y / pj.z) as f32)
                        })
                        .flatten()
                        .filter(|(qx, qy)| *qx >= 0.0 && *qy >= 0.0)
                        .map(|(qx, qy)| (qx as usize, qy as usize))
                        .filter(|(ix, iy)| *ix < nb.map.width && *iy < nb.map.height)
                        .map(|(ix, iy)| iy * nb.map.width + ix)
                    else {
                        st.outside_neighbour += 1;
                        continue;
                    };
                    let dj = nb.map.depth[q] as f64;
                    if !(dj > 0.0) || ((pj.z - dj) / dj).abs() > max_depth_error {
                        st.depth_disagrees += 1;
                        continue;
                    }
                    let n_j = (f.world_from_cam * DVec3::from(nb.map.normal[q].map(|c| c as f64)))
                        .normalize();
                    if n_j.dot(n_i) < cos_max {
                        st.normal_disagrees += 1;
                        continue;
                    }
                    let [uj, vj] = nb.rays[q];
                    let yw =
                        f.center + f.world_from_cam * (DVec3::new(uj as f64, vj as f64, 1.0) * dj);
                    let back = fi.cam_from_world * yw + fi.translation;
                    if back.z <= 0.0 {
                        continue;
                    }
                    let Some((bx, by)) = me
                        .view
                        .lens
                        .pixel((back.x / back.z) as f32, (back.y / back.z) as f32)
                    else {
                        continue;
                    };
                    let (ex, ey) = (bx - (x as f32 + 0.5), by - (y as f32 + 0.5));
                    if (ex * ex + ey * ey).sqrt() > o.max_reprojection_error_px {
                        st.reprojection_disagrees += 1;
                        continue;
                    }
                    if nb.view.index < me.view.index {
                        lower_owners += 1;
                        if lower_owners >= o.owners {
                            break;
                        }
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
                if lower_owners >= o.owners {
                    st.owned_elsewhere += 1;
                    continue;
                }
                if count < o.min_views {
                    st.too_few_views += 1;
                    continue;
                }
                st.points += 1;
                let n = normal_sum.normalize();
                out.push(FusedPoint {
                    xyz: fi.center + dir * (depth_sum / count as f64),
                    normal: [n.x as f32, n.y as f32, n.z as f32],
                    color: rgb[k],
                });
            }
            (out, st)
        })
        .collect();
    let mut stats = FusionStats::default();
    let mut points = Vec::new();
    for (p, st) in rows {
        points.extend(p);
        stats.add(&st);
    }
    (points, stats)
}
