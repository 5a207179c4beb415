//! `index.html`: one static page, readable offline, that shows the whole run: per scene the
//! speed-against-accuracy chart, the ranked table and each row's error map and histogram.
//! All links are relative, so the results folder can be copied or published as it is.
//!
//! The page counts its own loaded charts and any image or script error into `data-` attributes
//! of `<body>` (`data-charts`, `data-charts-loaded`, `data-errors`), which the headless-Chromium
//! test reads back from the rendered DOM.

use super::leaderboard::{Aggregate, Row, by_scene};
use dataset::GcpRole;
use evaluate::chart::style::method_style;
use evaluate::score::CheckPoint;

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

/// Per row of a scene with surveyed points, Metashape's "Check points" and "Control points"
/// tables (errors in the method's georegistered frame) and ASPRS (2023) RMSE_H and RMSE_V of
/// the check points; the first seed's row when there are several.
fn gcp_tables(these: &[&Aggregate], rows: &[Row]) -> String {
    let first_rows: Vec<&Row> = these
        .iter()
        .filter_map(|a| {
            rows.iter()
                .filter(|r| r.scene == a.scene && r.preset == a.preset && r.label() == a.label)
                .filter(|r| !r.gcp_points.is_empty())
                .min_by_key(|r| r.seed)
        })
        .collect();
    if first_rows.is_empty() {
        return String::new();
    }
    let mut s = String::from("<details><summary>Control and check points</summary>\n");
    for r in first_rows {
        s += &format!(
            "<p>{} <small>(seed {})</small></p>\n",
            method(&r.label()),
            r.seed
        );
        for role in [GcpRole::Check, GcpRole::Control] {
            s += &gcp_table(r, role);
        }
    }
    s + "</details>\n"
}

fn gcp_table(r: &Row, role: GcpRole) -> String {
    let pts: Vec<&CheckPoint> = r.gcp_points.iter().filter(|p| p.role == role).collect();
    if pts.is_empty() {
        return String::new();
    }
    let name = if role == GcpRole::Check {
        "Check points"
    } else {
        "Control points"
    };
    let mut s = format!(
        "<table>\n<tr><th class=\"l\">{name}</th><th>X error (m)</th><th>Y error (m)</th>\
         <th>Z error (m)</th><th>total (m)</th><th>projections</th><th>error (px)</th></tr>\n"
    );
    for p in &pts {
        let [x, y, z] = p.error_m;
        s += &format!(
            "<tr><td class=\"l\">{}</td><td>{x:.4}</td><td>{y:.4}</td><td>{z:.4}</td>\
             <td>{:.4}</td><td>{}</td><td>{:.2}</td></tr>\n",
            esc(&p.label),
            (x * x + y * y + z * z).sqrt(),
            p.observations,
            p.reprojection_px
        );
    }
    let rmse = evaluate::score::rmse_of(&r.gcp_points, role).expect("points of this role");
    let px = (pts.iter().map(|p| p.reprojection_px.powi(2)).sum::<f64>() / pts.len() as f64).sqrt();
    s += &format!(
        "<tr><th class=\"l\">RMSE</th><th>{:.4}</th><th>{:.4}</th><th>{:.4}</th>\
         <th>{:.4}</th><th></th><th>{px:.2}</th></tr>\n</table>\n",
        rmse.rmse_x_m, rmse.rmse_y_m, rmse.rmse_z_m, rmse.rmse_m
    );
    if role == GcpRole::Check {
        s += &format!(
            "<p><small>ASPRS (2023): RMSE<sub>H</sub> {:.4} m, RMSE<sub>V</sub> {:.4} m from {} \
             check point(s); the standard asks for at least 30.</small></p>\n",
            rmse.rmse_horizontal_m, rmse.rmse_vertical_m, rmse.count
        );
    }
    s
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
              <th>check-point RMSE (m)</th><th>x ceiling</th><th>reproj. mean (px)</th>\
              <th class=\"l\">status</th></tr>\n";
        for a in &these {
            s += &format!(
                "<tr{}><td>{}{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td>\
                 <td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td></tr>\n",
                if a.scored == 0 || a.inaccurate {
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
                a.ceiling_cell(),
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
        s += &gcp_tables(&these, rows);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::job::{JobKey, MethodSpec, Status};
    use crate::run::leaderboard::aggregate;

    fn point(label: &str, role: GcpRole, e: [f64; 3]) -> CheckPoint {
        CheckPoint {
            label: label.into(),
            role,
            observations: 5,
            error_m: e,
            reprojection_px: 0.5,
        }
    }

    #[test]
    fn surveyed_points_get_metashape_tables_and_asprs_figures() {
        let job = JobKey {
            scene: "uas-seed".into(),
            preset: "ci".into(),
            seed: 1,
            method: MethodSpec::parse("rust:default").unwrap(),
        };
        let mut r = Row::new(&job, 1, Status::Ok, None);
        r.gcp_points = vec![
            point("GCP<1>", GcpRole::Check, [0.03, 0.04, 0.0]),
            point("CP2", GcpRole::Check, [0.03, 0.04, 0.12]),
            point("C3", GcpRole::Control, [0.01, 0.0, 0.0]),
        ];
        let rows = vec![r];
        let html = page("t", "d", &[], &rows, &aggregate(&rows), &[]);
        let check = html.find("Check points").expect("a check-point table");
        let control = html.find("Control points").expect("a control-point table");
        assert!(check < control, "check points first, as Metashape");
        assert!(html.contains("GCP&lt;1&gt;"), "labels are escaped");
        // RMSE_H = sqrt(0.03^2 + 0.04^2) = 0.05; RMSE_V = sqrt((0 + 0.12^2) / 2).
        assert!(html.contains("RMSE<sub>H</sub> 0.0500 m, RMSE<sub>V</sub> 0.0849 m from 2"));
        let none = page("t", "d", &[], &rows[..0], &[], &[]);
        assert!(!none.contains("Control and check points"));
    }
}
