//! `bench reconstruct DATASET --method M [--settings S] [--seed N] --out DIR [--force]
//! [--no-verify]`: one method on one dataset. The dataset's inputs are checked against its
//! manifest first; the reconstruction is written into a temporary folder beside `DIR` and
//! renamed to it at the end, so `DIR` holds exactly one model and never half of one.

use crate::run::job::MethodSpec;
use crate::run::job::Status;
use crate::run::methods;
use dataset::run_json::RunJson;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Options of `bench reconstruct`.
#[derive(Debug, Clone)]
pub struct ReconstructArgs {
    pub dataset: PathBuf,
    pub method: String,
    pub settings: String,
    /// A dense preset's sparse model, made before (the runner's job cache shares it).
    pub sparse: Option<PathBuf>,
    pub seed: u64,
    pub out: PathBuf,
    pub time_limit_s: f64,
    /// Replace an existing `out`.
    pub force: bool,
    /// Skip the manifest's sha256 check (for a dataset edited on purpose).
    pub no_verify: bool,
}

fn fail(e: impl std::fmt::Display) -> ExitCode {
    eprintln!("bench reconstruct: {e}");
    ExitCode::from(2)
}

/// `out` is not the dataset, not inside it and not a dataset itself; it exists only with
/// `force`. Returns the temporary folder to write into (created: its parent is writable).
pub fn prepare_out(dataset: &Path, out: &Path, force: bool) -> Result<PathBuf, String> {
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let (ds, o) = (abs(dataset), abs(out));
    let ds = ds.canonicalize().unwrap_or(ds);
    let parent = o.parent().map(Path::to_path_buf).unwrap_or_default();
    let o_real = parent
        .canonicalize()
        .unwrap_or(parent.clone())
        .join(o.file_name().unwrap_or_default());
    if o_real.starts_with(&ds) {
        return Err(format!(
            "--out {} is inside the dataset {}: a dataset is never written into; give a folder outside it",
            out.display(),
            dataset.display()
        ));
    }
    if out.join("manifest.json").exists() {
        return Err(format!(
            "--out {} is a dataset (it has a manifest.json); give a new folder for the reconstruction",
            out.display()
        ));
    }
    if out.exists() && !force {
        return Err(format!(
            "--out {} exists; pass --force to replace it, or give a new folder",
            out.display()
        ));
    }
    std::fs::create_dir_all(&parent)
        .map_err(|e| format!("cannot create {}: {e}", parent.display()))?;
    let name = o
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let partial = parent.join(format!(".{name}.partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&partial);
    std::fs::create_dir(&partial).map_err(|e| {
        format!(
            "cannot write the reconstruction beside {}: {e} (is the folder writable?)",
            out.display()
        )
    })?;
    Ok(partial)
}

/// Moves the finished `partial` folder to `out` (replacing it when it exists: `--force`).
fn finish_out(partial: &Path, out: &Path) -> Result<(), String> {
    if out.exists() {
        std::fs::remove_dir_all(out)
            .map_err(|e| format!("cannot replace {}: {e}", out.display()))?;
    }
    std::fs::rename(partial, out)
        .map_err(|e| format!("cannot move the reconstruction to {}: {e}", out.display()))
}

/// The method and preset, from `--method M --settings P` or `--method M:P` (the form
/// `bench run --methods` takes), and the arguments with them split out.
fn method_and_settings(a: &ReconstructArgs) -> Result<(MethodSpec, ReconstructArgs), String> {
    let text = match a.method.split_once(':') {
        None => format!("{}:{}", a.method, a.settings),
        Some(_) if a.settings == "default" => a.method.clone(),
        Some((m, p)) => {
            return Err(format!(
                "--method {} names preset `{p}` and --settings `{}` another; give one: --method {m} --settings PRESET, or --method {m}:PRESET",
                a.method, a.settings
            ));
        }
    };
    let spec = MethodSpec::parse(&text)?;
    let a = ReconstructArgs {
        method: spec.method.clone(),
        settings: spec.settings.clone(),
        ..a.clone()
    };
    Ok((spec, a))
}

pub fn reconstruct(args: &ReconstructArgs) -> ExitCode {
    let (spec, a) = match method_and_settings(args) {
        Ok(x) => x,
        Err(e) => return fail(e),
    };
    let a = &a;
    if !a.dataset.is_dir() {
        return fail(format!(
            "{}: not a dataset folder (there is no such folder); give a folder with images/ and optionally priors/ and gcp/",
            a.dataset.display()
        ));
    }
    if !a.no_verify
        && let Err(e) = dataset::manifest::check(&a.dataset, dataset::manifest::Scope::Inputs)
    {
        return fail(e);
    }
    // Bad inputs are refused before anything is written (every method reads the same ones).
    let inputs = match dataset::Inputs::read(&a.dataset) {
        Ok(i) => i,
        Err(e) => return fail(e),
    };
    if let Some(dir) = &a.sparse
        && let Err(e) = check_sparse(a, dir)
    {
        return fail(e);
    }
    let partial = match prepare_out(&a.dataset, &a.out, a.force) {
        Ok(p) => p,
        Err(e) => return fail(e),
    };
    let code = if a.method == "rust" {
        reconstruct_rust(a, inputs, &partial)
    } else if a.method == methods::REFERENCE {
        reconstruct_truth(a, &inputs, &partial)
    } else {
        reconstruct_external(a, &spec, &partial)
    };
    match finish_out(&partial, &a.out) {
        Ok(()) => code,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&partial);
            fail(e)
        }
    }
}

