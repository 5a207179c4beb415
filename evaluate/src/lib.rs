//! Scoring of any reconstruction (a COLMAP model folder) against a dataset's ground truth.
//! Evaluate never runs a method.
//!
//! * [`distance`]: signed point-to-mesh distance (BVH, angle-weighted pseudo-normals).
//! * [`cloud_tree`]: a cloud in Morton order and its box tree (nearest cloud point to a sample).
//! * [`truth`]: a dataset folder's ground truth.
//! * [`score`]: poses, intrinsics, surface, check points, tracks of one reconstruction.
//! * [`precision`]: the sparse cloud's signed error by track length against the precision its
//!   own observations allow.
//! * [`figures`]: gridded maps (PNG heatmaps), signed-error histograms and a cube profile (SVG).
//! * [`chart`]: what every SVG chart shares (1-2-5 ticks, the light grid, the colour and marker
//!   of each method family, point labels clear of points, legends, the empty-chart note); the
//!   bench crate's leaderboard and sweep charts draw with it too.

pub mod chart;
pub mod cloud_tree;
pub mod distance;
pub mod figures;
pub mod precision;
pub mod score;
pub mod truth;

pub use score::{Recon, ScoreOptions, ScoreReport, score};
pub use truth::{ScoreError, Truth};
