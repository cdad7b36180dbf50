//! The layout of a run folder, in one place for `pfem run`, `pfem resume`,
//! `pfem archive` and `pfem separation`:
//! - `step-NNNN.h5`: the complete state after load step `NNNN` (`step-0000.h5`:
//!   the output of `init`);
//! - `stages/step-NNNN-{detect,mesh,solve}.h5`: intermediate states, only with
//!   `--keep-stages`;
//! - `summary.jsonl`: one JSON line per finished step;
//! - `stopped.json`: written when the run stopped because the body came apart
//!   (`{"reason": "came_apart", "step": N, "message": ...}`, `N` the load step
//!   it did not solve), removed by a resume once it has written a step;
//! - `.lock`: the advisory lock (`flock`) `pfem run` and `pfem resume` hold for
//!   their whole run ([`RunLock`]); it names the holder (pid, host, command
//!   line) and is removed when the holder ends.
//!
//! What makes the step files one run ([`read_step_files`], and the candidate
//! check of `pfem resume`): each is a valid state (schema and data hash), the
//! output of `project` (`init` for step 0) with `/@step` equal to its number,
//! with the scene of `step-0000.h5` (up to the keys `pfem resume --set` may
//! change, [`RESUME_KEYS`]), and computed from the previous step file (its
//! step's input hash is that file's data hash).

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use super::loaded::Loaded;
use crate::error::{Error, Result};
use crate::scene::{Output, Scene, SolverSpec};
use crate::state::layout::{self, Stage};
use crate::state::{provenance, State, StateError};

/// The scene keys `pfem resume --set` may change: they steer how a load step
/// is solved and what is written, not which load it applies, so the steps
/// before and after the change are one run.
pub const RESUME_KEYS: [&str; 5] = [
    "solver.tol",
    "solver.max_iter",
    "solver.max_cuts",
    "output.fields",
    "solver.predictor",
];

/// The file name of the state after load step `step`: `step-NNNN.h5`.
pub fn step_name(step: u32) -> String {
    format!("step-{step:04}.h5")
}

/// `dir/step-NNNN.h5`.
pub fn step_path(dir: &Path, step: u32) -> PathBuf {
    dir.join(step_name(step))
}

/// The step files (regular files `step-NNNN.h5`) of a run folder, ascending.
pub fn step_files(dir: &Path) -> Vec<(u32, PathBuf)> {
    let mut v: Vec<(u32, PathBuf)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            let num = name.strip_prefix("step-")?.strip_suffix(".h5")?;
            (num.len() == 4)
                .then(|| num.parse::<u32>().ok())
                .flatten()
                .map(|k| (k, e.path()))
        })
        .collect();
    v.sort();
    v
}

/// `dir/stages`: the folder of the kept intermediate states.
pub fn stage_dir(dir: &Path) -> PathBuf {
    dir.join("stages")
}

/// `dir/stages/step-NNNN-STAGE.h5`: the output of `stage` (detect, mesh or
/// solve) of load step `step`.
pub fn stage_path(dir: &Path, step: u32, stage: &str) -> PathBuf {
    stage_dir(dir).join(format!("step-{step:04}-{stage}.h5"))
}

/// `dir/summary.jsonl`.
pub fn summary_path(dir: &Path) -> PathBuf {
    dir.join("summary.jsonl")
}

/// `dir/stopped.json`.
pub fn stopped_path(dir: &Path) -> PathBuf {
    dir.join("stopped.json")
}

/// `dir/.lock`.
pub fn lock_path(dir: &Path) -> PathBuf {
    dir.join(".lock")
}

fn io_error(file: &Path, what: String) -> Error {
    Error::State(StateError::Io {
        file: file.to_path_buf(),
        what,
    })
}

/// Write `text` to `path` atomically (a temporary file in the same folder,
/// renamed into place); a failure is exit 4.
pub fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let name = path.file_name().map(|n| n.to_string_lossy()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    std::fs::write(&tmp, text)
        .and_then(|_| std::fs::rename(&tmp, path))
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            io_error(path, format!("writing failed: {e}"))
        })
}

