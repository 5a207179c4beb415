//! Methods as peers: each adapter takes a dataset folder and writes a reconstruction folder (a
//! COLMAP model and `run.json`), runs as child processes under a deadline, and never panics:
//! every failure is a status and a reason.
//!
//! - `rust:PRESET`: this workspace's pipeline (`bench reconstruct` in a child process, so a crash
//!   or a timeout is a row, and its peak memory is its own). Presets: `sfm/settings.toml`.
//! - `colmap:PRESET`: the COLMAP command line (3.8 on Debian, CPU): feature_extractor, the GNSS
//!   priors written into the database, exhaustive or spatial matcher, mapper, model_aligner.
//! - `pycolmap:PRESET`: COLMAP 4.x from PyPI through `bench/adapters/pycolmap_adapter.py` in a
//!   virtual environment (`scripts/setup.sh` makes it), with its incremental or global mapper.
//! - `openmvg-rs:PRESET`: openmvg-rs from PyPI, incremental or global (`openmvg.rs`).
//!
//! Presets of the external methods: `bench/methods.toml`.

use super::job::{MethodSpec, Status};
use super::process::{self, Exit, Outcome};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// The external methods' presets, compiled in.
pub const METHODS_TOML: &str = include_str!("../../methods.toml");
const PYCOLMAP_ADAPTER: &str = include_str!("../../adapters/pycolmap_adapter.py");

/// The method families.
pub const METHODS: [&str; 5] = [
    "rust",
    "colmap",
    "pycolmap",
    super::openmvg::METHOD,
    REFERENCE,
];

/// The family of the reference rows (`truth:ceiling`, `crate::ceiling`): not a method, never
/// ranked.
pub const REFERENCE: &str = "truth";

// Parsing is here, not in job.rs, because it checks the presets this module owns.
impl MethodSpec {
    /// Parses and checks that the preset exists; errors list what does.
    pub fn parse(s: &str) -> Result<MethodSpec, String> {
        let (method, settings) = s.split_once(':').unwrap_or((s, "default"));
        let spec = MethodSpec {
            method: method.to_string(),
            settings: settings.to_string(),
        };
        match method {
            "rust" => match mvs::presets::find(settings)? {
                Some(dense) => {
                    sfm::pipeline::Settings::preset(&dense.sparse).map_err(|e| {
                        format!("mvs/presets.toml [{settings}]: sparse preset: {e}")
                    })?;
                }
                None => {
                    sfm::pipeline::Settings::preset(settings).map_err(|e| {
                        format!(
                            "{e}; the dense presets are {}",
                            mvs::presets::names().join(", ")
                        )
                    })?;
                }
            },
            "truth" => {
                crate::ceiling::CeilingPreset::load(settings)?;
            }
            "colmap" | "pycolmap" => {
                ExternalPreset::load(method, settings)?;
            }
            super::openmvg::METHOD => {
                super::openmvg::OpenMvgPreset::load(settings)?;
            }
            _ => {
                return Err(format!(
                    "unknown method `{method}` in `{s}`; the methods are {} (write METHOD:PRESET)",
                    METHODS.join(", ")
                ));
            }
        }
        Ok(spec)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Matcher {
    Auto,
    Exhaustive,
    Spatial,
}

/// One preset of an external method (`bench/methods.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExternalPreset {
    pub max_num_features: usize,
    /// SIFT's first octave (COLMAP's `SiftExtraction.first_octave`): -1 doubles the image
    /// before the scale space (COLMAP's default), 0 starts at the image's own resolution (the
    /// Rust pipeline's default).
    pub first_octave: i32,
    pub downsample: u32,
    /// Then at most this many pixels on the longer side (COLMAP's
    /// `SiftExtraction.max_image_size`, whose default this is, as the Rust pipeline's; 0: no
    /// bound).
    pub max_image_size: u64,
    pub matcher: Matcher,
    pub exhaustive_max_images: usize,
    pub spatial_neighbors: usize,
    pub alignment_max_error_m: f64,
    /// pycolmap only: `incremental` or `global`.
    pub mapper: Option<String>,
    /// pycolmap's incremental mapper only: the GNSS priors as position priors in its bundle
    /// adjustments with this sigma per axis (m) where priors/gnss.csv states none.
    pub prior_position_sigma_m: Option<f64>,
    /// COLMAP only: densify the georegistered model at this quality level (image_undistorter
    /// at the level's size, patch_match_stereo with geometric consistency, stereo_fusion into
    /// `dense.ply`); COLMAP's dense stereo needs CUDA, so without it the row is skipped.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dense: Option<mvs::options::Level>,
}

impl Default for ExternalPreset {
    fn default() -> Self {
        ExternalPreset {
            max_num_features: 8192,
            first_octave: -1,
            downsample: 0,
            max_image_size: 3200,
            matcher: Matcher::Auto,
            exhaustive_max_images: 50,
            spatial_neighbors: 20,
            alignment_max_error_m: 1.0,
            mapper: None,
            prior_position_sigma_m: None,
            dense: None,
        }
    }
}

impl ExternalPreset {
    /// The presets of one method, in file order... sorted by name.
    pub fn names(method: &str) -> Vec<String> {
        let t: toml::Table = toml::from_str(METHODS_TOML).expect("bench/methods.toml parses");
        t.get(method)
            .and_then(|v| v.as_table())
            .map(|t| t.keys().cloned().collect())
            .unwrap_or_default()
    }

