//! `pfem run` and `pfem resume`: the whole load-step loop (paper Fig. 1) in
//! one process, writing one complete state per finished step.
//!
//! Run folder layout:
//! - `step-0000.h5`: the output of `init`;
//! - `step-NNNN.h5`: the output of `project` of load step `NNNN`, written
//!   atomically after the step finished; the next step starts from it (in
//!   memory: the file is written on a second thread while the next step
//!   computes, see `StepWriter`; that thread also computes the file's data
//!   hash, before it writes, and hands it to the next step's detect record;
//!   a failed write stops the run, exit 4);
//! - `stages/step-NNNN-{detect,mesh,solve}.h5`: intermediate states, only with
//!   `--keep-stages`;
//! - `summary.jsonl`: one JSON line per finished step (counts, wall times
//!   per stage, what was reused or skipped, and the step's results row
//!   under `results`, [`results`]; not part of any state). The line on
//!   stderr (`progress_line`) says the step, load factor, main reaction,
//!   first separation and time left; the internals only with `--verbose`.
//!
//! - `stopped.json`, `.lock`: see [`run_dir`].
//!
//! `pfem run` and `pfem resume` hold the folder's lock ([`RunLock`]) for the
//! whole run: a second one is refused (exit 2, naming the holder).
//!
//! Resuming reads the last `step-NNNN.h5` that is a step of the run (valid,
//! the output of `project` with `/@step = NNNN`, the scene of `step-0000.h5`
//! up to the keys `--set` may change, computed from `step-(NNNN-1).h5`; see
//! [`run_dir`]) and goes on from it; a file that is not is
//! named in a warning and an earlier one tried. Because a state read back
//! from its file equals the state that was written, the final state is
//! bit-identical to that of an uninterrupted run. `pfem resume --set KEY=VALUE`
//! changes the keys of [`RESUME_KEYS`] from the next step on: the step files
//! after it hold the changed scene, and the detect record of the first
//! resumed step lists the overrides (`resume_set` in its parameters).
//!
//! The run stops cleanly, keeping every finished step, when the body has come
//! apart so that no mesh piece connects a set with prescribed motion to a
//! fixed set (docs/method.md §3; see [`connects_loads`](super::loaded::connects_loads));
//! it then writes `stopped.json` (removed by a resume once its first step is
//! on disk). It stops at step 0 when nothing loads the body (no prescribed
//! motion, no tool, no body force).

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::Value;

use super::detect::{self, GeomCache};
use super::loaded::{connects_of, set_scene, Loaded};
use super::report::{Report, Seconds, StepLine, Summary};
use super::results;
use super::run_dir::{RunLock, Stopped};
use super::{init::init, mesh, project, run_dir, solve};
use crate::error::{Error, Result};
use crate::scene::{BcAction, Scene, SolverSpec};
use crate::state::layout::Stage;
use crate::state::provenance;
use crate::state::State;

/// Options of a run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Keep the detect/mesh/solve outputs of every step under `stages/`.
    pub keep_stages: bool,
    /// Stop after this load step (default: the scene's `steps.count`).
    pub until: Option<u32>,
    /// No one-line summary per step on stderr, and no progress bar (which is
    /// drawn only on a terminal).
    pub quiet: bool,
    /// The per-step line with the internals too: counts, Newton iterations,
    /// max lambda_C, stage times, and what was reused or skipped (always in
    /// `summary.jsonl`).
    pub verbose: bool,
}

/// How a run ended.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RunOutcome {
    pub last_step: u32,
    pub steps_total: u32,
    pub resumed_from: Option<u32>,
    /// Why the run stopped before `steps_total`, if it did.
    pub stopped: Option<String>,
    pub final_state: PathBuf,
}

/// The run-folder names, also under their old paths.
pub use super::run_dir::{step_files, step_path, RESUME_KEYS};

/// The provenance record of a stage's output.
fn record<'a>(rep: &'a Report, input_hash: String, cl: &'a str) -> provenance::Record<'a> {
    provenance::Record {
        stage: rep.stage.as_str(),
        step: rep.step,
        command_line: cl,
        parameters: rep.parameters.clone(),
        input_hash,
        options: None,
    }
}

/// Stamp the provenance of a stage's output in place, with its data hash.
fn stamp(st: &mut State, rep: &Report, input_hash: String, cl: &str) {
    provenance::stamp(st, record(rep, input_hash, cl));
}

