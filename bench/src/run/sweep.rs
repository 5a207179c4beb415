//! Stability sweeps: `bench sweep SCENE --factor F --values ...` varies one factor of a scene
//! preset (`bench_scenes::sweep::FACTORS`) and runs every method at every value; the error
//! against the factor is charted per method, with the value where each method breaks marked.
//!
//! A method *breaks* at the first value, in the order given, where any of its runs failed, left
//! an image unregistered, or has a headline error (check-point RMSE where the scene has check
//! points, else camera-centre RMSE) above the tolerance in GSD.

use super::job::{JobKey, MethodSpec, Status};
use super::leaderboard::{self, Row};
use evaluate::figures::{SERIES_COLOURS as COLOURS, svg_err};
use plotters::prelude::*;
use serde::Serialize;
use std::path::Path;

/// The jobs of a sweep: value, seed, method.
pub fn jobs(
    scene: &str,
    preset: &str,
    factor: &str,
    values: &[f64],
    seeds: u64,
    methods: &[MethodSpec],
) -> Vec<JobKey> {
    let mut jobs = Vec::new();
    for &v in values {
        for seed in 1..=seeds {
            for m in methods {
                jobs.push(JobKey {
                    scene: scene.to_string(),
                    preset: bench_scenes::sweep::variant_name(preset, factor, v),
                    seed,
                    method: m.clone(),
                });
            }
        }
    }
    jobs
}

