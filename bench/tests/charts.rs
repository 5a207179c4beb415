//! Every SVG chart the code writes, read back as a reviewer would: each axis has at least two
//! tick labels, none longer than six characters, none twice; point labels clear the markers and
//! each other; a chart with nothing to plot says why and keeps its axes. Run over a results
//! folder, a sweep, histograms and a profile written here from hand-made inputs, and over the
//! charts committed in `results/`.

use bench::run::job::{JobKey, MethodSpec, Status};
use bench::run::leaderboard::Row;
use bench::run::output::{self, Leaderboard};
use bench::run::sweep;
use evaluate::chart::ticks::MAX_LABEL_CHARS;
use evaluate::score::Histogram;
use glam::DVec3;
use std::path::{Path, PathBuf};

/// One `<text>` element of an SVG written by plotters.
#[derive(Debug)]
struct SvgText {
    x: f64,
    y: f64,
    anchor: String,
    rotated: bool,
    font_px: f64,
    text: String,
}

fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let at = tag.find(&key)? + key.len();
    let len = tag[at..].find('"')?;
    Some(&tag[at..at + len])
}

fn unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&#39;", "'")
        .replace("&amp;", "&")
}

fn texts(svg: &str) -> Vec<SvgText> {
    let mut out = Vec::new();
    let mut rest = svg;
    while let Some(start) = rest.find("<text") {
        let tag_end = start + rest[start..].find('>').expect("a <text> tag ends");
        let close = tag_end + rest[tag_end..].find("</text>").expect("a <text> closes");
        let tag = &rest[start..tag_end];
        let num = |n: &str| {
            attr(tag, n)
                .and_then(|v| v.parse::<f64>().ok())
                .unwrap_or(0.0)
        };
        out.push(SvgText {
            x: num("x"),
            y: num("y"),
            anchor: attr(tag, "text-anchor").unwrap_or("start").to_string(),
            rotated: attr(tag, "transform").is_some(),
            font_px: num("font-size"),
            text: unescape(rest[tag_end + 1..close].trim()),
        });
        rest = &rest[close + "</text>".len()..];
    }
    out
}

/// The tick labels of each axis: plotters writes a y axis' labels right-aligned at one x, an
/// x axis' centred at one y; any such group of two or more texts is an axis.
fn axes(t: &[SvgText]) -> Vec<(String, Vec<String>)> {
    let mut groups: Vec<(String, Vec<String>)> = Vec::new();
    for s in t.iter().filter(|s| !s.rotated) {
        let key = match s.anchor.as_str() {
            "end" => format!("y axis at x = {}", s.x),
            "middle" => format!("x axis at y = {}", s.y),
            _ => continue,
        };
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.1.push(s.text.clone()),
            None => groups.push((key, vec![s.text.clone()])),
        }
    }
    groups.retain(|g| g.1.len() >= 2);
    groups
}

/// What a reviewer would send back about one SVG; empty when it passes.
fn problems(svg: &str) -> Vec<String> {
    let mut p = Vec::new();
    if !svg.trim_start().starts_with("<svg") || !svg.trim_end().ends_with("</svg>") {
        p.push("not a whole <svg> document".to_string());
    }
    if svg.matches("<text").count() != svg.matches("</text>").count() {
        p.push("unbalanced <text> elements".into());
    }
    let axes = axes(&texts(svg));
    for dir in ["x axis", "y axis"] {
        if !axes.iter().any(|a| a.0.starts_with(dir)) {
            p.push(format!("no {dir} with two or more tick labels"));
        }
    }
    for (axis, labels) in &axes {
        for (i, l) in labels.iter().enumerate() {
            if l.chars().count() > MAX_LABEL_CHARS {
                p.push(format!(
                    "{axis}: tick label `{l}` is longer than {MAX_LABEL_CHARS}"
                ));
            }
            if labels[..i].contains(l) {
                p.push(format!("{axis}: tick label `{l}` twice"));
            }
        }
    }
    p
}

fn assert_passes(path: &Path) {
    let svg = std::fs::read_to_string(path).unwrap();
    let p = problems(&svg);
    assert!(p.is_empty(), "{}: {p:#?}", path.display());
}

struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Scratch {
        let p = std::env::temp_dir().join(format!("bench-charts-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        Scratch(p)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A row of `scene` for `label`; `fit = (time s, error GSD, registered of 20)`, none: failed.
fn row(scene: &str, label: &str, fit: Option<(f64, f64, usize)>) -> Row {
    let (method, settings) = label.split_once(':').unwrap();
    let job = JobKey {
        scene: scene.into(),
        preset: "standard".into(),
        seed: 1,
        method: MethodSpec {
            method: method.into(),
            settings: settings.into(),
        },
    };
    let Some((t, e, registered)) = fit else {
        let mut r = Row::new(&job, 1, Status::Failed, Some("no initial pair".into()));
        r.time_s = Some(12.0);
        return r;
    };
    let gsd = 0.02;
    let mut r = Row::new(&job, 1, Status::Ok, None);
    r.time_s = Some(t);
    r.images = Some(20);
    r.registered = Some(registered);
    r.gsd_m = Some(gsd);
    r.centre_rmse_m = Some(e * gsd);
    r.centre_rmse_gsd = Some(e);
    r
}

/// Scenes that broke the old charts: the committed uas-seed numbers (log ticks at 0.3 and
/// 1.0 printed as floats), every row failed, one partial row of a family the table does not
/// know, eight decades of time and error, and a cluster of points whose labels must part.
fn rows() -> Vec<Row> {
    vec![
        row("uas-seed", "rust:default", Some((49.0, 0.135, 20))),
        row("uas-seed", "rust:fast", Some((9.3, 0.16, 20))),
        row("uas-seed", "colmap:fast", Some((120.0, 4.8, 20))),
        row("uas-seed", "pycolmap:global-fast", Some((38.0, 0.87, 20))),
        row("checker-room", "rust:default", None),
        row("checker-room", "colmap:fast", None),
        row("turntable", "openmvg:default", Some((17.0, 560.0, 12))),
        row("wide", "rust:default", Some((0.02, 1.2e-4, 20))),
        row("wide", "colmap:fast", Some((4.5e3, 27.0, 20))),
        row("wide", "pycolmap:low", Some((3.0, 0.3, 20))),
        row("cluster", "rust:default", Some((40.0, 0.50, 20))),
        row("cluster", "rust:fast", Some((42.0, 0.52, 20))),
        row("cluster", "colmap:fast", Some((44.0, 0.49, 20))),
        row("cluster", "colmap:low", Some((41.0, 0.55, 19))),
        row("cluster", "pycolmap:global-fast", Some((43.0, 0.47, 20))),
        row("cluster", "pycolmap:low", Some((39.0, 0.53, 20))),
        row("cluster", "rust:accurate", Some((45.0, 0.51, 20))),
    ]
}

fn write_results(dir: &Path) {
    let rows = rows();
    let mut board = Leaderboard {
        suite: "charts".into(),
        description: "hand-made rows".into(),
        shard: None,
        matrix: rows.iter().map(|r| r.name.clone()).collect(),
        notes: vec![],
        tables: vec![],
        rows,
        aggregates: vec![],
    };
    output::write(dir, &mut board, &|_| None).unwrap();
}

/// A signed-error histogram: a bell of `n` points around `mean_mm`, 40 bins over +-20 mm.
fn histogram(mean_mm: f64, n: f64) -> Histogram {
    let edges_m: Vec<f64> = (0..=40).map(|k| (k as f64 - 20.0) * 1e-3).collect();
    let counts = (0..40)
        .map(|k| {
            let c = k as f64 - 20.0 + 0.5 - mean_mm;
            (n * (-c * c / 18.0).exp()).round() as u64
        })
        .collect();
    Histogram {
        edges_m,
        counts,
        below: 3,
        above: 1,
    }
}

/// Every chart of one run: the per-scene charts, a sweep, histograms and a profile.
fn write_everything(dir: &Path) -> Vec<PathBuf> {
    write_results(&dir.join("results"));
    let ms: Vec<MethodSpec> = ["rust:default", "rust:fast", "colmap:fast"]
        .iter()
        .map(|m| MethodSpec::parse(m).unwrap())
        .collect();
    let values = [0.0, 0.5, 1.0, 1.5, 2.0];
    let mut srows = Vec::new();
    for (k, v) in values.iter().enumerate() {
        for (m, base, fail_from) in [
            ("rust:default", 0.3, 9),
            ("rust:fast", 0.45, 4),
            ("colmap:fast", 0.7, 2),
        ] {
            let preset = bench_scenes::sweep::variant_name("ci", "blur", *v);
            let label = MethodSpec::parse(m).unwrap();
            let job = JobKey {
                scene: "uas-seed".into(),
                preset,
                seed: 1,
                method: label,
            };
            let ok = k < fail_from;
            let mut r = Row::new(&job, 1, if ok { Status::Ok } else { Status::Failed }, None);
            r.images = Some(20);
            r.registered = Some(20);
            r.centre_rmse_gsd = ok.then_some(base * (1.0 + k as f64 * 0.8));
            srows.push(r);
        }
    }
    let report = sweep::summarise("uas-seed", "ci", "blur", &values, &ms, 1.0, srows, vec![]);
    sweep::write(&report, &dir.join("sweep")).unwrap();
    let empty = sweep::summarise("uas-seed", "ci", "blur", &values, &ms, 1.0, vec![], vec![]);
    sweep::write(&empty, &dir.join("sweep-empty")).unwrap();

    let f = dir.join("figures");
    std::fs::create_dir_all(&f).unwrap();
    evaluate::figures::write_histograms(
        &[("rust:default".into(), histogram(1.5, 900.0))],
        "one reconstruction",
        &f.join("histogram.svg"),
    )
    .unwrap();
    evaluate::figures::write_histograms(
        &[
            ("rust:default".into(), histogram(1.5, 900.0)),
            ("rust:fast".into(), histogram(-2.0, 500.0)),
            ("colmap:fast".into(), histogram(0.3, 1400.0)),
        ],
        "three reconstructions",
        &f.join("overlay.svg"),
    )
    .unwrap();
    // A 2 m cube on flat ground at z = 101.3 m, points scattered about it by a fixed rule.
    let truth = |x: f64| {
        Some(if (x - 50.0).abs() <= 1.0 {
            103.3
        } else {
            101.3
        })
    };
    let points: Vec<DVec3> = (0..400)
        .map(|k| {
            let x = 46.0 + 8.0 * k as f64 / 400.0;
            let jitter = ((k * 7919) % 13) as f64 / 13.0 - 0.5;
            DVec3::new(x, 20.0 + 0.01 * jitter, truth(x).unwrap() + 0.05 * jitter)
        })
        .collect();
    use evaluate::figures::{section_points, section_truth, write_profile};
    let near = section_points(&points, 20.0, 0.05, (46.0, 54.0), 4000);
    let line = section_truth((46.0, 54.0), &truth);
    write_profile(
        &[("rust:default".into(), near.clone())],
        &line,
        (46.0, 54.0),
        0.05,
        "Profile through the cube at y = 20.00 m",
        &f.join("profile_cube.svg"),
    )
    .unwrap();
    // Levels of one method overlaid (the paper's Figure 7), a few points each.
    let shifted = |dz: f64| near.iter().step_by(3).map(|(x, z)| (*x, z + dz)).collect();
    write_profile(
        &[
            ("rust:dense-low".into(), shifted(0.1)),
            ("rust:dense-medium".into(), shifted(0.0)),
            ("rust:default".into(), shifted(-0.1)),
        ],
        &line,
        (46.0, 54.0),
        0.25,
        "Profile through the cube at y = 20.00 m",
        &f.join("profile_levels.svg"),
    )
    .unwrap();

    let mut all = Vec::new();
    for sub in ["results/charts", "sweep", "sweep-empty", "figures"] {
        for e in std::fs::read_dir(dir.join(sub)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "svg") {
                all.push(p);
            }
        }
    }
    all.sort();
    all
}

#[test]
fn every_chart_written_has_short_distinct_tick_labels() {
    let s = Scratch::new("all");
    let all = write_everything(&s.0);
    assert_eq!(all.len(), 5 + 2 + 4, "{all:?}");
    for p in &all {
        assert_passes(p);
    }
}

#[test]
fn an_empty_chart_says_why_and_keeps_its_axes_and_title() {
    let s = Scratch::new("empty");
    write_everything(&s.0);
    let room = std::fs::read_to_string(s.0.join("results/charts/checker-room.svg")).unwrap();
    let t = texts(&room);
    assert!(
        t.iter()
            .any(|t| t.text == "no method reconstructed this scene"),
        "{t:#?}"
    );
    assert!(
        t.iter()
            .any(|t| t.text == "checker-room: speed against accuracy")
    );
    assert!(
        t.iter()
            .any(|t| t.text.starts_with("not plotted: rust:default: failed"))
    );
    let sweep = std::fs::read_to_string(s.0.join("sweep-empty/sweep.svg")).unwrap();
    assert!(
        texts(&sweep)
            .iter()
            .any(|t| t.text == "no method has an error at any value")
    );
    // `problems` already demands two tick labels on each axis.
    assert!(problems(&room).is_empty() && problems(&sweep).is_empty());
}

/// The estimated box of an SVG text (plotters' default anchor is the top-left corner).
fn text_box(t: &SvgText) -> [f64; 4] {
    let w = t.text.chars().count() as f64 * 0.5 * t.font_px;
    [t.x, t.y, t.x + w, t.y + t.font_px]
}

fn overlap(a: [f64; 4], b: [f64; 4]) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
}

/// The boxes of the filled and hollow markers (plotters writes them as polygons).
fn marker_boxes(svg: &str) -> Vec<[f64; 4]> {
    svg.split("<polygon")
        .skip(1)
        .filter_map(|p| attr(p, "points"))
        .map(|pts| {
            let xy: Vec<(f64, f64)> = pts
                .split_whitespace()
                .filter_map(|c| {
                    let (x, y) = c.split_once(',')?;
                    Some((x.parse().ok()?, y.parse().ok()?))
                })
                .collect();
            xy.iter().fold(
                [
                    f64::INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::NEG_INFINITY,
                ],
                |b, (x, y)| [b[0].min(*x), b[1].min(*y), b[2].max(*x), b[3].max(*y)],
            )
        })
        .collect()
}

#[test]
fn point_labels_clear_the_markers_and_each_other() {
    let s = Scratch::new("labels");
    write_results(&s.0);
    let labels: Vec<String> = rows().iter().map(|r| r.label()).collect();
    for scene in ["cluster", "uas-seed", "wide"] {
        let svg = std::fs::read_to_string(s.0.join(format!("charts/{scene}.svg"))).unwrap();
        let placed: Vec<[f64; 4]> = texts(&svg)
            .iter()
            .filter(|t| {
                labels.iter().any(|l| t.text.starts_with(l.as_str())) && t.anchor == "start"
            })
            .filter(|t| t.font_px > 0.0)
            .map(text_box)
            .collect();
        let markers = marker_boxes(&svg);
        assert!(placed.len() >= 3 && markers.len() >= 3, "{scene}");
        for (i, a) in placed.iter().enumerate() {
            for m in &markers {
                assert!(
                    !overlap(*a, *m),
                    "{scene}: label {a:?} covers a marker {m:?}"
                );
            }
            for b in &placed[i + 1..] {
                assert!(!overlap(*a, *b), "{scene}: labels {a:?} and {b:?} overlap");
            }
        }
    }
}

#[test]
fn the_check_catches_the_old_uas_seed_axes() {
    // Tick labels as the old chart wrote them: a float's repr, and a label twice.
    let svg = r##"<svg width="860" height="520" xmlns="http://www.w3.org/2000/svg">
<text x="74" y="383" dy="0.76em" text-anchor="end" font-size="9.6">
0.2
</text>
<text x="74" y="345" dy="0.76em" text-anchor="end" font-size="9.6">
0.30000000000000004
</text>
<text x="200" y="472" dy="0.76em" text-anchor="middle" font-size="9.6">
10.0
</text>
<text x="697" y="472" dy="0.76em" text-anchor="middle" font-size="9.6">
100.0
</text>
<text x="697" y="472" dy="0.76em" text-anchor="middle" font-size="9.6">
100.0
</text>
</svg>"##;
    let p = problems(svg);
    assert!(p.iter().any(|e| e.contains("0.30000000000000004")), "{p:?}");
    assert!(p.iter().any(|e| e.contains("`100.0` twice")), "{p:?}");
    let no_axes = "<svg><text x=\"1\" y=\"2\" text-anchor=\"middle\">title</text></svg>";
    assert_eq!(problems(no_axes).len(), 2, "no x axis, no y axis");
}

/// Every SVG under `dir`, recursively.
fn svgs(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            svgs(&p, out);
        } else if p.extension().is_some_and(|x| x == "svg") {
            out.push(p);
        }
    }
}

#[test]
fn committed_charts_have_short_distinct_tick_labels() {
    let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("../results");
    let mut all = Vec::new();
    svgs(&results, &mut all);
    // Per-row figures/ need the scored clouds (not committed) to redraw; suite reruns renew them.
    all.retain(|p| {
        p.parent().is_some_and(|d| d.ends_with("charts"))
            || p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("sweep"))
    });
    all.sort();
    let mut failures = Vec::new();
    for p in &all {
        let svg = std::fs::read_to_string(p).unwrap();
        let e = problems(&svg);
        if !e.is_empty() {
            failures.push(format!(
                "{}: {e:?}",
                p.strip_prefix(&results).unwrap().display()
            ));
        }
    }
    assert!(!all.is_empty());
    assert!(
        failures.is_empty(),
        "{} of {} fail:\n{}",
        failures.len(),
        all.len(),
        failures.join("\n")
    );
}
