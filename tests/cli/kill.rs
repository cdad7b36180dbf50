//! Crash safety, tested by killing the real binary with SIGKILL:
//! - a state write killed half-way leaves the previous file at the output
//!   path byte-identical, readable and valid (writes go to
//!   `.NAME.tmp-HOST.PID` and are renamed, `State::write_with` in src/state/);
//! - a `pfem run` killed after a few steps resumes to the same final state as
//!   an uninterrupted run.
//!
//! Neither test can pass vacuously: each asserts that the process died by the
//! signal, and the first that the temporary file was still there (the rename
//! had not happened), retrying with more work when the process was too quick.

use std::fs;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::support::*;

fn big_scene(side: u32) -> String {
    format!(
        r#"name = "big"
[particles]
shape = "rectangle"
width = {side}.0
height = {side}.0
spacing = 1.0
[steps]
count = 1
[[bc]]
on = "bottom"
fix = ["ux", "uy"]
"#
    )
}

fn exists(p: &Path) -> bool {
    fs::symlink_metadata(p).is_ok()
}

/// What happened to one `pfem init` of a big scene over `out`.
enum Attempt {
    /// Killed while the temporary file existed (before the rename);
    /// (how long it had been writing, its size at the kill).
    KilledDuringWrite(Duration, u64),
    /// Finished (or renamed) before the kill could land.
    TooFast,
}

fn attempt(dir: &Path, scene: &str, out: &Path) -> Attempt {
    let mut child = spawn(dir, &["init", scene, "-o", out.to_str().unwrap()]);
    // The writer's temporary file: `.NAME.tmp-HOST.PID`.
    let (prefix, suffix) = (
        format!(".{}.tmp-", out.file_name().unwrap().to_string_lossy()),
        format!(".{}", child.id()),
    );
    let find = || {
        fs::read_dir(dir).unwrap().flatten().map(|e| e.path()).find(|q| {
            let n = q.file_name().unwrap().to_string_lossy();
            n.starts_with(&prefix) && n.ends_with(&suffix)
        })
    };
    let deadline = Instant::now() + Duration::from_secs(300);
    // Wait for the temporary file, polling every 0.5 ms.
    let (seen, tmp) = loop {
        if let Some(t) = find() {
            break (Instant::now(), t);
        }
        if child.try_wait().unwrap().is_some() {
            return Attempt::TooFast;
        }
        assert!(Instant::now() < deadline, "pfem init neither wrote nor finished");
        std::thread::sleep(Duration::from_micros(500));
    };
    // Let it write for a while, then kill it mid-write.
    std::thread::sleep(Duration::from_millis(40));
    let size = fs::metadata(&tmp).map(|m| m.len()).unwrap_or(0);
    child.kill().unwrap(); // SIGKILL on Unix
    let status = child.wait().unwrap();
    let writing = seen.elapsed();
    if status.signal() != Some(libc::SIGKILL) {
        assert!(status.success(), "pfem init failed: {status:?}");
        return Attempt::TooFast;
    }
    if !exists(&tmp) {
        return Attempt::TooFast; // killed after the rename
    }
    Attempt::KilledDuringWrite(writing, size)
}

