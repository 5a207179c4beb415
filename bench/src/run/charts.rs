//! Speed-against-accuracy charts (SVG), one per scene: wall time (log) against the headline
//! error (log), one marker per method:settings in its family's colour and shape
//! (`evaluate::chart::style`), the Pareto front as the staircase of the rows no other row beats
//! on both time and error. Rows that registered only some images are drawn hollow; rows with
//! nothing to plot are listed under the chart, and a chart with no point says why in its middle.

use super::leaderboard::Aggregate;
use evaluate::chart::labels::Rect;
use evaluate::chart::style::{self, MethodStyle};
use evaluate::chart::ticks::Axis;
use evaluate::chart::{self, LegendEntry, Swatch, svg_err};
use plotters::prelude::*;
use std::path::Path;

const WIDTH: u32 = 860;
const PLOT_HEIGHT: u32 = 540;
const NOTE_ROW: u32 = 18;
/// Half sizes of the markers (px): rows on the front are drawn larger.
const MARKER: u32 = 6;
const FRONT_MARKER: u32 = 8;

/// One plotted row: time (s) and error, in the chart's units.
struct Point<'a> {
    agg: &'a Aggregate,
    time_s: f64,
    error: f64,
}

impl Point<'_> {
    /// Drawn filled and eligible for the front: every image registered, every run accurate.
    fn solid(&self) -> bool {
        self.agg.complete && !self.agg.inaccurate
    }
}

/// The rows no other complete row beats on both time and error (the leaderboard's rule, applied
/// to the plotted values so markers and staircase agree with what is drawn).
fn front(pts: &[Point]) -> Vec<bool> {
    pts.iter()
        .enumerate()
        .map(|(i, p)| {
            p.solid()
                && !pts.iter().enumerate().any(|(j, q)| {
                    j != i
                        && q.solid()
                        && q.time_s <= p.time_s
                        && q.error <= p.error
                        && (q.time_s < p.time_s || q.error < p.error)
                })
        })
        .collect()
}

/// The staircase through the front's points sorted by time: from each point right to the next
/// one's time, then down to its error (the edge of the region the front dominates).
fn staircase(mut corners: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    corners.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut path = Vec::new();
    for (k, c) in corners.iter().enumerate() {
        if k > 0 {
            path.push((c.0, corners[k - 1].1));
        }
        path.push(*c);
    }
    path
}

/// The families present, the benchmark's own first (in their table order), then others by name.
fn families<'a>(pts: &[Point<'a>]) -> Vec<&'a str> {
    let mut out: Vec<&str> = Vec::new();
    for p in pts {
        let f = style::family(&p.agg.label);
        if !out.contains(&f) {
            out.push(f);
        }
    }
    let order = |f: &str| {
        ["rust", "colmap", "pycolmap", "openmvg-rs"]
            .iter()
            .position(|k| *k == f)
            .unwrap_or(usize::MAX)
    };
    out.sort_by(|a, b| order(a).cmp(&order(b)).then(a.cmp(b)));
    out
}

