//! The dense run: views from the sparse model, every image decoded once at the level, the
//! photometric and geometric PatchMatch passes over every image (images and maps on disk
//! between them), the depth filter, fusion, `dense.ply`.

use crate::depth_filter::{self, DepthFilterStats};
use crate::depth_map::DepthMap;
use crate::fusion::{self, FusionStats, FusionView};
use crate::lens::{self, Lens};
use crate::options::Options;
use crate::patch_match::{self, Problem, Source, SourceDepth};
use crate::selection::{self, Neighbourhood};
use crate::view::{LevelImage, ViewGeometry};
use geometry::{CameraId, ImageId, PointCloudWriter, Reconstruction};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What the dense run did: run.json's `dense` block.
#[derive(Debug, Clone, Serialize)]
pub struct DenseReport {
    pub level: String,
    pub downscale: u32,
    pub images: usize,
    /// Images with at least one source and a depth range (the others get no map).
    pub images_with_sources: usize,
    pub mean_sources: f64,
    /// Pixels with a depth after the geometric pass and the cost filter, over all pixels.
    pub valid_pixel_fraction: f64,
    pub points: usize,
    pub depth_filter: DepthFilterStats,
    pub fusion: FusionStats,
    /// Decoding the dataset's images and downscaling them to the level, once each.
    pub images_s: f64,
    pub photometric_s: f64,
    pub geometric_s: f64,
    pub depth_filter_s: f64,
    pub fusion_s: f64,
    pub total_s: f64,
}

/// A few recently used items, loaded on demand (images and maps are reused by neighbouring
/// references; memory stays a constant number of them).
struct Recent<T> {
    capacity: usize,
    items: Vec<(usize, std::sync::Arc<T>)>,
}

impl<T> Recent<T> {
    fn new(capacity: usize) -> Self {
        Recent {
            capacity: capacity.max(1),
            items: Vec::new(),
        }
    }

    fn get(
        &mut self,
        key: usize,
        load: impl FnOnce() -> Result<T, String>,
    ) -> Result<std::sync::Arc<T>, String> {
        if let Some(pos) = self.items.iter().position(|(k, _)| *k == key) {
            let item = self.items.remove(pos);
            self.items.push(item.clone());
            return Ok(item.1);
        }
        let v = std::sync::Arc::new(load()?);
        if self.items.len() >= self.capacity {
            self.items.remove(0);
        }
        self.items.push((key, v.clone()));
        Ok(v)
    }
}

struct Setup {
    views: Vec<ViewGeometry>,
    paths: Vec<PathBuf>,
    /// Ray tables per camera at the level, and per camera at each coarser scale of
    /// coarse-to-fine (`coarse_rays[camera][s]` at 1 / 2^(s + 1) of the level).
    rays: Vec<Vec<[f32; 2]>>,
    coarse_rays: Vec<Vec<Vec<[f32; 2]>>>,
    neighbourhoods: Vec<Neighbourhood>,
}

fn setup(dataset: &Path, model: &Reconstruction, o: &Options) -> Result<Setup, String> {
    let inputs = dataset::Inputs::read(dataset).map_err(|e| e.to_string())?;
    let by_name: BTreeMap<&str, &dataset::inputs::ImageFile> =
        inputs.images.iter().map(|i| (i.name.as_str(), i)).collect();
    let s = o.level.downscale() as f64;
    let mut camera_index: BTreeMap<CameraId, usize> = BTreeMap::new();
    let mut rays = Vec::new();
    let mut views = Vec::new();
    let mut paths = Vec::new();
    let ids: Vec<ImageId> = model.images.keys().copied().collect();
    for (index, id) in ids.iter().enumerate() {
        let img = &model.images[id];
        let Some(file) = by_name.get(img.name.as_str()) else {
            return Err(format!(
                "the model's image `{}` is not in {}/images: give the dataset the model was made from",
                img.name,
                dataset.display()
            ));
        };
        let cam = model.cameras.get(&img.camera_id).ok_or_else(|| {
            format!(
                "the model's image `{}` has camera {} which the model does not have",
                img.name, img.camera_id.0
            )
        })?;
        if (cam.width, cam.height) != (file.width, file.height) {
            return Err(format!(
                "{}: {} x {} px, but its camera in the model is {} x {}: give the model made from these images",
                file.path.display(),
                file.width,
                file.height,
                cam.width,
                cam.height
            ));
        }
        let (w, h) = (
            (cam.width as f64 / s) as u64,
            (cam.height as f64 / s) as u64,
        );
        let level_cam = cam.scaled(1.0 / s, w, h);
        let next = camera_index.len();
        let ci = *camera_index.entry(img.camera_id).or_insert_with(|| {
            rays.push(lens::ray_table(&level_cam));
            next
        });
        views.push(ViewGeometry {
            index,
            name: img.name.clone(),
            camera_index: ci,
            lens: Lens::new(&level_cam),
            camera: level_cam,
            cam_from_world: img.cam_from_world,
            width: w as usize,
            height: h as usize,
        });
        paths.push(file.path.clone());
    }
    let pm = &o.patch_match;
    let neighbourhoods = selection::neighbourhoods(
        model,
        &ids,
        pm.max_source_views,
        pm.min_triangulation_angle_deg,
        pm.depth_quantile,
        pm.depth_margin,
    );
    let mut coarse_rays = vec![Vec::new(); rays.len()];
    for v in &views {
        if coarse_rays[v.camera_index].is_empty() {
            let mut scale = v.clone();
            for _ in 0..pm.coarse_scales {
                scale = half_view(&scale);
                coarse_rays[v.camera_index].push(lens::ray_table(&scale.camera));
            }
        }
    }
    Ok(Setup {
        views,
        paths,
        rays,
        coarse_rays,
        neighbourhoods,
    })
}

