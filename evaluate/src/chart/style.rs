//! One colour and one marker per method family (the text before `:` in `METHOD:PRESET`), the
//! same in every chart and on the results page: rust red circles, colmap blue squares, pycolmap
//! green triangles, openmvg-rs orange diamonds; any other family a fallback picked by a hash of its name, so it keeps its
//! look from run to run.

use plotters::element::{Drawable, PointCollection};
use plotters::prelude::DrawingBackend;
use plotters::style::{Color, RGBColor, ShapeStyle, WHITE};
use plotters_backend::{BackendCoord, DrawingErrorKind};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkerShape {
    Circle,
    Square,
    TriangleUp,
    Diamond,
    TriangleDown,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MethodStyle {
    pub colour: RGBColor,
    pub marker: MarkerShape,
}

/// The families the benchmark runs (matplotlib's first colours).
const FAMILIES: [(&str, MethodStyle); 4] = [
    (
        "rust",
        MethodStyle {
            colour: RGBColor(214, 39, 40),
            marker: MarkerShape::Circle,
        },
    ),
    (
        "colmap",
        MethodStyle {
            colour: RGBColor(31, 119, 180),
            marker: MarkerShape::Square,
        },
    ),
    (
        "pycolmap",
        MethodStyle {
            colour: RGBColor(44, 160, 44),
            marker: MarkerShape::TriangleUp,
        },
    ),
    (
        "openmvg-rs",
        MethodStyle {
            colour: RGBColor(255, 127, 14),
            marker: MarkerShape::Diamond,
        },
    ),
];

/// Colours and markers for families not in [`FAMILIES`] (none of theirs).
const FALLBACK_COLOURS: [RGBColor; 4] = [
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];
const FALLBACK_MARKERS: [MarkerShape; 1] = [MarkerShape::TriangleDown];

/// The family of a `METHOD:PRESET` label (the whole label when it has no `:`).
pub fn family(label: &str) -> &str {
    label.split(':').next().unwrap_or(label)
}

/// The style of a method label's family.
pub fn method_style(label: &str) -> MethodStyle {
    let f = family(label);
    if let Some((_, s)) = FAMILIES.iter().find(|(name, _)| *name == f) {
        return *s;
    }
    // FNV-1a: a fixed hash, unlike std's randomly keyed one.
    let h = f.bytes().fold(0xcbf29ce484222325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    });
    MethodStyle {
        colour: FALLBACK_COLOURS[(h % FALLBACK_COLOURS.len() as u64) as usize],
        marker: FALLBACK_MARKERS[((h >> 32) % FALLBACK_MARKERS.len() as u64) as usize],
    }
}

/// How the k-th line of one family in a chart is dashed (dash, gap in px; solid first), so two
/// presets of one method stay apart without a colour of their own.
pub fn dash(k: usize) -> Option<(u32, u32)> {
    [None, Some((8, 5)), Some((2, 4)), Some((12, 4))][k % 4]
}

/// The style and dash of each series of one chart: a series sharing its family's look with an
/// earlier one is dashed.
pub fn series_styles(labels: &[&str]) -> Vec<(MethodStyle, Option<(u32, u32)>)> {
    let styles: Vec<MethodStyle> = labels.iter().map(|l| method_style(l)).collect();
    styles
        .iter()
        .enumerate()
        .map(|(i, s)| (*s, dash(styles[..i].iter().filter(|t| *t == s).count())))
        .collect()
}

impl MethodStyle {
    /// `#rrggbb`, for the results page.
    pub fn hex(&self) -> String {
        let RGBColor(r, g, b) = self.colour;
        format!("#{r:02x}{g:02x}{b:02x}")
    }

    /// The marker as a character, for the results page's tables.
    pub fn glyph(&self) -> char {
        match self.marker {
            MarkerShape::Circle => '\u{25CF}',
            MarkerShape::Square => '\u{25A0}',
            MarkerShape::TriangleUp => '\u{25B2}',
            MarkerShape::Diamond => '\u{25C6}',
            MarkerShape::TriangleDown => '\u{25BC}',
        }
    }

