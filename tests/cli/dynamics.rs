//! Implicit dynamics through the real binary (docs/method.md §13): the
//! velocity and acceleration carried in the step files across remeshing
//! (`pfem run` = the stage commands), a run killed and resumed equal to an
//! uninterrupted one (with adaptive sub-increments too), a loose piece that
//! falls freely while the supported one hangs, and the scene keys' errors.

use std::fs;

use crate::support::*;

/// The small block (bottom fixed, top pulled up by 0.8 over the duration)
/// with inertia: about 0.3 of its first period per step, so it rings.
fn dynamic_small(count: u32, extra_solver: &str) -> String {
    let s = small_with("steps", "count", &count.to_string());
    let s = s.replace("[steps]\n", "[steps]\ndt = 2e-6\n");
    let s = s.replace("lambda = 2160.0\n", "lambda = 2160.0\ndensity = 1e-9\n");
    assert!(s.contains("dt = 2e-6") && s.contains("density = 1e-9"), "{s}");
    format!("{s}[solver]\ndynamics = \"bossak\"\n{extra_solver}")
}

fn points(st: &pfem::state::State, path: &str) -> Vec<[f64; 2]> {
    st.f64s(path)
        .unwrap_or_else(|e| panic!("{path}: {e}"))
        .chunks(2)
        .map(|c| [c[0], c[1]])
        .collect()
}

#[test]
fn dynamic_run_carries_velocity_and_equals_the_stage_chain() {
    let d = scene_dir(&dynamic_small(4, ""));
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "r", "-q"]).ok();
    let steps = step_files(&p.join("r"));
    assert_eq!(steps.len(), 5);
    let last = chain(p, 4);
    assert_eq!(data_hash(&last), data_hash(&steps[4]));
    let r = pfem(
        p,
        &[
            "diff",
            "--atol",
            "0",
            "--rtol",
            "0",
            last.to_str().unwrap(),
            steps[4].to_str().unwrap(),
        ],
    );
    assert_eq!(r.code, 0, "{}{}", r.stdout, r.stderr);
    // The velocity of each step file is the Newmark update of the one before:
    // v1 = v0 + dt ((1 - gamma) a0 + gamma a1), and the fixed bottom is at rest.
    let rho = pfem::scene::DEFAULT_SPECTRAL_RADIUS;
    let alpha_b = (rho - 1.0) / (rho + 1.0);
    let gamma = 0.5 - alpha_b;
    for k in 2..=4 {
        let (a, b) = (read(&steps[k - 1]), read(&steps[k]));
        let (v0, a0) = (points(&a, "/particles/v"), points(&a, "/particles/a"));
        let (v1, a1) = (points(&b, "/particles/v"), points(&b, "/particles/a"));
        let mut moving = 0;
        for i in 0..v0.len() {
            for c in 0..2 {
                let want = v0[i][c] + 2e-6 * ((1.0 - gamma) * a0[i][c] + gamma * a1[i][c]);
                assert!(
                    (v1[i][c] - want).abs() <= 1e-9 * (want.abs() + 1.0),
                    "step {k} particle {i}"
                );
                moving += (v1[i][c].abs() > 1.0) as usize;
            }
        }
        assert!(moving > 5, "the block moves in step {k}");
        let x0 = points(&b, "/particles/X0");
        for (i, q) in x0.iter().enumerate() {
            if q[1] == 0.0 {
                assert_eq!(v1[i], [0.0, 0.0], "the fixed bottom is at rest");
            }
        }
        assert!((b.attr_f64("/solution", "time").unwrap() - k as f64 * 2e-6).abs() < 1e-20);
        assert!(b.attr_f64("/solution", "kinetic_energy").unwrap() > 0.0);
    }
    // The results table's time column is step * dt.
    let r = pfem(p, &["results", "r", "--json"]).ok();
    let rows: serde_json::Value = serde_json::from_str(&r.stdout).unwrap();
    for (k, row) in rows.as_array().unwrap().iter().enumerate() {
        assert!((row["time"].as_f64().unwrap() - k as f64 * 2e-6).abs() < 1e-20, "{row}");
    }
    // summary.jsonl reports the dynamics per step.
    let text = fs::read_to_string(p.join("r/summary.jsonl")).unwrap();
    for (k, l) in text.lines().enumerate() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert_eq!(v["dynamics"]["loose_pieces"], 0, "{l}");
        assert!((v["dynamics"]["time"].as_f64().unwrap() - (k + 1) as f64 * 2e-6).abs() < 1e-20);
    }
}

