//! Every failure of the `pfem` binary: one line on stderr that starts with
//! `pfem: error:` and names the file and the field or particle, the exit code
//! documented in `src/error.rs` (2 = bad input), and no output: neither a new
//! file (nor a leftover temporary) in the output folder, nor any change to an
//! output file that was already there.

use std::fs;
use std::path::Path;

use crate::support::*;
use pfem::state::{Data, State};

/// Exit codes of src/error.rs: bad input, numerical failure, output not written.
const BAD_INPUT: i32 = 2;
const NUMERICAL: i32 = 3;
const WRITE_FAILED: i32 = 4;

/// Run `args` (which write `-o out`) twice: without an output file (none may
/// appear, the folder stays as it was) and over an existing valid state file
/// (it must stay byte-identical). Both runs must fail with `needles`.
#[track_caller]
fn fails_cleanly(dir: &Path, args: &[&str], out: &str, needles: &[&str]) {
    fails_cleanly_with(dir, args, out, BAD_INPUT, needles)
}

#[track_caller]
fn fails_cleanly_with(dir: &Path, args: &[&str], out: &str, code: i32, needles: &[&str]) {
    let out_path = dir.join(out);
    let _ = fs::remove_file(&out_path);
    let before = listing(dir);
    let r = pfem(dir, args);
    assert_error(&r, code, needles);
    assert!(!out_path.exists(), "{out} was created by a failing command");
    assert_eq!(listing(dir), before, "the folder changed (leftover files?)");

    // An existing output file is left exactly as it was.
    let sentinel = valid_state_bytes();
    fs::write(&out_path, &sentinel).unwrap();
    let before = listing(dir);
    let r = pfem(dir, args);
    assert_error(&r, code, needles);
    assert_eq!(
        fs::read(&out_path).unwrap(),
        sentinel,
        "{out} was changed by a failing command"
    );
    assert_eq!(listing(dir), before, "the folder changed (leftover files?)");
    fs::remove_file(&out_path).unwrap();
}

/// The bytes of a valid init state (made once per test process).
fn valid_state_bytes() -> Vec<u8> {
    static CELL: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    CELL.get_or_init(|| {
        let d = scene_dir(SMALL);
        pfem(d.path(), &["init", "scene.toml", "-o", "v.h5"]).ok();
        fs::read(d.path().join("v.h5")).unwrap()
    })
    .clone()
}

/// A folder with scene.toml, its init state a.h5, detect d.h5 and mesh m.h5.
fn staged() -> tempfile::TempDir {
    let d = scene_dir(SMALL);
    pfem(d.path(), &["init", "scene.toml", "-o", "a.h5"]).ok();
    pfem(d.path(), &["detect", "a.h5", "-o", "d.h5"]).ok();
    pfem(d.path(), &["mesh", "d.h5", "-o", "m.h5"]).ok();
    d
}

// ---------------------------------------------------------------- scene files

#[test]
fn missing_scene_file() {
    let d = tempfile::tempdir().unwrap();
    fails_cleanly(d.path(), &["init", "nope.toml", "-o", "o.h5"], "o.h5", &["nope.toml"]);
}

#[test]
fn misspelled_scene_key() {
    let d = scene_dir(&SMALL.replace("spacing = 1.0", "spacng = 1.0"));
    fails_cleanly(
        d.path(),
        &["init", "scene.toml", "-o", "o.h5"],
        "o.h5",
        &["scene.toml", "particles.spacng", "spacing"],
    );
}

#[test]
fn scene_values_out_of_range() {
    let d = scene_dir(&small_with("particles", "spacing", "-1"));
    fails_cleanly(
        d.path(),
        &["init", "scene.toml", "-o", "o.h5"],
        "o.h5",
        &["scene.toml", "particles.spacing", "-1"],
    );
    let d = scene_dir(&small_with("alpha_shape", "alpha", "0.0"));
    fails_cleanly(
        d.path(),
        &["init", "scene.toml", "-o", "o.h5"],
        "o.h5",
        &["scene.toml", "alpha_shape.alpha", "0"],
    );
    // The same through a command-line override.
    let d = scene_dir(SMALL);
    fails_cleanly(
        d.path(),
        &["init", "scene.toml", "--set", "particles.spacing=-1", "-o", "o.h5"],
        "o.h5",
        &["--set particles.spacing=-1: particles.spacing: must be > 0, got -1"],
    );
    fails_cleanly(
        d.path(),
        &["init", "scene.toml", "--set", "material.mu=-5", "-o", "o.h5"],
        "o.h5",
        &["--set material.mu=-5: material.mu"],
    );
}