    /// This family's marker at `at`, `size` px from centre to edge, filled or hollow.
    pub fn marker<C>(&self, at: C, size: u32, filled: bool) -> Marker<C> {
        Marker {
            at,
            shape: self.marker,
            size,
            colour: self.colour,
            filled,
        }
    }
}

/// A plotters element drawing a [`MarkerShape`]; hollow markers are white inside, so grid lines
/// do not cross them.
pub struct Marker<C> {
    pub at: C,
    pub shape: MarkerShape,
    pub size: u32,
    pub colour: RGBColor,
    pub filled: bool,
}

/// The outline of a shape around (0, 0), y down.
fn outline(shape: MarkerShape, r: f64) -> Vec<(f64, f64)> {
    match shape {
        MarkerShape::Circle => (0..20)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 20.0;
                (r * a.cos(), r * a.sin())
            })
            .collect(),
        MarkerShape::Square => {
            let s = r * 0.9;
            vec![(-s, -s), (s, -s), (s, s), (-s, s)]
        }
        MarkerShape::TriangleUp => vec![(0.0, -1.15 * r), (r, 0.75 * r), (-r, 0.75 * r)],
        MarkerShape::TriangleDown => vec![(0.0, 1.15 * r), (r, -0.75 * r), (-r, -0.75 * r)],
        MarkerShape::Diamond => vec![(0.0, -1.2 * r), (r, 0.0), (0.0, 1.2 * r), (-r, 0.0)],
    }
}

impl<'a, C> PointCollection<'a, C> for &'a Marker<C> {
    type Point = &'a C;
    type IntoIter = std::iter::Once<&'a C>;
    fn point_iter(self) -> Self::IntoIter {
        std::iter::once(&self.at)
    }
}

impl<C, DB: DrawingBackend> Drawable<DB> for Marker<C> {
    fn draw<I: Iterator<Item = BackendCoord>>(
        &self,
        mut pos: I,
        backend: &mut DB,
        _: (u32, u32),
    ) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        let Some((x, y)) = pos.next() else {
            return Ok(());
        };
        let pts: Vec<BackendCoord> = outline(self.shape, self.size as f64)
            .into_iter()
            .map(|(dx, dy)| (x + dx.round() as i32, y + dy.round() as i32))
            .collect();
        if self.filled {
            backend.fill_polygon(pts, &self.colour.filled())
        } else {
            backend.fill_polygon(pts.clone(), &WHITE.filled())?;
            let mut closed = pts;
            closed.push(closed[0]);
            let stroke: ShapeStyle = self.colour.stroke_width(2);
            backend.draw_path(closed, &stroke)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn families_keep_their_style_and_others_get_a_fixed_fallback() {
        assert_eq!(method_style("rust:default"), method_style("rust:fast"));
        assert_eq!(method_style("colmap:fast").marker, MarkerShape::Square);
        assert_eq!(method_style("pycolmap:global-fast").hex(), "#2ca02c");
        assert_ne!(
            method_style("colmap").colour,
            method_style("pycolmap").colour
        );
        assert_eq!(
            method_style("openmvg-rs:global").marker,
            MarkerShape::Diamond
        );
        let other = method_style("meshroom:default");
        assert_eq!(other, method_style("meshroom:fast"));
        assert!(FALLBACK_COLOURS.contains(&other.colour));
        assert!(FALLBACK_MARKERS.contains(&other.marker));
        let s = series_styles(&["rust:default", "colmap:fast", "rust:fast"]);
        assert_eq!((s[0].1, s[1].1), (None, None));
        assert!(
            s[2].1.is_some() && s[2].0 == s[0].0,
            "a second rust preset is dashed"
        );
    }
}
