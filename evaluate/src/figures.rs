//! Pictures a surveyor would rather look at than read (like the paper's figures 6-8): gridded
//! maps as PNG heatmaps with a colour bar and the area of interest outlined, signed-error
//! histograms (SVG), and a profile through the cube (SVG).
//!
//! The PNG labels use a 3 x 5 pixel font drawn here (digits, sign, point, `e`, `m`): the image
//! crate draws no text and imageproc's needs a font file that a fresh machine does not have.

use crate::chart::ticks::Axis;
use crate::chart::{self, LegendEntry, Swatch, style, svg_err};
use crate::score::Histogram;
use glam::{DVec2, DVec3};
use plotters::prelude::*;
use std::path::Path;

/// What a grid cell shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapKind {
    /// Mean point height (m).
    Elevation,
    /// Mean signed distance to the true surface (m), diverging colours around zero.
    SignedError,
    /// Points per cell.
    PointCount,
    /// Standard deviation of the signed distance in the cell (m).
    ErrorStd,
}

impl MapKind {
    pub fn name(self) -> &'static str {
        match self {
            MapKind::Elevation => "elevation",
            MapKind::SignedError => "signed_error",
            MapKind::PointCount => "point_count",
            MapKind::ErrorStd => "error_std",
        }
    }
}

/// Per-cell statistics of a cloud on a regular xy grid.
#[derive(Debug, Clone)]
pub struct Grid {
    pub origin: DVec2,
    pub cell_m: f64,
    pub nx: usize,
    pub ny: usize,
    count: Vec<u32>,
    sum_z: Vec<f64>,
    sum_d: Vec<f64>,
    sum_d2: Vec<f64>,
}

impl Grid {
    /// Bins `points` (with their signed distances) into cells of `cell_m` over `extent`
    /// (`[x_min, y_min, x_max, y_max]`); points outside are ignored.
    pub fn new(points: &[DVec3], signed: &[f64], extent: [f64; 4], cell_m: f64) -> Grid {
        let nx = (((extent[2] - extent[0]) / cell_m).ceil() as usize).clamp(1, 4000);
        let ny = (((extent[3] - extent[1]) / cell_m).ceil() as usize).clamp(1, 4000);
        let mut g = Grid {
            origin: DVec2::new(extent[0], extent[1]),
            cell_m,
            nx,
            ny,
            count: vec![0; nx * ny],
            sum_z: vec![0.0; nx * ny],
            sum_d: vec![0.0; nx * ny],
            sum_d2: vec![0.0; nx * ny],
        };
        for (p, d) in points.iter().zip(signed) {
            let i = ((p.x - g.origin.x) / cell_m).floor();
            let j = ((p.y - g.origin.y) / cell_m).floor();
            if i < 0.0 || j < 0.0 || i >= nx as f64 || j >= ny as f64 {
                continue;
            }
            let k = j as usize * nx + i as usize;
            g.count[k] += 1;
            g.sum_z[k] += p.z;
            g.sum_d[k] += d;
            g.sum_d2[k] += d * d;
        }
        g
    }

    /// The value of cell (i, j) (j north), `None` where the cell has too few points.
    pub fn value(&self, kind: MapKind, i: usize, j: usize) -> Option<f64> {
        let k = j * self.nx + i;
        let n = self.count[k] as f64;
        match kind {
            MapKind::PointCount => Some(n),
            _ if n == 0.0 => None,
            MapKind::Elevation => Some(self.sum_z[k] / n),
            MapKind::SignedError => Some(self.sum_d[k] / n),
            MapKind::ErrorStd if n < 2.0 => None,
            MapKind::ErrorStd => {
                let m = self.sum_d[k] / n;
                Some((self.sum_d2[k] / n - m * m).max(0.0).sqrt())
            }
        }
    }
}

