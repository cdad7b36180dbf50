//! What `pfem run`, `pfem resume`, `pfem archive` and `pfem separation` trust
//! in a run folder (the reliability review's F1–F6, F9, F12–F15): the lock,
//! the checks that make step files one run, the summary, the stop marker,
//! `resume --set`, the exit codes of unwritable folders. Every test goes
//! through the real binary on the small scene; each resume is compared with
//! an uninterrupted run by data hash (bit-identical).

use std::fs;
use std::io::Write;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::support::*;

const BAD_INPUT: i32 = 2;
const NUMERICAL: i32 = 3;
const WRITE_FAILED: i32 = 4;

fn steps(dir: &Path) -> Vec<u32> {
    pfem::pipeline::run::step_files(dir)
        .into_iter()
        .map(|(k, _)| k)
        .collect()
}

fn summary_steps(dir: &Path) -> Vec<u64> {
    fs::read_to_string(dir.join("summary.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap()["step"].as_u64().unwrap())
        .collect()
}

/// A folder with the small scene of `count` steps and its uninterrupted run `base`.
fn with_base(count: u32) -> tempfile::TempDir {
    let d = scene_dir(&small_with("steps", "count", &count.to_string()));
    pfem(d.path(), &["run", "scene.toml", "-o", "base", "-q"]).ok();
    d
}

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for e in fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.path().is_dir() {
            copy_dir(&e.path(), &to.join(e.file_name()));
        } else {
            fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

/// Every step file of `run` has the data hash of the same step of `base`.
#[track_caller]
fn same_as_base(p: &Path, run: &str, count: u32) {
    assert_eq!(steps(&p.join(run)), (0..=count).collect::<Vec<_>>());
    for k in 0..=count {
        let name = format!("step-{k:04}.h5");
        assert_eq!(
            data_hash(&p.join(run).join(&name)),
            data_hash(&p.join("base").join(&name)),
            "{run}/{name}"
        );
    }
}

/// Hold `RUN/.lock` as a running pfem would, naming a made-up holder.
fn hold_lock(dir: &Path) -> fs::File {
    let mut f = fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(true)
        .open(dir.join(".lock"))
        .unwrap();
    use std::os::fd::AsRawFd;
    // The lock pfem takes (flock, as std's File::try_lock), on a close-on-exec descriptor.
    assert_eq!(unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) }, 0);
    writeln!(f, "pid 4242 on testhost (pfem run test.toml -o run)").unwrap();
    f
}

// ------------------------------------------------------------------- F3

/// F3: `run` and `resume` take the folder's lock; while another process
/// holds it, both are refused with exit 2 naming the holder, and nothing in
/// the folder changes.
#[test]
fn f3_a_held_lock_refuses_run_and_resume() {
    let d = scene_dir(SMALL);
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "run", "-q", "--until", "2"]).ok();
    let lock = hold_lock(&p.join("run"));
    let before = listing(&p.join("run"));
    let r = pfem(p, &["resume", "run", "-q"]);
    assert_error(
        &r,
        BAD_INPUT,
        &["run: in use by pid 4242 on testhost (pfem run test.toml -o run)"],
    );
    assert_eq!(listing(&p.join("run")), before);

    // A new run into a locked (empty) folder: refused before it writes step 0.
    fs::create_dir(p.join("fresh")).unwrap();
    let lock2 = hold_lock(&p.join("fresh"));
    let r = pfem(p, &["run", "scene.toml", "-o", "fresh", "-q"]);
    assert_error(&r, BAD_INPUT, &["fresh: in use by pid 4242 on testhost"]);
    assert!(steps(&p.join("fresh")).is_empty());

    // Released: both go on, the lock file is gone after them.
    drop((lock, lock2));
    pfem(p, &["resume", "run", "-q"]).ok();
    pfem(p, &["run", "scene.toml", "-o", "fresh", "-q"]).ok();
    assert_eq!(steps(&p.join("run")), [0, 1, 2, 3, 4]);
    assert_eq!(steps(&p.join("fresh")), [0, 1, 2, 3, 4]);
    assert!(!p.join("run/.lock").exists() && !p.join("fresh/.lock").exists());
}

