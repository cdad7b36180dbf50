//! The files the commands write: `pfem validate` accepts all of them and
//! names the path of every hand-made defect; `pfem info --json`; determinism
//! (`pfem diff` and the data hash); the stage chain equals `pfem run`; resume
//! equals an uninterrupted run.

use std::fs;
use std::path::{Path, PathBuf};

use crate::support::*;
use serde_json::Value;
use sha2::{Digest, Sha256};

fn json(r: &Run) -> Value {
    serde_json::from_str(&r.stdout).unwrap_or_else(|e| panic!("stdout is not JSON ({e}):\n{}", r.stdout))
}

#[track_caller]
fn assert_valid(dir: &Path, f: &Path) {
    let r = pfem(dir, &["validate", f.to_str().unwrap()]);
    assert_eq!(r.code, 0, "{} invalid:\n{}{}", f.display(), r.stdout, r.stderr);
    let j = json(&pfem(dir, &["validate", "--json", f.to_str().unwrap()]).ok());
    assert_eq!(j["valid"], true, "{j}");
    assert_eq!(j["problems"].as_array().unwrap().len(), 0);
}

/// `validate` rejects `file` (exit 1) with a problem line naming `path`
/// and containing `what`.
#[track_caller]
fn assert_invalid(dir: &Path, file: &str, path: &str, what: &str) {
    let r = pfem(dir, &["validate", file]);
    assert_eq!(r.code, 1, "validate {file} should fail:\n{}{}", r.stdout, r.stderr);
    let line = r
        .stdout
        .lines()
        .find(|l| l.starts_with(&format!("{file}: {path}: ")))
        .unwrap_or_else(|| panic!("no problem line for {path} in:\n{}", r.stdout));
    assert!(line.contains(what), "{line:?} does not say {what:?}");
    let j = json(&pfem(dir, &["validate", "--json", file]));
    assert_eq!(j["valid"], false);
    assert!(
        j["problems"]
            .as_array()
            .unwrap()
            .iter()
            .any(|p| p["path"] == path && p["what"].as_str().unwrap().contains(what)),
        "{j}"
    );
}

// ------------------------------------------------------------------ validate

