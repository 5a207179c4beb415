//! Versioned benchmark scenes (data files), procedural generators, the UAS flight planner,
//! GCP targets, image degradations and the dataset writer.
//!
//! Not built yet: see issue 3. The crate exists so the workspace has its final layout; it holds
//! no code that pretends to work.
