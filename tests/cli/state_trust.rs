//! What a state file, a run folder and an archive can be trusted for:
//! provenance that does not grow with the run (schema v2) and the history
//! rebuilt from the input hashes (`pfem info RUN`, `pfem info ARCHIVE`);
//! files of schemas v1, v2 and v3 still read, validate, resume and archive
//! (`tests/fixtures/v1-run`, `tests/fixtures/v2-run`, `tests/fixtures/v3-run`:
//! a neo-Hooke run of v4 has the v3 fixture's values exactly), a v2 and a v3 file of
//! the same state diff equal; `extract` checks the step it writes; temporary
//! files of live writers are never removed; FIFOs and archives given as
//! states are refused at once; a non-UTF-8 argument does not panic.

use std::ffi::OsString;
use std::fs;
use std::os::unix::ffi::OsStringExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::support::*;
use pfem::state::provenance;
use serde_json::Value;

const BAD_INPUT: i32 = 2;
/// The schema version this pfem writes.
const CURRENT: i64 = pfem::state::SCHEMA_VERSION;

fn json(r: &Run) -> Value {
    serde_json::from_str(&r.stdout).unwrap_or_else(|e| panic!("stdout is not JSON ({e}):\n{}", r.stdout))
}

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for e in fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

/// No Rust debug text (`Some("...")`, `None`, quoted escapes) in what a user reads.
#[track_caller]
fn no_debug_text(r: &Run) {
    for t in [&r.stdout, &r.stderr] {
        assert!(!t.contains("Some(") && !t.contains("None"), "{t}");
    }
}

/// `pfem run scene.toml -o run -q` of the small scene with steps.count 4.
fn small_run() -> tempfile::TempDir {
    let d = scene_dir(SMALL);
    pfem(d.path(), &["run", "scene.toml", "-o", "run", "-q"]).ok();
    d
}

// ------------------------------------------------------------ schema v1

#[test]
fn v1_run_folder_reads_validates_resumes_and_archives() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    copy_dir(&repo("tests/fixtures/v1-run"), &p.join("run"));
    let step = |k: u32| p.join(format!("run/step-{k:04}.h5"));
    for k in 0..=2 {
        let f = step(k);
        let st = read(&f);
        assert_eq!(st.attr_i64("/", "schema_version"), Some(1), "the fixture is of v1");
        let r = pfem(p, &["validate", f.to_str().unwrap()]).ok();
        assert!(r.stderr.contains("valid pfem-state v1"), "{}", r.stderr);
        let j = json(&pfem(p, &["info", "--json", f.to_str().unwrap()]).ok());
        assert_eq!(j["schema_version"], 1);
        // v1: every record of the run so far, with the steps inferred.
        let h = j["provenance"].as_array().unwrap();
        assert_eq!(h.len(), 1 + 4 * k as usize);
        assert_eq!(h.last().unwrap()["step"], k);
        if k > 0 {
            assert_eq!(
                provenance::step_input_hash(&st).unwrap(),
                data_hash(&step(k - 1)),
                "v1 step {k} chains to step {}",
                k - 1
            );
        }
    }
    let j = json(&pfem(p, &["info", "--json", "run"]).ok());
    assert_eq!(j["chain_complete"], true, "{j}");
    assert_eq!(j["history"].as_array().unwrap().len(), 1 + 2 * 4);

    // Resume writes steps 3 and 4 in the current version, chained to the v1 step 2.
    let r = pfem(p, &["resume", "run", "-q"]).ok();
    no_debug_text(&r);
    for k in 3..=4 {
        let st = read(&step(k));
        assert_eq!(st.attr_i64("/", "schema_version"), Some(CURRENT));
        assert_eq!(provenance::history(&st).len(), 4, "step {k}: its own records only");
        assert_eq!(provenance::step_input_hash(&st).unwrap(), data_hash(&step(k - 1)));
        pfem(p, &["validate", step(k).to_str().unwrap()]).ok();
    }
    let j = json(&pfem(p, &["info", "--json", "run"]).ok());
    assert_eq!(j["chain_complete"], true, "{j}");
    assert_eq!(j["steps_held"], "0..=4");
    let h = j["history"].as_array().unwrap();
    assert_eq!(h.len(), 1 + 4 * 4);
    for w in h.windows(2) {
        assert_eq!(w[1]["input_hash"], w[0]["data_hash"], "one chain across v1 and v2");
    }

    // The archive holds both versions; both extract, valid and intact.
    pfem(p, &["archive", "run", "-o", "a.h5"]).ok();
    pfem(p, &["validate", "a.h5"]).ok();
    for (k, v) in [(1, 1), (4, CURRENT)] {
        let out = format!("x{k}.h5");
        pfem(p, &["extract", "a.h5", "--step", &k.to_string(), "-o", &out]).ok();
        assert_eq!(read(&p.join(&out)).attr_i64("/", "schema_version"), Some(v));
        assert_eq!(data_hash(&p.join(&out)), data_hash(&step(k)));
        pfem(p, &["validate", &out]).ok();
    }
    let j = json(&pfem(p, &["info", "--json", "a.h5"]).ok());
    assert_eq!(
        (j["kind"].as_str(), j["chain_complete"].as_bool()),
        (Some("archive"), Some(true))
    );
    assert_eq!(j["history"].as_array().unwrap().len(), 1 + 4 * 4);
    // A v1 step file is a stage input as before.
    pfem(p, &["detect", step(2).to_str().unwrap(), "-o", "d.h5"]).ok();
    pfem(p, &["mesh", "d.h5", "-o", "m.h5"]).ok();
    let j = json(&pfem(p, &["info", "--json", "m.h5"]).ok());
    let stages: Vec<&str> = j["provenance"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["stage"].as_str().unwrap())
        .collect();
    assert_eq!(stages, ["detect", "mesh"]);
}

