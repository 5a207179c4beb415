//! The `bench` command line's library: everything the binary does, callable from tests.
//!
//! * [`validate`]: the renderer validation experiments of the paper's section 3
//!   (`bench validate`), with the Harris detector ([`validate::harris`]) and the statistics
//!   ([`validate::stats`]) they use.
//!
//! Still to come (see the open issues): scenes and datasets (`bench list`, `bench render`),
//! reconstruction adapters (`bench reconstruct`), scoring (`bench score`) and the leaderboard
//! (`bench run`).

pub mod validate;
