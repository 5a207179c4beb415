//! `bench score DATASET RECON [--json FILE]`.

use evaluate::distance::MeshDistance;
use evaluate::{Recon, ScoreOptions, Truth};
use std::path::Path;
use std::process::ExitCode;

/// Scores and prints the headline numbers; the full report goes to `--json`.
pub fn run(dataset: &Path, recon: &Path, json: Option<&Path>) -> ExitCode {
    let result = (|| -> Result<evaluate::ScoreReport, evaluate::ScoreError> {
        let truth = Truth::load(dataset)?;
        let recon = Recon::load(recon)?;
        let distance = MeshDistance::new(&truth.mesh.vertices, &truth.mesh.faces);
        Ok(evaluate::score(&truth, &recon, &distance, &ScoreOptions::default())?.0)
    })();
    let report = match result {
        Ok(r) => r,
        Err(e) => {
            eprintln!("bench score: {e}");
            return ExitCode::from(2);
        }
    };
    print!("{}", summary(&report));
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(&report).expect("report serialises");
        if let Err(e) = geometry::colmap::write_atomic(path, text.as_bytes()) {
            eprintln!("bench score: cannot write {}: {e}", path.display());
            return ExitCode::from(1);
        }
    }
    ExitCode::SUCCESS
}

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map_or("-".into(), |x| format!("{x:.4} {unit}"))
}

/// The report's headline numbers as a few lines of text.
pub fn summary(r: &evaluate::ScoreReport) -> String {
    let mut s = format!(
        "registered {}/{} images; GSD {:.4} m\n\
         camera centres (Sim3-aligned): RMSE {} ({} GSD), median {}; rotation median {}\n",
        r.registered,
        r.images,
        r.gsd_m,
        opt(r.camera_center_rmse_m, "m"),
        r.camera_center_rmse_gsd.map_or("-".into(), |x| format!("{x:.2}")),
        opt(r.camera_center_median_m, "m"),
        opt(r.rotation_error_median_deg, "deg"),
    );
    s += &format!(
        "AUC {}\n",
        r.auc.iter().map(|(k, v)| format!("@{k} m {v:.3}")).collect::<Vec<_>>().join(", ")
    );
    if let Some(g) = &r.georegistered {
        s += &format!(
            "camera centres (own world frame): RMSE {}, median {}\n",
            opt(g.camera_center_rmse_m, "m"),
            opt(g.camera_center_median_m, "m")
        );
    }
    if let Some(p) = &r.point_to_mesh {
        s += &format!(
            "{} sparse points ({}): signed distance mean {:.4} m, std {:.4} m, RMSE {:.4} m, median |d| {:.4} m\n",
            r.points, r.surface_frame, p.all.mean_m, p.all.std_m, p.all.rmse_m, p.all.median_abs_m
        );
    }
    for f in &r.surface {
        s += &format!(
            "  tolerance {:>4} GSD ({:.3} m): accuracy {:.3}, completeness {:.3}, F {:.3}\n",
            f.tolerance_gsd, f.tolerance_m, f.accuracy, f.completeness, f.f_score
        );
    }
    if let Some(c) = &r.check_points {
        s += &format!(
            "check points ({}): RMSE X {:.4} Y {:.4} Z {:.4} 3D {:.4} m\n",
            c.count, c.rmse_x_m, c.rmse_y_m, c.rmse_z_m, c.rmse_m
        );
    }
    if let Some(t) = &r.tracks {
        s += &format!(
            "tracks: {} judged, {:.1} % see one surface point (within {:.3} m); reprojection error median {:.3} px, p95 {:.3} px\n",
            t.tracks,
            100.0 * t.consistent_fraction,
            t.tolerance_m,
            t.reprojection_error_median_px,
            t.reprojection_error_p95_px
        );
    }
    s
}
