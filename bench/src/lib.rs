//! The `bench` command line's library: everything the binary does, callable from tests.
//!
//! * [`validate`]: the renderer validation experiments of the paper's section 3
//!   (`bench validate`), with the Harris detector ([`validate::harris`]) and the statistics
//!   ([`validate::stats`]) they use.
//!
//! * [`scenes`]: `bench list` and `bench render` over the bench-scenes crate.
//! * [`score`]: `bench score` over the evaluate crate.
//!
//! Still to come (see the open issues): reconstruction adapters (`bench reconstruct`) and the leaderboard
//! (`bench run`).

pub mod scenes;
pub mod score;
pub mod validate;
