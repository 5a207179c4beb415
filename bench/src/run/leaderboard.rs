//! Leaderboard rows, their metrics, aggregation over seeds and the ranked tables.
//!
//! Ranking (per scene): rows that registered every image first, then by the headline error:
//! the check-point RMSE where the scene has check points (what a surveyor is judged by), else
//! the Sim3-aligned camera-centre RMSE; rows with an inaccurate run (a scored model whose error
//! is over the suite's bound, `Row::judge`) after every accurate one; failures last. Time is not
//! part of the rank: it is the other axis of the speed-against-accuracy chart.

use super::job::{JobKey, Status};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One job's result: every metric, flat (one CSV column each).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// `scene/preset/sSEED/method:settings`.
    pub name: String,
    pub scene: String,
    pub scene_version: u32,
    pub preset: String,
    pub seed: u64,
    pub method: String,
    pub settings: String,
    pub status: Status,
    pub error: Option<String>,
    /// What ran: `COLMAP 3.8 ...`, `pycolmap 4.2.1`, `rust (bench 0.1.0)`.
    pub tool: Option<String>,
    /// Wall seconds, whole job (the method's processes, not rendering or scoring).
    pub time_s: Option<f64>,
    pub features_s: Option<f64>,
    pub matching_s: Option<f64>,
    pub verification_s: Option<f64>,
    pub mapping_s: Option<f64>,
    pub adjustment_s: Option<f64>,
    /// Dense stereo (a dense preset's row; its `time_s` includes its sparse model's stages).
    #[serde(default)]
    pub dense_s: Option<f64>,
    /// Points of the dense cloud; a dense row's surface and accuracy columns are its.
    #[serde(default)]
    pub dense_points: Option<usize>,
    /// Peak resident memory of the method's largest process (MiB).
    pub peak_memory_mib: Option<f64>,
    pub images: Option<usize>,
    pub registered: Option<usize>,
    pub points: Option<usize>,
    /// Image observations of those points.
    pub observations: Option<usize>,
    pub gsd_m: Option<f64>,
    pub centre_rmse_m: Option<f64>,
    pub centre_rmse_gsd: Option<f64>,
    pub centre_median_m: Option<f64>,
    pub rotation_median_deg: Option<f64>,
    /// Camera centres in the method's own world frame (georegistered methods only).
    pub georegistered_centre_rmse_m: Option<f64>,
    pub auc_5cm: Option<f64>,
    pub auc_20cm: Option<f64>,
    pub focal_error_pct: Option<f64>,
    pub surface_rmse_m: Option<f64>,
    pub surface_mean_m: Option<f64>,
    pub surface_std_m: Option<f64>,
    pub surface_median_abs_m: Option<f64>,
    /// Accuracy, completeness and F-score at a tolerance of 2 GSD.
    pub accuracy_2gsd: Option<f64>,
    pub completeness_2gsd: Option<f64>,
    pub f_score_2gsd: Option<f64>,
    /// The signed error's mean and std inside and outside the scene's area of interest.
    pub surface_mean_aoi_m: Option<f64>,
    pub surface_std_aoi_m: Option<f64>,
    pub surface_mean_outside_aoi_m: Option<f64>,
    pub surface_std_outside_aoi_m: Option<f64>,
    /// Accuracy and completeness at 2 GSD inside the scene's area of interest.
    pub accuracy_2gsd_aoi: Option<f64>,
    pub completeness_2gsd_aoi: Option<f64>,
    pub check_rmse_m: Option<f64>,
    pub check_rmse_gsd: Option<f64>,
    pub check_rmse_z_m: Option<f64>,
    pub reprojection_median_px: Option<f64>,
    pub reprojection_mean_px: Option<f64>,
    /// Folder of this row's figures, relative to the output folder.
    pub figures: Option<String>,
    /// The job's cache key (sha256 of its code, settings, dataset, job and tool version), by
    /// which `--reuse` takes the row into another run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub key: Option<String>,
    /// The per-job time limit the row ran under (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_limit_s: Option<f64>,
    /// Per control and check point: error, projections, reprojection error (Metashape's
    /// "Control points" / "Check points" tables). In leaderboard.json, not in the CSV.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gcp_points: Vec<evaluate::score::CheckPoint>,
}

impl Row {
    /// A row with the job's identity and nothing measured.
    pub fn new(job: &JobKey, scene_version: u32, status: Status, error: Option<String>) -> Row {
        Row {
            name: job.name(),
            scene: job.scene.clone(),
            scene_version,
            preset: job.preset.clone(),
            seed: job.seed,
            method: job.method.method.clone(),
            settings: job.method.settings.clone(),
            status,
            error,
            tool: None,
            time_s: None,
            features_s: None,
            matching_s: None,
            verification_s: None,
            mapping_s: None,
            adjustment_s: None,
            dense_s: None,
            dense_points: None,
            peak_memory_mib: None,
            images: None,
            registered: None,
            points: None,
            observations: None,
            gsd_m: None,
            centre_rmse_m: None,
            centre_rmse_gsd: None,
            centre_median_m: None,
            rotation_median_deg: None,
            georegistered_centre_rmse_m: None,
            auc_5cm: None,
            auc_20cm: None,
            focal_error_pct: None,
            surface_rmse_m: None,
            surface_mean_m: None,
            surface_std_m: None,
            surface_median_abs_m: None,
            accuracy_2gsd: None,
            completeness_2gsd: None,
            f_score_2gsd: None,
            surface_mean_aoi_m: None,
            surface_std_aoi_m: None,
            surface_mean_outside_aoi_m: None,
            surface_std_outside_aoi_m: None,
            accuracy_2gsd_aoi: None,
            completeness_2gsd_aoi: None,
            check_rmse_m: None,
            check_rmse_gsd: None,
            check_rmse_z_m: None,
            reprojection_median_px: None,
            reprojection_mean_px: None,
            figures: None,
            key: None,
            time_limit_s: None,
            gcp_points: Vec::new(),
        }
    }

    /// `method:settings`.
    pub fn label(&self) -> String {
        format!("{}:{}", self.method, self.settings)
    }