/// F3 with a real holder: a `resume` while `run` computes is refused, naming
/// the run's pid and command; the kill of the run releases the lock.
#[test]
fn f3_resume_while_run_writes_is_refused() {
    let d = scene_dir(&small_with("steps", "count", "5000"));
    let p = d.path();
    let mut child = spawn(p, &["run", "scene.toml", "-o", "run", "-q"]);
    let deadline = Instant::now() + Duration::from_secs(120);
    while !p.join("run/step-0001.h5").exists() {
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        assert!(Instant::now() < deadline, "the run made no progress");
        std::thread::sleep(Duration::from_millis(2));
    }
    let r = pfem(p, &["resume", "run", "-q"]);
    let r2 = pfem(p, &["run", "scene.toml", "-o", "run", "-q"]);
    child.kill().unwrap();
    child.wait().unwrap();
    assert_error(
        &r,
        BAD_INPUT,
        &[
            &format!("run: in use by pid {} on ", child.id()),
            "run scene.toml -o run -q)",
        ],
    );
    // A second run into the same folder never mixes its steps in.
    assert_eq!(r2.code, BAD_INPUT, "{}", r2.stderr);
    // The killed run left its lock file, but not the lock.
    let last = *steps(&p.join("run")).last().unwrap();
    let until = (last + 1).to_string();
    pfem(p, &["resume", "run", "-q", "--until", &until]).ok();
    assert_eq!(*steps(&p.join("run")).last().unwrap(), last + 1);
}

// ------------------------------------------------------------ F4, F5

/// F5: a detect-stage file as the last step ("redo the last step by hand")
/// is not resumed from: a warning names it, the resume starts one step
/// earlier and ends bit-identical to the uninterrupted run.
#[test]
fn f5_resume_skips_a_detect_file_named_as_the_last_step() {
    let d = with_base(8);
    let p = d.path();
    copy_dir(&p.join("base"), &p.join("c"));
    fs::remove_file(p.join("c/step-0008.h5")).unwrap();
    pfem(p, &["detect", "c/step-0007.h5", "-o", "c/step-0008.h5"]).ok();
    let r = pfem(p, &["resume", "c", "-q", "--json"]).ok();
    assert!(
        r.stderr
            .contains("c/step-0008.h5: it is the output of 'detect', not of 'project'"),
        "{}",
        r.stderr
    );
    let o: Value = serde_json::from_str(&r.stdout).unwrap();
    assert_eq!(o["resumed_from"], 7);
    same_as_base(p, "c", 8);
    assert_eq!(summary_steps(&p.join("c")), (1..=8).collect::<Vec<_>>());
}

/// F5: an earlier step copied under a later name (`/@step` 2 as step 5).
#[test]
fn f5_resume_skips_an_earlier_step_copied_under_a_later_name() {
    let d = with_base(8);
    let p = d.path();
    copy_dir(&p.join("base"), &p.join("c"));
    for k in 6..=8 {
        fs::remove_file(p.join(format!("c/step-{k:04}.h5"))).unwrap();
    }
    fs::copy(p.join("c/step-0002.h5"), p.join("c/step-0005.h5")).unwrap();
    let r = pfem(p, &["resume", "c", "-q", "--json"]).ok();
    assert!(
        r.stderr
            .contains("c/step-0005.h5: it holds step 2 (/@step), not step 5"),
        "{}",
        r.stderr
    );
    assert_eq!(serde_json::from_str::<Value>(&r.stdout).unwrap()["resumed_from"], 4);
    same_as_base(p, "c", 8);
}

/// F5: the init file copied as a later step.
#[test]
fn f5_resume_skips_an_init_file_named_as_a_step() {
    let d = with_base(8);
    let p = d.path();
    copy_dir(&p.join("base"), &p.join("c"));
    for k in 5..=8 {
        fs::remove_file(p.join(format!("c/step-{k:04}.h5"))).unwrap();
    }
    fs::copy(p.join("c/step-0000.h5"), p.join("c/step-0004.h5")).unwrap();
    let r = pfem(p, &["resume", "c", "-q", "--json"]).ok();
    assert!(
        r.stderr
            .contains("c/step-0004.h5: it is the output of 'init', not of 'project'"),
        "{}",
        r.stderr
    );
    assert_eq!(serde_json::from_str::<Value>(&r.stdout).unwrap()["resumed_from"], 3);
    same_as_base(p, "c", 8);
}