/// The view at half its level's size (the coarse level of coarse-to-fine).
fn half_view(v: &ViewGeometry) -> ViewGeometry {
    let (w, h) = (v.width / 2, v.height / 2);
    let camera = v.camera.scaled(0.5, w as u64, h as u64);
    ViewGeometry {
        lens: Lens::new(&camera),
        camera,
        width: w,
        height: h,
        ..v.clone()
    }
}

/// The photometric map of view `i`: at the level, or solved at coarser scales first
/// (coarse-to-fine, each scale starting from the one below it).
fn photometric(
    st: &Setup,
    o: &Options,
    i: usize,
    me: &LevelImage,
    sources: &[(usize, std::sync::Arc<LevelImage>)],
    depth_range: (f32, f32),
) -> DepthMap {
    let view = &st.views[i];
    let seed = o.seed ^ (i as u64).wrapping_mul(0x2545_F491_4F6C_DD1D);
    let sources: Vec<(&ViewGeometry, &LevelImage)> = sources
        .iter()
        .map(|(j, img)| (&st.views[*j], &**img))
        .collect();
    let scale = Scale {
        view,
        image: me,
        rays: &st.rays[view.camera_index],
        sources: &sources,
    };
    let coarse_rays = &st.coarse_rays[view.camera_index];
    let (mut map, _) = solve_scale(&scale, coarse_rays, o, depth_range, seed);
    patch_match::drop_costly(&mut map, o.patch_match.filter_max_cost);
    map
}

/// One scale of coarse-to-fine: the reference, its rays and its sources at that size.
struct Scale<'a> {
    view: &'a ViewGeometry,
    image: &'a LevelImage,
    rays: &'a [[f32; 2]],
    sources: &'a [(&'a ViewGeometry, &'a LevelImage)],
}

/// The unfiltered map at `s`'s size and the iterations spent on it: solved from random
/// hypotheses where no coarser scale is left (`coarse_rays` is empty) or the image is too
/// small, else started from the map at half the size.
fn solve_scale(
    s: &Scale,
    coarse_rays: &[Vec<[f32; 2]>],
    o: &Options,
    depth_range: (f32, f32),
    seed: u64,
) -> (DepthMap, usize) {
    let pm = &o.patch_match;
    let problem = Problem {
        image: s.image,
        lens: s.view.lens,
        rays: s.rays,
        sources: s
            .sources
            .iter()
            .map(|(v, img)| Source::new(s.view, v, img, None))
            .collect(),
        depth_range,
        options: pm,
        seed,
    };
    let (half_rays, coarser_rays) = match coarse_rays.split_first() {
        Some(split) if s.view.width >= 32 && s.view.height >= 32 => split,
        _ => {
            let map = patch_match::estimate_unfiltered(&problem, None, pm.iterations, 0);
            return (map, pm.iterations);
        }
    };
    let half = half_view(s.view);
    let half_image = s.image.half();
    let half_sources: Vec<(ViewGeometry, LevelImage)> = s
        .sources
        .iter()
        .map(|(v, img)| (half_view(v), img.half()))
        .collect();
    let half_sources: Vec<(&ViewGeometry, &LevelImage)> =
        half_sources.iter().map(|(v, img)| (v, img)).collect();
    let coarse = Scale {
        view: &half,
        image: &half_image,
        rays: half_rays,
        sources: &half_sources,
    };
    let (start, done) = solve_scale(&coarse, coarser_rays, o, depth_range, seed);
    let init = patch_match::upsample(&start, half_rays, s.rays, s.view.width, s.view.height);
    let map = patch_match::estimate_unfiltered(&problem, Some(&init), pm.fine_iterations, done);
    (map, done + pm.fine_iterations)
}

