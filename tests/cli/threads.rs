//! `pfem --threads N` (and `--factor-threads N`): the same step files (data
//! hashes) for every thread count, and the predicted start (docs/method.md §4.6) through the real binary.

use crate::support::*;

/// A block of 71 x 71 particles: 9,800 triangles, more than one chunk of the
/// parallel element loop (8,192), so the ordered additions are exercised.
const BLOCK: &str = r#"name = "block"
[particles]
shape = "rectangle"
width = 70.0
height = 70.0
spacing = 1.0
[material]
model = "neo-hooke"
mu = 925.0
lambda = 2160.0
[alpha_shape]
alpha = 1.0
[steps]
count = 20
[[bc]]
on = "bottom"
fix = ["ux", "uy"]
[[bc]]
on = "top"
displace = { uy = 14.0 }
"#;

#[test]
fn every_thread_count_gives_the_same_step_files() {
    let d = scene_dir(BLOCK);
    for t in ["1", "2", "3"] {
        pfem(
            d.path(),
            &[
                "--threads",
                t,
                "run",
                "scene.toml",
                "-o",
                &format!("t{t}"),
                "--until",
                "3",
                "-q",
            ],
        )
        .ok();
    }
    // The element loops on 2 threads, the factorisation on 1.
    pfem(
        d.path(),
        &[
            "--threads",
            "2",
            "--factor-threads",
            "1",
            "run",
            "scene.toml",
            "-o",
            "t2f1",
            "--until",
            "3",
            "-q",
        ],
    )
    .ok();
    for s in 1..=3 {
        let name = format!("step-{s:04}.h5");
        let h1 = data_hash(&d.path().join("t1").join(&name));
        for t in ["2", "3", "2f1"] {
            assert_eq!(
                h1,
                data_hash(&d.path().join(format!("t{t}")).join(&name)),
                "{name}, {t} threads"
            );
        }
    }
    // Steps 2 and 3 had a predicted start, so it is covered too.
    let st = read(&d.path().join("t2/step-0003.h5"));
    assert_eq!(st.attr_str("/solution", "predictor"), Some("predicted"));
}

#[test]
fn threads_must_be_a_positive_count() {
    let d = scene_dir(BLOCK);
    let r = pfem(d.path(), &["--threads", "0", "run", "scene.toml", "-o", "x"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("--threads"), "{}", r.stderr);
    let r = pfem(d.path(), &["--factor-threads", "0", "run", "scene.toml", "-o", "x"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("--factor-threads"), "{}", r.stderr);
}

/// With the predictor the positions agree with the run without it to about
/// the Newton tolerance; without it no step file holds the carried
/// increments (so those files are as before the predictor).
#[test]
fn predictor_on_and_off() {
    let d = scene_dir(SMALL);
    let off = format!("{SMALL}\n[solver]\npredictor = false\n");
    std::fs::write(d.path().join("off.toml"), off).unwrap();
    pfem(d.path(), &["run", "scene.toml", "-o", "on", "-q"]).ok();
    pfem(d.path(), &["run", "off.toml", "-o", "off", "-q"]).ok();
    for s in 1..=4u32 {
        let name = format!("step-{s:04}.h5");
        let (a, b) = (
            read(&d.path().join("on").join(&name)),
            read(&d.path().join("off").join(&name)),
        );
        assert!(!b.has("/particles/u_prev") && b.attr_str("/solution", "predictor").is_none());
        assert_eq!(a.has("/particles/u_prev"), s >= 2, "{name}");
        assert_eq!(a.has("/particles/u_prev2"), s >= 3, "{name}");
        let (xa, xb) = (a.points("/particles/x").unwrap(), b.points("/particles/x").unwrap());
        let d = xa
            .iter()
            .zip(&xb)
            .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
            .fold(0.0, f64::max);
        // tol = 1e-10 relative residual; 0.8 mm of motion (measured below 1e-10).
        assert!(d < 1e-8, "{name}: {d:e}");
    }
}

/// `pfem resume --set solver.predictor=false` turns the predictor off from
/// the next step on: the run's first steps equal those of a run with the
/// predictor, the later ones carry no increments, and a later resume accepts
/// both kinds of step file as one run.
#[test]
fn resume_set_turns_the_predictor_off() {
    let d = scene_dir(SMALL);
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "run", "-q", "--until", "2"]).ok();
    pfem(p, &["run", "scene.toml", "-o", "on", "-q"]).ok();
    pfem(
        p,
        &["resume", "run", "-q", "--set", "solver.predictor=false", "--until", "3"],
    )
    .ok();
    for s in 1..=2u32 {
        let name = format!("step-{s:04}.h5");
        assert_eq!(
            data_hash(&p.join("run").join(&name)),
            data_hash(&p.join("on").join(&name))
        );
    }
    let st = read(&p.join("run/step-0003.h5"));
    assert!(
        st.attr_str("/solution", "predictor").is_none(),
        "step 3 used the predictor"
    );
    assert!(!pfem::pipeline::scene_of(&st).unwrap().solver.predictor);
    pfem(p, &["resume", "run", "-q"]).ok();
    assert!(p.join("run/step-0004.h5").exists());
}

/// `pfem detect` and `pfem mesh` as stage commands on an exact grid of
/// 151 x 151 particles (every cell a co-circular tie; 45,000 triangles,
/// several chunks of the parallel passes): the same files for 1, 2 and 3
/// threads. `pfem detect` classifies on the triangulation before its
/// canonical form: its boundary is that of the detect of a run, which keeps
/// the canonical triangulation for mesh (`GeomCache`). (`pfem mesh`'s
/// complex built from the triangulation before its canonical form is tested
/// against the canonical one in `tests/geometry/alpha.rs`.)
#[test]
fn detect_and_mesh_commands_give_the_same_files_for_every_thread_count() {
    let scene = BLOCK
        .replace("width = 70.0", "width = 150.0")
        .replace("height = 70.0", "height = 150.0");
    let d = scene_dir(&scene);
    let p = d.path();
    pfem(p, &["init", "scene.toml", "-o", "s0.h5"]).ok();
    for t in ["1", "2", "3"] {
        pfem(p, &["--threads", t, "detect", "s0.h5", "-o", &format!("d{t}.h5")]).ok();
        pfem(
            p,
            &["--threads", t, "mesh", &format!("d{t}.h5"), "-o", &format!("m{t}.h5")],
        )
        .ok();
    }
    for stage in ["d", "m"] {
        let h1 = data_hash(&p.join(format!("{stage}1.h5")));
        for t in ["2", "3"] {
            assert_eq!(h1, data_hash(&p.join(format!("{stage}{t}.h5"))), "{stage}, {t} threads");
        }
    }
    // the root attributes (stage, step) are the stamp's: compare the groups
    let same = |a: &pfem::state::State, file: &str, group: &str| {
        assert_ne!(
            a.subtree(group).data_hash(),
            pfem::state::State::default().data_hash(),
            "{group} holds data"
        );
        assert_eq!(
            a.subtree(group).data_hash(),
            read(&p.join(file)).subtree(group).data_hash(),
            "{file}: {group}"
        );
    };
    let mut cache = pfem::pipeline::GeomCache::default();
    let (det, _) = pfem::pipeline::detect_with(&read(&p.join("s0.h5")), &Default::default(), &mut cache).unwrap();
    same(&det, "d1.h5", "/boundary");
    same(&det, "d1.h5", "/particles");
}