// ------------------------------------------------------------------ the lock

/// The advisory lock on a run folder: an exclusive `flock` on `RUN/.lock`,
/// taken without waiting. The file holds `pid N on HOST (COMMAND LINE)` of the
/// holder; dropping the lock removes the file (and then releases the lock).
/// A process killed while holding it leaves the file, but not the lock: the
/// next run takes it over.
#[derive(Debug)]
pub struct RunLock {
    /// Held open for the lock's lifetime: closing it releases the lock.
    _file: std::fs::File,
    path: PathBuf,
}

impl RunLock {
    /// Take the lock of run folder `dir` (which exists), or say who holds it
    /// (exit 2: `RUN: in use by pid N on HOST (pfem run ...)`).
    pub fn acquire(dir: &Path, command_line: &str) -> Result<RunLock> {
        use std::os::unix::fs::MetadataExt;
        let path = lock_path(dir);
        let io = |e: std::io::Error| io_error(&path, format!("cannot create the run folder's lock file: {e}"));
        // A holder that ends removes the file: the file locked here must still
        // be the one under the name, or another process could lock a new one.
        for _ in 0..100 {
            let mut file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(io)?;
            match try_flock(&file) {
                Ok(true) => {}
                Ok(false) => {
                    let mut holder = String::new();
                    let _ = file.read_to_string(&mut holder);
                    let holder = holder.trim();
                    return Err(Error::Input(format!(
                        "{}: in use by {}",
                        dir.display(),
                        if holder.is_empty() {
                            "another pfem process"
                        } else {
                            holder
                        }
                    )));
                }
                Err(e) => return Err(io(e)),
            }
            let same = match (file.metadata(), std::fs::metadata(&path)) {
                (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
                _ => false,
            };
            if !same {
                continue;
            }
            file.set_len(0)
                .and_then(|_| writeln!(file, "pid {} on {} ({})", std::process::id(), host_name(), command_line))
                .map_err(io)?;
            return Ok(RunLock { _file: file, path });
        }
        Err(io(std::io::Error::other("the lock file kept being replaced")))
    }
}

impl Drop for RunLock {
    /// Remove the file, then release the lock (closing the file does).
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// An exclusive `flock` on `file` without waiting: `Ok(false)` when another
/// open file description holds one. (`File::try_lock` is the same call on
/// Linux, but newer than the crate's rust-version, 1.80.)
fn try_flock(file: &std::fs::File) -> std::io::Result<bool> {
    use std::os::fd::AsRawFd;
    // SAFETY: flock on a descriptor this `File` owns and keeps open.
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
        Ok(false)
    } else {
        Err(e)
    }
}

/// This machine's host name (`?` when it cannot be had).
fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for `buf.len()` bytes; gethostname writes at
    // most that many and the result is read up to the first NUL only.
    let r = unsafe { libc::gethostname(buf.as_mut_ptr().cast::<libc::c_char>(), buf.len()) };
    if r != 0 {
        return "?".into();
    }
    let n = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..n]).into_owned()
}

// ---------------------------------------------------------- the stop marker

/// The content of `stopped.json`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stopped {
    /// `came_apart`.
    pub reason: String,
    /// The load step that was not solved (its detection is
    /// `stages/step-NNNN-detect.h5` with `--keep-stages`).
    pub step: u32,
    pub message: String,
}

/// Write `stopped.json` (atomically).
pub fn write_stopped(dir: &Path, s: &Stopped) -> Result<()> {
    let text = serde_json::to_string(s).expect("Stopped serialises");
    write_atomic(&stopped_path(dir), &format!("{text}\n"))
}

/// The marker `stopped.json`, if the folder holds a readable one.
pub fn read_stopped(dir: &Path) -> Option<Stopped> {
    let text = std::fs::read_to_string(stopped_path(dir)).ok()?;
    serde_json::from_str(&text).ok()
}

/// Remove `stopped.json` (a resume went on past the stop).
pub fn clear_stopped(dir: &Path) -> Result<()> {
    let p = stopped_path(dir);
    match std::fs::remove_file(&p) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io_error(&p, format!("cannot remove: {e}"))),
        _ => Ok(()),
    }
}