fn map_path(work: &Path, index: usize, pass: &str) -> PathBuf {
    work.join(format!("{index:05}.{pass}.dmap"))
}

fn level_path(work: &Path, index: usize) -> PathBuf {
    work.join(format!("{index:05}.level.limg"))
}

/// Decodes every image once, in parallel, and writes it at the level into `work`: the passes
/// and the fusion read each image several times, and at full resolution a decode costs more
/// than a lowest-level map. The first image (by index) that cannot be read is the error.
fn decode_images(st: &Setup, o: &Options, work: &Path) -> Result<(), String> {
    use rayon::prelude::*;
    let s = o.level.downscale();
    let results: Vec<Result<(), String>> = (0..st.views.len())
        .into_par_iter()
        .map(|i| {
            let img = LevelImage::read(&st.paths[i], s)?;
            let path = level_path(work, i);
            img.write(&path)
                .map_err(|e| format!("cannot write {}: {e}", path.display()))
        })
        .collect();
    results.into_iter().collect()
}

/// One pass over every image: photometric (`geometric = false`) or geometric.
fn pass(st: &Setup, o: &Options, work: &Path, geometric: bool) -> Result<usize, String> {
    let pm = &o.patch_match;
    let mut images: Recent<LevelImage> = Recent::new(2 * pm.max_source_views + 2);
    let mut maps: Recent<DepthMap> = Recent::new(2 * pm.max_source_views + 2);
    let mut valid = 0;
    for (i, view) in st.views.iter().enumerate() {
        let nb = &st.neighbourhoods[i];
        let me = images.get(i, || LevelImage::load(&level_path(work, i)))?;
        let mut loaded = Vec::new();
        for &j in &nb.sources {
            let img = images.get(j, || LevelImage::load(&level_path(work, j)))?;
            let map = if geometric {
                Some(maps.get(j, || DepthMap::read(&map_path(work, j, "photometric")))?)
            } else {
                None
            };
            loaded.push((j, img, map));
        }
        let map = match nb.depth_range {
            Some((lo, hi)) if !loaded.is_empty() && !geometric => {
                let srcs: Vec<(usize, std::sync::Arc<LevelImage>)> =
                    loaded.iter().map(|(j, img, _)| (*j, img.clone())).collect();
                photometric(st, o, i, &me, &srcs, (lo as f32, hi as f32))
            }
            Some((lo, hi)) if !loaded.is_empty() => {
                let sources = loaded
                    .iter()
                    .map(|(j, img, map)| {
                        let depth = map.as_ref().map(|m| SourceDepth {
                            map: m,
                            rays: &st.rays[st.views[*j].camera_index],
                        });
                        Source::new(view, &st.views[*j], img, depth)
                    })
                    .collect();
                let problem = Problem {
                    image: &me,
                    lens: view.lens,
                    rays: &st.rays[view.camera_index],
                    sources,
                    depth_range: (lo as f32, hi as f32),
                    options: pm,
                    seed: o.seed ^ (i as u64).wrapping_mul(0x2545_F491_4F6C_DD1D),
                };
                let init = DepthMap::read(&map_path(work, i, "photometric"))?;
                patch_match::estimate(
                    &problem,
                    Some(&init),
                    pm.geometric_iterations,
                    pm.photometric_iterations(),
                )
            }
            _ => DepthMap::empty(view.width, view.height),
        };
        valid += map.valid_pixels();
        let name = if geometric {
            "geometric"
        } else {
            "photometric"
        };
        map.write(&map_path(work, i, name))
            .map_err(|e| format!("cannot write {}: {e}", map_path(work, i, name).display()))?;
    }
    Ok(valid)
}

/// The depth filter over every map of `pass_name`, written as the `filtered` maps; the
/// totals (the median of the maps' noise) and each map's relative noise.
fn filter_maps(
    st: &Setup,
    o: &Options,
    work: &Path,
    pass_name: &str,
) -> Result<(DepthFilterStats, Vec<f32>), String> {
    let mut stats = DepthFilterStats::default();
    let mut noise = Vec::with_capacity(st.views.len());
    for (i, view) in st.views.iter().enumerate() {
        let map = DepthMap::read(&map_path(work, i, pass_name))?;
        let (out, s) = depth_filter::filter(&map, &st.rays[view.camera_index], &o.depth_filter);
        let path = map_path(work, i, "filtered");
        out.write(&path)
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        stats.pixels += s.pixels;
        stats.dropped += s.dropped;
        noise.push(s.relative_noise);
    }
    let mut sorted: Vec<f32> = noise.iter().copied().filter(|n| *n > 0.0).collect();
    sorted.sort_by(f32::total_cmp);
    stats.relative_noise = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
    Ok((stats, noise))
}

