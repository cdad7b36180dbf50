//! Helpers of the `cli` tests: they run the real `pfem` binary
//! (`CARGO_BIN_EXE_pfem`) on files in temporary folders.

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

use pfem::state::State;

pub const PFEM: &str = env!("CARGO_BIN_EXE_pfem");

/// The small scene (`tests/fixtures/small.toml`): a 5 x 5 particle block
/// (spacing 1), bottom held, top pulled up: 25 particles, 32 triangles; one
/// load step takes a few milliseconds.
pub use pfem::testing::SMALL_SCENE as SMALL;

/// The outcome of one `pfem` invocation.
#[derive(Debug)]
pub struct Run {
    pub code: i32,
    pub stdout: String,
    pub stderr: String,
}

impl Run {
    fn from(o: Output) -> Run {
        Run {
            code: o.status.code().unwrap_or(-1),
            stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
        }
    }
    /// Assert success and return self.
    #[track_caller]
    pub fn ok(self) -> Run {
        assert_eq!(
            self.code, 0,
            "pfem failed:\nstdout: {}\nstderr: {}",
            self.stdout, self.stderr
        );
        self
    }
}

/// Run `f` (which opens HDF5 files in this process) while no child is forked
/// (see [`pfem::testing::with_h5`]).
pub use pfem::testing::with_h5;

/// Start `pfem ARGS` in folder `cwd` with piped stdout/stderr.
pub fn spawn(cwd: &Path, args: &[&str]) -> Child {
    with_h5(|| {
        Command::new(PFEM)
            .current_dir(cwd)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start pfem")
    })
}

/// Run `pfem ARGS` in folder `cwd`.
pub fn pfem(cwd: &Path, args: &[&str]) -> Run {
    Run::from(spawn(cwd, args).wait_with_output().expect("wait for pfem"))
}

/// `pfem run SCENE -o OUT -q --keep-stages --set S.. --until UNTIL` in
/// `dir`, each of `sets` a `KEY=VALUE` override: the runs of a pipeline's
/// scene at a reduced size that the CLI tests make. The outcome is checked
/// (`Run::ok`).
pub fn run_scene(dir: &Path, scene: &str, out: &str, sets: &[&str], until: &str) {
    let mut args = vec!["run", scene, "-o", out, "-q", "--keep-stages"];
    for s in sets {
        args.extend(["--set", s]);
    }
    args.extend(["--until", until]);
    pfem(dir, &args).ok();
}

/// `pfem run` of `pipelines/vertical-cutting/dynamic.toml` cut through the
/// whole height (the blade 8.8 mm down in 44 steps, 0.2 mm a step as the
/// scene) with the test's own overrides `sets`, to step `until` (the runs of
/// the off-cut's tests: pieces apart, contact between them, self-contact).
pub fn run_dynamic_cut(dir: &Path, out: &str, sets: &[&str], until: &str) {
    const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/pipelines/vertical-cutting/dynamic.toml");
    let mut all = vec!["steps.count=44", "tool.translate=[0.0,-8.8]"];
    all.extend_from_slice(sets);
    run_scene(dir, SCENE, out, &all, until);
}

/// A temporary folder holding `scene.toml` = `text`.
pub fn scene_dir(text: &str) -> tempfile::TempDir {
    let d = tempfile::tempdir().unwrap();
    fs::write(d.path().join("scene.toml"), text).unwrap();
    d
}

/// `SMALL` with `key = value` lines replaced or added under `[table]`.
pub fn small_with(table: &str, key: &str, value: &str) -> String {
    let mut out = String::new();
    let mut in_table = false;
    let mut done = false;
    for line in SMALL.lines() {
        if line.starts_with('[') {
            if in_table && !done {
                out.push_str(&format!("{key} = {value}\n"));
                done = true;
            }
            in_table = line == format!("[{table}]");
        }
        if in_table && line.split('=').next().map(str::trim) == Some(key) {
            out.push_str(&format!("{key} = {value}\n"));
            done = true;
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    assert!(done, "[{table}] {key} not placed");
    out
}

/// Every entry of a folder (hidden ones included), recursively, with sizes.
pub fn listing(dir: &Path) -> BTreeSet<(PathBuf, u64)> {
    let mut out = BTreeSet::new();
    for e in fs::read_dir(dir).unwrap() {
        let e = e.unwrap();
        let p = e.path();
        if p.is_dir() {
            out.extend(listing(&p));
        } else {
            out.insert((p.clone(), fs::metadata(&p).unwrap().len()));
        }
    }
    out
}

/// Assert the documented failure shape: exit `code`, exactly one line on
/// stderr starting with `pfem: error:` that contains every needle (after
/// any `pfem: warning:` lines, one per warning, which init prints before
/// the work).
#[track_caller]
pub fn assert_error(r: &Run, code: i32, needles: &[&str]) {
    assert_eq!(r.code, code, "exit code; stderr: {}", r.stderr);
    let lines: Vec<&str> = r.stderr.lines().filter(|l| !l.starts_with("pfem: warning: ")).collect();
    assert_eq!(lines.len(), 1, "expected one line on stderr, got:\n{}", r.stderr);
    assert!(lines[0].starts_with("pfem: error: "), "stderr: {}", r.stderr);
    for n in needles {
        assert!(lines[0].contains(n), "stderr does not mention {n:?}: {}", r.stderr);
    }
}

/// Read a state with the library (the same reader the binary uses).
pub fn read(p: &Path) -> State {
    with_h5(|| State::read(p)).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Read `src`, change it, write it to `dst` (the library's writer; the data
/// hash in /provenance is left as it was, i.e. now stale).
pub fn edit(src: &Path, dst: &Path, f: impl FnOnce(&mut State)) {
    let mut st = read(src);
    f(&mut st);
    with_h5(|| st.write(dst)).unwrap();
}

/// Like [`edit`], with the data hash recomputed: a deliberate, consistent
/// edit (as a tool that rewrites states would make), for the checks that come
/// after the data-hash check of a stage input.
pub fn edit_rehashed(src: &Path, dst: &Path, f: impl FnOnce(&mut State)) {
    edit(src, dst, |st| {
        f(st);
        let h = st.data_hash();
        st.set_attr("/provenance", "data_hash", pfem::state::Attr::Str(h));
    });
}

/// `/provenance@data_hash` of a file.
pub fn data_hash(p: &Path) -> String {
    read(p)
        .attr_str("/provenance", "data_hash")
        .expect("data_hash")
        .to_string()
}

/// Run init, detect, mesh, solve, project ... by single-stage commands for
/// `steps` load steps in `dir` (which holds scene.toml); returns the last file.
pub fn chain(dir: &Path, steps: u32) -> PathBuf {
    pfem(dir, &["init", "scene.toml", "-o", "c-0.h5"]).ok();
    let mut prev = "c-0.h5".to_string();
    for s in 1..=steps {
        for stage in ["detect", "mesh", "solve", "project"] {
            let out = format!("c-{s}-{stage}.h5");
            pfem(dir, &[stage, &prev, "-o", &out]).ok();
            prev = out;
        }
    }
    dir.join(prev)
}

/// The step files `step-*.h5` of the folder `dir`, sorted (none when it does
/// not exist).
pub fn step_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|r| r.map(|e| e.unwrap().path()).collect())
        .unwrap_or_default();
    v.retain(|q| {
        let n = q.file_name().unwrap().to_string_lossy().to_string();
        n.starts_with("step-") && n.ends_with(".h5")
    });
    v.sort();
    v
}
