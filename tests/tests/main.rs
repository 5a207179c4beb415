//! Cross-crate integration tests, one module per area.

mod ceiling;
mod colmap;
mod common;
mod dense;
mod rendering;
mod scenes;
mod scoring;
mod sfm;
mod validation;