/// The data hash a stage's output was stamped with: the next stage's input hash.
fn hash_of(st: &State) -> String {
    st.attr_str("/provenance", "data_hash").unwrap_or("").to_string()
}

/// Writes the step files on a second thread while the next step computes
/// (a step of the punched strip at 100,316 particles: 0.3-0.4 s, 90 MB; with
/// `[output] compression` 2.1-2.3 s, 54 MB; the solve of the next
/// step does not need the file). At most one write is in flight; its summary
/// line is appended and printed when its file is in place, so lines keep
/// their order and every step a line reports is on disk.
struct StepWriter {
    pending: Option<(u32, std::thread::JoinHandle<Result<()>>)>,
    /// The newest step whose file is complete.
    last: u32,
}

impl StepWriter {
    /// Wait for the write in flight; returns the newest complete step.
    fn wait(&mut self) -> Result<u32> {
        if let Some((k, h)) = self.pending.take() {
            h.join().map_err(|_| {
                Error::State(crate::state::StateError::Io {
                    file: PathBuf::from(run_dir::step_name(k)),
                    what: "the writer thread panicked".into(),
                })
            })??;
            self.last = k;
        }
        Ok(self.last)
    }
}

/// Stamp an intermediate state (detect, mesh, solve): with its data hash and
/// written when stages are kept, otherwise without the hash
/// ([`provenance::stamp_in_memory`]: the state goes on to the next stage in
/// memory; only the step file is hashed, which is what resume and the run's
/// chain read).
fn stage_out(out: &mut Loaded, rep: &Report, input_hash: String, keep: Option<PathBuf>, cl: &str) -> Result<()> {
    match keep {
        Some(p) => {
            stamp(&mut out.state, rep, input_hash, cl);
            Ok(out.state.write_as(&p, out.compression())?)
        }
        None => {
            provenance::stamp_in_memory(&mut out.state, record(rep, input_hash, cl));
            Ok(())
        }
    }
}

/// What the progress line of a step says besides its reports.
struct Progress {
    /// The step's results row ([`results::row`]) and the table's columns.
    row: Option<results::Row>,
    columns: std::sync::Arc<Vec<String>>,
    /// The first separation of the run, when it happened at this step.
    first_separation: Option<String>,
    /// Estimated seconds left: the mean wall time of the steps of this
    /// process so far times the steps still to run.
    left: f64,
    /// Steps still to run in this process (0: the run is done).
    steps_left: u32,
    verbose: bool,
}

/// `83 s`, `4 min 05 s`, `2 h 07 min`.
fn duration(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..=99 => format!("{s} s"),
        100..=5999 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600) / 60),
    }
}

/// `(x, y)` to 6 significant digits.
fn pair(v: [f64; 2]) -> String {
    let c = |x: f64| results::Cell::Float(x).to_human();
    format!("({}, {})", c(v[0]), c(v[1]))
}

/// The progress line of a finished step: step, load factor, the main
/// reaction ([`results::Row::main_reaction`]: the first named `[[bc]]`
/// entry, else the first that prescribes motion), the tool force (scenes
/// with a `[tool]`), the first separation when it happens, and the time
/// left (`done` at the last step this process runs). E.g. `step    3/40  t 0.075  top R (0, 1615.09) N/mm  about 1 min 23 s left`.
fn progress_line(step: u32, total: u32, p: &Progress) -> String {
    let mut parts = vec![format!("step {step:>4}/{total}")];
    if let Some(r) = &p.row {
        parts.push(format!("t {}", results::Cell::Float(r.load_factor).to_human()));
        if let Some((label, rf)) = r.main_reaction() {
            parts.push(format!("{label} R {} N/mm", pair(rf)));
        }
        if let Some(f) = r.tool_force {
            parts.push(format!("tool F {} N/mm", pair(f)));
        }
    }
    if let Some(f) = &p.first_separation {
        parts.push(format!("first separation: {f}"));
    }
    parts.push(if p.steps_left == 0 {
        "done".to_string()
    } else {
        format!("about {} left", duration(p.left))
    });
    parts.join("  ")
}

