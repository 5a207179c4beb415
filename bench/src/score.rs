//! `bench score DATASET RECON [--json FILE]`.

use evaluate::distance::MeshDistance;
use evaluate::figures::{
    Grid, MapKind, mesh_height, section_points, section_truth, write_histograms, write_map,
    write_profile,
};
use evaluate::score::ScoredCloud;
use evaluate::{Recon, ScoreError, ScoreOptions, ScoreReport, Truth};
use glam::DVec3;
use std::path::Path;
use std::process::ExitCode;

/// Map cell size.
#[derive(Debug, Clone, Copy)]
pub enum Cell {
    Metres(f64),
    Gsd(f64),
}

/// Writes the maps, the histogram and (where the scene has a box) a profile through it;
/// `method` (`METHOD:PRESET`, or any name) names the series and picks their colour.
pub fn write_figures(
    truth: &Truth,
    report: &ScoreReport,
    cloud: &ScoredCloud,
    cell: Cell,
    method: &str,
    dir: &Path,
) -> Result<(), ScoreError> {
    let io =
        |e: std::io::Error| ScoreError(format!("cannot write figures into {}: {e}", dir.display()));
    std::fs::create_dir_all(dir).map_err(io)?;
    let cell_m = match cell {
        Cell::Metres(m) => m,
        Cell::Gsd(g) => g * truth.gsd_m,
    };
    if !(cell_m > 0.0) {
        return Err(ScoreError(format!(
            "map cell size must be positive, got {cell_m} m"
        )));
    }
    // Extent: the AOI with a 10 % margin, else the cloud's own bounds.
    let extent = match truth.aoi_m {
        Some(a) => {
            let (mx, my) = (0.1 * (a[2] - a[0]), 0.1 * (a[3] - a[1]));
            [a[0] - mx, a[1] - my, a[2] + mx, a[3] + my]
        }
        None => {
            let mut e = [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ];
            for p in &cloud.points {
                e = [e[0].min(p.x), e[1].min(p.y), e[2].max(p.x), e[3].max(p.y)];
            }
            if e[0].is_finite() {
                e
            } else {
                [0.0, 0.0, 1.0, 1.0]
            }
        }
    };
    let grid = Grid::new(&cloud.points, &cloud.signed_distance_m, extent, cell_m);
    for kind in [
        MapKind::Elevation,
        MapKind::SignedError,
        MapKind::PointCount,
        MapKind::ErrorStd,
    ] {
        write_map(
            &grid,
            kind,
            truth.aoi_m,
            &dir.join(format!("map_{}.png", kind.name())),
        )
        .map_err(io)?;
    }
    // The cloud the figures show: the dense one where there is one (as `cloud` is).
    let (p2m, what) = match &report.dense {
        Some(d) => (&d.point_to_mesh, "dense"),
        None => (&report.point_to_mesh, "sparse"),
    };
    if let Some(p) = p2m {
        write_histograms(
            &[(method.to_string(), p.histogram.clone())],
            &format!("Signed distance of the {what} points to the true surface"),
            &dir.join("histogram.svg"),
        )
        .map_err(io)?;
    }
    if let Some(p) = p2m {
        let text = serde_json::to_string(&p.histogram).expect("histogram serialises");
        geometry::colmap::write_atomic(&dir.join(HISTOGRAM_JSON), text.as_bytes()).map_err(io)?;
    }
    if let Some(sec) = CubeSection::of(truth) {
        let points = section_points(&cloud.points, sec.y0, sec.half_width_m, sec.x_range, 4000);
        write_profile(
            &[(method.to_string(), points.clone())],
            &sec.truth,
            sec.x_range,
            sec.half_width_m,
            &format!("Profile through the cube at y = {:.2} m", sec.y0),
            &dir.join("profile_cube.svg"),
        )
        .map_err(io)?;
        let data = SectionData {
            y0: sec.y0,
            half_width_m: sec.half_width_m,
            x_range: sec.x_range,
            truth: sec.truth,
            points,
        };
        let text = serde_json::to_string(&data).expect("section serialises");
        geometry::colmap::write_atomic(&dir.join(SECTION_JSON), text.as_bytes()).map_err(io)?;
    }
    Ok(())
}

/// A row's figures keep the histogram and the section's points as data too, so a suite's
/// figures can overlay its rows (the paper's Figures 7 and 8).
pub const HISTOGRAM_JSON: &str = "histogram.json";
pub const SECTION_JSON: &str = "profile_cube.json";

/// A row's section through the cube as data (`profile_cube.json`).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct SectionData {
    pub y0: f64,
    pub half_width_m: f64,
    pub x_range: (f64, f64),
    pub truth: Vec<(f64, f64)>,
    /// The row's cloud within the section, (x, z), at most 4000 of them.
    pub points: Vec<(f64, f64)>,
}

