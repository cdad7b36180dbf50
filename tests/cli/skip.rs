//! Re-running a stage on unchanged input and options does no work and says
//! so; the skip does not change the result; any change (input, options,
//! `--force`) recomputes.

use std::fs;

use crate::support::*;

#[test]
fn rerun_of_each_stage_on_unchanged_input_is_skipped() {
    let d = scene_dir(SMALL);
    let p = d.path();
    let chain: [(&str, &str, &str); 5] = [
        ("init", "scene.toml", "s0.h5"),
        ("detect", "s0.h5", "d1.h5"),
        ("mesh", "d1.h5", "m1.h5"),
        ("solve", "m1.h5", "s1.h5"),
        ("project", "s1.h5", "p1.h5"),
    ];
    for (stage, input, output) in chain {
        let first = pfem(p, &[stage, input, "-o", output]);
        assert_eq!(first.code, 0, "{stage}: {}", first.stderr);
        assert!(
            !first.stderr.contains("is up to date"),
            "{stage}: first run must do the work"
        );
        let bytes = fs::read(p.join(output)).unwrap();
        let again = pfem(p, &[stage, input, "-o", output]);
        assert_eq!(again.code, 0, "{stage}: {}", again.stderr);
        assert!(
            again.stderr.contains("is up to date") && again.stderr.contains("skipped"),
            "{stage}: {}",
            again.stderr
        );
        assert_eq!(
            fs::read(p.join(output)).unwrap(),
            bytes,
            "{stage}: a skipped stage leaves its output untouched"
        );
        // --force recomputes, and the recomputed data equal the skipped file's.
        let hash = data_hash(&p.join(output));
        let forced = pfem(p, &[stage, input, "-o", output, "--force"]);
        assert_eq!(forced.code, 0, "{stage}: {}", forced.stderr);
        assert!(!forced.stderr.contains("is up to date"));
        assert_eq!(
            data_hash(&p.join(output)),
            hash,
            "{stage}: recomputing gives the same data"
        );
    }
}

#[test]
fn changed_options_or_input_are_not_skipped() {
    let d = scene_dir(SMALL);
    let p = d.path();
    assert_eq!(pfem(p, &["init", "scene.toml", "-o", "s0.h5"]).code, 0);
    assert_eq!(pfem(p, &["detect", "s0.h5", "-o", "d1.h5"]).code, 0);
    let other = pfem(p, &["detect", "s0.h5", "-o", "d1.h5", "--alpha", "1.3"]);
    assert_eq!(other.code, 0);
    assert!(
        !other.stderr.contains("is up to date"),
        "a changed option recomputes: {}",
        other.stderr
    );
    // A changed scene changes the input hash of init.
    fs::write(p.join("scene.toml"), small_with("material", "mu", "900.0")).unwrap();
    let init = pfem(p, &["init", "scene.toml", "-o", "s0.h5"]);
    assert_eq!(init.code, 0);
    assert!(!init.stderr.contains("is up to date"), "{}", init.stderr);
    // ... and so the detect input: not skipped either, though the options are the same as the first run.
    let det = pfem(p, &["detect", "s0.h5", "-o", "d1.h5", "--alpha", "1.3"]);
    assert!(!det.stderr.contains("is up to date"), "{}", det.stderr);
}

/// The `summary.jsonl` line of every step of `pfem run` in `dir/run`.
fn summary_lines(dir: &std::path::Path) -> Vec<serde_json::Value> {
    fs::read_to_string(dir.join("run/summary.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn listed(v: &serde_json::Value, key: &str, needle: &str) -> bool {
    v[key]
        .as_array()
        .unwrap()
        .iter()
        .any(|x| x.as_str().unwrap().contains(needle))
}

#[test]
fn run_summary_lists_stage_times_and_what_was_reused_or_skipped() {
    // A hex lattice: its Delaunay triangulation has no ties, so the mesh stays
    // the same over the steps and the solver's caches are reused.
    let scene = format!(
        "{}[output]\nfields = [\"eig_C\"]\n",
        small_with("particles", "lattice", "\"hex\"")
    );
    let d = scene_dir(&scene);
    let p = d.path();
    let r = pfem(p, &["run", "scene.toml", "-o", "run", "--verbose"]).ok();
    let lines = summary_lines(p);
    assert_eq!(lines.len(), 4);
    for (k, v) in lines.iter().enumerate() {
        let step = k as u32 + 1;
        for stage in ["detect", "mesh", "solve", "project", "write"] {
            let t = v["seconds"][stage]
                .as_f64()
                .unwrap_or_else(|| panic!("step {step}: no time for {stage}"));
            assert!((0.0..60.0).contains(&t), "step {step} {stage}: {t} s");
        }
        assert!(listed(v, "skipped", "solve: contact search (no tool)"), "{v}");
        assert!(listed(v, "skipped", "solve: eig_vec"), "{v}");
        assert!(listed(v, "skipped", "solve: stress"), "{v}");
        assert!(listed(v, "reused", "mesh: alpha-complex of detect"), "{v}");
        // The oracle for the solver's reuse: the mesh of this step equals the previous one.
        let tri = |s: u32| {
            read(&p.join(format!("run/step-{s:04}.h5")))
                .get("/mesh/triangles")
                .cloned()
        };
        let same_mesh = step > 1 && tri(step) == tri(step - 1);
        assert_eq!(
            listed(v, "reused", "solve: assembly pattern and symbolic factorisation"),
            same_mesh,
            "step {step}: {v}"
        );
        assert_eq!(
            listed(v, "reused", "detect: triangulation of the previous step"),
            step > 1,
            "step {step}: warm detect from step 2 on: {v}"
        );
        assert_eq!(
            listed(v, "reused", "solve: exact Gauss-point F of 28 of 28 triangles"),
            same_mesh,
            "step {step}: carry-over: {v}"
        );
    }
    assert!(
        lines.iter().skip(1).any(|v| listed(v, "reused", "symbolic")),
        "the hex block keeps its mesh: some step must reuse"
    );
    // The human line says the same on stderr (with --verbose).
    assert!(
        r.stderr.contains("reused: mesh: alpha-complex of detect")
            && r.stderr.contains("skipped: solve: contact search (no tool)"),
        "{}",
        r.stderr
    );
}

#[test]
fn skipped_outputs_do_not_change_the_result() {
    let full = scene_dir(SMALL);
    let lean = scene_dir(&format!("{SMALL}[output]\nfields = [\"eig_C\"]\n"));
    for d in [&full, &lean] {
        pfem(d.path(), &["run", "scene.toml", "-o", "run"]).ok();
    }
    let a = read(&full.path().join("run/step-0004.h5"));
    let b = read(&lean.path().join("run/step-0004.h5"));
    assert!(a.has("/gauss/eig_vec") && a.has("/gauss/stress"));
    assert!(
        !b.has("/gauss/eig_vec") && !b.has("/gauss/stress"),
        "not asked for, not written"
    );
    let mut compared = 0;
    for (path, data) in &b.data {
        if path.starts_with("/provenance") || path.starts_with("/VTKHDF") || path.starts_with("/scene") {
            continue;
        }
        assert_eq!(
            a.get(path),
            Some(data),
            "{path} differs when eig_vec and stress are skipped"
        );
        compared += 1;
    }
    assert!(compared >= 15, "compared {compared} datasets");
}