/// The first separation in words, from the step's detection: how many
/// segments were lost, the one with the largest `h/H` (ids) and `2 alpha`.
/// `None` when the step lost none.
fn separation_note(st: &State) -> Option<String> {
    use crate::state::layout::boundary;
    let ids = st.field(boundary::LOST, 0).ok()?;
    let stretch = st.field(boundary::LOST_STRETCH, 0).unwrap_or_default();
    let n = ids.len() / 2;
    if n == 0 {
        return None;
    }
    let (k, h) = stretch
        .iter()
        .copied()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((0, f64::NAN));
    let alpha = st.attr_f64(boundary::GROUP, "alpha").unwrap_or(f64::NAN);
    Some(format!(
        "{n} segment(s) lost, largest h/H {} (ids {}-{}; critical 2 alpha = {}); `pfem separation` tells why",
        results::Cell::Float(h).to_human(),
        ids.get(2 * k).copied().unwrap_or(-1),
        ids.get(2 * k + 1).copied().unwrap_or(-1),
        results::Cell::Float(2.0 * alpha).to_human()
    ))
}

/// Whether a step up to `from` already lost a segment, by the lines of
/// `summary.jsonl` (a resume must not report a later loss as the first).
fn separated_before(dir: &Path, from: u32) -> bool {
    let text = std::fs::read_to_string(run_dir::summary_path(dir)).unwrap_or_default();
    text.lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .any(|v| v["step"].as_u64().is_some_and(|k| k <= from as u64) && v["lost"].as_u64().is_some_and(|n| n > 0))
}

/// The line of a finished step on stderr ([`progress_line`], and with
/// `verbose` the internals), and its `summary.jsonl` line.
fn fmt_summary(step: u32, total: u32, reps: &[Report; 4], seconds: Seconds, p: &Progress) -> (String, StepLine) {
    let (Summary::Detect(d), Summary::Mesh(m), Summary::Solve(s)) =
        (&reps[0].summary, &reps[1].summary, &reps[2].summary)
    else {
        unreachable!("the reports of detect, mesh and solve, in this order")
    };
    let v = StepLine::of_step(
        step,
        d,
        m,
        s,
        seconds,
        [
            (Stage::Detect, &d.reused, &d.skipped),
            (Stage::Mesh, &m.reused, &m.skipped),
            (Stage::Solve, &s.reused, &s.skipped),
        ],
        p.row.as_ref().map(|r| r.to_json(&p.columns)),
    );
    let list = |items: &[String]| {
        if items.is_empty() {
            "nothing".to_string()
        } else {
            items.join(", ")
        }
    };
    let mut line = progress_line(step, total, p);
    if p.verbose {
        line = format!(
            "{line}\n           {} particles, {} triangles, {} segments ({} lost), {} Newton it., max lambda_C {:.4} (crit. {:.4}); s: detect {:.3} mesh {:.3} solve {:.3} project {:.3} write {:.3}",
            v.particles, v.triangles, v.segments, v.lost, s.iterations, v.max_lambda_c, v.critical_lambda_c,
            seconds.detect, seconds.mesh, seconds.solve, seconds.project, seconds.write
        );
    }
    let line = match &v.roundoff {
        Some(r) => format!(
            "{line}\n           converged at round-off in {} sub-increment(s): residual {:.2e} ({:.2} of its round-off floor {:.2e}), above the tolerance {:.2e}",
            r.sub_increments,
            r.residual,
            r.residual / r.floor,
            r.floor,
            r.tolerance
        ),
        None => line,
    };
    let line = if p.verbose {
        format!(
            "{line}\n           reused: {}; skipped: {}",
            list(v.reused.as_deref().unwrap_or_default()),
            list(v.skipped.as_deref().unwrap_or_default())
        )
    } else {
        line
    };
    (line, v)
}