    pub fn load(method: &str, name: &str) -> Result<ExternalPreset, String> {
        let t: toml::Table =
            toml::from_str(METHODS_TOML).map_err(|e| format!("bench/methods.toml: {e}"))?;
        let Some(v) = t.get(method).and_then(|m| m.get(name)) else {
            return Err(format!(
                "no preset `{name}` for method `{method}` in bench/methods.toml; it has: {}",
                Self::names(method).join(", ")
            ));
        };
        let p: ExternalPreset = v
            .clone()
            .try_into()
            .map_err(|e: toml::de::Error| format!("bench/methods.toml [{method}.{name}]: {e}"))?;
        if p.first_octave < -1 {
            return Err(format!(
                "bench/methods.toml [{method}.{name}]: first_octave is -1 (doubled image) or more, not {}",
                p.first_octave
            ));
        }
        if method == "pycolmap" && !matches!(p.mapper.as_deref(), Some("incremental" | "global")) {
            return Err(format!(
                "bench/methods.toml [{method}.{name}]: mapper must be \"incremental\" or \"global\""
            ));
        }
        if method == "colmap" && (p.mapper.is_some() || p.prior_position_sigma_m.is_some()) {
            return Err(format!(
                "bench/methods.toml [{method}.{name}]: `mapper` and `prior_position_sigma_m` are pycolmap keys (COLMAP 3.8's mapper has no position priors)"
            ));
        }
        if p.dense.is_some() && method != "colmap" {
            return Err(format!(
                "bench/methods.toml [{method}.{name}]: `dense` is a colmap key (pycolmap's wheels have no dense stereo); the Rust dense presets are rust:dense-*"
            ));
        }
        if p.prior_position_sigma_m.is_some() && p.mapper.as_deref() != Some("incremental") {
            return Err(format!(
                "bench/methods.toml [{method}.{name}]: `prior_position_sigma_m` needs mapper = \"incremental\""
            ));
        }
        Ok(p)
    }
}

pub use dataset::run_json::{RunJson, StageSeconds};

/// What the runner needs from one reconstruction.
#[derive(Debug, Clone, PartialEq)]
pub struct MethodRun {
    pub status: Status,
    pub error: Option<String>,
    pub seconds: StageSeconds,
    pub peak_memory_mib: Option<f64>,
}

/// Where one job runs.
pub struct Job<'a> {
    pub dataset: &'a Path,
    /// The reconstruction folder to write.
    pub out: &'a Path,
    /// Scratch (databases, logs); kept for inspection.
    pub work: &'a Path,
    pub seed: u64,
    pub deadline: Instant,
    /// A dense preset's sparse model (a reconstruction folder), made by its own job.
    pub sparse: Option<&'a Path>,
}

/// Whether a method can run here, and if not, how to install it.
pub fn availability(method: &str) -> Result<String, String> {
    match method {
        "rust" => Ok(format!("rust (bench {})", env!("CARGO_PKG_VERSION"))),
        REFERENCE => Ok(format!(
            "truth ceiling (bench {})",
            env!("CARGO_PKG_VERSION")
        )),
        "colmap" => match process::which("colmap") {
            // With or without CUDA: a skipped dense row is cached under this name, so a CUDA
            // build of the same version runs it.
            Some(p) => Ok(format!(
                "{} ({})",
                colmap_version(&p).unwrap_or_else(|| "COLMAP".into()),
                if colmap_has_cuda() { "CUDA" } else { "no CUDA" }
            )),
            None => Err(
                "not installed: `apt-get install colmap` (or scripts/setup.sh) puts COLMAP on PATH"
                    .into(),
            ),
        },
        "pycolmap" => pycolmap_python()
            .map(|(_, v)| format!("pycolmap {v}"))
            .ok_or_else(|| {
                "not installed: scripts/setup.sh makes the virtual environment .venv-pycolmap \
                 (pip install pycolmap), or set BENCH_PYCOLMAP_PYTHON to a python that imports it"
                    .into()
            }),
        super::openmvg::METHOD => super::openmvg::availability(),
        _ => Err(format!("unknown method `{method}`")),
    }
}