/// Viridis, by its five control colours, interpolated.
fn viridis(t: f64) -> [u8; 3] {
    const C: [[f64; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let t = t.clamp(0.0, 1.0) * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f64;
    [0, 1, 2].map(|k| (C[i][k] + (C[i + 1][k] - C[i][k]) * f).round() as u8)
}

/// Blue - white - red for signed values (`t` in [0, 1], 0.5 is zero).
fn diverging(t: f64) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let (blue, white, red) = (
        [33.0, 102.0, 172.0],
        [247.0, 247.0, 247.0],
        [178.0, 24.0, 43.0],
    );
    let (a, b, f) = if t < 0.5 {
        (blue, white, t * 2.0)
    } else {
        (white, red, t * 2.0 - 1.0)
    };
    [0, 1, 2].map(|k| (a[k] + (b[k] - a[k]) * f).round() as u8)
}

/// 3 x 5 glyphs, rows top to bottom, 3 bits each (MSB left).
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '-' => [0, 0, 7, 0, 0],
        '+' => [0, 2, 7, 2, 0],
        '.' => [0, 0, 0, 0, 2],
        'e' => [0, 7, 7, 4, 7],
        'm' => [0, 0, 7, 7, 5],
        _ => [0; 5],
    }
}

fn draw_text(img: &mut image::RgbImage, x: u32, y: u32, text: &str, scale: u32) {
    for (n, c) in text.chars().enumerate() {
        let g = glyph(c);
        for (row, bits) in g.iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            let px = x + (n as u32 * 4 + col) * scale + dx;
                            let py = y + row as u32 * scale + dy;
                            if px < img.width() && py < img.height() {
                                img.put_pixel(px, py, image::Rgb([0, 0, 0]));
                            }
                        }
                    }
                }
            }
        }
    }
}

fn label(v: f64) -> String {
    if v != 0.0 && (v.abs() < 0.01 || v.abs() >= 1e4) {
        format!("{v:.2e}")
    } else {
        format!("{v:.3}")
    }
}