/// What `summary.jsonl` must hold before a resume from step `last`: its
/// lines of steps `1..=last` (each step once, the first line kept as it is,
/// byte for byte), and a line recovered from the step file (without wall
/// times) for a step whose file was written but whose line was not (a kill
/// in between). A step whose file is missing (pruned) or not valid gets no
/// line. `None` when the file already holds exactly that: it is then left
/// alone (same inode); otherwise the new text, written when the resume
/// finishes its first step (a resume that fails before changes nothing).
fn repair_summary(dir: &Path, last: u32) -> Option<String> {
    let old = std::fs::read_to_string(run_dir::summary_path(dir)).unwrap_or_default();
    let mut by_step: std::collections::BTreeMap<u32, String> = std::collections::BTreeMap::new();
    for line in old.lines() {
        if let Ok(v) = serde_json::from_str::<Value>(line) {
            if let Some(k) = v["step"].as_u64().filter(|&k| k >= 1 && k <= last as u64) {
                by_step.entry(k as u32).or_insert_with(|| line.to_string());
            }
        }
    }
    for k in 1..=last {
        if by_step.contains_key(&k) {
            continue;
        }
        let p = step_path(dir, k);
        if !p.is_file() {
            continue;
        }
        match run_dir::load(&p) {
            Ok(l) => {
                by_step.insert(
                    k,
                    StepLine::recovered(k, &l.state, l.scene().ok()).to_json().to_string(),
                );
            }
            Err(e) => eprintln!("pfem: warning: {e}; summary.jsonl gets no line for step {k}"),
        }
    }
    let text: String = by_step.values().map(|v| format!("{v}\n")).collect();
    (text != old).then_some(text)
}

fn append_summary(dir: &Path, v: &Value) {
    use std::io::Write;
    if let Ok(mut f) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(run_dir::summary_path(dir))
    {
        let _ = writeln!(f, "{v}");
    }
}

/// Why `dir` cannot take a new run: it holds step files, or a
/// `summary.jsonl` that a new run would have to delete.
fn fresh_folder(dir: &Path) -> Result<()> {
    if !dir.exists() {
        return Ok(());
    }
    if !step_files(dir).is_empty() {
        return Err(Error::Input(format!(
            "{}: already holds a run (step files found); use `pfem resume {}` or choose another folder",
            dir.display(),
            dir.display()
        )));
    }
    let summary = run_dir::summary_path(dir);
    if std::fs::symlink_metadata(&summary).is_ok() {
        return Err(Error::Input(format!(
            "{}: exists (the summary of an earlier run?); remove it or choose another folder",
            summary.display()
        )));
    }
    Ok(())
}

/// What nothing loads: no `[[bc]]` prescribes motion (a `displace` with a
/// non-zero component, an `affine` map other than the identity), there is
/// no `[tool]` and no body force. The message when so.
fn nothing_loads(s: &Scene) -> Option<String> {
    // An initial velocity moves a dynamic body (docs/method.md §13).
    if s.tool.is_some() || s.loads.body_force != [0.0, 0.0] || s.loads.initial_velocity != [0.0, 0.0] {
        return None;
    }
    let moves = s.bc.iter().any(|bc| match bc.action() {
        BcAction::Fix(_) => false,
        BcAction::Displace { ux, uy } => ux.unwrap_or(0.0) != 0.0 || uy.unwrap_or(0.0) != 0.0,
        BcAction::Affine { a, .. } => a != [[1.0, 0.0], [0.0, 1.0]],
    });
    (!moves).then(|| {
        "nothing loads the body: no [[bc]] prescribes motion (a non-zero displace, an affine map), \
         there is no [tool] and loads.body_force is zero; step-0000.h5 holds the particles; \
         use pfem detect/mesh for its alpha shape"
            .to_string()
    })
}