/// A `shape = "file"` scene whose CSV holds `csv`.
fn csv_scene(csv: &str) -> tempfile::TempDir {
    let d = scene_dir(
        r#"name = "csv"
[particles]
shape = "file"
file = "pts.csv"
[steps]
count = 1
[[bc]]
on = "bottom"
fix = ["ux", "uy"]
"#,
    );
    fs::write(d.path().join("pts.csv"), csv).unwrap();
    d
}

#[test]
fn invalid_particle_files_are_refused_at_init() {
    let init = ["init", "scene.toml", "-o", "o.h5"];
    let d = csv_scene("0,0\n1,0\n");
    fails_cleanly(d.path(), &init, "o.h5", &["pts.csv", "at least 3 particles", "2"]);
    let d = csv_scene("0,0\n1,0\n2,0\n3,0\n");
    fails_cleanly(d.path(), &init, "o.h5", &["scene.toml", "collinear"]);
    let d = csv_scene("0,0\n1,0\nnan,1\n0,1\n");
    fails_cleanly(d.path(), &init, "o.h5", &["pts.csv", "line 3", "finite"]);
    // Duplicates: both rows named (file lines 2 and 4).
    let d = csv_scene("0,0\n1,0\n0,1\n1,0\n");
    fails_cleanly(d.path(), &init, "o.h5", &["pts.csv", "2", "4", "(1, 0)"]);
    let d = csv_scene("0,0\n1,0\n1e300,1\n0,1\n");
    fails_cleanly(
        d.path(),
        &init,
        "o.h5",
        &["scene.toml", "particle 2", "exact-arithmetic range"],
    );
    // A valid file of the same form passes (the cases above fail for their reason).
    let d = csv_scene("0,0\n1,0\n0,1\n1,1\n");
    pfem(d.path(), &init).ok();
    pfem(d.path(), &["detect", "o.h5", "-o", "d.h5"]).ok();
}

// ---------------------------------------------------------------- state files

#[test]
fn missing_and_non_hdf5_inputs() {
    let d = staged();
    let p = d.path();
    fails_cleanly(
        p,
        &["detect", "nope.h5", "-o", "o.h5"],
        "o.h5",
        &["nope.h5", "no such file"],
    );
    fs::write(p.join("text.h5"), "this is not HDF5\n").unwrap();
    fails_cleanly(
        p,
        &["detect", "text.h5", "-o", "o.h5"],
        "o.h5",
        &["text.h5", "not an HDF5 file"],
    );
    // A valid file cut in half (a crash of a non-atomic writer).
    let full = fs::read(p.join("a.h5")).unwrap();
    fs::write(p.join("half.h5"), &full[..full.len() / 2]).unwrap();
    fails_cleanly(
        p,
        &["detect", "half.h5", "-o", "o.h5"],
        "o.h5",
        &["half.h5", "truncated"],
    );
    for cmd in ["mesh", "solve", "project"] {
        fails_cleanly(p, &[cmd, "half.h5", "-o", "o.h5"], "o.h5", &["half.h5", "truncated"]);
    }
    for cmd in [
        &["info", "half.h5"][..],
        &["validate", "half.h5"],
        &["diff", "half.h5", "a.h5"],
    ] {
        let r = pfem(p, cmd);
        assert_error(&r, BAD_INPUT, &["half.h5", "truncated"]);
    }
}

#[test]
fn unknown_schema_version_and_name() {
    let d = staged();
    let p = d.path();
    // Rewrite the root attribute with the HDF5 library directly.
    fs::copy(p.join("a.h5"), p.join("v6.h5")).unwrap();
    with_h5(|| {
        let h = hdf5::File::open_rw(p.join("v6.h5")).unwrap();
        h.delete_attr("schema_version").unwrap();
        h.new_attr::<i64>()
            .shape(())
            .create("schema_version")
            .unwrap()
            .write_scalar(&6i64)
            .unwrap();
    });
    fails_cleanly(
        p,
        &["detect", "v6.h5", "-o", "o.h5"],
        "o.h5",
        &["v6.h5", "schema version 6"],
    );
    let r = pfem(p, &["validate", "v6.h5"]);
    assert_error(&r, BAD_INPUT, &["v6.h5", "schema version 6"]);

    fs::copy(p.join("a.h5"), p.join("other.h5")).unwrap();
    with_h5(|| {
        let h = hdf5::File::open_rw(p.join("other.h5")).unwrap();
        h.delete_attr("schema").unwrap();
        let v: hdf5::types::VarLenUnicode = "something-else".parse().unwrap();
        h.new_attr::<hdf5::types::VarLenUnicode>()
            .shape(())
            .create("schema")
            .unwrap()
            .write_scalar(&v)
            .unwrap();
    });
    fails_cleanly(
        p,
        &["detect", "other.h5", "-o", "o.h5"],
        "o.h5",
        &["other.h5", "something-else", "pfem-state"],
    );
}

