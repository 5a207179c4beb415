//! The depth-map filter between the last PatchMatch pass and fusion: each pixel's depth becomes
//! the mean of the planes of its neighbours that agree with it, met on its own ray.
//!
//! A PatchMatch pixel's error is mostly its own: with a window step of 2, neighbouring pixels
//! sample disjoint grids of the window, and each ends its random search at a different point
//! of the cost's flat bottom. A mean over the neighbours' planes averages both out (on
//! uas-seed full+aoi=50 at medium the 3 x 3 neighbourhood takes a map's median error from
//! 1.18 to 0.71 cm), and planes, not depths, keep a slope unbiased. Agreement is judged against the map's own
//! noise, estimated from the data (the median of the local spread over the whole map), so a
//! depth edge keeps its two sides apart and a pixel that few neighbours agree with is dropped.

use crate::depth_map::DepthMap;
use crate::options::DepthFilterOptions;
use glam::Vec3;
use rayon::prelude::*;

/// What the filter did to one map.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct DepthFilterStats {
    pub pixels: usize,
    /// Pixels dropped: fewer than `min_agreeing` neighbours (itself included) agree.
    pub dropped: usize,
    /// The map's robust relative depth noise: 1.4826 x the median over the map of the local
    /// median absolute deviation of the neighbours' plane depths, over the depth. Fusion
    /// judges agreement against it. Over several maps, their median.
    pub relative_noise: f32,
}

/// The depth of neighbour `q`'s plane along pixel `k`'s ray (None where the plane is edge-on).
fn plane_depth(map: &DepthMap, rays: &[[f32; 2]], q: usize, k: usize) -> Option<f32> {
    let n = Vec3::from_array(map.normal[q]);
    let [uq, vq] = rays[q];
    let [u, v] = rays[k];
    let along = n.dot(Vec3::new(u, v, 1.0));
    let d = n.dot(Vec3::new(uq, vq, 1.0) * map.depth[q]) / along;
    (d.is_finite() && d > 0.0 && along.abs() > 1e-3).then_some(d)
}

/// The neighbours' plane depths on pixel `(x, y)`'s ray, written into `out`.
fn neighbour_depths(
    map: &DepthMap,
    rays: &[[f32; 2]],
    x: usize,
    y: usize,
    r: usize,
    out: &mut Vec<(f32, usize)>,
) {
    out.clear();
    let (w, h) = (map.width, map.height);
    let k = y * w + x;
    for qy in y.saturating_sub(r)..(y + r + 1).min(h) {
        for qx in x.saturating_sub(r)..(x + r + 1).min(w) {
            let q = qy * w + qx;
            if map.depth[q] > 0.0
                && let Some(d) = plane_depth(map, rays, q, k)
            {
                out.push((d, q));
            }
        }
    }
}

fn median(v: &mut [f32]) -> f32 {
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f32::total_cmp).1
}

/// 1.4826 x the median over the map of each pixel's median absolute deviation of its
/// neighbours' plane depths, relative to its depth (every `step`-th pixel, for speed).
fn relative_noise(map: &DepthMap, rays: &[[f32; 2]], r: usize, step: usize) -> f32 {
    let (w, h) = (map.width, map.height);
    let mut spreads: Vec<f32> = (0..h)
        .step_by(step)
        .collect::<Vec<_>>()
        .into_par_iter()
        .flat_map_iter(|y| {
            let mut nb = Vec::new();
            let mut dev = Vec::new();
            let mut out = Vec::new();
            for x in (y % step..w).step_by(step) {
                let k = y * w + x;
                if !(map.depth[k] > 0.0) {
                    continue;
                }
                neighbour_depths(map, rays, x, y, r, &mut nb);
                if nb.len() < 3 {
                    continue;
                }
                dev.clear();
                dev.extend(nb.iter().map(|(d, _)| *d));
                let m = median(&mut dev);
                dev.iter_mut().for_each(|d| *d = (*d - m).abs());
                out.push(median(&mut dev) / map.depth[k]);
            }
            out
        })
        .collect();
    if spreads.is_empty() {
        return 0.0;
    }
    1.4826 * median(&mut spreads)
}

