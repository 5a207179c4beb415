//! `bench run`: a suite's job matrix (scenes x methods x seeds) -> the leaderboard.
//!
//! Each job: the dataset (rendered once into the cache, keyed by the scene preset's content hash
//! and the seed), the method in child processes under the suite's time limit, the score against
//! the truth, the figures. A finished job's row is kept in the cache under a key of everything
//! that determines it (the sources of the methods and of scoring, the dataset, the method, its tool
//! version, the seed), so an interrupted run resumes where it stopped, and a change to a method
//! or to scoring reruns what it affects.
//! Outputs: see [`output`].

pub mod charts;
pub mod check;
pub mod compare;
pub mod html;
pub mod job;
pub mod leaderboard;
pub mod methods;
pub mod openmvg;
pub mod output;
pub mod process;
pub mod rerun;
pub mod reuse;
pub mod stability;
pub mod suite;
pub mod sweep;

use bench_scenes::catalog;
use bench_scenes::dataset::{Manifest, RenderRequest, render_dataset};
use evaluate::distance::MeshDistance;
use evaluate::{Recon, ScoreOptions, Truth};
use job::{JobKey, MethodSpec, Status};
use leaderboard::Row;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use suite::Suite;

/// What `bench run` was asked to do.
pub struct RunOptions {
    pub suite: Suite,
    /// The whole job matrix (all shards): `suite.jobs()`, or a sweep's.
    pub matrix: Vec<JobKey>,
    /// Results folder.
    pub out: PathBuf,
    /// Datasets and finished jobs.
    pub cache: PathBuf,
    pub shard: Option<(usize, usize)>,
    /// Ignore finished jobs in the cache and run everything again.
    pub fresh: bool,
    /// Check each cached dataset against its manifest's sha256 before it is used.
    pub verify: bool,
    /// Finished rows of earlier results folders, taken where their job key is this run's.
    pub reuse: reuse::Reused,
}