#[test]
fn killed_write_leaves_the_previous_file_intact() {
    let d = scene_dir(SMALL);
    let p = d.path();
    let out = p.join("out.h5");
    pfem(p, &["init", "scene.toml", "-o", "out.h5"]).ok();
    let before = fs::read(&out).unwrap();
    let hash_before = data_hash(&out);

    let mut outcome = None;
    for side in [500u32, 700, 1000] {
        let scene = format!("big{side}.toml");
        fs::write(p.join(&scene), big_scene(side)).unwrap();
        match attempt(p, &scene, &out) {
            Attempt::KilledDuringWrite(t, size) => {
                outcome = Some((side, t, size));
                break;
            }
            Attempt::TooFast => {
                // The big file replaced out.h5 (legitimately): put the small one back.
                fs::write(&out, &before).unwrap();
            }
        }
    }
    let (side, t, size) = outcome.expect("could not kill pfem init during its write even at 1e6 particles");
    eprintln!(
        "killed init of {} particles {:?} into its write ({size} bytes of temporary file)",
        (side + 1) * (side + 1),
        t
    );

    // The output path still holds the previous file, byte for byte ...
    assert_eq!(
        fs::read(&out).unwrap(),
        before,
        "out.h5 changed although the writer was killed before its rename"
    );
    // ... which reads, validates and is the small state.
    let r = pfem(p, &["validate", "out.h5"]);
    assert_eq!(r.code, 0, "{}{}", r.stdout, r.stderr);
    assert_eq!(data_hash(&out), hash_before);
    assert_eq!(read(&out).get("/particles/id").unwrap().shape(), &[25]);
    // The dead writer's temporary file is the only other new file; it is not
    // under the output name, and the next write over out.h5 works.
    let tmps: Vec<PathBuf> = fs::read_dir(p)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|q| q.file_name().unwrap().to_string_lossy().starts_with(".out.h5.tmp-"))
        .collect();
    assert_eq!(tmps.len(), 1, "{tmps:?}");
    pfem(p, &["detect", "out.h5", "-o", "out.h5"]).ok();
    let r = pfem(p, &["validate", "out.h5"]);
    assert_eq!(r.code, 0, "{}{}", r.stdout, r.stderr);
    // That write also removed the dead writer's temporary file.
    assert!(
        !tmps[0].exists(),
        "the killed writer's {} is cleaned up by the next write",
        tmps[0].display()
    );
}

/// Runs `scene.toml` of `p` uninterrupted into `p/whole` and checks that
/// the resumed `run_dir` has the same `count + 1` step files, data hash for
/// data hash. Returns the step files of both (whole, resumed).
pub fn same_as_uninterrupted(p: &Path, run_dir: &Path, count: u32) -> (Vec<PathBuf>, Vec<PathBuf>) {
    pfem(p, &["run", "scene.toml", "-o", "whole", "-q"]).ok();
    let (a, b) = (step_files(&p.join("whole")), step_files(run_dir));
    assert_eq!(a.len(), count as usize + 1);
    assert_eq!(b.len(), a.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(data_hash(x), data_hash(y), "{}", y.display());
    }
    (a, b)
}

/// Start `pfem run` of the small scene with `count` steps in a new folder and
/// SIGKILL it as soon as step-0003.h5 appears. `None` when it finished first.
fn killed_run(count: u32) -> Option<(tempfile::TempDir, u32)> {
    killed_run_of(&small_with("steps", "count", &count.to_string()), count)
}

/// [`killed_run`] of the scene `text` of `count` steps.
pub fn killed_run_of(text: &str, count: u32) -> Option<(tempfile::TempDir, u32)> {
    let d = scene_dir(text);
    let p = d.path();
    let run_dir = p.join("killed");
    let mut child = spawn(p, &["run", "scene.toml", "-o", "killed", "-q"]);
    let third = run_dir.join("step-0003.h5");
    let deadline = Instant::now() + Duration::from_secs(120);
    let finished = loop {
        if exists(&third) {
            break false;
        }
        if child.try_wait().unwrap().is_some() {
            break true;
        }
        assert!(Instant::now() < deadline, "pfem run made no progress");
        std::thread::sleep(Duration::from_micros(500));
    };
    child.kill().unwrap();
    let status = child.wait().unwrap();
    let done = step_files(&run_dir).len() as u32;
    if finished || status.signal() != Some(libc::SIGKILL) || done == count + 1 {
        return None; // it finished first
    }
    assert!(done >= 4, "steps 0..=3 exist");
    eprintln!("killed pfem run of {count} steps after {done} step files");
    Some((d, done))
}

#[test]
fn killed_run_resumes_to_the_uninterrupted_result() {
    for count in [12u32, 48, 192] {
        let Some((d, done)) = killed_run(count) else { continue };
        let p = d.path();
        let run_dir = p.join("killed");
        let r = pfem(p, &["resume", "killed", "-q", "--json"]).ok();
        let o: serde_json::Value = serde_json::from_str(&r.stdout).unwrap();
        assert_eq!(o["last_step"], count);
        assert_eq!(o["resumed_from"], done - 1);

        let (a, b) = same_as_uninterrupted(p, &run_dir, count);
        let r = pfem(
            p,
            &[
                "diff",
                a.last().unwrap().to_str().unwrap(),
                b.last().unwrap().to_str().unwrap(),
            ],
        );
        assert_eq!(r.code, 0, "{}{}", r.stdout, r.stderr);
        return;
    }
    panic!("pfem run always finished before it could be killed");
}