/// F5: the last step taken from another run of the same scene that differs
/// only in a key `resume --set` may change: its scene passes, but it was not
/// computed from this folder's step before it (the hash chain).
#[test]
fn f5_resume_skips_a_step_of_another_run() {
    let d = with_base(8);
    let p = d.path();
    pfem(
        p,
        &["run", "scene.toml", "-o", "other", "-q", "--set", "solver.max_iter=20"],
    )
    .ok();
    copy_dir(&p.join("base"), &p.join("c"));
    fs::copy(p.join("other/step-0008.h5"), p.join("c/step-0008.h5")).unwrap();
    let r = pfem(p, &["resume", "c", "-q", "--json"]).ok();
    assert!(
        r.stderr
            .contains("c/step-0008.h5: it was not computed from step-0007.h5"),
        "{}",
        r.stderr
    );
    assert_eq!(serde_json::from_str::<Value>(&r.stdout).unwrap()["resumed_from"], 7);
    same_as_base(p, "c", 8);
}

/// F4: a last step whose data no longer match its recorded hash (a changed
/// value of `/particles/F`, as a flipped bit would leave it) is skipped.
#[test]
fn f4_resume_skips_a_damaged_last_step() {
    let d = with_base(8);
    let p = d.path();
    copy_dir(&p.join("base"), &p.join("c"));
    fs::remove_file(p.join("c/step-0008.h5")).unwrap();
    edit(&p.join("base/step-0007.h5"), &p.join("c/step-0007.h5"), |st| {
        let f = st.data.get_mut("/particles/F").unwrap();
        let pfem::state::Data::F64(a) = f else {
            panic!("F is f64")
        };
        let v = a.iter_mut().nth(5).unwrap();
        *v = f64::from_bits(v.to_bits() ^ 1);
    });
    let r = pfem(p, &["resume", "c", "-q", "--json"]).ok();
    assert!(
        r.stderr.contains("c/step-0007.h5") && r.stderr.contains("data_hash"),
        "{}",
        r.stderr
    );
    assert_eq!(serde_json::from_str::<Value>(&r.stdout).unwrap()["resumed_from"], 6);
    same_as_base(p, "c", 8);
}

// ------------------------------------------------------------------- F9

/// The small scene crushed: load step 3 fails (no convergence after 8 cuts).
fn crushing() -> String {
    SMALL.replace("displace = { uy = 0.8 }", "displace = { uy = -6.0 }")
}

/// F9: a resume that fails before finishing a step changes no file: the
/// summary keeps its bytes and its inode. The message says what to change.
#[test]
fn f9_a_failing_resume_leaves_the_summary_alone() {
    let d = scene_dir(&crushing());
    let p = d.path();
    let r = pfem(p, &["run", "scene.toml", "-o", "run", "-q"]);
    assert_error(
        &r,
        NUMERICAL,
        &[
            "load step 3",
            "steps 0..=2 are complete in run",
            "resume with `pfem resume run --set solver.max_cuts=16",
        ],
    );
    assert!(!r.stderr.contains("`pfem resume`"), "{}", r.stderr);
    let s = p.join("run/summary.jsonl");
    let (bytes, ino) = (fs::read(&s).unwrap(), fs::metadata(&s).unwrap().ino());
    let before = listing(&p.join("run"));
    let r = pfem(p, &["resume", "run", "-q"]);
    assert_error(&r, NUMERICAL, &["load step 3", "--set solver.max_cuts=16"]);
    assert_eq!(fs::read(&s).unwrap(), bytes);
    assert_eq!(fs::metadata(&s).unwrap().ino(), ino, "summary.jsonl was replaced");
    assert_eq!(listing(&p.join("run")), before);
}

