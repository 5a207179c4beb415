//! What every SVG chart of the workspace shares, so they read as one set: axes with 1-2-5
//! ticks and short labels ([`ticks`]), a light grid at the ticks only, one colour and marker
//! per method family ([`style`]), point labels clear of points and of each other ([`labels`]),
//! a legend beside the plot rather than over it, and a note in the middle of a chart that has
//! nothing to plot. Sizes are SVG pixels.

pub mod labels;
pub mod style;
pub mod ticks;

use labels::Rect;
use plotters::coord::Shift;
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, Ranged, ValueFormatter};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;
use style::MethodStyle;
use ticks::Axis;

/// A plotters drawing error as an I/O error (the chart writers return `io::Result`).
pub fn svg_err(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// Grid lines: light, and only at the labelled ticks.
pub const GRID: RGBColor = RGBColor(232, 232, 232);
/// Text that explains rather than labels (the empty-chart note, leader lines).
pub const MUTED: RGBColor = RGBColor(110, 110, 110);
pub const TITLE_PX: f64 = 17.0;
pub const DESC_PX: f64 = 13.0;
pub const TICK_PX: f64 = 12.0;
pub const LABEL_PX: f64 = 12.0;

/// A sans-serif font of `px` SVG pixels (plotters writes `size / 1.24` into the SVG).
pub fn font(px: f64) -> TextStyle<'static> {
    ("sans-serif", px * 1.24).into_font().color(&BLACK)
}

/// An [`Axis`] is the plotters coordinate of its chart: its key points are exactly its ticks
/// (no minor lines) and its labels theirs.
impl Ranged for Axis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let t = if self.log {
            (v.max(f64::MIN_POSITIVE).ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln())
        } else {
            (v - self.lo) / (self.hi - self.lo)
        };
        limit.0 + ((limit.1 - limit.0) as f64 * t).round() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.values()
        }
    }

    fn range(&self) -> Range<f64> {
        self.lo..self.hi
    }
}

impl ValueFormatter<f64> for Axis {
    fn format_ext(&self, v: &f64) -> String {
        self.label(*v)
    }
}

/// Draws both axes with their tick labels and descriptions, and the light grid at the ticks.
pub fn draw_axes(
    chart: &mut ChartContext<'_, SVGBackend<'_>, Cartesian2d<Axis, Axis>>,
    x_desc: &str,
    y_desc: &str,
) -> std::io::Result<()> {
    chart
        .configure_mesh()
        .bold_line_style(GRID.stroke_width(1))
        .light_line_style(TRANSPARENT)
        .max_light_lines(0)
        .axis_style(BLACK.mix(0.75).stroke_width(1))
        .set_all_tick_mark_size(4)
        .label_style(font(TICK_PX))
        .axis_desc_style(font(DESC_PX))
        .x_desc(x_desc)
        .y_desc(y_desc)
        .draw()
        .map_err(svg_err)
}

/// The pixel box of a chart's plotting area.
pub fn plot_rect<X: Ranged, Y: Ranged>(
    chart: &ChartContext<'_, SVGBackend<'_>, Cartesian2d<X, Y>>,
) -> Rect {
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    Rect {
        x0: xr.start as f64,
        y0: yr.start as f64,
        x1: xr.end as f64,
        y1: yr.end as f64,
    }
}

/// Says in the middle of the plot why it is empty.
pub fn draw_empty_note(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    plot: Rect,
    text: &str,
) -> std::io::Result<()> {
    let style = font(15.0)
        .color(&MUTED)
        .pos(Pos::new(HPos::Center, VPos::Center));
    area.draw(&Text::new(
        text.to_string(),
        (
            ((plot.x0 + plot.x1) / 2.0) as i32,
            ((plot.y0 + plot.y1) / 2.0) as i32,
        ),
        style,
    ))
    .map_err(svg_err)
}

/// What a legend entry shows beside its text.
#[derive(Debug, Clone, Copy)]
pub enum Swatch {
    Marker {
        style: MethodStyle,
        filled: bool,
        size: u32,
    },
    Line {
        colour: RGBColor,
        width: u32,
        dash: Option<(u32, u32)>,
    },
    /// A line with the family's marker on it (a series of a line chart).
    LineMarker {
        style: MethodStyle,
        dash: Option<(u32, u32)>,
    },
    Bar(RGBColor),
    Cross(RGBColor),
}

#[derive(Debug, Clone)]
pub struct LegendEntry {
    pub swatch: Swatch,
    pub text: String,
}

const LEGEND_PX: f64 = 12.0;
const LEGEND_ROW: i32 = 20;
const SWATCH_W: i32 = 26;

