//! The stability suite (`bench/stability.toml`): every sweep factor on a scene that carries it,
//! the leaderboard's methods and several seeds as one job matrix (cached and sharded like a
//! suite's), judged per factor by [`super::sweep::summarise`] and indexed on one page of the
//! values where each method breaks.

use super::job::{JobKey, MethodSpec};
use super::leaderboard::Row;
use super::suite::{self, Suite, SuiteDef};
use super::sweep::{self, SweepReport};
use serde::Deserialize;
use std::path::Path;

/// The committed stability suite, compiled in.
pub const STABILITY_TOML: &str = include_str!("../../stability.toml");

/// The suite as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StabilityDef {
    pub description: String,
    pub preset: String,
    pub methods: Vec<String>,
    pub seeds: u64,
    pub tolerance_gsd: f64,
    pub time_limit_s: f64,
    pub sweep: Vec<SweepDef>,
}

/// One factor swept on one scene.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepDef {
    pub scene: String,
    pub factor: String,
    pub values: Vec<f64>,
}

/// A stability suite resolved: every variant a valid scene, every method parsed.
#[derive(Debug, Clone)]
pub struct Stability {
    pub def: StabilityDef,
    pub methods: Vec<MethodSpec>,
}

/// Parses a stability file's text (`file` names it in errors) and checks every sweep's values
/// against its factor and scene before anything runs.
pub fn load(file: &str, text: &str) -> Result<Stability, String> {
    let mut def: StabilityDef =
        toml::from_str(text).map_err(|e| format!("{file}: {}", e.to_string().trim()))?;
    let err = |m: String| format!("{file}: {m}");
    if def.sweep.is_empty() {
        return Err(err("no [[sweep]] tables: add at least one".into()));
    }
    if def.seeds == 0 || !(def.tolerance_gsd > 0.0) || !(def.time_limit_s > 0.0) {
        return Err(err(
            "seeds, tolerance_gsd and time_limit_s must be positive".into(),
        ));
    }
    let methods = def
        .methods
        .iter()
        .map(|m| MethodSpec::parse(m).map_err(|e| err(format!("methods: {e}"))))
        .collect::<Result<Vec<_>, _>>()?;
    if methods.is_empty() {
        return Err(err("`methods` is empty".into()));
    }
    for (k, s) in def.sweep.iter().enumerate() {
        let at = |m: String| {
            err(format!(
                "[[sweep]] {} ({} {}): {m}",
                k + 1,
                s.scene,
                s.factor
            ))
        };
        let scene = bench_scenes::catalog::find(&s.scene).map_err(|e| at(e.to_string()))?;
        if s.values.is_empty() {
            return Err(at("`values` is empty".into()));
        }
        for &v in &s.values {
            bench_scenes::sweep::variant(&scene, &def.preset, &s.factor, v)
                .map_err(|e| at(e.to_string()))?;
        }
        if def.sweep[..k]
            .iter()
            .any(|o| o.scene == s.scene && o.factor == s.factor)
        {
            return Err(at("swept twice: merge the two tables' values".into()));
        }
    }
    def.methods = methods.iter().map(MethodSpec::label).collect();
    Ok(Stability { def, methods })
}

impl Stability {
    /// Every sweep's jobs in file order (value, seed, method within each).
    pub fn jobs(&self) -> Vec<JobKey> {
        self.def
            .sweep
            .iter()
            .flat_map(|s| {
                sweep::jobs(
                    &s.scene,
                    &self.def.preset,
                    &s.factor,
                    &s.values,
                    self.def.seeds,
                    &self.methods,
                )
            })
            .collect()
    }

    /// The runner's view: one suite over the swept scenes.
    pub fn suite(&self) -> Suite {
        let mut scenes: Vec<String> = self.def.sweep.iter().map(|s| s.scene.clone()).collect();
        scenes.dedup();
        Suite {
            name: "stability".into(),
            def: SuiteDef {
                description: self.def.description.clone(),
                preset: self.def.preset.clone(),
                scenes: scenes.clone(),
                methods: self.def.methods.clone(),
                seeds: self.def.seeds,
                time_limit_s: self.def.time_limit_s,
                tolerances: Default::default(),
                tables: vec!["ranking".into()],
                inaccurate_above_gsd: suite::INACCURATE_ABOVE_GSD,
            },
            scenes,
            methods: self.methods.clone(),
        }
    }

    /// One report per sweep from the rows of the whole matrix.
    pub fn summarise(&self, rows: &[Row], notes: &[String]) -> Vec<SweepReport> {
        self.def
            .sweep
            .iter()
            .map(|s| {
                let prefix = format!("{}+{}=", self.def.preset, s.factor);
                let mine: Vec<Row> = rows
                    .iter()
                    .filter(|r| r.scene == s.scene && r.preset.starts_with(&prefix))
                    .cloned()
                    .collect();
                sweep::summarise(
                    &s.scene,
                    &self.def.preset,
                    &s.factor,
                    &s.values,
                    &self.methods,
                    self.def.tolerance_gsd,
                    mine,
                    notes.to_vec(),
                )
            })
            .collect()
    }
}