#[test]
fn missing_dataset_wrong_shape_dtype_nan() {
    let d = staged();
    let p = d.path();
    fs::copy(p.join("a.h5"), p.join("nox.h5")).unwrap();
    with_h5(|| {
        hdf5::File::open_rw(p.join("nox.h5"))
            .unwrap()
            .unlink("particles/x")
            .unwrap()
    });
    fails_cleanly(
        p,
        &["detect", "nox.h5", "-o", "o.h5"],
        "o.h5",
        &["nox.h5", "/particles/x", "missing"],
    );

    edit(&p.join("a.h5"), &p.join("shape.h5"), |st| {
        let n = st.get("/particles/x").unwrap().shape()[0];
        st.set_f64_2d("/particles/x", &vec![0.5; n * 3], 3);
    });
    fails_cleanly(
        p,
        &["detect", "shape.h5", "-o", "o.h5"],
        "o.h5",
        &["shape.h5", "/particles/x", "shape"],
    );

    edit(&p.join("a.h5"), &p.join("dtype.h5"), |st| {
        let x = st.points("/particles/x").unwrap();
        let flat: Vec<i64> = x.iter().flat_map(|q| [q[0] as i64, q[1] as i64]).collect();
        st.set(
            "/particles/x",
            Data::I64(ndarray::ArrayD::from_shape_vec(ndarray::IxDyn(&[x.len(), 2]), flat).unwrap()),
        );
    });
    fails_cleanly(
        p,
        &["detect", "dtype.h5", "-o", "o.h5"],
        "o.h5",
        &["dtype.h5", "/particles/x", "dtype i64", "f64"],
    );

    // F of the wrong shape (N x 3 instead of N x 4).
    edit(&p.join("a.h5"), &p.join("fshape.h5"), |st| {
        let n = st.get("/particles/F").unwrap().shape()[0];
        st.set_f64_2d("/particles/F", &vec![1.0; n * 3], 3);
    });
    fails_cleanly(
        p,
        &["detect", "fshape.h5", "-o", "o.h5"],
        "o.h5",
        &["fshape.h5", "/particles/F", "shape"],
    );

    edit(&p.join("a.h5"), &p.join("nan.h5"), |st| {
        let mut x = st.points("/particles/x").unwrap();
        x[7][1] = f64::NAN;
        st.set_points("/particles/x", &x);
    });
    fails_cleanly(
        p,
        &["detect", "nan.h5", "-o", "o.h5"],
        "o.h5",
        &["nan.h5", "/particles/x", "row 7"],
    );

    // NaN in a later stage's data, seen by the next stage.
    edit(&p.join("m.h5"), &p.join("mnan.h5"), |st| {
        let mut x = st.points("/particles/x").unwrap();
        x[3][0] = f64::INFINITY;
        st.set_points("/particles/x", &x);
    });
    fails_cleanly(
        p,
        &["solve", "mnan.h5", "-o", "o.h5"],
        "o.h5",
        &["mnan.h5", "/particles/x", "row 3"],
    );
}

/// Keep only the particle rows `keep` of an init state (ids, positions, F, sets).
fn keep_rows(st: &mut State, keep: &[usize]) {
    let ids = st.i64s("/particles/id").unwrap();
    let x0 = st.points("/particles/X0").unwrap();
    let x = st.points("/particles/x").unwrap();
    let f = st.tensors("/particles/F").unwrap();
    st.set_i64("/particles/id", &keep.iter().map(|&k| ids[k]).collect::<Vec<_>>());
    st.set_points("/particles/X0", &keep.iter().map(|&k| x0[k]).collect::<Vec<_>>());
    st.set_points("/particles/x", &keep.iter().map(|&k| x[k]).collect::<Vec<_>>());
    st.set_tensors("/particles/F", &keep.iter().map(|&k| f[k]).collect::<Vec<_>>());
    let sets: Vec<String> = st.data.keys().filter(|k| k.starts_with("/sets/")).cloned().collect();
    for s in sets {
        let v = st.i64s(&s).unwrap();
        let nv: Vec<i64> = v
            .iter()
            .filter_map(|&i| keep.iter().position(|&k| k as i64 == i).map(|p| p as i64))
            .collect();
        st.set_i64(&s, &nv);
    }
}