// ------------------------------------------------------------ schema v2

/// The shape of a dataset of a file.
fn shape(f: &Path, path: &str) -> Vec<usize> {
    read(f).get(path).unwrap_or_else(|| panic!("{path}")).shape().to_vec()
}

/// Positions and deformation gradients of two states of the same step agree
/// to 1e-8: the same answer to the Newton tolerance (relative residual 1e-10
/// on the small scene).
fn assert_close_motion(a: &pfem::state::State, b: &pfem::state::State, what: &str) {
    let (xa, xb) = (a.points("/particles/x").unwrap(), b.points("/particles/x").unwrap());
    assert_eq!(xa.len(), xb.len(), "{what}");
    for (p, q) in xa.iter().zip(&xb) {
        for c in 0..2 {
            assert!(
                (p[c] - q[c]).abs() <= 1e-8 * (1.0 + q[c].abs()),
                "{what}: x {p:?} vs {q:?}"
            );
        }
    }
    for t in ["/particles/F", "/gauss/F"] {
        let (fa, fb) = (a.tensors(t).unwrap(), b.tensors(t).unwrap());
        assert_eq!(fa.len(), fb.len(), "{what} {t}");
        for (m, n) in fa.iter().zip(&fb) {
            assert!((m - n).abs().max() <= 1e-8, "{what} {t}: {m:?} vs {n:?}");
        }
    }
}