/// Start a run: `init` into `dir/step-0000.h5`, then the load steps.
///
/// The scene is validated before anything is created on disk; the folder is
/// then created (a failure is exit 4) and locked, and checked again under the
/// lock (two racing runs cannot mix their steps). A run that fails with bad
/// input (exit 2) before its first load step finished leaves nothing behind
/// (no `step-0000.h5`, no folder it created), so that it can be run again.
pub fn run(scene: &Path, set: &[String], dir: &Path, opts: &RunOptions) -> Result<RunOutcome> {
    let cl = provenance::command_line();
    // The quick answer before the work of init; the binding one is under the lock.
    fresh_folder(dir)?;
    let (mut st, rep, h) = init(scene, set)?;
    let created = !dir.exists();
    std::fs::create_dir_all(dir).map_err(|e| {
        Error::State(crate::state::StateError::Io {
            file: dir.to_path_buf(),
            what: format!("cannot create the run folder: {e}"),
        })
    })?;
    let undo = |lock: Option<RunLock>| {
        drop(lock);
        if created {
            let _ = std::fs::remove_dir(dir);
        }
    };
    let lock = match RunLock::acquire(dir, &cl) {
        Ok(l) => l,
        Err(e) => {
            undo(None);
            return Err(e);
        }
    };
    let prepared = fresh_folder(dir)
        .and_then(|_| run_dir::clear_stopped(dir))
        .and_then(|_| {
            stamp(&mut st, &rep, h, &cl);
            // The one parse of the stored scene in this run: every stage after takes it over.
            let first = Loaded::trusted(st);
            first.state.write_as(&step_path(dir, 0), first.compression())?;
            Ok(first)
        });
    let first = match prepared {
        Ok(first) => first,
        Err(e) => {
            undo(Some(lock));
            return Err(e);
        }
    };
    if !opts.quiet {
        let Summary::Init(s) = &rep.summary else {
            unreachable!("init reports an init summary")
        };
        eprintln!("init: {} particles -> {}", s.particles, step_path(dir, 0).display());
    }
    match continue_run(first, 0, dir, opts, None) {
        Err(e) if e.exit_code() == 2 && step_files(dir).iter().all(|(k, _)| *k == 0) => {
            let _ = std::fs::remove_file(step_path(dir, 0));
            if opts.keep_stages {
                for stage in ["detect", "mesh", "solve"] {
                    let _ = std::fs::remove_file(run_dir::stage_path(dir, 1, stage));
                }
                let _ = std::fs::remove_dir(run_dir::stage_dir(dir));
            }
            undo(Some(lock));
            Err(e)
        }
        other => other,
    }
}

/// The `--set KEY=VALUE` of `pfem resume`, checked before any work: only
/// [`RESUME_KEYS`] may change mid-run.
fn check_resume_sets(sets: &[String]) -> Result<()> {
    for s in sets {
        let Some((k, _)) = s.split_once('=') else {
            return Err(Error::Input(format!(
                "--set {s}: expected KEY=VALUE, e.g. solver.max_cuts=16"
            )));
        };
        let key: Vec<&str> = k.split('.').map(str::trim).collect();
        let key = key.join(".");
        if RESUME_KEYS.contains(&key.as_str()) {
            continue;
        }
        if key == "steps.count" {
            return Err(Error::Input(format!(
                "resume --set {s}: steps.count cannot change mid-run: load step k applies t = k/count of the load, \
                 so the finished steps would stand for other loads; for smaller increments raise solver.max_cuts \
                 (each cut halves the step), or start a new run with the larger count"
            )));
        }
        return Err(Error::Input(format!(
            "resume --set {s}: '{key}' cannot change mid-run (the keys that may: {})",
            RESUME_KEYS.join(", ")
        )));
    }
    Ok(())
}

/// The resumed state with `--set` applied to its stored scene (checked like
/// a scene file). The recorded data hash stays the file's: the next step's
/// detect records it as its input, with the overrides in its parameters.
fn with_overrides(st: Loaded, sets: &[String]) -> Result<Loaded> {
    if sets.is_empty() {
        return Ok(st);
    }
    let text = st.scene()?.to_toml();
    let text = crate::scene::overrides::apply_overrides(&text, "the stored scene", sets)
        .map_err(|e| Error::Input(e.to_string()))?;
    let scene = Scene::from_stored(&text, "resume --set").map_err(|e| Error::Input(e.to_string()))?;
    let mut state = st.state;
    set_scene(&mut state, &scene);
    Ok(Loaded::trusted(state))
}

/// Whether step file `k` (`p`, `k >= 1`) can be resumed from: a valid state
/// that is load step `k` of the run whose step 0 has `scene0`, computed from
/// `step-(k-1).h5` when that file is there and says what its data hash is.
/// The reason otherwise, naming the file.
fn candidate(dir: &Path, k: u32, p: &Path, scene0: &Scene) -> std::result::Result<Loaded, String> {
    let l = run_dir::load(p).map_err(|e| e.to_string())?;
    if let Some(why) = run_dir::step_problem(k, &l, scene0) {
        return Err(format!("{}: {why}", p.display()));
    }
    let prev = step_path(dir, k - 1);
    if let Ok(st) = State::read(&prev) {
        if let Some(h) = st.attr_str("/provenance", "data_hash") {
            if let Some(why) = run_dir::chain_problem(&l, &run_dir::step_name(k - 1), h) {
                return Err(format!("{}: {why}", p.display()));
            }
        }
    }
    Ok(l)
}

