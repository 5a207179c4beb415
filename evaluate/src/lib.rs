//! Scoring of any reconstruction (a COLMAP model folder) against a dataset's ground truth.
//!
//! Not built yet: see issue 4. Invariant for when it is: evaluate never runs a method.
