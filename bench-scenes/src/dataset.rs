//! The dataset writer: one preset of a scene, one seed, rendered to the folder of DESIGN.md.
//!
//! The folder is written under a temporary name beside the target and renamed at the end, so
//! a reader never sees half a dataset. `manifest.json` is written last and lists the sha256 of
//! every other file.
//!
//! Seeds: everything random in image `i` (pose noise, render jitter, degradations, GNSS and
//! click noise) is drawn from `derive_seed(seed, [i, stage])`; scene-wide draws (GCP survey
//! noise, random room poses) from `derive_seed(seed, [stage])`. Images are rendered one after
//! another, each in parallel over tiles, so the output does not depend on the thread count.

use crate::def::{FlightDef, GENERATOR_VERSION, SceneDef, SceneFile};
use crate::degrade::{DegradationRecord, degrade};
use crate::flight::{self, Sensor};
use crate::noise::derive_seed;
use crate::world::{self, GcpRole, World};
use geometry::{
    Camera, CameraId, CameraModel, DQuat, DVec3, Image, ImageId, PlyFormat, Reconstruction, Rigid3,
};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use renderer::{NO_HIT, Ray, RenderOptions, Sun};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const STAGE_POSE: u64 = 1;
const STAGE_RENDER: u64 = 2;
const STAGE_DEGRADE: u64 = 3;
const STAGE_GNSS: u64 = 4;
const STAGE_CLICK: u64 = 5;
const STAGE_SURVEY: u64 = 6;
const STAGE_FLIGHT: u64 = 7;

/// What to render and where.
pub struct RenderRequest<'a> {
    pub scene: &'a SceneFile,
    pub preset: &'a str,
    pub seed: u64,
    pub out: &'a Path,
    /// Replace an existing `out`.
    pub force: bool,
    /// Also write `out.tar.gz`.
    pub archive: bool,
}

/// A dataset that could not be written; nothing is left at the target.
#[derive(Debug)]
pub struct DatasetError(pub String);

impl std::fmt::Display for DatasetError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for DatasetError {}

pub use ::dataset::Manifest;

/// The camera of a resolved definition (COLMAP model, principal point at the centre).
pub fn camera_of(def: &SceneDef) -> Camera {
    let c = &def.camera;
    let w = (c.width_px as f64 * c.scale).round() as u64;
    let h = (c.height_px as f64 * c.scale).round() as u64;
    let f = c.focal_mm / (c.pixel_pitch_um * 1e-3) * (w as f64 / c.width_px as f64);
    let model = CameraModel::from_name(&c.model).expect("validated model name");
    let mut params: Vec<f64> = match model.param_names()[0] {
        "f" => vec![f],
        _ => vec![f, f],
    };
    params.extend([w as f64 / 2.0, h as f64 / 2.0]);
    params.extend_from_slice(&c.distortion);
    Camera::new(CameraId(1), model, w, h, params).expect("validated camera")
}

/// The full-resolution sensor the flight is planned for.
pub fn sensor_of(def: &SceneDef) -> Sensor {
    Sensor {
        width_px: def.camera.width_px,
        height_px: def.camera.height_px,
        pixel_pitch_um: def.camera.pixel_pitch_um,
        focal_mm: def.camera.focal_mm,
    }
}

/// The reference ground height of a grid flight: as given, or the mean terrain height over the
/// AOI (sampled every metre).
pub fn ground_z(def: &SceneDef, world: &World) -> f64 {
    let FlightDef::Grid {
        aoi_center_m,
        aoi_size_m,
        ground_z_m,
        ..
    } = &def.flight
    else {
        return 0.0;
    };
    if let Some(z) = ground_z_m {
        return *z;
    }
    let Some(t) = &world.terrain else { return 0.0 };
    let n = 50;
    let mut sum = 0.0;
    for a in 0..n {
        for b in 0..n {
            let x = aoi_center_m[0] + aoi_size_m[0] * ((a as f64 + 0.5) / n as f64 - 0.5);
            let y = aoi_center_m[1] + aoi_size_m[1] * ((b as f64 + 0.5) / n as f64 - 0.5);
            sum += t.height(x, y);
        }
    }
    sum / (n * n) as f64
}

