//! Stability sweeps: `bench sweep SCENE --factor F --values ...` varies one factor of a scene
//! preset (`bench_scenes::sweep::FACTORS`) and runs every method at every value; the error
//! against the factor is charted per method, with the value where each method breaks marked.
//!
//! A method *breaks* at the first value, in the order given, where any of its runs failed, left
//! an image unregistered, or has a headline error (check-point RMSE where the scene has check
//! points, else camera-centre RMSE) above the tolerance in GSD.

use super::job::{JobKey, MethodSpec, Status};
use super::leaderboard::{self, Row};
use evaluate::chart::labels::Rect;
use evaluate::chart::style;
use evaluate::chart::ticks::Axis;
use evaluate::chart::{self, LegendEntry, Swatch, svg_err};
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
    /// The first value where the method breaks, if any: where any seed's run is unusable.
    pub breaks_at: Option<f64>,
    /// The same, for each seed alone (in seed order): their spread is the break's interval.
    pub seed_breaks_at: Vec<Option<f64>>,
}

impl MethodCurve {
    /// The earliest and latest of the seeds' breaks, in the order of `values` (a seed that
    /// holds throughout counts as later than every value), or None when every seed holds.
    pub fn break_interval(&self, values: &[f64]) -> Option<(f64, Option<f64>)> {
        let order = |b: &Option<f64>| match b {
            Some(v) => values.iter().position(|x| x == v).unwrap_or(values.len()),
            None => values.len(),
        };
        let first = self.seed_breaks_at.iter().min_by_key(|b| order(b))?;
        let last = self.seed_breaks_at.iter().max_by_key(|b| order(b))?;
        first.map(|f| (f, *last))
    }

    /// `2` (every seed), `2 (seeds 1-3)` or `2 (seeds 1 to holds)`, or `holds`.
    pub fn break_text(&self, values: &[f64]) -> String {
        let fmt = |v: f64| format!("{v}");
        match (self.breaks_at, self.break_interval(values)) {
            (None, _) => "holds".into(),
            (Some(b), Some((f, Some(l)))) if f == l && f == b => fmt(b),
            (Some(b), Some((f, l))) => format!(
                "{} (seeds {} to {})",
                fmt(b),
                fmt(f),
                l.map(fmt).unwrap_or_else(|| "holds".into())
            ),
            (Some(b), None) => format!("{} (no seed alone)", fmt(b)),
        }
    }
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

/// Why the runs `these` (one method at one value) are not usable, or None when they are.
fn why_unusable(these: &[&Row], error: Option<f64>, tolerance_gsd: f64) -> Option<String> {
    if let Some(bad) = these.iter().find(|r| r.status != Status::Ok) {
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
            Some(e) if e > tolerance_gsd => Some(format!("error {e:.2} GSD > {tolerance_gsd} GSD")),
            _ => None,
        }
    }
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Judges every method at every value, over all seeds together and over each seed alone.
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
    // Inaccurate runs are plotted at their error and counted as failures.
    let mean_error = |these: &[&Row]| {
        let errs: Vec<f64> = these
            .iter()
            .filter(|r| r.status.scored())
            .filter_map(|r| error_gsd(r))
            .collect();
        mean(&errs)
    };
    let mut seeds: Vec<u64> = rows.iter().map(|r| r.seed).collect();
    seeds.sort_unstable();
    seeds.dedup();
    let curves = methods
        .iter()
        .map(|m| {
            let at = |v: f64| -> Vec<&Row> {
                let name = bench_scenes::sweep::variant_name(preset, factor, v);
                rows.iter()
                    .filter(|r| r.preset == name && r.label() == m.label())
                    .collect()
            };
            let points: Vec<Point> = values
                .iter()
                .map(|&v| {
                    let these = at(v);
                    let fracs: Vec<f64> = these
                        .iter()
                        .filter(|r| r.status.scored())
                        .filter_map(|r| r.metric("registered_fraction"))
                        .collect();
                    let error = mean_error(&these);
                    let reason = why_unusable(&these, error, tolerance_gsd);
                    Point {
                        value: v,
                        runs: these.len(),
                        failures: these.iter().filter(|r| r.status != Status::Ok).count(),
                        error_gsd: error,
                        registered_fraction: mean(&fracs),
                        ok: reason.is_none(),
                        reason,
                    }
                })
                .collect();
            let breaks_at = points.iter().find(|p| !p.ok).map(|p| p.value);
            let seed_breaks_at = seeds
                .iter()
                .map(|&seed| {
                    values.iter().copied().find(|&v| {
                        let these: Vec<&Row> =
                            at(v).into_iter().filter(|r| r.seed == seed).collect();
                        why_unusable(&these, mean_error(&these), tolerance_gsd).is_some()
                    })
                })
                .collect();
            MethodCurve {
                label: m.label(),
                points,
                breaks_at,
                seed_breaks_at,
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
                Some(_) => format!("breaks at {} = {}", r.factor, m.break_text(&r.values)),
                None => "holds over every value".into(),
            }
        );
    }
    s
}

