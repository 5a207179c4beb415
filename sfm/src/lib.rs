//! The Rust reference Structure-from-Motion pipeline: features, matching, two-view geometry,
//! RANSAC, incremental mapping, bundle adjustment, georegistration.
//!
//! Invariant: this crate sees only what a real user has (images, GNSS priors, GCP coordinates
//! and observations) and never reads ground truth.
//!
//! Built so far (issue 5 is in progress): [`image`] (grey images), [`features::sift`] and
//! [`matching`] (GEMM brute force with ratio test and cross check, binary Hamming matching,
//! exhaustive / sequential / GNSS-spatial pair selection), [`estimators`] (8-point F,
//! 4-point H, 5-point E, P3P, LO-RANSAC), [`two_view`] (COLMAP-like choice among E, F, H)
//! [`triangulation`] (multi-view DLT with cheirality, angle and reprojection checks) and
//! [`bundle`] (Levenberg-Marquardt with analytic Jacobians, Schur complement, robust losses,
//! intrinsics modes, GNSS and GCP priors) and [`refine`] (least-squares matching of each
//! track's patches to one reference before the final adjustment).

pub mod bundle;
pub mod camera_choice;
pub mod estimators;
pub mod features;
pub mod image;
pub mod mapper;
pub mod matching;
pub mod pipeline;
pub mod refine;
pub mod triangulation;
pub mod two_view;