fn reconstruct_rust(a: &ReconstructArgs, inputs: dataset::Inputs, out: &Path) -> ExitCode {
    let dense = match mvs::presets::find(&a.settings) {
        Ok(d) => d,
        Err(e) => return fail(e),
    };
    let sparse_preset = dense
        .as_ref()
        .map_or(a.settings.as_str(), |d| d.sparse.as_str());
    let mut s = match sfm::pipeline::Settings::preset(sparse_preset) {
        Ok(s) => s,
        Err(e) => return fail(e),
    };
    s.seed = a.seed;
    let r = match &a.sparse {
        Some(dir) => match copy_sparse(dir, out) {
            Ok(r) => r,
            Err(e) => return fail(e),
        },
        None => sfm::pipeline::run_on(Ok(inputs), out, &s).summary,
    };
    // The preset's name is the runner's word for it; the pipeline knows only its values.
    if let Ok(mut json) = RunJson::read(out) {
        json.settings_name = a.settings.clone();
        let _ = json.write(out);
    }
    if let Some(d) = &dense
        && r.status == "ok"
    {
        return densify(a, d, out, &r);
    }
    let t = &r.seconds;
    let line = format!(
        "{}: {}/{} images registered, {} points, {:.1} s (features {:.1}, matching {:.1}, verification {:.1}, mapping {:.1}, adjustment {:.1}){}",
        r.status,
        r.registered,
        r.images,
        r.points,
        t.total,
        t.features,
        t.matching,
        t.verification,
        t.mapping,
        t.adjustment,
        r.error.as_ref().map_or(String::new(), |e| format!(": {e}"))
    );
    if r.status == "ok" {
        println!("{line}");
        ExitCode::SUCCESS
    } else {
        eprintln!("bench reconstruct: {line}");
        ExitCode::from(1)
    }
}

/// The `truth` reference row (`crate::ceiling`).
fn reconstruct_truth(a: &ReconstructArgs, inputs: &dataset::Inputs, out: &Path) -> ExitCode {
    let r = crate::ceiling::run(&a.dataset, inputs, out, &a.settings, a.seed);
    let line = format!(
        "{}: truth ceiling, {}/{} images, {} points, {:.1} s{}",
        r.status,
        r.registered,
        r.images,
        r.points,
        r.seconds.total,
        r.error.as_ref().map_or(String::new(), |e| format!(": {e}"))
    );
    if r.status == "ok" {
        println!("{line}");
        ExitCode::SUCCESS
    } else {
        eprintln!("bench reconstruct: {line}");
        ExitCode::from(1)
    }
}

/// `--sparse DIR` is for a dense preset of `rust` and names a finished reconstruction
/// folder: checked before anything is written.
fn check_sparse(a: &ReconstructArgs, dir: &Path) -> Result<(), String> {
    let dense = mvs::presets::find(&a.settings)?;
    if a.method != "rust" || dense.is_none() {
        return Err(format!(
            "--sparse is for the dense presets of rust ({}); `{}:{}` makes its own sparse model",
            mvs::presets::names().join(", "),
            a.method,
            a.settings
        ));
    }
    let json = RunJson::read(dir).map_err(|e| {
        format!("--sparse {}: {e}; give a reconstruction folder made by bench reconstruct (a COLMAP model and its run.json)", dir.display())
    })?;
    if json.status != "ok" {
        return Err(format!(
            "--sparse {}: its run.json says `{}`; give a finished reconstruction",
            dir.display(),
            json.status
        ));
    }
    geometry::Reconstruction::read(dir)
        .map(|_| ())
        .map_err(|e| format!("--sparse {}: {e}", dir.display()))
}