    /// Fills the accuracy columns from a score report.
    pub fn set_scores(&mut self, r: &evaluate::ScoreReport) {
        self.images = Some(r.images);
        self.registered = Some(r.registered);
        self.points = Some(r.points);
        self.gsd_m = Some(r.gsd_m);
        self.centre_rmse_m = r.camera_center_rmse_m;
        self.centre_rmse_gsd = r.camera_center_rmse_gsd;
        self.centre_median_m = r.camera_center_median_m;
        self.rotation_median_deg = r.rotation_error_median_deg;
        self.georegistered_centre_rmse_m = r
            .georegistered
            .as_ref()
            .and_then(|g| g.camera_center_rmse_m);
        self.auc_5cm = r.auc.get("0.05").copied();
        self.auc_20cm = r.auc.get("0.2").copied();
        self.focal_error_pct = r.intrinsics.first().map(|i| i.focal_error_pct);
        // A dense row's cloud is its dense one.
        let (point_to_mesh, surface, inside_aoi) = match &r.dense {
            Some(d) => {
                self.dense_points = Some(d.points);
                (&d.point_to_mesh, &d.surface, &d.surface_inside_aoi)
            }
            None => (&r.point_to_mesh, &r.surface, &r.surface_inside_aoi),
        };
        if let Some(p) = point_to_mesh {
            self.surface_rmse_m = Some(p.all.rmse_m);
            self.surface_mean_m = Some(p.all.mean_m);
            self.surface_std_m = Some(p.all.std_m);
            self.surface_median_abs_m = Some(p.all.median_abs_m);
            self.surface_mean_aoi_m = p.inside_aoi.as_ref().map(|d| d.mean_m);
            self.surface_std_aoi_m = p.inside_aoi.as_ref().map(|d| d.std_m);
            self.surface_mean_outside_aoi_m = p.outside_aoi.as_ref().map(|d| d.mean_m);
            self.surface_std_outside_aoi_m = p.outside_aoi.as_ref().map(|d| d.std_m);
        }
        if let Some(s) = surface.iter().find(|s| s.tolerance_gsd == 2.0) {
            self.accuracy_2gsd = Some(s.accuracy);
            self.completeness_2gsd = Some(s.completeness);
            self.f_score_2gsd = Some(s.f_score);
        }
        if let Some(s) = inside_aoi.iter().flatten().find(|s| s.tolerance_gsd == 2.0) {
            self.accuracy_2gsd_aoi = Some(s.accuracy);
            self.completeness_2gsd_aoi = Some(s.completeness);
        }
        if let Some(c) = &r.check_points {
            self.check_rmse_m = Some(c.rmse_m);
            self.check_rmse_gsd = Some(c.rmse_m / r.gsd_m);
            self.check_rmse_z_m = Some(c.rmse_z_m);
        }
        self.gcp_points = r.gcp_points.clone();
        if let Some(t) = &r.tracks {
            self.reprojection_median_px = Some(t.reprojection_error_median_px);
            self.observations = Some(t.observations);
            self.reprojection_mean_px = Some(t.reprojection_error_mean_px);
        }
    }

    /// Marks a scored row as `Inaccurate`, with the reason, when its camera-centre or
    /// check-point RMSE exceeds `bound_gsd` GSD (a model that registered the images but is
    /// wrong is not a result), or when it is degenerate: fewer observations than unknowns, or
    /// no error measured (too few or collinear cameras for a similarity to the truth). Other
    /// rows are left as they are.
    pub fn judge(&mut self, bound_gsd: f64) {
        if self.status != Status::Ok {
            return;
        }
        // Fewer equations than unknowns: the adjustment fits anything, to 0.00 px (pycolmap's
        // global mapper on checker-room standard: 96 observations for 42 images, 28 points).
        if let (Some(obs), Some(images), Some(points)) =
            (self.observations, self.registered, self.points)
            && 2 * obs < 6 * images + 3 * points
        {
            self.status = Status::Inaccurate;
            self.error = Some(format!(
                "degenerate: {obs} observations cannot fix {images} images and {points} points \
                 (2 x {obs} < 6 x {images} + 3 x {points})"
            ));
            return;
        }
        // Too few images to align to the truth: no error exists to rank it by (openmvg-rs's
        // incremental engine on checker-room standard: 2 of 48 images, once ranked first).
        if let (Some(images), None, None) = (self.registered, self.centre_rmse_m, self.check_rmse_m)
        {
            self.status = Status::Inaccurate;
            self.error = Some(if images < 3 {
                format!(
                    "degenerate: {images} registered image(s) cannot be aligned to the true \
                     cameras (a similarity needs 3), so no error is measured"
                )
            } else {
                format!(
                    "degenerate: the {images} registered cameras fix no similarity to the true \
                     ones (collinear centres?), so no error is measured"
                )
            });
            return;
        }
        let over = [
            ("camera-centre", self.centre_rmse_gsd),
            ("check-point", self.check_rmse_gsd),
        ]
        .into_iter()
        .find_map(|(what, v)| v.filter(|&e| e > bound_gsd).map(|e| (what, e)));
        if let Some((what, e)) = over {
            self.status = Status::Inaccurate;
            self.error = Some(format!(
                "{what} RMSE {e:.1} GSD, over the suite's bound of {bound_gsd} GSD"
            ));
        }
    }

    /// Every image registered.
    pub fn complete(&self) -> bool {
        self.status.scored()
            && matches!((self.registered, self.images), (Some(r), Some(i)) if i > 0 && r == i)
    }

    /// The error a row is ranked by (m): check points where there are any, else camera centres.
    pub fn headline_error_m(&self) -> Option<f64> {
        self.check_rmse_m.or(self.centre_rmse_m)
    }

    /// The row as a key -> value map of its numeric metrics.
    pub fn metric(&self, key: &str) -> Option<f64> {
        METRICS
            .iter()
            .find(|m| m.key == key)
            .and_then(|m| (m.get)(self))
    }
}

/// A numeric column: its key, how to print it, which way is better.
pub struct Metric {
    pub key: &'static str,
    pub label: &'static str,
    pub lower_is_better: bool,
    pub get: fn(&Row) -> Option<f64>,
}

macro_rules! m {
    ($key:literal, $label:literal, $lower:expr, $f:expr) => {
        Metric {
            key: $key,
            label: $label,
            lower_is_better: $lower,
            get: $f,
        }
    };
}