/// Overlays of several rows of one scene from their figures folders (`dirs`, with labels):
/// every row's signed-error histogram in one chart and every row's section through the cube
/// against the true surface (the paper's Figures 8 and 7). Returns the files written.
pub fn write_overlays(
    scene: &str,
    rows: &[(String, std::path::PathBuf)],
    out_dir: &Path,
) -> std::io::Result<Vec<std::path::PathBuf>> {
    let read = |p: &Path| std::fs::read_to_string(p).ok();
    let histograms: Vec<(String, evaluate::score::Histogram)> = rows
        .iter()
        .filter_map(|(l, d)| {
            let h = serde_json::from_str(&read(&d.join(HISTOGRAM_JSON))?).ok()?;
            Some((l.clone(), h))
        })
        .collect();
    let sections: Vec<(String, SectionData)> = rows
        .iter()
        .filter_map(|(l, d)| {
            let s = serde_json::from_str(&read(&d.join(SECTION_JSON))?).ok()?;
            Some((l.clone(), s))
        })
        .collect();
    let mut written = Vec::new();
    // One histogram per row needs the same bins to overlay: they share the scene's GSD.
    if histograms.len() > 1 {
        let p = out_dir.join(format!("{scene}-histograms.svg"));
        write_histograms(
            &histograms,
            &format!("{scene}: signed distance of every cloud to the true surface"),
            &p,
        )?;
        written.push(p);
    }
    if let Some((_, first)) = sections.first()
        && sections.len() > 1
    {
        let p = out_dir.join(format!("{scene}-profile.svg"));
        let series: Vec<(String, Vec<(f64, f64)>)> = sections
            .iter()
            .map(|(l, s)| (l.clone(), s.points.clone()))
            .collect();
        write_profile(
            &series,
            &first.truth,
            first.x_range,
            first.half_width_m,
            &format!(
                "{scene}: every cloud through the cube at y = {:.2} m",
                first.y0
            ),
            &p,
        )?;
        written.push(p);
    }
    Ok(written)
}

/// The paper's Figure 7 section: across the cube (box 0) at its centre's y, from two cube
/// widths west to two east, 0.5 m wide (or 4 GSD where that is wider).
pub struct CubeSection {
    pub y0: f64,
    pub half_width_m: f64,
    pub x_range: (f64, f64),
    /// The true surface along the section, (x, z).
    pub truth: Vec<(f64, f64)>,
}

impl CubeSection {
    pub fn of(truth: &Truth) -> Option<CubeSection> {
        let (lo, hi) = truth.object_bounds("box 0")?;
        let c = (lo + hi) / 2.0;
        let size = (hi - lo).x.max((hi - lo).y);
        let (x0, x1) = (c.x - 2.0 * size, c.x + 2.0 * size);
        let span = |t: &[DVec3; 3], axis: fn(&DVec3) -> f64| {
            t.iter()
                .map(axis)
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(v), b.max(v))
                })
        };
        let tris: Vec<[DVec3; 3]> = truth
            .mesh
            .faces
            .iter()
            .map(|f| f.map(|i| DVec3::from(truth.mesh.vertices[i as usize])))
            .filter(|t| {
                let ((a, b), (ya, yb)) = (span(t, |v| v.x), span(t, |v| v.y));
                b >= x0 && a <= x1 && ya <= c.y && yb >= c.y
            })
            .collect();
        Some(CubeSection {
            y0: c.y,
            half_width_m: (2.0 * truth.gsd_m).max(0.25),
            x_range: (x0, x1),
            truth: section_truth((x0, x1), &|x| mesh_height(&tris, x, c.y)),
        })
    }
}