/// The sparse model of `dir` (COLMAP model and run.json) into `out`, and its summary.
fn copy_sparse(dir: &Path, out: &Path) -> Result<RunJson, String> {
    let json = RunJson::read(dir)?;
    if json.status != "ok" {
        return Err(format!(
            "--sparse {}: its run.json says `{}`; give a finished reconstruction",
            dir.display(),
            json.status
        ));
    }
    let model = geometry::Reconstruction::read(dir).map_err(|e| e.to_string())?;
    model
        .write(out, geometry::colmap::ModelFormat::Binary)
        .map_err(|e| format!("cannot write the model into {}: {e}", out.display()))?;
    json.write(out)
        .map_err(|e| format!("cannot write {}/run.json: {e}", out.display()))?;
    Ok(json)
}

/// Dense stereo on the model in `out`: `dense.ply` beside it, run.json's `seconds.dense` and
/// its `dense` report.
fn densify(
    a: &ReconstructArgs,
    preset: &mvs::presets::DensePreset,
    out: &Path,
    sparse: &RunJson,
) -> ExitCode {
    let model = match geometry::Reconstruction::read(out) {
        Ok(m) => m,
        Err(e) => return fail(e),
    };
    // The depth maps beside the reconstruction, not in it, and removed after fusion.
    let work = out.with_extension("stereo");
    let options = preset.options(a.seed);
    let result = mvs::run(&a.dataset, &model, &out.join("dense.ply"), &work, &options);
    let _ = std::fs::remove_dir_all(&work);
    let mut json = sparse.clone();
    json.settings_name = a.settings.clone();
    let code = match &result {
        Ok(report) => {
            json.seconds.dense = report.total_s;
            json.peak_memory_mib = sfm::pipeline::peak_memory_mib();
            json.seconds.total += report.total_s;
            json.details.insert(
                "dense".into(),
                serde_json::to_value(report).expect("report serialises"),
            );
            println!(
                "ok: {} dense points at level {} (1/{} per side) in {:.1} s (images {:.1}, photometric {:.1}, geometric {:.1}, depth filter {:.1}, fusion {:.1}); {:.1} s with the sparse model",
                report.points,
                report.level,
                report.downscale,
                report.total_s,
                report.images_s,
                report.photometric_s,
                report.geometric_s,
                report.depth_filter_s,
                report.fusion_s,
                json.seconds.total
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            json.status = "failed".into();
            json.error = Some(format!("dense stereo: {e}"));
            eprintln!("bench reconstruct: dense stereo: {e}");
            ExitCode::from(1)
        }
    };
    if let Err(e) = json.write(out) {
        return fail(format!("cannot write {}/run.json: {e}", out.display()));
    }
    code
}

fn reconstruct_external(a: &ReconstructArgs, spec: &MethodSpec, out: &Path) -> ExitCode {
    let work = a.out.with_extension("work");
    let r = methods::reconstruct(
        spec,
        &methods::Job {
            dataset: &a.dataset,
            out,
            work: &work,
            seed: a.seed,
            deadline: Instant::now() + Duration::from_secs_f64(a.time_limit_s),
            sparse: None,
        },
    );
    let s = &r.seconds;
    let line = format!(
        "{}: {:.1} s (features {:.1}, matching {:.1}, mapping {:.1}, adjustment {:.1}), peak memory {} MiB{}; logs in {}",
        r.status.name(),
        s.total,
        s.features,
        s.matching,
        s.mapping,
        s.adjustment,
        r.peak_memory_mib.map_or("-".into(), |m| format!("{m:.0}")),
        r.error.as_ref().map_or(String::new(), |e| format!(": {e}")),
        work.display()
    );
    if r.status == Status::Ok {
        println!("{line}");
    } else {
        eprintln!("bench reconstruct: {line}");
    }
    match r.status {
        Status::Ok => ExitCode::SUCCESS,
        Status::Skipped => ExitCode::from(2),
        _ => ExitCode::from(1),
    }
}