/// The v2 fixture (tensors `n x 2 x 2`) reads, validates against v2, compares
/// equal to the same steps written as v3 (`pfem diff` at zero tolerance),
/// resumes into v3 files that agree with an uninterrupted v3 run, and
/// archives and extracts with its layout kept.
///
/// The fixture was written before the Newton predictor (docs/method.md §4.6),
/// which changes a step's answer within the Newton tolerance from step 2 on
/// (step 1 never has a predicted start): steps 0 and 1 are compared bit for
/// bit, the later ones to the tolerance (positions and tensors to 1e-8; their
/// Newton logs and predictor records differ, as they should).
#[test]
fn v2_run_folder_reads_validates_diffs_resumes_and_archives() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    copy_dir(&repo("tests/fixtures/v2-run"), &p.join("run"));
    fs::copy(repo("tests/fixtures/small.toml"), p.join("small.toml")).unwrap();
    pfem(p, &["run", "small.toml", "-o", "fresh", "-q"]).ok();
    let step = |k: u32| p.join(format!("run/step-{k:04}.h5"));
    let fresh = |k: u32| p.join(format!("fresh/step-{k:04}.h5"));
    let tensors = [
        "/particles/F",
        "/gauss/F",
        "/gauss/F_old",
        "/gauss/stress",
        "/transfer/gauss_F",
    ];
    for k in 0..=2 {
        let (f, g) = (step(k), fresh(k));
        let st = read(&f);
        assert_eq!(st.attr_i64("/", "schema_version"), Some(2), "the fixture is of v2");
        assert_eq!(read(&g).attr_i64("/", "schema_version"), Some(CURRENT));
        let r = pfem(p, &["validate", f.to_str().unwrap()]).ok();
        assert!(r.stderr.contains("valid pfem-state v2"), "{}", r.stderr);
        let r = pfem(p, &["validate", g.to_str().unwrap()]).ok();
        assert!(
            r.stderr.contains(&format!("valid pfem-state v{CURRENT}")),
            "{}",
            r.stderr
        );
        for t in tensors.iter().filter(|t| st.has(t)) {
            let n = shape(&f, t)[0];
            assert_eq!(shape(&f, t), [n, 2, 2], "{t} in v2");
            assert_eq!(shape(&g, t), [n, 4], "{t} in v3");
            // The same values in memory, whichever the layout.
            if k <= 1 {
                assert_eq!(st.tensors(t).unwrap(), read(&g).tensors(t).unwrap(), "step {k} {t}");
            }
        }
        // The data hash covers the shapes and /@schema_version: it differs.
        assert_ne!(data_hash(&f), data_hash(&g));
        if k >= 2 {
            // after the predictor's first step: the same motion to the tolerance
            assert_close_motion(&st, &read(&g), &format!("step {k}"));
            continue;
        }
        // No difference in values, at zero tolerance, either way round.
        for (a, b) in [(&f, &g), (&g, &f)] {
            let r = pfem(
                p,
                &[
                    "diff",
                    "--atol",
                    "0",
                    "--rtol",
                    "0",
                    a.to_str().unwrap(),
                    b.to_str().unwrap(),
                ],
            );
            assert_eq!(r.code, 0, "step {k}:\n{}{}", r.stdout, r.stderr);
        }
    }
    assert!(read(&step(2)).has("/transfer/gauss_F"), "the fixture has every tensor");
    // A v2 file given to a v3 schema check fails on the shape (and vice versa).
    edit(&fresh(2), &p.join("mixed.h5"), |st| {
        st.set_attr("/", "schema_version", pfem::state::Attr::I64(2));
    });
    let r = pfem(p, &["validate", "mixed.h5"]);
    assert_eq!(r.code, 1, "{}{}", r.stdout, r.stderr);
    assert!(
        r.stdout.contains("/particles/F: shape [25, 4], expected [N, 2, 2]"),
        "{}",
        r.stdout
    );

    // Resume: steps 3 and 4 in v3, chained to the v2 step 2, the same answer
    // as the uninterrupted v3 run to the Newton tolerance (the tensors were
    // read the same; the runs differ by the predictor, above).
    resumed_and_archived(
        p,
        2,
        |k, st| {
            assert_eq!(shape(&step(k), "/gauss/F"), [32, 4]);
            assert_close_motion(st, &read(&fresh(k)), &format!("resumed step {k}"));
        },
        // the view of an extracted step shows F as N x 4 (of v2: a flattened copy)
        |k, out| {
            let view = with_h5(|| {
                let h = hdf5::File::open(out).unwrap();
                h.dataset("VTKHDF/body/PointData/F").unwrap().shape()
            });
            assert_eq!(view, [25, 4], "step {k}");
        },
    );
}

/// The run folder `p/run` of an older schema version `older` (steps 0-2)
/// resumed by this pfem: steps 3 and 4 of the current version, chained to
/// the step before by their input hash (`resumed(k, state)` checks their
/// values), the chain complete; its archive validates, and steps 2 (of
/// `older`) and 4 extract as they were, with the data hash of the step
/// file (`extracted(k, file)` checks more).
fn resumed_and_archived(
    p: &Path,
    older: i64,
    resumed: impl Fn(u32, &pfem::state::State),
    extracted: impl Fn(u32, &Path),
) {
    let step = |k: u32| p.join(format!("run/step-{k:04}.h5"));
    pfem(p, &["resume", "run", "-q"]).ok();
    for k in 3..=4 {
        let st = read(&step(k));
        assert_eq!(st.attr_i64("/", "schema_version"), Some(CURRENT));
        assert_eq!(provenance::step_input_hash(&st).unwrap(), data_hash(&step(k - 1)));
        resumed(k, &st);
    }
    let j = json(&pfem(p, &["info", "--json", "run"]).ok());
    assert_eq!(j["chain_complete"], true, "{j}");
    pfem(p, &["archive", "run", "-o", "a.h5"]).ok();
    pfem(p, &["validate", "a.h5"]).ok();
    for (k, v) in [(2, older), (4, CURRENT)] {
        let out = p.join(format!("x{k}.h5"));
        pfem(
            p,
            &["extract", "a.h5", "--step", &k.to_string(), "-o", out.to_str().unwrap()],
        )
        .ok();
        assert_eq!(read(&out).attr_i64("/", "schema_version"), Some(v));
        assert_eq!(data_hash(&out), data_hash(&step(k)));
        extracted(k, &out);
    }
}

