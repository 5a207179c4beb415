//! The committed scenes, compiled into the binary so `bench list` and `bench render` work from
//! any directory, and the lookup of a scene by id or by the path of a scene file.

use crate::def::{SceneError, SceneFile};
use std::path::Path;

/// (file name, text) of every committed scene, in `bench list` order.
pub const SCENE_FILES: [(&str, &str); 9] = [
    ("uas-seed.toml", include_str!("../scenes/uas-seed.toml")),
    (
        "checker-room.toml",
        include_str!("../scenes/checker-room.toml"),
    ),
    (
        "facade-orbit.toml",
        include_str!("../scenes/facade-orbit.toml"),
    ),
    ("corridor.toml", include_str!("../scenes/corridor.toml")),
    (
        "low-texture.toml",
        include_str!("../scenes/low-texture.toml"),
    ),
    (
        "repetitive-texture.toml",
        include_str!("../scenes/repetitive-texture.toml"),
    ),
    ("turntable.toml", include_str!("../scenes/turntable.toml")),
    (
        "uas-consumer-gnss.toml",
        include_str!("../scenes/uas-consumer-gnss.toml"),
    ),
    ("uas-rtk.toml", include_str!("../scenes/uas-rtk.toml")),
];

/// The committed record of each scene's version and content hash (see the `hashes_match` test).
pub const HASHES_JSON: &str = include_str!("../scenes/hashes.json");

/// Every committed scene, parsed.
pub fn all() -> Result<Vec<SceneFile>, SceneError> {
    SCENE_FILES
        .iter()
        .map(|(name, text)| SceneFile::parse(&format!("bench-scenes/scenes/{name}"), text))
        .collect()
}

/// A committed scene by id, or a scene file by path (anything ending in `.toml`).
pub fn find(id_or_path: &str) -> Result<SceneFile, SceneError> {
    if id_or_path.ends_with(".toml") {
        return SceneFile::load(Path::new(id_or_path));
    }
    let scenes = all()?;
    let ids: Vec<String> = scenes.iter().map(|s| s.id().to_string()).collect();
    scenes
        .into_iter()
        .find(|s| s.id() == id_or_path)
        .ok_or_else(|| SceneError {
            file: id_or_path.to_string(),
            message: format!(
                "no such scene; the scenes are: {} (or give the path of a .toml scene file)",
                ids.join(", ")
            ),
        })
}
