//! Cross-crate integration tests, one module per area.

mod colmap;
mod common;
mod rendering;
mod scenes;
mod scoring;
mod sfm;
mod validation;