#[test]
fn validate_accepts_every_file_the_commands_write() {
    let d = scene_dir(SMALL);
    let p = d.path();
    let last = chain(p, 2);
    let mut files: Vec<PathBuf> = vec![p.join("c-0.h5")];
    for s in 1..=2 {
        for st in ["detect", "mesh", "solve", "project"] {
            files.push(p.join(format!("c-{s}-{st}.h5")));
        }
    }
    assert_eq!(files.last().unwrap(), &last);
    pfem(p, &["run", "scene.toml", "-o", "run", "--keep-stages", "-q"]).ok();
    let steps = step_files(&p.join("run"));
    assert_eq!(steps.len(), 5, "steps 0..=4");
    files.extend(steps);
    let stages: Vec<PathBuf> = fs::read_dir(p.join("run/stages"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(stages.len(), 4 * 3, "detect, mesh, solve of 4 steps kept");
    files.extend(stages);
    for f in &files {
        assert_valid(p, f);
    }
    // ... including the stage each claims to be.
    let j = json(&pfem(p, &["info", "--json", "c-2-mesh.h5"]).ok());
    assert_eq!((j["stage"].as_str(), j["step"].as_i64()), (Some("mesh"), Some(2)));
}

#[test]
fn validate_names_the_path_of_each_defect() {
    let d = scene_dir(SMALL);
    let p = d.path();
    pfem(p, &["init", "scene.toml", "-o", "a.h5"]).ok();
    pfem(p, &["detect", "a.h5", "-o", "d.h5"]).ok();
    pfem(p, &["mesh", "d.h5", "-o", "m.h5"]).ok();

    // A clockwise triangle (two vertices swapped).
    edit(&p.join("m.h5"), &p.join("cw.h5"), |st| {
        let n = st.points("/particles/x").unwrap().len();
        let mut t = st.index_rows::<3>("/mesh/triangles", n).unwrap();
        t[5].swap(1, 2);
        st.set_index_rows("/mesh/triangles", &t);
    });
    assert_invalid(p, "cw.h5", "/mesh/triangles", "triangle 5 is not counter-clockwise");

    // An index past the particle table.
    edit(&p.join("m.h5"), &p.join("oob.h5"), |st| {
        let n = st.points("/particles/x").unwrap().len();
        let mut t = st.index_rows::<3>("/mesh/triangles", n).unwrap();
        t[3][1] = n as u32;
        st.set_index_rows("/mesh/triangles", &t);
    });
    assert_invalid(p, "oob.h5", "/mesh/triangles", "row 3: index 25 outside 0..25");

    edit(&p.join("d.h5"), &p.join("seg.h5"), |st| {
        let n = st.points("/particles/x").unwrap().len();
        let mut s = st.index_rows::<2>("/boundary/segments", n).unwrap();
        s[0][0] = 1000;
        st.set_index_rows("/boundary/segments", &s);
    });
    assert_invalid(p, "seg.h5", "/boundary/segments", "row 0: index 1000 outside 0..25");

    // A value changed by hand, in place, with the HDF5 library: the data no
    // longer matches the recorded hash.
    fs::copy(p.join("m.h5"), p.join("hand.h5")).unwrap();
    with_h5(|| {
        let h = hdf5::File::open_rw(p.join("hand.h5")).unwrap();
        let ds = h.dataset("particles/X0").unwrap();
        let mut v = ds.read_2d::<f64>().unwrap();
        v[[4, 1]] += 0.125;
        ds.write(&v).unwrap();
    });
    assert_invalid(p, "hand.h5", "/provenance@data_hash", "does not match");
    // ... which `info` reports too.
    let j = json(&pfem(p, &["info", "--json", "hand.h5"]).ok());
    assert_eq!(j["data_hash_ok"], false);
    // ... and which no stage computes from (review F4): exit 2 naming the
    // file and the hash, nothing written.
    let before = listing(p);
    for stage in ["detect", "mesh", "solve", "project"] {
        let r = pfem(p, &[stage, "hand.h5", "-o", "from-hand.h5"]);
        assert_error(&r, 2, &["hand.h5", "/provenance@data_hash", "does not match"]);
    }
    assert_eq!(listing(p), before, "a refused input writes nothing");

    edit(&p.join("a.h5"), &p.join("dupid.h5"), |st| {
        let mut id = st.i64s("/particles/id").unwrap();
        id[9] = id[2];
        st.set_i64("/particles/id", &id);
    });
    assert_invalid(p, "dupid.h5", "/particles/id", "id 2 appears twice (rows 2 and 9)");

    edit(&p.join("a.h5"), &p.join("short.h5"), |st| {
        let mut x0 = st.points("/particles/X0").unwrap();
        x0.pop();
        st.set_points("/particles/X0", &x0);
    });
    assert_invalid(p, "short.h5", "/particles/X0", "N = 25");

    edit(&p.join("a.h5"), &p.join("set.h5"), |st| {
        st.set_i64("/sets/bc1", &[3, 99])
    });
    assert_invalid(p, "set.h5", "/sets/bc1", "index 99 outside 0..25");

    edit(&p.join("a.h5"), &p.join("inf.h5"), |st| {
        let mut f = st.tensors("/particles/F").unwrap();
        f[11][(1, 0)] = f64::INFINITY;
        st.set_tensors("/particles/F", &f);
    });
    assert_invalid(p, "inf.h5", "/particles/F", "non-finite value inf at row 11");

    // A file that claims a later stage than its data.
    edit(&p.join("a.h5"), &p.join("claims.h5"), |st| {
        st.set_attr("/", "stage", pfem::state::Attr::Str("mesh".into()))
    });
    assert_invalid(p, "claims.h5", "/mesh", "missing group");
    assert_invalid(p, "claims.h5", "/boundary", "missing group");

    edit(&p.join("a.h5"), &p.join("stage.h5"), |st| {
        st.set_attr("/", "stage", pfem::state::Attr::Str("meshing".into()))
    });
    assert_invalid(p, "stage.h5", "/@stage", "'meshing' is not one of");

    with_h5(|| {
        hdf5::File::open_rw({
            fs::copy(p.join("m.h5"), p.join("noarea.h5")).unwrap();
            p.join("noarea.h5")
        })
        .unwrap()
        .unlink("mesh/area")
        .unwrap()
    });
    assert_invalid(p, "noarea.h5", "/mesh/area", "missing dataset");

    // The originals are still valid (the defects above are the edits).
    for f in ["a.h5", "d.h5", "m.h5"] {
        assert_valid(p, &p.join(f));
    }
}

// ---------------------------------------------------------------------- info

#[test]
fn info_json_has_step_stage_sizes_and_history() {
    let d = scene_dir(SMALL);
    let p = d.path();
    let last = chain(p, 1);
    let j = json(&pfem(p, &["info", "--json", last.to_str().unwrap()]).ok());
    assert_eq!(j["schema"], "pfem-state");
    assert_eq!(j["schema_version"], pfem::state::SCHEMA_VERSION);
    assert_eq!(j["stage"], "project");
    assert_eq!(j["step"], 1);
    assert_eq!(j["scene"], "small");
    let sizes = &j["sizes"];
    assert_eq!(sizes["particles"], 25);
    assert_eq!(sizes["triangles"], 32, "4 x 4 squares, 2 triangles each");
    assert_eq!(sizes["segments"], 16, "the perimeter of the 5 x 5 block");
    assert_eq!(j["data_hash_ok"], true);
    assert_eq!(j["data_hash"].as_str().unwrap(), data_hash(&last));

    // History (schema v2): the records of the file's own load step, one per
    // command, oldest first; each record's input is the previous record's
    // output, the first one's the step file before (init's: the scene file).
    let h = j["provenance"].as_array().unwrap();
    let stages: Vec<&str> = h.iter().map(|r| r["stage"].as_str().unwrap()).collect();
    assert_eq!(stages, ["detect", "mesh", "solve", "project"]);
    let scene_sha: String = Sha256::digest(SMALL.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(h[0]["input_hash"].as_str().unwrap(), data_hash(&p.join("c-0.h5")));
    for w in h.windows(2) {
        assert_eq!(
            w[1]["input_hash"], w[0]["data_hash"],
            "{} does not name {} as its input",
            w[1]["stage"], w[0]["stage"]
        );
    }
    for (r, file) in h
        .iter()
        .zip(["c-1-detect.h5", "c-1-mesh.h5", "c-1-solve.h5", "c-1-project.h5"])
    {
        assert_eq!(r["data_hash"].as_str().unwrap(), data_hash(&p.join(file)), "{file}");
        assert!(r["command_line"].as_str().unwrap().contains(file), "{r}");
        assert!(r["program"].as_str().unwrap().starts_with("pfem "), "{r}");
        assert_eq!(r["step"], 1, "{r}");
    }
    assert_eq!(h[0]["parameters"]["alpha"], 1.0);

    // The init file: no mesh sizes yet; the human-readable form names the same facts.
    let j0 = json(&pfem(p, &["info", "--json", "c-0.h5"]).ok());
    assert_eq!((j0["stage"].as_str(), j0["step"].as_i64()), (Some("init"), Some(0)));
    assert!(j0["sizes"].get("triangles").is_none());
    let h0 = j0["provenance"].as_array().unwrap();
    assert_eq!(h0.len(), 1);
    assert_eq!(h0[0]["input_hash"].as_str().unwrap(), scene_sha);
    let text = pfem(p, &["info", "c-1-project.h5"]).ok().stdout;
    assert!(
        text.contains("step        1 (last stage: project)") && text.contains("matches the data"),
        "{text}"
    );

    // A run's step file carries detect, mesh, solve and project of its step;
    // `pfem info RUN` rebuilds the whole history from the step files.
    pfem(p, &["run", "scene.toml", "-o", "run", "--until", "2", "-q"]).ok();
    let j2 = json(&pfem(p, &["info", "--json", "run/step-0002.h5"]).ok());
    let recs = j2["provenance"].as_array().unwrap();
    assert_eq!(recs.len(), 4);
    // The states pfem run handed on in memory were not hashed (schema v5):
    // detect, mesh and solve hold data_hash "", mesh, solve and project
    // input_hash ""; detect's input is the step file before, project's data
    // hash the file's own.
    let stages: Vec<&str> = recs.iter().map(|r| r["stage"].as_str().unwrap()).collect();
    assert_eq!(stages, ["detect", "mesh", "solve", "project"]);
    for (k, r) in recs.iter().enumerate() {
        assert_eq!(r["data_hash"] == "", k < 3, "{r}");
        assert_eq!(r["input_hash"] == "", k > 0, "{r}");
    }
    assert_eq!(
        recs[0]["input_hash"].as_str().unwrap(),
        data_hash(&p.join("run/step-0001.h5"))
    );
    assert_eq!(
        recs[3]["data_hash"].as_str().unwrap(),
        data_hash(&p.join("run/step-0002.h5"))
    );
    // With --keep-stages every stage file is written, and hashed.
    pfem(
        p,
        &["run", "scene.toml", "-o", "kept", "--until", "2", "--keep-stages", "-q"],
    )
    .ok();
    let jk = json(&pfem(p, &["info", "--json", "kept/step-0002.h5"]).ok());
    for r in jk["provenance"].as_array().unwrap() {
        assert_ne!(r["data_hash"], "", "{r}");
        assert_ne!(r["input_hash"], "", "{r}");
    }
    let jr = json(&pfem(p, &["info", "--json", "run"]).ok());
    assert_eq!(jr["chain_complete"], true, "{jr}");
    let h2 = jr["history"].as_array().unwrap();
    assert_eq!(h2.len(), 1 + 2 * 4);
    for w in h2.windows(2) {
        assert_eq!(w[1]["input_hash"], w[0]["data_hash"]);
    }
}

// --------------------------------------------------------------- determinism

#[test]
fn init_is_deterministic_and_diff_names_changes() {
    let a = scene_dir(SMALL);
    let b = scene_dir(SMALL);
    pfem(a.path(), &["init", "scene.toml", "-o", "s.h5"]).ok();
    pfem(b.path(), &["init", "scene.toml", "-o", "s.h5"]).ok();
    pfem(a.path(), &["init", "scene.toml", "-o", "t.h5"]).ok();
    let (pa, pb, pt) = (a.path().join("s.h5"), b.path().join("s.h5"), a.path().join("t.h5"));
    // Same command line in another folder: the same bytes (no time stamps).
    assert_eq!(
        fs::read(&pa).unwrap(),
        fs::read(&pb).unwrap(),
        "init is not byte-reproducible"
    );
    assert_eq!(data_hash(&pa), data_hash(&pt));
    let r = pfem(a.path(), &["diff", "s.h5", "t.h5"]);
    assert_eq!(r.code, 0, "{}{}", r.stdout, r.stderr);
    assert!(r.stderr.contains("same"), "{}", r.stderr);

    // A changed spacing: other particles; the worst value is named.
    pfem(
        a.path(),
        &["init", "scene.toml", "--set", "particles.spacing=0.5", "-o", "fine.h5"],
    )
    .ok();
    assert_ne!(data_hash(&pa), data_hash(&a.path().join("fine.h5")));
    let r = pfem(a.path(), &["diff", "s.h5", "fine.h5"]);
    assert_eq!(r.code, 1, "{}{}", r.stdout, r.stderr);
    assert!(
        r.stdout.contains("DIFF /particles/id") && r.stdout.contains("DIFF /particles/x"),
        "{}",
        r.stdout
    );
    assert!(
        r.stdout
            .contains("DIFF /scene@toml: scene differs: 'spacing = 1.0' vs 'spacing = 0.5'"),
        "{}",
        r.stdout
    );
    assert!(
        r.stderr.contains("largest relative difference") && r.stderr.contains("particle id"),
        "{}",
        r.stderr
    );

    // A changed material: the init data are the same, the scene is not.
    pfem(
        a.path(),
        &["init", "scene.toml", "--set", "material.mu=900.0", "-o", "mu.h5"],
    )
    .ok();
    let r = pfem(a.path(), &["diff", "s.h5", "mu.h5"]);
    assert_eq!(r.code, 1);
    assert_eq!(
        r.stdout.trim(),
        "DIFF /scene@toml: scene differs: 'mu = 925.0' vs 'mu = 900.0'"
    );
    assert!(r.stderr.contains("1 quantities differ"), "{}", r.stderr);
}

/// The same scene bytes and parameters give the same data whichever way the
/// scene file is named on the command line (docs/method.md §9: same input and
/// parameters -> bit-identical output, so runs can be diffed).
#[test]
fn init_data_do_not_depend_on_how_the_scene_path_is_spelled() {
    let a = scene_dir(SMALL);
    let p = a.path();
    let abs = p.join("scene.toml");
    pfem(p, &["init", "scene.toml", "-o", "rel.h5"]).ok();
    pfem(p, &["init", abs.to_str().unwrap(), "-o", "abs.h5"]).ok();
    let r = pfem(p, &["diff", "rel.h5", "abs.h5"]);
    assert_eq!(
        r.code, 0,
        "same scene, other spelling of its path:\n{}{}",
        r.stdout, r.stderr
    );
    assert_eq!(data_hash(&p.join("rel.h5")), data_hash(&p.join("abs.h5")));
}

#[test]
fn diff_locates_a_single_changed_value_by_particle_id() {
    let d = scene_dir(SMALL);
    let p = d.path();
    pfem(p, &["init", "scene.toml", "-o", "a.h5"]).ok();
    // Row 13 moved by 1e-3 in y; ids reversed so that id != row.
    let rev = |st: &mut pfem::state::State| {
        let n = st.i64s("/particles/id").unwrap().len() as i64;
        st.set_i64("/particles/id", &(0..n).map(|k| 1000 - k).collect::<Vec<_>>());
    };
    edit(&p.join("a.h5"), &p.join("r.h5"), rev);
    edit(&p.join("a.h5"), &p.join("b.h5"), |st| {
        rev(st);
        let mut x = st.points("/particles/x").unwrap();
        x[13][1] += 1e-3;
        st.set_points("/particles/x", &x);
    });
    let r = pfem(p, &["diff", "--json", "r.h5", "b.h5"]);
    assert_eq!(r.code, 1);
    let j = json(&r);
    let bad: Vec<&Value> = j["entries"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["same"] == false)
        .collect();
    assert_eq!(bad.len(), 1, "{bad:?}");
    assert_eq!(bad[0]["path"], "/particles/x");
    assert_eq!(bad[0]["worst_at"], "particle id 987 component 1");
    assert!((bad[0]["max_abs"].as_f64().unwrap() - 1e-3).abs() < 1e-12);
    // A loose enough tolerance for that dataset makes them the same.
    let r = pfem(p, &["diff", "--tol", "/particles/x=2e-3,0", "r.h5", "b.h5"]);
    assert_eq!(r.code, 0, "{}{}", r.stdout, r.stderr);
}

#[test]
fn runs_are_bit_identical_and_equal_the_stage_chain() {
    let d = scene_dir(SMALL);
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "r1", "-q"]).ok();
    pfem(p, &["run", "scene.toml", "-o", "r2", "-q"]).ok();
    let (s1, s2) = (step_files(&p.join("r1")), step_files(&p.join("r2")));
    assert_eq!(s1.len(), 5);
    for (a, b) in s1.iter().zip(&s2) {
        assert_eq!(data_hash(a), data_hash(b), "{}", a.display());
        let r = pfem(p, &["diff", a.to_str().unwrap(), b.to_str().unwrap()]);
        assert_eq!(r.code, 0, "{}{}", r.stdout, r.stderr);
    }
    // The steps did something: consecutive states differ.
    assert_ne!(data_hash(&s1[3]), data_hash(&s1[4]));
    let r = pfem(p, &["diff", s1[3].to_str().unwrap(), s1[4].to_str().unwrap()]);
    assert_eq!(r.code, 1);

    // The single-stage commands give the same final state as `pfem run`,
    // and the same intermediate states as `pfem run --keep-stages`.
    let last = chain(p, 4);
    let r = pfem(p, &["diff", last.to_str().unwrap(), s1[4].to_str().unwrap()]);
    assert_eq!(r.code, 0, "{}{}", r.stdout, r.stderr);
    assert_eq!(data_hash(&last), data_hash(&s1[4]));
    pfem(p, &["run", "scene.toml", "-o", "kept", "-q", "--keep-stages"]).ok();
    for (s, step) in s1.iter().enumerate().skip(1) {
        assert_eq!(
            data_hash(&p.join(format!("kept/step-000{s}.h5"))),
            data_hash(step),
            "--keep-stages changed step {s}"
        );
        assert_eq!(
            data_hash(&p.join(format!("c-{s}-project.h5"))),
            data_hash(step),
            "chain step {s}"
        );
        for st in ["detect", "mesh", "solve"] {
            let (a, b) = (
                p.join(format!("c-{s}-{st}.h5")),
                p.join(format!("kept/stages/step-000{s}-{st}.h5")),
            );
            assert_eq!(data_hash(&a), data_hash(&b), "{}", b.display());
        }
    }

    // A changed material changes the solution; the diff names the worst value.
    pfem(
        p,
        &[
            "run",
            "scene.toml",
            "-o",
            "soft",
            "-q",
            "--set",
            "material.mu=500.0",
            "--until",
            "1",
        ],
    )
    .ok();
    let r = pfem(p, &["diff", s1[1].to_str().unwrap(), "soft/step-0001.h5"]);
    assert_eq!(r.code, 1);
    assert!(
        r.stdout.contains("DIFF /particles/x") && r.stdout.contains("DIFF /gauss/F"),
        "{}",
        r.stdout
    );
    let worst = r.stderr.lines().last().unwrap();
    assert!(
        worst.contains("largest relative difference")
            && (worst.contains("particle id") || worst.contains("triangle ids")),
        "{worst}"
    );
}

// -------------------------------------------------------------------- resume

#[test]
fn resume_equals_an_uninterrupted_run() {
    let d = scene_dir(SMALL);
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "full", "-q"]).ok();
    let r = pfem(p, &["run", "scene.toml", "-o", "part", "--until", "2", "-q"]).ok();
    assert!(r.stdout.is_empty());
    assert_eq!(step_files(&p.join("part")).len(), 3, "steps 0..=2");
    let r = pfem(p, &["resume", "part", "--json", "-q"]).ok();
    let o = json(&r);
    assert_eq!(o["resumed_from"], 2);
    assert_eq!(o["last_step"], 4);
    let (full, part) = (step_files(&p.join("full")), step_files(&p.join("part")));
    assert_eq!(part.len(), 5);
    for (a, b) in full.iter().zip(&part) {
        assert_eq!(data_hash(a), data_hash(b), "{}", b.display());
        let r = pfem(p, &["diff", a.to_str().unwrap(), b.to_str().unwrap()]);
        assert_eq!(r.code, 0, "{}{}", r.stdout, r.stderr);
    }
    // The resumed files say so in their provenance.
    let h = read(&part[4]);
    assert!(h.attr_str("/provenance", "command_line").unwrap().contains("resume"));

    // A run folder cannot be started twice, and an empty one cannot be resumed.
    let r = pfem(p, &["run", "scene.toml", "-o", "part"]);
    assert_error(&r, 2, &["part", "pfem resume"]);
    fs::create_dir(p.join("empty")).unwrap();
    let r = pfem(p, &["resume", "empty"]);
    assert_error(&r, 2, &["empty", "pfem run"]);
}

