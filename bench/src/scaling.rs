//! Cost curves: `bench scaling DIR... --out DIR` fits how each method's time and peak memory
//! grow with the image count and with the pixels per image, from the rows of earlier runs: a
//! sweep of `aoi` (images at one GSD and overlap) and one of `scale` (pixels at one flight).
//!
//! Each input folder gives one curve per method: the rows of one scene where exactly one of
//! image count and pixels per image varies. A stage's exponent is the least-squares slope of
//! log(seconds) on log(x) over the curve's points (each the mean over its seeds): 1 is linear,
//! 2 quadratic. Rows that did not finish (failed, timed out) carry no cost and are left out.

use crate::run::job::Status;
use crate::run::leaderboard::Row;
use evaluate::chart::style;
use evaluate::chart::ticks::Axis;
use evaluate::chart::{self, LegendEntry, Swatch, svg_err};
use plotters::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What a curve varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Dimension {
    Images,
    Pixels,
}

impl Dimension {
    pub fn name(self) -> &'static str {
        match self {
            Dimension::Images => "images",
            Dimension::Pixels => "pixels per image",
        }
    }

    /// The one held fixed while this one varies.
    pub fn other(self) -> Dimension {
        match self {
            Dimension::Images => Dimension::Pixels,
            Dimension::Pixels => Dimension::Images,
        }
    }

    /// The charts' file-name tag.
    fn tag(self) -> &'static str {
        match self {
            Dimension::Images => "images",
            Dimension::Pixels => "pixels",
        }
    }
}

