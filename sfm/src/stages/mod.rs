//! The pipeline's stages in the order they run, each a function of its inputs and the run's
//! [`Settings`](crate::settings::Settings), returning what the next stage needs and a report
//! for `run.json` (as COLMAP's controllers): [`inputs`], [`extraction`], [`matching`],
//! [`verification`], [`mapping`], [`refinement`], [`georegistration`],
//! [`final_adjustment`], [`export`]. [`block`] is the adjustment problem the last four share;
//! [`gnss_accuracy`] how much its GNSS priors are trusted; [`depth_outliers`] the points the
//! final filter drops for a depth their neighbours contradict.

pub mod block;
pub mod depth_outliers;
pub mod export;
pub mod extraction;
pub mod final_adjustment;
pub mod georegistration;
pub mod gnss_accuracy;
pub mod inputs;
pub mod mapping;
pub mod matching;
pub mod refinement;
pub mod verification;
