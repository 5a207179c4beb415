//! Stage 1: the dataset's inputs, read and checked once (`dataset::Inputs`, by
//! [`crate::pipeline::run`] or its caller): images and their
//! sizes, the nominal camera, GNSS priors, the surveyed control GCPs and their observations.

use dataset::inputs::CameraSource;
use dataset::{GcpRole, Inputs};

/// What the pipeline was given.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct InputsReport {
    pub images: usize,
    pub width: u64,
    pub height: u64,
    pub camera_source: CameraSource,
    pub gnss_priors: usize,
    /// Priors that state their accuracy (`sigma_xy_m` / `sigma_z_m`).
    pub gnss_priors_with_sigma: usize,
    pub control_gcps: usize,
    /// Held out for scoring: the pipeline reads only their label.
    pub check_gcps: usize,
    pub gcp_observations: usize,
}

/// What the pipeline was given, counted.
pub fn report(inputs: &Inputs) -> InputsReport {
    InputsReport {
        images: inputs.images.len(),
        width: inputs.camera.width,
        height: inputs.camera.height,
        camera_source: inputs.camera_source,
        gnss_priors: inputs.gnss.len(),
        gnss_priors_with_sigma: inputs
            .gnss
            .iter()
            .filter(|g| g.sigma_xy_m.is_some() || g.sigma_z_m.is_some())
            .count(),
        control_gcps: inputs
            .gcps
            .iter()
            .filter(|g| g.role == GcpRole::Control)
            .count(),
        check_gcps: inputs
            .gcps
            .iter()
            .filter(|g| g.role == GcpRole::Check)
            .count(),
        gcp_observations: inputs.observations.len(),
    }
}
