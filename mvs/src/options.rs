//! The stereo's options: the quality level (image scale), PatchMatch and fusion, with the
//! published defaults they follow.

use serde::{Deserialize, Serialize};

/// Photoscan's dense quality levels: the images downscaled by this factor per side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Level {
    Lowest,
    Low,
    Medium,
    High,
    Ultra,
}

impl Level {
    pub const ALL: [Level; 5] = [
        Level::Lowest,
        Level::Low,
        Level::Medium,
        Level::High,
        Level::Ultra,
    ];

    /// Pixels of the full image per side of one depth-map pixel.
    pub fn downscale(self) -> u32 {
        match self {
            Level::Lowest => 16,
            Level::Low => 8,
            Level::Medium => 4,
            Level::High => 2,
            Level::Ultra => 1,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Level::Lowest => "lowest",
            Level::Low => "low",
            Level::Medium => "medium",
            Level::High => "high",
            Level::Ultra => "ultra",
        }
    }
}

/// PatchMatch stereo per reference image (COLMAP's `PatchMatchOptions`, ACMH's propagation and
/// view selection).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PatchMatchOptions {
    /// Half the matching window (px at the level); COLMAP's and ACMH's 5 is an 11 x 11.
    pub window_radius_px: usize,
    /// Every n-th pixel of the window is a sample (ACMH: 2, so 6 x 6 samples). The default
    /// 13 x 13 window at step 3 is 5 x 5 samples: the depth filter's 3 x 3 neighbours sample
    /// its 9 offset grids, so together they cover the window densely (on uas-seed
    /// full+aoi=50 at medium, 0.85 of the time of ACMH's window for the same map error).
    pub window_step_px: usize,
    /// The bilateral weight's spatial sigma (px) and colour sigma (grey levels in [0, 1]);
    /// COLMAP: the window radius and 0.2.
    pub sigma_spatial_px: f32,
    pub sigma_color: f32,
    /// The colour sigma narrows to this many times the window's median grey difference from
    /// its centre, where the surface's texture is finer than `sigma_color` (0: fixed), and
    /// not below `sigma_color_min`.
    pub sigma_color_texture: f32,
    pub sigma_color_min: f32,
    /// Source images per reference, the best by the sparse model's co-visibility and
    /// triangulation angles.
    pub max_source_views: usize,
    /// After the first iteration, the propagated candidates are costed only against the
    /// sources where the pixel's current hypothesis matches best, this many (0: all).
    pub candidate_sources: usize,
    /// Shared sparse points seen at less than this angle do not count towards a source.
    pub min_triangulation_angle_deg: f64,
    /// Photometric iterations (each a red and a black half-sweep; ACMH: 3). With
    /// coarse-to-fine they run at the coarsest scale, then `fine_iterations` at each finer one.
    pub iterations: usize,
    /// Coarse-to-fine (ACMM's multi-scale): solve at 1 / 2^`coarse_scales` of the level first,
    /// then at each doubling start from the scale below (a quarter of the cost per halving, and
    /// the coarse scales' wider windows reach across weak texture); 0 solves at the level only.
    pub coarse_scales: usize,
    pub fine_iterations: usize,
    /// The refinement trials with a random depth run only in the iterations at the coarsest
    /// scale, which search from scratch; the finer scales and the geometric pass start from a
    /// solved map and try random normals and perturbations only.
    pub random_depths_coarse_only: bool,
    /// Iterations with the geometric-consistency term after every photometric map exists
    /// (ACMM's multi-view geometric consistency; 0 turns it off).
    pub geometric_iterations: usize,
    /// Weight of the forward-backward reprojection error (px) in the cost, and the error where
    /// it is clipped (ACMM: 0.2 and 3 px).
    pub geometric_weight: f32,
    pub geometric_max_error_px: f32,
    /// The geometric pass leaves a pixel whose hypothesis reprojects within
    /// `geometric_keep_error_px` through at least this many sources' maps, and revisits the
    /// rest, where the pass is needed (0: every pixel is revisited). Revisiting every pixel
    /// only narrows noise that the depth filter and fusion average out anyway: on uas-seed
    /// full+aoi=50 at medium the cloud is the same at 0.4 of the pass's time.
    pub geometric_keep_views: usize,
    pub geometric_keep_error_px: f32,
    /// A depth is kept when its cost (1 - NCC, weighted over the selected views) is below this.
    pub filter_max_cost: f32,
    /// Depth range of the random initialisation: the sparse points' depths in the image, from
    /// this quantile to its complement, widened by `depth_margin` on either side (a fraction).
    pub depth_quantile: f64,
    pub depth_margin: f64,
}

impl PatchMatchOptions {
    /// Window samples per side.
    pub fn window_side_samples(&self) -> usize {
        2 * self.window_radius_px / self.window_step_px.max(1) + 1
    }

    /// Iterations the photometric pass runs over all its scales (the geometric pass goes on
    /// from there, at the finest perturbations).
    pub fn photometric_iterations(&self) -> usize {
        self.iterations + self.coarse_scales * self.fine_iterations
    }