/// The legend's width for these entries, in pixels.
pub fn legend_width(entries: &[LegendEntry]) -> u32 {
    // Narrower than the labels' estimate (which must not underestimate): a wide font only
    // runs into the figure's right margin here.
    let text = entries
        .iter()
        .map(|e| labels::text_size(&e.text, LEGEND_PX).0 * 0.9)
        .fold(0.0, f64::max);
    (text + SWATCH_W as f64 + 16.0).ceil() as u32
}

/// Draws `entries` from the top-left corner (x, y), one a row; returns the box they take.
pub fn draw_legend(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    x: i32,
    y: i32,
    entries: &[LegendEntry],
) -> std::io::Result<Rect> {
    if entries.is_empty() {
        return Ok(Rect::around(x as f64, y as f64, 0.0));
    }
    // No frame: the legend stands beside the plot, and a frame would have to guess the text's
    // width in the reader's font.
    let w = legend_width(entries) as i32;
    let h = LEGEND_ROW * entries.len() as i32 + 8;
    for (k, e) in entries.iter().enumerate() {
        let cy = y + 4 + LEGEND_ROW * k as i32 + LEGEND_ROW / 2;
        let (sx0, sx1) = (x + 8, x + 8 + SWATCH_W);
        let line = |colour: RGBColor, width: u32, dash: Option<(u32, u32)>| {
            let segments: Vec<(i32, i32)> = match dash {
                None => vec![(sx0, sx1)],
                Some((d, g)) => (sx0..sx1)
                    .step_by((d + g) as usize)
                    .map(|a| (a, (a + d as i32).min(sx1)))
                    .collect(),
            };
            for (a, b) in segments {
                area.draw(&PathElement::new(
                    vec![(a, cy), (b, cy)],
                    colour.stroke_width(width),
                ))
                .map_err(svg_err)?;
            }
            Ok::<(), std::io::Error>(())
        };
        let mid = (sx0 + sx1) / 2;
        match e.swatch {
            Swatch::Marker {
                style,
                filled,
                size,
            } => area
                .draw(&style.marker((mid, cy), size, filled))
                .map_err(svg_err)?,
            Swatch::Line {
                colour,
                width,
                dash,
            } => line(colour, width, dash)?,
            Swatch::LineMarker { style, dash } => {
                line(style.colour, 2, dash)?;
                area.draw(&style.marker((mid, cy), 4, true))
                    .map_err(svg_err)?;
            }
            Swatch::Bar(c) => area
                .draw(&Rectangle::new(
                    [(sx0 + 5, cy - 6), (sx1 - 5, cy + 6)],
                    c.mix(0.6).filled(),
                ))
                .map_err(svg_err)?,
            Swatch::Cross(c) => area
                .draw(&Cross::new((mid, cy), 6, c.stroke_width(2)))
                .map_err(svg_err)?,
        }
        area.draw(&Text::new(
            e.text.clone(),
            (sx1 + 8, cy),
            font(LEGEND_PX).pos(Pos::new(HPos::Left, VPos::Center)),
        ))
        .map_err(svg_err)?;
    }
    Ok(Rect {
        x0: x as f64,
        y0: y as f64,
        x1: (x + w) as f64,
        y1: (y + h) as f64,
    })
}

/// Draws point labels placed by [`labels::place`] on the pixel area `area`, a thin leader line
/// from each label set apart from its point.
pub fn draw_point_labels(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    points: &[(f64, f64)],
    texts: &[String],
    marker_px: f64,
    bounds: Rect,
    obstacles: &[Rect],
) -> std::io::Result<()> {
    let placed = labels::place(points, texts, LABEL_PX, marker_px, bounds, obstacles);
    for ((p, text), at) in points.iter().zip(texts).zip(&placed) {
        if at.far {
            // From the point's edge to the nearest point of the label's box.
            let (cx, cy) = (
                p.0.clamp(at.rect.x0, at.rect.x1),
                p.1.clamp(at.rect.y0, at.rect.y1),
            );
            let (dx, dy) = (cx - p.0, cy - p.1);
            let d = (dx * dx + dy * dy).sqrt().max(1e-9);
            let start = (
                p.0 + dx / d * (marker_px + 1.0),
                p.1 + dy / d * (marker_px + 1.0),
            );
            area.draw(&PathElement::new(
                vec![(start.0 as i32, start.1 as i32), (cx as i32, cy as i32)],
                MUTED.stroke_width(1),
            ))
            .map_err(svg_err)?;
        }
        area.draw(&Text::new(
            text.clone(),
            (at.rect.x0.round() as i32, at.rect.y0.round() as i32),
            font(LABEL_PX),
        ))
        .map_err(svg_err)?;
    }
    Ok(())
}
