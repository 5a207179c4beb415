//! The Rust reference Structure-from-Motion pipeline: features, matching, two-view geometry,
//! RANSAC, incremental mapping, bundle adjustment, georegistration.
//!
//! Invariant: this crate sees only what a real user has (images, GNSS priors, GCP coordinates
//! and observations) and never reads ground truth.
//!
//! Stages ([`stages`], run in order by [`pipeline::run`]): the inputs read and checked by the
//! `dataset` crate; [`features`] (SIFT with RootSIFT, ORB); [`matching`] (GEMM brute force with
//! ratio test and cross check, Hamming, exhaustive / sequential / GNSS-spatial pairs);
//! [`two_view`] (E, F or H as COLMAP chooses, on [`estimators`]: 8-point F, 4-point H, 5-point
//! E, P3P, LO-RANSAC); [`mapper`] (incremental, with [`triangulation`] and [`bundle`]);
//! [`extend`] (short tracks proposed in the images that should see them) and [`refine`]
//! (least-squares matching of each track); georegistration; the final adjustment
//! with [`camera_choice`]; the COLMAP model out. [`settings`]: every option and the presets.

pub mod bundle;
pub mod camera_choice;
pub mod estimators;
pub mod extend;
pub mod features;
pub mod gnss_alignment;
pub mod guided;
pub mod image;
pub mod mapper;
pub mod matching;
pub mod pipeline;
pub mod refine;
pub mod settings;
pub mod simd;
pub mod stages;
pub mod triangulation;
pub mod two_view;