/// One image's planned and true poses, as the planner and the noise made them.
#[derive(Debug, Clone)]
pub struct PlannedImage {
    pub name: String,
    pub line: u32,
    pub index: u32,
    pub planned: Rigid3,
    pub cam_from_world: Rigid3,
    pub pose_noise: [f64; 6],
    pub direction_to_sun: DVec3,
}

/// The images of one preset and seed: names, poses (with the pose noise) and sun directions.
pub fn plan_images(def: &SceneDef, world: &World, seed: u64) -> Vec<PlannedImage> {
    let stations = flight::stations(
        &def.flight,
        &sensor_of(def),
        ground_z(def, world),
        derive_seed(seed, &[STAGE_FLIGHT]),
    );
    let n = stations.len();
    stations
        .into_iter()
        .enumerate()
        .map(|(i, s)| {
            let (cam_from_world, pose_noise) = flight::perturb(
                &s.cam_from_world,
                def.pose_noise.position_sigma_m,
                def.pose_noise.rotation_sigma_deg,
                derive_seed(seed, &[i as u64, STAGE_POSE]),
            );
            let t = if n > 1 {
                i as f64 / (n - 1) as f64
            } else {
                0.0
            };
            let l = &def.lighting;
            let angle = (l.sun_start_deg + (l.sun_end_deg - l.sun_start_deg) * t).to_radians();
            PlannedImage {
                name: format!("IMG_{:04}.png", i + 1),
                line: s.line,
                index: s.index,
                planned: s.cam_from_world,
                cam_from_world,
                pose_noise,
                direction_to_sun: DQuat::from_rotation_x(angle) * DVec3::Z,
            }
        })
        .collect()
}

#[derive(Serialize)]
struct ImageRecord<'a> {
    name: &'a str,
    seed: u64,
    flight_line: u32,
    station: u32,
    planned_cam_from_world: PoseRecord,
    cam_from_world: PoseRecord,
    camera_center_m: [f64; 3],
    /// Drawn pose noise: world-axis position (m), then rotations about camera x, y, z (deg).
    pose_noise: [f64; 6],
    direction_to_sun: [f64; 3],
    sun_intensity: f64,
    ambient: f64,
    render_seed: u64,
    samples_per_pixel: u32,
    degradations: DegradationRecord,
    invalid_samples: u64,
}

#[derive(Serialize)]
struct PoseRecord {
    /// w, x, y, z
    quaternion: [f64; 4],
    translation: [f64; 3],
}

fn pose_record(p: &Rigid3) -> PoseRecord {
    let q = p.rotation;
    PoseRecord {
        quaternion: [q.w, q.x, q.y, q.z],
        translation: p.translation.to_array(),
    }
}

fn io(path: &Path, e: std::io::Error) -> DatasetError {
    DatasetError(format!("cannot write {}: {e}", path.display()))
}

fn put(root: &Path, rel: &str, bytes: &[u8]) -> Result<(), DatasetError> {
    let p = root.join(rel);
    if let Some(parent) = p.parent() {
        std::fs::create_dir_all(parent).map_err(|e| io(parent, e))?;
    }
    std::fs::write(&p, bytes).map_err(|e| io(&p, e))
}

/// A little-endian float32 `.npy` (NumPy format 1.0), shape (height, width), row-major.
pub fn npy_f32(width: u64, height: u64, data: &[f32]) -> Vec<u8> {
    let mut header =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({height}, {width}), }}");
    // Magic (6) + version (2) + length (2) + header + '\n', padded to a multiple of 64.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len() * 4);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Renders the dataset; `progress(done, total)` after each image.
