//! Scene definitions as data: the TOML schema, presets, validation and the content hash.
//!
//! A scene file holds the base definition and a `[presets.NAME]` table per preset (`ci`,
//! `standard`, `full` at least). A preset is a partial definition deep-merged over the base
//! (tables merge key by key, any other value replaces), then parsed and validated like the base,
//! so a preset can change any key and an unknown key is an error wherever it is written.
//!
//! The content hash is the sha256 of [`GENERATOR_VERSION`] and the canonical JSON (sorted keys,
//! every default filled in) of every resolved preset: two definitions that render the same have
//! the same hash whatever their formatting, and a changed default changes it.

use renderer::{PixelFilter, TextureFilter, TextureWrap};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

/// Version of the generators (terrain, textures, flight planner, degradations, writer). Bump it
/// when a change alters what any scene renders; the committed hashes then change and every
/// scene's version must be bumped with them.
pub const GENERATOR_VERSION: &str = "bench-scenes/3";

/// The presets every scene must define.
pub const REQUIRED_PRESETS: [&str; 3] = ["ci", "standard", "full"];

/// A malformed scene file: the file and what is wrong, with the key and its allowed range.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneError {
    pub file: String,
    pub message: String,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "scene file {}: {}", self.file, self.message)
    }
}

impl std::error::Error for SceneError {}

/// One scene as its file defines it, before a preset is applied.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneDef {
    /// Lower-case id, `[a-z0-9-]+`.
    pub id: String,
    /// Bumped whenever what the scene renders changes.
    pub version: u32,
    /// One line for `bench list`.
    pub description: String,
    /// Procedural textures by name, referenced by the surfaces' layers.
    #[serde(default)]
    pub textures: BTreeMap<String, TextureDef>,
    #[serde(default)]
    pub terrain: Option<TerrainDef>,
    #[serde(default)]
    pub boxes: Vec<BoxDef>,
    #[serde(default)]
    pub buildings: Vec<BuildingDef>,
    #[serde(default)]
    pub roads: Vec<RoadDef>,
    /// The checker room of the renderer validation (paper section 3).
    #[serde(default)]
    pub room: Option<RoomDef>,
    /// A small object on a turntable plate.
    #[serde(default)]
    pub object: Option<ObjectDef>,
    #[serde(default)]
    pub gcps: Option<GcpDef>,
    pub camera: CameraDef,
    pub flight: FlightDef,
    #[serde(default)]
    pub pose_noise: PoseNoiseDef,
    /// Camera-centre priors as a GNSS receiver reports them; no `priors/gnss.csv` without it.
    #[serde(default)]
    pub gnss: Option<GnssDef>,
    #[serde(default)]
    pub lighting: LightingDef,
    #[serde(default)]
    pub render: RenderDef,
    #[serde(default)]
    pub degradations: DegradationsDef,
    /// Partial definitions merged over this one; not part of a resolved definition.
    #[serde(default, skip_serializing)]
    pub presets: BTreeMap<String, toml::Table>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TextureKind {
    /// Aerial-photograph-like land cover: multi-scale patches of grass, dry grass, soil, shrubs.
    Aerial,
    /// A seamless tile of grass (periodic noise).
    Grass,
    /// A seamless tile of rock (ridged periodic noise).
    Rock,
    /// Brick facade with windows, no two bricks alike.
    Facade,
    /// Asphalt with a dashed centre line, v along the road.
    Asphalt,
    /// High-contrast multi-coloured speckle (a turntable mat).
    Speckle,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TextureDef {
    pub kind: TextureKind,
    /// Texels across (u).
    pub texels: u32,
    /// Texels down (v); defaults to `texels` (square).
    #[serde(default)]
    pub texels_v: Option<u32>,
    /// Scale of the colour deviations from the mean (1 = the generator's natural contrast).
    #[serde(default = "one")]
    pub contrast: f64,
    /// Cycles of the coarsest noise octave per texture side (defaults per kind).
    #[serde(default)]
    pub base_cycles: Option<f64>,
    /// Finest noise octave as a fraction of all the octaves the texel count allows (1 = detail
    /// down to the texel; less leaves the fine scales empty: a low-texture surface).
    #[serde(default = "one")]
    pub detail: f64,
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "bilinear")]
    pub filter: TextureFilter,
    #[serde(default = "repeat")]
    pub wrap: TextureWrap,
}

/// One layer of a surface's albedo.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayerDef {
    /// A name in `[textures]`.
    pub texture: String,
    /// Repeats over the surface's UV range.
    #[serde(default = "one")]
    pub tiling: f64,
    #[serde(default = "one")]
    pub alpha: f64,
}

/// A surface's material: texture layers (bottom first) or a constant linear albedo.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceDef {
    #[serde(default)]
    pub layers: Vec<LayerDef>,
    /// Linear RGB reflectance, used when there are no layers.
    #[serde(default = "grey")]
    pub color: [f64; 3],
    /// Emits its albedo regardless of light (Blender's "shadeless").
    #[serde(default)]
    pub shadeless: bool,
}

