//! `bench`: the synthetic photogrammetry benchmark's command line. See `bench --help`.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "bench",
    version,
    about = "Synthetic photogrammetry benchmark: render exact scenes, reconstruct them, score against ground truth"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a suite and write the leaderboard (the default when no subcommand is given):
    /// `bench run [--suite ci|standard|full] [--methods ...] [--seeds N] [--shard I/N] [--check BASELINE]`.
    Run {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
        args: Vec<String>,
    },
    /// List the benchmark scenes: id, version, content hash, description.
    List {
        /// One JSON array on stdout instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Render a scene to a dataset folder (the published dataset format).
    Render {
        /// A scene id (see `bench list`) or the path of a scene file (.toml).
        scene: String,
        /// ci (seconds), standard (minutes) or full (the paper's resolution).
        #[arg(long, default_value = "ci")]
        preset: String,
        /// Seed of everything random (pose noise, render jitter, degradations, priors).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The dataset folder to write (written under a temporary name, renamed at the end).
        #[arg(long)]
        out: PathBuf,
        /// Replace an existing folder.
        #[arg(long)]
        force: bool,
        /// Also write OUT.tar.gz, the folder as a published dataset (its manifest holds the
        /// checksums).
        #[arg(long)]
        archive: bool,
    },
    /// Run the renderer validation experiments of the paper's section 3.
    Validate {
        /// Write the full report as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
        /// The paper's sizes: full sensor resolution, 100 images per camera, 1000 control boards (hours).
        #[arg(long)]
        full: bool,
        /// Folder for the figures (PNG).
        #[arg(long, default_value = "results/validation")]
        figures: PathBuf,
        /// Rendered images per camera (default 16, or 100 with --full).
        #[arg(long)]
        images: Option<usize>,
        /// Keep drawing images (in batches of 8) until each camera has this many matched corners.
        #[arg(long)]
        min_corners: Option<usize>,
        /// Upper bound on the images per camera.
        #[arg(long)]
        max_images: Option<usize>,
        /// Fraction of the paper's pixel counts per axis (default 0.0625, or 1 with --full).
        #[arg(long)]
        scale: Option<f64>,
        /// Warped checkerboards in the detector control (default 1000).
        #[arg(long)]
        control_images: Option<usize>,
        /// Radiance samples per pixel of the projection renders.
        #[arg(long)]
        spp: Option<u32>,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Reconstruct a dataset with one method (so far: `rust`, default settings).
    Reconstruct {
        /// The dataset folder.
        dataset: PathBuf,
        #[arg(long, default_value = "rust")]
        method: String,
        /// A settings preset of sfm/settings.toml (default, fast, accurate, orb, no-gcp,
        /// pinhole-only, over-parameterised).
        #[arg(long, default_value = "default")]
        settings: String,
        /// The reconstruction folder to write (COLMAP model and run.json).
        #[arg(long)]
        out: PathBuf,
    },
    /// Score a reconstruction (a COLMAP model folder, text or binary, optional dense.ply and
    /// run.json) against a dataset's ground truth.
    Score {
        /// The dataset folder (from `bench render`).
        dataset: PathBuf,
        /// The reconstruction folder.
        recon: PathBuf,
        /// Write the full report as JSON to this file.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write maps (PNG), the signed-error histogram and a profile through the cube (SVG)
        /// into this folder.
        #[arg(long)]
        figures: Option<PathBuf>,
        /// Map cell size in metres (default 0.5).
        #[arg(long, conflicts_with = "cell_gsd")]
        cell_m: Option<f64>,
        /// Map cell size in GSD multiples.
        #[arg(long)]
        cell_gsd: Option<f64>,
    },
}

fn not_built(what: &str, issue: u32) -> ExitCode {
    eprintln!(
        "bench {what}: not built yet (tracked in issue {issue}); `bench validate` is available now"
    );
    ExitCode::from(2)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command.unwrap_or(Command::Run { args: vec![] }) {
        Command::Run { .. } => not_built("run (the leaderboard)", 6),
        Command::List { json } => bench::scenes::list(json),
        Command::Render {
            scene,
            preset,
            seed,
            out,
            force,
            archive,
        } => bench::scenes::render(&scene, &preset, seed, &out, force, archive),
        Command::Reconstruct {
            dataset,
            method,
            settings,
            out,
        } => {
            if method != "rust" {
                eprintln!(
                    "bench reconstruct: method `{method}` is not built yet (issue 6); available: rust"
                );
                return ExitCode::from(2);
            }
            let settings = match sfm::pipeline::Settings::preset(&settings) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("bench reconstruct: {e}");
                    return ExitCode::from(2);
                }
            };
            let r = sfm::pipeline::run(&dataset, &out, &settings);
            println!(
                "{}: {}/{} images registered, {} points, {:.1} s (features {:.1}, matching {:.1}, verification {:.1}, mapping {:.1}, adjustment {:.1}){}",
                r.status,
                r.registered,
                r.images,
                r.points,
                r.seconds.total,
                r.seconds.features,
                r.seconds.matching,
                r.seconds.verification,
                r.seconds.mapping,
                r.seconds.adjustment,
                r.error.as_ref().map_or(String::new(), |e| format!(": {e}"))
            );
            if r.status == "ok" {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Command::Score {
            dataset,
            recon,
            json,
            figures,
            cell_m,
            cell_gsd,
        } => bench::score::run(
            &dataset,
            &recon,
            json.as_deref(),
            figures.as_deref(),
            match (cell_m, cell_gsd) {
                (_, Some(g)) => bench::score::Cell::Gsd(g),
                (m, None) => bench::score::Cell::Metres(m.unwrap_or(0.5)),
            },
        ),
        Command::Validate {
            json,
            full,
            figures,
            images,
            min_corners,
            max_images,
            scale,
            control_images,
            spp,
            seed,
        } => {
            let mut o = if full {
                bench::validate::ValidateOptions::full()
            } else {
                bench::validate::ValidateOptions::quick()
            };
            if let Some(n) = images {
                o.images_per_camera = n;
            }
            if let Some(n) = min_corners {
                o.min_corners_per_camera = n;
            }
            if let Some(n) = max_images {
                o.max_images_per_camera = n;
            }
            if let Some(s) = scale {
                if !(s > 0.0 && s <= 1.0) {
                    eprintln!("bench validate: --scale must be in (0, 1], got {s}");
                    return ExitCode::from(2);
                }
                o.pixel_scale = s;
            }
            if let Some(n) = control_images {
                o.control_images = n;
            }
            if let Some(n) = spp {
                if n == 0 {
                    eprintln!("bench validate: --spp must be at least 1");
                    return ExitCode::from(2);
                }
                o.samples_per_pixel = n;
            }
            o.seed = seed;
            o.figures_dir = Some(figures);
            // A bar on a terminal (one step per experiment); nothing in pipes and CI, where the
            // tables on stdout are the output.
            let bar = indicatif::ProgressBar::new(bench::validate::STAGES as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] {pos}/{len} {msg}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            bar.set_message("projection, first camera");
            let report = bench::validate::run(&o, &mut |line| {
                bar.println(line);
                bar.inc(1);
            });
            bar.finish_and_clear();
            println!("{}", bench::validate::format_tables(&report));
            if let Some(path) = json {
                let text = serde_json::to_string_pretty(&report).expect("report serialises");
                if let Err(e) = geometry::colmap::write_atomic(&path, text.as_bytes()) {
                    eprintln!("bench validate: cannot write {}: {e}", path.display());
                    return ExitCode::from(1);
                }
            }
            if report.passed {
                ExitCode::SUCCESS
            } else {
                eprintln!(
                    "bench validate: FAILED: {}",
                    report
                        .checks
                        .iter()
                        .filter(|c| !c.passed)
                        .map(|c| format!("{} ({})", c.name, c.detail))
                        .collect::<Vec<_>>()
                        .join("; ")
                );
                ExitCode::from(1)
            }
        }
    }
}
