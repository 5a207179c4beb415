//! `index.html`: one static page, readable offline, that shows the whole run: per scene the
//! speed-against-accuracy chart, the ranked table and each row's error map and histogram.
//! All links are relative, so the results folder can be copied or published as it is.
//!
//! The page counts its own loaded charts and any image or script error into `data-` attributes
//! of `<body>` (`data-charts`, `data-charts-loaded`, `data-errors`), which the headless-Chromium
//! test reads back from the rendered DOM.

use super::leaderboard::{Aggregate, Row, by_scene};
use evaluate::chart::style::method_style;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A method's label after its family's marker in its chart colour, so the tables read with
/// the charts.
fn method(label: &str) -> String {
    let s = method_style(label);
    format!(
        "<span class=\"m\"><span class=\"mk\" style=\"color:{}\">{}</span> {}</span>",
        s.hex(),
        s.glyph(),
        esc(label)
    )
}

fn cell(a: &Aggregate, key: &str, digits: usize) -> String {
    a.estimate_text(key, digits, |i| format!("<small>{i}</small>"))
}

/// The page for a run; `charts` maps scene id -> chart path relative to the page.
pub fn page(
    title: &str,
    description: &str,
    notes: &[String],
    rows: &[Row],
    aggs: &[Aggregate],
    charts: &[(String, String)],
) -> String {
    let mut s = String::new();
    s += "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n";
    s += &format!("<title>{}</title>\n", esc(title));
    s += "<style>\n\
        body { font-family: sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }\n\
        table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }\n\
        th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: right; }\n\
        td.l, th.l { text-align: left; }\n\
        tr.fail td { color: #a00; }\n\
        img.chart { max-width: 100%; border: 1px solid #ddd; }\n\
        .figs img { height: 140px; margin: 0.2em; border: 1px solid #ddd; }\n\
        small { color: #666; }\n\
        .m { white-space: nowrap; }\n\
        .mk { font-size: 0.9em; }\n\
        </style>\n</head>\n";
    s += &format!("<body data-charts=\"{}\">\n", charts.len());
    s += &format!("<h1>{}</h1>\n<p>{}</p>\n", esc(title), esc(description));
    s += "<p>Ranked per scene: rows that registered every image first, then by the headline \
          error (check-point RMSE where the scene has check points, else the Sim3-aligned \
          camera-centre RMSE). Times are wall seconds of each method on this machine, measured \
          in this run. &#9733; marks the Pareto front of time against headline error. Files: \
          <a href=\"leaderboard.md\">leaderboard.md</a>, <a href=\"leaderboard.json\">leaderboard.json</a>, \
          <a href=\"leaderboard.csv\">leaderboard.csv</a>.</p>\n";
    if !notes.is_empty() {
        s += "<ul>\n";
        for n in notes {
            s += &format!("<li>{}</li>\n", esc(n));
        }
        s += "</ul>\n";
    }
    for (scene, these) in by_scene(aggs) {
        s += &format!(
            "<h2 id=\"{0}\">{0} <small>({1})</small></h2>\n",
            esc(scene),
            esc(&these[0].preset)
        );
        if let Some((_, chart)) = charts.iter().find(|c| c.0 == scene) {
            s += &format!(
                "<img class=\"chart\" src=\"{}\" alt=\"speed against accuracy, {}\">\n",
                esc(chart),
                esc(scene)
            );
        }
        s += "<table>\n<tr><th>rank</th><th class=\"l\">method</th><th>time (s)</th>\
              <th>peak memory (MiB)</th><th>registered</th><th>centre RMSE (m)</th>\
              <th>centre RMSE (GSD)</th><th>surface RMSE (m)</th><th>F @ 2 GSD</th>\
              <th>check-point RMSE (m)</th><th>reproj. mean (px)</th><th class=\"l\">status</th></tr>\n";
        for a in &these {
            s += &format!(
                "<tr{}><td>{}{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td>\
                 <td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td></tr>\n",
                if a.failures == a.runs {
                    " class=\"fail\""
                } else {
                    ""
                },
                a.rank_cell(),
                if a.pareto { " &#9733;" } else { "" },
                method(&a.label),
                cell(a, "time_s", 1),
                cell(a, "peak_memory_mib", 0),
                a.registered_cell(rows),
                cell(a, "centre_rmse_m", 4),
                cell(a, "centre_rmse_gsd", 2),
                cell(a, "surface_rmse_m", 3),
                cell(a, "f_score_2gsd", 3),
                cell(a, "check_rmse_m", 4),
                cell(a, "reprojection_mean_px", 2),
                esc(&a.status_summary().chars().take(200).collect::<String>()),
            );
        }
        s += "</table>\n";
        let with_figs: Vec<&&Aggregate> = these.iter().filter(|a| a.figures.is_some()).collect();
        if !with_figs.is_empty() {
            s += "<details><summary>Error maps and histograms</summary>\n";
            for a in with_figs {
                let f = a.figures.as_ref().expect("filtered");
                s += &format!(
                    "<div class=\"figs\"><b>{2}</b><br>\
                     <a href=\"{1}/map_signed_error.png\"><img src=\"{1}/map_signed_error.png\" alt=\"signed error map, {0}\" loading=\"lazy\"></a>\
                     <a href=\"{1}/map_point_count.png\"><img src=\"{1}/map_point_count.png\" alt=\"point count map, {0}\" loading=\"lazy\"></a>\
                     <a href=\"{1}/histogram.svg\"><img src=\"{1}/histogram.svg\" alt=\"signed error histogram, {0}\" loading=\"lazy\"></a></div>\n",
                    esc(&a.label),
                    esc(f),
                    method(&a.label)
                );
            }
            s += "</details>\n";
        }
    }
    s += "<script>\n\
        (function () {\n\
          var errors = 0, loaded = 0;\n\
          var charts = Array.prototype.slice.call(document.querySelectorAll('img.chart'));\n\
          function publish() {\n\
            document.body.setAttribute('data-charts-loaded', String(loaded));\n\
            document.body.setAttribute('data-errors', String(errors));\n\
          }\n\
          window.addEventListener('error', function () { errors++; publish(); }, true);\n\
          charts.forEach(function (img) {\n\
            if (img.complete) { if (img.naturalWidth > 0) loaded++; else errors++; }\n\
            else {\n\
              img.addEventListener('load', function () { loaded++; publish(); });\n\
              img.addEventListener('error', function () { errors++; publish(); });\n\
            }\n\
          });\n\
          publish();\n\
        })();\n\
        </script>\n</body>\n</html>\n";
    s
}