/// Rolling hills: a heightfield centred at the origin.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainDef {
    /// Extent east and north (m).
    pub size_m: [f64; 2],
    /// Grid spacing (m).
    #[serde(default = "one")]
    pub grid_m: f64,
    /// Peak-to-trough height of the hills (m); 0 is flat.
    #[serde(default)]
    pub relief_m: f64,
    /// Dominant hill wavelength (m).
    #[serde(default = "sixty")]
    pub wavelength_m: f64,
    #[serde(default)]
    pub seed: u64,
    pub surface: SurfaceDef,
}

/// An axis box standing on the terrain (or at `base_z_m`), rotated by `yaw_deg` about z.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxDef {
    pub center_m: [f64; 2],
    pub size_m: [f64; 3],
    #[serde(default)]
    pub yaw_deg: f64,
    /// Height of the bottom face; default: the lowest terrain point under the footprint.
    #[serde(default)]
    pub base_z_m: Option<f64>,
    pub surface: SurfaceDef,
}

/// A building: four textured walls (a facade texture each, none alike) and a gable roof.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BuildingDef {
    pub center_m: [f64; 2],
    /// Footprint along its own x and y (m).
    pub footprint_m: [f64; 2],
    pub wall_height_m: f64,
    /// Ridge height above the walls (m); 0 is a flat roof.
    #[serde(default)]
    pub roof_height_m: f64,
    #[serde(default)]
    pub yaw_deg: f64,
    /// Facade texels per metre of wall.
    #[serde(default = "fifty")]
    pub facade_texels_per_m: f64,
    #[serde(default)]
    pub seed: u64,
    pub roof: SurfaceDef,
}

/// A straight road draped on the terrain, `lift_m` above it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadDef {
    pub from_m: [f64; 2],
    pub to_m: [f64; 2],
    pub width_m: f64,
    /// Mesh segment length along the road (m).
    #[serde(default = "one")]
    pub segment_m: f64,
    #[serde(default = "road_lift")]
    pub lift_m: f64,
    pub surface: SurfaceDef,
}

/// The validation room: a cube of side `2 * half_size_m` centred at the origin with a
/// `cells x cells` checkerboard on each inner wall, shadeless.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoomDef {
    #[serde(default = "five")]
    pub half_size_m: f64,
    #[serde(default = "ten_u32")]
    pub cells: u32,
}

/// A rock-like blob (a sphere with seeded radial relief) on a round plate at the origin.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectDef {
    pub radius_m: f64,
    /// Radial relief as a fraction of the radius.
    #[serde(default = "bump")]
    pub relief: f64,
    /// Latitude and longitude segments of the sphere mesh.
    #[serde(default = "segments")]
    pub segments: [u32; 2],
    #[serde(default)]
    pub seed: u64,
    pub surface: SurfaceDef,
    pub plate_radius_m: f64,
    pub plate: SurfaceDef,
}

/// Ground control targets: `size_m` boxes with a black-and-white quadrant pattern on top,
/// floating `height_above_ground_m` above the terrain, laid out evenly over the area of interest.
/// The GCP coordinate is the centre of the top face.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GcpDef {
    pub count: u32,
    #[serde(default = "gcp_size")]
    pub size_m: [f64; 3],
    #[serde(default = "quarter")]
    pub height_above_ground_m: f64,
    /// Inset of the layout from the area of interest's edge, as a fraction of its size.
    #[serde(default = "gcp_margin")]
    pub margin: f64,
    /// GCP ids (1-based) withheld from the adjustment as check points; the rest are control.
    #[serde(default)]
    pub check: Vec<u32>,
    /// Survey noise per axis (m) on the surveyed coordinates.
    #[serde(default)]
    pub survey_sigma_m: f64,
    /// Noise per axis (px) on the image observations ("clicking").
    #[serde(default)]
    pub click_sigma_px: f64,
}

/// The sensor and lens. `scale` renders `round(width_px * scale) x round(height_px * scale)`
/// pixels over the same sensor (same field of view, coarser GSD).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraDef {
    pub width_px: u32,
    pub height_px: u32,
    pub pixel_pitch_um: f64,
    pub focal_mm: f64,
    #[serde(default = "one")]
    pub scale: f64,
    /// COLMAP model name: PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV or FULL_OPENCV.
    #[serde(default = "pinhole")]
    pub model: String,
    /// The model's distortion parameters after the focal length and principal point, in
    /// COLMAP's order (OPENCV: k1 k2 p1 p2), on normalised image coordinates.
    #[serde(default)]
    pub distortion: Vec<f64>,
}

