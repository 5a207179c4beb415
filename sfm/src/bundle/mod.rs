//! Bundle adjustment: Levenberg-Marquardt on reprojection errors with analytic Jacobians
//! (`geometry::Camera::project_with_jacobians`), the points eliminated by the Schur complement
//! and the reduced camera system solved by Cholesky, dense (nalgebra) or, above
//! `BundleOptions::sparse_above` unknowns, sparse (faer), robust losses by
//! iteratively reweighted least squares, intrinsics fixed or refined per camera, GNSS
//! camera-centre priors and surveyed (GCP) point priors with their sigmas.
//!
//! Every block is fixed-size (nalgebra `SMatrix`: 2 x 6 pose Jacobians, 6 x 3 pose-point
//! couplings, intrinsics padded to 12 columns), so an iteration allocates per image and per
//! point, not per observation. The passes run in parallel by owner (each point's blocks, each
//! image's rows of the reduced system) or in fixed chunks of observations whose partial sums
//! are added in chunk order, so the result does not depend on the thread count.
//!
//! Parameterisation: a pose is updated as `R <- exp(dw) R`, `t <- t + dt` (so
//! `d p_cam / d dw = -[R X]x`); points in world coordinates. Residuals are divided by their
//! sigma (pixels for observations, metres for priors), so the cost is dimensionless.
//!
//! One concept per file: `problem` ([`Problem`], [`BundleOptions`], [`BundleReport`]),
//! `linearise` (the layout of the unknowns, the cost, each observation's residual and
//! Jacobians), `schur` (the normal equations and the points' elimination), `factor` (the
//! reduced camera system's dense or sparse Cholesky, the intrinsics' covariance), `lm` (the
//! Levenberg-Marquardt driver [`bundle_adjust`] and the structure-only [`adjust_points`]),
//! `synthetic` (the seeded problems of the tests and benchmarks).

mod factor;
mod linearise;
mod lm;
mod problem;
mod schur;
mod synthetic;
#[cfg(test)]
mod tests;

pub use lm::{adjust_points, bundle_adjust, rms_px};
pub use problem::{
    BundleOptions, BundleReport, GnssShift, IntrinsicsMode, Loss, Observation, PositionPrior,
    Problem, refined_params, residual_sigma_px,
};
pub use synthetic::{lcg, synthetic_block, synthetic_problem};
