//! One job of the matrix and how it ended: [`JobKey`] (scene, preset, seed, [`MethodSpec`]) and
//! [`Status`]. The rest of the runner reads these types; this module reads none of the runner's.

use serde::{Deserialize, Serialize};

/// `METHOD:PRESET`, for example `rust:default` or `colmap:fast`. Made by [`MethodSpec::parse`],
/// which lives in `methods.rs` beside the presets it checks.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct MethodSpec {
    pub method: String,
    pub settings: String,
}

impl MethodSpec {
    pub fn label(&self) -> String {
        format!("{}:{}", self.method, self.settings)
    }
}

impl std::fmt::Display for MethodSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.method, self.settings)
    }
}

/// One job of the matrix.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct JobKey {
    pub scene: String,
    pub preset: String,
    /// Render seed and method seed.
    pub seed: u64,
    pub method: MethodSpec,
}

impl JobKey {
    /// `scene/preset/sSEED/method:settings`: a row's name in messages and baselines.
    pub fn name(&self) -> String {
        format!(
            "{}/{}/s{}/{}",
            self.scene,
            self.preset,
            self.seed,
            self.method.label()
        )
    }

    /// A file-name-safe form of [`JobKey::name`].
    pub fn slug(&self) -> String {
        format!(
            "{}-{}-s{}-{}-{}",
            self.scene, self.preset, self.seed, self.method.method, self.method.settings
        )
    }
}

/// How a job ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Ok,
    /// Reconstructed and scored, but its error is over the suite's bound: a wrong model.
    Inaccurate,
    Failed,
    Timeout,
    /// The method is not installed here.
    Skipped,
}

impl Status {
    /// A model came back and was scored (`Ok` or `Inaccurate`).
    pub fn scored(self) -> bool {
        matches!(self, Status::Ok | Status::Inaccurate)
    }

    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Inaccurate => "inaccurate",
            Status::Failed => "failed",
            Status::Timeout => "timeout",
            Status::Skipped => "skipped",
        }
    }
}
