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

#[derive(clap::Args, Default)]
struct RunCli {
    /// A suite of bench/suites.toml (ci, standard, full, paper, paper-full, ablations) or of --suite-file.
    #[arg(long, default_value = "standard")]
    suite: String,
    /// Read the suites from this file (the format of bench/suites.toml) instead.
    #[arg(long)]
    suite_file: Option<PathBuf>,
    /// Only these methods: families (rust, colmap, pycolmap, openmvg-rs) or METHOD:PRESET rows; a
    /// METHOD:PRESET the suite lacks is added.
    #[arg(long, value_delimiter = ',')]
    methods: Vec<String>,
    /// Repeat every job over render and method seeds 1..=N (mean and bootstrap 95 % interval).
    #[arg(long)]
    seeds: Option<u64>,
    /// Run only slice I of N of the job matrix (1-based), for a job array; join with `bench merge`.
    #[arg(long)]
    shard: Option<String>,
    /// Compare with a baseline; exit 1 naming each row that failed or worsened past tolerance.
    #[arg(long)]
    check: Option<PathBuf>,
    /// Write this run's rows as a new baseline to this file.
    #[arg(long)]
    update_baseline: Option<PathBuf>,
    /// Results folder (default results/SUITE, or results/SUITE-shard-I-of-N).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Dataset and job cache (default $BENCH_CACHE or .bench-cache).
    #[arg(long)]
    cache: Option<PathBuf>,
    /// Run every job again, ignoring finished ones in the cache.
    #[arg(long)]
    fresh: bool,
    /// Per-job time limit in seconds (overrides the suite's).
    #[arg(long)]
    time_limit: Option<f64>,
    /// Use cached datasets without checking them against their manifest's sha256.
    #[arg(long)]
    no_verify: bool,
    /// Take finished rows from these results folders (a shard's, a committed suite's) where
    /// their job key (code, settings, dataset, tool version) is this run's.
    #[arg(long, value_delimiter = ',')]
    reuse: Vec<PathBuf>,
}

#[derive(clap::Args)]
struct ValidateCli {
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
}