/// `sweep.svg`: error (GSD, log) against the factor per method, in its family's colour and
/// marker (a second preset of a family dashed), hollow where the value is not usable; a cross
/// and a label where the method breaks.
pub fn chart(r: &SweepReport, path: &Path) -> std::io::Result<()> {
    let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in &r.values {
        x0 = x0.min(*v);
        x1 = x1.max(*v);
    }
    if !x0.is_finite() {
        (x0, x1) = (0.0, 1.0);
    }
    let errs: Vec<f64> = r
        .methods
        .iter()
        .flat_map(|m| m.points.iter().filter_map(|p| p.error_gsd))
        .filter(|e| *e > 0.0)
        .collect();
    let any_error = !errs.is_empty();
    let (e0, e1) = errs
        .iter()
        .chain([&r.tolerance_gsd])
        .filter(|e| **e > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), e| {
            (lo.min(*e), hi.max(*e))
        });
    let x = Axis::linear_padded(x0, x1, 0.05, 8);
    let y = Axis::log(e0, e1, 1.6, 9);
    let (top, bottom) = (y.hi, y.lo);
    let labels: Vec<&str> = r.methods.iter().map(|m| m.label.as_str()).collect();
    let styles = style::series_styles(&labels);
    let tol_colour = RGBColor(120, 120, 120);
    let mut entries = vec![LegendEntry {
        swatch: Swatch::Line {
            colour: tol_colour,
            width: 1,
            dash: Some((6, 4)),
        },
        text: format!("tolerance {} GSD", r.tolerance_gsd),
    }];
    for (m, (s, dash)) in r.methods.iter().zip(&styles) {
        entries.push(LegendEntry {
            swatch: Swatch::LineMarker {
                style: *s,
                dash: *dash,
            },
            text: m.label.clone(),
        });
    }
    if r.methods.iter().any(|m| m.breaks_at.is_some()) {
        entries.push(LegendEntry {
            swatch: Swatch::Cross(RGBColor(60, 60, 60)),
            text: "where the method breaks".into(),
        });
    }
    let legend_w = chart::legend_width(&entries);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (860, 540)).into_drawing_area();
        root.fill(&WHITE).map_err(svg_err)?;
        let mut plot = ChartBuilder::on(&root)
            .caption(
                format!("{}: {} against {}", r.scene, r.error_metric, r.factor),
                chart::font(chart::TITLE_PX),
            )
            .margin(14)
            .margin_right(legend_w + 30)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(x.clone(), y)
            .map_err(svg_err)?;
        chart::draw_axes(
            &mut plot,
            r.factor.as_str(),
            &format!("{} (GSD, log)", r.error_metric),
        )?;
        let tol = r.tolerance_gsd;
        plot.draw_series(DashedLineSeries::new(
            [(x.lo, tol), (x.hi, tol)],
            6,
            4,
            tol_colour.stroke_width(1),
        ))
        .map_err(svg_err)?;
        let mut dots: Vec<(f64, f64)> = Vec::new();
        let mut breaks: Vec<((f64, f64), String)> = Vec::new();
        for (m, (s, dash)) in r.methods.iter().zip(&styles) {
            let pts: Vec<(f64, f64, bool)> = m
                .points
                .iter()
                .filter_map(|p| Some((p.value, p.error_gsd?, p.ok)))
                .collect();
            let line: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.1)).collect();
            match dash {
                None => plot
                    .draw_series(LineSeries::new(line, s.colour.stroke_width(2)))
                    .map(|_| ()),
                Some((d, g)) => plot
                    .draw_series(DashedLineSeries::new(
                        line,
                        *d,
                        *g,
                        s.colour.stroke_width(2),
                    ))
                    .map(|_| ()),
            }
            .map_err(svg_err)?;
            plot.draw_series(pts.iter().map(|p| s.marker((p.0, p.1), 5, p.2)))
                .map_err(svg_err)?;
            dots.extend(pts.iter().map(|p| (p.0, p.1)));
            if let Some(b) = m.breaks_at {
                // A break without an error (the run failed) is marked at the top of the plot.
                let e = m
                    .points
                    .iter()
                    .find(|p| p.value == b)
                    .and_then(|p| p.error_gsd)
                    .unwrap_or(top / 1.3)
                    .clamp(bottom, top);
                plot.draw_series([Cross::new((b, e), 7, s.colour.stroke_width(3))])
                    .map_err(svg_err)?;
                breaks.push(((b, e), format!("{} breaks", m.label)));
            }
        }
        let px = |c: &(f64, f64)| {
            let (a, b) = plot.backend_coord(c);
            (a as f64, b as f64)
        };
        let obstacles: Vec<Rect> = dots
            .iter()
            .map(|d| {
                let (a, b) = px(d);
                Rect::around(a, b, 6.0)
            })
            .collect();
        let bounds = chart::plot_rect(&plot);
        let anchors: Vec<(f64, f64)> = breaks.iter().map(|b| px(&b.0)).collect();
        let texts: Vec<String> = breaks.iter().map(|b| b.1.clone()).collect();
        chart::draw_point_labels(&root, &anchors, &texts, 8.0, bounds, &obstacles)?;
        chart::draw_legend(&root, bounds.x1 as i32 + 18, bounds.y0 as i32, &entries)?;
        if !any_error {
            chart::draw_empty_note(&root, bounds, "no method has an error at any value")?;
        }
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

    #[test]
    fn each_seed_breaks_on_its_own_and_the_spread_is_the_interval() {
        let ms = vec![MethodSpec::parse("rust:default").unwrap()];
        let values = [0.0, 0.1, 0.2];
        let seeded = |preset: &str, seed: u64, err: f64| {
            let mut r = row(preset, "rust:default", Status::Ok, err);
            r.seed = seed;
            r
        };
        let rows = vec![
            seeded("ci+noise=0", 1, 0.2),
            seeded("ci+noise=0.1", 1, 0.4),
            seeded("ci+noise=0.2", 1, 0.5),
            seeded("ci+noise=0", 2, 0.2),
            seeded("ci+noise=0.1", 2, 3.0),
            seeded("ci+noise=0.2", 2, 0.6),
            seeded("ci+noise=0", 3, 0.3),
            seeded("ci+noise=0.1", 3, 0.5),
            seeded("ci+noise=0.2", 3, 4.0),
        ];
        let r = summarise("uas-seed", "ci", "noise", &values, &ms, 1.0, rows, vec![]);
        let m = &r.methods[0];
        // The mean at 0.1 is 1.3 GSD, over the tolerance; seed 2 breaks there, seed 3 later,
        // and seed 1 holds throughout.
        assert_eq!(m.breaks_at, Some(0.1));
        assert_eq!(m.seed_breaks_at, vec![None, Some(0.1), Some(0.2)]);
        assert_eq!(m.break_interval(&values), Some((0.1, None)));
        assert_eq!(m.break_text(&values), "0.1 (seeds 0.1 to holds)");
    }
}
