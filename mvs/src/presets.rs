//! The dense presets (`mvs/presets.toml`): a quality level, the stereo's options and the sparse
//! preset whose model they densify.

use crate::options::{DepthFilterOptions, FusionOptions, Level, Options, PatchMatchOptions};
use serde::{Deserialize, Serialize};

/// The presets, compiled in.
pub const PRESETS_TOML: &str = include_str!("../presets.toml");

/// One dense preset as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DensePreset {
    /// The sparse preset (sfm/settings.toml) whose model this densifies.
    pub sparse: String,
    pub level: Level,
    #[serde(default)]
    pub patch_match: PatchMatchOptions,
    #[serde(default)]
    pub depth_filter: DepthFilterOptions,
    #[serde(default)]
    pub fusion: FusionOptions,
}

impl DensePreset {
    pub fn options(&self, seed: u64) -> Options {
        Options {
            level: self.level,
            patch_match: self.patch_match.clone(),
            depth_filter: self.depth_filter.clone(),
            fusion: self.fusion.clone(),
            seed,
        }
    }
}

/// The preset `name`, None when there is no dense preset of that name; an error when the file
/// does not parse.
pub fn find(name: &str) -> Result<Option<DensePreset>, String> {
    let all: toml::Table =
        toml::from_str(PRESETS_TOML).map_err(|e| format!("mvs/presets.toml: {e}"))?;
    match all.get(name) {
        None => Ok(None),
        Some(v) => v
            .clone()
            .try_into()
            .map(Some)
            .map_err(|e: toml::de::Error| {
                format!("mvs/presets.toml [{name}]: {}", e.to_string().trim())
            }),
    }
}

/// The names of the dense presets.
pub fn names() -> Vec<String> {
    let all: toml::Table = toml::from_str(PRESETS_TOML).expect("mvs/presets.toml parses");
    all.keys().cloned().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_level_has_a_preset() {
        for level in Level::ALL {
            let p = find(&format!("dense-{}", level.name())).unwrap().unwrap();
            assert_eq!(p.level, level);
        }
        assert_eq!(find("default").unwrap(), None);
    }
}
