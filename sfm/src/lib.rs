//! The Rust reference Structure-from-Motion pipeline: features, matching, two-view geometry,
//! RANSAC, incremental mapping, bundle adjustment, georegistration.
//!
//! Not built yet: see issue 5. Invariant for when it is: this crate sees only what a real user
//! has (images, GNSS priors, GCP coordinates and observations) and never reads ground truth.