// ------------------------------------------------------------ schema v3

/// The run folder `tests/fixtures/<fixture>` of schema version `older`
/// (steps 0-2 of the small scene with `sets`) reads and validates against
/// `older`, and a run of this pfem with the same scene has exactly its
/// values: `pfem diff` at zero tolerance, both ways, for every step file
/// (the data hashes differ by `/@schema_version`). Resumed, it continues
/// into current files equal at zero tolerance to the uninterrupted run,
/// and the archive keeps both versions. `each` checks more of every fresh
/// step file.
fn fixture_equals_a_current_run(fixture: &str, older: i64, sets: &[&str], each: impl Fn(&pfem::state::State)) {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    copy_dir(&repo(&format!("tests/fixtures/{fixture}")), &p.join("run"));
    fs::copy(repo("tests/fixtures/small.toml"), p.join("small.toml")).unwrap();
    let mut args = vec!["run", "small.toml", "-o", "fresh", "-q"];
    for s in sets {
        args.extend(["--set", s]);
    }
    pfem(p, &args).ok();
    let step = |k: u32| p.join(format!("run/step-{k:04}.h5"));
    let fresh = |k: u32| p.join(format!("fresh/step-{k:04}.h5"));
    let same = |a: &Path, b: &Path, what: &str| {
        for (x, y) in [(a, b), (b, a)] {
            let r = pfem(
                p,
                &[
                    "diff",
                    "--atol",
                    "0",
                    "--rtol",
                    "0",
                    x.to_str().unwrap(),
                    y.to_str().unwrap(),
                ],
            );
            assert_eq!(r.code, 0, "{what}:\n{}{}", r.stdout, r.stderr);
        }
    };
    for k in 0..=2 {
        let (f, g) = (step(k), fresh(k));
        assert_eq!(
            read(&f).attr_i64("/", "schema_version"),
            Some(older),
            "the fixture is of v{older}"
        );
        assert_eq!(read(&g).attr_i64("/", "schema_version"), Some(CURRENT));
        let r = pfem(p, &["validate", f.to_str().unwrap()]).ok();
        assert!(r.stderr.contains(&format!("valid pfem-state v{older}")), "{}", r.stderr);
        each(&read(&g));
        same(&f, &g, &format!("step {k}"));
        assert_ne!(data_hash(&f), data_hash(&g), "/@schema_version is hashed");
    }
    resumed_and_archived(
        p,
        older,
        |k, _| same(&step(k), &fresh(k), &format!("resumed step {k}")),
        |_, _| {},
    );
}

/// The v3 fixture (before the J2 datasets of v4) equals a neo-Hooke run of
/// this pfem ([`fixture_equals_a_current_run`]), which has no J2 data.
#[test]
fn v3_run_folder_reads_validates_and_equals_a_current_run() {
    fixture_equals_a_current_run("v3-run", 3, &[], |g| {
        assert!(
            !g.has("/gauss/be") && !g.has("/particles/log_be"),
            "neo-Hooke: no J2 data"
        );
    });
}

/// The v4 fixture, a J2 run with the F-bar triangle (before the in-memory
/// history records of v5), equals the same J2 run of this pfem, history
/// datasets included, and resumes into it bit for bit
/// ([`fixture_equals_a_current_run`]).
#[test]
fn v4_j2_run_folder_reads_validates_and_equals_a_current_run() {
    let sets = [
        "material.model=\"j2\"",
        "material.yield_stress=60.0",
        "material.hardening=100.0",
        "solver.element=\"fbar\"",
    ];
    fixture_equals_a_current_run("v4-run", 4, &sets, |g| {
        if g.attr_i64("/", "step") != Some(0) {
            assert!(
                g.has("/gauss/be") && g.has("/particles/log_be"),
                "J2: the history is stored"
            );
        }
    });
}