// ------------------------------------------------- what makes the files a run

/// A scene with the keys of [`RESUME_KEYS`] at their defaults: the part of a
/// scene that stays the same over a run.
pub fn run_part(s: &Scene) -> Scene {
    let mut c = s.clone();
    let d = SolverSpec::default();
    c.solver.tol = d.tol;
    c.solver.max_iter = d.max_iter;
    c.solver.max_cuts = d.max_cuts;
    c.solver.predictor = d.predictor;
    c.output = Output::default();
    c
}

/// Where `a` differs from `b` outside [`RESUME_KEYS`]: the names of the
/// top-level keys and tables that differ, or `None`.
pub fn scene_difference(a: &Scene, b: &Scene) -> Option<String> {
    let (a, b) = (run_part(a), run_part(b));
    if a == b {
        return None;
    }
    let table = |s: &Scene| match toml::Value::try_from(s) {
        Ok(toml::Value::Table(t)) => t,
        _ => toml::Table::new(),
    };
    let (ta, tb) = (table(&a), table(&b));
    let keys: std::collections::BTreeSet<&String> = ta.keys().chain(tb.keys()).collect();
    let differ: Vec<String> = keys
        .into_iter()
        .filter(|k| ta.get(*k) != tb.get(*k))
        .map(|k| match ta.get(k).or_else(|| tb.get(k)) {
            Some(toml::Value::Table(_)) => format!("[{k}]"),
            Some(toml::Value::Array(_)) if k == "bc" => "[[bc]]".to_string(),
            _ => k.clone(),
        })
        .collect();
    Some(if differ.is_empty() {
        "its values".into()
    } else {
        differ.join(", ")
    })
}

/// A state file read and validated like a stage input ([`Loaded::new`]:
/// schema and data hash); every error names the file.
pub fn load(p: &Path) -> Result<Loaded> {
    let st = State::read(p)?;
    Loaded::new(st).map_err(|e| match e {
        Error::Input(m) => Error::Input(format!("{}: {m}", p.display())),
        other => other,
    })
}

/// Why the valid state `l`, found as `step-NNNN.h5` with `NNNN = k`, is not
/// load step `k` of the run whose `step-0000.h5` has the scene `scene0`
/// (its stage, its `/@step`, its scene); `None` when it is.
pub fn step_problem(k: u32, l: &Loaded, scene0: &Scene) -> Option<String> {
    let want = if k == 0 { Stage::Init } else { Stage::Project };
    if l.stage != Some(want) {
        let got = l.state.attr_str("/", "stage").unwrap_or("?");
        return Some(format!(
            "it is the output of '{got}', not of '{want}' (a step file holds the state after a whole load step)"
        ));
    }
    if l.step != k as i64 {
        return Some(format!("it holds step {} (/@step), not step {k}", l.step));
    }
    match l.scene() {
        Err(e) => Some(format!("its scene does not parse ({e})")),
        Ok(s) => scene_difference(s, scene0)
            .map(|d| format!("its scene is not the run's: it differs from step-0000.h5's in {d}")),
    }
}

fn short(h: &str) -> &str {
    &h[..h.len().min(12)]
}

/// Why the load step of `l` was not computed from `prev_name`, whose
/// recorded data hash is `prev_hash` (`None` when it was).
pub fn chain_problem(l: &Loaded, prev_name: &str, prev_hash: &str) -> Option<String> {
    match provenance::step_input_hash(&l.state) {
        Some(h) if h == prev_hash => None,
        Some(h) => Some(format!(
            "it was not computed from {prev_name} (its load step started from data hash {}..., {prev_name} has {}...)",
            short(&h),
            short(prev_hash)
        )),
        None => Some("its provenance does not show a complete load step".into()),
    }
}

/// Ascending step numbers as runs of consecutive numbers: `["0..=19",
/// "21..=40"]` (a single number alone: `"7"`); the messages of the run
/// folder and of an archive join them each in their own words.
pub fn step_runs(ks: &[u32]) -> Vec<String> {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < ks.len() {
        let mut j = i;
        while j + 1 < ks.len() && ks[j + 1] == ks[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            ks[i].to_string()
        } else {
            format!("{}..={}", ks[i], ks[j])
        });
        i = j + 1;
    }
    parts
}