/// The filtered map and what the filter did. A radius of 0 returns the map as it is.
pub fn filter(
    map: &DepthMap,
    rays: &[[f32; 2]],
    o: &DepthFilterOptions,
) -> (DepthMap, DepthFilterStats) {
    let pixels = map.valid_pixels();
    let noise = relative_noise(map, rays, o.radius_px.max(1), 3);
    if o.radius_px == 0 {
        return (
            map.clone(),
            DepthFilterStats {
                pixels,
                dropped: 0,
                relative_noise: noise,
            },
        );
    }
    let r = o.radius_px;
    // A noiseless map would agree on nothing but itself: a floor of a millionth of the depth.
    let tolerance = (o.max_deviations * noise).max(1e-6);
    let (w, h) = (map.width, map.height);
    let rows: Vec<Vec<(f32, [f32; 3])>> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut nb = Vec::new();
            (0..w)
                .map(|x| {
                    let k = y * w + x;
                    let d = map.depth[k];
                    if !(d > 0.0) {
                        return (0.0, map.normal[k]);
                    }
                    neighbour_depths(map, rays, x, y, r, &mut nb);
                    // Twice: about the pixel's own depth, then about the first mean, so a
                    // noisy pixel does not pull its neighbours' mean towards itself.
                    let mut centre = d;
                    let mut kept = 0;
                    let mut normal = Vec3::ZERO;
                    for _ in 0..2 {
                        let band = tolerance * centre;
                        let (mut sum, mut count, mut n_sum) = (0.0f32, 0usize, Vec3::ZERO);
                        for &(dq, q) in &nb {
                            if (dq - centre).abs() <= band {
                                sum += dq;
                                count += 1;
                                n_sum += Vec3::from_array(map.normal[q]);
                            }
                        }
                        if count == 0 {
                            break;
                        }
                        centre = sum / count as f32;
                        kept = count;
                        normal = n_sum;
                    }
                    if kept < o.min_agreeing {
                        return (0.0, map.normal[k]);
                    }
                    (
                        centre,
                        normal
                            .normalize_or(Vec3::from_array(map.normal[k]))
                            .to_array(),
                    )
                })
                .collect()
        })
        .collect();
    let mut out = map.clone();
    for (y, row) in rows.into_iter().enumerate() {
        for (x, (d, n)) in row.into_iter().enumerate() {
            out.depth[y * w + x] = d;
            out.normal[y * w + x] = n;
        }
    }
    let dropped = pixels - out.valid_pixels();
    (
        out,
        DepthFilterStats {
            pixels,
            dropped,
            relative_noise: noise,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 60;
    const H: usize = 40;
    const F: f32 = 100.0;

    fn rays() -> Vec<[f32; 2]> {
        (0..W * H)
            .map(|k| {
                let (x, y) = ((k % W) as f32 + 0.5, (k / W) as f32 + 0.5);
                [(x - W as f32 / 2.0) / F, (y - H as f32 / 2.0) / F]
            })
            .collect()
    }

    /// A deterministic noise in [-1, 1) per pixel, near normal (a sum of four uniforms).
    fn noise(k: usize) -> f32 {
        let mut z = (k as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let mut s = 0.0;
        for _ in 0..4 {
            z = (z ^ (z >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            s += (z >> 40) as f32 / (1u64 << 24) as f32 - 0.5;
        }
        s / 2.0
    }

    /// The plane `n . X = c` (camera frame, facing the camera) seen by every pixel, its depths
    /// scaled by `1 + sigma * noise`; the exact depths beside it.
    fn plane_map(n: Vec3, c: f32, sigma: f32, rays: &[[f32; 2]]) -> (DepthMap, Vec<f32>) {
        let mut m = DepthMap::empty(W, H);
        let mut truth = vec![0.0; W * H];
        for (k, [u, v]) in rays.iter().enumerate() {
            truth[k] = c / n.dot(Vec3::new(*u, *v, 1.0));
            m.depth[k] = truth[k] * (1.0 + sigma * noise(k));
            m.normal[k] = n.to_array();
            m.cost[k] = 0.1;
        }
        (m, truth)
    }

    fn rms_relative(m: &DepthMap, truth: &[f32]) -> f32 {
        let e: Vec<f32> = (0..m.depth.len())
            .filter(|&k| m.depth[k] > 0.0)
            .map(|k| (m.depth[k] - truth[k]) / truth[k])
            .collect();
        (e.iter().map(|x| x * x).sum::<f32>() / e.len() as f32).sqrt()
    }

    #[test]
    fn a_noisy_slanted_plane_comes_out_closer_and_its_noise_is_estimated() {
        let r = rays();
        let n = Vec3::new(0.3, -0.2, -1.0).normalize();
        let (m, truth) = plane_map(n, -10.0, 1e-3, &r);
        let before = rms_relative(&m, &truth);
        let (out, st) = filter(&m, &r, &DepthFilterOptions::default());
        let after = rms_relative(&out, &truth);
        assert!(after < 0.6 * before, "rms {before} -> {after}");
        // The neighbours' spread is the noise's (its rms is before, to a factor of the
        // MAD's small-sample bias).
        assert!(
            st.relative_noise > 0.5 * before && st.relative_noise < 1.5 * before,
            "estimated {} for {before}",
            st.relative_noise
        );
        assert!(st.dropped < W * H / 50, "{} dropped", st.dropped);
        // A plane, not a depth, is averaged: no bias on the slant.
        let mean: f32 = (0..W * H)
            .filter(|&k| out.depth[k] > 0.0)
            .map(|k| (out.depth[k] - truth[k]) / truth[k])
            .sum::<f32>()
            / out.valid_pixels() as f32;
        assert!(mean.abs() < 0.1 * before, "mean {mean}");
    }

    #[test]
    fn a_depth_edge_stays_sharp_and_a_lone_outlier_is_dropped() {
        let r = rays();
        let n = Vec3::new(0.0, 0.0, -1.0);
        let (mut m, mut truth) = plane_map(n, -10.0, 1e-3, &r);
        // The right half 2 m further away.
        for k in 0..W * H {
            if k % W >= W / 2 {
                m.depth[k] *= 1.2;
                truth[k] *= 1.2;
            }
        }
        let lone = 20 * W + 10;
        m.depth[lone] *= 1.05;
        let (out, _) = filter(&m, &r, &DepthFilterOptions::default());
        assert_eq!(out.depth[lone], 0.0, "the outlier is kept");
        for k in (0..W * H).filter(|&k| k != lone && out.depth[k] > 0.0) {
            let e = (out.depth[k] - truth[k]) / truth[k];
            assert!(e.abs() < 5e-3, "pixel {k} moved by {e} across the edge");
        }
        let off = DepthFilterOptions {
            radius_px: 0,
            ..Default::default()
        };
        assert_eq!(filter(&m, &r, &off).0, m);
    }
}