    /// Refuses options the stereo cannot run, naming the key.
    pub fn check(&self) -> Result<(), String> {
        let side = self.window_side_samples();
        if side * side > crate::patch_match::MAX_WINDOW_SAMPLES {
            return Err(format!(
                "patch_match.window_radius_px = {} at window_step_px = {} makes {} samples; at most {} (raise the step or lower the radius)",
                self.window_radius_px,
                self.window_step_px,
                side * side,
                crate::patch_match::MAX_WINDOW_SAMPLES
            ));
        }
        if self.window_step_px == 0 || self.window_radius_px == 0 {
            return Err(
                "patch_match.window_radius_px and window_step_px must be at least 1".into(),
            );
        }
        if self.max_source_views == 0 {
            return Err("patch_match.max_source_views must be at least 1".into());
        }
        if !(self.sigma_spatial_px > 0.0 && self.sigma_color > 0.0) {
            return Err("patch_match.sigma_spatial_px and sigma_color must be positive".into());
        }
        if !(self.sigma_color_texture >= 0.0
            && self.sigma_color_min > 0.0
            && self.sigma_color_min <= self.sigma_color)
        {
            return Err("patch_match.sigma_color_texture must be at least 0 and sigma_color_min in (0, sigma_color]".into());
        }
        if !(0.0..0.5).contains(&self.depth_quantile) || !(self.depth_margin >= 0.0) {
            return Err(
                "patch_match.depth_quantile must be in [0, 0.5) and depth_margin at least 0".into(),
            );
        }
        Ok(())
    }
}

impl Default for PatchMatchOptions {
    fn default() -> Self {
        PatchMatchOptions {
            window_radius_px: 6,
            window_step_px: 3,
            sigma_spatial_px: 6.0,
            sigma_color: 0.2,
            sigma_color_texture: 1.5,
            sigma_color_min: 0.02,
            max_source_views: 10,
            candidate_sources: 4,
            min_triangulation_angle_deg: 1.0,
            iterations: 3,
            coarse_scales: 2,
            random_depths_coarse_only: true,
            fine_iterations: 1,
            geometric_iterations: 1,
            geometric_weight: 0.2,
            geometric_max_error_px: 3.0,
            geometric_keep_views: 3,
            geometric_keep_error_px: 0.5,
            filter_max_cost: 0.6,
            depth_quantile: 0.01,
            depth_margin: 0.25,
        }
    }
}

/// The depth-map filter before fusion (`depth_filter`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DepthFilterOptions {
    /// Half the neighbourhood (px at the level); 0 turns the filter off.
    pub radius_px: usize,
    /// A neighbour agrees when its plane meets the pixel's ray within this many of the map's
    /// robust standard deviations.
    pub max_deviations: f32,
    /// A pixel is dropped when fewer neighbours agree with it, itself included.
    pub min_agreeing: usize,
}

impl Default for DepthFilterOptions {
    fn default() -> Self {
        DepthFilterOptions {
            radius_px: 1,
            max_deviations: 3.0,
            min_agreeing: 5,
        }
    }
}

/// Fusion of the depth maps into one cloud (COLMAP's `StereoFusionOptions`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FusionOptions {
    /// A point is kept where at least this many depth maps agree, its own included.
    pub min_views: usize,
    /// Agreement: relative depth difference, reprojection error (px) and normal angle (deg);
    /// COLMAP: 1 %, 2 px and 10 deg.
    pub max_depth_error: f32,
    /// Tighter than `max_depth_error` where the maps' noise is known: two maps agree within
    /// this many of their combined relative noise (`depth_filter`'s estimate).
    pub max_depth_deviations: f32,
    pub max_reprojection_error_px: f32,
    pub max_normal_error_deg: f32,
    /// A surface point is emitted by each of the first `owners` images (by index) that agree
    /// on it, each at its own pixel: that many samplings of the surface on grids offset from
    /// one another. One sampling spaces the points a map pixel apart (4 GSD at medium), so no
    /// tolerance under half of that is met everywhere; with three, completeness at 2 GSD in
    /// uas-seed ci's AOI is 0.94 (0.65 with one) at the same std.
    pub owners: usize,
}

impl Default for FusionOptions {
    fn default() -> Self {
        FusionOptions {
            owners: 3,
            min_views: 3,
            max_depth_error: 0.01,
            max_depth_deviations: 5.0,
            max_reprojection_error_px: 2.0,
            max_normal_error_deg: 10.0,
        }
    }
}

/// Everything one dense run needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Options {
    pub level: Level,
    pub patch_match: PatchMatchOptions,
    pub depth_filter: DepthFilterOptions,
    pub fusion: FusionOptions,
    /// Seeds the per-pixel random numbers (hashed with image and pixel, so any thread count
    /// gives the same maps).
    pub seed: u64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            level: Level::Medium,
            patch_match: PatchMatchOptions::default(),
            depth_filter: DepthFilterOptions::default(),
            fusion: FusionOptions::default(),
            seed: 1,
        }
    }
}