#[derive(Subcommand)]
enum Command {
    /// Run a suite and write the leaderboard (the default: the standard suite).
    Run(RunCli),
    /// Join the outputs of `bench run --shard I/N` into one leaderboard.
    Merge {
        /// The shards' output folders.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        /// The merged results folder.
        #[arg(long)]
        out: PathBuf,
        /// A later run of the same suite for some of its jobs (`--methods`): its rows replace
        /// the shards' rows of the same name and fill jobs no shard ran (repeatable, applied
        /// in order).
        #[arg(long)]
        replace: Vec<PathBuf>,
        /// Check the merged rows against a baseline (exit 1 on a regression).
        #[arg(long)]
        check: Option<PathBuf>,
    },
    /// Cost curves: each method's time per stage and peak memory against the image count and
    /// against the pixels per image, with the fitted exponents, from earlier runs' rows (for
    /// example an `aoi` sweep and a `scale` sweep).
    Scaling {
        /// Results folders of `bench run` or `bench sweep`; each gives one curve per method.
        #[arg(required = true)]
        results: Vec<PathBuf>,
        /// Output folder (scaling.md, scaling.json, time_vs_*.svg, memory_vs_*.svg).
        #[arg(long)]
        out: PathBuf,
    },
    /// Paired verdicts of results B against results A, per method: better, worse, equivalent
    /// or inconclusive (bootstrap over the scene x seed pairs against a minimum effect).
    Compare {
        /// Results folder A (with leaderboard.json), the reference.
        a: PathBuf,
        /// Results folder B, judged against A.
        b: PathBuf,
        /// Differences within this many GSD are no effect.
        #[arg(long, default_value_t = bench::run::compare::MIN_EFFECT_GSD)]
        min_effect_gsd: f64,
    },
    /// Vary one factor of a scene and chart each method's error against it, marking where each
    /// method breaks. Factors: noise, blur, contrast, overlap, images, aoi, scale, gcps,
    /// control, pose-noise, gnss, tilt.
    Sweep {
        /// A scene id (see `bench list`).
        scene: String,
        /// noise (sigma, [0, 1] scale), blur (sigma px), contrast (multiplier), overlap
        /// (fraction), images (orbit and room flights), aoi (side m, grid flights), scale
        /// (pixels per side over the sensor's), gcps (count), control (control GCPs among 30
        /// check points), pose-noise (sigma m), gnss (sigma m), tilt (deg off nadir, grid
        /// flights).
        #[arg(long)]
        factor: String,
        /// The values, in the order to judge them (a method breaks at the first bad one).
        #[arg(
            long,
            value_delimiter = ',',
            allow_hyphen_values = true,
            required = true
        )]
        values: Vec<f64>,
        #[arg(long, default_value = "ci")]
        preset: String,
        /// METHOD:PRESET rows (default: the ci suite's methods).
        #[arg(long, value_delimiter = ',')]
        methods: Vec<String>,
        #[arg(long, default_value_t = 1)]
        seeds: u64,
        /// A run whose headline error exceeds this many GSD counts as broken.
        #[arg(long, default_value_t = 2.0)]
        tolerance_gsd: f64,
        /// Output folder (default results/sweep-SCENE-FACTOR).
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        cache: Option<PathBuf>,
        #[arg(long)]
        fresh: bool,
        /// Per-job time limit (s).
        #[arg(long, default_value_t = 600.0)]
        time_limit: f64,
        /// Use cached datasets without checking them against their manifest's sha256.
        #[arg(long)]
        no_verify: bool,
    },
    /// The stability suite (bench/stability.toml): every sweep factor, every leaderboard
    /// method, several seeds; writes a page per factor and the index of break values.
    Stability {
        /// A stability file of your own in the form of bench/stability.toml.
        #[arg(long)]
        stability_file: Option<PathBuf>,
        /// Seeds 1..=N instead of the file's.
        #[arg(long)]
        seeds: Option<u64>,
        /// Run only part I of N of the job matrix (cut between datasets); the pages are written by a run
        /// without --shard over the same cache.
        #[arg(long)]
        shard: Option<String>,
        /// Output folder.
        #[arg(long, default_value = "results/stability")]
        out: PathBuf,
        #[arg(long)]
        cache: Option<PathBuf>,
        #[arg(long)]
        fresh: bool,
        /// Use cached datasets without checking them against their manifest's sha256.
        #[arg(long)]
        no_verify: bool,
        /// Take finished rows from these results folders where their job key is this run's.
        #[arg(long, value_delimiter = ',')]
        reuse: Vec<PathBuf>,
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
        /// ci (seconds), standard (minutes) or full (the paper's resolution), or a sweep's
        /// one-factor variant of one, as `bench sweep` names it (standard+noise=0.05).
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
    Validate(ValidateCli),
    /// Reconstruct a dataset with one method: rust, colmap, pycolmap or openmvg-rs.
    Reconstruct {
        /// The dataset folder.
        dataset: PathBuf,
        /// rust, colmap (COLMAP 3.8 command line), pycolmap (COLMAP 4.x) or openmvg-rs; or
        /// METHOD:PRESET (colmap:fast), as `bench run --methods` takes them.
        #[arg(long, default_value = "rust")]
        method: String,
        /// A preset: sfm/settings.toml for rust (default, fast, accurate, orb, no-gcp,
        /// pinhole-only, over-parameterised, ...) or mvs/presets.toml for its dense stereo
        /// (dense-lowest ... dense-ultra), bench/methods.toml for the others.
        #[arg(long, default_value = "default")]
        settings: String,
        /// A dense preset: densify this reconstruction folder's model (made from the same
        /// dataset) instead of making one with the preset's sparse preset first.
        #[arg(long)]
        sparse: Option<PathBuf>,
        /// Seed of the method's random draws (RANSAC, registration).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The reconstruction folder to write (COLMAP model and run.json).
        #[arg(long)]
        out: PathBuf,
        /// External methods: kill the method after this many seconds.
        #[arg(long, default_value_t = 3600.0)]
        time_limit: f64,
        /// Replace an existing --out folder.
        #[arg(long)]
        force: bool,
        /// Read the dataset without checking it against its manifest's sha256 (for a
        /// dataset edited on purpose).
        #[arg(long)]
        no_verify: bool,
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
        /// Read the dataset without checking it against its manifest's sha256.
        #[arg(long)]
        no_verify: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command.unwrap_or(Command::Run(RunCli {
        suite: "standard".into(),
        ..Default::default()
    })) {
        Command::Run(r) => bench::commands::run(&bench::commands::RunArgs {
            suite: r.suite,
            suite_file: r.suite_file,
            methods: r.methods,
            seeds: r.seeds,
            shard: r.shard,
            check: r.check,
            update_baseline: r.update_baseline,
            out: r.out,
            cache: r.cache,
            fresh: r.fresh,
            time_limit_s: r.time_limit,
            no_verify: r.no_verify,
            reuse: r.reuse,
        }),
        Command::Compare {
            a,
            b,
            min_effect_gsd,
        } => bench::commands::compare(&a, &b, min_effect_gsd),
        Command::Merge {
            shards,
            out,
            replace,
            check,
        } => bench::commands::merge(&out, &shards, &replace, check.as_deref()),
        Command::Scaling { results, out } => bench::commands::scaling(&results, &out),
        Command::Sweep {
            scene,
            factor,
            values,
            preset,
            methods,
            seeds,
            tolerance_gsd,
            out,
            cache,
            fresh,
            time_limit,
            no_verify,
        } => bench::commands::sweep(&bench::commands::SweepArgs {
            scene,
            factor,
            values,
            preset,
            methods,
            seeds,
            tolerance_gsd,
            out,
            cache,
            fresh,
            time_limit_s: time_limit,
            no_verify,
        }),
        Command::Stability {
            stability_file,
            seeds,
            shard,
            out,
            cache,
            fresh,
            no_verify,
            reuse,
        } => bench::commands::stability(&bench::commands::StabilityArgs {
            file: stability_file,
            seeds,
            shard,
            out,
            cache,
            fresh,
            no_verify,
            reuse,
        }),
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
            sparse,
            seed,
            out,
            time_limit,
            force,
            no_verify,
        } => bench::reconstruct::reconstruct(&bench::reconstruct::ReconstructArgs {
            dataset,
            method,
            settings,
            sparse,
            seed,
            out,
            time_limit_s: time_limit,
            force,
            no_verify,
        }),
        Command::Score {
            dataset,
            recon,
            json,
            figures,
            cell_m,
            cell_gsd,
            no_verify,
        } => bench::score::run(
            &dataset,
            &recon,
            json.as_deref(),
            figures.as_deref(),
            match (cell_m, cell_gsd) {
                (_, Some(g)) => bench::score::Cell::Gsd(g),
                (m, None) => bench::score::Cell::Metres(m.unwrap_or(0.5)),
            },
            !no_verify,
        ),
        Command::Validate(v) => validate(v),
    }
}