#[test]
fn resume_skips_a_broken_last_step_file() {
    let d = scene_dir(SMALL);
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "full", "-q"]).ok();
    pfem(p, &["run", "scene.toml", "-o", "part", "--until", "3", "-q"]).ok();
    // Step 3 truncated (as a non-atomic writer would leave it).
    let f3 = p.join("part/step-0003.h5");
    let bytes = fs::read(&f3).unwrap();
    fs::write(&f3, &bytes[..bytes.len() / 3]).unwrap();
    let r = pfem(p, &["resume", "part"]).ok();
    assert!(
        r.stderr.contains("step-0003.h5") && r.stderr.contains("resuming from") && r.stderr.contains("step-0002.h5"),
        "{}",
        r.stderr
    );
    for k in 3..=4 {
        let (a, b) = (
            p.join(format!("full/step-000{k}.h5")),
            p.join(format!("part/step-000{k}.h5")),
        );
        assert_eq!(data_hash(&a), data_hash(&b));
    }
}

#[test]
fn pipeline_scenes_make_valid_states() {
    let pipelines = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines");
    let mut scenes: Vec<PathBuf> = fs::read_dir(&pipelines)
        .unwrap()
        .map(|e| e.unwrap().path().join("scene.toml"))
        .filter(|p| p.is_file())
        .collect();
    scenes.sort();
    assert!(scenes.len() >= 4, "{scenes:?}");
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    for sc in &scenes {
        let name = sc.parent().unwrap().file_name().unwrap().to_string_lossy().to_string();
        let mut prev = p.join(format!("{name}-init.h5"));
        pfem(p, &["init", sc.to_str().unwrap(), "-o", prev.to_str().unwrap()]).ok();
        assert_valid(p, &prev);
        for st in ["detect", "mesh", "solve", "project"] {
            let out = p.join(format!("{name}-{st}.h5"));
            pfem(p, &[st, prev.to_str().unwrap(), "-o", out.to_str().unwrap()]).ok();
            assert_valid(p, &out);
            prev = out;
        }
        let j = json(&pfem(p, &["info", "--json", prev.to_str().unwrap()]).ok());
        assert_eq!(
            j["scene"].as_str(),
            Some(name.as_str()),
            "the run is named after its folder"
        );
    }
}