/// Where the cameras are.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FlightDef {
    /// Parallel flight lines over a rectangular area of interest (nadir or oblique).
    Grid {
        /// Ground sampling distance at the full sensor resolution (m/px).
        gsd_m: f64,
        forward_overlap: f64,
        sidelap: f64,
        #[serde(default)]
        aoi_center_m: [f64; 2],
        aoi_size_m: [f64; 2],
        /// Direction of the flight lines, degrees clockwise from north.
        #[serde(default)]
        heading_deg: f64,
        /// Camera tilt forward from nadir (deg).
        #[serde(default)]
        gimbal_pitch_deg: f64,
        /// A second grid at right angles.
        #[serde(default)]
        crosshatch: bool,
        /// Ground height the GSD refers to; default: the mean terrain height over the AOI.
        #[serde(default)]
        ground_z_m: Option<f64>,
    },
    /// Rings of cameras around a point, each looking at it.
    Orbit {
        center_m: [f64; 3],
        rings: Vec<RingDef>,
        #[serde(default)]
        start_deg: f64,
    },
    /// Random poses in a box, as in the paper's Table 1, each looking at a jittered target
    /// with a random roll.
    Room {
        count: u32,
        half_range_m: f64,
        target_m: [f64; 3],
        #[serde(default)]
        target_jitter_m: f64,
        #[serde(default)]
        seed: u64,
    },
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RingDef {
    pub radius_m: f64,
    /// Above the orbit centre (m).
    pub height_m: f64,
    pub count: u32,
}

/// Noise on the planned poses (the rendered poses are the noisy ones), per axis.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseNoiseDef {
    #[serde(default)]
    pub position_sigma_m: f64,
    /// About each camera axis (deg).
    #[serde(default)]
    pub rotation_sigma_deg: f64,
}

/// The GNSS receiver: its true error (`gnss.rs` draws it) and the accuracy it reports. Terms
/// left out are zero and stay out of the scene's hash.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssDef {
    /// White noise per image and axis on the camera centre (m); vertical too unless sigma_z_m.
    pub sigma_m: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_z_m: Option<f64>,
    /// One offset for the whole flight, drawn per axis (m): a datum or base-station error.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub bias_xy_m: f64,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub bias_z_m: f64,
    /// Random walk along the flight (m per square-root second): an uncorrected receiver's drift.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub drift_xy_m_per_sqrt_s: f64,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub drift_z_m_per_sqrt_s: f64,
    /// Trigger latency (s): the fix is taken this long before the shutter, so it lies behind
    /// the camera by speed x latency along the track.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub latency_s: f64,
    /// Ground speed (m/s): the drift's clock and the latency's offset.
    #[serde(
        default = "default_speed_m_s",
        skip_serializing_if = "is_default_speed"
    )]
    pub speed_m_s: f64,
    /// The accuracy the receiver states (priors/gnss.csv's sigma_xy_m and sigma_z_m columns,
    /// as Metashape's reference pane or a drone's RTK metadata): none, no columns.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reported_sigma_xy_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reported_sigma_z_m: Option<f64>,
}

impl Default for GnssDef {
    /// An exact receiver that states nothing.
    fn default() -> Self {
        GnssDef {
            sigma_m: 0.0,
            sigma_z_m: None,
            bias_xy_m: 0.0,
            bias_z_m: 0.0,
            drift_xy_m_per_sqrt_s: 0.0,
            drift_z_m_per_sqrt_s: 0.0,
            latency_s: 0.0,
            speed_m_s: default_speed_m_s(),
            reported_sigma_xy_m: None,
            reported_sigma_z_m: None,
        }
    }
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn default_speed_m_s() -> f64 {
    8.0
}

fn is_default_speed(v: &f64) -> bool {
    *v == default_speed_m_s()
}

/// The paper's light: a sun turned from `sun_start_deg` to `sun_end_deg` about the world x axis
/// (0 = zenith) linearly over the images, plus ambient.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightingDef {
    #[serde(default)]
    pub sun_start_deg: f64,
    #[serde(default)]
    pub sun_end_deg: f64,
    #[serde(default = "one")]
    pub sun_intensity: f64,
    #[serde(default = "quarter")]
    pub ambient: f64,
}

