//! Multi-view stereo: a depth and normal map per registered image by PatchMatch, fused into
//! one dense cloud. Reads what a user has (the dataset's images through `dataset::Inputs`
//! and a COLMAP model from any method), never `gt/`.
//!
//! Stages, each with its options and its report (`pipeline::run` calls them in order):
//! `selection` (sources and depth range per image from the sparse model), `patch_match`
//! (photometric pass over every image, then the geometric-consistency pass against the
//! neighbours' photometric maps), `depth_filter` (each depth the mean of its agreeing
//! neighbours' planes, the map's noise measured), `fusion` (agreeing maps into points). Each image is decoded
//! once and kept on disk at the level (`view`), as are the maps between the passes
//! (`depth_map`), so memory holds one reference and its sources at a time.

pub mod depth_filter;
pub mod depth_map;
pub mod fusion;
pub mod lens;
pub mod options;
pub mod patch_match;
pub mod pipeline;
pub mod presets;
mod raster_file;
pub mod selection;
pub mod synthetic;
pub mod view;

pub use options::{DepthFilterOptions, FusionOptions, Level, Options, PatchMatchOptions};
pub use pipeline::{DenseReport, run};