/// One method at one value, over seeds.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    pub value: f64,
    pub runs: usize,
    pub failures: usize,
    /// Mean headline error over the successful runs (GSD).
    pub error_gsd: Option<f64>,
    pub registered_fraction: Option<f64>,
    pub ok: bool,
    /// Why it is not ok, when it is not.
    pub reason: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct MethodCurve {
    pub label: String,
    pub points: Vec<Point>,
    /// The first value where the method breaks, if any.
    pub breaks_at: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SweepReport {
    pub scene: String,
    pub preset: String,
    pub factor: String,
    pub factor_description: String,
    pub values: Vec<f64>,
    pub tolerance_gsd: f64,
    /// "check-point RMSE" or "camera-centre RMSE".
    pub error_metric: String,
    pub notes: Vec<String>,
    pub methods: Vec<MethodCurve>,
    pub rows: Vec<Row>,
}

/// Judges every method at every value.
#[allow(clippy::too_many_arguments)]
pub fn summarise(
    scene: &str,
    preset: &str,
    factor: &str,
    values: &[f64],
    methods: &[MethodSpec],
    tolerance_gsd: f64,
    rows: Vec<Row>,
    notes: Vec<String>,
) -> SweepReport {
    let use_check = rows.iter().any(|r| r.check_rmse_gsd.is_some());
    let error_gsd = |r: &Row| {
        if use_check {
            r.check_rmse_gsd
        } else {
            r.centre_rmse_gsd
        }
    };
    let curves = methods
        .iter()
        .map(|m| {
            let points: Vec<Point> = values
                .iter()
                .map(|&v| {
                    let name = bench_scenes::sweep::variant_name(preset, factor, v);
                    let these: Vec<&Row> = rows
                        .iter()
                        .filter(|r| r.preset == name && r.label() == m.label())
                        .collect();
                    let good: Vec<&&Row> =
                        these.iter().filter(|r| r.status == Status::Ok).collect();
                    let errs: Vec<f64> = good.iter().filter_map(|r| error_gsd(r)).collect();
                    let mean =
                        |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
                    let fracs: Vec<f64> = good
                        .iter()
                        .filter_map(|r| r.metric("registered_fraction"))
                        .collect();
                    let error = mean(&errs);
                    let reason = if let Some(bad) = these.iter().find(|r| r.status != Status::Ok) {
                        Some(format!(
                            "{}: {}",
                            bad.status.name(),
                            bad.error.as_deref().unwrap_or("")
                        ))
                    } else if these.is_empty() {
                        Some("not run".into())
                    } else if let Some(r) = these.iter().find(|r| !r.complete()) {
                        Some(format!(
                            "registered {}/{}",
                            r.registered.unwrap_or(0),
                            r.images.unwrap_or(0)
                        ))
                    } else {
                        match error {
                            None => Some("no error metric".into()),
                            Some(e) if e > tolerance_gsd => {
                                Some(format!("error {e:.2} GSD > {tolerance_gsd} GSD"))
                            }
                            _ => None,
                        }
                    };
                    Point {
                        value: v,
                        runs: these.len(),
                        failures: these.len() - good.len(),
                        error_gsd: error,
                        registered_fraction: mean(&fracs),
                        ok: reason.is_none(),
                        reason,
                    }
                })
                .collect();
            let breaks_at = points.iter().find(|p| !p.ok).map(|p| p.value);
            MethodCurve {
                label: m.label(),
                points,
                breaks_at,
            }
        })
        .collect();
    SweepReport {
        scene: scene.into(),
        preset: preset.into(),
        factor: factor.into(),
        factor_description: bench_scenes::sweep::FACTORS
            .iter()
            .find(|f| f.name == factor)
            .map(|f| f.description.to_string())
            .unwrap_or_default(),
        values: values.to_vec(),
        tolerance_gsd,
        error_metric: if use_check {
            "check-point RMSE".into()
        } else {
            "camera-centre RMSE".into()
        },
        notes,
        methods: curves,
        rows,
    }
}

/// `sweep.md`: values down, methods across.
pub fn markdown(r: &SweepReport) -> String {
    let mut s = format!(
        "# Sweep: {} ({}), factor `{}`\n\n{}.\n\nCells: {} in GSD (mean over seeds), or why the \
         run is not usable. A method breaks at the first value where a run fails, leaves an \
         image unregistered or exceeds {} GSD.\n\n",
        r.scene, r.preset, r.factor, r.factor_description, r.error_metric, r.tolerance_gsd
    );
    for n in &r.notes {
        s += &format!("- {n}\n");
    }
    s += "\n| value |";
    for m in &r.methods {
        s += &format!(" {} |", m.label);
    }
    s += "\n|---:|";
    for _ in &r.methods {
        s += "---:|";
    }
    s += "\n";
    for (k, v) in r.values.iter().enumerate() {
        s += &format!("| {v} |");
        for m in &r.methods {
            let p = &m.points[k];
            let cell = match (&p.reason, p.error_gsd) {
                (None, Some(e)) => format!("{e:.2}"),
                (Some(why), Some(e)) if why.starts_with("error") => format!("{e:.2} (over)"),
                (Some(why), _) => why.replace('|', "/").chars().take(60).collect(),
                (None, None) => "-".into(),
            };
            s += &format!(" {cell} |");
        }
        s += "\n";
    }
    s += "\n";
    for m in &r.methods {
        s += &format!(
            "- {}: {}\n",
            m.label,
            match m.breaks_at {
                Some(v) => format!("breaks at {} = {v}", r.factor),
                None => "holds over every value".into(),
            }
        );
    }
    s
}

/// `sweep.svg`: error (GSD, log) against the factor per method; a cross where it breaks.
pub fn chart(r: &SweepReport, path: &Path) -> std::io::Result<()> {
    let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in &r.values {
        x0 = x0.min(*v);
        x1 = x1.max(*v);
    }
    if !(x1 > x0) {
        (x0, x1) = (x0 - 1.0, x0 + 1.0);
    }
    let pad = 0.05 * (x1 - x0);
    let errs: Vec<f64> = r
        .methods
        .iter()
        .flat_map(|m| m.points.iter().filter_map(|p| p.error_gsd))
        .filter(|e| *e > 0.0)
        .chain([r.tolerance_gsd])
        .collect();
    let e0 = errs.iter().cloned().fold(f64::INFINITY, f64::min) / 2.0;
    let e1 = errs.iter().cloned().fold(0.0, f64::max) * 2.0;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (860, 520)).into_drawing_area();
        root.fill(&WHITE).map_err(svg_err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("{}: {} against {}", r.scene, r.error_metric, r.factor),
                ("sans-serif", 20),
            )
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(70)
            .build_cartesian_2d((x0 - pad)..(x1 + pad), (e0..e1).log_scale())
            .map_err(svg_err)?;
        chart
            .configure_mesh()
            .x_desc(r.factor.as_str())
            .y_desc(format!("{} (GSD, log)", r.error_metric))
            .draw()
            .map_err(svg_err)?;
        let tol = r.tolerance_gsd;
        chart
            .draw_series(LineSeries::new(
                [(x0 - pad, tol), (x1 + pad, tol)],
                BLACK.mix(0.4).stroke_width(1),
            ))
            .map_err(svg_err)?
            .label(format!("tolerance {tol} GSD"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.mix(0.4)));
        for (k, m) in r.methods.iter().enumerate() {
            let c = COLOURS[k % COLOURS.len()];
            let pts: Vec<(f64, f64)> = m
                .points
                .iter()
                .filter_map(|p| Some((p.value, p.error_gsd?)))
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                .map_err(svg_err)?
                .label(m.label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 4, c.filled())))
                .map_err(svg_err)?;
            if let Some(b) = m.breaks_at {
                let y = m
                    .points
                    .iter()
                    .find(|p| p.value == b)
                    .and_then(|p| p.error_gsd)
                    .unwrap_or(e1 / 1.5)
                    .clamp(e0, e1);
                chart
                    .draw_series([Cross::new((b, y), 8, c.stroke_width(3))])
                    .map_err(svg_err)?;
                chart
                    .draw_series([Text::new(
                        format!("{} breaks", m.label),
                        (b, y),
                        ("sans-serif", 13).into_font().color(&c),
                    )])
                    .map_err(svg_err)?;
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(svg_err)?;
        root.present().map_err(svg_err)?;
    }
    geometry::colmap::write_atomic(path, svg.as_bytes())
}