/// F9: a resume with nothing to repair appends to the summary in place.
#[test]
fn f9_a_summary_with_nothing_to_repair_is_not_rewritten() {
    let d = scene_dir(SMALL);
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "run", "-q", "--until", "2"]).ok();
    let s = p.join("run/summary.jsonl");
    let (bytes, ino) = (fs::read(&s).unwrap(), fs::metadata(&s).unwrap().ino());
    pfem(p, &["resume", "run", "-q"]).ok();
    assert_eq!(fs::metadata(&s).unwrap().ino(), ino, "summary.jsonl was replaced");
    assert!(fs::read(&s).unwrap().starts_with(&bytes));
    assert_eq!(summary_steps(&p.join("run")), [1, 2, 3, 4]);
}

/// F9: a repair keeps the lines it keeps byte for byte (all digits of every
/// number) and adds the missing one.
#[test]
fn f9_a_repair_keeps_every_digit() {
    let d = scene_dir(SMALL);
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "run", "-q", "--until", "3"]).ok();
    let s = p.join("run/summary.jsonl");
    let text = fs::read_to_string(&s).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let v: Value = serde_json::from_str(lines[0]).unwrap();
    let old = format!("\"max_lambda_C\":{}", v["max_lambda_C"]);
    assert!(lines[0].contains(&old), "{}", lines[0]);
    let first = lines[0].replace(&old, "\"max_lambda_C\":1.0947237253894073");
    // Line 2 lost (a kill between the step file and its line).
    fs::write(&s, format!("{first}\n{}\n", lines[2])).unwrap();
    pfem(p, &["resume", "run", "-q"]).ok();
    let text = fs::read_to_string(&s).unwrap();
    assert!(text.starts_with(&format!("{first}\n")), "{text}");
    assert_eq!(summary_steps(&p.join("run")), [1, 2, 3, 4]);
    let second: Value = serde_json::from_str(text.lines().nth(1).unwrap()).unwrap();
    assert_eq!(second["recovered"], true);
}

// ------------------------------------------------------------------ F12

/// F12: a step pruned with its summary line (a later step is fine): resume
/// goes on from the last step, the summary gets no line for the missing one.
#[test]
fn f12_resume_over_a_pruned_step() {
    let d = with_base(4);
    let p = d.path();
    copy_dir(&p.join("base"), &p.join("c"));
    fs::remove_file(p.join("c/step-0004.h5")).unwrap();
    fs::remove_file(p.join("c/step-0002.h5")).unwrap();
    let s = p.join("c/summary.jsonl");
    let kept: String = fs::read_to_string(&s)
        .unwrap()
        .lines()
        .filter(|l| !l.contains("\"step\":2,") && !l.contains("\"step\":4,"))
        .map(|l| format!("{l}\n"))
        .collect();
    fs::write(&s, kept).unwrap();
    pfem(p, &["resume", "c", "-q"]).ok();
    assert_eq!(summary_steps(&p.join("c")), [1, 3, 4]);
    assert_eq!(
        data_hash(&p.join("c/step-0004.h5")),
        data_hash(&p.join("base/step-0004.h5"))
    );
    // archive and separation refuse the gap, naming the missing file.
    for args in [vec!["archive", "c", "-o", "c.h5"], vec!["separation", "c"]] {
        let r = pfem(p, &args);
        assert_error(
            &r,
            BAD_INPUT,
            &["c/step-0002.h5 is missing: the folder holds 0..=1 and 3..=4"],
        );
    }
    assert!(!p.join("c.h5").exists());
}