/// A cost's name and how to read it from a row.
pub type Cost = (&'static str, fn(&Row) -> Option<f64>);

/// The costs a curve fits, in the order its table lists them.
pub const COSTS: &[Cost] = &[
    ("time_s", |r| r.time_s),
    ("features_s", |r| r.features_s),
    ("matching_s", |r| r.matching_s),
    ("verification_s", |r| r.verification_s),
    ("mapping_s", |r| r.mapping_s),
    ("adjustment_s", |r| r.adjustment_s),
    ("peak_memory_mib", |r| r.peak_memory_mib),
];

/// One method at one x: each cost's mean over the seeds that finished.
#[derive(Debug, Clone, Serialize)]
pub struct CostPoint {
    pub x: f64,
    pub runs: usize,
    pub costs: BTreeMap<String, f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct CostCurve {
    pub source: String,
    pub scene: String,
    pub label: String,
    pub dimension: Dimension,
    /// The other dimension's value, the same at every point.
    pub fixed: f64,
    pub points: Vec<CostPoint>,
    /// Cost -> the fitted exponent, where at least two points have it.
    pub exponents: BTreeMap<String, f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ScalingReport {
    pub curves: Vec<CostCurve>,
    /// Folders or methods that gave no curve, and why.
    pub notes: Vec<String>,
}

/// The least-squares slope of log y on log x over the points with both positive.
pub fn log_log_slope(points: &[(f64, f64)]) -> Option<f64> {
    let logs: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    let n = logs.len() as f64;
    let mx = logs.iter().map(|p| p.0).sum::<f64>() / n;
    let my = logs.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = logs.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = logs.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (logs.len() >= 2 && sxx > 0.0).then(|| sxy / sxx)
}

/// The curves of one folder's rows; `pixels` gives a row's pixels per image.
pub fn curves_of(
    source: &str,
    rows: &[Row],
    pixels: &dyn Fn(&Row) -> Option<f64>,
) -> (Vec<CostCurve>, Vec<String>) {
    // (scene, method label) -> (images, pixels per image, row) of each finished run.
    type Runs<'a> = Vec<(f64, f64, &'a Row)>;
    let mut by_method: BTreeMap<(String, String), Runs> = BTreeMap::new();
    let mut notes = Vec::new();
    for r in rows {
        if !matches!(r.status, Status::Ok | Status::Inaccurate) || r.time_s.is_none() {
            continue;
        }
        let (Some(images), Some(px)) = (r.images, pixels(r)) else {
            notes.push(format!("{source}: {}: no image count or size", r.name));
            continue;
        };
        by_method
            .entry((r.scene.clone(), r.label()))
            .or_default()
            .push((images as f64, px, r));
    }
    let mut curves = Vec::new();
    for ((scene, label), runs) in by_method {
        let distinct = |f: fn(&(f64, f64, &Row)) -> f64| {
            let mut v: Vec<f64> = runs.iter().map(f).collect();
            v.sort_by(f64::total_cmp);
            v.dedup();
            v
        };
        let (images, px) = (distinct(|p| p.0), distinct(|p| p.1));
        let (dimension, fixed, xs) = match (images.len(), px.len()) {
            (n, 1) if n >= 2 => (Dimension::Images, px[0], images),
            (1, n) if n >= 2 => (Dimension::Pixels, images[0], px),
            _ => {
                notes.push(format!(
                    "{source}: {scene} {label}: {} image counts and {} image sizes; a curve varies exactly one",
                    images.len(),
                    px.len()
                ));
                continue;
            }
        };
        let points: Vec<CostPoint> = xs
            .iter()
            .map(|&x| {
                let here: Vec<&Row> = runs
                    .iter()
                    .filter(|p| {
                        (if dimension == Dimension::Images {
                            p.0
                        } else {
                            p.1
                        }) == x
                    })
                    .map(|p| p.2)
                    .collect();
                let costs = COSTS
                    .iter()
                    .filter_map(|(name, get)| {
                        let v: Vec<f64> = here.iter().filter_map(|r| get(r)).collect();
                        (!v.is_empty())
                            .then(|| (name.to_string(), v.iter().sum::<f64>() / v.len() as f64))
                    })
                    .collect();
                CostPoint {
                    x,
                    runs: here.len(),
                    costs,
                }
            })
            .collect();
        let exponents = COSTS
            .iter()
            .filter_map(|(name, _)| {
                let xy: Vec<(f64, f64)> = points
                    .iter()
                    .filter_map(|p| Some((p.x, *p.costs.get(*name)?)))
                    .collect();
                Some((name.to_string(), log_log_slope(&xy)?))
            })
            .collect();
        curves.push(CostCurve {
            source: source.to_string(),
            scene,
            label,
            dimension,
            fixed,
            points,
            exponents,
        });
    }
    (curves, notes)
}

/// The rows of a results folder: a run's leaderboard.json, else a sweep's sweep.json.
pub fn read_rows(dir: &Path) -> Result<Vec<Row>, String> {
    if dir.join("leaderboard.json").is_file() {
        return Ok(crate::run::output::read(dir)?.rows);
    }
    let p = dir.join("sweep.json");
    let text = std::fs::read_to_string(&p).map_err(|e| {
        format!(
            "cannot read {}: {e} (a results folder of `bench run` or `bench sweep`)",
            p.display()
        )
    })?;
    #[derive(serde::Deserialize)]
    struct Sweep {
        rows: Vec<Row>,
    }
    let s: Sweep = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
    Ok(s.rows)
}

/// Pixels per image of a row's scene preset (a sweep's variant resolved), from the catalog.
pub fn catalog_pixels(r: &Row) -> Option<f64> {
    let file = bench_scenes::catalog::find(&r.scene).ok()?;
    let file = bench_scenes::sweep::resolve_preset(&file, &r.preset).ok()?;
    let cam = bench_scenes::dataset::camera_of(file.preset(&r.preset).ok()?);
    Some((cam.width * cam.height) as f64)
}

/// Every folder's curves.
pub fn summarise(dirs: &[PathBuf]) -> Result<ScalingReport, String> {
    let mut report = ScalingReport {
        curves: Vec::new(),
        notes: Vec::new(),
    };
    for d in dirs {
        let rows = read_rows(d)?;
        let (curves, notes) = curves_of(&d.display().to_string(), &rows, &catalog_pixels);
        if curves.is_empty() {
            report.notes.push(format!(
                "{}: no curve (no method varies one dimension)",
                d.display()
            ));
        }
        report.curves.extend(curves);
        report.notes.extend(notes);
    }
    Ok(report)
}

fn fmt_x(dimension: Dimension, x: f64) -> String {
    match dimension {
        Dimension::Images => format!("{x}"),
        Dimension::Pixels => format!("{:.2} MP", x / 1e6),
    }
}

/// The curves as Markdown: per curve, its points' costs and the fitted exponents.
pub fn markdown(r: &ScalingReport) -> String {
    let mut md = String::from("# Cost curves\n\n");
    md.push_str(
        "Time (s) of each stage and the method's peak memory (MiB), each the mean over the seeds that finished; the last row of each table is the fitted exponent (the slope of log cost on log x: 1 linear, 2 quadratic).\n",
    );
    for c in &r.curves {
        md.push_str(&format!(
            "\n## {} against {}: {} ({}, {} fixed at {})\n\n",
            c.label,
            c.dimension.name(),
            c.scene,
            c.source,
            c.dimension.other().name(),
            fmt_x(c.dimension.other(), c.fixed)
        ));
        let names: Vec<&str> = COSTS.iter().map(|(n, _)| *n).collect();
        md.push_str(&format!(
            "| {} | runs | {} |\n",
            c.dimension.name(),
            names.join(" | ")
        ));
        md.push_str(&format!("|---:|---:|{}\n", "---:|".repeat(names.len())));
        for p in &c.points {
            let cells: Vec<String> = names
                .iter()
                .map(|n| p.costs.get(*n).map_or("-".into(), |v| format!("{v:.1}")))
                .collect();
            md.push_str(&format!(
                "| {} | {} | {} |\n",
                fmt_x(c.dimension, p.x),
                p.runs,
                cells.join(" | ")
            ));
        }
        let cells: Vec<String> = names
            .iter()
            .map(|n| {
                c.exponents
                    .get(*n)
                    .map_or("-".into(), |v| format!("{v:.2}"))
            })
            .collect();
        md.push_str(&format!("| exponent | | {} |\n", cells.join(" | ")));
    }
    for n in &r.notes {
        md.push_str(&format!("\n- {n}"));
    }
    md.push('\n');
    md
}

/// One chart: `cost` of every curve along `dimension`, log-log, a line per method.
pub fn chart(
    r: &ScalingReport,
    dimension: Dimension,
    cost: &str,
    path: &Path,
) -> std::io::Result<()> {
    let curves: Vec<&CostCurve> = r
        .curves
        .iter()
        .filter(|c| c.dimension == dimension)
        .collect();
    let series: Vec<(String, Vec<(f64, f64)>)> = curves
        .iter()
        .map(|c| {
            let pts = c
                .points
                .iter()
                .filter_map(|p| Some((p.x, *p.costs.get(cost)?)))
                .filter(|(x, y)| *x > 0.0 && *y > 0.0)
                .collect();
            let label = match c.exponents.get(cost) {
                Some(e) => format!("{} ({}, exponent {e:.2})", c.label, c.scene),
                None => format!("{} ({})", c.label, c.scene),
            };
            (label, pts)
        })
        .collect();
    let all: Vec<(f64, f64)> = series.iter().flat_map(|s| s.1.iter().copied()).collect();
    let range = |f: fn(&(f64, f64)) -> f64| {
        all.iter()
            .map(f)
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
    };
    let ((x0, x1), (y0, y1)) = (range(|p| p.0), range(|p| p.1));
    let x = Axis::log(x0, x1, 1.2, 9);
    let y = Axis::log(y0, y1, 1.4, 9);
    let labels: Vec<&str> = curves.iter().map(|c| c.label.as_str()).collect();
    let styles = style::series_styles(&labels);
    let entries: Vec<LegendEntry> = series
        .iter()
        .zip(&styles)
        .map(|((text, _), (s, dash))| LegendEntry {
            swatch: Swatch::LineMarker {
                style: *s,
                dash: *dash,
            },
            text: text.clone(),
        })
        .collect();
    let legend_w = chart::legend_width(&entries);
    let (unit, what) = if cost == "peak_memory_mib" {
        ("MiB", "peak memory")
    } else {
        ("s", "time")
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (860, 540)).into_drawing_area();
        root.fill(&WHITE).map_err(svg_err)?;
        let mut plot = ChartBuilder::on(&root)
            .caption(
                format!("{what} against {}", dimension.name()),
                chart::font(chart::TITLE_PX),
            )
            .margin(14)
            .margin_right(legend_w + 30)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(x, y)
            .map_err(svg_err)?;
        let x_desc = match dimension {
            Dimension::Images => "images (log)",
            Dimension::Pixels => "pixels per image (log)",
        };
        chart::draw_axes(&mut plot, x_desc, &format!("{what} ({unit}, log)"))?;
        for ((_, pts), (s, dash)) in series.iter().zip(&styles) {
            match dash {
                None => plot
                    .draw_series(LineSeries::new(pts.clone(), s.colour.stroke_width(2)))
                    .map(|_| ()),
                Some((d, g)) => plot
                    .draw_series(DashedLineSeries::new(
                        pts.clone(),
                        *d,
                        *g,
                        s.colour.stroke_width(2),
                    ))
                    .map(|_| ()),
            }
            .map_err(svg_err)?;
            plot.draw_series(pts.iter().map(|p| s.marker(*p, 5, true)))
                .map_err(svg_err)?;
        }
        let bounds = chart::plot_rect(&plot);
        chart::draw_legend(&root, bounds.x1 as i32 + 18, bounds.y0 as i32, &entries)?;
        if all.is_empty() {
            chart::draw_empty_note(&root, bounds, "no curve along this dimension")?;
        }
        root.present().map_err(svg_err)?;
    }
    geometry::colmap::write_atomic(path, svg.as_bytes())
}

/// Writes scaling.json, README.md and a time and a memory chart per dimension into `out`.
pub fn write(r: &ScalingReport, out: &Path) -> Result<(), String> {
    let io = |p: &Path, e: std::io::Error| format!("cannot write {}: {e}", p.display());
    std::fs::create_dir_all(out).map_err(|e| io(out, e))?;
    let put = |name: &str, text: &str| {
        let p = out.join(name);
        geometry::colmap::write_atomic(&p, text.as_bytes()).map_err(|e| io(&p, e))
    };
    put(
        "scaling.json",
        &serde_json::to_string_pretty(r).expect("scaling report serialises"),
    )?;
    put("scaling.md", &markdown(r))?;
    for dimension in [Dimension::Images, Dimension::Pixels] {
        if !r.curves.iter().any(|c| c.dimension == dimension) {
            continue;
        }
        for (cost, name) in [("time_s", "time"), ("peak_memory_mib", "memory")] {
            let p = out.join(format!("{name}_vs_{}.svg", dimension.tag()));
            chart(r, dimension, cost, &p).map_err(|e| io(&p, e))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::job::{JobKey, MethodSpec};

    fn row(preset: &str, label: &str, seed: u64, images: usize, time_s: f64) -> Row {
        let job = JobKey {
            scene: "uas-seed".into(),
            preset: preset.into(),
            seed,
            method: MethodSpec::parse(label).unwrap(),
        };
        let mut r = Row::new(&job, 3, Status::Ok, None);
        r.images = Some(images);
        r.time_s = Some(time_s);
        r.features_s = Some(0.1 * images as f64);
        r.matching_s = Some(0.001 * (images * images) as f64);
        r
    }

    #[test]
    fn exponents_are_the_log_log_slopes_per_stage() {
        assert!(
            (log_log_slope(&[(1.0, 3.0), (2.0, 12.0), (4.0, 48.0)]).unwrap() - 2.0).abs() < 1e-12
        );
        assert_eq!(log_log_slope(&[(2.0, 1.0)]), None);
        assert_eq!(log_log_slope(&[(2.0, 1.0), (2.0, 3.0)]), None);
        let mut rows = Vec::new();
        for (k, n) in [25usize, 77, 200].iter().enumerate() {
            for seed in 1..=2 {
                // Seeds differ by 10 % around linear time; their mean is linear.
                let t = *n as f64 * if seed == 1 { 0.9 } else { 1.1 };
                rows.push(row(
                    &format!("standard+aoi={k}"),
                    "rust:default",
                    seed,
                    *n,
                    t,
                ));
            }
        }
        let mut failed = row("standard+aoi=9", "rust:default", 1, 500, 1.0);
        failed.status = Status::Failed;
        rows.push(failed);
        let (curves, notes) = curves_of("images", &rows, &|_| Some(1.24e6));
        assert!(notes.is_empty(), "{notes:?}");
        let c = &curves[0];
        assert_eq!(
            (c.dimension, c.fixed, c.points.len()),
            (Dimension::Images, 1.24e6, 3)
        );
        assert_eq!(c.points[1].runs, 2);
        for (cost, want) in [("time_s", 1.0), ("features_s", 1.0), ("matching_s", 2.0)] {
            assert!(
                (c.exponents[cost] - want).abs() < 1e-9,
                "{cost}: {:?}",
                c.exponents
            );
        }
        // Both dimensions varying is no curve, and says so.
        let (curves, notes) = curves_of("mixed", &rows, &|r| r.images.map(|n| n as f64 * 1e4));
        assert!(curves.is_empty());
        assert!(notes[0].contains("a curve varies exactly one"), "{notes:?}");
        let md = markdown(&ScalingReport {
            curves: curves_of("images", &rows, &|_| Some(1.24e6)).0,
            notes: vec![],
        });
        assert!(md.contains("| exponent | | 1.00 | 1.00 | 2.00 |"), "{md}");
    }

    #[test]
    fn a_scale_variant_resolves_to_its_pixels() {
        let r = row("standard+scale=0.5", "rust:default", 1, 77, 1.0);
        // uas-seed's sensor is 5456 x 3632 px.
        assert_eq!(catalog_pixels(&r), Some(2728.0 * 1816.0));
        let r = row("standard", "rust:default", 1, 77, 1.0);
        assert_eq!(catalog_pixels(&r), Some(1364.0 * 908.0));
    }
}
