//! The `truth` reference row (`truth:ceiling`): what the metrics give for a method whose only
//! error is the renderer's feature noise. Its tie points are true surface points (from the
//! true depth maps), observed in every image whose depth map agrees they are visible, at their
//! true projection plus Gaussian noise of `sigma_px` per axis; its start is the true cameras.
//! The Rust pipeline's last stages then adjust it as they adjust a mapped model
//! (georegistration from the GNSS priors or control GCPs, the final adjustment with its
//! priors, filter and camera-model choice), and the scorer scores it like any row: the
//! GCP clicks, the GNSS fixes and the geometry of the block are as the methods have them.
//!
//! It reads `gt/`, so it is a reference, not a method: the leaderboard does not rank it and
//! shows every method's headline error as a multiple of it.

use crate::run::methods::METHODS_TOML;
use dataset::run_json::RunJson;
use evaluate::Truth;
use geometry::{Camera, DVec2, DVec3, Rigid3};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sfm::features::{FeatureSet, Keypoint};
use sfm::mapper::{MapPoint, Model};
use sfm::stages::{block::Block, export, final_adjustment, georegistration};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

/// One preset of `truth` (`bench/methods.toml`, `[truth.NAME]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CeilingPreset {
    /// Feature noise per axis (px).
    pub sigma_px: f64,
    /// Tie points are added (in a seeded random order) while an image of their track has
    /// fewer observations than this.
    pub observations_per_image: usize,
    /// The Rust pipeline preset whose final stages adjust the block (`sfm/settings.toml`).
    pub sparse: String,
}

impl CeilingPreset {
    pub fn load(name: &str) -> Result<CeilingPreset, String> {
        let t: toml::Table =
            toml::from_str(METHODS_TOML).map_err(|e| format!("bench/methods.toml: {e}"))?;
        let presets = t.get("truth").and_then(|v| v.as_table());
        let Some(v) = presets.and_then(|p| p.get(name)) else {
            let names: Vec<String> = presets
                .into_iter()
                .flat_map(|p| p.keys().cloned())
                .collect();
            return Err(format!(
                "no preset `{name}` for `truth` in bench/methods.toml; it has: {}",
                names.join(", ")
            ));
        };
        let p: CeilingPreset = v
            .clone()
            .try_into()
            .map_err(|e: toml::de::Error| format!("bench/methods.toml [truth.{name}]: {e}"))?;
        if !(p.sigma_px.is_finite() && p.sigma_px >= 0.0) || p.observations_per_image == 0 {
            return Err(format!(
                "bench/methods.toml [truth.{name}]: sigma_px is a pixel sigma >= 0 and observations_per_image at least 1"
            ));
        }
        sfm::pipeline::Settings::preset(&p.sparse)
            .map_err(|e| format!("bench/methods.toml [truth.{name}]: sparse: {e}"))?;
        Ok(p)
    }
}

/// What the ceiling's run.json says of its tie points (`details.ceiling`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CeilingReport {
    pub preset: CeilingPreset,
    /// Surface points seeded on the images' grids that two or more images see.
    pub candidates: usize,
    pub points: usize,
    pub observations: usize,
}

/// A view with fewer tie-point observations is left out of the block.
const MIN_OBSERVATIONS: usize = 10;

/// A true view: its pose and z-depth map (width, height, metres).
struct View {
    pose: Rigid3,
    depth: (usize, usize, Vec<f32>),
}

impl View {
    /// The true z-depth (m) of the pixel `xy` falls in, if finite.
    fn depth_at(&self, xy: DVec2) -> Option<f64> {
        let (w, h, d) = &self.depth;
        let (px, py) = (xy.x.floor(), xy.y.floor());
        if px < 0.0 || py < 0.0 || px >= *w as f64 || py >= *h as f64 {
            return None;
        }
        let z = d[py as usize * w + px as usize] as f64;
        (z.is_finite() && z > 0.0).then_some(z)
    }

    /// Where `x` is seen in this view, if it is in the image and not hidden: its depth agrees
    /// with the depth map's within 1 % (COLMAP's fusion tolerance).
    fn sees(&self, camera: &Camera, x: DVec3) -> Option<DVec2> {
        let p = self.pose.transform_point(x);
        if p.z <= 0.0 {
            return None;
        }
        let xy = camera.img_from_cam(p)?;
        let z = self.depth_at(xy)?;
        ((p.z - z).abs() <= 0.01 * p.z).then_some(xy)
    }
}