// ------------------------------------------------------- F7: linear growth

/// A long run of 3 particles (pipelines/single-triangle) grows the folder
/// linearly with the step count: every step file has the same size (its
/// provenance holds its own step's 4 records, not the run's), and `pfem info
/// RUN` still rebuilds the whole history. 1,000 steps by default, 5,000 with
/// `PFEM_STRESS=long`. On /dev/shm when there is one: the test is about
/// sizes, and every step file is fsynced (the disk would dominate its time).
#[test]
fn a_run_folder_grows_linearly_with_the_step_count() {
    let long = std::env::var("PFEM_STRESS").is_ok_and(|v| v == "long");
    let n: u32 = if long { 5000 } else { 1000 };
    let shm = Path::new("/dev/shm");
    let d = if shm.is_dir() {
        tempfile::tempdir_in(shm).unwrap()
    } else {
        tempfile::tempdir().unwrap()
    };
    let p = d.path();
    let scene = repo("pipelines/single-triangle/scene.toml");
    let t = Instant::now();
    pfem(
        p,
        &[
            "run",
            scene.to_str().unwrap(),
            "-o",
            "r",
            "-q",
            "--set",
            &format!("steps.count={n}"),
            "--set",
            r#"bc=[{on="bottom", fix=["ux","uy"]},{on="top", displace={uy=0.5}}]"#,
        ],
    )
    .ok();
    let run_time = t.elapsed();
    let size = |k: u32| fs::metadata(p.join(format!("r/step-{k:04}.h5"))).unwrap().len();
    let (s10, smid, slast) = (size(10), size(n / 2), size(n));
    for s in [smid, slast] {
        let ratio = s as f64 / s10 as f64;
        assert!(
            (0.97..=1.03).contains(&ratio),
            "step files of 10, {}, {n}: {s10}, {smid}, {slast} bytes",
            n / 2
        );
    }
    // The XDMF sidecar run.xdmf (a few kB of XML per step, whatever the step's size) apart.
    let sidecar = fs::metadata(p.join("r/run.xdmf")).unwrap().len();
    assert!(
        sidecar <= (n as u64 + 1) * 10_000,
        "run.xdmf: {sidecar} bytes for {n} steps"
    );
    let total: u64 = listing(&p.join("r")).iter().map(|(_, s)| s).sum::<u64>() - sidecar;
    assert!(
        total <= (n as u64 + 1) * s10 * 105 / 100 + (n as u64) * 2000,
        "the folder holds {total} bytes for {n} steps of {s10} bytes"
    );
    let t = Instant::now();
    let j = json(&pfem(p, &["info", "--json", "r"]).ok());
    let info_time = t.elapsed();
    assert_eq!(j["chain_complete"], true);
    assert_eq!(j["history"].as_array().unwrap().len(), 1 + 4 * n as usize);
    eprintln!(
        "{n} steps: run {run_time:.1?}, info {info_time:.1?}; step files 10, {}, {n}: {s10}, {smid}, {slast} bytes; folder {total} bytes",
        n / 2
    );
}

// ------------------------------------------------------------ F7 / S4: info

#[test]
fn info_shows_a_command_line_once_for_the_records_that_share_it() {
    let d = small_run();
    let p = d.path();
    let file = pfem(p, &["info", "run/step-0002.h5"]).ok().stdout;
    assert_eq!(file.matches("scene.toml -o run").count(), 1, "{file}");
    assert!(
        file.contains("step 2") && file.contains("detect, mesh, solve, project"),
        "{file}"
    );
    let run = pfem(p, &["info", "run"]).ok();
    no_debug_text(&run);
    assert_eq!(run.stdout.matches("scene.toml -o run").count(), 1, "{}", run.stdout);
    assert!(run.stdout.contains("steps 0..=4"), "{}", run.stdout);
    assert!(run.stdout.contains("chain       complete"), "{}", run.stdout);

    // A resumed run: two commands, two lines.
    fs::remove_file(p.join("run/step-0004.h5")).unwrap();
    fs::remove_file(p.join("run/step-0003.h5")).unwrap();
    pfem(p, &["resume", "run", "-q"]).ok();
    let text = pfem(p, &["info", "run"]).ok().stdout;
    let lines: Vec<&str> = text.lines().filter(|l| l.contains("(pfem ")).collect();
    assert_eq!(lines.len(), 2, "{text}");
    assert!(
        lines[0].contains("steps 0..=2") && lines[0].contains("run scene.toml"),
        "{text}"
    );
    assert!(
        lines[1].contains("steps 3..=4") && lines[1].contains("resume run"),
        "{text}"
    );
}