/// Every numeric column, in table order.
pub const METRICS: &[Metric] = &[
    m!("time_s", "time (s)", true, |r| r.time_s),
    m!("peak_memory_mib", "peak memory (MiB)", true, |r| r
        .peak_memory_mib),
    m!(
        "registered_fraction",
        "registered",
        false,
        |r| match (r.registered, r.images) {
            (Some(a), Some(b)) if b > 0 => Some(a as f64 / b as f64),
            _ => None,
        }
    ),
    m!("points", "points", false, |r| r.points.map(|p| p as f64)),
    m!("dense_s", "dense time (s)", true, |r| r.dense_s),
    // The points a row's surface columns score: its dense cloud's, else its sparse points.
    m!("cloud_points", "cloud points", false, |r| r
        .dense_points
        .or(r.points)
        .map(|p| p as f64)),
    m!("centre_rmse_m", "centre RMSE (m)", true, |r| r
        .centre_rmse_m),
    m!("centre_rmse_gsd", "centre RMSE (GSD)", true, |r| r
        .centre_rmse_gsd),
    m!("rotation_median_deg", "rotation median (deg)", true, |r| r
        .rotation_median_deg),
    m!(
        "georegistered_centre_rmse_m",
        "georeferenced centre RMSE (m)",
        true,
        |r| r.georegistered_centre_rmse_m
    ),
    m!("focal_error_pct", "focal error (%)", true, |r| r
        .focal_error_pct
        .map(f64::abs)),
    m!("surface_rmse_m", "surface RMSE (m)", true, |r| r
        .surface_rmse_m),
    m!("surface_mean_m", "surface mean (m)", true, |r| r
        .surface_mean_m
        .map(f64::abs)),
    m!("surface_std_m", "surface std (m)", true, |r| r
        .surface_std_m),
    // The signed mean as it is (Table 6's "mean"; `surface_mean_m` above is its magnitude).
    m!(
        "surface_mean_signed_m",
        "surface signed mean (m)",
        true,
        |r| r.surface_mean_m
    ),
    m!(
        "surface_median_abs_m",
        "surface median |error| (m)",
        true,
        |r| r.surface_median_abs_m
    ),
    m!(
        "surface_mean_aoi_m",
        "signed mean in the AOI (m)",
        true,
        |r| r.surface_mean_aoi_m
    ),
    m!(
        "surface_std_aoi_m",
        "signed std in the AOI (m)",
        true,
        |r| r.surface_std_aoi_m
    ),
    m!(
        "surface_mean_outside_aoi_m",
        "signed mean outside the AOI (m)",
        true,
        |r| r.surface_mean_outside_aoi_m
    ),
    m!(
        "surface_std_outside_aoi_m",
        "signed std outside the AOI (m)",
        true,
        |r| r.surface_std_outside_aoi_m
    ),
    m!("f_score_2gsd", "F @ 2 GSD", false, |r| r.f_score_2gsd),
    m!(
        "completeness_2gsd_aoi",
        "completeness @ 2 GSD in the AOI",
        false,
        |r| r.completeness_2gsd_aoi
    ),
    m!("check_rmse_m", "check-point RMSE (m)", true, |r| r
        .check_rmse_m),
    m!("check_rmse_gsd", "check-point RMSE (GSD)", true, |r| r
        .check_rmse_gsd),
    m!(
        "reprojection_mean_px",
        "reprojection mean (px)",
        true,
        |r| r.reprojection_mean_px
    ),
];

/// The rows of one scene and one method:settings over seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Aggregate {
    pub scene: String,
    pub preset: String,
    pub label: String,
    pub runs: usize,
    /// Runs that did not give an accurate model (failed, timed out, skipped or inaccurate).
    pub failures: usize,
    pub failure_rate: f64,
    /// Runs scored (accurate or not): the metrics' means are over these.
    pub scored: usize,
    /// Some run was scored but inaccurate.
    pub inaccurate: bool,
    /// Every image registered in every run.
    pub complete: bool,
    /// Statuses of the runs ("ok", "failed: reason", ...), one per seed.
    pub statuses: Vec<String>,
    /// Per metric: mean over the scored runs and, with two or more, a bootstrap 95 %
    /// interval of that mean.
    pub metrics: BTreeMap<String, Estimate>,
    /// 1, 2, ... per scene; 0 for the reference row (`truth:ceiling`), which is not ranked.
    pub rank: usize,
    /// Not slower *and* less accurate than another row of the scene.
    pub pareto: bool,
    /// The row is the scene's reference (`truth:ceiling`), not a method.
    pub reference: bool,
    /// The headline error as a multiple of the reference row's same error on this scene.
    pub ceiling_multiple: Option<f64>,
    pub figures: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Estimate {
    pub mean: f64,
    pub ci95: Option<[f64; 2]>,
    pub n: usize,
}