/// A finished run.
pub struct RunResult {
    pub rows: Vec<Row>,
    /// Names of the jobs this run (or shard) was responsible for.
    pub expected: Vec<String>,
    /// Names of the whole matrix (all shards).
    pub matrix: Vec<String>,
    pub notes: Vec<String>,
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// What decides a row of `method` besides its inputs: the sources every row shares (geometry,
/// scoring, the runner, the compiler's version; hashed by build.rs), that method's own sources
/// (the Rust pipeline for `rust`, the adapters for COLMAP and pycolmap), and the preset's
/// resolved settings. So a change to the Rust pipeline reruns the Rust rows only, editing one
/// preset reruns that preset's rows only, and a rebuild for anything else (docs, the command
/// line, charts) keeps every finished job; `--fresh` reruns them anyway.
fn build_fingerprint(method: &MethodSpec) -> String {
    let (own, settings) = match method.method.as_str() {
        "rust" => match mvs::presets::find(&method.settings) {
            // A dense row depends on the stereo, its own options and its sparse preset's.
            Ok(Some(d)) => (
                concat!(
                    env!("BENCH_RESULTS_HASH_RUST"),
                    "+",
                    env!("BENCH_RESULTS_HASH_DENSE")
                ),
                sfm::pipeline::Settings::preset(&d.sparse)
                    .map(|s| serde_json::to_string(&(&d, &s)).expect("settings serialise")),
            ),
            _ => (
                env!("BENCH_RESULTS_HASH_RUST"),
                sfm::pipeline::Settings::preset(&method.settings)
                    .map(|s| serde_json::to_string(&s).expect("settings serialise")),
            ),
        },
        "truth" => (
            env!("BENCH_RESULTS_HASH_RUST"),
            crate::ceiling::CeilingPreset::load(&method.settings).and_then(|p| {
                let s = sfm::pipeline::Settings::preset(&p.sparse)?;
                Ok(serde_json::to_string(&(&p, &s)).expect("settings serialise"))
            }),
        ),
        m => (
            env!("BENCH_RESULTS_HASH_EXTERNAL"),
            methods::ExternalPreset::load(m, &method.settings)
                .map(|p| serde_json::to_string(&p).expect("preset serialises")),
        ),
    };
    // Method specs are validated when the suite is read; an unknown preset cannot get here.
    let settings = settings.unwrap_or_default();
    format!(
        "{}+{own}+{}",
        env!("BENCH_RESULTS_HASH"),
        hex(&Sha256::digest(settings.as_bytes()))
    )
}

/// Renders (or finds) the dataset of one scene preset and seed in the cache. A preset
/// `BASE+FACTOR=VALUE` is a sweep's one-factor variant of preset BASE.
pub fn dataset_for(
    cache: &Path,
    scene: &str,
    preset: &str,
    seed: u64,
    verify: bool,
) -> Result<PathBuf, String> {
    let file = catalog::find(scene).map_err(|e| e.to_string())?;
    let file = bench_scenes::sweep::resolve_preset(&file, preset).map_err(|e| e.to_string())?;
    let def = file.preset(preset).map_err(|e| e.to_string())?;
    let hash = def.preset_hash();
    let dir = cache
        .join("datasets")
        .join(format!("{scene}-{preset}-s{seed}-{}", &hash[..12]));
    let valid = |d: &Path| -> bool {
        std::fs::read_to_string(d.join("manifest.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<Manifest>(&t).ok())
            .is_some_and(|m| m.preset_hash == hash && m.seed == seed)
    };
    if valid(&dir) {
        if verify {
            verify_once(&dir)?;
        }
        return Ok(dir);
    }
    let req = RenderRequest {
        scene: &file,
        preset,
        seed,
        out: &dir,
        force: true,
        archive: false,
    };
    match render_dataset(&req, &mut |_, _| {}) {
        Ok(_) => Ok(dir),
        // Another shard on the same cache may have finished it first.
        Err(_) if valid(&dir) => Ok(dir),
        Err(e) => Err(format!("rendering {scene} {preset} seed {seed}: {e}")),
    }
}

/// A cached dataset against its manifest, once per process: a file edited or damaged since
/// it was rendered must not be scored as the scene.
fn verify_once(dir: &Path) -> Result<(), String> {
    static VERIFIED: std::sync::Mutex<std::collections::BTreeSet<PathBuf>> =
        std::sync::Mutex::new(std::collections::BTreeSet::new());
    if VERIFIED.lock().expect("not poisoned").contains(dir) {
        return Ok(());
    }
    dataset::manifest::check(dir, dataset::manifest::Scope::All).map_err(|e| {
        format!(
            "{e} (the dataset cache; delete {} to render it again)",
            dir.display()
        )
    })?;
    VERIFIED
        .lock()
        .expect("not poisoned")
        .insert(dir.to_path_buf());
    Ok(())
}

/// Truth and its distance structure, kept while consecutive jobs share a dataset.
struct TruthCache {
    dir: PathBuf,
    truth: Truth,
    distance: MeshDistance,
}

/// The cache key of a job: everything its row depends on. The time limit is not in it: a row
/// that finished within the limit is the same row under any limit at least as long (see
/// [`cached_row`]).
fn job_key(build: &str, dataset: &Path, job: &JobKey, tool: &str) -> String {
    let manifest = std::fs::read(dataset.join("manifest.json")).unwrap_or_default();
    let mut h = Sha256::new();
    for part in [
        build.as_bytes(),
        &Sha256::digest(&manifest)[..],
        job.name().as_bytes(),
        tool.as_bytes(),
    ] {
        h.update(part);
        h.update(b"\0");
    }
    hex(&h.finalize())
}

/// The file beside a cached row that holds the time limit it ran under (seconds).
const LIMIT_FILE: &str = "time_limit_s";

/// A cached row if it is valid under `time_limit_s`: a finished row (ok or failed) whose time
/// fits the limit, or a timeout under a limit at least as long as this one. Otherwise None and
/// the job runs again (a longer limit may let a timed-out method finish).
fn cached_row(dir: &Path, time_limit_s: f64) -> Option<Row> {
    let row: Row =
        serde_json::from_str(&std::fs::read_to_string(dir.join("row.json")).ok()?).ok()?;
    let ran_under: f64 = std::fs::read_to_string(dir.join(LIMIT_FILE))
        .ok()?
        .trim()
        .parse()
        .ok()?;
    let valid = match row.status {
        Status::Timeout => time_limit_s <= ran_under,
        _ => row.time_s.is_none_or(|t| t <= time_limit_s),
    };
    valid.then_some(row)
}

/// Runs the jobs of `o` (all, or one shard), reusing finished ones; `progress` gets one line per
/// job.
pub fn run(o: &RunOptions, progress: &mut dyn FnMut(usize, usize, &str)) -> RunResult {
    let matrix = o.matrix.clone();
    let jobs = match o.shard {
        Some((i, n)) => suite::shard(&matrix, i, n),
        None => matrix.clone(),
    };
    let mut tools: BTreeMap<String, Result<String, String>> = BTreeMap::new();
    for m in &o.suite.methods {
        tools
            .entry(m.method.clone())
            .or_insert_with(|| methods::availability(&m.method));
    }
    let mut notes = vec![machine_note()];
    for (m, t) in &tools {
        match t {
            Ok(v) => notes.push(format!("{m}: {v}")),
            Err(why) => notes.push(format!("{m}: skipped, {why}")),
        }
    }
    let mut truth: Option<TruthCache> = None;
    let mut rows = Vec::new();
    for (k, job) in jobs.iter().enumerate() {
        progress(k, jobs.len(), &job.name());
        let tool = tools[&job.method.method].clone();
        let build = build_fingerprint(&job.method);
        let mut row = run_job(o, &build, job, &tool, &mut truth);
        // Judged here, not in the cached row: the bound is the suite's, not the run's.
        row.judge(o.suite.def.inaccurate_above_gsd);
        let line = match row.status {
            Status::Ok => format!(
                "{}: ok, {}/{} registered, {:.1} s, centre RMSE {} m, check points {} m",
                row.name,
                row.registered.unwrap_or(0),
                row.images.unwrap_or(0),
                row.time_s.unwrap_or(0.0),
                leaderboard::fmt_opt(row.centre_rmse_m, 4),
                leaderboard::fmt_opt(row.check_rmse_m, 4),
            ),
            s => format!(
                "{}: {}: {}",
                row.name,
                s.name(),
                row.error.as_deref().unwrap_or("")
            ),
        };
        progress(k + 1, jobs.len(), &line);
        rows.push(row);
    }
    RunResult {
        expected: jobs.iter().map(JobKey::name).collect(),
        matrix: matrix.iter().map(JobKey::name).collect(),
        rows,
        notes,
    }
}

/// The machine the times were measured on (they compare only within one run and machine).
fn machine_note() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("machine: {cpu}, {threads} hardware threads available")
}

fn scene_version(scene: &str) -> u32 {
    catalog::find(scene).map(|f| f.base.version).unwrap_or(0)
}

fn run_job(
    o: &RunOptions,
    build: &str,
    job: &JobKey,
    tool: &Result<String, String>,
    truth: &mut Option<TruthCache>,
) -> Row {
    let version = scene_version(&job.scene);
    let dataset = match dataset_for(&o.cache, &job.scene, &job.preset, job.seed, o.verify) {
        Ok(d) => d,
        Err(e) => return Row::new(job, version, Status::Failed, Some(e)),
    };
    let tool_name = match tool {
        Ok(v) => v.clone(),
        Err(_) => "not installed".into(),
    };
    let key = job_key(build, &dataset, job, &tool_name);
    let dir = job_dir(o, job, &key);
    let row_path = dir.join("row.json");
    if !o.fresh {
        if let Some(row) = cached_row(&dir, o.suite.def.time_limit_s) {
            return row;
        }
        match o.reuse.import(&key, &dir, LIMIT_FILE) {
            Ok(true) => {
                if let Some(row) = cached_row(&dir, o.suite.def.time_limit_s) {
                    return row;
                }
            }
            Ok(false) => {}
            Err(e) => return Row::new(job, version, Status::Failed, Some(e)),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let work = dir.join("work");
    let recon_tmp = dir.join("recon.partial");
    let recon = dir.join("recon");
    if let Err(e) = std::fs::create_dir_all(&work) {
        return Row::new(
            job,
            version,
            Status::Failed,
            Some(format!("cannot create {}: {e}", work.display())),
        );
    }
    // A dense preset densifies its sparse preset's model: that job first (cached, so the
    // levels share one sparse model).
    let sparse = match sparse_job(job) {
        None => None,
        Some(sj) => {
            let sb = build_fingerprint(&sj.method);
            let sparse_row = run_job(o, &sb, &sj, tool, truth);
            if sparse_row.status != Status::Ok {
                return Row::new(
                    job,
                    version,
                    Status::Failed,
                    Some(format!(
                        "its sparse model ({}) is {}: {}",
                        sj.method.label(),
                        sparse_row.status.name(),
                        sparse_row.error.unwrap_or_default()
                    )),
                );
            }
            let sparse_key = job_key(&sb, &dataset, &sj, &tool_name);
            Some(job_dir(o, &sj, &sparse_key).join("recon"))
        }
    };
    let deadline = Instant::now() + Duration::from_secs_f64(o.suite.def.time_limit_s);
    let r = methods::reconstruct(
        &job.method,
        &methods::Job {
            dataset: &dataset,
            out: &recon_tmp,
            work: &work,
            seed: job.seed,
            deadline,
            sparse: sparse.as_deref(),
        },
    );
    let _ = std::fs::rename(&recon_tmp, &recon);
    let mut row = Row::new(job, version, r.status, r.error.clone());
    row.tool = tool.as_ref().ok().cloned();
    row.key = Some(key);
    row.time_limit_s = Some(o.suite.def.time_limit_s);
    if r.status != Status::Skipped {
        row.time_s = Some(r.seconds.total);
        row.features_s = Some(r.seconds.features);
        row.matching_s = Some(r.seconds.matching);
        row.verification_s = Some(r.seconds.verification);
        row.mapping_s = Some(r.seconds.mapping);
        row.adjustment_s = Some(r.seconds.adjustment);
        row.dense_s = (r.seconds.dense > 0.0).then_some(r.seconds.dense);
        row.peak_memory_mib = r.peak_memory_mib;
    }
    if r.status == Status::Ok {
        if let Err(e) = score_into(&mut row, &dataset, &recon, &dir, truth) {
            row.status = Status::Failed;
            row.error = Some(format!("scoring the reconstruction: {e}"));
        }
    }
    let text = serde_json::to_string_pretty(&row).expect("row serialises");
    // The limit first: a row without its limit beside it is not reused.
    let limit = o.suite.def.time_limit_s.to_string();
    let _ = geometry::colmap::write_atomic(&dir.join(LIMIT_FILE), limit.as_bytes());
    let _ = geometry::colmap::write_atomic(&row_path, text.as_bytes());
    row
}

/// The cache folder of a job with key `key` (`job_key`).
fn job_dir(o: &RunOptions, job: &JobKey, key: &str) -> PathBuf {
    o.cache
        .join("runs")
        .join(format!("{}-{}", job.slug(), &key[..12]))
}

/// The job that makes a dense row's sparse model, for a dense preset.
fn sparse_job(job: &JobKey) -> Option<JobKey> {
    if job.method.method != "rust" {
        return None;
    }
    let dense = mvs::presets::find(&job.method.settings).ok()??;
    let mut sj = job.clone();
    sj.method.settings = dense.sparse;
    Some(sj)
}

fn score_into(
    row: &mut Row,
    dataset: &Path,
    recon: &Path,
    dir: &Path,
    cache: &mut Option<TruthCache>,
) -> Result<(), String> {
    if cache.as_ref().is_none_or(|c| c.dir != dataset) {
        let truth = Truth::load(dataset).map_err(|e| e.to_string())?;
        let distance = MeshDistance::new(&truth.mesh.vertices, &truth.mesh.faces);
        *cache = Some(TruthCache {
            dir: dataset.to_path_buf(),
            truth,
            distance,
        });
    }
    let c = cache.as_ref().expect("just filled");
    let recon = Recon::load(recon).map_err(|e| e.to_string())?;
    let (report, cloud) = evaluate::score(&c.truth, recon, &c.distance, &ScoreOptions::default())
        .map_err(|e| e.to_string())?;
    let text = serde_json::to_string_pretty(&report).expect("report serialises");
    let _ = geometry::colmap::write_atomic(&dir.join("score.json"), text.as_bytes());
    row.set_scores(&report);
    let figures = dir.join("figures");
    let _ = std::fs::remove_dir_all(&figures);
    crate::score::write_figures(
        &c.truth,
        &report,
        &cloud,
        crate::score::Cell::Gsd(10.0),
        &row.label(),
        &figures,
    )
    .map_err(|e| e.to_string())?;
    row.figures = Some(format!(
        "figures/{}",
        dir.file_name().unwrap().to_string_lossy()
    ));
    Ok(())
}

/// Where a row's figures are in the cache (its run folder's `figures/`).
pub fn figures_source(cache: &Path, row: &Row) -> Option<PathBuf> {
    let rel = row.figures.as_ref()?;
    let leaf = Path::new(rel).file_name()?;
    Some(cache.join("runs").join(leaf).join("figures"))
}

/// `--methods rust,colmap:fast`: keeps the suite's methods whose family or full label is listed.
pub fn filter_methods(suite: &mut Suite, filter: &[String]) -> Result<(), String> {
    for f in filter {
        if !suite
            .methods
            .iter()
            .any(|m| &m.method == f || &m.label() == f)
        {
            // A method not in the suite may be added as a full label.
            let spec = MethodSpec::parse(f).map_err(|e| format!("--methods: {e}"))?;
            if !f.contains(':') {
                return Err(format!(
                    "--methods: suite `{}` has no {f} rows (it has {}); name a preset as {f}:PRESET to add one",
                    suite.name,
                    suite
                        .methods
                        .iter()
                        .map(|m| m.label())
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
            suite.methods.push(spec);
        }
    }
    suite
        .methods
        .retain(|m| filter.iter().any(|f| f == &m.method || f == &m.label()));
    Ok(())
}