#[test]
fn info_of_a_run_folder_names_where_the_chain_is_broken() {
    let d = small_run();
    let p = d.path();
    let breaks = |p: &Path| -> Vec<String> {
        let j = json(&pfem(p, &["info", "--json", "run"]).ok());
        assert_eq!(j["chain_complete"], j["chain_breaks"].as_array().unwrap().is_empty());
        j["chain_breaks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| b.as_str().unwrap().to_string())
            .collect()
    };
    assert!(breaks(p).is_empty());
    // A step of another time under a step's name, and a gap.
    fs::copy(p.join("run/step-0001.h5"), p.join("run/step-0003.h5")).unwrap();
    fs::remove_file(p.join("run/step-0002.h5")).unwrap();
    let b = breaks(p);
    assert_eq!(b.len(), 2, "{b:?}");
    assert_eq!(b[0], "step 3 starts from the data of step 0, not of step 2");
    assert!(
        b[1].starts_with("step 4 does not start from the data of step 3 (its input, data hash "),
        "{b:?}"
    );
    let text = pfem(p, &["info", "run"]).ok().stdout;
    assert!(text.contains("chain       BROKEN in 2 place(s)"), "{text}");
    assert!(text.contains("steps       0..=1, 3..=4"), "{text}");
    // An unreadable step.
    fs::write(p.join("run/step-0003.h5"), b"not hdf5").unwrap();
    let b = breaks(p);
    assert!(b[0].starts_with("step 3: unreadable: "), "{b:?}");
}

// ------------------------------------------------------- F4 / F12: extract

#[test]
fn extract_checks_the_step_it_writes() {
    let d = small_run();
    let p = d.path();
    // F12: a folder with a gap is not archived (run_dir::read_step_files) ...
    fs::rename(p.join("run/step-0002.h5"), p.join("step-0002.h5")).unwrap();
    let r = pfem(p, &["archive", "run", "-o", "a.h5"]);
    assert_error(&r, BAD_INPUT, &["step-0002.h5 is missing", "0..=1 and 3..=4"]);
    assert!(!p.join("a.h5").exists());
    fs::rename(p.join("step-0002.h5"), p.join("run/step-0002.h5")).unwrap();
    // ... and a step an archive does not hold is named with what it holds.
    pfem(p, &["archive", "run", "-o", "a.h5"]).ok();
    let r = pfem(p, &["extract", "a.h5", "--step", "9", "-o", "x.h5"]);
    assert_error(&r, BAD_INPUT, &["a.h5", "no step 9 (the archive holds 0..=4)"]);
    assert!(!p.join("x.h5").exists());
    pfem(p, &["extract", "a.h5", "--step", "3", "-o", "x.h5"]).ok();
    fs::remove_file(p.join("x.h5")).unwrap();

    // F4: one value of step 3 changed in the archive.
    fs::copy(p.join("a.h5"), p.join("bad.h5")).unwrap();
    with_h5(|| {
        let h = hdf5::File::open_rw(p.join("bad.h5")).unwrap();
        let ds = h.dataset("steps/0003/particles/x").unwrap();
        let mut x = ds.read_dyn::<f64>().unwrap();
        x[[4, 1]] += 1e-9;
        ds.write(&x).unwrap();
    });
    let r = pfem(p, &["extract", "bad.h5", "--step", "3", "-o", "x.h5"]);
    assert_error(&r, BAD_INPUT, &["bad.h5", "step 3", "does not match"]);
    assert!(!p.join("x.h5").exists(), "nothing written");
    pfem(p, &["extract", "bad.h5", "--step", "4", "-o", "x.h5"]).ok();
    let r = pfem(p, &["validate", "bad.h5"]);
    assert_eq!(r.code, 1, "{}{}", r.stdout, r.stderr);
    assert!(
        r.stdout.contains("bad.h5: /steps/0003: /provenance@data_hash"),
        "{}",
        r.stdout
    );
    let j = json(&pfem(p, &["info", "--json", "bad.h5"]).ok());
    assert_eq!(j["chain_complete"], false);
    let r = pfem(p, &["separation", "bad.h5"]);
    assert_error(&r, BAD_INPUT, &["bad.h5", "step 3"]);
}

#[test]
fn archive_refuses_a_step_whose_data_changed() {
    let d = small_run();
    let p = d.path();
    edit(&p.join("run/step-0002.h5"), &p.join("run/step-0002.h5"), |st| {
        let mut x = st.points("/particles/x").unwrap();
        x[0][0] += 1e-9;
        st.set_points("/particles/x", &x);
    });
    let r = pfem(p, &["archive", "run", "-o", "a.h5"]);
    assert_error(&r, BAD_INPUT, &["step-0002.h5", "data_hash", "does not match"]);
    assert!(!p.join("a.h5").exists());
}

// ------------------------------------------------ F15 / S2.1: archive as state

#[test]
fn an_archive_is_described_not_mistaken_for_a_state() {
    let d = small_run();
    let p = d.path();
    pfem(p, &["archive", "run", "-o", "a.h5"]).ok();
    let r = pfem(p, &["info", "a.h5"]).ok();
    no_debug_text(&r);
    assert!(r.stdout.contains("a.h5 (pfem archive v1"), "{}", r.stdout);
    assert!(r.stdout.contains("pfem extract a.h5 --step N"), "{}", r.stdout);
    assert!(r.stdout.contains("steps       0..=4 (5 steps"), "{}", r.stdout);
    let j = json(&pfem(p, &["info", "--json", "a.h5"]).ok());
    assert_eq!(j["schema"], "pfem-archive");
    assert_eq!(j["n_steps"], 5);
    assert!(j["size_bytes"].as_u64().unwrap() > 0);
    let r = pfem(p, &["validate", "a.h5"]).ok();
    assert!(r.stderr.contains("a.h5: valid pfem archive (5 steps"), "{}", r.stderr);
    let r = pfem(p, &["detect", "a.h5", "-o", "d.h5"]);
    assert_error(
        &r,
        BAD_INPUT,
        &["a.h5", "is a pfem archive", "pfem extract a.h5 --step N"],
    );
    no_debug_text(&r);
    // Other files that are no state: named without debug text.
    let r = pfem(p, &["extract", "run/step-0001.h5", "--step", "1", "-o", "x.h5"]);
    assert_error(&r, BAD_INPUT, &["step-0001.h5", "a pfem state file, not an archive"]);
    let r = pfem(p, &["validate", "run"]);
    assert_error(&r, BAD_INPUT, &["run", "a folder", "pfem info run"]);
}

// ------------------------------------------------------------ F11: temporaries

/// The host part of pfem's temporary names (src/state/h5.rs `host_name`).
fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most buf.len() bytes into buf.
    assert_eq!(unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) }, 0);
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    let h: String = String::from_utf8_lossy(&buf[..end])
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '-')
        .take(32)
        .collect();
    if h.is_empty() {
        "host".into()
    } else {
        h
    }
}