/// Give the particles ids 100 + row, so that messages naming ids are told
/// apart from messages naming rows.
fn renumber(st: &mut State) {
    let n = st.i64s("/particles/id").unwrap().len();
    st.set_i64("/particles/id", &(0..n as i64).map(|k| 100 + k).collect::<Vec<_>>());
}

#[test]
fn detect_refuses_invalid_particle_sets() {
    let d = staged();
    let p = d.path();
    let detect = |f: &str| vec!["detect".to_string(), f.to_string(), "-o".into(), "o.h5".into()];
    let run = |f: &str, needles: &[&str]| {
        let a = detect(f);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        fails_cleanly(p, &a, "o.h5", needles);
    };

    edit_rehashed(&p.join("a.h5"), &p.join("two.h5"), |st| keep_rows(st, &[0, 1]));
    assert!(
        pfem::state::schema::validate(&read(&p.join("two.h5"))).is_empty(),
        "the 2-particle state is otherwise valid"
    );
    run("two.h5", &["two.h5", "at least 3 particles", "2"]);

    edit_rehashed(&p.join("a.h5"), &p.join("line.h5"), |st| {
        let n = st.points("/particles/x").unwrap().len();
        st.set_points(
            "/particles/x",
            &(0..n).map(|k| [k as f64 * 0.5, 2.0 * k as f64]).collect::<Vec<_>>(),
        );
    });
    run("line.h5", &["line.h5", "collinear", "25"]);

    edit_rehashed(&p.join("a.h5"), &p.join("dup.h5"), |st| {
        renumber(st);
        let mut x = st.points("/particles/x").unwrap();
        x[17] = x[4];
        st.set_points("/particles/x", &x);
    });
    run("dup.h5", &["dup.h5", "id 104", "id 117", "same position"]);

    edit_rehashed(&p.join("a.h5"), &p.join("far.h5"), |st| {
        renumber(st);
        let mut x = st.points("/particles/x").unwrap();
        x[9][0] = 1e300;
        st.set_points("/particles/x", &x);
    });
    run(
        "far.h5",
        &["far.h5", "particle id 109 at (1e300", "exact-arithmetic range"],
    );
    // Only the id names the particle (its row, 9, would be a different particle's id).
    let r = pfem(p, &["detect", "far.h5", "-o", "o.h5"]);
    assert!(!r.stderr.contains("particle 9 "), "{}", r.stderr);

    edit_rehashed(&p.join("a.h5"), &p.join("nan.h5"), |st| {
        let mut x = st.points("/particles/x").unwrap();
        x[5][0] = f64::NAN;
        st.set_points("/particles/x", &x);
    });
    run("nan.h5", &["nan.h5", "/particles/x", "row 5", "NaN"]);

    for a in ["0", "-1", "nan", "inf"] {
        let opt = format!("--alpha={a}");
        fails_cleanly(
            p,
            &["detect", "a.h5", &opt, "-o", "o.h5"],
            "o.h5",
            &["a.h5", "--alpha", "must be"],
        );
    }
    // The brute-force method refuses the same inputs.
    fails_cleanly(
        p,
        &["detect", "dup.h5", "--method", "pairs", "-o", "o.h5"],
        "o.h5",
        &["dup.h5", "id 104", "id 117"],
    );
}

#[test]
fn wrong_stage_says_what_to_run() {
    let d = staged();
    let p = d.path();
    pfem(p, &["solve", "m.h5", "-o", "s.h5"]).ok();
    for (cmd, input, next) in [
        ("mesh", "a.h5", "pfem detect"),
        ("solve", "a.h5", "pfem detect"),
        ("project", "a.h5", "pfem detect"),
        ("solve", "d.h5", "pfem mesh"),
        ("project", "d.h5", "pfem mesh"),
        ("detect", "d.h5", "pfem mesh"),
        ("project", "m.h5", "pfem solve"),
        ("detect", "m.h5", "pfem solve"),
        ("mesh", "m.h5", "pfem solve"),
        ("detect", "s.h5", "pfem project"),
        ("mesh", "s.h5", "pfem project"),
        ("solve", "s.h5", "pfem project"),
    ] {
        fails_cleanly(
            p,
            &[cmd, input, "-o", "o.h5"],
            "o.h5",
            &[input, &format!("'{cmd}' needs"), next],
        );
    }
}