/// Reorder the particle rows of a whole state by `perm` (new row k = old row
/// perm[k]): per-particle arrays are permuted, index tables renumbered; ids,
/// per-triangle and per-segment rows stay. The same state, stored differently.
fn permute_particles(st: &mut pfem::state::State, perm: &[usize]) {
    use pfem::state::Data;
    let n = perm.len();
    let mut new_row = vec![0i64; n];
    for (k, &old) in perm.iter().enumerate() {
        new_row[old] = k as i64;
    }
    let index_tables = [
        "/boundary/segments",
        "/mesh/triangles",
        "/mesh/free",
        "/mesh/dangling",
        "/transfer/triangles",
    ];
    let per_particle = |p: &str| {
        p.starts_with("/particles/")
            || matches!(
                p,
                "/solution/xi" | "/solution/u" | "/solution/reaction" | "/boundary/on_boundary"
            )
    };
    let paths: Vec<String> = st.data.keys().cloned().collect();
    for p in paths {
        let d = st.get(&p).unwrap().clone();
        let is_index = index_tables.contains(&p.as_str()) || p.starts_with("/sets/");
        let new = match d {
            Data::I64(a) if is_index => Data::I64(a.mapv(|i| new_row[i as usize])),
            d if per_particle(&p) => {
                assert_eq!(d.shape()[0], n, "{p}");
                let rows: Vec<usize> = perm.to_vec();
                match d {
                    Data::F64(a) => Data::F64(a.select(ndarray::Axis(0), &rows)),
                    Data::I64(a) => Data::I64(a.select(ndarray::Axis(0), &rows)),
                    Data::U8(a) => Data::U8(a.select(ndarray::Axis(0), &rows)),
                }
            }
            d => d,
        };
        st.set(&p, new);
    }
    // Sets stay sorted row lists.
    let sets: Vec<String> = st.data.keys().filter(|k| k.starts_with("/sets/")).cloned().collect();
    for s in sets {
        let mut v = st.i64s(&s).unwrap();
        v.sort_unstable();
        st.set_i64(&s, &v);
    }
}