/// The step numbers as ranges: `0..=19 and 21..=40`.
fn ranges(ks: &[u32]) -> String {
    let mut parts = step_runs(ks);
    match parts.len() {
        0 => "no step".into(),
        1 => parts.remove(0),
        n => format!("{} and {}", parts[..n - 1].join(", "), parts[n - 1]),
    }
}

fn in_file(p: &Path, why: String) -> Error {
    Error::Input(format!("{}: {why}", p.display()))
}

/// Every step file of a run folder, checked as one run (exit 2, naming the
/// file, otherwise): valid ([`load`]), a step of the run ([`step_problem`]),
/// computed from the step before ([`chain_problem`]) and with the same
/// particles (`/particles/id`); the numbers from 0 without a gap, none beyond
/// `steps.count`. Used by `pfem separation` (through [`read_steps`]).
pub fn read_step_files(dir: &Path) -> Result<Vec<(u32, State)>> {
    let mut out = Vec::new();
    for_each_step(dir, |k, st| {
        out.push((k, st));
        Ok(())
    })?;
    Ok(out)
}

/// [`read_step_files`] one step at a time (`pfem archive`: one state in
/// memory besides the archive): `f` gets each step in order once it passed
/// the checks. The names (no gap, none beyond `steps.count`) are checked
/// before any `f`.
pub fn for_each_step(dir: &Path, mut f: impl FnMut(u32, State) -> Result<()>) -> Result<()> {
    let files = step_files(dir);
    let Some((k0, p0)) = files.first() else {
        return Err(Error::Input(format!(
            "{}: no step-NNNN.h5 files (is it a run folder of `pfem run`?)",
            dir.display()
        )));
    };
    let ks: Vec<u32> = files.iter().map(|(k, _)| *k).collect();
    let gap = |k: u32| {
        Error::Input(format!(
            "{} is missing: the folder holds {}",
            step_path(dir, k).display(),
            ranges(&ks)
        ))
    };
    if *k0 != 0 {
        return Err(gap(0));
    }
    let first = load(p0)?;
    let scene0 = first.scene().map_err(|e| in_file(p0, e.to_string()))?.clone();
    if let Some(why) = step_problem(0, &first, &scene0) {
        return Err(in_file(p0, why));
    }
    let count = scene0.steps.count;
    if let Some((_, p)) = files.iter().find(|(k, _)| *k > count) {
        return Err(Error::Input(format!(
            "{} is beyond steps.count = {count} (not a step of this run; remove it)",
            p.display()
        )));
    }
    if let Some(w) = ks.windows(2).find(|w| w[1] != w[0] + 1) {
        return Err(gap(w[0] + 1));
    }
    let id_of = |st: &State| st.get(layout::particles::ID.path).cloned();
    let mut prev_hash = first
        .state
        .attr_str("/provenance", "data_hash")
        .unwrap_or("")
        .to_string();
    let mut prev_ids = id_of(&first.state);
    f(0, first.state)?;
    for (k, p) in &files[1..] {
        let l = load(p)?;
        if let Some(why) = step_problem(*k, &l, &scene0) {
            return Err(in_file(p, why));
        }
        let prev_name = step_name(k - 1);
        if let Some(why) = chain_problem(&l, &prev_name, &prev_hash) {
            return Err(in_file(p, why));
        }
        let ids = id_of(&l.state);
        if ids != prev_ids {
            return Err(in_file(
                p,
                format!("its particles (/particles/id) are not those of {prev_name}"),
            ));
        }
        prev_hash = l.state.attr_str("/provenance", "data_hash").unwrap_or("").to_string();
        prev_ids = ids;
        f(*k, l.state)?;
    }
    Ok(())
}