#[test]
fn stale_boundary_is_refused() {
    let d = staged();
    let p = d.path();
    // Move one particle after detect: the boundary no longer belongs to x.
    edit_rehashed(&p.join("d.h5"), &p.join("stale.h5"), |st| {
        let mut x = st.points("/particles/x").unwrap();
        x[12][0] += 1e-3;
        st.set_points("/particles/x", &x);
    });
    fails_cleanly(
        p,
        &["mesh", "stale.h5", "-o", "o.h5"],
        "o.h5",
        &["stale.h5", "stale", "pfem detect"],
    );
    // The unchanged file meshes (the refusal is about the edit).
    pfem(p, &["mesh", "d.h5", "-o", "o.h5"]).ok();
}

#[test]
fn bad_output_paths() {
    let d = staged();
    let p = d.path();
    // An output that cannot be written is exit 4 (src/error.rs), checked
    // before any work (tests/cli/cli_trust.rs has every case).
    let r = pfem(p, &["detect", "a.h5", "-o", "no/such/folder/o.h5"]);
    assert_error(&r, WRITE_FAILED, &["no/such/folder", "does not exist"]);
    fs::create_dir(p.join("sub")).unwrap();
    let before = listing(p);
    let r = pfem(p, &["detect", "a.h5", "-o", "sub"]);
    assert_error(&r, WRITE_FAILED, &["sub", "folder"]);
    assert_eq!(listing(p), before);
}

/// A scene whose top is pushed down by 1.5 times the block's height in one
/// step: every attempt inverts elements.
fn crushing() -> tempfile::TempDir {
    let d =
        scene_dir(&small_with("steps", "count", "1").replace("displace = { uy = 0.8 }", "displace = { uy = -6.0 }"));
    pfem(d.path(), &["init", "scene.toml", "-o", "a.h5"]).ok();
    pfem(d.path(), &["detect", "a.h5", "-o", "d.h5"]).ok();
    pfem(d.path(), &["mesh", "d.h5", "-o", "m.h5"]).ok();
    d
}