/// The surface points seeded at the pixel centres of a grid on image `i` (about `per_image`
/// of them), each with the views that see it (two or more, `i` first).
fn seed_points(
    camera: &Camera,
    views: &[Option<View>],
    i: usize,
    per_image: usize,
) -> Vec<(DVec3, Vec<usize>)> {
    let Some(v) = &views[i] else {
        return Vec::new();
    };
    let (w, h) = (v.depth.0, v.depth.1);
    let step = ((w * h) as f64 / per_image as f64).sqrt().max(1.0);
    let (nx, ny) = ((w as f64 / step) as usize, (h as f64 / step) as usize);
    let mut out = Vec::new();
    for gy in 0..ny {
        for gx in 0..nx {
            let px = ((gx as f64 + 0.5) * step).floor();
            let py = ((gy as f64 + 0.5) * step).floor();
            let centre = DVec2::new(px + 0.5, py + 0.5);
            let (Some(z), Ok(uv)) = (v.depth_at(centre), camera.cam_from_img(centre)) else {
                continue;
            };
            let x = v.pose.inverse().transform_point(uv.extend(1.0) * z);
            let mut track = vec![i];
            track.extend((0..views.len()).filter(|&j| j != i).filter(|&j| {
                views[j]
                    .as_ref()
                    .is_some_and(|o| o.sees(camera, x).is_some())
            }));
            if track.len() >= 2 {
                out.push((x, track));
            }
        }
    }
    out
}

/// The ceiling's model (true camera and poses, the chosen tie points) and its features (the
/// noisy observations), per image in `names` order.
fn tie_points(
    truth: &Truth,
    names: &[String],
    preset: &CeilingPreset,
    seed: u64,
) -> Result<(Model, Vec<FeatureSet>, usize), String> {
    let by_name: BTreeMap<&str, &geometry::Image> = truth
        .model
        .images
        .values()
        .map(|im| (im.name.as_str(), im))
        .collect();
    let mut camera_ids: Vec<geometry::CameraId> =
        truth.model.images.values().map(|im| im.camera_id).collect();
    camera_ids.sort();
    camera_ids.dedup();
    let [camera_id] = camera_ids[..] else {
        return Err(format!(
            "{}: the truth ceiling adjusts one shared camera and gt/images.txt uses {} cameras",
            truth.dir.display(),
            camera_ids.len()
        ));
    };
    let camera = truth
        .model
        .cameras
        .get(&camera_id)
        .cloned()
        .ok_or_else(|| {
            format!(
                "{}: gt/images.txt names camera {} and gt/cameras.txt has no such camera",
                truth.dir.display(),
                camera_id.0
            )
        })?;
    let views: Vec<Option<View>> = names
        .par_iter()
        .map(|n| match by_name.get(n.as_str()) {
            None => Ok(None),
            Some(im) => {
                let depth = truth.depth(n).map_err(|e| {
                    format!("{e}; the truth ceiling needs the true depth maps (gt/depth/)")
                })?;
                if (depth.0 as u64, depth.1 as u64) != (camera.width, camera.height) {
                    return Err(format!(
                        "{}: gt/depth of {n} is {} x {} px, its camera {} x {}",
                        truth.dir.display(),
                        depth.0,
                        depth.1,
                        camera.width,
                        camera.height
                    ));
                }
                Ok(Some(View {
                    pose: im.cam_from_world,
                    depth,
                }))
            }
        })
        .collect::<Result<_, String>>()?;
    let mut candidates: Vec<(DVec3, Vec<usize>)> = (0..names.len())
        .into_par_iter()
        .flat_map_iter(|i| seed_points(&camera, &views, i, preset.observations_per_image))
        .collect();
    let n_candidates = candidates.len();
    let mut rng = StdRng::seed_from_u64(seed ^ 0x7275_7468_6365_696c);
    candidates.shuffle(&mut rng);
    let noise = Normal::new(0.0, preset.sigma_px).map_err(|e| e.to_string())?;
    let mut features = vec![FeatureSet::default(); names.len()];
    let mut points = Vec::new();
    for (x, track) in candidates {
        let full = |j: &usize| features[*j].keypoints.len() >= preset.observations_per_image;
        if track.iter().all(full) {
            continue;
        }
        let mut t = Vec::with_capacity(track.len());
        for j in track {
            let v = views[j].as_ref().expect("tracks hold views");
            let xy = camera
                .img_from_cam(v.pose.transform_point(x))
                .expect("a tracked point projects");
            let k = &mut features[j].keypoints;
            t.push((j, k.len()));
            k.push(Keypoint {
                x: (xy.x + noise.sample(&mut rng)) as f32,
                y: (xy.y + noise.sample(&mut rng)) as f32,
                scale: 1.0,
                orientation: rng.random_range(0.0..std::f32::consts::TAU),
                response: 1.0,
            });
        }
        points.push(MapPoint { xyz: x, track: t });
    }
    // A view no tie point reached (nothing it sees is seen twice) has nothing to fix its pose.
    let poses: BTreeMap<usize, Rigid3> = views
        .iter()
        .enumerate()
        .filter(|(i, _)| features[*i].keypoints.len() >= MIN_OBSERVATIONS)
        .filter_map(|(i, v)| Some((i, v.as_ref()?.pose)))
        .collect();
    if poses.len() < 2 {
        return Err(format!(
            "{}: the truth ceiling found {} image(s) with {MIN_OBSERVATIONS} or more tie points (of {} with a true pose in gt/images.txt, matched by name to images/)",
            truth.dir.display(),
            poses.len(),
            by_name.len()
        ));
    }
    for p in points.iter_mut() {
        p.track.retain(|(i, _)| poses.contains_key(i));
    }
    points.retain(|p| p.track.len() >= 2);
    let model = Model {
        camera,
        poses,
        points,
        bundle_reports: Vec::new(),
    };
    Ok((model, features, n_candidates))
}