/// `pfem diff` matches particles by id: a state with its particle rows
/// reordered is the same state, at every stage, with either F transfer.
#[test]
fn diff_sees_through_a_particle_permutation() {
    let d = scene_dir(SMALL);
    let p = d.path();
    for transfer in ["project", "carry"] {
        let out = format!("run-{transfer}");
        pfem(
            p,
            &[
                "run",
                "scene.toml",
                "-o",
                &out,
                "-q",
                "--until",
                "2",
                "--keep-stages",
                "--set",
                &format!("solver.transfer={transfer}"),
            ],
        )
        .ok();
        let n = 25;
        // A fixed scrambling of the rows: k -> 7k + 3 mod 25 (7 is invertible mod 25).
        let perm: Vec<usize> = (0..n).map(|k| (7 * k + 3) % n).collect();
        for f in [
            "step-0000.h5",
            "stages/step-0002-detect.h5",
            "stages/step-0002-mesh.h5",
            "step-0002.h5",
        ] {
            let src = p.join(&out).join(f);
            let dst = p.join(format!("perm-{transfer}.h5"));
            edit(&src, &dst, |st| permute_particles(st, &perm));
            assert!(
                pfem::state::schema::validate(&read(&dst)).is_empty(),
                "the permuted {f} is a valid state"
            );
            let r = pfem(p, &["diff", src.to_str().unwrap(), dst.to_str().unwrap()]);
            assert_eq!(
                r.code, 0,
                "transfer = {transfer}, {f} vs its permutation:\n{}{}",
                r.stdout, r.stderr
            );
        }
    }
}