/// A J2 run (issue 16, docs/method.md §12.5) killed after a few steps and
/// resumed is bit-identical to the uninterrupted run: the plastic history
/// the next steps need (`/particles/log_be`, `/particles/eps_p`,
/// `/transfer/be`, `/transfer/eps_p`) is all in the step file.
#[test]
fn killed_j2_run_resumes_bit_identical_with_its_history() {
    let j2 = |count: u32| {
        let t = small_with("steps", "count", &count.to_string());
        let t = t.replace(
            "model = \"neo-hooke\"",
            "model = \"j2\"\nyield_stress = 30.0\nhardening = 200.0\nsaturation_stress = 45.0\nsaturation_exponent = 8.0",
        );
        assert!(t.contains("\"j2\""), "{t}");
        t
    };
    for count in [12u32, 48, 192] {
        let Some((d, done)) = killed_run_of(&j2(count), count) else {
            continue;
        };
        let p = d.path();
        let run_dir = p.join("killed");
        pfem(p, &["resume", "killed", "-q"]).ok();
        let (a, _) = same_as_uninterrupted(p, &run_dir, count);
        let last = read(a.last().unwrap());
        let eps = last.f64s("/gauss/eps_p").unwrap();
        assert!(eps.iter().any(|&e| e > 0.0), "the run yields");
        assert!(last.has("/particles/log_be") && last.has("/transfer/be"));
        eprintln!("J2 run of {count} steps killed after {done} step files, resumed bit-identical");
        return;
    }
    panic!("pfem run always finished before it could be killed");
}

/// After a kill and a resume, `summary.jsonl` has one line per step file,
/// each step once (src/pipeline/run.rs documents "one JSON line per finished step").
#[test]
fn killed_run_summary_has_every_step_once() {
    for count in [12u32, 48, 192] {
        let Some((d, _)) = killed_run(count) else { continue };
        let p = d.path();
        pfem(p, &["resume", "killed", "-q"]).ok();
        let text = fs::read_to_string(p.join("killed/summary.jsonl")).unwrap();
        let steps: Vec<u64> = text
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap_or_else(|e| panic!("bad line {l:?}: {e}"))["step"]
                    .as_u64()
                    .unwrap()
            })
            .collect();
        assert_eq!(
            steps,
            (1..=count as u64).collect::<Vec<_>>(),
            "summary.jsonl steps after kill + resume"
        );
        return;
    }
    panic!("pfem run always finished before it could be killed");
}

/// Step files are written on a second thread while the next step computes: a
/// write that fails stops the run with exit 4 after the steps before it are
/// on disk, and a resume then equals an uninterrupted run.
#[test]
fn failed_step_write_stops_the_run_with_exit_4_and_resume_recovers() {
    let d = scene_dir(SMALL);
    let p = d.path();
    fs::create_dir_all(p.join("run/step-0002.h5")).unwrap(); // the rename onto a folder fails
    let r = pfem(p, &["run", "scene.toml", "-o", "run", "-q"]);
    assert_error(&r, 4, &["step-0002.h5"]);
    let steps: Vec<u32> = pfem::pipeline::run::step_files(&p.join("run"))
        .into_iter()
        .map(|(k, _)| k)
        .collect();
    assert_eq!(steps, vec![0, 1], "step 1 is complete, step 2 failed, nothing after it");
    let lines = fs::read_to_string(p.join("run/summary.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 1, "one summary line per complete step: {lines}");
    fs::remove_dir(p.join("run/step-0002.h5")).unwrap();
    pfem(p, &["resume", "run"]).ok();
    pfem(p, &["run", "scene.toml", "-o", "ref"]).ok();
    assert_eq!(
        data_hash(&p.join("run/step-0004.h5")),
        data_hash(&p.join("ref/step-0004.h5"))
    );
}