/// F12: a stray step file beyond `steps.count`: resume warns and ignores it,
/// archive and separation refuse the folder, naming it.
#[test]
fn f12_a_step_beyond_the_count() {
    let d = with_base(4);
    let p = d.path();
    copy_dir(&p.join("base"), &p.join("c"));
    fs::remove_file(p.join("c/step-0004.h5")).unwrap();
    fs::copy(p.join("c/step-0003.h5"), p.join("c/step-9999.h5")).unwrap();
    let r = pfem(p, &["resume", "c", "-q"]).ok();
    assert!(
        r.stderr.contains("c/step-9999.h5 is beyond steps.count = 4"),
        "{}",
        r.stderr
    );
    assert_eq!(
        data_hash(&p.join("c/step-0004.h5")),
        data_hash(&p.join("base/step-0004.h5"))
    );
    for args in [vec!["archive", "c", "-o", "c.h5"], vec!["separation", "c"]] {
        let r = pfem(p, &args);
        assert_error(&r, BAD_INPUT, &["c/step-9999.h5 is beyond steps.count = 4"]);
    }
}

// ------------------------------------------------------------------- F2

/// F2: a step of another run copied into a folder, an edited value, edited
/// particle ids: `separation` and `archive` refuse with exit 2 naming the file.
#[test]
fn f2_separation_and_archive_refuse_a_mixed_folder() {
    let d = with_base(4);
    let p = d.path();
    pfem(
        p,
        &["run", "scene.toml", "-o", "other", "-q", "--set", "particles.width=6.0"],
    )
    .ok();
    let check = |needles: &[&str]| {
        for args in [vec!["archive", "c", "-o", "c.h5"], vec!["separation", "c"]] {
            assert_error(&pfem(p, &args), BAD_INPUT, needles);
        }
        assert!(!p.join("c.h5").exists());
    };
    copy_dir(&p.join("base"), &p.join("c"));
    fs::copy(p.join("other/step-0002.h5"), p.join("c/step-0002.h5")).unwrap();
    check(&["c/step-0002.h5", "its scene is not the run's", "[particles]"]);

    // An edited value (the data hash no longer matches).
    fs::copy(p.join("base/step-0002.h5"), p.join("c/step-0002.h5")).unwrap();
    pfem(p, &["archive", "c", "-o", "c.h5"]).ok();
    fs::remove_file(p.join("c.h5")).unwrap();
    edit(&p.join("base/step-0003.h5"), &p.join("c/step-0003.h5"), |st| {
        let pfem::state::Data::F64(a) = st.data.get_mut("/particles/x").unwrap() else {
            panic!("x is f64")
        };
        *a.iter_mut().next().unwrap() += 1e-3;
    });
    check(&["c/step-0003.h5", "data_hash"]);

    // Particle ids changed consistently (the hash restamped).
    edit_rehashed(&p.join("base/step-0003.h5"), &p.join("c/step-0003.h5"), |st| {
        let pfem::state::Data::I64(a) = st.data.get_mut("/particles/id").unwrap() else {
            panic!("id is i64")
        };
        a.iter_mut().for_each(|v| *v += 100);
    });
    check(&["c/step-0003.h5", "/particles/id", "step-0002.h5"]);
}

// ------------------------------------------------------------------- F13

/// F13: the detection of an interrupted step (a killed `--keep-stages` run:
/// `stages/step-0004-detect.h5` without `step-0004.h5`) is not a step of
/// the separation analysis; it is only when the run recorded that it stopped
/// because the body came apart (`stopped.json`).
#[test]
fn f13_separation_counts_a_stop_detection_only_after_a_stop() {
    // The small scene pulled apart: it comes apart before load step 4.
    let d = scene_dir(&SMALL.replace("uy = 0.8", "uy = 4.8"));
    let p = d.path();
    let r = pfem(p, &["run", "scene.toml", "-o", "run", "-q", "--keep-stages", "--json"]).ok();
    assert!(
        r.stderr.contains("the body has come apart before load step 4"),
        "{}",
        r.stderr
    );
    let o: Value = serde_json::from_str(&r.stdout).unwrap();
    assert!(o["stopped"].as_str().unwrap().contains("come apart"));
    let marker: Value = serde_json::from_str(&fs::read_to_string(p.join("run/stopped.json")).unwrap()).unwrap();
    assert_eq!(marker["reason"], "came_apart");
    assert_eq!(marker["step"], 4);
    assert!(marker["message"].as_str().unwrap().contains("kept steps 0..=3"));
    let rows = |dir: &str| -> Vec<u64> {
        let r = pfem(p, &["separation", dir, "--json"]).ok();
        let v: Value = serde_json::from_str(&r.stdout).unwrap();
        v["steps"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["step"].as_u64().unwrap())
            .collect()
    };
    assert_eq!(rows("run"), [1, 2, 3, 4], "the stopping detection is analysed");

    // As a killed run leaves it: a detection under stages/, no marker.
    copy_dir(&p.join("run"), &p.join("killed"));
    fs::remove_file(p.join("killed/stopped.json")).unwrap();
    assert_eq!(rows("killed"), [1, 2, 3]);

    // A resume writes the marker again when the body comes apart again, and
    // removes it once it has finished a step.
    pfem(p, &["resume", "run", "-q"]).ok();
    assert!(p.join("run/stopped.json").exists());
    let d2 = scene_dir(SMALL);
    let p2 = d2.path();
    pfem(p2, &["run", "scene.toml", "-o", "run", "-q", "--until", "2"]).ok();
    fs::write(p2.join("run/stopped.json"), marker.to_string()).unwrap();
    pfem(p2, &["resume", "run", "-q"]).ok();
    assert!(!p2.join("run/stopped.json").exists());
}