/// Resume a run from its last step file that is a step of the run, with the
/// `--set` overrides of [`RESUME_KEYS`] applied from the next step on.
pub fn resume(dir: &Path, set: &[String], opts: &RunOptions) -> Result<RunOutcome> {
    check_resume_sets(set)?;
    let cl = provenance::command_line();
    if step_files(dir).is_empty() {
        return Err(Error::Input(format!(
            "{}: no step-NNNN.h5 files: start the run with `pfem run SCENE -o {}`",
            dir.display(),
            dir.display()
        )));
    }
    let _lock = RunLock::acquire(dir, &cl)?;
    let files = step_files(dir);
    let p0 = step_path(dir, 0);
    let first = run_dir::load(&p0)
        .map_err(|e| Error::Input(format!("{e} (resume checks every step file against the run's step 0)")))?;
    let scene0 = first
        .scene()
        .map_err(|e| Error::Input(format!("{}: {e}", p0.display())))?
        .clone();
    if let Some(why) = run_dir::step_problem(0, &first, &scene0) {
        return Err(Error::Input(format!("{}: {why}", p0.display())));
    }
    let count = scene0.steps.count;
    let mut first = Some(first);
    let mut chosen = None;
    for (k, p) in files.iter().rev() {
        if *k > count {
            eprintln!(
                "pfem: warning: {} is beyond steps.count = {count} (not a step of this run); ignored",
                p.display()
            );
            continue;
        }
        if *k == 0 {
            chosen = first.take().map(|l| (0, l));
            break;
        }
        match candidate(dir, *k, p, &scene0) {
            Ok(l) => {
                chosen = Some((*k, l));
                break;
            }
            Err(why) => eprintln!("pfem: warning: {why}; trying an earlier step"),
        }
    }
    let Some((k, st)) = chosen else {
        return Err(Error::Input(format!("{}: no step file to resume from", dir.display())));
    };
    let st = with_overrides(st, set)?;
    let summary = repair_summary(dir, k);
    if !opts.quiet {
        eprintln!("resuming from {} (step {k})", step_path(dir, k).display());
    }
    let resumed = Resumed {
        set: set.to_vec(),
        summary,
    };
    continue_run(st, k, dir, opts, Some(resumed))
}

/// What a resume hands to the loop.
struct Resumed {
    /// The `--set` overrides (recorded in the first step's detect record).
    set: Vec<String>,
    /// The repaired `summary.jsonl`, to write once the first step is on disk
    /// (or when the resume ends with nothing to do, exit 0).
    summary: Option<String>,
}

/// What to change after a Newton failure, for the one-line message: more
/// cuts (or iterations) through `pfem resume --set`, or, when that cannot
/// help, smaller load steps in a new run.
fn failure_hint(msg: &str, solver: &SolverSpec, dir: &Path) -> Option<String> {
    let d = dir.display();
    if msg.contains("bad element at step start") {
        return Some(
            "an element is inverted or flat at the start of the step, which more cuts cannot mend: \
             start a new run with smaller load steps (a larger steps.count) or check the [[bc]] sets"
                .to_string(),
        );
    }
    // pipeline::solve's message of a step that failed after its cuts.
    if !msg.contains(" cuts (solver.max_cuts = ") {
        return None;
    }
    let iterations = msg.contains("no convergence in ");
    let iters = format!("--set solver.max_iter={}", solver.max_iter.saturating_mul(2));
    Some(match solver.max_cuts {
        c if c < 60 => {
            let n = (2 * c).max(c + 4).min(60);
            let also = if iterations { format!(" {iters}") } else { String::new() };
            format!("resume with `pfem resume {d} --set solver.max_cuts={n}{also}` (smaller sub-increments)")
        }
        _ if iterations => format!("resume with `pfem resume {d} {iters}`"),
        _ => "the step was cut the most times allowed (60): start a new run with smaller load steps (a larger steps.count)"
            .to_string(),
    })
}

