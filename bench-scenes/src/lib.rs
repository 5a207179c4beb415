//! Versioned benchmark scenes (data files), procedural generators, the UAS flight planner,
//! GCP targets, image degradations and the dataset writer.
//!
//! * [`def`]: the scene file schema (TOML), presets, validation, content hashes.
//! * [`catalog`]: the committed scenes (`bench-scenes/scenes/*.toml`, compiled in).
//! * [`noise`], [`textures`]: seeded procedural noise and textures, cached per process.
//! * [`world`]: terrain, boxes, buildings, roads, GCP targets, the checker room, a turntable
//!   object: the renderer's scene and the true mesh.
//! * [`flight`]: the flight planner (grid, oblique, cross-hatch, orbit, room) and pose noise.
//! * [`degrade`]: vignetting, salt and pepper, Gaussian noise, blur, JPEG.
//! * [`dataset`]: renders one preset and seed to a dataset folder, atomically, with a manifest.

pub mod catalog;
pub mod dataset;
pub mod def;
pub mod degrade;
pub mod flight;
pub mod gnss;
pub mod noise;
pub mod sweep;
pub mod textures;
pub mod world;

pub use def::{GENERATOR_VERSION, SceneDef, SceneError, SceneFile};