impl Default for LightingDef {
    fn default() -> Self {
        LightingDef {
            sun_start_deg: 0.0,
            sun_end_deg: 0.0,
            sun_intensity: 1.0,
            ambient: 0.25,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderDef {
    /// Blender's default antialiasing, as in the paper: 8.
    #[serde(default = "eight")]
    pub samples_per_pixel: u32,
    #[serde(default)]
    pub filter: PixelFilter,
    /// Multiplier on linear radiance before the sRGB encoding.
    #[serde(default = "one")]
    pub exposure: f64,
    /// Linear radiance of rays that hit nothing (sky).
    #[serde(default = "sky")]
    pub background: [f64; 3],
}

impl Default for RenderDef {
    fn default() -> Self {
        RenderDef {
            samples_per_pixel: 8,
            filter: PixelFilter::Box,
            exposure: 1.0,
            background: sky(),
        }
    }
}

/// Image degradations, applied in this order (the paper's, Table 5, then the camera's encoder):
/// 1. lens distortion: not a post-process; the camera model renders it exactly;
/// 2. vignetting: linear radiance times `1 - (v1 r^2 + v2 r^4 + v3 r^6)`, clamped to [0, 1],
///    r the distance from the principal point over the half-diagonal;
/// 3. sRGB encoding to [0, 1] (exposure, clip, IEC 61966-2-1);
/// 4. salt and pepper: each pixel independently white or black with these probabilities;
/// 5. Gaussian noise, per channel, on the [0, 1] scale (as Matlab's `imnoise`);
/// 6. Gaussian blur of `blur_sigma_px` (kernel to 3 sigma, edges clamped);
/// 7. rounding to 8 bits; 8. JPEG at `jpeg_quality` (decoded again and stored as PNG).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DegradationsDef {
    #[serde(default)]
    pub vignetting: [f64; 3],
    #[serde(default)]
    pub salt_probability: f64,
    #[serde(default)]
    pub pepper_probability: f64,
    #[serde(default)]
    pub noise_mean: f64,
    #[serde(default)]
    pub noise_variance: f64,
    #[serde(default)]
    pub blur_sigma_px: f64,
    #[serde(default)]
    pub jpeg_quality: Option<u8>,
}

fn one() -> f64 {
    1.0
}
fn five() -> f64 {
    5.0
}
fn sixty() -> f64 {
    60.0
}
fn fifty() -> f64 {
    50.0
}
fn quarter() -> f64 {
    0.25
}
fn road_lift() -> f64 {
    0.02
}
fn bump() -> f64 {
    0.15
}
fn gcp_margin() -> f64 {
    0.12
}
fn eight() -> u32 {
    8
}
fn ten_u32() -> u32 {
    10
}
fn segments() -> [u32; 2] {
    [48, 96]
}
fn gcp_size() -> [f64; 3] {
    [1.0, 1.0, 0.05]
}
fn grey() -> [f64; 3] {
    [0.5; 3]
}
fn sky() -> [f64; 3] {
    [0.55, 0.65, 0.8]
}
fn pinhole() -> String {
    "PINHOLE".into()
}
fn bilinear() -> TextureFilter {
    TextureFilter::Bilinear
}
fn repeat() -> TextureWrap {
    TextureWrap::Repeat
}

/// A scene file's text with `based_on = "ID"` resolved: the committed scene ID's file, presets
/// included, deep-merged under this file's keys (a variant of a scene states only what differs).
fn resolve_based_on(text: &str) -> Result<String, String> {
    let mut own: toml::Table = toml::from_str(text).map_err(|e| one_line(&e.to_string()))?;
    let Some(base_id) = own.remove("based_on") else {
        return Ok(text.to_string());
    };
    let base_id = base_id
        .as_str()
        .ok_or("`based_on` is the id of a committed scene, a string")?;
    let Some((_, base_text)) = crate::catalog::SCENE_FILES
        .iter()
        .find(|(name, _)| *name == format!("{base_id}.toml"))
    else {
        return Err(format!(
            "`based_on = \"{base_id}\"`: no committed scene has that id"
        ));
    };
    let mut merged: toml::Table = toml::from_str(base_text).map_err(|e| e.to_string())?;
    if merged.contains_key("based_on") {
        return Err(format!(
            "`based_on = \"{base_id}\"`: that scene is itself a variant"
        ));
    }
    for key in ["id", "version", "description"] {
        if !own.contains_key(key) {
            return Err(format!("a scene based on `{base_id}` sets its own `{key}`"));
        }
    }
    deep_merge(&mut merged, &own);
    toml::to_string(&merged).map_err(|e| e.to_string())
}

/// A scene file, parsed, with every preset resolved and validated.
#[derive(Debug, Clone)]
pub struct SceneFile {
    /// Where it came from (for messages).
    pub file: String,
    pub base: SceneDef,
    /// Resolved definitions by preset name.
    pub presets: BTreeMap<String, SceneDef>,
}

impl SceneFile {
    /// Parses and validates a scene file's text; `file` names it in errors.
    pub fn parse(file: &str, text: &str) -> Result<SceneFile, SceneError> {
        let err = |message: String| SceneError {
            file: file.to_string(),
            message,
        };
        let text = &resolve_based_on(text).map_err(err)?;
        let base: SceneDef = toml::from_str(text).map_err(|e| err(one_line(&e.to_string())))?;
        let problems = base.problems();
        if !problems.is_empty() {
            return Err(err(problems.join("; ")));
        }
        for p in REQUIRED_PRESETS {
            if !base.presets.contains_key(p) {
                return Err(err(format!(
                    "missing preset `[presets.{p}]` (every scene defines {})",
                    REQUIRED_PRESETS.join(", ")
                )));
            }
        }
        let mut raw: toml::Table = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        raw.remove("presets");
        let mut presets = BTreeMap::new();
        for (name, overrides) in &base.presets {
            if name.is_empty() || !name.chars().all(|c| c.is_ascii_lowercase() || c == '-') {
                return Err(err(format!("preset name `{name}` must be [a-z-]+")));
            }
            for key in ["id", "version", "description", "presets"] {
                if overrides.contains_key(key) {
                    return Err(err(format!(
                        "[presets.{name}] may not set `{key}`: it belongs to the whole scene"
                    )));
                }
            }
            let mut merged = raw.clone();
            deep_merge(&mut merged, overrides);
            let def: SceneDef =
                toml::Value::Table(merged)
                    .try_into()
                    .map_err(|e: toml::de::Error| {
                        err(format!("in [presets.{name}]: {}", one_line(&e.to_string())))
                    })?;
            let problems = def.problems();
            if !problems.is_empty() {
                return Err(err(format!("in [presets.{name}]: {}", problems.join("; "))));
            }
            presets.insert(name.clone(), def);
        }
        Ok(SceneFile {
            file: file.to_string(),
            base,
            presets,
        })
    }

    /// Reads and parses a scene file from disk.
    pub fn load(path: &Path) -> Result<SceneFile, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|e| SceneError {
            file: path.display().to_string(),
            message: format!("cannot read it: {e}"),
        })?;
        SceneFile::parse(&path.display().to_string(), &text)
    }

