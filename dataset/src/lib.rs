//! The dataset folder and the reconstruction folder, read and checked in one place
//! (`../shared/DESIGN.md` is their contract): every value typed, finite and consistent, every
//! failure one [`DatasetError`] naming the file, the line, the column and the fix.
//!
//! - [`inputs`]: what a method may read (`images/`, `priors/`, `gcp/`); never `gt/`.
//! - [`manifest`]: `manifest.json` and the sha256 check of what a reader reads.
//! - [`csv`]: the header-named CSV files.
//! - [`run_json`]: a reconstruction's `run.json`, one schema for every method.
//!
//! The truth under `gt/` is read by `evaluate` alone.

pub mod csv;
mod error;
pub mod inputs;
pub mod manifest;
pub mod run_json;

pub use error::DatasetError;
pub use inputs::{GcpObservation, GcpRole, GnssPrior, ImageFile, Inputs, SurveyedGcp};
pub use manifest::Manifest;
