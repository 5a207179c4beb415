//! `run.json` in a reconstruction folder: what every method reports of its run, in one schema.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Wall seconds per stage, as every method reports them. COLMAP verifies inside its matcher, so
/// its `verification` is 0 and `matching` holds both; its `adjustment` is the georegistration
/// (model_aligner), its bundle adjustments being inside `mapping`. The Rust pipeline's
/// `adjustment` holds its track refinement, georegistration and final adjustment.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct StageSeconds {
    pub features: f64,
    pub matching: f64,
    pub verification: f64,
    pub mapping: f64,
    pub adjustment: f64,
    /// Dense stereo (depth maps and fusion); 0 for a sparse model. `total` includes it and,
    /// for a dense preset, the sparse stages of the model it densified.
    pub dense: f64,
    pub total: f64,
}

/// `run.json`. Unknown keys are kept in `details` (a method's own stage reports, such as the
/// Rust pipeline's), so reading and writing it back loses nothing.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RunJson {
    pub method: String,
    pub settings_name: String,
    pub seed: u64,
    /// `ok`, `failed`, `timeout` or `skipped`.
    pub status: String,
    pub error: Option<String>,
    /// The model is in the dataset's world frame (the method's own georegistration).
    pub georegistered: bool,
    pub seconds: StageSeconds,
    pub images: usize,
    pub registered: usize,
    pub points: usize,
    /// Registered images of every model the mapper made, largest first (the largest is scored).
    pub models: Vec<usize>,
    /// Peak resident memory (MiB), where known.
    pub peak_memory_mib: Option<f64>,
    pub tool_version: Option<String>,
    #[serde(flatten)]
    pub details: BTreeMap<String, serde_json::Value>,
}

impl RunJson {
    /// `DIR/run.json`, if it is there and parses.
    pub fn read(dir: &Path) -> Result<RunJson, String> {
        let path = dir.join("run.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Writes `DIR/run.json` atomically.
    pub fn write(&self, dir: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        let text = serde_json::to_string_pretty(self).expect("run.json serialises");
        geometry::colmap::write_atomic(&dir.join("run.json"), text.as_bytes())
    }
}