    pub fn id(&self) -> &str {
        &self.base.id
    }

    /// The resolved definition of one preset, or an error listing the presets there are.
    pub fn preset(&self, name: &str) -> Result<&SceneDef, SceneError> {
        self.presets.get(name).ok_or_else(|| SceneError {
            file: self.file.clone(),
            message: format!(
                "scene `{}` has no preset `{name}`; it has: {}",
                self.base.id,
                self.presets.keys().cloned().collect::<Vec<_>>().join(", ")
            ),
        })
    }

    /// sha256 (hex) of the generator version and every resolved preset's canonical JSON.
    pub fn content_hash(&self) -> String {
        let mut h = Sha256::new();
        h.update(GENERATOR_VERSION.as_bytes());
        for (name, def) in &self.presets {
            h.update(b"\0");
            h.update(name.as_bytes());
            h.update(b"\0");
            h.update(def.canonical_json().as_bytes());
        }
        hex(&h.finalize())
    }
}

impl SceneDef {
    /// The definition as JSON with sorted keys and every default present.
    pub fn canonical_json(&self) -> String {
        // serde_json's Map is a BTreeMap (no `preserve_order`), so keys come out sorted.
        let v = serde_json::to_value(self).expect("a scene definition serialises");
        serde_json::to_string(&v).expect("JSON value serialises")
    }

    /// sha256 (hex) of the generator version and this resolved definition: what one preset of
    /// the scene renders (datasets are cached by it with the seed).
    pub fn preset_hash(&self) -> String {
        let mut h = Sha256::new();
        h.update(GENERATOR_VERSION.as_bytes());
        h.update(b"\0");
        h.update(self.canonical_json().as_bytes());
        hex(&h.finalize())
    }