/// The folder of one sweep's pages inside the stability results.
pub fn folder(r: &SweepReport) -> String {
    format!("{}-{}", r.scene, r.factor)
}

/// `README.md`: one row per factor, one column per method, the break value with its interval
/// over seeds.
pub fn markdown(s: &Stability, reports: &[SweepReport], notes: &[String]) -> String {
    let mut t = format!(
        "# Stability: where each method breaks\n\n{}.\n\nA method breaks at the first value, \
         in the order listed, where a run fails, is inaccurate, leaves an image unregistered or \
         has a headline error (check-point RMSE where the scene has check points, else \
         camera-centre RMSE) over {} GSD, averaged over {} seeds; in brackets, the earliest and \
         latest break of the seeds taken one at a time. Each factor's page has the error at \
         every value and its chart.\n\n",
        s.def.description, s.def.tolerance_gsd, s.def.seeds
    );
    for n in notes {
        t += &format!("- {n}\n");
    }
    t += "\n| factor | scene | values |";
    for m in &s.methods {
        t += &format!(" {} |", m.label());
    }
    t += "\n|---|---|---|";
    for _ in &s.methods {
        t += "---:|";
    }
    t += "\n";
    for r in reports {
        let values: Vec<String> = r.values.iter().map(|v| v.to_string()).collect();
        t += &format!(
            "| [{}]({}/sweep.md) | {} | {} |",
            r.factor,
            folder(r),
            r.scene,
            values.join(", ")
        );
        for c in &r.methods {
            t += &format!(" {} |", c.break_text(&r.values));
        }
        t += "\n";
    }
    t += "\n";
    for r in reports {
        t += &format!(
            "## {}\n\n{}.\n\n![{} against {}]({}/sweep.svg)\n\n",
            r.factor,
            r.factor_description,
            r.error_metric,
            r.factor,
            folder(r)
        );
    }
    t
}

/// Writes each sweep's pages into `out/SCENE-FACTOR/` and the index `out/README.md`.
pub fn write(
    s: &Stability,
    reports: &[SweepReport],
    notes: &[String],
    out: &Path,
) -> Result<(), String> {
    for r in reports {
        sweep::write(r, &out.join(folder(r)))?;
    }
    let p = out.join("README.md");
    geometry::colmap::write_atomic(&p, markdown(s, reports, notes).as_bytes())
        .map_err(|e| format!("cannot write {}: {e}", p.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_committed_suite_has_ten_factors_and_resolves() {
        let s = load("bench/stability.toml", STABILITY_TOML).unwrap();
        let mut factors: Vec<&str> = s.def.sweep.iter().map(|w| w.factor.as_str()).collect();
        factors.sort_unstable();
        factors.dedup();
        assert!(factors.len() >= 10, "{factors:?}");
        for f in bench_scenes::sweep::FACTORS.iter().filter(|f| f.stability) {
            assert!(factors.contains(&f.name), "factor {} is not swept", f.name);
        }
        assert!(s.def.seeds >= 3);
        let per_sweep: usize = s
            .def
            .sweep
            .iter()
            .map(|w| w.values.len() * s.methods.len() * s.def.seeds as usize)
            .sum();
        assert_eq!(s.jobs().len(), per_sweep);
    }

    #[test]
    fn bad_stability_files_say_where() {
        let base = "description = \"d\"\npreset = \"ci\"\nmethods = [\"rust:default\"]\n\
                    seeds = 1\ntolerance_gsd = 2.0\ntime_limit_s = 60\n";
        let e = load("s.toml", base).unwrap_err();
        assert!(e.contains("s.toml") && e.contains("sweep"), "{e}");
        let e = load(
            "s.toml",
            &format!(
                "{base}[[sweep]]\nscene = \"uas-seed\"\nfactor = \"images\"\nvalues = [5.0]\n"
            ),
        )
        .unwrap_err();
        assert!(
            e.contains("[[sweep]] 1") && e.contains("sweep overlap instead"),
            "{e}"
        );
        let twice = "[[sweep]]\nscene = \"uas-seed\"\nfactor = \"noise\"\nvalues = [0.1]\n";
        let e = load("s.toml", &format!("{base}{twice}{twice}")).unwrap_err();
        assert!(
            e.contains("[[sweep]] 2") && e.contains("swept twice"),
            "{e}"
        );
        let e = load("s.toml", &format!("{base}colour = 1\n{twice}")).unwrap_err();
        assert!(e.contains("colour"), "{e}");
    }
}