/// Renders one map to PNG: cells north up, empty cells light grey, the AOI outlined in black,
/// a colour bar on the right labelled with its range (m, or points for counts).
pub fn write_map(
    grid: &Grid,
    kind: MapKind,
    aoi: Option<[f64; 4]>,
    path: &Path,
) -> std::io::Result<()> {
    let values: Vec<Option<f64>> = (0..grid.ny)
        .flat_map(|j| (0..grid.nx).map(move |i| (i, j)))
        .map(|(i, j)| grid.value(kind, i, j))
        .collect();
    let mut finite: Vec<f64> = values.iter().flatten().copied().collect();
    finite.sort_by(f64::total_cmp);
    let q = |f: f64| {
        finite
            .get(((finite.len().max(1) - 1) as f64 * f).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    // Robust ranges: 2nd-98th percentile, symmetric about zero for signed error.
    let (lo, hi) = match kind {
        MapKind::SignedError => {
            let m = q(0.02).abs().max(q(0.98).abs()).max(1e-12);
            (-m, m)
        }
        MapKind::PointCount => (0.0, q(1.0).max(1.0)),
        _ => (q(0.02), q(0.98).max(q(0.02) + 1e-12)),
    };
    let px = ((800 / grid.nx.max(1)).max(1) as u32).min(16);
    let (map_w, map_h) = (grid.nx as u32 * px, grid.ny as u32 * px);
    let bar_x = map_w + 12;
    let width = bar_x + 20 + 8 + 60;
    let height = map_h.max(120) + 20;
    let mut img = image::RgbImage::from_pixel(width, height, image::Rgb([255, 255, 255]));
    let colour = |t: f64| {
        if kind == MapKind::SignedError {
            diverging(t)
        } else {
            viridis(t)
        }
    };
    for j in 0..grid.ny {
        for i in 0..grid.nx {
            let c = match values[j * grid.nx + i] {
                Some(v) => colour((v - lo) / (hi - lo)),
                None => [225, 225, 225],
            };
            // Row 0 of the image is the north edge.
            let y0 = (grid.ny - 1 - j) as u32 * px + 10;
            for dy in 0..px {
                for dx in 0..px {
                    img.put_pixel(i as u32 * px + dx, y0 + dy, image::Rgb(c));
                }
            }
        }
    }
    if let Some(a) = aoi {
        let to_px = |x: f64, y: f64| -> (i64, i64) {
            (
                ((x - grid.origin.x) / grid.cell_m * px as f64).round() as i64,
                (map_h as f64 - (y - grid.origin.y) / grid.cell_m * px as f64).round() as i64 + 10,
            )
        };
        let (x0, y1) = to_px(a[0], a[1]);
        let (x1, y0) = to_px(a[2], a[3]);
        let mut put = |x: i64, y: i64| {
            if x >= 0 && y >= 0 && (x as u32) < map_w && (y as u32) < height {
                img.put_pixel(x as u32, y as u32, image::Rgb([0, 0, 0]));
            }
        };
        for x in x0..=x1 {
            put(x, y0);
            put(x, y1);
        }
        for y in y0..=y1 {
            put(x0, y);
            put(x1, y);
        }
    }
    let bar_h = map_h.max(120) - 20;
    for y in 0..bar_h {
        let t = 1.0 - y as f64 / (bar_h - 1).max(1) as f64;
        for x in 0..20 {
            img.put_pixel(bar_x + x, 20 + y, image::Rgb(colour(t)));
        }
    }
    draw_text(&mut img, bar_x + 24, 18, &label(hi), 2);
    draw_text(
        &mut img,
        bar_x + 24,
        20 + bar_h / 2 - 5,
        &label((lo + hi) / 2.0),
        2,
    );
    draw_text(&mut img, bar_x + 24, 20 + bar_h - 10, &label(lo), 2);
    if kind != MapKind::PointCount {
        draw_text(&mut img, bar_x + 24, 4, "m", 2);
    }
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(std::io::Error::other)?;
    geometry::colmap::write_atomic(path, &bytes)
}

/// Signed-error histograms as fractions of each cloud's points, one line per reconstruction
/// (a single one is drawn as bars), error in millimetres. A series is named by its method label
/// (`rust:default`), which picks its colour ([`chart::style`]).
pub fn write_histograms(
    series: &[(String, Histogram)],
    title: &str,
    path: &Path,
) -> std::io::Result<()> {
    let edges = series
        .first()
        .map(|s| s.1.edges_m.clone())
        .unwrap_or_else(|| vec![-1e-3, 1e-3]);
    let frac = |h: &Histogram| -> Vec<f64> {
        let total = (h.counts.iter().sum::<u64>() + h.below + h.above).max(1) as f64;
        h.counts.iter().map(|c| *c as f64 / total).collect()
    };
    let ymax = series
        .iter()
        .flat_map(|(_, h)| frac(h))
        .fold(0.0f64, f64::max)
        .max(1e-6)
        * 1.1;
    let x = Axis::linear(edges[0] * 1e3, edges[edges.len() - 1] * 1e3, 8);
    let y = Axis::linear(0.0, ymax, 5);
    let names: Vec<&str> = series.iter().map(|s| s.0.as_str()).collect();
    let styles = style::series_styles(&names);
    let entries: Vec<LegendEntry> = series
        .iter()
        .zip(&styles)
        .map(|((name, _), (s, dash))| LegendEntry {
            swatch: if series.len() == 1 {
                Swatch::Bar(s.colour)
            } else {
                Swatch::Line {
                    colour: s.colour,
                    width: 2,
                    dash: *dash,
                }
            },
            text: name.clone(),
        })
        .collect();
    let legend_w = chart::legend_width(&entries);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (860, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(svg_err)?;
        let mut plot = ChartBuilder::on(&root)
            .caption(title, chart::font(chart::TITLE_PX))
            .margin(12)
            .margin_right(legend_w + 24)
            .x_label_area_size(44)
            .y_label_area_size(60)
            .build_cartesian_2d(x, y)
            .map_err(svg_err)?;
        chart::draw_axes(
            &mut plot,
            "signed distance to the true surface (mm)",
            "fraction of points",
        )?;
        for ((_, h), (s, dash)) in series.iter().zip(&styles) {
            let f = frac(h);
            let colour = s.colour;
            if series.len() == 1 {
                plot.draw_series(f.iter().enumerate().map(|(i, v)| {
                    Rectangle::new(
                        [(h.edges_m[i] * 1e3, 0.0), (h.edges_m[i + 1] * 1e3, *v)],
                        colour.mix(0.6).filled(),
                    )
                }))
                .map_err(svg_err)?;
                continue;
            }
            let pts: Vec<(f64, f64)> = f
                .iter()
                .enumerate()
                .map(|(i, v)| ((h.edges_m[i] + h.edges_m[i + 1]) * 0.5e3, *v))
                .collect();
            match dash {
                None => plot
                    .draw_series(LineSeries::new(pts, colour.stroke_width(2)))
                    .map(|_| ()),
                Some((d, g)) => plot
                    .draw_series(DashedLineSeries::new(pts, *d, *g, colour.stroke_width(2)))
                    .map(|_| ()),
            }
            .map_err(svg_err)?;
        }
        let r = chart::plot_rect(&plot);
        chart::draw_legend(&root, r.x1 as i32 + 16, r.y0 as i32, &entries)?;
        root.present().map_err(svg_err)?;
    }
    geometry::colmap::write_atomic(path, svg.as_bytes())
}

/// The points within `half_width_m` of the line `y = y0` between `x_range`, as (x, z), at most
/// `max_points` of them (an even stride through the rest, so a dense cloud's section stays a
/// readable figure).
pub fn section_points(
    points: &[DVec3],
    y0: f64,
    half_width_m: f64,
    x_range: (f64, f64),
    max_points: usize,
) -> Vec<(f64, f64)> {
    let near: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| (p.y - y0).abs() <= half_width_m && p.x >= x_range.0 && p.x <= x_range.1)
        .map(|p| (p.x, p.z))
        .collect();
    let stride = near.len().div_ceil(max_points.max(1)).max(1);
    near.into_iter().step_by(stride).collect()
}

/// The true surface along the section: (x, `truth(x)`) at 801 positions across `x_range`.
pub fn section_truth(x_range: (f64, f64), truth: &dyn Fn(f64) -> Option<f64>) -> Vec<(f64, f64)> {
    (0..=800)
        .filter_map(|k| {
            let x = x_range.0 + (x_range.1 - x_range.0) * k as f64 / 800.0;
            truth(x).map(|z| (x, z))
        })
        .collect()
}

/// The marker of the k-th series of one family in a profile: the family's colour, a shape of
/// its own, so levels of one method stay apart.
fn series_marker(label: &str, k: usize) -> style::MethodStyle {
    use style::MarkerShape::*;
    let mut s = style::method_style(label);
    if k > 0 {
        s.marker = [s.marker, Square, TriangleUp, Diamond, TriangleDown, Circle][k % 6];
    }
    s
}

/// A vertical profile through the section of [`section_points`]: each series' points (x, z)
/// against the true surface `line`, in the colour of its `METHOD:PRESET` label.
pub fn write_profile(
    series: &[(String, Vec<(f64, f64)>)],
    line: &[(f64, f64)],
    x_range: (f64, f64),
    half_width_m: f64,
    title: &str,
    path: &Path,
) -> std::io::Result<()> {
    let zs = series
        .iter()
        .flat_map(|s| s.1.iter())
        .chain(line)
        .map(|p| p.1);
    let (zlo, zhi) = zs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), z| {
        (a.min(z), b.max(z))
    });
    let (zlo, zhi) = if zlo.is_finite() {
        (zlo - 0.5, zhi + 0.5)
    } else {
        (0.0, 1.0)
    };
    let x = Axis::linear(x_range.0, x_range.1, 8);
    let z = Axis::linear(zlo, zhi, 5);
    let labels: Vec<&str> = series.iter().map(|s| s.0.as_str()).collect();
    let dashes = style::series_styles(&labels);
    let markers: Vec<style::MethodStyle> = labels
        .iter()
        .zip(&dashes)
        .enumerate()
        .map(|(i, (l, _))| {
            let same = labels[..i]
                .iter()
                .filter(|m| style::family(m) == style::family(l));
            series_marker(l, same.count())
        })
        .collect();
    let mut entries = vec![LegendEntry {
        swatch: Swatch::Line {
            colour: BLACK,
            width: 2,
            dash: None,
        },
        text: "true surface".into(),
    }];
    for ((name, _), m) in series.iter().zip(&markers) {
        entries.push(LegendEntry {
            swatch: Swatch::Marker {
                style: *m,
                filled: true,
                size: 3,
            },
            text: name.clone(),
        });
    }
    let legend_w = chart::legend_width(&entries);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (860, 400)).into_drawing_area();
        root.fill(&WHITE).map_err(svg_err)?;
        let mut plot = ChartBuilder::on(&root)
            .caption(
                format!("{title} (points within {half_width_m:.2} m)"),
                chart::font(chart::TITLE_PX),
            )
            .margin(12)
            .margin_right(legend_w + 24)
            .x_label_area_size(44)
            .y_label_area_size(60)
            .build_cartesian_2d(x, z)
            .map_err(svg_err)?;
        chart::draw_axes(&mut plot, "x (m, east)", "z (m)")?;
        plot.draw_series(LineSeries::new(line.to_vec(), BLACK.stroke_width(2)))
            .map_err(svg_err)?;
        for ((_, pts), m) in series.iter().zip(&markers) {
            plot.draw_series(pts.iter().map(|p| m.marker(*p, 2, true)))
                .map_err(svg_err)?;
        }
        let r = chart::plot_rect(&plot);
        chart::draw_legend(&root, r.x1 as i32 + 16, r.y0 as i32, &entries)?;
        root.present().map_err(svg_err)?;
    }
    geometry::colmap::write_atomic(path, svg.as_bytes())
}