fn truncate(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        format!("{}...", s.chars().take(n - 3).collect::<String>())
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
        .filter(|a| a.scored > 0 && !a.reference)
        .all(|a| a.get("check_rmse_m").is_some());
    let key = if use_check {
        "check_rmse_m"
    } else {
        "centre_rmse_m"
    };
    let scale = gsd_m.unwrap_or(1.0);
    let unit = if gsd_m.is_some() { "GSD" } else { "m" };
    let ceiling = aggs
        .iter()
        .find(|a| a.reference)
        .and_then(|a| a.get(key))
        .map(|e| e / scale)
        .filter(|e| *e > 0.0);
    let methods: Vec<&Aggregate> = aggs.iter().copied().filter(|a| !a.reference).collect();
    let aggs = &methods[..];
    let pts = plotted(aggs, key, scale);
    let failed = not_plotted(aggs, &pts);
    let (x, y) = axes(&pts, ceiling);
    let (t0, t1) = (x.lo, x.hi);
    let on_front = front(&pts);
    let entries = legend(&pts, &on_front);
    let legend_w = chart::legend_width(&entries);
    let height =
        PLOT_HEIGHT + NOTE_ROW * failed.len() as u32 + if failed.is_empty() { 0 } else { 8 };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(svg_err)?;
        let (plot_area, notes) = root.split_vertically(PLOT_HEIGHT);
        let mut plot = ChartBuilder::on(&plot_area)
            .caption(
                format!("{scene}: speed against accuracy"),
                chart::font(chart::TITLE_PX),
            )
            .margin(14)
            .margin_right(legend_w + 30)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(x, y)
            .map_err(svg_err)?;
        chart::draw_axes(
            &mut plot,
            "wall time of the method (s, log)",
            &format!(
                "{} ({unit}, log)",
                if use_check {
                    "check-point RMSE"
                } else {
                    "camera-centre RMSE"
                }
            ),
        )?;
        let steps = staircase(
            pts.iter()
                .zip(&on_front)
                .filter(|(_, f)| **f)
                .map(|(p, _)| (p.time_s, p.error))
                .collect(),
        );
        if let Some(c) = ceiling {
            // The reference row: what the metrics allow (truth:ceiling), across the plot.
            let grey = RGBColor(120, 120, 120);
            plot.draw_series(DashedLineSeries::new(
                [(t0, c), (t1, c)],
                6,
                4,
                grey.stroke_width(1),
            ))
            .map_err(svg_err)?;
            plot.draw_series([Text::new(
                "truth ceiling".to_string(),
                // Above the line: the text hangs from its anchor.
                (t0 * 1.08, c * 1.22),
                chart::font(11.0).color(&grey),
            )])
            .map_err(svg_err)?;
        }
        if steps.len() > 1 {
            plot.draw_series(LineSeries::new(
                steps.clone(),
                RGBColor(90, 90, 90).stroke_width(2),
            ))
            .map_err(svg_err)?;
        }
        for (p, f) in pts.iter().zip(&on_front) {
            let s = style::method_style(&p.agg.label);
            let size = if *f { FRONT_MARKER } else { MARKER };
            plot.draw_series([s.marker((p.time_s, p.error), size, p.solid())])
                .map_err(svg_err)?;
        }
        let px = |c: (f64, f64)| {
            let (a, b) = plot.backend_coord(&c);
            (a as f64, b as f64)
        };
        // The staircase's segments, so labels keep off the line where they can.
        let segments: Vec<Rect> = steps
            .windows(2)
            .map(|w| {
                let (a, b) = (px(w[0]), px(w[1]));
                Rect {
                    x0: a.0.min(b.0) - 2.0,
                    y0: a.1.min(b.1) - 2.0,
                    x1: a.0.max(b.0) + 2.0,
                    y1: a.1.max(b.1) + 2.0,
                }
            })
            .collect();
        let anchors: Vec<(f64, f64)> = pts.iter().map(|p| px((p.time_s, p.error))).collect();
        let texts: Vec<String> = pts
            .iter()
            .map(|p| {
                format!(
                    "{}{}{}",
                    p.agg.label,
                    if p.agg.complete { "" } else { " (partial)" },
                    if p.agg.inaccurate {
                        " (inaccurate)"
                    } else {
                        ""
                    }
                )
            })
            .collect();
        let bounds = chart::plot_rect(&plot);
        chart::draw_point_labels(
            &plot_area,
            &anchors,
            &texts,
            FRONT_MARKER as f64,
            bounds,
            &segments,
        )?;
        chart::draw_legend(
            &plot_area,
            bounds.x1 as i32 + 18,
            bounds.y0 as i32,
            &entries,
        )?;
        if pts.is_empty() {
            let why = if aggs.iter().all(|a| a.scored == 0) {
                "no method reconstructed this scene"
            } else {
                "no reconstruction of this scene has a time and an error to plot"
            };
            chart::draw_empty_note(&plot_area, bounds, why)?;
        }
        for (k, f) in failed.iter().enumerate() {
            notes
                .draw(&Text::new(
                    f.clone(),
                    (20, 4 + (NOTE_ROW * k as u32) as i32),
                    chart::font(12.0),
                ))
                .map_err(svg_err)?;
        }
        root.present().map_err(svg_err)?;
    }
    geometry::colmap::write_atomic(path, svg.as_bytes())
}