/// The step states of a run folder, ascending, checked as one run
/// ([`read_step_files`]).
///
/// A run that stopped because the body came apart (it wrote `stopped.json`)
/// detected the boundary of the next step before stopping; with
/// `--keep-stages` that detection is in `stages/` and holds the losses that
/// ended the run: it comes last, as that next step. Without the marker (a
/// killed run) a detection under `stages/` is an interrupted step and is left out.
pub fn read_steps(dir: &Path) -> Result<Vec<(u32, State)>> {
    let mut steps = read_step_files(dir)?;
    let (last, last_hash, scene0) = {
        let (k, st) = steps.last().expect("read_step_files gives step 0 at least");
        let scene0 = super::loaded::scene_of(&steps[0].1)?;
        (
            *k,
            st.attr_str("/provenance", "data_hash").unwrap_or("").to_string(),
            scene0,
        )
    };
    let Some(stop) = read_stopped(dir) else {
        return Ok(steps);
    };
    let p = stage_path(dir, last + 1, "detect");
    if stop.reason != "came_apart" || stop.step != last + 1 || !p.is_file() {
        return Ok(steps);
    }
    let l = load(&p)?;
    if l.stage != Some(Stage::Detect) || l.step != (last + 1) as i64 {
        return Err(in_file(
            &p,
            format!("it is not the detection of step {} (stage, /@step)", last + 1),
        ));
    }
    if let Some(d) = l.scene().ok().and_then(|s| scene_difference(s, &scene0)) {
        return Err(in_file(&p, format!("its scene is not the run's: it differs in {d}")));
    }
    if l.state.attr_str("/provenance", "input_hash") != Some(last_hash.as_str()) {
        return Err(in_file(&p, format!("it was not detected on {}", step_name(last))));
    }
    steps.push((last + 1, l.state));
    Ok(steps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_of_a_run_folder() {
        let d = Path::new("run");
        assert_eq!(step_path(d, 7), Path::new("run/step-0007.h5"));
        assert_eq!(stage_path(d, 12, "mesh"), Path::new("run/stages/step-0012-mesh.h5"));
        assert_eq!(summary_path(d), Path::new("run/summary.jsonl"));
        assert_eq!(stopped_path(d), Path::new("run/stopped.json"));
        assert_eq!(lock_path(d), Path::new("run/.lock"));
    }

    #[test]
    fn ranges_of_step_numbers() {
        assert_eq!(ranges(&[0, 1, 2]), "0..=2");
        assert_eq!(ranges(&[0, 1, 2, 4, 5]), "0..=2 and 4..=5");
        assert_eq!(ranges(&[0, 2, 4, 5, 6]), "0, 2 and 4..=6");
        assert_eq!(ranges(&[]), "no step");
    }

    #[test]
    fn the_lock_is_exclusive_names_its_holder_and_is_removed_when_dropped() {
        let d = tempfile::tempdir().unwrap();
        let a = RunLock::acquire(d.path(), "pfem run a").unwrap();
        let text = std::fs::read_to_string(lock_path(d.path())).unwrap();
        assert!(
            text.starts_with(&format!("pid {} on ", std::process::id())) && text.contains("(pfem run a)"),
            "{text}"
        );
        let e = RunLock::acquire(d.path(), "pfem run b").unwrap_err().to_string();
        assert!(e.contains("in use by pid") && e.contains("(pfem run a)"), "{e}");
        assert_eq!(Error::Input(String::new()).exit_code(), 2);
        drop(a);
        assert!(!lock_path(d.path()).exists());
        let _b = RunLock::acquire(d.path(), "pfem run b").unwrap();
    }

    #[test]
    fn resume_keys_are_outside_the_run_part() {
        let s: Scene = Scene::from_stored(crate::testing::SMALL_SCENE, "small.toml").unwrap();
        let mut t = s.clone();
        t.solver.max_cuts = 30;
        t.solver.max_iter = 3;
        t.solver.tol = 1e-6;
        t.output.fields.truncate(1);
        assert_eq!(scene_difference(&s, &t), None);
        t.steps.count += 1;
        t.solver.transfer = crate::scene::Transfer::Project;
        assert_eq!(scene_difference(&s, &t).as_deref(), Some("[solver], [steps]"));
    }
}