    /// Every out-of-range value and dangling reference, as "key `a.b` = v: allowed ...".
    pub fn problems(&self) -> Vec<String> {
        let mut c = Checks::default();
        if self.id.is_empty()
            || !self
                .id
                .chars()
                .all(|ch| ch.is_ascii_lowercase() || ch.is_ascii_digit() || ch == '-')
        {
            c.fail(format!("key `id` = {:?}: allowed [a-z0-9-]+", self.id));
        }
        c.range_u("version", self.version as f64, 1.0, 1e9);
        if self.description.trim().is_empty() || self.description.contains('\n') {
            c.fail("key `description`: allowed one non-empty line".into());
        }
        for (name, t) in &self.textures {
            let k = format!("textures.{name}");
            c.range_u(&format!("{k}.texels"), t.texels as f64, 2.0, 16384.0);
            if let Some(v) = t.texels_v {
                c.range_u(&format!("{k}.texels_v"), v as f64, 2.0, 65536.0);
            }
            c.range(&format!("{k}.contrast"), t.contrast, 0.0, 4.0);
            c.range(&format!("{k}.detail"), t.detail, 0.0, 1.0);
            if let Some(b) = t.base_cycles {
                c.range(&format!("{k}.base_cycles"), b, 0.5, 4096.0);
                if matches!(t.kind, TextureKind::Grass | TextureKind::Rock) && b.fract() != 0.0 {
                    c.fail(format!(
                        "key `{k}.base_cycles` = {b}: allowed whole numbers for a seamless tile"
                    ));
                }
            }
        }
        let mut surfaces: Vec<(String, &SurfaceDef)> = Vec::new();
        if let Some(t) = &self.terrain {
            c.range_open("terrain.size_m[0]", t.size_m[0], 0.0, 1e5);
            c.range_open("terrain.size_m[1]", t.size_m[1], 0.0, 1e5);
            c.range_open("terrain.grid_m", t.grid_m, 0.0, 1e3);
            if t.grid_m > 0.0 {
                for (i, s) in t.size_m.iter().enumerate() {
                    let cells = s / t.grid_m;
                    if (cells - cells.round()).abs() > 1e-9 || cells > 4096.0 {
                        c.fail(format!(
                            "key `terrain.size_m[{i}]` = {s}: allowed a whole multiple of grid_m ({}) of at most 4096 cells",
                            t.grid_m
                        ));
                    }
                }
            }
            c.range("terrain.relief_m", t.relief_m, 0.0, 1e3);
            c.range_open("terrain.wavelength_m", t.wavelength_m, 0.0, 1e5);
            surfaces.push(("terrain.surface".into(), &t.surface));
        }
        for (i, b) in self.boxes.iter().enumerate() {
            for (a, s) in b.size_m.iter().enumerate() {
                c.range_open(&format!("boxes[{i}].size_m[{a}]"), *s, 0.0, 1e4);
            }
            surfaces.push((format!("boxes[{i}].surface"), &b.surface));
        }
        for (i, b) in self.buildings.iter().enumerate() {
            let k = format!("buildings[{i}]");
            c.range_open(&format!("{k}.footprint_m[0]"), b.footprint_m[0], 0.0, 1e3);
            c.range_open(&format!("{k}.footprint_m[1]"), b.footprint_m[1], 0.0, 1e3);
            c.range_open(&format!("{k}.wall_height_m"), b.wall_height_m, 0.0, 1e3);
            c.range(&format!("{k}.roof_height_m"), b.roof_height_m, 0.0, 1e3);
            c.range_open(
                &format!("{k}.facade_texels_per_m"),
                b.facade_texels_per_m,
                0.0,
                1e3,
            );
            for (a, s) in b.footprint_m.iter().enumerate() {
                if s * b.facade_texels_per_m > 16384.0
                    || b.wall_height_m * b.facade_texels_per_m > 16384.0
                {
                    c.fail(format!(
                        "key `{k}.facade_texels_per_m` = {}: facade {a} needs more than 16384 texels; allowed at most 16384 / wall length",
                        b.facade_texels_per_m
                    ));
                }
            }
            surfaces.push((format!("{k}.roof"), &b.roof));
        }
        for (i, r) in self.roads.iter().enumerate() {
            let k = format!("roads[{i}]");
            c.range_open(&format!("{k}.width_m"), r.width_m, 0.0, 1e3);
            c.range_open(&format!("{k}.segment_m"), r.segment_m, 0.0, 1e3);
            c.range(&format!("{k}.lift_m"), r.lift_m, 0.0, 10.0);
            let len =
                ((r.to_m[0] - r.from_m[0]).powi(2) + (r.to_m[1] - r.from_m[1]).powi(2)).sqrt();
            if len <= 0.0 {
                c.fail(format!("key `{k}.to_m`: allowed a point other than from_m"));
            }
            surfaces.push((format!("{k}.surface"), &r.surface));
        }
        if let Some(r) = &self.room {
            c.range_open("room.half_size_m", r.half_size_m, 0.0, 1e3);
            c.range_u("room.cells", r.cells as f64, 1.0, 1024.0);
        }
        if let Some(o) = &self.object {
            c.range_open("object.radius_m", o.radius_m, 0.0, 1e3);
            c.range("object.relief", o.relief, 0.0, 0.5);
            c.range_u("object.segments[0]", o.segments[0] as f64, 4.0, 1024.0);
            c.range_u("object.segments[1]", o.segments[1] as f64, 4.0, 2048.0);
            c.range_open("object.plate_radius_m", o.plate_radius_m, 0.0, 1e3);
            surfaces.push(("object.surface".into(), &o.surface));
            surfaces.push(("object.plate".into(), &o.plate));
        }
        if let Some(g) = &self.gcps {
            c.range_u("gcps.count", g.count as f64, 1.0, 100.0);
            for (a, s) in g.size_m.iter().enumerate() {
                c.range_open(&format!("gcps.size_m[{a}]"), *s, 0.0, 100.0);
            }
            c.range(
                "gcps.height_above_ground_m",
                g.height_above_ground_m,
                0.0,
                100.0,
            );
            c.range("gcps.margin", g.margin, 0.0, 0.49);
            c.range("gcps.survey_sigma_m", g.survey_sigma_m, 0.0, 10.0);
            c.range("gcps.click_sigma_px", g.click_sigma_px, 0.0, 100.0);
            for id in &g.check {
                if *id == 0 || *id > g.count {
                    c.fail(format!(
                        "key `gcps.check` has id {id}: allowed 1..={} (the GCP count)",
                        g.count
                    ));
                }
            }
            if !matches!(self.flight, FlightDef::Grid { .. }) {
                c.fail("key `gcps`: GCPs are laid out over a grid flight's area of interest; allowed only with flight kind \"grid\"".into());
            }
        }
        let cam = &self.camera;
        c.range_u("camera.width_px", cam.width_px as f64, 16.0, 20000.0);
        c.range_u("camera.height_px", cam.height_px as f64, 16.0, 20000.0);
        c.range_open("camera.pixel_pitch_um", cam.pixel_pitch_um, 0.0, 100.0);
        c.range_open("camera.focal_mm", cam.focal_mm, 0.0, 2000.0);
        c.range_open("camera.scale", cam.scale, 0.0, 1.0);
        if (cam.width_px as f64 * cam.scale).round() < 16.0
            || (cam.height_px as f64 * cam.scale).round() < 16.0
        {
            c.fail(format!(
                "key `camera.scale` = {}: allowed at least 16 px per side after scaling",
                cam.scale
            ));
        }
        match geometry::CameraModel::from_name(&cam.model) {
            Some(m) => {
                let want = m
                    .param_names()
                    .iter()
                    .filter(|n| n.starts_with('k') || n.starts_with('p'))
                    .count();
                if cam.distortion.len() != want {
                    c.fail(format!(
                        "key `camera.distortion` has {} values: allowed exactly {want} for {} ({})",
                        cam.distortion.len(),
                        cam.model,
                        m.param_names()[m.num_params() - want..].join(", ")
                    ));
                }
                for (i, d) in cam.distortion.iter().enumerate() {
                    c.range(&format!("camera.distortion[{i}]"), *d, -1.0, 1.0);
                }
            }
            None => c.fail(format!(
                "key `camera.model` = {:?}: allowed SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV",
                cam.model
            )),
        }
        match &self.flight {
            FlightDef::Grid {
                gsd_m,
                forward_overlap,
                sidelap,
                aoi_size_m,
                gimbal_pitch_deg,
                ..
            } => {
                c.range_open("flight.gsd_m", *gsd_m, 0.0, 10.0);
                c.range("flight.forward_overlap", *forward_overlap, 0.0, 0.95);
                c.range("flight.sidelap", *sidelap, 0.0, 0.95);
                c.range_open("flight.aoi_size_m[0]", aoi_size_m[0], 0.0, 1e5);
                c.range_open("flight.aoi_size_m[1]", aoi_size_m[1], 0.0, 1e5);
                c.range("flight.gimbal_pitch_deg", *gimbal_pitch_deg, 0.0, 60.0);
            }
            FlightDef::Orbit { rings, .. } => {
                if rings.is_empty() {
                    c.fail("key `flight.rings`: allowed one or more rings".into());
                }
                for (i, r) in rings.iter().enumerate() {
                    c.range_open(&format!("flight.rings[{i}].radius_m"), r.radius_m, 0.0, 1e5);
                    c.range_u(
                        &format!("flight.rings[{i}].count"),
                        r.count as f64,
                        1.0,
                        10000.0,
                    );
                }
            }
            FlightDef::Room {
                count,
                half_range_m,
                target_jitter_m,
                ..
            } => {
                c.range_u("flight.count", *count as f64, 1.0, 10000.0);
                c.range("flight.half_range_m", *half_range_m, 0.0, 1e3);
                c.range("flight.target_jitter_m", *target_jitter_m, 0.0, 1e3);
            }
        }
        c.range(
            "pose_noise.position_sigma_m",
            self.pose_noise.position_sigma_m,
            0.0,
            100.0,
        );
        c.range(
            "pose_noise.rotation_sigma_deg",
            self.pose_noise.rotation_sigma_deg,
            0.0,
            30.0,
        );
        if let Some(g) = &self.gnss {
            c.range("gnss.sigma_m", g.sigma_m, 0.0, 100.0);
            c.range("gnss.sigma_z_m", g.sigma_z_m.unwrap_or(0.0), 0.0, 100.0);
            c.range("gnss.bias_xy_m", g.bias_xy_m, 0.0, 100.0);
            c.range("gnss.bias_z_m", g.bias_z_m, 0.0, 100.0);
            c.range(
                "gnss.drift_xy_m_per_sqrt_s",
                g.drift_xy_m_per_sqrt_s,
                0.0,
                10.0,
            );
            c.range(
                "gnss.drift_z_m_per_sqrt_s",
                g.drift_z_m_per_sqrt_s,
                0.0,
                10.0,
            );
            c.range("gnss.latency_s", g.latency_s, 0.0, 10.0);
            c.range("gnss.speed_m_s", g.speed_m_s, 0.1, 100.0);
            let stated = [g.reported_sigma_xy_m, g.reported_sigma_z_m];
            c.range(
                "gnss.reported_sigma_xy_m",
                stated[0].unwrap_or(1.0),
                1e-4,
                100.0,
            );
            c.range(
                "gnss.reported_sigma_z_m",
                stated[1].unwrap_or(1.0),
                1e-4,
                100.0,
            );
            if stated[0].is_some() != stated[1].is_some() {
                c.fail(
                    "gnss: give both reported_sigma_xy_m and reported_sigma_z_m, or neither".into(),
                );
            }
        }
        let l = &self.lighting;
        c.range("lighting.sun_start_deg", l.sun_start_deg, -89.0, 89.0);
        c.range("lighting.sun_end_deg", l.sun_end_deg, -89.0, 89.0);
        c.range("lighting.sun_intensity", l.sun_intensity, 0.0, 100.0);
        c.range("lighting.ambient", l.ambient, 0.0, 100.0);
        let r = &self.render;
        c.range_u(
            "render.samples_per_pixel",
            r.samples_per_pixel as f64,
            1.0,
            4096.0,
        );
        c.range_open("render.exposure", r.exposure, 0.0, 1e3);
        for (i, b) in r.background.iter().enumerate() {
            c.range(&format!("render.background[{i}]"), *b, 0.0, 100.0);
        }
        if let Err(e) = (renderer::RenderOptions {
            filter: r.filter,
            ..Default::default()
        })
        .check()
        {
            c.fail(format!("key `render.filter`: {e}"));
        }
        let d = &self.degradations;
        for (i, v) in d.vignetting.iter().enumerate() {
            c.range(&format!("degradations.vignetting[{i}]"), *v, -1.0, 1.0);
        }
        c.range(
            "degradations.salt_probability",
            d.salt_probability,
            0.0,
            0.5,
        );
        c.range(
            "degradations.pepper_probability",
            d.pepper_probability,
            0.0,
            0.5,
        );
        c.range("degradations.noise_mean", d.noise_mean, -0.5, 0.5);
        c.range("degradations.noise_variance", d.noise_variance, 0.0, 0.25);
        c.range("degradations.blur_sigma_px", d.blur_sigma_px, 0.0, 20.0);
        if let Some(q) = d.jpeg_quality {
            c.range_u("degradations.jpeg_quality", q as f64, 1.0, 100.0);
        }
        for (key, s) in surfaces {
            for (j, layer) in s.layers.iter().enumerate() {
                if !self.textures.contains_key(&layer.texture) {
                    c.fail(format!(
                        "key `{key}.layers[{j}].texture` = {:?}: allowed a name in [textures] ({})",
                        layer.texture,
                        self.textures.keys().cloned().collect::<Vec<_>>().join(", ")
                    ));
                }
                c.range_open(&format!("{key}.layers[{j}].tiling"), layer.tiling, 0.0, 1e4);
                c.range(&format!("{key}.layers[{j}].alpha"), layer.alpha, 0.0, 1.0);
            }
            for (i, v) in s.color.iter().enumerate() {
                c.range(&format!("{key}.color[{i}]"), *v, 0.0, 1.0);
            }
        }
        let scene_has_geometry = self.terrain.is_some()
            || !self.boxes.is_empty()
            || !self.buildings.is_empty()
            || self.room.is_some()
            || self.object.is_some();
        if !scene_has_geometry {
            c.fail(
                "the scene has no geometry: allowed terrain, boxes, buildings, room or object"
                    .into(),
            );
        }
        c.0
    }
}