/// Whether the COLMAP on PATH was built with CUDA (`colmap -h` says "with CUDA" or "without
/// CUDA" in its banner).
pub fn colmap_has_cuda() -> bool {
    Command::new("colmap")
        .arg("-h")
        .env("QT_QPA_PLATFORM", "offscreen")
        .output()
        .map(|o| {
            let banner = String::from_utf8_lossy(&o.stdout);
            banner.contains("with CUDA") && !banner.contains("without CUDA")
        })
        .unwrap_or(false)
}

fn colmap_version(exe: &Path) -> Option<String> {
    let out = Command::new(exe)
        .arg("-h")
        .env("QT_QPA_PLATFORM", "offscreen")
        .output()
        .ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    // "COLMAP 3.8 -- Structure-from-Motion and Multi-View Stereo" -> "COLMAP 3.8".
    text.lines()
        .find(|l| l.trim_start().starts_with("COLMAP"))
        .map(|l| l.split(" -- ").next().unwrap_or(l).trim().to_string())
}

/// The python of the pycolmap environment and pycolmap's version: `BENCH_PYCOLMAP_PYTHON`, else
/// `.venv-pycolmap/bin/python` in the current folder or in the workspace this binary was built in.
pub fn pycolmap_python() -> Option<(PathBuf, String)> {
    find_python(
        "BENCH_PYCOLMAP_PYTHON",
        ".venv-pycolmap",
        "import pycolmap; print(pycolmap.__version__)",
    )
}

/// The first python that runs `version_script` (printing the package's version): `$env_var`,
/// else `VENV/bin/python` in the current folder or in the workspace this binary was built in.
pub(super) fn find_python(
    env_var: &str,
    venv: &str,
    version_script: &str,
) -> Option<(PathBuf, String)> {
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Some(p) = std::env::var_os(env_var) {
        candidates.push(p.into());
    }
    candidates.push(Path::new(venv).join("bin/python"));
    candidates.push(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(venv)
            .join("bin/python"),
    );
    for c in candidates {
        if !c.exists() {
            continue;
        }
        let Ok(out) = Command::new(&c).args(["-c", version_script]).output() else {
            continue;
        };
        if out.status.success() {
            return Some((c, String::from_utf8_lossy(&out.stdout).trim().to_string()));
        }
    }
    None
}

/// Runs one method on one job. Writes `job.out/run.json` whatever happens (a failure's too).
pub fn reconstruct(spec: &MethodSpec, job: &Job) -> MethodRun {
    let _ = std::fs::create_dir_all(job.work);
    let tool = availability(&spec.method);
    let result = match (&tool, spec.method.as_str()) {
        (Err(why), _) => Err((Status::Skipped, why.clone(), StageSeconds::default(), None)),
        (Ok(_), "rust" | REFERENCE) => run_rust(spec, job),
        (Ok(_), "colmap") => run_colmap(spec, job),
        (Ok(_), "pycolmap") => run_pycolmap(spec, job),
        (Ok(_), super::openmvg::METHOD) => super::openmvg::run(spec, job),
        _ => unreachable!("MethodSpec::parse admits only known methods"),
    };
    let (run, mut json) = match result {
        Ok((seconds, peak, json)) => (
            MethodRun {
                status: Status::Ok,
                error: None,
                seconds,
                peak_memory_mib: peak,
            },
            json,
        ),
        Err((status, error, seconds, peak)) => (
            MethodRun {
                status,
                error: Some(error),
                seconds,
                peak_memory_mib: peak,
            },
            RunJson::default(),
        ),
    };
    if !matches!(spec.method.as_str(), "rust" | REFERENCE) || run.status != Status::Ok {
        // The Rust pipeline (and the ceiling) writes its own richer run.json; the others get
        // this one.
        json.method = spec.method.clone();
        json.settings_name = spec.settings.clone();
        json.seed = job.seed;
        json.status = run.status.name().into();
        json.error = run.error.clone();
        json.seconds = run.seconds.clone();
        json.peak_memory_mib = run.peak_memory_mib;
        json.tool_version = tool.ok();
        let _ = std::fs::create_dir_all(job.out);
        let text = serde_json::to_string_pretty(&json).expect("run.json serialises");
        let _ = geometry::colmap::write_atomic(&job.out.join("run.json"), text.as_bytes());
    }
    run
}

pub(super) type Failure = (Status, String, StageSeconds, Option<f64>);
pub(super) type Success = (StageSeconds, Option<f64>, RunJson);

pub(super) fn failure_status(o: &Outcome) -> Status {
    if o.exit == Exit::TimedOut {
        Status::Timeout
    } else {
        Status::Failed
    }
}

fn max_opt(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.max(y)),
        (x, None) => x,
        (None, y) => y,
    }
}