/// The highest point of the mesh on the vertical line through (x, y), if any face covers it.
pub fn mesh_height(tris: &[[DVec3; 3]], x: f64, y: f64) -> Option<f64> {
    let mut best: Option<f64> = None;
    for [a, b, c] in tris {
        // Barycentric coordinates of (x, y) in the triangle's xy projection.
        let d = (b.x - a.x) * (c.y - a.y) - (c.x - a.x) * (b.y - a.y);
        if d.abs() < 1e-15 {
            continue;
        }
        let u = ((x - a.x) * (c.y - a.y) - (c.x - a.x) * (y - a.y)) / d;
        let v = ((b.x - a.x) * (y - a.y) - (x - a.x) * (b.y - a.y)) / d;
        if u >= 0.0 && v >= 0.0 && u + v <= 1.0 {
            let z = a.z + u * (b.z - a.z) + v * (c.z - a.z);
            best = Some(best.map_or(z, |m: f64| m.max(z)));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_statistics() {
        let pts = [
            DVec3::new(0.1, 0.1, 1.0),
            DVec3::new(0.2, 0.3, 3.0),
            DVec3::new(1.2, 0.1, 5.0),
        ];
        let d = [0.1, 0.3, -1.0];
        let g = Grid::new(&pts, &d, [0.0, 0.0, 2.0, 1.0], 1.0);
        assert_eq!((g.nx, g.ny), (2, 1));
        assert_eq!(g.value(MapKind::PointCount, 0, 0), Some(2.0));
        assert_eq!(g.value(MapKind::Elevation, 0, 0), Some(2.0));
        assert!((g.value(MapKind::SignedError, 0, 0).unwrap() - 0.2).abs() < 1e-12);
        assert!((g.value(MapKind::ErrorStd, 0, 0).unwrap() - 0.1).abs() < 1e-12);
        assert_eq!(
            g.value(MapKind::ErrorStd, 1, 0),
            None,
            "one point has no spread"
        );
    }

    #[test]
    fn mesh_height_finds_the_top() {
        let tris = [
            [
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(2.0, 0.0, 0.0),
                DVec3::new(0.0, 2.0, 0.0),
            ],
            [
                DVec3::new(0.0, 0.0, 1.0),
                DVec3::new(2.0, 0.0, 1.0),
                DVec3::new(0.0, 2.0, 3.0),
            ],
        ];
        assert!((mesh_height(&tris, 0.5, 0.5).unwrap() - 1.5).abs() < 1e-12);
        assert_eq!(mesh_height(&tris, 3.0, 3.0), None);
    }
}
