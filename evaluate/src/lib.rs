//! Scoring of any reconstruction (a COLMAP model folder) against a dataset's ground truth.
//! Evaluate never runs a method.
//!
//! * [`distance`]: signed point-to-mesh distance (BVH, angle-weighted pseudo-normals).

pub mod distance;