/// F13 with a real kill of a `--keep-stages` run: whatever step it was
/// killed in, `separation` ends at the last complete step file.
#[test]
fn f13_separation_of_a_killed_keep_stages_run() {
    let d = scene_dir(&small_with("steps", "count", "400"));
    let p = d.path();
    for attempt in 0..20 {
        let run = format!("run{attempt}");
        let mut child = spawn(p, &["run", "scene.toml", "-o", &run, "-q", "--keep-stages"]);
        let deadline = Instant::now() + Duration::from_secs(120);
        while !p.join(&run).join("step-0003.h5").exists() {
            assert!(child.try_wait().unwrap().is_none(), "the run ended early");
            assert!(Instant::now() < deadline, "the run made no progress");
            std::thread::sleep(Duration::from_micros(300));
        }
        std::thread::sleep(Duration::from_millis(attempt as u64 % 7));
        child.kill().unwrap();
        child.wait().unwrap();
        let last = *steps(&p.join(&run)).last().unwrap();
        let next: PathBuf = p.join(&run).join(format!("stages/step-{:04}-detect.h5", last + 1));
        if !next.exists() {
            continue; // killed between a step file and the next detection
        }
        let r = pfem(p, &["separation", &run, "--json"]).ok();
        let v: Value = serde_json::from_str(&r.stdout).unwrap();
        let rows: Vec<u64> = v["steps"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["step"].as_u64().unwrap())
            .collect();
        assert_eq!(rows, (1..=last as u64).collect::<Vec<_>>());
        return;
    }
    panic!("no kill landed after a detection of an unfinished step");
}

// ------------------------------------------------------ resume --set