/// Percentile bootstrap of the mean (2000 resamples, seeded: the interval is reproducible).
pub fn bootstrap_ci(values: &[f64], seed: u64) -> Option<[f64; 2]> {
    let n = values.len();
    if n < 2 {
        return None;
    }
    let mut rng = StdRng::seed_from_u64(seed);
    let mut means: Vec<f64> = (0..2000)
        .map(|_| (0..n).map(|_| values[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    Some([means[49], means[1949]])
}

impl Aggregate {
    /// A metric as text: the mean with `digits` decimals, then its 95 % interval (if any)
    /// passed through `interval` (markup for the page, none for Markdown); "-" if absent.
    pub fn estimate_text(
        &self,
        key: &str,
        digits: usize,
        interval: impl Fn(String) -> String,
    ) -> String {
        match self.metrics.get(key) {
            None => "-".into(),
            Some(e) => match e.ci95 {
                Some([lo, hi]) => format!(
                    "{:.digits$} {}",
                    e.mean,
                    interval(format!("[{lo:.digits$}, {hi:.digits$}]"))
                ),
                None => format!("{:.digits$}", e.mean),
            },
        }
    }

    /// The "registered" cell: mean registered images over seeds out of the scene's images
    /// (taken from `rows`), or "-" when no run got that far.
    pub fn registered_cell(&self, rows: &[Row]) -> String {
        let images = rows
            .iter()
            .find(|r| r.scene == self.scene && r.label() == self.label && r.images.is_some())
            .and_then(|r| r.images);
        match (self.get("registered_fraction"), images) {
            (Some(f), Some(n)) => format!("{:.0}/{n}", f * n as f64),
            _ => "-".into(),
        }
    }

    /// The status cell: "ok", or the first failure's reason (with "k/n failed; " in front when
    /// there are several seeds).
    pub fn status_summary(&self) -> String {
        if self.failures == 0 {
            return "ok".into();
        }
        let first = self
            .statuses
            .iter()
            .find(|s| s.as_str() != "ok")
            .cloned()
            .unwrap_or_default();
        if self.runs > 1 {
            format!("{}/{} failed; {first}", self.failures, self.runs)
        } else {
            first
        }
    }

    /// The rank cell: "ref" for the reference row; rows without an accurate run (failed, or
    /// inaccurate: listed after the accurate ones, failures last) are not numbered.
    pub fn rank_cell(&self) -> String {
        if self.reference {
            "ref".into()
        } else if self.failures == self.runs {
            "-".into()
        } else {
            self.rank.to_string()
        }
    }

    pub fn get(&self, key: &str) -> Option<f64> {
        self.metrics.get(key).map(|e| e.mean)
    }

    pub fn headline_error_m(&self) -> Option<f64> {
        self.get(self.headline_key()?)
    }

    /// The metric the headline error is: check-point RMSE where there is one, else the
    /// camera-centre RMSE.
    pub fn headline_key(&self) -> Option<&'static str> {
        ["check_rmse_m", "centre_rmse_m"]
            .into_iter()
            .find(|k| self.metrics.contains_key(*k))
    }

    /// The "x ceiling" cell: the headline error as a multiple of the reference row's.
    pub fn ceiling_cell(&self) -> String {
        match (self.reference, self.ceiling_multiple) {
            (true, _) if self.scored > 0 => "1".into(),
            (true, _) => "-".into(),
            (false, Some(m)) if m >= 100.0 => format!("{m:.0}"),
            (false, Some(m)) => format!("{m:.1}"),
            (false, None) => "-".into(),
        }
    }
}

/// Is `label` (METHOD:PRESET) a reference row rather than a method?
pub fn is_reference(label: &str) -> bool {
    label.split(':').next() == Some(super::methods::REFERENCE)
}

/// Groups rows by (scene, preset, method:settings), in first-seen order, and ranks each scene.
pub fn aggregate(rows: &[Row]) -> Vec<Aggregate> {
    let mut groups: Vec<(String, String, String, Vec<&Row>)> = Vec::new();
    for r in rows {
        let label = r.label();
        match groups
            .iter_mut()
            .find(|g| g.0 == r.scene && g.1 == r.preset && g.2 == label)
        {
            Some(g) => g.3.push(r),
            None => groups.push((r.scene.clone(), r.preset.clone(), label, vec![r])),
        }
    }
    let mut out: Vec<Aggregate> = groups
        .into_iter()
        .map(|(scene, preset, label, rs)| {
            let ok: Vec<&&Row> = rs.iter().filter(|r| r.status.scored()).collect();
            let mut metrics = BTreeMap::new();
            for (k, m) in METRICS.iter().enumerate() {
                let v: Vec<f64> = ok.iter().filter_map(|r| (m.get)(r)).collect();
                if v.is_empty() {
                    continue;
                }
                let mean = v.iter().sum::<f64>() / v.len() as f64;
                metrics.insert(
                    m.key.to_string(),
                    Estimate {
                        mean,
                        ci95: bootstrap_ci(&v, k as u64),
                        n: v.len(),
                    },
                );
            }
            let failures = rs.iter().filter(|r| r.status != Status::Ok).count();
            Aggregate {
                statuses: rs
                    .iter()
                    .map(|r| match &r.error {
                        Some(e) if r.status != Status::Ok => {
                            format!("{}: {e}", r.status.name())
                        }
                        _ => r.status.name().to_string(),
                    })
                    .collect(),
                complete: !rs.is_empty() && rs.iter().all(|r| r.complete()),
                runs: rs.len(),
                failures,
                failure_rate: failures as f64 / rs.len() as f64,
                scored: ok.len(),
                inaccurate: rs.iter().any(|r| r.status == Status::Inaccurate),
                figures: rs.iter().find_map(|r| r.figures.clone()),
                scene,
                preset,
                reference: is_reference(&label),
                label,
                metrics,
                rank: 0,
                pareto: false,
                ceiling_multiple: None,
            }
        })
        .collect();
    rank(&mut out);
    against_ceiling(&mut out);
    out
}

/// Each method's headline error as a multiple of its scene's reference row's same metric.
fn against_ceiling(aggs: &mut [Aggregate]) {
    let ceilings: Vec<(String, String, BTreeMap<String, Estimate>)> = aggs
        .iter()
        .filter(|a| a.reference && a.scored > 0)
        .map(|a| (a.scene.clone(), a.preset.clone(), a.metrics.clone()))
        .collect();
    for a in aggs.iter_mut().filter(|a| !a.reference) {
        let Some(key) = a.headline_key() else {
            continue;
        };
        let ceiling = ceilings
            .iter()
            .find(|(sc, pr, _)| *sc == a.scene && *pr == a.preset)
            .and_then(|(_, _, m)| m.get(key))
            .map(|e| e.mean);
        a.ceiling_multiple = match (a.get(key), ceiling) {
            (Some(e), Some(c)) if c > 0.0 => Some(e / c),
            _ => None,
        };
    }
}

fn rank(aggs: &mut [Aggregate]) {
    let scenes: Vec<String> = {
        let mut s: Vec<String> = Vec::new();
        for a in aggs.iter() {
            if !s.contains(&a.scene) {
                s.push(a.scene.clone());
            }
        }
        s
    };
    for scene in scenes {
        let mut idx: Vec<usize> = (0..aggs.len())
            .filter(|&i| aggs[i].scene == scene && !aggs[i].reference)
            .collect();
        let key = |a: &Aggregate| {
            (
                a.scored == 0,
                a.inaccurate,
                !a.complete,
                a.headline_error_m().unwrap_or(f64::INFINITY),
            )
        };
        idx.sort_by(|&i, &j| {
            let (a, b) = (key(&aggs[i]), key(&aggs[j]));
            a.0.cmp(&b.0)
                .then(a.1.cmp(&b.1))
                .then(a.2.cmp(&b.2))
                .then(a.3.total_cmp(&b.3))
                .then(aggs[i].label.cmp(&aggs[j].label))
        });
        for (r, &i) in idx.iter().enumerate() {
            aggs[i].rank = r + 1;
        }
        // Pareto front over (time, headline error) among the accurate rows that registered
        // every image.
        let pts: Vec<(usize, f64, f64)> = idx
            .iter()
            .filter(|&&i| aggs[i].complete && !aggs[i].inaccurate)
            .filter_map(|&i| Some((i, aggs[i].get("time_s")?, aggs[i].headline_error_m()?)))
            .collect();
        for &(i, t, e) in &pts {
            aggs[i].pareto = !pts
                .iter()
                .any(|&(j, t2, e2)| j != i && t2 <= t && e2 <= e && (t2 < t || e2 < e));
        }
    }
}

/// The aggregates grouped by scene (scenes in first-seen order), each group sorted by rank.
pub fn by_scene(aggs: &[Aggregate]) -> Vec<(&str, Vec<&Aggregate>)> {
    let mut out: Vec<(&str, Vec<&Aggregate>)> = Vec::new();
    for a in aggs {
        match out.iter_mut().find(|(s, _)| *s == a.scene) {
            Some((_, v)) => v.push(a),
            None => out.push((&a.scene, vec![a])),
        }
    }
    for (_, v) in out.iter_mut() {
        v.sort_by_key(|a| a.rank);
    }
    out
}

fn fmt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

fn fmt_est(a: &Aggregate, key: &str, digits: usize) -> String {
    a.estimate_text(key, digits, |i| i)
}

/// `leaderboard.md`: one ranked table per scene.
pub fn markdown(
    suite: &str,
    rows: &[Row],
    aggs: &[Aggregate],
    notes: &[String],
    tables: &[String],
) -> String {
    let mut s = format!(
        "# Leaderboard: suite `{suite}`\n\n\
         Ranked per scene: accurate rows first (an inaccurate row's model is over the suite's \
         error bound, or degenerate), rows that registered every image first, then by the headline error \
         (check-point RMSE where the scene has check points, else the Sim3-aligned camera-centre \
         RMSE). Time is wall seconds of the method alone on this machine; compare times within \
         one run only. `*` marks the Pareto front of time against headline error. Brackets: \
         bootstrap 95 % interval over seeds. `ref` is the reference row `truth:ceiling`, not a \
         method: the true cameras and surface points observed with the renderer's feature \
         noise and adjusted with the dataset's own GNSS fixes and GCP clicks, so its error is \
         what the metrics allow; `x ceiling` is each row's headline error as a multiple of the \
         reference's.\n\n"
    );
    for n in notes {
        s += &format!("- {n}\n");
    }
    if !notes.is_empty() {
        s += "\n";
    }
    for (scene, these) in by_scene(aggs) {
        let gsd = rows
            .iter()
            .find(|r| r.scene == scene && r.gsd_m.is_some())
            .and_then(|r| r.gsd_m);
        s += &format!(
            "## {scene} ({}{})\n\n",
            these[0].preset,
            gsd.map_or(String::new(), |g| format!(", GSD {g:.4} m"))
        );
        if these.iter().all(|a| a.reference || a.failures == a.runs) {
            s += "No method is accurate on this scene: every row failed or is inaccurate.\n\n";
        }
        for t in tables {
            if t == "table6" {
                s += &table6(&these);
            }
        }
        if !tables.iter().any(|t| t == "ranking") {
            continue;
        }
        s += "| rank | method | time (s) | registered | centre RMSE (m) | centre RMSE (GSD) | surface RMSE (m) | check-point RMSE (m) | x ceiling | reproj. mean (px) | status |\n";
        s += "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---|\n";
        for a in these {
            let status: String = a
                .status_summary()
                .replace('|', "/")
                .chars()
                .take(160)
                .collect();
            s += &format!(
                "| {}{} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                a.rank_cell(),
                if a.pareto { " *" } else { "" },
                a.label,
                fmt_est(a, "time_s", 1),
                a.registered_cell(rows),
                fmt_est(a, "centre_rmse_m", 4),
                fmt_est(a, "centre_rmse_gsd", 2),
                fmt_est(a, "surface_rmse_m", 3),
                fmt_est(a, "check_rmse_m", 4),
                a.ceiling_cell(),
                fmt_est(a, "reprojection_mean_px", 2),
                status
            );
        }
        s += "\n";
    }
    if tables.iter().any(|t| t == "ranking") {
        let methods: Vec<Aggregate> = aggs.iter().filter(|a| !a.reference).cloned().collect();
        let method_rows: Vec<Row> = rows
            .iter()
            .filter(|r| !is_reference(&r.label()))
            .cloned()
            .collect();
        s += &per_method(&methods);
        s += &super::compare::markdown_against_best(
            &method_rows,
            super::compare::MIN_EFFECT_GSD,
            super::suite::INACCURATE_ABOVE_GSD,
        );
    }
    s
}

/// Each method family by its best setting on each scene (its highest-ranked accurate row): a
/// peer is judged by the best of the settings the suite ran, not by the one chosen for time.
fn per_method(aggs: &[Aggregate]) -> String {
    let scenes: Vec<String> = by_scene(aggs)
        .into_iter()
        .map(|(s, _)| s.to_string())
        .collect();
    let mut families: Vec<String> = Vec::new();
    for a in aggs {
        let f = a.label.split(':').next().unwrap_or_default().to_string();
        if !families.contains(&f) {
            families.push(f);
        }
    }
    if families.len() < 2 && aggs.iter().all(|a| a.label == aggs[0].label) {
        return String::new();
    }
    let mut s = String::from(
        "## Per method: its best setting on each scene\n\n\
         The headline error (GSD) of each method's highest-ranked accurate row, with its rank \
         and setting; `-` where none of its settings is accurate.\n\n| method |",
    );
    for sc in &scenes {
        s += &format!(" {sc} |");
    }
    s += " accurate scenes |
|---|";
    for _ in &scenes {
        s += "---|";
    }
    s += "---:|
";
    for f in &families {
        s += &format!("| {f} |");
        let mut accurate = 0;
        for sc in &scenes {
            let best = aggs
                .iter()
                .filter(|a| &a.scene == sc && a.label.split(':').next() == Some(f.as_str()))
                .filter(|a| a.failures < a.runs)
                .min_by_key(|a| a.rank);
            match best {
                Some(a) => {
                    accurate += 1;
                    let err = a.get("check_rmse_gsd").or(a.get("centre_rmse_gsd"));
                    let setting = a.label.split_once(':').map_or("", |(_, p)| p);
                    s += &format!(
                        " {} (#{}, {setting}) |",
                        err.map_or("-".into(), |e| format!("{e:.2}")),
                        a.rank
                    );
                }
                None => s += " - |",
            }
        }
        s += &format!(" {accurate}/{} |\n", scenes.len());
    }
    s + "\n"
}

/// The paper's Table 6 for one scene: per method and setting, time, points and the mean and
/// std of the signed point-to-surface error (the paper's "RMSE mean" and "RMSE std"), with the
/// median |error| beside them because a few far outliers dominate a sparse cloud's std.
fn table6(these: &[&Aggregate]) -> String {
    let mut s = String::from(
        "Table 6 (the paper's form): the cloud of each method and setting (its dense cloud where \
         it has one, else its sparse points); time is the whole run, dense time its dense stage. \
         Every cloud overlaid: `charts/SCENE-histograms.svg` (the paper's Figure 8) and \
         `charts/SCENE-profile.svg` (Figure 7, the section through the cube).\n\n\
         | method | time (s) | dense time (s) | points | signed error mean (m) | signed error std (m) | median abs error (m) | in the AOI: mean, std (m) | outside: mean, std (m) | completeness @ 2 GSD in the AOI | check-point RMSE (m) |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    let mut sorted: Vec<&&Aggregate> = these.iter().collect();
    sorted.sort_by(|a, b| a.label.cmp(&b.label));
    for a in sorted {
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {}, {} | {}, {} | {} | {} |\n",
            a.label,
            fmt_est(a, "time_s", 1),
            fmt_est(a, "dense_s", 1),
            fmt_est(a, "cloud_points", 0),
            fmt_est(a, "surface_mean_signed_m", 4),
            fmt_est(a, "surface_std_m", 4),
            fmt_est(a, "surface_median_abs_m", 4),
            fmt(a.get("surface_mean_aoi_m"), 4),
            fmt(a.get("surface_std_aoi_m"), 4),
            fmt(a.get("surface_mean_outside_aoi_m"), 4),
            fmt(a.get("surface_std_outside_aoi_m"), 4),
            fmt(a.get("completeness_2gsd_aoi"), 3),
            fmt_est(a, "check_rmse_m", 4),
        );
    }
    s + "\n"
}

/// `leaderboard.csv`: every row, every column (RFC 4180 quoting).
pub fn csv(rows: &[Row]) -> String {
    let values: Vec<serde_json::Map<String, serde_json::Value>> = rows
        .iter()
        .map(|r| match serde_json::to_value(r).expect("row serialises") {
            serde_json::Value::Object(m) => m,
            _ => unreachable!("a row is an object"),
        })
        .collect();
    // Column order: the struct's field order (serde_json's map is sorted, so take it from a
    // row serialised field by field).
    let columns = row_columns();
    let quote = |s: &str| {
        if s.contains([',', '"', '\n']) {
            format!("\"{}\"", s.replace('"', "\"\""))
        } else {
            s.to_string()
        }
    };
    let mut out = columns.join(",") + "\n";
    for v in values {
        let line: Vec<String> = columns
            .iter()
            .map(|c| match v.get(*c) {
                None | Some(serde_json::Value::Null) => String::new(),
                Some(serde_json::Value::String(s)) => quote(s),
                Some(x) => quote(&x.to_string()),
            })
            .collect();
        out += &(line.join(",") + "\n");
    }
    out
}

/// The CSV columns, in `Row`'s field order.
pub fn row_columns() -> Vec<&'static str> {
    vec![
        "name",
        "scene",
        "scene_version",
        "preset",
        "seed",
        "method",
        "settings",
        "status",
        "error",
        "tool",
        "time_s",
        "features_s",
        "matching_s",
        "verification_s",
        "mapping_s",
        "adjustment_s",
        "dense_s",
        "dense_points",
        "peak_memory_mib",
        "images",
        "registered",
        "points",
        "observations",
        "gsd_m",
        "centre_rmse_m",
        "centre_rmse_gsd",
        "centre_median_m",
        "rotation_median_deg",
        "georegistered_centre_rmse_m",
        "auc_5cm",
        "auc_20cm",
        "focal_error_pct",
        "surface_rmse_m",
        "surface_mean_m",
        "surface_std_m",
        "surface_median_abs_m",
        "accuracy_2gsd",
        "completeness_2gsd",
        "f_score_2gsd",
        "surface_mean_aoi_m",
        "surface_std_aoi_m",
        "surface_mean_outside_aoi_m",
        "surface_std_outside_aoi_m",
        "accuracy_2gsd_aoi",
        "completeness_2gsd_aoi",
        "check_rmse_m",
        "check_rmse_gsd",
        "check_rmse_z_m",
        "reprojection_median_px",
        "reprojection_mean_px",
        "figures",
    ]
}

/// A number with `digits` decimals, or `-`.
pub fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    fmt(v, digits)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::job::MethodSpec;

    fn row(scene: &str, label: &str, seed: u64, time: f64, err: f64, reg: usize) -> Row {
        let job = JobKey {
            scene: scene.into(),
            preset: "ci".into(),
            seed,
            method: MethodSpec::parse(label).unwrap(),
        };
        let mut r = Row::new(&job, 1, Status::Ok, None);
        r.time_s = Some(time);
        r.centre_rmse_m = Some(err);
        r.images = Some(10);
        r.registered = Some(reg);
        r.points = Some(1000);
        r.surface_mean_m = Some(-err);
        r.surface_std_m = Some(2.0 * err);
        r.surface_median_abs_m = Some(err);
        r.check_rmse_m = Some(err);
        r
    }

    #[test]
    fn ranks_complete_rows_by_error_and_marks_the_pareto_front() {
        let rows = vec![
            row("a", "rust:default", 1, 10.0, 0.02, 10),
            row("a", "rust:fast", 1, 5.0, 0.03, 10),
            row("a", "colmap:fast", 1, 20.0, 0.05, 10),
            row("a", "colmap:default", 1, 1.0, 0.001, 7),
        ];
        let aggs = aggregate(&rows);
        let by = |l: &str| aggs.iter().find(|a| a.label == l).unwrap();
        assert_eq!(by("rust:default").rank, 1);
        assert_eq!(by("rust:fast").rank, 2);
        assert_eq!(by("colmap:fast").rank, 3);
        // Partial registration ranks after every complete row, however small its error.
        assert_eq!(by("colmap:default").rank, 4);
        assert!(by("rust:default").pareto && by("rust:fast").pareto);
        assert!(!by("colmap:fast").pareto && !by("colmap:default").pareto);
    }

    #[test]
    fn the_ceiling_is_a_reference_not_ranked_and_every_method_is_a_multiple_of_it() {
        let rows = vec![
            row("a", "rust:default", 1, 10.0, 0.02, 10),
            row("a", "truth:ceiling", 1, 0.5, 0.004, 10),
            row("a", "colmap:fast", 1, 20.0, 0.05, 10),
            row("b", "rust:default", 1, 10.0, 0.02, 10),
        ];
        let aggs = aggregate(&rows);
        let by = |s: &str, l: &str| aggs.iter().find(|a| a.scene == s && a.label == l).unwrap();
        let ceiling = by("a", "truth:ceiling");
        // Fastest and most accurate, yet neither ranked nor on the front.
        assert!(ceiling.reference && !ceiling.pareto);
        assert_eq!(
            (ceiling.rank_cell(), ceiling.ceiling_cell()),
            ("ref".into(), "1".into())
        );
        assert_eq!(by("a", "rust:default").rank, 1);
        assert!(by("a", "rust:default").pareto);
        assert_eq!(by("a", "colmap:fast").rank, 2);
        assert!((by("a", "rust:default").ceiling_multiple.unwrap() - 5.0).abs() < 1e-9);
        assert!((by("a", "colmap:fast").ceiling_multiple.unwrap() - 12.5).abs() < 1e-9);
        // A scene without a reference row has no multiple.
        assert_eq!(by("b", "rust:default").ceiling_cell(), "-");
        let md = markdown("t", &rows, &aggs, &[], &["ranking".into()]);
        let table_a = md.split("## a").nth(1).unwrap();
        let first = table_a.lines().find(|l| l.starts_with("| ref")).unwrap();
        assert!(first.contains("truth:ceiling"), "{first}");
        // The per-method summary and the verdicts judge methods only.
        let summary = md.split("## Per method").nth(1).unwrap();
        assert!(!summary.contains("truth"), "{summary}");
    }

    /// checker-room standard's other case: two of 48 images registered, so nothing to align
    /// and no error. It is not ranked (and not first for want of a number).
    #[test]
    fn a_model_too_small_to_score_is_inaccurate() {
        let mut rows = vec![
            row("a", "openmvg-rs:incremental", 1, 4.0, 0.0, 2),
            row("a", "rust:default", 1, 10.0, 0.02, 10),
        ];
        rows[0].centre_rmse_m = None;
        for r in &mut rows {
            r.gsd_m = Some(0.01);
            r.centre_rmse_gsd = r.centre_rmse_m.map(|e| e / 0.01);
            r.check_rmse_m = None;
            r.judge(10.0);
        }
        assert_eq!(rows[0].status, Status::Inaccurate);
        assert!(
            rows[0]
                .error
                .as_deref()
                .unwrap()
                .contains("2 registered image(s)"),
            "{:?}",
            rows[0].error
        );
        assert_eq!(rows[1].status, Status::Ok);
        // Alone on its scene (every other method failed, as there) it is still not first.
        let alone = aggregate(&rows[..1]);
        assert_eq!(alone[0].rank_cell(), "-");
        assert_eq!(alone[0].failures, 1);
    }

    /// checker-room standard's case: a model of most images, hundreds of GSD off, with a tiny
    /// reprojection error. It is inaccurate: shown with its numbers and why, ranked after the
    /// accurate rows (a partial one included), off the front, and counted as a failure.
    #[test]
    fn a_wrong_model_is_inaccurate_and_ranks_after_every_accurate_row() {
        let mut rows = vec![
            row("a", "pycolmap:global-fast", 1, 1.0, 1.89, 10),
            row("a", "rust:default", 1, 10.0, 0.02, 7),
            row("a", "colmap:fast", 1, 20.0, 0.05, 10),
        ];
        for r in &mut rows {
            r.gsd_m = Some(0.01);
            r.centre_rmse_gsd = r.centre_rmse_m.map(|e| e / 0.01);
            r.check_rmse_m = None;
            r.judge(10.0);
        }
        assert_eq!(rows[0].status, Status::Inaccurate);
        assert!(
            rows[0]
                .error
                .as_deref()
                .unwrap()
                .contains("camera-centre RMSE 189.0 GSD, over the suite's bound of 10 GSD"),
            "{:?}",
            rows[0].error
        );
        assert_eq!(rows[2].status, Status::Ok);
        let aggs = aggregate(&rows);
        let by = |l: &str| aggs.iter().find(|a| a.label == l).unwrap();
        let wrong = by("pycolmap:global-fast");
        assert_eq!((wrong.rank, wrong.rank_cell().as_str()), (3, "-"));
        assert_eq!((wrong.failures, wrong.scored), (1, 1));
        assert!(!wrong.pareto);
        assert_eq!(wrong.get("centre_rmse_m"), Some(1.89));
        let md = markdown("t", &rows, &aggs, &[], &["ranking".into()]);
        let line = md
            .lines()
            .find(|l| l.contains("pycolmap:global-fast"))
            .unwrap();
        assert!(line.starts_with("| - | pycolmap:global-fast |"), "{md}");
        assert!(!md.contains("No method is accurate"), "{md}");
        // Alone on its scene it is still not first, and the scene says so.
        let alone = aggregate(&rows[..1]);
        let md = markdown("t", &rows[..1], &alone, &[], &["ranking".into()]);
        assert!(md.contains("| - | pycolmap:global-fast |"), "{md}");
        assert!(md.contains("No method is accurate on this scene"), "{md}");
        assert!(line.contains("inaccurate: camera-centre RMSE"), "{md}");
    }

    /// A model with fewer equations than unknowns reprojects to 0.00 px whatever it is: it is
    /// inaccurate as degenerate, even where its centres happen to be near.
    #[test]
    fn a_model_with_fewer_observations_than_unknowns_is_degenerate() {
        let mut r = row("a", "pycolmap:global-fast", 1, 1.0, 0.001, 42);
        r.images = Some(48);
        r.centre_rmse_gsd = Some(0.5);
        (r.points, r.observations) = (Some(28), Some(96));
        r.judge(10.0);
        assert_eq!(r.status, Status::Inaccurate);
        assert!(
            r.error
                .as_deref()
                .unwrap()
                .starts_with("degenerate: 96 observations")
        );
        let mut fine = row("a", "rust:default", 1, 1.0, 0.001, 42);
        (fine.points, fine.observations) = (Some(28), Some(200));
        fine.centre_rmse_gsd = Some(0.5);
        fine.judge(10.0);
        assert_eq!(fine.status, Status::Ok);
    }

    #[test]
    fn failed_rows_come_last_unnumbered_with_their_reason() {
        let mut rows = vec![
            row("a", "rust:default", 1, 10.0, 0.02, 10),
            row("a", "colmap:fast", 1, 20.0, 0.05, 10),
        ];
        rows[0].status = Status::Failed;
        rows[0].error = Some("no initial pair".into());
        let aggs = aggregate(&rows);
        let md = markdown("t", &rows, &aggs, &[], &["ranking".into()]);
        let lines: Vec<&str> = md.lines().filter(|l| l.starts_with("| ")).collect();
        assert!(lines[1].starts_with("| 1 * | colmap:fast |"), "{md}");
        assert!(lines[2].starts_with("| - | rust:default |"), "{md}");
        assert!(lines[2].contains("failed: no initial pair"), "{md}");
        assert!(lines[1].contains("| 10/10 |"), "{md}");
    }

    #[test]
    fn seeds_aggregate_to_a_mean_with_an_interval_and_a_failure_rate() {
        // A dense preset's rows: Table 6 takes their dense stage's time and cloud.
        let mut rows: Vec<Row> = (1..=4)
            .map(|s| {
                let mut r = row("a", "rust:dense-medium", s, 10.0, 0.01 * s as f64, 10);
                (r.dense_s, r.dense_points) = (Some(4.0), Some(50_000));
                (r.surface_mean_aoi_m, r.surface_std_aoi_m) = (Some(0.01), Some(0.03));
                r.surface_mean_outside_aoi_m = Some(-0.01);
                r.surface_std_outside_aoi_m = Some(0.05);
                r.completeness_2gsd_aoi = Some(0.9);
                r
            })
            .collect();
        rows[3].status = Status::Failed;
        rows[3].error = Some("no initial pair".into());
        let aggs = aggregate(&rows);
        assert_eq!(aggs.len(), 1);
        let a = &aggs[0];
        assert_eq!((a.runs, a.failures), (4, 1));
        assert!((a.failure_rate - 0.25).abs() < 1e-12);
        let e = &a.metrics["centre_rmse_m"];
        assert!((e.mean - 0.02).abs() < 1e-12 && e.n == 3);
        let [lo, hi] = e.ci95.unwrap();
        assert!(lo >= 0.01 - 1e-12 && hi <= 0.03 + 1e-12 && lo < hi);
        assert!(!a.complete);
        let md = markdown("t", &rows, &aggs, &[], &["table6".into(), "ranking".into()]);
        assert!(md.contains("Table 6 (the paper's form)"), "{md}");
        // Every column of Table 6 is filled for the successful runs.
        let t6 = md
            .lines()
            .find(|l| l.starts_with("| rust:dense-medium |"))
            .expect("a Table 6 row");
        assert!(!t6.contains("| - |"), "{t6}");
        assert!(t6.contains("| 50000 [") && t6.contains("| 4.0 ["), "{t6}");
        assert!(md.contains("1/4 failed; failed: no initial pair"), "{md}");
    }

    #[test]
    fn the_per_method_summary_takes_each_family_s_best_setting() {
        let mut rows = vec![
            row("a", "rust:default", 1, 10.0, 0.02, 10),
            row("a", "colmap:fast", 1, 20.0, 0.05, 10),
            row("a", "colmap:default", 1, 90.0, 0.03, 10),
            row("b", "rust:default", 1, 10.0, 0.02, 10),
            row("b", "colmap:fast", 1, 20.0, 0.05, 10),
            row("b", "colmap:default", 1, 90.0, 0.03, 10),
        ];
        for r in &mut rows {
            r.check_rmse_gsd = r.check_rmse_m.map(|e| e * 10.0);
        }
        rows[5].status = Status::Failed;
        let aggs = aggregate(&rows);
        let md = markdown("t", &rows, &aggs, &[], &["ranking".into()]);
        let line = md
            .lines()
            .find(|l| l.starts_with("| colmap |"))
            .expect("{md}");
        // On a, the defaults row is colmap's best (rank 2); on b it failed, so fast is.
        assert_eq!(
            line, "| colmap | 0.30 (#2, default) | 0.50 (#2, fast) | 2/2 |",
            "{md}"
        );
    }

    #[test]
    fn csv_has_every_field_and_quotes() {
        let mut r = row("a", "rust:default", 1, 1.0, 0.1, 10);
        r.error = Some("a, \"quoted\" reason".into());
        let text = csv(&[r.clone()]);
        let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        let keys = match serde_json::to_value(&r).unwrap() {
            serde_json::Value::Object(m) => m.keys().cloned().collect::<Vec<_>>(),
            _ => unreachable!(),
        };
        assert_eq!(header.len(), keys.len());
        for k in keys {
            assert!(header.contains(&k.as_str()), "{k} missing from the CSV");
        }
        assert!(text.contains("\"a, \"\"quoted\"\" reason\""));
    }
}