/// The rows with a time and an error to plot (the error over `scale`).
fn plotted<'a>(aggs: &[&'a Aggregate], key: &str, scale: f64) -> Vec<Point<'a>> {
    aggs.iter()
        .filter_map(|a| {
            Some(Point {
                agg: a,
                time_s: a.get("time_s")?,
                error: a.get(key)? / scale,
            })
        })
        .filter(|p| p.time_s > 0.0 && p.error > 0.0)
        .collect()
}

/// One note per row that is not plotted, with why.
fn not_plotted(aggs: &[&Aggregate], pts: &[Point]) -> Vec<String> {
    aggs.iter()
        .filter(|a| !pts.iter().any(|p| std::ptr::eq(p.agg, **a)))
        .map(|a| {
            let why = a
                .statuses
                .iter()
                .find(|s| s.as_str() != "ok")
                .cloned()
                .unwrap_or_else(|| "no error metric".into());
            truncate(&format!("not plotted: {}: {why}", a.label), 112)
        })
        .collect()
}

/// Log axes around the plotted points and the ceiling's error, if any (a default decade or
/// two without points).
fn axes(pts: &[Point], ceiling: Option<f64>) -> (Axis, Axis) {
    if pts.is_empty() {
        (Axis::log(1.0, 100.0, 1.0, 9), Axis::log(0.1, 10.0, 1.0, 9))
    } else {
        let range = |v: &dyn Fn(&Point) -> f64| {
            pts.iter()
                .map(v)
                .fold((f64::INFINITY, 0.0f64), |(lo, hi), x| {
                    (lo.min(x), hi.max(x))
                })
        };
        let (t0, t1) = range(&|p| p.time_s);
        let (mut e0, mut e1) = range(&|p| p.error);
        if let Some(c) = ceiling {
            (e0, e1) = (e0.min(c), e1.max(c));
        }
        (Axis::log(t0, t1, 1.3, 9), Axis::log(e0, e1, 1.3, 9))
    }
}

/// The legend: a marker per method family, the front's line, the hollow markers' meaning.
fn legend(pts: &[Point], on_front: &[bool]) -> Vec<LegendEntry> {
    let fams = families(&pts);
    let mut entries: Vec<LegendEntry> = fams
        .iter()
        .map(|f| LegendEntry {
            swatch: Swatch::Marker {
                style: style::method_style(f),
                filled: true,
                size: MARKER,
            },
            text: f.to_string(),
        })
        .collect();
    if on_front.iter().filter(|f| **f).count() > 0 {
        entries.push(LegendEntry {
            swatch: Swatch::Line {
                colour: RGBColor(90, 90, 90),
                width: 2,
                dash: None,
            },
            text: "Pareto front (large markers)".into(),
        });
    }
    if pts.iter().any(|p| !p.solid()) {
        entries.push(LegendEntry {
            swatch: Swatch::Marker {
                style: MethodStyle {
                    colour: RGBColor(90, 90, 90),
                    marker: style::MarkerShape::Circle,
                },
                filled: false,
                size: MARKER,
            },
            text: "hollow: some images unregistered, or inaccurate".into(),
        });
    }
    entries
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_front_is_a_staircase_of_the_rows_nothing_beats() {
        // Sorted by time; from each row right to the next row's time, then down to its error.
        let s = staircase(vec![(50.0, 0.1), (10.0, 0.5), (20.0, 0.2)]);
        assert_eq!(
            s,
            [
                (10.0, 0.5),
                (20.0, 0.5),
                (20.0, 0.2),
                (50.0, 0.2),
                (50.0, 0.1)
            ]
        );
        assert!(staircase(vec![]).is_empty());
    }
}
