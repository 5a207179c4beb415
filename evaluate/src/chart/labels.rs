//! Point labels placed clear of the points and of each other: greedily, label by label, the
//! first of a list of candidate offsets around its point (nearest first) whose box stays inside
//! the plot and overlaps no placed label, no marker and no obstacle; where every candidate
//! overlaps something, the one that overlaps least. Boxes are estimated from the text length and
//! font size, in pixels (y down).

/// An axis-aligned box in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
}

impl Rect {
    pub fn around(x: f64, y: f64, r: f64) -> Rect {
        Rect {
            x0: x - r,
            y0: y - r,
            x1: x + r,
            y1: y + r,
        }
    }

    pub fn overlap(&self, o: &Rect) -> f64 {
        let w = self.x1.min(o.x1) - self.x0.max(o.x0);
        let h = self.y1.min(o.y1) - self.y0.max(o.y0);
        if w > 0.0 && h > 0.0 { w * h } else { 0.0 }
    }

    pub fn inside(&self, o: &Rect) -> bool {
        self.x0 >= o.x0 && self.y0 >= o.y0 && self.x1 <= o.x1 && self.y1 <= o.y1
    }
}

/// The estimated box of `text` at `font_px` (the SVG font size): sans-serif glyphs average
/// under 0.6 em wide; the height is one line.
pub fn text_size(text: &str, font_px: f64) -> (f64, f64) {
    (text.chars().count() as f64 * 0.6 * font_px, 1.2 * font_px)
}

/// Where a label went: its box (text drawn from the top-left corner) and whether it sits far
/// enough from its point to want a leader line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placed {
    pub rect: Rect,
    pub far: bool,
}

/// Places one label per point (`points[i]` gets `texts[i]`). `marker_px` is the half size of
/// every marker; `obstacles` are other boxes to keep clear of (a legend, a note).
pub fn place(
    points: &[(f64, f64)],
    texts: &[String],
    font_px: f64,
    marker_px: f64,
    bounds: Rect,
    obstacles: &[Rect],
) -> Vec<Placed> {
    let markers: Vec<Rect> = points
        .iter()
        .map(|&(x, y)| Rect::around(x, y, marker_px + 1.0))
        .collect();
    let mut placed: Vec<Placed> = Vec::new();
    for (&(x, y), text) in points.iter().zip(texts) {
        let (w, h) = text_size(text, font_px);
        let mut best: Option<(f64, Placed)> = None;
        'rings: for ring in 1..=4 {
            let g = marker_px + 3.0 + (ring - 1) as f64 * (h + 4.0);
            // Right, left, above, below, then the four diagonals.
            let candidates = [
                (x + g, y - h / 2.0),
                (x - g - w, y - h / 2.0),
                (x - w / 2.0, y - g - h),
                (x - w / 2.0, y + g),
                (x + g * 0.7, y - g * 0.7 - h),
                (x + g * 0.7, y + g * 0.7),
                (x - g * 0.7 - w, y - g * 0.7 - h),
                (x - g * 0.7 - w, y + g * 0.7),
            ];
            for (x0, y0) in candidates {
                let rect = Rect {
                    x0,
                    y0,
                    x1: x0 + w,
                    y1: y0 + h,
                };
                if !rect.inside(&bounds) {
                    continue;
                }
                let cost: f64 = placed
                    .iter()
                    .map(|p| p.rect.overlap(&rect))
                    .chain(markers.iter().map(|m| m.overlap(&rect)))
                    .chain(obstacles.iter().map(|o| o.overlap(&rect)))
                    .sum();
                let here = Placed {
                    rect,
                    far: ring > 1,
                };
                if best.is_none_or(|(c, _)| cost < c) {
                    best = Some((cost, here));
                }
                if cost == 0.0 {
                    break 'rings;
                }
            }
        }
        // No candidate fits inside the plot (a label wider than it): put it right of the
        // point and let it be clipped rather than lost.
        let chosen = best.map(|b| b.1).unwrap_or(Placed {
            rect: Rect {
                x0: x + marker_px + 3.0,
                y0: y - h / 2.0,
                x1: x + marker_px + 3.0 + w,
                y1: y + h / 2.0,
            },
            far: false,
        });
        placed.push(chosen);
    }
    placed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_clear_each_other_and_the_points() {
        let bounds = Rect {
            x0: 0.0,
            y0: 0.0,
            x1: 600.0,
            y1: 400.0,
        };
        // A tight cluster, a point at the right edge, one at the top and a legend box.
        let points = [
            (300.0, 200.0),
            (310.0, 205.0),
            (305.0, 190.0),
            (296.0, 210.0),
            (595.0, 100.0),
            (100.0, 3.0),
        ];
        let texts: Vec<String> = [
            "rust:default",
            "rust:fast",
            "colmap:fast",
            "pycolmap:global-fast",
            "edge",
            "top",
        ]
        .map(String::from)
        .to_vec();
        let legend = Rect {
            x0: 320.0,
            y0: 150.0,
            x1: 420.0,
            y1: 190.0,
        };
        let placed = place(&points, &texts, 12.0, 6.0, bounds, &[legend]);
        for (i, p) in placed.iter().enumerate() {
            assert!(p.rect.inside(&bounds), "{i}: {p:?}");
            assert_eq!(p.rect.overlap(&legend), 0.0, "{i}");
            for (j, q) in points.iter().enumerate() {
                assert_eq!(
                    p.rect.overlap(&Rect::around(q.0, q.1, 7.0)),
                    0.0,
                    "{i} on point {j}"
                );
            }
            for (j, q) in placed.iter().enumerate().skip(i + 1) {
                assert_eq!(p.rect.overlap(&q.rect), 0.0, "{i} on label {j}");
            }
        }
        // A lone point keeps its label beside it, to the right.
        let lone = place(&[(50.0, 50.0)], &texts[..1], 12.0, 6.0, bounds, &[]);
        assert!(!lone[0].far && lone[0].rect.x0 > 50.0);
    }
}