/// Scores and prints the headline numbers; the full report goes to `--json`, the pictures to
/// `--figures`.
pub fn run(
    dataset: &Path,
    recon: &Path,
    json: Option<&Path>,
    figures: Option<&Path>,
    cell: Cell,
    verify: bool,
) -> ExitCode {
    let result = (|| -> Result<ScoreReport, ScoreError> {
        let truth = Truth::load_checked(dataset, verify)?;
        let recon = Recon::load(recon)?;
        let distance = MeshDistance::new(&truth.mesh.vertices, &truth.mesh.faces);
        let (report, cloud) = evaluate::score(&truth, recon, &distance, &ScoreOptions::default())?;
        if let Some(dir) = figures {
            write_figures(&truth, &report, &cloud, cell, "reconstruction", dir)?;
        }
        Ok(report)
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

/// Metashape's "Control points" / "Check points" tables: each GCP's error per axis, its
/// total, the images it was triangulated from and its clicks' reprojection error.
fn gcp_table(r: &evaluate::ScoreReport) -> String {
    if r.gcp_points.is_empty() {
        return String::new();
    }
    let mut s = format!(
        "{:<12} {:<7} {:>9} {:>9} {:>9} {:>9} {:>6} {:>9}\n",
        "GCP", "role", "X err m", "Y err m", "Z err m", "total m", "images", "reproj px"
    );
    for p in &r.gcp_points {
        let [x, y, z] = p.error_m;
        s += &format!(
            "{:<12} {:<7} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>6} {:>9.3}\n",
            p.label,
            match p.role {
                evaluate::truth::GcpRole::Control => "control",
                evaluate::truth::GcpRole::Check => "check",
            },
            x,
            y,
            z,
            (x * x + y * y + z * z).sqrt(),
            p.observations,
            p.reprojection_px
        );
    }
    s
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
        r.camera_center_rmse_gsd
            .map_or("-".into(), |x| format!("{x:.2}")),
        opt(r.camera_center_median_m, "m"),
        opt(r.rotation_error_median_deg, "deg"),
    );
    if r.unknown_images > 0 {
        s += &format!(
            "note: {} image(s) of the reconstruction are not in the dataset and were not scored\n",
            r.unknown_images
        );
    }
    s += &format!(
        "AUC {}\n",
        r.auc
            .iter()
            .map(|(k, v)| format!("@{k} m {v:.3}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if let Some(g) = &r.georegistered {
        s += &format!(
            "camera centres (own world frame): RMSE {}, median {}\n",
            opt(g.camera_center_rmse_m, "m"),
            opt(g.camera_center_median_m, "m")
        );
    }
    s += &cloud_lines(
        &format!("{} sparse points ({})", r.points, r.surface_frame),
        &r.point_to_mesh,
        &r.surface,
        [&r.surface_inside_aoi, &r.surface_outside_aoi],
    );
    if let Some(d) = &r.dense {
        s += &cloud_lines(
            &format!("{} dense points ({})", d.points, r.surface_frame),
            &d.point_to_mesh,
            &d.surface,
            [&d.surface_inside_aoi, &d.surface_outside_aoi],
        );
    }
    if let Some(c) = &r.check_points {
        s += &format!(
            "check points ({}): RMSE X {:.4} Y {:.4} Z {:.4} 3D {:.4} m\n",
            c.count, c.rmse_x_m, c.rmse_y_m, c.rmse_z_m, c.rmse_m
        );
        s += &format!(
            "ASPRS (2023): RMSE_H {:.4} m, RMSE_V {:.4} m from {} check point(s){}\n",
            c.rmse_horizontal_m,
            c.rmse_vertical_m,
            c.count,
            if c.count < 30 {
                " (the standard asks for at least 30)"
            } else {
                ""
            }
        );
    }
    s += &gcp_table(r);
    if let Some(t) = &r.tracks {
        let purity = match t.consistent_fraction {
            Some(f) => format!(
                "{} judged, {:.1} % see one surface point (within {:.3} m)",
                t.tracks,
                100.0 * f,
                t.tolerance_m
            ),
            None => "track purity not available: no gt/depth".into(),
        };
        s += &format!(
            "tracks: {purity}; reprojection error median {:.3} px, p95 {:.3} px\n",
            t.reprojection_error_median_px, t.reprojection_error_p95_px
        );
    }
    if let Some(p) = &r.sparse_precision {
        s += &precision_lines(p, r.point_to_mesh.as_ref().map(|d| d.all.std_m));
    }
    s
}

/// The sparse cloud's std by track length beside the std its observations allow.
fn precision_lines(p: &evaluate::precision::SparsePrecision, std_m: Option<f64>) -> String {
    let measured = std_m.map_or(String::new(), |m| {
        format!(
            " (measured {m:.4} m, {:.1}x)",
            m / p.predicted_std_m.max(1e-12)
        )
    });
    let mut s = format!(
        "sparse precision: image noise {:.3} px from the residuals; the std these observations allow {:.4} m{measured}
",
        p.sigma_px, p.predicted_std_m
    );
    for c in p.classes.iter().filter(|c| c.points > 0) {
        let views = match c.max_views {
            Some(hi) if hi == c.min_views => format!("{hi}"),
            Some(hi) => format!("{}-{hi}", c.min_views),
            None => format!("{}+", c.min_views),
        };
        s += &format!(
            "  {views:>5} views: {:>6} points, std {:.4} m, allowed {:.4} m\n",
            c.points, c.std_m, c.predicted_std_m
        );
    }
    s
}

/// A cloud's signed distance to the true surface and its accuracy and completeness per
/// tolerance, overall, inside the area of interest and outside it.
fn cloud_lines(
    what: &str,
    p: &Option<evaluate::score::PointToMesh>,
    surface: &[evaluate::score::SurfaceScore],
    [inside_aoi, outside_aoi]: [&Option<Vec<evaluate::score::SurfaceScore>>; 2],
) -> String {
    let mut s = String::new();
    if let Some(p) = p {
        s += &format!(
            "{what}: signed distance mean {:.4} m, std {:.4} m, RMSE {:.4} m, median |d| {:.4} m\n",
            p.all.mean_m, p.all.std_m, p.all.rmse_m, p.all.median_abs_m
        );
    }
    for f in surface {
        s += &format!(
            "  tolerance {:>4} GSD ({:.3} m): accuracy {:.3}, completeness {:.3}, F {:.3}",
            f.tolerance_gsd, f.tolerance_m, f.accuracy, f.completeness, f.f_score
        );
        for (side, scores) in [("in the AOI", inside_aoi), ("outside", outside_aoi)] {
            if let Some(a) = scores
                .iter()
                .flatten()
                .find(|a| a.tolerance_gsd == f.tolerance_gsd)
            {
                s += &format!(
                    "; {side} {:.3}, {:.3}, F {:.3}",
                    a.accuracy, a.completeness, a.f_score
                );
            }
        }
        s += "\n";
    }
    s
}