#[test]
fn numerical_failure_exits_3_without_output() {
    let d = crushing();
    let p = d.path();
    fails_cleanly_with(
        p,
        &["solve", "m.h5", "--max-cuts", "2", "-o", "o.h5"],
        "o.h5",
        NUMERICAL,
        &["m.h5", "load step 1", "element", "inverted"],
    );
    let r = pfem(p, &["solve", "m.h5", "--max-cuts", "2", "-o", "o.h5"]);
    assert!(
        !r.stderr.contains("Some("),
        "Rust debug formatting in a message: {}",
        r.stderr
    );
    // Bad solver options are bad input, before any work.
    fails_cleanly(
        p,
        &["solve", "m.h5", "--tol", "0", "-o", "o.h5"],
        "o.h5",
        &["m.h5", "--tol 0: must be > 0, got 0"],
    );
    fails_cleanly(
        p,
        &["solve", "m.h5", "--max-iter", "0", "-o", "o.h5"],
        "o.h5",
        &["m.h5", "--max-iter 0"],
    );

    // `pfem run`: the finished steps stay, the message says how to go on.
    let r = pfem(p, &["run", "scene.toml", "-o", "run", "-q"]);
    assert_error(
        &r,
        NUMERICAL,
        &["run", "load step 1", "steps 0..=0 are complete", "pfem resume"],
    );
    let files: Vec<String> = fs::read_dir(p.join("run"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(files, ["step-0000.h5"]);
}

#[test]
fn unwritable_output_exits_4() {
    let d = staged();
    // /proc exists (the folder check passes) but no file can be created in it.
    let r = pfem(d.path(), &["detect", "a.h5", "-o", "/proc/pfem-test.h5"]);
    assert_error(&r, WRITE_FAILED, &["/proc/pfem-test.h5", "writing failed"]);
    assert!(!Path::new("/proc/pfem-test.h5").exists());
}

/// A bad scene given to `pfem run` must not leave anything behind either:
/// the run folder is created only once the scene is known to be valid.
#[test]
fn run_with_a_bad_scene_creates_no_run_folder() {
    let d = scene_dir(&SMALL.replace("spacing = 1.0", "spacng = 1.0"));
    let p = d.path();
    let before = listing(p);
    let r = pfem(p, &["run", "scene.toml", "-o", "run"]);
    assert_error(&r, BAD_INPUT, &["scene.toml", "particles.spacng"]);
    assert_eq!(listing(p), before);
    assert!(
        !p.join("run").exists(),
        "pfem run created its folder although the scene is invalid"
    );
}

/// A valid state that another program holds open for writing (HDF5's file
/// lock) is not corrupt: the message must not call it "not an HDF5 file".
#[test]
fn locked_input_is_not_called_corrupt() {
    let d = staged();
    let p = d.path();
    // The lock a writer holds (HDF5 takes an exclusive flock on files it
    // opens for writing), on a close-on-exec descriptor of our own.
    let holder = fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(p.join("a.h5"))
        .unwrap();
    use std::os::fd::AsRawFd;
    assert_eq!(
        unsafe { libc::flock(holder.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) },
        0
    );
    let r = pfem(p, &["detect", "a.h5", "-o", "o.h5"]);
    drop(holder);
    assert_error(&r, BAD_INPUT, &["a.h5", "lock"]);
    assert!(!r.stderr.contains("not an HDF5 file"), "misleading cause: {}", r.stderr);
    assert!(!p.join("o.h5").exists());
    // Once released, the same file is fine.
    pfem(p, &["detect", "a.h5", "-o", "o.h5"]).ok();
}

/// A negative `lambda` has one rule, the material's (`lambda >= 0`), checked
/// when the scene is read: exit 2 naming the key, before anything is written
/// (it used to pass the scene check and fail in the solver, exit 3, after
/// `pfem run` had written step 0).
#[test]
fn negative_lambda_is_refused_when_the_scene_is_read() {
    let d = scene_dir(&small_with("material", "lambda", "-1.0"));
    let needles = ["scene.toml", "material.lambda", "must be >= 0", "-1"];
    fails_cleanly(d.path(), &["init", "scene.toml", "-o", "o.h5"], "o.h5", &needles);
    let before = listing(d.path());
    let r = pfem(d.path(), &["run", "scene.toml", "-o", "run", "-q"]);
    assert_error(&r, BAD_INPUT, &needles);
    assert!(!d.path().join("run").exists(), "a refused run created its folder");
    assert_eq!(listing(d.path()), before);
    // The same through --set on a valid scene.
    let d = scene_dir(SMALL);
    let r = pfem(
        d.path(),
        &["run", "scene.toml", "-o", "run", "-q", "--set", "material.lambda=-1"],
    );
    assert_error(
        &r,
        BAD_INPUT,
        &["--set material.lambda=-1: material.lambda", "must be >= 0", "-1"],
    );
    assert!(!d.path().join("run").exists());
    // lambda = 0 is allowed (the material's rule is >= 0).
    pfem(
        d.path(),
        &["init", "scene.toml", "-o", "ok.h5", "--set", "material.lambda=0.0"],
    )
    .ok();
}

/// A file another process holds locked is "in use"; a truncated one is not
/// (its HDF5 message names the "sblock", which used to match "lock").
#[test]
fn a_truncated_file_is_not_reported_as_locked() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    fs::write(p.join("scene.toml"), SMALL).unwrap();
    pfem(p, &["init", "scene.toml", "-o", "s.h5"]).ok();
    let bytes = fs::read(p.join("s.h5")).unwrap();
    fs::write(p.join("tr.h5"), &bytes[..3000]).unwrap();
    let r = pfem(p, &["info", "tr.h5"]);
    assert_error(&r, BAD_INPUT, &["tr.h5", "truncated"]);
    assert!(!r.stderr.contains("in use by another program"), "{}", r.stderr);

    // The same file held with an exclusive lock by this process.
    let f = fs::File::open(p.join("s.h5")).unwrap();
    let fd = std::os::unix::io::AsRawFd::as_raw_fd(&f);
    assert_eq!(unsafe { libc::flock(fd, libc::LOCK_EX) }, 0);
    let r = pfem(p, &["info", "s.h5"]);
    assert_error(
        &r,
        BAD_INPUT,
        &["s.h5", "in use by another program", "unable to lock file"],
    );
    drop(f);
    pfem(p, &["info", "s.h5"]).ok();
}