/// `pfem run` of a dynamic scene with adaptive sub-increments, killed by
/// SIGKILL after step 3 and resumed: every step file equals the
/// uninterrupted run's (data hash).
#[test]
fn killed_dynamic_run_resumes_bit_identical() {
    for count in [24u32, 96, 384] {
        let Some((d, done)) =
            crate::kill::killed_run_of(&dynamic_small(count, "growth = 2.0\nmin_fraction = 1e-4\n"), count)
        else {
            continue; // it finished first
        };
        let p = d.path();
        let run_dir = p.join("killed");
        pfem(p, &["resume", "killed", "-q"]).ok();
        let (a, _) = crate::kill::same_as_uninterrupted(p, &run_dir, count);
        let last = read(a.last().unwrap());
        assert!(last.f64s("/particles/v").is_ok());
        assert!(last.attr_f64("/particles", "next_sub_increment").is_some());
        eprintln!(
            "killed after {done} of {} step files, resumed to the same bits",
            count + 1
        );
        return;
    }
    panic!("pfem run always finished before it could be killed");
}

/// Two blocks, one fixed on its left edge, one with no support at all,
/// under gravity `g = b / rho`: dynamic, the loose block falls freely
/// (`u = -g t^2 / 2` at every particle, stress free) and is reported loose
/// every step; quasi-static, it is held still (`u = 0`) and reported held.
#[test]
fn a_loose_piece_falls_freely_and_is_reported() {
    let mut rows = vec!["x,y".to_string()];
    for ox in [0, 8] {
        for j in 0..5 {
            for i in 0..5 {
                rows.push(format!("{},{j}", ox + i));
            }
        }
    }
    let (g, dt, count) = (1e4, 1e-3, 5u32);
    let dynamic = format!(
        r#"name = "two"
[particles]
shape = "file"
file = "two.csv"
[material]
density = 1e-9
[steps]
count = {count}
dt = {dt:e}
[loads]
body_force = [0.0, -1e-5]
[solver]
dynamics = "bossak"
[[bc]]
on = {{ box = [-0.1, -0.1, 0.1, 4.1] }}
fix = ["ux", "uy"]
"#
    );
    let d = scene_dir(&dynamic);
    let p = d.path();
    fs::write(p.join("two.csv"), rows.join("\n") + "\n").unwrap();
    pfem(p, &["run", "scene.toml", "-o", "dyn", "-q"]).ok();
    let steps = step_files(&p.join("dyn"));
    let last = read(&steps[count as usize]);
    let (x, x0) = (points(&last, "/particles/x"), points(&last, "/particles/X0"));
    let t = count as f64 * dt;
    let fall = 0.5 * g * t * t;
    let mut worst: f64 = 0.0;
    for (q, q0) in x.iter().zip(&x0).filter(|(_, q0)| q0[0] >= 8.0) {
        worst = worst.max((q[0] - q0[0]).abs()).max((q[1] - (q0[1] - fall)).abs());
    }
    println!("loose block: fell {fall} mm, worst deviation {worst:e} mm");
    assert!(worst < 1e-9 * fall, "{worst:e}");
    // The supported block hangs: its free end sags, less than the fall.
    let sag = x
        .iter()
        .zip(&x0)
        .filter(|(_, q0)| q0[0] == 4.0)
        .map(|(q, q0)| q0[1] - q[1])
        .fold(0.0, f64::max);
    assert!(sag > 0.0 && sag < fall, "{sag} vs {fall}");
    let text = fs::read_to_string(p.join("dyn/summary.jsonl")).unwrap();
    for l in text.lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert_eq!(v["dynamics"]["loose_pieces"], 1, "{l}");
        assert_eq!(v["results"]["pieces"], 2, "{l}");
    }
    // Quasi-static: the loose block is held still and counted.
    let qs = dynamic
        .replace("dynamics = \"bossak\"\n", "")
        .replace(&format!("dt = {dt:e}\n"), "");
    fs::write(p.join("scene.toml"), qs).unwrap();
    pfem(p, &["run", "scene.toml", "-o", "qs", "-q"]).ok();
    let last = read(&step_files(&p.join("qs"))[count as usize]);
    assert_eq!(last.attr_i64("/solution", "held_pieces"), Some(1));
    let (x, x0) = (points(&last, "/particles/x"), points(&last, "/particles/X0"));
    for (q, q0) in x.iter().zip(&x0).filter(|(_, q0)| q0[0] >= 8.0) {
        assert_eq!(q, q0);
    }
    assert!(last.f64s("/particles/v").is_err());
}