/// Writes sweep.json, sweep.md, sweep.csv and sweep.svg into `out`.
pub fn write(r: &SweepReport, out: &Path) -> Result<(), String> {
    let io = |p: &Path, e: std::io::Error| format!("cannot write {}: {e}", p.display());
    std::fs::create_dir_all(out).map_err(|e| io(out, e))?;
    let put = |name: &str, text: &str| {
        let p = out.join(name);
        geometry::colmap::write_atomic(&p, text.as_bytes()).map_err(|e| io(&p, e))
    };
    put(
        "sweep.json",
        &serde_json::to_string_pretty(r).expect("sweep serialises"),
    )?;
    put("sweep.md", &markdown(r))?;
    put("sweep.csv", &leaderboard::csv(&r.rows))?;
    let p = out.join("sweep.svg");
    chart(r, &p).map_err(|e| io(&p, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(preset: &str, label: &str, status: Status, err: f64) -> Row {
        let job = JobKey {
            scene: "uas-seed".into(),
            preset: preset.into(),
            seed: 1,
            method: MethodSpec::parse(label).unwrap(),
        };
        let mut r = Row::new(&job, 3, status, None);
        r.images = Some(10);
        r.registered = Some(10);
        r.centre_rmse_gsd = Some(err);
        r
    }

    #[test]
    fn a_method_breaks_at_its_first_bad_value() {
        let ms = vec![
            MethodSpec::parse("rust:default").unwrap(),
            MethodSpec::parse("colmap:fast").unwrap(),
        ];
        let values = [0.0, 0.1, 0.2];
        let rows = vec![
            row("ci+noise=0", "rust:default", Status::Ok, 0.2),
            row("ci+noise=0.1", "rust:default", Status::Ok, 0.4),
            row("ci+noise=0.2", "rust:default", Status::Ok, 0.9),
            row("ci+noise=0", "colmap:fast", Status::Ok, 0.5),
            row("ci+noise=0.1", "colmap:fast", Status::Ok, 3.0),
            row("ci+noise=0.2", "colmap:fast", Status::Failed, 0.0),
        ];
        let r = summarise("uas-seed", "ci", "noise", &values, &ms, 1.0, rows, vec![]);
        assert_eq!(r.methods[0].breaks_at, None);
        assert_eq!(r.methods[1].breaks_at, Some(0.1));
        assert!(
            r.methods[1].points[2]
                .reason
                .as_ref()
                .unwrap()
                .starts_with("failed")
        );
        let md = markdown(&r);
        assert!(md.contains("colmap:fast: breaks at noise = 0.1"), "{md}");
        assert!(md.contains("rust:default: holds over every value"), "{md}");
        assert_eq!(jobs("uas-seed", "ci", "noise", &values, 2, &ms).len(), 12);
    }
}
