//! The stage commands: `pfem init`, `detect`, `mesh`, `solve`, `project`.
//! Each checks its output path, reads its input, does nothing when the output
//! is already what it would write ([`skip`]), and otherwise runs its stage of
//! [`crate::pipeline`] and writes the result ([`finish`]).

use std::path::{Path, PathBuf};

use serde_json::{json, Value};

use crate::error::{Error, Result};
use crate::pipeline;
use crate::pipeline::{Loaded, Stage};
use crate::scene::{AlphaMethod, HMinMode};
use crate::state::provenance;
use crate::state::{State, StateError};

/// Output options shared by the stage commands.
#[derive(clap::Args, Debug)]
pub struct Out {
    /// Output state file (written atomically; untouched on failure).
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Print the stage report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Recompute even when the output is up to date (same input, options, program).
    #[arg(long)]
    pub force: bool,
}

/// Prefix an input error with the file it is about.
fn in_file(p: &Path, e: Error) -> Error {
    match e {
        Error::Input(m) => Error::Input(format!("{}: {m}", p.display())),
        Error::Numerical(m) => Error::Numerical(format!("{}: {m}", p.display())),
        other => other,
    }
}

/// Check the output path before any work: its folder must exist, be a
/// folder and be writable, and the path must not be a folder. Each failure
/// is "the output could not be written" (exit 4, [`crate::error`]), naming
/// the path.
pub(super) fn check_output(out: &Path) -> Result<()> {
    let cannot = |what: String| {
        Err(Error::State(StateError::Io {
            file: out.into(),
            what: format!("cannot be written: {what}"),
        }))
    };
    let dir = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !dir.exists() {
        return cannot(format!("folder {} does not exist", dir.display()));
    }
    if !dir.is_dir() {
        return cannot(format!("{} is not a folder", dir.display()));
    }
    if out.is_dir() {
        return cannot("is a folder, expected a file path".into());
    }
    if let Err(e) = writable(dir) {
        return cannot(format!("folder {} is not writable ({e})", dir.display()));
    }
    Ok(())
}

/// Whether this process may create files in `dir` (`access(2)` with
/// `W_OK | X_OK`: the permission bits for the effective user, and a
/// read-only file system for root too).
#[cfg(unix)]
fn writable(dir: &Path) -> std::io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes()).map_err(std::io::Error::other)?;
    // SAFETY: `c` is a valid NUL-terminated string for the duration of the call.
    if unsafe { libc::access(c.as_ptr(), libc::W_OK | libc::X_OK) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(not(unix))]
fn writable(_dir: &Path) -> std::io::Result<()> {
    Ok(())
}

/// `true` (after saying so) when `out` is already what this stage would write.
fn skip(out: &Out, stage: &str, input_hash: &str, options: &Value) -> bool {
    if out.force || !out.output.is_file() {
        return false;
    }
    let Ok(st) = State::read(&out.output) else { return false };
    if !provenance::up_to_date(&st, stage, input_hash, options) {
        return false;
    }
    let step = st.attr_i64("/", "step").unwrap_or(0);
    eprintln!(
        "{stage} step {step}: {} is up to date (same input, options and program): skipped",
        out.output.display()
    );
    if out.json {
        let v = json!({"stage": stage, "step": step, "skipped": true, "output": out.output.display().to_string(), "data_hash": st.attr_str("/provenance", "data_hash")});
        println!("{}", serde_json::to_string_pretty(&v).unwrap());
    }
    true
}

