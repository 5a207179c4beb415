//! Speed-against-accuracy charts (SVG), one per scene: wall time (log) against the headline
//! error (log), one marker per method:settings, the Pareto front joined by a line. Rows that
//! registered only some images are drawn hollow; failures are listed under the chart.

use super::leaderboard::Aggregate;
use evaluate::figures::{SERIES_COLOURS, svg_err};
use plotters::prelude::*;
use std::path::Path;

/// One colour per method family: rust red, colmap blue, pycolmap green.
fn colour(label: &str) -> RGBColor {
    match label.split(':').next() {
        Some("rust") => SERIES_COLOURS[1],
        Some("colmap") => SERIES_COLOURS[0],
        _ => SERIES_COLOURS[2],
    }
}

/// Writes the chart of one scene's aggregates; the y axis is check-point RMSE where every plotted
/// row has it, else camera-centre RMSE, in GSD multiples when the GSD is known.
pub fn write_pareto(
    scene: &str,
    aggs: &[&Aggregate],
    gsd_m: Option<f64>,
    path: &Path,
) -> std::io::Result<()> {
    let use_check = aggs
        .iter()
        .filter(|a| a.failures < a.runs)
        .all(|a| a.get("check_rmse_m").is_some());
    let key = if use_check {
        "check_rmse_m"
    } else {
        "centre_rmse_m"
    };
    let scale = gsd_m.unwrap_or(1.0);
    let unit = if gsd_m.is_some() { "GSD" } else { "m" };
    let pts: Vec<(&Aggregate, f64, f64)> = aggs
        .iter()
        .filter_map(|a| Some((*a, a.get("time_s")?, a.get(key)? / scale)))
        .filter(|(_, t, e)| *t > 0.0 && *e > 0.0)
        .collect();
    let failed: Vec<String> = aggs
        .iter()
        .filter(|a| !pts.iter().any(|p| std::ptr::eq(p.0, **a)))
        .map(|a| {
            format!(
                "{}: {}",
                a.label,
                a.statuses
                    .iter()
                    .find(|s| s.as_str() != "ok")
                    .map(|s| s.chars().take(90).collect::<String>())
                    .unwrap_or_else(|| "no error metric".into())
            )
        })
        .collect();
    let (mut t0, mut t1, mut e0, mut e1) = (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
    for (_, t, e) in &pts {
        t0 = t0.min(*t);
        t1 = t1.max(*t);
        e0 = e0.min(*e);
        e1 = e1.max(*e);
    }
    if pts.is_empty() {
        (t0, t1, e0, e1) = (1.0, 10.0, 0.1, 1.0);
    }
    let (t0, t1) = (t0 / 1.6, t1 * 1.6);
    let (e0, e1) = (e0 / 1.6, e1 * 1.6);
    let height = 520 + 18 * failed.len() as u32;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (860, height)).into_drawing_area();
        root.fill(&WHITE).map_err(svg_err)?;
        let (plot, notes) = root.split_vertically(520);
        let mut chart = ChartBuilder::on(&plot)
            .caption(
                format!("{scene}: speed against accuracy"),
                ("sans-serif", 20),
            )
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(70)
            .build_cartesian_2d((t0..t1).log_scale(), (e0..e1).log_scale())
            .map_err(svg_err)?;
        chart
            .configure_mesh()
            .x_desc("wall time of the method (s, log)")
            .y_desc(format!(
                "{} ({unit}, log)",
                if use_check {
                    "check-point RMSE"
                } else {
                    "camera-centre RMSE"
                }
            ))
            .draw()
            .map_err(svg_err)?;
        let mut front: Vec<(f64, f64)> = pts
            .iter()
            .filter(|p| p.0.pareto)
            .map(|p| (p.1, p.2))
            .collect();
        front.sort_by(|a, b| a.0.total_cmp(&b.0));
        if front.len() > 1 {
            chart
                .draw_series(LineSeries::new(front, BLACK.mix(0.5).stroke_width(1)))
                .map_err(svg_err)?
                .label("Pareto front")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.mix(0.5)));
        }
        for family in ["rust", "colmap", "pycolmap"] {
            let c = colour(family);
            let mine: Vec<&(&Aggregate, f64, f64)> = pts
                .iter()
                .filter(|p| p.0.label.split(':').next() == Some(family))
                .collect();
            if mine.is_empty() {
                continue;
            }
            chart
                .draw_series(mine.iter().map(|p| {
                    let style = if p.0.complete {
                        c.filled()
                    } else {
                        c.stroke_width(2)
                    };
                    Circle::new((p.1, p.2), if p.0.pareto { 7 } else { 5 }, style)
                }))
                .map_err(svg_err)?
                .label(family)
                .legend(move |(x, y)| Circle::new((x + 6, y), 5, c.filled()));
            chart
                .draw_series(mine.iter().map(|p| {
                    Text::new(
                        format!(
                            "{}{}",
                            p.0.label,
                            if p.0.complete { "" } else { " (partial)" }
                        ),
                        (p.1, p.2),
                        ("sans-serif", 13).into_font().color(&BLACK),
                    )
                }))
                .map_err(svg_err)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(svg_err)?;
        for (k, f) in failed.iter().enumerate() {
            notes
                .draw(&Text::new(
                    format!("not plotted: {f}"),
                    (20, 4 + 18 * k as i32),
                    ("sans-serif", 13).into_font().color(&BLACK),
                ))
                .map_err(svg_err)?;
        }
        root.present().map_err(svg_err)?;
    }
    geometry::colmap::write_atomic(path, svg.as_bytes())
}
