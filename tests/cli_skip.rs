//! Re-running a stage on unchanged input and options does no work and says
//! so; the skip does not change the result; any change (input, options,
//! `--force`) recomputes.

#[path = "cli_common.rs"]
mod common;

use std::fs;

use common::*;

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
        assert!(!first.stderr.contains("skipped"), "{stage}: first run must do the work");
        let bytes = fs::read(p.join(output)).unwrap();
        let again = pfem(p, &[stage, input, "-o", output]);
        assert_eq!(again.code, 0, "{stage}: {}", again.stderr);
        assert!(again.stderr.contains("is up to date") && again.stderr.contains("skipped"), "{stage}: {}", again.stderr);
        assert_eq!(fs::read(p.join(output)).unwrap(), bytes, "{stage}: a skipped stage leaves its output untouched");
        // --force recomputes, and the recomputed data equal the skipped file's.
        let hash = data_hash(&p.join(output));
        let forced = pfem(p, &[stage, input, "-o", output, "--force"]);
        assert_eq!(forced.code, 0, "{stage}: {}", forced.stderr);
        assert!(!forced.stderr.contains("skipped"));
        assert_eq!(data_hash(&p.join(output)), hash, "{stage}: recomputing gives the same data");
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
    assert!(!other.stderr.contains("skipped"), "a changed option recomputes: {}", other.stderr);
    // A changed scene changes the input hash of init.
    fs::write(p.join("scene.toml"), small_with("material", "mu", "900.0")).unwrap();
    let init = pfem(p, &["init", "scene.toml", "-o", "s0.h5"]);
    assert_eq!(init.code, 0);
    assert!(!init.stderr.contains("skipped"), "{}", init.stderr);
    // ... and so the detect input: not skipped either, though the options are the same as the first run.
    let det = pfem(p, &["detect", "s0.h5", "-o", "d1.h5", "--alpha", "1.3"]);
    assert!(!det.stderr.contains("skipped"), "{}", det.stderr);
}