#[test]
fn temporaries_are_removed_only_when_their_writer_is_gone() {
    use std::os::fd::AsRawFd;
    let d = scene_dir(SMALL);
    let p = d.path();
    pfem(p, &["init", "scene.toml", "-o", "s0.h5"]).ok();
    let host = host_name();
    let name = |kind: &str, id: &str| p.join(format!(".out.h5.{kind}-{host}.{id}"));
    // A live writer (this process, as one in another PID namespace would be:
    // its PID means nothing here) holds the lock of its temporary file.
    fs::write(name("tmp", "1"), b"being written").unwrap();
    let live_lock = fs::File::create(name("lock", "1")).unwrap();
    // SAFETY: flock on a descriptor this test owns.
    assert_eq!(
        unsafe { libc::flock(live_lock.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) },
        0
    );
    // Killed writers: a temporary with its lock file unlocked, one without a
    // lock file, and a lock file left after the rename.
    fs::write(name("tmp", "2"), b"dead").unwrap();
    fs::write(name("lock", "2"), b"").unwrap();
    fs::write(name("tmp", "3"), b"dead").unwrap();
    fs::write(name("lock", "4"), b"").unwrap();
    // Another host's temporary: its lock may live on that host only.
    let other = p.join(".out.h5.tmp-elsewhere.5");
    fs::write(&other, b"other host").unwrap();

    pfem(p, &["detect", "s0.h5", "-o", "out.h5"]).ok();
    assert!(
        name("tmp", "1").exists() && name("lock", "1").exists(),
        "the live writer's files are kept"
    );
    for (k, i) in [("tmp", "2"), ("lock", "2"), ("tmp", "3"), ("lock", "4")] {
        assert!(!name(k, i).exists(), "{} is removed", name(k, i).display());
    }
    assert!(other.exists());
    // The write itself left nothing behind.
    let left: Vec<String> = fs::read_dir(p)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".out.h5."))
        .collect();
    assert_eq!(left.len(), 3, "{left:?}");

    // The writer ends (its lock is released): the next write removes its temporary.
    drop(live_lock);
    pfem(p, &["detect", "s0.h5", "-o", "out.h5", "--force"]).ok();
    assert!(!name("tmp", "1").exists() && !name("lock", "1").exists());
    pfem(p, &["validate", "out.h5"]).ok();
}