/// `resume --set` mends a Newton failure: the run with one Newton iteration
/// and no cut fails in step 1 (exit 3, the message names the keys to
/// change); a resume with `solver.max_iter=25` finishes, and equals a run
/// started with that setting bit for bit. The keys that cannot change are
/// refused before anything is done.
#[test]
fn resume_set_mends_a_newton_failure() {
    let d = scene_dir(SMALL);
    let p = d.path();
    let r = pfem(
        p,
        &[
            "run",
            "scene.toml",
            "-o",
            "run",
            "-q",
            "--set",
            "solver.max_iter=1",
            "--set",
            "solver.max_cuts=0",
        ],
    );
    assert_error(
        &r,
        NUMERICAL,
        &[
            "load step 1",
            "no convergence in 1 iterations",
            "steps 0..=0 are complete in run",
            "`pfem resume run --set solver.max_cuts=4 --set solver.max_iter=2`",
        ],
    );

    let before = listing(&p.join("run"));
    for (set, needles) in [
        (
            "material.mu=3",
            &[
                "resume --set material.mu=3",
                "'material.mu' cannot change mid-run",
                "solver.tol, solver.max_iter, solver.max_cuts, output.fields",
            ][..],
        ),
        (
            "steps.count=8",
            &["steps.count cannot change mid-run", "t = k/count"][..],
        ),
        ("solver.max_cuts=99", &["solver.max_cuts", "must be <= 60"][..]),
        ("solver.max_iter", &["expected KEY=VALUE"][..]),
    ] {
        let r = pfem(p, &["resume", "run", "-q", "--set", set]);
        assert_error(&r, BAD_INPUT, needles);
        assert_eq!(listing(&p.join("run")), before, "--set {set} changed the folder");
    }

    pfem(
        p,
        &["resume", "run", "-q", "--set", "solver.max_iter=25", "--until", "2"],
    )
    .ok();
    let scene = pfem::pipeline::scene_of(&read(&p.join("run/step-0002.h5"))).unwrap();
    assert_eq!((scene.solver.max_iter, scene.solver.max_cuts), (25, 0));
    let info = pfem(p, &["info", "--json", "run/step-0001.h5"]).ok();
    assert!(
        info.stdout.contains("resume_set"),
        "the overrides are in the provenance"
    );
    // A later resume accepts the steps written with the changed scene.
    let r = pfem(p, &["resume", "run", "-q", "--json"]).ok();
    assert!(!r.stderr.contains("warning"), "{}", r.stderr);
    assert_eq!(serde_json::from_str::<Value>(&r.stdout).unwrap()["resumed_from"], 2);

    pfem(
        p,
        &[
            "run",
            "scene.toml",
            "-o",
            "ref",
            "-q",
            "--set",
            "solver.max_iter=25",
            "--set",
            "solver.max_cuts=0",
        ],
    )
    .ok();
    for k in 1..=4 {
        let name = format!("step-{k:04}.h5");
        assert_eq!(
            data_hash(&p.join("run").join(&name)),
            data_hash(&p.join("ref").join(&name))
        );
    }
    assert_eq!(summary_steps(&p.join("run")), [1, 2, 3, 4]);
}

// ------------------------------------------------------------ F1, F15

/// F1: a scene in which nothing loads the body (here: only a fixed set)
/// stops after step 0 with exit 0 and says why; `--json` reports it.
#[test]
fn f1_a_run_where_nothing_loads_stops_at_step_0() {
    let text = SMALL.replace("[[bc]]\non = \"top\"\ndisplace = { uy = 0.8 }", "");
    assert!(!text.contains("displace"));
    let d = scene_dir(&text);
    let p = d.path();
    let r = pfem(p, &["run", "scene.toml", "-o", "run", "--json"]).ok();
    assert!(
        r.stderr.contains("pfem: nothing loads the body")
            && r.stderr
                .contains("step-0000.h5 holds the particles; use pfem detect/mesh for its alpha shape"),
        "{}",
        r.stderr
    );
    let o: Value = serde_json::from_str(&r.stdout).unwrap();
    assert_eq!(o["last_step"], 0);
    assert!(o["stopped"].as_str().unwrap().starts_with("nothing loads the body"));
    assert_eq!(steps(&p.join("run")), [0]);
    pfem(p, &["validate", "run/step-0000.h5"]).ok();
    // A resume says the same.
    let r = pfem(p, &["resume", "run", "-q"]).ok();
    assert!(r.stderr.contains("nothing loads the body"), "{}", r.stderr);
}

/// F1 without any `[[bc]]` (the alpha-shape-only workflow). Needs the fix
/// that makes `init` write an empty `/sets` (another branch): until then
/// `pfem validate` of step 0 fails here.
#[test]
fn f1_a_scene_without_bc_runs_to_a_valid_step_0() {
    let text = SMALL.split("[[bc]]").next().unwrap().to_string();
    let d = scene_dir(&text);
    let p = d.path();
    let r = pfem(p, &["run", "scene.toml", "-o", "run", "-q", "--json"]).ok();
    assert!(r.stderr.contains("nothing loads the body"), "{}", r.stderr);
    assert_eq!(steps(&p.join("run")), [0]);
    pfem(p, &["validate", "run/step-0000.h5"]).ok();
    pfem(p, &["detect", "run/step-0000.h5", "-o", "d.h5"]).ok();
    pfem(p, &["mesh", "d.h5", "-o", "m.h5"]).ok();
}

