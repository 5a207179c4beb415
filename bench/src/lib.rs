//! The `bench` command line's library: everything the binary does, callable from tests.
//!
//! * [`validate`]: the renderer validation experiments of the paper's section 3
//!   (`bench validate`), with the Harris detector ([`validate::harris`]) and the statistics
//!   ([`validate::stats`]) they use.
//! * [`scenes`]: `bench list` and `bench render` over the bench-scenes crate.
//! * [`score`]: `bench score` over the evaluate crate.
//! * [`reconstruct`]: `bench reconstruct`, one method on one dataset; [`ceiling`] the `truth`
//!   reference row it also makes.
//! * [`run`]: the leaderboard (`bench run`, `bench merge`, `bench sweep`): suites as data, the
//!   method adapters (rust, colmap, pycolmap, openmvg-rs) in child processes with time limits, outputs,
//!   charts, the HTML page and regression baselines; [`commands`] is its command-line face and
//!   [`interrupt`] what Ctrl-C does to it.
//! * [`scaling`]: `bench scaling`, the cost curves (time and memory against images and pixels)
//!   fitted from earlier runs' rows.

pub mod ceiling;
pub mod commands;
pub mod interrupt;
pub mod reconstruct;
pub mod run;
pub mod scaling;
pub mod scenes;
pub mod score;
pub mod validate;