// ------------------------------------------------------------ F15: FIFO

/// `pfem ARGS` in `dir`, killed if it has not ended after `limit`.
fn pfem_within(dir: &Path, args: &[&str], limit: Duration) -> Run {
    let mut c = spawn(dir, args);
    let t = Instant::now();
    while c.try_wait().unwrap().is_none() {
        if t.elapsed() > limit {
            c.kill().unwrap();
            c.wait().unwrap();
            panic!("pfem {args:?} still runs after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = c.wait_with_output().unwrap();
    Run {
        code: o.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    }
}

#[test]
fn a_fifo_is_refused_at_once() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let fifo = std::ffi::CString::new(p.join("f.h5").into_os_string().into_vec()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(fifo.as_ptr(), 0o644) }, 0);
    for args in [
        vec!["info", "f.h5"],
        vec!["validate", "f.h5"],
        vec!["detect", "f.h5", "-o", "o.h5"],
        vec!["extract", "f.h5", "--step", "1", "-o", "o.h5"],
    ] {
        let r = pfem_within(p, &args, Duration::from_secs(30));
        assert_error(&r, BAD_INPUT, &["f.h5: not a regular file"]);
    }
    assert!(!p.join("o.h5").exists());
}

// ------------------------------------------------------------ F6: non-UTF-8

/// F6: the command line is recorded with U+FFFD for bytes that are not
/// UTF-8 (no panic after the work is done), and such names are written and
/// read (the hdf5 crate takes UTF-8 paths only; src/state/h5.rs goes through
/// the file's descriptor).
#[test]
fn a_non_utf8_output_name_is_written_and_recorded() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let out = OsString::from_vec(b"bad\xff.h5".to_vec());
    let o = with_h5(|| {
        Command::new(PFEM)
            .current_dir(p)
            .arg("init")
            .arg(repo("tests/fixtures/small.toml"))
            .arg("-o")
            .arg(&out)
            .stdin(Stdio::null())
            .output()
            .unwrap()
    });
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    // It reads back, and its command line has U+FFFD for the bad byte.
    let o = with_h5(|| {
        Command::new(PFEM)
            .current_dir(p)
            .args(["info".into(), "--json".into(), out.clone()])
            .stdin(Stdio::null())
            .output()
            .unwrap()
    });
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let j: Value = serde_json::from_slice(&o.stdout).unwrap();
    let cl = j["provenance"][0]["command_line"].as_str().unwrap();
    assert!(cl.ends_with("-o bad\u{fffd}.h5"), "{cl}");
    assert_eq!(j["data_hash_ok"], true);

    // A run into a folder of such a name.
    let dir = OsString::from_vec(b"run\xff".to_vec());
    let o = with_h5(|| {
        Command::new(PFEM)
            .current_dir(p)
            .arg("run")
            .arg(repo("tests/fixtures/small.toml"))
            .arg("-o")
            .arg(&dir)
            .arg("-q")
            .stdin(Stdio::null())
            .output()
            .unwrap()
    });
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(p.join(&dir).join("step-0004.h5").is_file());
}