/// F15: `pfem run -o` into a folder that holds a `summary.jsonl` (and no
/// step files) is refused; the summary stays.
#[test]
fn f15_run_does_not_delete_an_existing_summary() {
    let d = scene_dir(SMALL);
    let p = d.path();
    fs::create_dir(p.join("run")).unwrap();
    fs::write(p.join("run/summary.jsonl"), "{\"step\":1}\n").unwrap();
    let before = listing(p);
    let r = pfem(p, &["run", "scene.toml", "-o", "run", "-q"]);
    assert_error(
        &r,
        BAD_INPUT,
        &["run/summary.jsonl", "remove it or choose another folder"],
    );
    assert_eq!(listing(p), before);
}

// ------------------------------------------------------------ F6, F14

/// F14: a run folder that cannot be created is exit 4 (the output could not
/// be written), and nothing is left behind.
#[test]
fn f14_an_uncreatable_run_folder_is_exit_4() {
    let d = scene_dir(SMALL);
    let p = d.path();
    fs::write(p.join("file"), "x").unwrap();
    let before = listing(p);
    for out in ["file", "file/run", "/proc/pfem-run-test"] {
        let r = pfem(p, &["run", "scene.toml", "-o", out, "-q"]);
        assert_error(&r, WRITE_FAILED, &[out, "cannot create the run folder"]);
        assert_eq!(listing(p), before);
    }
}

/// F6: a run folder whose name is not UTF-8. Needs `command_line` to use
/// `args_os` (another branch): until then pfem panics, but before it
/// creates the folder.
#[test]
fn f6_run_into_a_non_utf8_folder() {
    use std::os::unix::ffi::OsStrExt;
    let d = scene_dir(SMALL);
    let p = d.path();
    let name = std::ffi::OsStr::from_bytes(b"run\xff");
    let out = with_h5(|| {
        std::process::Command::new(PFEM)
            .current_dir(p)
            .arg("run")
            .arg("scene.toml")
            .arg("-o")
            .arg(name)
            .arg("-q")
            .output()
            .unwrap()
    });
    if !out.status.success() {
        assert!(!p.join(name).exists(), "a failed run left its folder behind");
    }
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(steps(&p.join(name)), [0, 1, 2, 3, 4]);
}

/// `pfem run` hashes each step file on its writer thread and writes the hash
/// into the file (`State::write_as_replacing`): every step file's
/// `/provenance@data_hash` is the hash of its data, each step's detect
/// record names the previous step file's hash as its input, and the files
/// are those of a run that keeps its stages (which hashes every state on
/// the main thread) and of the stage commands' chain, data hash for data
/// hash.
#[test]
fn step_files_hashed_on_the_writer_thread_chain_the_run() {
    let d = scene_dir(&small_with("steps", "count", "3"));
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "r", "-q"]).ok();
    pfem(p, &["run", "scene.toml", "-o", "k", "-q", "--keep-stages"]).ok();
    let last = chain(p, 3);
    for k in 0..=3u32 {
        let name = format!("step-{k:04}.h5");
        let f = p.join("r").join(&name);
        let st = read(&f);
        assert_eq!(data_hash(&f), st.data_hash(), "{name}: the recorded hash is its data's");
        assert_eq!(data_hash(&f), data_hash(&p.join("k").join(&name)), "{name}");
        if k == 3 {
            assert_eq!(data_hash(&f), data_hash(&last), "{name}: the stage commands' file");
        }
        if k > 0 {
            let before = data_hash(&p.join("r").join(format!("step-{:04}.h5", k - 1)));
            let h = pfem::state::provenance::history(&st);
            assert_eq!(h[0]["stage"], "detect", "{name}");
            assert_eq!(
                h[0]["input_hash"].as_str(),
                Some(before.as_str()),
                "{name}: detect's input"
            );
            assert_eq!(
                pfem::state::provenance::step_input_hash(&st).as_deref(),
                Some(before.as_str()),
                "{name}"
            );
        }
    }
}