fn run_rust(spec: &MethodSpec, job: &Job) -> Result<Success, Failure> {
    // /proc/self/exe is this very build even if the file was replaced since (a rebuild during a
    // long run), so the child is the build the job's cache key names.
    let exe = Path::new("/proc/self/exe");
    let exe = if exe.exists() {
        exe.to_path_buf()
    } else {
        std::env::current_exe().map_err(|e| {
            (
                Status::Failed,
                format!("cannot find the bench executable: {e}"),
                StageSeconds::default(),
                None,
            )
        })?
    };
    let mut cmd = Command::new(exe);
    cmd.arg("reconstruct")
        .arg(job.dataset)
        .args(["--method", &spec.method, "--settings", &spec.settings])
        .args(["--seed", &job.seed.to_string()])
        // The runner verified the dataset and owns the job's folder.
        .args(["--force", "--no-verify"])
        .arg("--out")
        .arg(job.out);
    if let Some(sparse) = job.sparse {
        cmd.arg("--sparse").arg(sparse);
    }
    let log = job.work.join(format!("{}.log", spec.method));
    let o = process::run(cmd, &log, job.deadline);
    let json: Option<RunJson> = std::fs::read_to_string(job.out.join("run.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let seconds = json
        .as_ref()
        .map(|j| j.seconds.clone())
        .unwrap_or_else(|| StageSeconds {
            total: o.seconds,
            ..Default::default()
        });
    match json {
        Some(j) if o.ok() && j.status == "ok" => Ok((seconds, o.peak_memory_mib, j)),
        Some(j) if j.status != "ok" && matches!(o.exit, Exit::Code(_)) => Err((
            Status::Failed,
            j.error.unwrap_or_else(|| "the pipeline failed".into()),
            seconds,
            o.peak_memory_mib,
        )),
        _ => Err((
            failure_status(&o),
            o.describe(&format!("bench reconstruct --method {}", spec.method), &log),
            seconds,
            o.peak_memory_mib,
        )),
    }
}

/// What an external method needs of a dataset.
pub(super) struct DatasetInfo {
    /// The nominal camera (`priors/cameras.txt`, or COLMAP's guess).
    pub camera: geometry::Camera,
    camera_model: String,
    width: u64,
    height: u64,
    pub images: usize,
    camera_params: String,
    pub gnss: Vec<(String, [f64; 3])>,
    /// Per GNSS prior, the accuracy its file states (horizontal, vertical per axis, m).
    gnss_sigma_m: Vec<Option<[f64; 2]>>,
}

impl DatasetInfo {
    /// The median stated GNSS accuracy (horizontal, vertical per axis, m) over the priors that
    /// state one.
    fn stated_gnss_sigma_m(&self) -> Option<[f64; 2]> {
        sfm::stages::gnss_accuracy::median_sigma(self.gnss_sigma_m.iter().flatten().copied())
    }

    /// The Sim3 alignment's RANSAC threshold (m): the preset's, widened to 3 sigma of the 3-D
    /// error the GNSS file states, so that metre-level receivers keep their inliers.
    pub(super) fn alignment_max_error_m(&self, preset_m: f64) -> f64 {
        match self.stated_gnss_sigma_m() {
            Some([xy, z]) => preset_m.max(3.0 * (2.0 * xy * xy + z * z).sqrt()),
            None => preset_m,
        }
    }
}

pub(super) fn dataset_info(dataset: &Path) -> Result<DatasetInfo, String> {
    let inputs = dataset::Inputs::read(dataset)?;
    // The model a user would ask COLMAP to fit: the one the dataset's camera is known by.
    let camera_model = if dataset.join("manifest.json").exists() {
        Some(dataset::Manifest::read(dataset)?.camera_model)
    } else {
        None
    }
    .filter(|m| !m.is_empty())
    .unwrap_or_else(|| "OPENCV".into());
    let camera = sfm::pipeline::widen_camera(&inputs.camera, &camera_model)?;
    let camera_params = camera
        .params
        .iter()
        .map(|p| format!("{p}"))
        .collect::<Vec<_>>()
        .join(",");
    let gnss = inputs
        .gnss
        .iter()
        .map(|g| (g.image.clone(), g.xyz.to_array()))
        .collect();
    let gnss_sigma_m = inputs.gnss.iter().map(|g| g.stated_sigma_m()).collect();
    Ok(DatasetInfo {
        camera: inputs.camera.clone(),
        camera_model,
        width: camera.width,
        height: camera.height,
        images: inputs.images.len(),
        camera_params,
        gnss,
        gnss_sigma_m,
    })
}

fn max_image_size(info: &DatasetInfo, p: &ExternalPreset) -> u64 {
    extraction_side(info.width.max(info.height), p)
}

/// The longer side of the image SIFT runs on, for images whose longer side is `long_px`.
fn extraction_side(long_px: u64, p: &ExternalPreset) -> u64 {
    let halved = long_px >> p.downsample;
    match p.max_image_size {
        0 => halved,
        bound => halved.min(bound),
    }
    .max(16)
}

fn use_spatial(info: &DatasetInfo, p: &ExternalPreset) -> bool {
    !info.gnss.is_empty()
        && match p.matcher {
            Matcher::Spatial => true,
            Matcher::Exhaustive => false,
            Matcher::Auto => info.images > p.exhaustive_max_images,
        }
}

/// The largest model under `sparse/` (COLMAP writes `0`, `1`, ... per component), with the
/// registered-image counts of all of them, largest first.
fn largest_model(sparse: &Path) -> Option<(PathBuf, geometry::colmap::Reconstruction, Vec<usize>)> {
    let mut models: Vec<(PathBuf, geometry::colmap::Reconstruction)> = std::fs::read_dir(sparse)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .filter_map(|p| {
            geometry::colmap::Reconstruction::read(&p)
                .ok()
                .map(|r| (p, r))
        })
        .collect();
    models.sort_by(|a, b| {
        (b.1.images.len(), b.1.points3d.len(), &a.0).cmp(&(
            a.1.images.len(),
            a.1.points3d.len(),
            &b.0,
        ))
    });
    let sizes = models.iter().map(|m| m.1.images.len()).collect();
    let (p, r) = models.into_iter().next()?;
    Some((p, r, sizes))
}

fn run_colmap(spec: &MethodSpec, job: &Job) -> Result<Success, Failure> {
    let p = ExternalPreset::load("colmap", &spec.settings)
        .map_err(|e| (Status::Failed, e, StageSeconds::default(), None))?;
    let info = dataset_info(job.dataset)
        .map_err(|e| (Status::Failed, e, StageSeconds::default(), None))?;
    if p.dense.is_some() && !colmap_has_cuda() {
        // Known before any work: the sparse stages would be spent for nothing.
        return Err((
            Status::Skipped,
            "this COLMAP has no CUDA, which its dense stereo (patch_match_stereo) needs; \
             the dense rows here are rust:dense-*"
                .into(),
            StageSeconds::default(),
            None,
        ));
    }
    let mut colmap = ColmapRun::start(job);
    colmap.extract_features(&info, &p)?;
    if !info.gnss.is_empty() {
        colmap.write_priors(&info)?;
    }
    colmap.match_features(&info, &p)?;
    colmap.map()?;
    let (model_dir, model, sizes) = colmap.choose_model()?;
    let aligned = if info.gnss.is_empty() {
        None
    } else {
        colmap.align(&info, &p, &model_dir)?
    };
    let chosen = aligned.as_deref().unwrap_or(&model_dir);
    colmap.copy_model(chosen)?;
    if let Some(level) = p.dense {
        colmap.densify(&info, level, chosen)?;
    }
    let json = RunJson {
        georegistered: aligned.is_some(),
        images: info.images,
        registered: model.images.len(),
        points: model.points3d.len(),
        models: sizes,
        ..Default::default()
    };
    Ok((colmap.seconds, colmap.peak_memory_mib, json))
}

/// One job's COLMAP stages: its scratch database and model folders, and the seconds and peak
/// memory of the stages run so far (a failure reports them).
struct ColmapRun<'a> {
    job: &'a Job<'a>,
    seed: String,
    database: PathBuf,
    sparse: PathBuf,
    aligned: PathBuf,
    seconds: StageSeconds,
    peak_memory_mib: Option<f64>,
}

impl<'a> ColmapRun<'a> {
    /// Empties what an earlier run of the job left, so COLMAP never resumes from it.
    fn start(job: &'a Job<'a>) -> Self {
        let run = ColmapRun {
            job,
            seed: job.seed.to_string(),
            database: job.work.join("database.db"),
            sparse: job.work.join("sparse"),
            aligned: job.work.join("aligned"),
            seconds: StageSeconds::default(),
            peak_memory_mib: None,
        };
        for d in [&run.sparse, &run.aligned] {
            let _ = std::fs::remove_dir_all(d);
            let _ = std::fs::create_dir_all(d);
        }
        let _ = std::fs::remove_file(&run.database);
        run
    }

    /// `colmap ARGS` with path options, the job's seed, and no display needed.
    fn command(&self, args: &[&str], paths: &[(&str, &Path)]) -> Command {
        let mut c = Command::new("colmap");
        c.args(args);
        for (k, v) in paths {
            c.arg(k).arg(v);
        }
        c.args(["--random_seed", &self.seed])
            .env("QT_QPA_PLATFORM", "offscreen");
        c
    }

    /// Runs one stage under the job's deadline, its log in `NAME.log`, and books its time
    /// under the stage of [`StageSeconds`] it belongs to.
    fn stage(&mut self, name: &str, cmd: Command) -> Result<(), Failure> {
        let log = self.job.work.join(format!("{name}.log"));
        let o = process::run(cmd, &log, self.job.deadline);
        self.peak_memory_mib = max_opt(self.peak_memory_mib, o.peak_memory_mib);
        let seconds = &mut self.seconds;
        seconds.total += o.seconds;
        match name {
            "feature_extractor" => seconds.features += o.seconds,
            "priors" | "exhaustive_matcher" | "spatial_matcher" => seconds.matching += o.seconds,
            "mapper" => seconds.mapping += o.seconds,
            "image_undistorter" | "patch_match_stereo" | "stereo_fusion" => {
                seconds.dense += o.seconds
            }
            _ => seconds.adjustment += o.seconds,
        }
        if o.ok() {
            Ok(())
        } else {
            Err((
                failure_status(&o),
                o.describe(&format!("colmap {name}"), &log),
                self.seconds.clone(),
                self.peak_memory_mib,
            ))
        }
    }

    fn failed(&self, error: String) -> Failure {
        (
            Status::Failed,
            error,
            self.seconds.clone(),
            self.peak_memory_mib,
        )
    }

    /// SIFT with the manifest's camera model, one camera for all images.
    fn extract_features(&mut self, info: &DatasetInfo, p: &ExternalPreset) -> Result<(), Failure> {
        let size = max_image_size(info, p).to_string();
        let features = p.max_num_features.to_string();
        let first_octave = p.first_octave.to_string();
        let mut c = self.command(
            &["feature_extractor"],
            &[
                ("--database_path", &self.database),
                ("--image_path", &self.job.dataset.join("images")),
            ],
        );
        c.args(["--ImageReader.camera_model", &info.camera_model])
            .args(["--ImageReader.single_camera", "1"])
            .args(["--ImageReader.camera_params", &info.camera_params])
            .args(["--SiftExtraction.use_gpu", "0"])
            .args(["--SiftExtraction.max_image_size", &size])
            .args(["--SiftExtraction.max_num_features", &features])
            .args(["--SiftExtraction.first_octave", &first_octave]);
        self.stage("feature_extractor", c)
    }

    /// The GNSS priors into the database: COLMAP 3.8 reads position priors from its images
    /// table (the spatial matcher).
    fn write_priors(&mut self, info: &DatasetInfo) -> Result<(), Failure> {
        let priors = self.job.work.join("priors.csv");
        let text: String = info
            .gnss
            .iter()
            .map(|(n, x)| format!("{n},{},{},{}\n", x[0], x[1], x[2]))
            .collect();
        let _ = std::fs::write(&priors, text);
        let mut c = Command::new("python3");
        c.args([
            "-c",
            "import csv,sqlite3,sys\n\
             db=sqlite3.connect(sys.argv[1])\n\
             for n,x,y,z in csv.reader(open(sys.argv[2])):\n\
             \x20   db.execute('UPDATE images SET prior_tx=?, prior_ty=?, prior_tz=? WHERE name=?',(float(x),float(y),float(z),n))\n\
             db.commit()\n",
        ])
        .arg(&self.database)
        .arg(&priors);
        self.stage("priors", c)
    }

    /// The spatial matcher over the GNSS positions where the preset asks for it, else exhaustive.
    fn match_features(&mut self, info: &DatasetInfo, p: &ExternalPreset) -> Result<(), Failure> {
        let (name, c) = if use_spatial(info, p) {
            let neighbors = p.spatial_neighbors.to_string();
            let mut c = self.command(&["spatial_matcher"], &[("--database_path", &self.database)]);
            c.args(["--SiftMatching.use_gpu", "0"])
                .args(["--SpatialMatching.is_gps", "0"])
                .args(["--SpatialMatching.ignore_z", "0"])
                .args(["--SpatialMatching.max_num_neighbors", &neighbors])
                .args(["--SpatialMatching.max_distance", "1e9"]);
            ("spatial_matcher", c)
        } else {
            let mut c = self.command(
                &["exhaustive_matcher"],
                &[("--database_path", &self.database)],
            );
            c.args(["--SiftMatching.use_gpu", "0"]);
            ("exhaustive_matcher", c)
        };
        self.stage(name, c)
    }

    /// The incremental mapper, one model per connected component under `sparse/`.
    fn map(&mut self) -> Result<(), Failure> {
        let c = self.command(
            &["mapper"],
            &[
                ("--database_path", &self.database),
                ("--image_path", &self.job.dataset.join("images")),
                ("--output_path", &self.sparse),
            ],
        );
        self.stage("mapper", c)
    }

    /// The largest model is the one scored; the sizes of all of them go into run.json.
    fn choose_model(
        &self,
    ) -> Result<(PathBuf, geometry::colmap::Reconstruction, Vec<usize>), Failure> {
        largest_model(&self.sparse).ok_or_else(|| {
            self.failed(
                "colmap mapper made no model (too few verified matches or no initial pair)".into(),
            )
        })
    }

    /// Georegistration of `model_dir` to the GNSS priors: the aligned model's folder, or `None`
    /// where model_aligner found no alignment and wrote nothing.
    fn align(
        &mut self,
        info: &DatasetInfo,
        p: &ExternalPreset,
        model_dir: &Path,
    ) -> Result<Option<PathBuf>, Failure> {
        let refs = self.job.work.join("gnss_ref.txt");
        let text: String = info
            .gnss
            .iter()
            .map(|(n, x)| format!("{n} {} {} {}\n", x[0], x[1], x[2]))
            .collect();
        let _ = std::fs::write(&refs, text);
        let max_error = info
            .alignment_max_error_m(p.alignment_max_error_m)
            .to_string();
        let mut c = self.command(
            &["model_aligner"],
            &[
                ("--input_path", model_dir),
                ("--output_path", &self.aligned),
                ("--ref_images_path", &refs),
            ],
        );
        c.args(["--ref_is_gps", "0"])
            .args(["--alignment_type", "custom"])
            .args(["--robust_alignment", "1"])
            .args(["--robust_alignment_max_error", &max_error]);
        self.stage("model_aligner", c)?;
        let wrote =
            self.aligned.join("images.bin").exists() || self.aligned.join("images.txt").exists();
        Ok(wrote.then(|| self.aligned.clone()))
    }

    /// COLMAP's dense pipeline on `model_dir` at `level` (the undistorted images' longer side
    /// divided by the level's factor), the fused cloud into the reconstruction's `dense.ply`.
    fn densify(
        &mut self,
        info: &DatasetInfo,
        level: mvs::options::Level,
        model_dir: &Path,
    ) -> Result<(), Failure> {
        let workspace = self.job.work.join("dense");
        let _ = std::fs::remove_dir_all(&workspace);
        let size = (info.width.max(info.height) / level.downscale() as u64).max(1);
        let mut c = self.command(
            &["image_undistorter"],
            &[
                ("--image_path", &self.job.dataset.join("images")),
                ("--input_path", model_dir),
                ("--output_path", &workspace),
            ],
        );
        c.args(["--output_type", "COLMAP"])
            .args(["--max_image_size", &size.to_string()]);
        self.stage("image_undistorter", c)?;
        let mut c = self.command(&["patch_match_stereo"], &[("--workspace_path", &workspace)]);
        c.args(["--workspace_format", "COLMAP"])
            .args(["--PatchMatchStereo.geom_consistency", "true"]);
        self.stage("patch_match_stereo", c)?;
        let mut c = self.command(
            &["stereo_fusion"],
            &[
                ("--workspace_path", &workspace),
                ("--output_path", &self.job.out.join("dense.ply")),
            ],
        );
        c.args(["--workspace_format", "COLMAP"])
            .args(["--input_type", "geometric"]);
        self.stage("stereo_fusion", c)
    }

    /// The chosen model's files (binary or text) into the reconstruction folder.
    fn copy_model(&self, from: &Path) -> Result<(), Failure> {
        let copy = || -> std::io::Result<()> {
            std::fs::create_dir_all(self.job.out)?;
            for f in ["cameras", "images", "points3D"] {
                for ext in ["bin", "txt"] {
                    let src = from.join(format!("{f}.{ext}"));
                    if src.exists() {
                        std::fs::copy(&src, self.job.out.join(format!("{f}.{ext}")))?;
                    }
                }
            }
            Ok(())
        };
        copy().map_err(|e| {
            self.failed(format!(
                "cannot copy the model into {}: {e}",
                self.job.out.display()
            ))
        })
    }
}

fn run_pycolmap(spec: &MethodSpec, job: &Job) -> Result<Success, Failure> {
    let p = ExternalPreset::load("pycolmap", &spec.settings)
        .map_err(|e| (Status::Failed, e, StageSeconds::default(), None))?;
    let info = dataset_info(job.dataset)
        .map_err(|e| (Status::Failed, e, StageSeconds::default(), None))?;
    let (python, _) = pycolmap_python().ok_or((
        Status::Skipped,
        "pycolmap is not installed".to_string(),
        StageSeconds::default(),
        None,
    ))?;
    let script = job.work.join("pycolmap_adapter.py");
    let config = job.work.join("config.json");
    let model_out = job.work.join("model");
    let _ = std::fs::remove_dir_all(&model_out);
    let _ = std::fs::remove_dir_all(job.work.join("sparse"));
    let _ = std::fs::remove_file(job.work.join("database.db"));
    let _ = std::fs::remove_file(job.work.join("stages.json"));
    let cfg = serde_json::json!({
        "dataset": job.dataset,
        "work": job.work,
        "out": model_out,
        "seed": job.seed,
        "camera_model": info.camera_model,
        "camera_params": info.camera_params,
        "max_image_size": max_image_size(&info, &p),
        "max_num_features": p.max_num_features,
        "first_octave": p.first_octave,
        "matcher": if use_spatial(&info, &p) { "spatial" } else { "exhaustive" },
        "spatial_neighbors": p.spatial_neighbors,
        "mapper": p.mapper,
        "alignment_max_error_m": info.alignment_max_error_m(p.alignment_max_error_m),
        "prior_position_sigma_m": p.prior_position_sigma_m,
        // The priors as the dataset reader checked them, each with the accuracy its file
        // states (or null): the adapter parses no dataset file.
        "gnss": info.gnss.iter().zip(&info.gnss_sigma_m)
            .map(|((n, x), s)| serde_json::json!([n, x, s]))
            .collect::<Vec<_>>(),
    });
    let written = std::fs::write(&script, PYCOLMAP_ADAPTER).and_then(|_| {
        std::fs::write(
            &config,
            serde_json::to_string_pretty(&cfg).expect("config serialises"),
        )
    });
    if let Err(e) = written {
        return Err((
            Status::Failed,
            format!("cannot write into {}: {e}", job.work.display()),
            StageSeconds::default(),
            None,
        ));
    }
    let mut cmd = Command::new(python);
    cmd.arg(&script).arg(&config);
    let log = job.work.join("pycolmap.log");
    let o = process::run(cmd, &log, job.deadline);
    #[derive(Deserialize, Default)]
    #[serde(default)]
    struct Stages {
        seconds: BTreeMap<String, f64>,
        models: Vec<usize>,
        georegistered: bool,
        registered: usize,
        points: usize,
    }
    let stages: Stages = std::fs::read_to_string(job.work.join("stages.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    let get = |k: &str| stages.seconds.get(k).copied().unwrap_or(0.0);
    let seconds = StageSeconds {
        features: get("features"),
        matching: get("matching"),
        verification: 0.0,
        mapping: get("mapping"),
        adjustment: get("adjustment"),
        dense: 0.0,
        // The process's wall time: Python's start-up and imports are part of the method's cost.
        total: o.seconds,
    };
    if !o.ok() {
        return Err((
            failure_status(&o),
            o.describe("pycolmap adapter", &log),
            seconds,
            o.peak_memory_mib,
        ));
    }
    let copy = (|| -> std::io::Result<()> {
        std::fs::create_dir_all(job.out)?;
        for f in ["cameras.bin", "images.bin", "points3D.bin"] {
            std::fs::copy(model_out.join(f), job.out.join(f))?;
        }
        Ok(())
    })();
    if let Err(e) = copy {
        return Err((
            Status::Failed,
            format!("the pycolmap adapter wrote no model: {e}"),
            seconds,
            o.peak_memory_mib,
        ));
    }
    let json = RunJson {
        georegistered: stages.georegistered,
        images: info.images,
        registered: stages.registered,
        points: stages.points,
        models: stages.models,
        ..Default::default()
    };
    Ok((seconds, o.peak_memory_mib, json))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_unknown_ones_name_what_exists() {
        let s = MethodSpec::parse("colmap:fast").unwrap();
        assert_eq!(s.label(), "colmap:fast");
        assert_eq!(MethodSpec::parse("rust").unwrap().settings, "default");
        let e = MethodSpec::parse("meshroom:default").unwrap_err();
        assert!(e.contains("rust, colmap, pycolmap, openmvg-rs"), "{e}");
        let e = MethodSpec::parse("colmap:turbo").unwrap_err();
        assert!(e.contains("default") && e.contains("fast"), "{e}");
        let e = MethodSpec::parse("rust:turbo").unwrap_err();
        assert!(e.contains("accurate"), "{e}");
    }

    #[test]
    fn peers_extract_at_most_at_colmaps_default_size_after_halving() {
        let p = ExternalPreset::load("colmap", "default").unwrap();
        assert_eq!(extraction_side(5456, &p), 3200);
        assert_eq!(extraction_side(1364, &p), 1364);
        let low = ExternalPreset {
            downsample: 1,
            ..p.clone()
        };
        assert_eq!(extraction_side(5456, &low), 2728);
        let unbounded = ExternalPreset {
            max_image_size: 0,
            ..p
        };
        assert_eq!(extraction_side(5456, &unbounded), 5456);
    }

    #[test]
    fn every_external_preset_loads() {
        for m in ["colmap", "pycolmap"] {
            let names = ExternalPreset::names(m);
            assert!(!names.is_empty());
            for n in names {
                ExternalPreset::load(m, &n).unwrap();
            }
        }
    }
}