/// The load steps `from + 1 ..= until` from the state of step `from`: each
/// stage takes the previous stage's output in memory (validated and parsed
/// once, when it was loaded); the step file is written on a second thread
/// ([`StepWriter`]).
fn continue_run(st: Loaded, from: u32, dir: &Path, opts: &RunOptions, resumed: Option<Resumed>) -> Result<RunOutcome> {
    let scene = st.scene()?;
    let total = scene.steps.count;
    let columns = std::sync::Arc::new(results::columns(scene));
    let mut separated = from > 0 && separated_before(dir, from);
    let solver = scene.solver.clone();
    let idle = nothing_loads(scene);
    let until = if idle.is_some() {
        from
    } else {
        opts.until.unwrap_or(total).min(total)
    };
    let resumed_from = resumed.as_ref().map(|_| from);
    let (resume_set, mut summary_fix) = match resumed {
        Some(r) => (r.set, r.summary),
        None => (Vec::new(), None),
    };
    let cl = provenance::command_line();
    let bar = if !opts.quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()) && until > from {
        let b = indicatif::ProgressBar::new(until as u64);
        b.set_position(from as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} step {pos}/{len} [{elapsed} < {eta}] {msg}").unwrap(),
        );
        Some(b)
    } else {
        None
    };
    let stage_dir = run_dir::stage_dir(dir);
    if opts.keep_stages {
        std::fs::create_dir_all(&stage_dir).map_err(|e| {
            Error::State(crate::state::StateError::Io {
                file: stage_dir.clone(),
                what: format!("cannot create: {e}"),
            })
        })?;
    }
    let mut reuse = crate::mechanics::newton::Reuse::default();
    let mut geom = GeomCache::default();
    let mut writer = StepWriter {
        pending: None,
        last: from,
    };
    let mut stopped = idle;
    // Shared with the writer thread while the next step computes: detect
    // reads it and copies what it keeps; every later stage moves its input.
    let mut st = std::sync::Arc::new(st);
    // The data hash of the step file in flight, computed on the writer
    // thread before it writes: the next detect's input hash.
    let mut step_hash: Option<std::sync::mpsc::Receiver<String>> = None;
    let started = Instant::now();
    let outcome = (|| -> Result<()> {
        for step in from + 1..=until {
            let mut times = Seconds::default();
            let keep = |name: &str| opts.keep_stages.then(|| run_dir::stage_path(dir, step, name));
            let t_step = Instant::now();
            let t = t_step;
            let (mut d, mut rd) = detect::run(&st, &Default::default(), &mut geom)?;
            times.detect = t.elapsed().as_secs_f64();
            if step == from + 1 && !resume_set.is_empty() {
                if let Value::Object(m) = &mut rd.parameters {
                    m.insert("resume_set".into(), Value::from(resume_set.clone()));
                }
            }
            // The previous step's file hash from the writer thread (it hashes
            // while detect runs); its own if that thread is gone (its error
            // comes with the wait for its write).
            let input_hash = match step_hash.take() {
                Some(rx) => rx.recv().unwrap_or_else(|_| st.state.data_hash()),
                None => hash_of(&st.state),
            };
            stage_out(&mut d, &rd, input_hash, keep("detect"), &cl)?;
            let h = hash_of(&d.state);
            let t = Instant::now();
            let (mut m, rm) = mesh::run(d, &geom)?;
            times.mesh = t.elapsed().as_secs_f64();
            stage_out(&mut m, &rm, h, keep("mesh"), &cl)?;
            let joined = match m.connects {
                Some(c) => c,
                None => connects_of(&m)?,
            };
            if !joined {
                let last = writer.wait()?;
                let message = format!(
                    "the body has come apart before load step {step}: no mesh piece connects the sets with prescribed motion to the fixed sets; kept steps 0..={last}"
                );
                run_dir::write_stopped(
                    dir,
                    &Stopped {
                        reason: "came_apart".into(),
                        step,
                        message: message.clone(),
                    },
                )?;
                stopped = Some(message);
                return Ok(());
            }
            let h = hash_of(&m.state);
            let t = Instant::now();
            let (mut s, rs) = match solve::run(m, &Default::default(), &mut reuse) {
                Ok(x) => x,
                Err(Error::Numerical(msg)) => {
                    let last = writer.wait()?;
                    let hint = failure_hint(&msg, &solver, dir)
                        .map(|h| format!("; {h}"))
                        .unwrap_or_default();
                    return Err(Error::Numerical(format!(
                        "{msg}; steps 0..={last} are complete in {}{hint}",
                        dir.display()
                    )));
                }
                Err(other) => return Err(other),
            };
            times.solve = t.elapsed().as_secs_f64();
            stage_out(&mut s, &rs, h, keep("solve"), &cl)?;
            let h = hash_of(&s.state);
            let t = Instant::now();
            let (mut p, rp) = project::run(s)?;
            times.project = t.elapsed().as_secs_f64();
            // Provenance: the step file's history holds detect, mesh and solve of
            // this step (stamped in memory when not kept) and everything before.
            // Its data hash is computed on the writer thread (below) and written
            // into the file there; the state in memory keeps `NOT_HASHED`.
            provenance::stamp_in_memory(&mut p.state, record(&rp, h, &cl));
            // The step's results row, from the state its file will hold.
            let row = match results::row(&p.state, p.scene()?) {
                Ok(r) => Some(r),
                Err(m) => {
                    eprintln!("pfem: warning: step {step}: no results row: {m}");
                    None
                }
            };
            let first_separation = match (&row, separated) {
                (Some(r), false) if r.lost.unwrap_or(0) > 0 => {
                    separated = true;
                    separation_note(&p.state)
                }
                _ => None,
            };
            let progress = Progress {
                row,
                columns: std::sync::Arc::clone(&columns),
                first_separation,
                left: 0.0,
                steps_left: until - step,
                verbose: opts.verbose,
            };
            let p = std::sync::Arc::new(p);
            // One write in flight: the previous step's file is complete before this one starts.
            writer.wait()?;
            times.step = t_step.elapsed().as_secs_f64();
            let (file, job, dir, bar, quiet) = (
                step_path(dir, step),
                std::sync::Arc::clone(&p),
                dir.to_path_buf(),
                bar.clone(),
                opts.quiet,
            );
            let reps = [rd, rm, rs, rp];
            // With the first step on disk, a resume's stop marker is out of date
            // and its repaired summary goes in (a resume that fails before changes nothing).
            let (first, fix) = (step == from + 1, summary_fix.take());
            let (hash_tx, hash_rx) = std::sync::mpsc::channel();
            step_hash = Some(hash_rx);
            writer.pending = Some((
                step,
                std::thread::spawn(move || -> Result<()> {
                    // The step file's data hash: sent to the next step's detect
                    // first, then written into the file as `stamp` would have.
                    let hash = job.state.data_hash();
                    let _ = hash_tx.send(hash.clone());
                    let t = Instant::now();
                    job.state.write_as_replacing(
                        &file,
                        job.compression(),
                        "/provenance",
                        "data_hash",
                        &crate::state::Attr::Str(hash),
                    )?;
                    times.write = t.elapsed().as_secs_f64();
                    if first {
                        run_dir::clear_stopped(&dir)?;
                    }
                    if let Some(text) = fix {
                        run_dir::write_atomic(&run_dir::summary_path(&dir), &text)?;
                    }
                    let mut progress = progress;
                    let done = (step - from) as f64;
                    progress.left = started.elapsed().as_secs_f64() / done * (until - step) as f64;
                    let (line, v) = fmt_summary(step, total, &reps, times, &progress);
                    append_summary(&dir, &v.to_json());
                    match &bar {
                        Some(b) => {
                            b.set_position(step as u64);
                            b.println(&line);
                        }
                        None if !quiet => eprintln!("{line}"),
                        None => {}
                    }
                    Ok(())
                }),
            ));
            st = p;
        }
        Ok(())
    })();
    // Every way out waits for the write in flight, so what is reported as complete is on disk.
    let waited = writer.wait();
    outcome?;
    let last = waited?;
    // A resume that finished without a new step (nothing left to do, or the
    // body came apart at once) still leaves the summary agreeing with the steps.
    if let Some(text) = summary_fix {
        run_dir::write_atomic(&run_dir::summary_path(dir), &text)?;
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if let Some(msg) = &stopped {
        eprintln!("pfem: {msg}");
    }
    // The XDMF sidecar of the run for ParaView (state/xdmf.rs); the steps are complete without it.
    if let Err(e) = crate::state::xdmf::write_run(
        &step_files(dir).into_iter().map(|(_, p)| p).collect::<Vec<_>>(),
        &dir.join(crate::state::xdmf::RUN_XDMF),
    ) {
        eprintln!("pfem: warning: {} not written: {e}", crate::state::xdmf::RUN_XDMF);
    }
    Ok(RunOutcome {
        last_step: last,
        steps_total: total,
        resumed_from,
        stopped,
        final_state: step_path(dir, last),
    })
}