/// The ceiling of `dataset` at the preset `[truth.NAME]` into `out` (a COLMAP model and
/// run.json); its summary.
pub fn run(dataset: &Path, inputs: &dataset::Inputs, out: &Path, name: &str, seed: u64) -> RunJson {
    match CeilingPreset::load(name) {
        Ok(p) => run_preset(dataset, inputs, out, name, &p, seed),
        Err(e) => {
            let json = RunJson {
                method: "truth".into(),
                settings_name: name.into(),
                seed,
                status: "failed".into(),
                error: Some(e),
                ..Default::default()
            };
            let _ = json.write(out);
            json
        }
    }
}

/// As [`run`], with the preset given (named `name` in run.json).
pub fn run_preset(
    dataset: &Path,
    inputs: &dataset::Inputs,
    out: &Path,
    name: &str,
    preset: &CeilingPreset,
    seed: u64,
) -> RunJson {
    let t0 = Instant::now();
    let mut json = RunJson {
        method: "truth".into(),
        settings_name: name.into(),
        seed,
        status: "failed".into(),
        images: inputs.images.len(),
        ..Default::default()
    };
    match adjust(dataset, inputs, out, preset, seed, &mut json) {
        Ok(()) => json.status = "ok".into(),
        Err(e) => json.error = Some(e),
    }
    json.seconds.total = t0.elapsed().as_secs_f64();
    json.peak_memory_mib = sfm::pipeline::peak_memory_mib();
    let _ = json.write(out);
    json
}

fn adjust(
    dataset: &Path,
    inputs: &dataset::Inputs,
    out: &Path,
    preset: &CeilingPreset,
    seed: u64,
    json: &mut RunJson,
) -> Result<(), String> {
    let truth = Truth::load(dataset).map_err(|e| e.0)?;
    let names = inputs.image_names();
    let (model, features, candidates) = tie_points(&truth, &names, preset, seed)?;
    let camera = model.camera.clone();
    let mut s = sfm::pipeline::Settings::preset(&preset.sparse)?;
    s.seed = seed;
    // No images to refine against: the observations are where the noise put them.
    s.refine.enabled = false;
    // The true lens model, self-calibrated from the true start: no widening to another model
    // first and no simpler one chosen after (on uas-seed ci the choice drops the true
    // tangential terms, whose effect is under its tolerance, and the centres move 1.9 cm).
    // The nominal focal length is tested as the methods test it: a method that holds it (it
    // is the true one on a render) must not beat the ceiling by it.
    s.camera_model = camera.model.name().to_string();
    s.choose_camera_model = true;
    s.simpler_camera_models = false;
    json.details.insert(
        "ceiling".into(),
        serde_json::to_value(CeilingReport {
            preset: preset.clone(),
            candidates,
            points: model.points.len(),
            observations: model.points.iter().map(|p| p.track.len()).sum(),
        })
        .expect("report serialises"),
    );
    let mut block = Block::new(model, &features, &s)?;
    let geo = georegistration::run(&mut block, inputs, &s)?;
    let t = Instant::now();
    // The focal prior as the methods have it: centred on the nominal camera, not the truth.
    // Independent noise on each observation: no correlation to allow for.
    let refined = final_adjustment::RefinedObservations {
        unfitted: &Default::default(),
        correlation_radius_px: 0.0,
    };
    let fa = final_adjustment::run(&mut block, &features, &inputs.camera, refined, &s);
    json.seconds.adjustment = t.elapsed().as_secs_f64();
    json.georegistered = geo.is_some();
    json.registered = block.images.len();
    json.points = block.points.len();
    json.details.insert(
        "final_adjustment".into(),
        serde_json::to_value(&fa).expect("report serialises"),
    );
    export::run(&block, &features, &names, out)
}