#[test]
fn dynamics_keys_are_checked_with_the_key_named() {
    let small = small_with("steps", "count", "2");
    for (text, code, needles) in [
        (
            format!("{small}[solver]\ndynamics = \"bossak\"\n"),
            2,
            vec!["material.density", "missing", "bossak"],
        ),
        (
            dynamic_small(2, "").replace("density = 1e-9", "density = -1"),
            2,
            vec!["material.density", "must be > 0"],
        ),
        (
            dynamic_small(2, "").replace("dt = 2e-6\n", ""),
            2,
            vec!["steps.dt", "missing", "steps.duration"],
        ),
        (
            dynamic_small(2, "").replace("dt = 2e-6\n", "dt = 2e-6\nduration = 1e-5\n"),
            2,
            vec!["steps.duration", "not both"],
        ),
        (
            small_with("steps", "dt", "1e-3"),
            2,
            vec!["steps.dt", "only for a dynamic solve"],
        ),
        (
            dynamic_small(2, "spectral_radius = 0.3\n"),
            2,
            vec!["solver.spectral_radius", "[0.5, 1]", "0.3"],
        ),
        (
            format!("{small}[solver]\ngrowth = 0.5\n"),
            2,
            vec!["solver.growth", "[1, 10]"],
        ),
        (
            format!("{small}[solver]\nmin_fraction = 1\n"),
            2,
            vec!["solver.min_fraction", "[0, 1)"],
        ),
        (
            format!("{small}[loads]\ninitial_velocity = [1.0, 0.0]\n"),
            2,
            vec!["loads.initial_velocity", "only for a dynamic solve"],
        ),
    ] {
        let d = scene_dir(&text);
        let r = pfem(d.path(), &["init", "scene.toml", "-o", "s.h5"]);
        assert_error(&r, code, &needles);
        assert!(!d.path().join("s.h5").exists());
    }
}

/// A free body (no `[[bc]]`) with `loads.initial_velocity` moves rigidly
/// through detect, mesh and remeshing: `x = X0 + t v0` at every step, and
/// the piece is reported loose (not held). Exact to round-off: once
/// remeshing interpolates `F_old` (`I` up to 1e-16), the elastic forces'
/// rounding `eps (mu + lambda) h_e` moves the rigid modes, which only the
/// inertia stiffness `c m ~ m / dt^2` holds, by `eps (omega_max dt)^2` of
/// the size per step: with `dt = 1e-3` s (`omega_max dt ~ 4e3`) that was
/// 4e-10 mm after 6 steps; here `dt = 1e-5` s (`omega_max dt ~ 40`).
#[test]
fn a_free_body_moves_uniformly_through_the_run() {
    let text = r#"name = "free"
[particles]
shape = "rectangle"
width = 4.0
height = 3.0
spacing = 1.0
[material]
density = 1e-9
[steps]
count = 6
duration = 6e-5
[loads]
initial_velocity = [30000.0, -20000.0]
[solver]
dynamics = "bossak"
spectral_radius = 0.6
"#;
    let d = scene_dir(text);
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "r", "-q"]).ok();
    let steps = step_files(&p.join("r"));
    assert_eq!(steps.len(), 7);
    for (k, f) in steps.iter().enumerate().skip(1) {
        let st = read(f);
        let (x, x0, v) = (
            points(&st, "/particles/x"),
            points(&st, "/particles/X0"),
            points(&st, "/particles/v"),
        );
        let t = k as f64 * 1e-5;
        assert_eq!(st.attr_i64("/solution", "held_pieces"), Some(0));
        assert_eq!(st.attr_i64("/solution", "loose_pieces"), Some(1));
        for i in 0..x.len() {
            assert!(
                (x[i][0] - (x0[i][0] + 30000.0 * t)).abs() < 1e-10,
                "step {k} particle {i}"
            );
            assert!(
                (x[i][1] - (x0[i][1] - 20000.0 * t)).abs() < 1e-10,
                "step {k} particle {i}"
            );
            assert!(
                (v[i][0] - 30000.0).abs() < 1e-5 && (v[i][1] + 20000.0).abs() < 1e-5,
                "{:?}",
                v[i]
            );
        }
    }
}