/// Fuses every view's filtered map in turn and streams its points into `cloud`, so that
/// memory holds one view's points, never the cloud.
fn fuse(
    st: &Setup,
    o: &Options,
    work: &Path,
    pass_name: &str,
    noise: &[f32],
    cloud: &mut PointCloudWriter,
) -> Result<FusionStats, String> {
    let neighbours = selection::symmetric(&st.neighbourhoods);
    let capacity = neighbours.iter().map(Vec::len).max().unwrap_or(0) + 2;
    let mut maps: Recent<DepthMap> = Recent::new(2 * capacity);
    let mut stats = FusionStats::default();
    for (i, view) in st.views.iter().enumerate() {
        let me = maps.get(i, || DepthMap::read(&map_path(work, i, pass_name)))?;
        if me.valid_pixels() == 0 {
            continue;
        }
        let rgb = LevelImage::load(&level_path(work, i))?.rgb;
        let mut theirs = Vec::new();
        for &j in &neighbours[i] {
            theirs.push((
                j,
                maps.get(j, || DepthMap::read(&map_path(work, j, pass_name)))?,
            ));
        }
        let fv: Vec<FusionView> = theirs
            .iter()
            .map(|(j, m)| FusionView {
                view: &st.views[*j],
                map: m,
                rays: &st.rays[st.views[*j].camera_index],
                relative_noise: noise[*j],
            })
            .collect();
        let mine = FusionView {
            view,
            map: &me,
            rays: &st.rays[view.camera_index],
            relative_noise: noise[i],
        };
        let (p, s) = fusion::fuse_view(&mine, &rgb, &fv, &o.fusion);
        for q in &p {
            cloud
                .push(q.xyz.to_array(), q.normal, q.color)
                .map_err(|e| format!("cannot write {}: {e}", cloud.path().display()))?;
        }
        stats.add(&s);
    }
    Ok(stats)
}

/// Dense stereo on `dataset`'s images with the sparse `model`: writes `out_ply` (binary, world
/// frame of the model, normals and colours), the depth maps under `work` (a folder this run
/// may fill and empty).
pub fn run(
    dataset: &Path,
    model: &Reconstruction,
    out_ply: &Path,
    work: &Path,
    o: &Options,
) -> Result<DenseReport, String> {
    let start = Instant::now();
    o.patch_match.check()?;
    if o.fusion.owners == 0 || o.fusion.min_views == 0 {
        return Err("fusion.owners and fusion.min_views must be at least 1".into());
    }
    std::fs::create_dir_all(work).map_err(|e| format!("cannot create {}: {e}", work.display()))?;
    let st = setup(dataset, model, o)?;
    let t_images = Instant::now();
    decode_images(&st, o, work)?;
    let images_s = t_images.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let mut valid = pass(&st, o, work, false)?;
    let photometric_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let final_pass = if o.patch_match.geometric_iterations > 0 {
        valid = pass(&st, o, work, true)?;
        "geometric"
    } else {
        "photometric"
    };
    let geometric_s = t1.elapsed().as_secs_f64();
    let t_filter = Instant::now();
    let (filter_stats, noise) = filter_maps(&st, o, work, final_pass)?;
    let depth_filter_s = t_filter.elapsed().as_secs_f64();
    let t2 = Instant::now();
    let mut cloud = PointCloudWriter::create(out_ply)
        .map_err(|e| format!("cannot write {}: {e}", out_ply.display()))?;
    let fusion_stats = fuse(&st, o, work, "filtered", &noise, &mut cloud)?;
    let points = cloud
        .finish()
        .map_err(|e| format!("cannot write {}: {e}", out_ply.display()))?;
    let fusion_s = t2.elapsed().as_secs_f64();
    let pixels: usize = st.views.iter().map(|v| v.width * v.height).sum();
    let with = st
        .neighbourhoods
        .iter()
        .filter(|n| n.depth_range.is_some() && !n.sources.is_empty())
        .count();
    Ok(DenseReport {
        level: o.level.name().into(),
        downscale: o.level.downscale(),
        images: st.views.len(),
        images_with_sources: with,
        mean_sources: st
            .neighbourhoods
            .iter()
            .map(|n| n.sources.len())
            .sum::<usize>() as f64
            / st.views.len().max(1) as f64,
        valid_pixel_fraction: valid as f64 / pixels.max(1) as f64,
        points,
        depth_filter: filter_stats,
        fusion: fusion_stats,
        images_s,
        photometric_s,
        geometric_s,
        depth_filter_s,
        fusion_s,
        total_s: start.elapsed().as_secs_f64(),
    })
}