pub fn render_dataset(
    req: &RenderRequest,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Manifest, DatasetError> {
    let def = req
        .scene
        .preset(req.preset)
        .map_err(|e| DatasetError(e.to_string()))?;
    if req.out.exists() && !req.force {
        return Err(DatasetError(format!(
            "{} already exists; choose another --out or pass --force to replace it",
            req.out.display()
        )));
    }
    let parent = match req.out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).map_err(|e| io(&parent, e))?;
    let leaf = req
        .out
        .file_name()
        .ok_or_else(|| DatasetError(format!("--out {} names no folder", req.out.display())))?
        .to_string_lossy()
        .to_string();
    remove_abandoned_partials(&parent, &leaf);
    let tmp = parent.join(format!(".{leaf}.partial-{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| io(&tmp, e))?;
    }
    let result = write_dataset(req, def, &tmp, progress);
    let manifest = match result {
        Ok(m) => m,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
    };
    if req.archive {
        let archive = parent.join(format!("{leaf}.tar.gz"));
        let tmp_archive = parent.join(format!(".{leaf}.tar.gz.partial-{}", std::process::id()));
        if let Err(e) = write_archive(&tmp, &leaf, &tmp_archive)
            .and_then(|_| std::fs::rename(&tmp_archive, &archive))
        {
            let _ = std::fs::remove_dir_all(&tmp);
            let _ = std::fs::remove_file(&tmp_archive);
            return Err(io(&archive, e));
        }
    }
    // Swap in atomically; an old folder is moved aside first and removed after.
    let old = parent.join(format!(".{leaf}.old-{}", std::process::id()));
    let had_old = req.out.exists();
    if had_old {
        std::fs::rename(req.out, &old).map_err(|e| io(req.out, e))?;
    }
    std::fs::rename(&tmp, req.out).map_err(|e| io(req.out, e))?;
    if had_old {
        let _ = std::fs::remove_dir_all(&old);
    }
    Ok(manifest)
}

/// `priors/gnss.csv`'s header (with the stated-accuracy columns where the receiver states
/// one) and the reported centre of every image, in flight order; nothing without a receiver.
fn gnss_priors(def: &SceneDef, images: &[PlannedImage], seed: u64) -> (String, Vec<DVec3>) {
    let Some(g) = &def.gnss else {
        return (String::new(), Vec::new());
    };
    let mut header = String::from("image,x_m,y_m,z_m");
    if g.reported_sigma_xy_m.is_some() {
        header += ",sigma_xy_m,sigma_z_m";
    }
    let centres: Vec<DVec3> = images
        .iter()
        .map(|im| im.cam_from_world.camera_center())
        .collect();
    // Each image's white noise from its own stream, as before the receiver model.
    let white = |i: usize| {
        let mut rng = StdRng::seed_from_u64(derive_seed(seed, &[i as u64, STAGE_GNSS]));
        let normal = rand_distr::StandardNormal;
        DVec3::new(rng.sample(normal), rng.sample(normal), rng.sample(normal))
    };
    (
        header + "\n",
        crate::gnss::reported_centres(g, &centres, seed, white),
    )
}

fn write_dataset(
    req: &RenderRequest,
    def: &SceneDef,
    root: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Manifest, DatasetError> {
    let mut world = world::build(def);
    let camera = camera_of(def);
    let images = plan_images(def, &world, req.seed);
    if images.is_empty() {
        return Err(DatasetError(format!(
            "scene {} preset {}: the flight plan has no images",
            def.id, req.preset
        )));
    }
    std::fs::create_dir_all(root).map_err(|e| io(root, e))?;
    let mut depths_over_f = Vec::new();
    let mut visibility: BTreeMap<String, BTreeMap<u32, u32>> = BTreeMap::new();
    let mut observations = String::from("image,label,u_px,v_px\n");
    let (mut gnss, reported) = gnss_priors(def, &images, req.seed);
    let (f, _) = camera.focal();
    for (i, im) in images.iter().enumerate() {
        let image_seed = derive_seed(req.seed, &[i as u64]);
        world.scene.lighting.sun = Some(Sun {
            direction_to_sun: im.direction_to_sun,
            intensity: def.lighting.sun_intensity as f32,
            color: [1.0; 3],
        });
        let options = RenderOptions {
            samples_per_pixel: def.render.samples_per_pixel,
            filter: def.render.filter,
            seed: derive_seed(req.seed, &[i as u64, STAGE_RENDER]),
            background: def.render.background.map(|c| c as f32),
            tile_size: 32,
        };
        let out = renderer::render(&world.scene, &camera, &im.cam_from_world, &options);
        let (img, record) = degrade(
            &out.radiance,
            &camera,
            def.render.exposure,
            &def.degradations,
            derive_seed(req.seed, &[i as u64, STAGE_DEGRADE]),
        );
        let mut png = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| DatasetError(format!("PNG encoding of {}: {e}", im.name)))?;
        put(root, &format!("images/{}", im.name), &png)?;
        let stem = im.name.trim_end_matches(".png");
        put(
            root,
            &format!("gt/depth/{stem}.npy"),
            &npy_f32(camera.width, camera.height, &out.depth_m),
        )?;
        let mut finite: Vec<f32> = out
            .depth_m
            .iter()
            .copied()
            .filter(|d| d.is_finite())
            .collect();
        if !finite.is_empty() {
            let mid = finite.len() / 2;
            let (_, m, _) = finite.select_nth_unstable_by(mid, f32::total_cmp);
            depths_over_f.push(*m as f64 / f);
        }
        let seen = visibility.entry(im.name.clone()).or_default();
        for &t in &out.triangle_id {
            if t != NO_HIT {
                *seen.entry(t).or_default() += 1;
            }
        }
        // GCP observations: projected with the true camera, kept where the target's centre is
        // in the image and nothing stands in front of it.
        let mut click = StdRng::seed_from_u64(derive_seed(req.seed, &[i as u64, STAGE_CLICK]));
        let center = im.cam_from_world.camera_center();
        for g in &world.gcps {
            let p_cam = im.cam_from_world.transform_point(g.xyz);
            let Some(xy) = camera.img_from_cam(p_cam) else {
                continue;
            };
            if !camera.contains(xy) {
                continue;
            }
            let to = g.xyz - center;
            let dist = to.length();
            let ray = Ray {
                origin: center,
                direction: to / dist,
            };
            if world.scene.occluded(&ray, dist - 1e-3) {
                continue;
            }
            let s = def.gcps.as_ref().map_or(0.0, |g| g.click_sigma_px);
            let normal = rand_distr::StandardNormal;
            let (du, dv): (f64, f64) = (click.sample(normal), click.sample(normal));
            let _ = writeln!(
                observations,
                "{},{},{:.6},{:.6}",
                im.name,
                g.id,
                xy.x + s * du,
                xy.y + s * dv
            );
        }
        if let (Some(g), Some(c)) = (&def.gnss, reported.get(i)) {
            let _ = write!(gnss, "{},{:.6},{:.6},{:.6}", im.name, c.x, c.y, c.z);
            if let (Some(xy), Some(z)) = (g.reported_sigma_xy_m, g.reported_sigma_z_m) {
                let _ = write!(gnss, ",{xy},{z}");
            }
            gnss.push('\n');
        }
        let rec = ImageRecord {
            name: &im.name,
            seed: image_seed,
            flight_line: im.line,
            station: im.index,
            planned_cam_from_world: pose_record(&im.planned),
            cam_from_world: pose_record(&im.cam_from_world),
            camera_center_m: center.to_array(),
            pose_noise: im.pose_noise,
            direction_to_sun: im.direction_to_sun.to_array(),
            sun_intensity: def.lighting.sun_intensity,
            ambient: def.lighting.ambient,
            render_seed: options.seed,
            samples_per_pixel: options.samples_per_pixel,
            degradations: record,
            invalid_samples: out.invalid_samples,
        };
        put(root, &format!("gt/applied/{stem}.json"), &json_bytes(&rec))?;
        progress(i + 1, images.len());
    }

    // Ground truth: the COLMAP model (image ids in name order, as COLMAP's feature extractor
    // numbers them), the mesh, what each image saw.
    let mut rec = Reconstruction::default();
    rec.cameras.insert(camera.id, camera.clone());
    for (i, im) in images.iter().enumerate() {
        let id = ImageId(i as u32 + 1);
        rec.images.insert(
            id,
            Image {
                id,
                camera_id: camera.id,
                name: im.name.clone(),
                cam_from_world: im.cam_from_world,
                points2d: Vec::new(),
            },
        );
    }
    let gt = root.join("gt");
    rec.write_text(&gt).map_err(|e| io(&gt, e))?;
    put(
        root,
        "gt/mesh.ply",
        &world.mesh.to_bytes(PlyFormat::BinaryLittleEndian),
    )?;
    put(root, "gt/visibility.json", &json_bytes(&visibility))?;
    put(root, "gt/objects.json", &json_bytes(&world.objects))?;

    if !world.gcps.is_empty() {
        let sigma = def.gcps.as_ref().map_or(0.0, |g| g.survey_sigma_m);
        let mut rng = StdRng::seed_from_u64(derive_seed(req.seed, &[STAGE_SURVEY]));
        let normal = rand_distr::StandardNormal;
        // The surveyed coordinates (what a user has) apart from the true ones (truth: gt/).
        let mut surveyed = String::from("label,x_m,y_m,z_m,role");
        if sigma > 0.0 {
            surveyed.push_str(",sigma_xy_m,sigma_z_m");
        }
        surveyed.push('\n');
        let mut truth = String::from("label,x_m,y_m,z_m\n");
        for g in &world.gcps {
            let n = DVec3::new(rng.sample(normal), rng.sample(normal), rng.sample(normal));
            let s = g.xyz + n * sigma;
            let role = match g.role {
                GcpRole::Control => "control",
                GcpRole::Check => "check",
            };
            let _ = write!(surveyed, "{},{:.6},{:.6},{:.6},{role}", g.id, s.x, s.y, s.z);
            if sigma > 0.0 {
                let _ = write!(surveyed, ",{sigma:.6},{sigma:.6}");
            }
            surveyed.push('\n');
            let _ = writeln!(
                truth,
                "{},{:.6},{:.6},{:.6}",
                g.id, g.xyz.x, g.xyz.y, g.xyz.z
            );
        }
        put(root, "gcp/gcps.csv", surveyed.as_bytes())?;
        put(root, "gt/gcps.csv", truth.as_bytes())?;
        put(root, "gcp/observations.csv", observations.as_bytes())?;
    }
    if def.gnss.is_some() {
        put(root, "priors/gnss.csv", gnss.as_bytes())?;
    }
    put(
        root,
        "priors/cameras.txt",
        nominal_camera(def, &camera).as_bytes(),
    )?;
    let gsd_m = median(&mut depths_over_f);
    let nominal_gsd_m = match &def.flight {
        FlightDef::Grid { gsd_m, .. } => {
            Some(gsd_m * def.camera.width_px as f64 / camera.width as f64)
        }
        _ => None,
    };
    let aoi_m = match &def.flight {
        FlightDef::Grid {
            aoi_center_m: c,
            aoi_size_m: s,
            ..
        } => Some([
            c[0] - s[0] / 2.0,
            c[1] - s[1] / 2.0,
            c[0] + s[0] / 2.0,
            c[1] + s[1] / 2.0,
        ]),
        _ => None,
    };
    put(
        root,
        "README.md",
        readme(def, req, &camera, images.len(), gsd_m).as_bytes(),
    )?;

    let files = ::dataset::manifest::hash_files(root).map_err(|e| io(root, e))?;
    let manifest = Manifest {
        scene: def.id.clone(),
        scene_version: def.version,
        scene_hash: req.scene.content_hash(),
        preset: req.preset.to_string(),
        preset_hash: def.preset_hash(),
        seed: req.seed,
        generator_version: GENERATOR_VERSION.to_string(),
        images: images.len(),
        width: camera.width,
        height: camera.height,
        camera_model: camera.model.name().to_string(),
        gsd_m,
        nominal_gsd_m,
        aoi_m,
        files,
    };
    put(root, "manifest.json", &json_bytes(&manifest))?;
    Ok(manifest)
}

/// What a user knows of the camera before any calibration, as EXIF would say it: the nominal
/// focal length (mm, to 0.1 mm) over the pixel pitch, the principal point at the image centre,
/// no distortion. A COLMAP `cameras.txt` with one PINHOLE camera.
fn nominal_camera(def: &SceneDef, camera: &Camera) -> String {
    let focal_mm = (def.camera.focal_mm * 10.0).round() / 10.0;
    let f = focal_mm / (def.camera.pixel_pitch_um * 1e-3)
        * (camera.width as f64 / def.camera.width_px as f64);
    format!(
        "# Nominal camera (EXIF-like): focal {focal_mm} mm, pitch {} um; not the calibration.\n\
         # CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n\
         1 PINHOLE {} {} {f:?} {f:?} {:?} {:?}\n",
        def.camera.pixel_pitch_um,
        camera.width,
        camera.height,
        camera.width as f64 / 2.0,
        camera.height as f64 / 2.0
    )
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn json_bytes<T: Serialize>(v: &T) -> Vec<u8> {
    let mut s = serde_json::to_vec_pretty(v).expect("serialises");
    s.push(b'\n');
    s
}

/// A dataset against its manifest (`dataset::manifest::verify`): the problems found.
pub fn verify(dir: &Path) -> Result<Vec<String>, DatasetError> {
    ::dataset::manifest::verify(dir).map_err(|e| DatasetError(e.to_string()))
}

/// A reproducible .tar.gz of the folder under `leaf/`: sorted entries, zero times and owners.
fn write_archive(dir: &Path, leaf: &str, to: &Path) -> std::io::Result<()> {
    let file = std::fs::File::create(to)?;
    let gz = flate2::GzBuilder::new()
        .mtime(0)
        .write(file, flate2::Compression::default());
    let mut tar = tar::Builder::new(gz);
    let mut files = ::dataset::manifest::list_files(dir)?;
    files.push("manifest.json".into());
    files.sort();
    for rel in &files {
        let bytes = std::fs::read(dir.join(rel))?;
        let mut h = tar::Header::new_gnu();
        h.set_size(bytes.len() as u64);
        h.set_mode(0o644);
        h.set_mtime(0);
        h.set_uid(0);
        h.set_gid(0);
        h.set_cksum();
        tar.append_data(&mut h, format!("{leaf}/{rel}"), bytes.as_slice())?;
    }
    tar.into_inner()?.finish()?.sync_all()
}

fn readme(def: &SceneDef, req: &RenderRequest, camera: &Camera, n: usize, gsd: f64) -> String {
    format!(
        "# {id} (version {version}, preset {preset}, seed {seed})

{desc}

Rendered by the synthetic photogrammetry benchmark ({gen}). {n} images of {w} x {h} px,
camera model {model}, ground sampling distance about {gsd:.4} m/px.

## Conventions
- World frame: local east-north-up, metres.
- Pixels: x right, y down; the centre of the top-left pixel is at (0.5, 0.5) (COLMAP's).
- Camera frame: x right, y down, z forward. Poses are `cam_from_world` (COLMAP's images.txt).

## Files
- `images/IMG_NNNN.png`: 8-bit sRGB (IEC 61966-2-1), what the camera wrote (degradations applied).
- `gt/cameras.txt`, `gt/images.txt`, `gt/points3D.txt`: the true COLMAP model (text).
- `gt/mesh.ply`: the true surface, binary little-endian PLY, world coordinates. Face k is the
  renderer's triangle k; `gt/objects.json` names the face ranges.
- `gt/depth/IMG_NNNN.npy`: z-depth (m) through each pixel centre, float32 (height, width),
  `inf` where the ray hits nothing.
- `gt/visibility.json`: per image, the faces seen through pixel centres and their pixel counts.
- `gt/gcps.csv`: GCP label, true X Y Z (centre of the target's top face).
- `gt/applied/IMG_NNNN.json`: planned and true pose, pose noise, sun, render seed, degradations.
- `gcp/gcps.csv`: GCP label, surveyed X Y Z, role (control: for the adjustment; check: held
  out), and the survey's one-sigma accuracy `sigma_xy_m`, `sigma_z_m` where it has one.
- `gcp/observations.csv`: image, GCP label, pixel position (projection plus click noise).
- `priors/gnss.csv`: camera centres as a GNSS receiver reported them (with noise); optional
  columns `sigma_xy_m`, `sigma_z_m` state the accuracy the receiver claims.

Every CSV has a header row and is read by column name. A method reads only `images/`,
`priors/` and `gcp/`; the truth is under `gt/` alone.
- `priors/cameras.txt`: the nominal camera (EXIF-like focal length, centred principal point, no
  distortion), COLMAP text format: what a user knows before calibrating.
- `manifest.json`: scene, version, hashes, seed, and the sha256 of every file.
{gnss}
## Licence
Generated data, dedicated to the public domain (CC0 1.0).
",
        gnss = gnss_section(def),
        id = def.id,
        version = def.version,
        preset = req.preset,
        seed = req.seed,
        desc = def.description,
        gen = GENERATOR_VERSION,
        w = camera.width,
        h = camera.height,
        model = camera.model.name(),
    )
}

/// The receiver's error model, for scenes whose receiver does more than white noise per fix.
fn gnss_section(def: &SceneDef) -> String {
    let Some(g) = &def.gnss else {
        return String::new();
    };
    let white_only = crate::def::GnssDef {
        sigma_m: g.sigma_m,
        ..Default::default()
    };
    if *g == white_only {
        return String::new();
    }
    let stated = match (g.reported_sigma_xy_m, g.reported_sigma_z_m) {
        (Some(xy), Some(z)) => format!("{xy} m horizontal and {z} m vertical per axis"),
        _ => "nothing".into(),
    };
    format!(
        "
## GNSS
`priors/gnss.csv` is the true camera centre plus the receiver's error, per axis (x, y
horizontal, z vertical) and in flight order: white noise per fix ({} m, {} m); one offset for
the flight, drawn once ({} m, {} m); a random walk along the flight ({} m, {} m per square-root
second, at {} m/s ground speed); and a trigger latency of {} s (the fix lies behind the camera
along its track by speed x latency). The receiver states {stated}, which need not be what it
delivers.
",
        g.sigma_m,
        g.sigma_z_m.unwrap_or(g.sigma_m),
        g.bias_xy_m,
        g.bias_z_m,
        g.drift_xy_m_per_sqrt_s,
        g.drift_z_m_per_sqrt_s,
        g.speed_m_s,
        g.latency_s,
    )
}

/// Removes `.{leaf}.partial-PID` and `.{leaf}.tar.gz.partial-PID` left in `parent` by renders
/// that were killed (their process no longer exists), so an interrupted run leaves no half
/// dataset behind for good. Where `/proc` is missing (not Linux), nothing is removed: a
/// partial of a live render elsewhere must never be.
fn remove_abandoned_partials(parent: &Path, leaf: &str) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        let pid = [
            format!(".{leaf}.partial-"),
            format!(".{leaf}.tar.gz.partial-"),
        ]
        .iter()
        .find_map(|p| name.strip_prefix(p.as_str()).map(str::to_string));
        let Some(pid) = pid.and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let p = e.path();
            let _ = if p.is_dir() {
                std::fs::remove_dir_all(&p)
            } else {
                std::fs::remove_file(&p)
            };
        }
    }
}

/// A digest of what a scene's generators make of it: the ci preset's true mesh, every planned
/// and true pose (seed 1), and its first image rendered 64 px wide at 2 samples per pixel with
/// the degradations. Recorded in `scenes/hashes.json` beside the definition hash, so a change
/// to generator code that alters a scene fails the hash test until the scene's version is
/// bumped.
pub fn fingerprint(file: &SceneFile) -> Result<String, DatasetError> {
    let mut def = file
        .preset("ci")
        .map_err(|e| DatasetError(e.to_string()))?
        .clone();
    def.camera.scale = 64.0 / def.camera.width_px as f64;
    def.render.samples_per_pixel = 2;
    let mut world = world::build(&def);
    let images = plan_images(&def, &world, 1);
    let mut h = sha2::Sha256::new();
    use sha2::Digest;
    h.update(world.mesh.to_bytes(PlyFormat::BinaryLittleEndian));
    for im in &images {
        h.update(format!(
            "{} {:?} {:?} {:?}\n",
            im.name, im.planned, im.cam_from_world, im.direction_to_sun
        ));
    }
    let camera = camera_of(&def);
    let first = &images[0];
    world.scene.lighting.sun = Some(Sun {
        direction_to_sun: first.direction_to_sun,
        intensity: def.lighting.sun_intensity as f32,
        color: [1.0; 3],
    });
    let options = RenderOptions {
        samples_per_pixel: 2,
        filter: def.render.filter,
        seed: 1,
        background: def.render.background.map(|c| c as f32),
        tile_size: 32,
    };
    let out = renderer::render(&world.scene, &camera, &first.cam_from_world, &options);
    let (img, _) = degrade(
        &out.radiance,
        &camera,
        def.render.exposure,
        &def.degradations,
        1,
    );
    h.update(img.as_raw());
    Ok(crate::def::hex(&h.finalize()))
}