/// Step and stage files deflate by default only the large datasets that
/// deflate shrinks to at most 0.7 of their bytes (issue 13: deflating every
/// dataset made most of a large step's write time for about 25 % of its
/// size); `[output] compression = true` deflates every large dataset. The arrays are the same either way; only the stored scene
/// holds the key (it is left out when false).
#[test]
fn compression_only_where_it_pays_by_default_and_everywhere_by_output_compression() {
    let d = scene_dir(SMALL);
    let p = d.path();
    // 201 x 201 particles: /particles/x has 80,802 values, above the threshold.
    let big = [
        "--set",
        "particles.width=50.0",
        "--set",
        "particles.height=50.0",
        "--set",
        "particles.spacing=0.25",
    ];
    let mut plain = vec!["init", "scene.toml", "-o", "plain.h5"];
    plain.extend(big);
    pfem(p, &plain).ok();
    let mut deflated = vec![
        "init",
        "scene.toml",
        "-o",
        "deflated.h5",
        "--set",
        "output.compression=true",
    ];
    deflated.extend(big);
    pfem(p, &deflated).ok();
    let filtered = |f: &str, ds: &str| {
        with_h5(|| {
            let h = hdf5::File::open(p.join(f)).unwrap();
            let ds = h.dataset(ds).unwrap();
            (ds.is_chunked(), !ds.filters().is_empty())
        })
    };
    // By default a dataset is deflated only where deflate pays (docs/state-layout.md,
    // *Storage*): a filtered one holds at most 0.7 of its raw bytes; with
    // output.compression every big dataset is deflated.
    let stored_share = |f: &str, ds: &str| {
        with_h5(|| {
            let h = hdf5::File::open(p.join(f)).unwrap();
            let ds = h.dataset(ds).unwrap();
            ds.storage_size() as f64 / (ds.size() * ds.dtype().unwrap().size()) as f64
        })
    };
    for ds in ["particles/x", "particles/F"] {
        let (chunked, filters) = filtered("plain.h5", ds);
        assert_eq!(chunked, filters, "{ds} in plain.h5: chunked only to be deflated");
        if filters {
            assert!(
                stored_share("plain.h5", ds) <= 0.7,
                "{ds} in plain.h5 deflated without paying"
            );
        }
        assert_eq!(filtered("deflated.h5", ds), (true, true), "{ds} in deflated.h5");
    }
    // (At step 0 every big dataset is a lattice or the identity, which
    // deflate shrinks: both files may be the same size.)
    let size = |f: &str| fs::metadata(p.join(f)).unwrap().len();
    assert!(
        size("deflated.h5") <= size("plain.h5"),
        "{} vs {}",
        size("deflated.h5"),
        size("plain.h5")
    );
    // The same data: only the stored scene differs (the key is kept when true).
    let r = pfem(p, &["diff", "--atol", "0", "--rtol", "0", "plain.h5", "deflated.h5"]);
    assert!(
        r.stdout.contains("/scene@toml") || r.stderr.contains("/scene@toml"),
        "{}{}",
        r.stdout,
        r.stderr
    );
    // ... and a stage keeps the scene's choice.
    pfem(p, &["detect", "deflated.h5", "-o", "d.h5"]).ok();
    assert_eq!(filtered("d.h5", "particles/x"), (true, true));
    pfem(p, &["detect", "plain.h5", "-o", "dp.h5"]).ok();
    assert_eq!(filtered("dp.h5", "particles/x"), filtered("plain.h5", "particles/x"));
}