/// The stage summary as the `key value` items of the one-line report.
fn summary_items(summary: &Value) -> Vec<String> {
    summary
        .as_object()
        .map(|m| {
            m.iter()
                // init's warnings have a line each (`pfem: warning: ...`).
                .filter(|(k, _)| k.as_str() != "warnings")
                .filter_map(|(k, v)| match v {
                    Value::Number(n) if n.is_f64() => Some(format!("{k} {:.6}", n.as_f64().unwrap())),
                    Value::String(s) => Some(format!("{k} {s}")),
                    Value::Array(a) if a.is_empty() => None,
                    Value::Array(a) if a.iter().all(|x| x.is_string()) => Some(format!(
                        "{k}: {}",
                        a.iter().filter_map(|x| x.as_str()).collect::<Vec<_>>().join("; ")
                    )),
                    other => Some(format!("{k} {other}")),
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Stamp provenance, write atomically, report on stderr (and stdout with --json).
pub fn finish(
    mut st: State,
    rep: &pipeline::Report,
    input_hash: String,
    options: Value,
    out: &Out,
    compression: bool,
) -> Result<()> {
    let cl = provenance::command_line();
    provenance::stamp(
        &mut st,
        provenance::Record {
            stage: rep.stage.as_str(),
            step: rep.step,
            command_line: &cl,
            parameters: rep.parameters.clone(),
            input_hash,
            options: Some(options),
        },
    );
    st.write_as(&out.output, compression)?;
    let mut v = serde_json::to_value(rep).unwrap();
    eprintln!(
        "{} step {}: {} -> {}",
        rep.stage,
        rep.step,
        summary_items(&v["summary"]).join(", "),
        out.output.display()
    );
    if out.json {
        v["output"] = json!(out.output.display().to_string());
        v["data_hash"] = json!(st.attr_str("/provenance", "data_hash"));
        println!("{}", serde_json::to_string_pretty(&v).unwrap());
    }
    Ok(())
}

/// One stage command: check the output path, read the input, skip when the
/// output is up to date, otherwise load it (validate, parse its scene), run
/// `stage` and write its result.
pub(super) fn stage_command(
    input: &Path,
    out: &Out,
    name: Stage,
    options: Value,
    stage: impl FnOnce(Loaded) -> Result<(Loaded, pipeline::Report)>,
) -> Result<u8> {
    check_output(&out.output)?;
    let (st, h) = read_input(input)?;
    if skip(out, name.as_str(), &h, &options) {
        return Ok(0);
    }
    let (o, rep) = Loaded::new_hashed(st, &h)
        .and_then(stage)
        .map_err(|e| in_file(input, e))?;
    let deflate = o.compression();
    finish(o.state, &rep, h, options, out, deflate)?;
    Ok(0)
}

fn read_input(p: &Path) -> Result<(State, String)> {
    let st = State::read(p)?;
    let h = st.data_hash();
    Ok((st, h))
}

/// `pfem init`; its input hash is that of the scene file's bytes.
pub(super) fn init(scene: &Path, out: &Out, set: &[String]) -> Result<u8> {
    check_output(&out.output)?;
    let options = json!({"set": set});
    if let Ok(bytes) = pipeline::init::read_scene(scene) {
        if skip(
            out,
            "init",
            &crate::state::hex(&<sha2::Sha256 as sha2::Digest>::digest(&bytes)[..]),
            &options,
        ) {
            return Ok(0);
        }
    }
    let (st, rep, h) = pipeline::init(scene, set)?;
    let deflate = pipeline::loaded::scene_of(&st).is_ok_and(|s| s.output.compression);
    finish(st, &rep, h, options, out, deflate)?;
    Ok(0)
}

/// `pfem detect`; the options are recorded as given (`None` = the scene's).
pub(super) fn detect(
    input: &Path,
    out: &Out,
    alpha: Option<f64>,
    h_min: Option<HMinMode>,
    method: Option<AlphaMethod>,
) -> Result<u8> {
    let options =
        json!({"alpha": alpha, "h_min": h_min.map(|m| format!("{m:?}")), "method": method.map(|m| format!("{m:?}"))});
    let opts = pipeline::DetectOptions { alpha, h_min, method };
    stage_command(input, out, Stage::Detect, options, |l| {
        pipeline::detect::run(&l, &opts, &mut pipeline::GeomCache::one_shot())
    })
}

/// `pfem solve`; the options are recorded as given (`None` = the scene's).
pub(super) fn solve(input: &Path, out: &Out, opts: pipeline::SolveOptions) -> Result<u8> {
    let options = json!({"tol": opts.tol, "max_iter": opts.max_iter, "max_cuts": opts.max_cuts});
    stage_command(input, out, Stage::Solve, options, |l| {
        pipeline::solve::run(l, &opts, &mut crate::mechanics::newton::Reuse::default())
    })
}
