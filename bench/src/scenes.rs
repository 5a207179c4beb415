//! `bench list` and `bench render`.

use bench_scenes::catalog;
use bench_scenes::dataset::{RenderRequest, render_dataset};
use std::io::IsTerminal;
use std::path::Path;
use std::process::ExitCode;

/// One row of `bench list`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SceneListing {
    pub id: String,
    pub version: u32,
    pub hash: String,
    pub description: String,
    pub presets: Vec<String>,
}

pub fn listings() -> Result<Vec<SceneListing>, bench_scenes::SceneError> {
    Ok(catalog::all()?
        .into_iter()
        .map(|s| SceneListing {
            id: s.base.id.clone(),
            version: s.base.version,
            hash: s.content_hash(),
            description: s.base.description.clone(),
            presets: s.presets.keys().cloned().collect(),
        })
        .collect())
}

pub fn list(json: bool) -> ExitCode {
    let rows = match listings() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("bench list: {e}");
            return ExitCode::from(1);
        }
    };
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&rows).expect("serialises")
        );
    } else {
        let w = rows.iter().map(|r| r.id.len()).max().unwrap_or(2);
        println!("{:w$}  version  hash          description", "id");
        for r in &rows {
            println!(
                "{:w$}  {:>7}  {}  {}",
                r.id,
                r.version,
                &r.hash[..12],
                r.description
            );
        }
    }
    ExitCode::SUCCESS
}

pub fn render(
    scene: &str,
    preset: &str,
    seed: u64,
    out: &Path,
    force: bool,
    archive: bool,
) -> ExitCode {
    // A sweep's variant (`standard+noise=0.05`) renders like a committed preset.
    let file = match catalog::find(scene)
        .map_err(|e| e.to_string())
        .and_then(|f| bench_scenes::sweep::resolve_preset(&f, preset).map_err(|e| e.to_string()))
    {
        Ok(f) => f,
        Err(e) => {
            eprintln!("bench render: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(f) = out.ancestors().skip(1).find(|a| a.is_file()) {
        eprintln!(
            "bench render: --out {}: {} is a file, not a folder; give --out a path under a folder",
            out.display(),
            f.display()
        );
        return ExitCode::from(2);
    }
    let req = RenderRequest {
        scene: &file,
        preset,
        seed,
        out,
        force,
        archive,
    };
    let bar = if std::io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} images {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let result = render_dataset(&req, &mut |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    });
    bar.finish_and_clear();
    match result {
        Ok(m) => {
            println!(
                "{} {} (version {}, seed {}): {} images of {} x {} px, GSD {:.4} m -> {}",
                m.scene,
                m.preset,
                m.scene_version,
                m.seed,
                m.images,
                m.width,
                m.height,
                m.gsd_m,
                out.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("bench render: {e}");
            ExitCode::from(1)
        }
    }
}