/// `bench validate`: the experiments with a progress bar, the tables on stdout, exit 1 on a
/// failed pass criterion.
fn validate(v: ValidateCli) -> ExitCode {
    let o = match validate_options(&v) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("bench validate: {e}");
            return ExitCode::from(2);
        }
    };
    // A bar on a terminal (one step per experiment); nothing in pipes and CI, where the tables
    // on stdout are the output.
    let bar = indicatif::ProgressBar::new(bench::validate::STAGES as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} {msg}")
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
    if let Some(path) = v.json {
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

/// The quick or full sizes with the command line's overrides, each checked.
fn validate_options(v: &ValidateCli) -> Result<bench::validate::ValidateOptions, String> {
    let mut o = if v.full {
        bench::validate::ValidateOptions::full()
    } else {
        bench::validate::ValidateOptions::quick()
    };
    if let Some(n) = v.images {
        o.images_per_camera = n;
    }
    if let Some(n) = v.min_corners {
        o.min_corners_per_camera = n;
    }
    if let Some(n) = v.max_images {
        o.max_images_per_camera = n;
    }
    if let Some(s) = v.scale {
        if !(s > 0.0 && s <= 1.0) {
            return Err(format!("--scale must be in (0, 1], got {s}"));
        }
        o.pixel_scale = s;
    }
    if let Some(n) = v.control_images {
        o.control_images = n;
    }
    if let Some(n) = v.spp {
        if n == 0 {
            return Err("--spp must be at least 1".into());
        }
        o.samples_per_pixel = n;
    }
    o.seed = v.seed;
    o.figures_dir = Some(v.figures.clone());
    Ok(o)
}