#[derive(Default)]
struct Checks(Vec<String>);

impl Checks {
    fn fail(&mut self, m: String) {
        self.0.push(m);
    }
    /// Closed range [lo, hi].
    fn range(&mut self, key: &str, v: f64, lo: f64, hi: f64) {
        if !(v >= lo && v <= hi) {
            self.fail(format!("key `{key}` = {v}: allowed [{lo}, {hi}]"));
        }
    }
    /// Half-open range (lo, hi].
    fn range_open(&mut self, key: &str, v: f64, lo: f64, hi: f64) {
        if !(v > lo && v <= hi) {
            self.fail(format!("key `{key}` = {v}: allowed ({lo}, {hi}]"));
        }
    }
    /// Integer range [lo, hi].
    fn range_u(&mut self, key: &str, v: f64, lo: f64, hi: f64) {
        if !(v >= lo && v <= hi) {
            self.fail(format!("key `{key}` = {v}: allowed {lo}..={hi}"));
        }
    }
}

fn deep_merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => deep_merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// toml's messages span several lines (a source excerpt); keep them, joined, on one line.
fn one_line(s: &str) -> String {
    s.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.chars().all(|c| c == '|' || c == '^' || c == ' '))
        .collect::<Vec<_>>()
        .join(" ")
}

pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

pub use ::dataset::manifest::sha256_hex;
