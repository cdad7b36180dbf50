//! The per-step line of `pfem run` and `pfem resume` on stderr (issue 15):
//! step, load factor, the main reaction, the first separation when it
//! happens, the time left; the internals (counts, times, reused, skipped)
//! only with `--verbose`, and always in `summary.jsonl`.

use std::fs;
use std::path::Path;

use serde_json::Value;

use super::support::*;

fn summary(p: &Path, run: &str) -> Vec<Value> {
    fs::read_to_string(p.join(run).join("summary.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// The lines of stderr that start with `step `.
fn step_lines(stderr: &str) -> Vec<&str> {
    stderr.lines().filter(|l| l.starts_with("step ")).collect()
}

/// `(x, y)` after `what R ` in a line, as numbers.
fn reaction_in(line: &str, what: &str) -> [f64; 2] {
    let rest = line
        .split_once(&format!("  {what} R ("))
        .unwrap_or_else(|| panic!("no {what} R in {line}"))
        .1;
    let (inner, tail) = rest.split_once(')').unwrap();
    assert!(tail.starts_with(" N/mm"), "{line}");
    let v: Vec<f64> = inner.split(", ").map(|s| s.parse().unwrap()).collect();
    [v[0], v[1]]
}

fn close6(a: f64, b: f64) -> bool {
    (a - b).abs() <= 5e-6 * b.abs().max(1e-12)
}

/// One line per step: `step k/N`, `t k/N`, the reaction of the first named
/// entry (the summary's value to 6 digits), `about .. left`, and `done` at
/// the last step; no internals without --verbose.
#[test]
fn the_step_line_shows_load_factor_reaction_and_time_left() {
    let scene = SMALL.replace("[[bc]]\non = \"top\"", "[[bc]]\nname = \"top\"\non = \"top\"");
    let d = scene_dir(&scene);
    let p = d.path();
    let r = pfem(p, &["run", "scene.toml", "-o", "run"]).ok();
    let lines = step_lines(&r.stderr);
    let sum = summary(p, "run");
    assert_eq!(lines.len(), 4, "{}", r.stderr);
    for (k, (line, v)) in lines.iter().zip(&sum).enumerate() {
        let step = k + 1;
        assert!(
            line.starts_with(&format!("step {step:>4}/4  t {}  ", step as f64 / 4.0)),
            "{line}"
        );
        let rf = reaction_in(line, "top");
        let want = [
            v["results"]["top.rx"].as_f64().unwrap(),
            v["results"]["top.ry"].as_f64().unwrap(),
        ];
        assert!(
            want[1] > 0.0 && close6(rf[1], want[1]) && rf[0].abs() <= 1e-9,
            "{line} vs {want:?}"
        );
        if step < 4 {
            let left = line.split("about ").nth(1).unwrap_or_else(|| panic!("{line}"));
            assert!(left.ends_with(" s left") || left.ends_with(" min left"), "{line}");
        } else {
            assert!(line.ends_with("  done"), "{line}");
        }
        assert!(
            !line.contains("first separation"),
            "the small run loses nothing: {line}"
        );
    }
    for internal in ["reused:", "skipped:", "Newton it.", "s: detect"] {
        assert!(
            !r.stderr.contains(internal),
            "{internal} without --verbose: {}",
            r.stderr
        );
    }
    // ... which summary.jsonl still holds.
    assert!(sum
        .iter()
        .all(|v| v["reused"].is_array() && v["skipped"].is_array() && v["seconds"].is_object()));
    // The step's wall time holds its four stages (the write runs on the
    // writer thread beside the next step, so it is not in it).
    for v in &sum {
        let t = |k: &str| v["seconds"][k].as_f64().unwrap_or_else(|| panic!("seconds.{k}: {v}"));
        let stages = t("detect") + t("mesh") + t("solve") + t("project");
        assert!(
            t("step") >= stages && t("step") > 0.0,
            "step {} < stages {stages}: {v}",
            t("step")
        );
    }
}

/// --verbose adds the internals under each step line; the step lines stay
/// the same (but for the time left); `pfem resume --verbose` too; `--until`
/// ends with `done`.
#[test]
fn verbose_adds_the_internals() {
    let d = scene_dir(SMALL);
    let p = d.path();
    let r = pfem(p, &["run", "scene.toml", "-o", "run", "--verbose", "--until", "2"]).ok();
    let lines = step_lines(&r.stderr);
    assert_eq!(lines.len(), 2);
    assert!(lines[1].ends_with("  done"), "{}", lines[1]);
    // Without names the main reaction is of the entry that moves (bc1, the top).
    let rf = reaction_in(lines[0], "bc1");
    assert!(rf[1] > 0.0);
    for internal in [
        "reused: mesh: alpha-complex of detect",
        "skipped: solve: contact search (no tool)",
        "Newton it.",
        "s: detect",
    ] {
        assert!(r.stderr.contains(internal), "{internal} with --verbose: {}", r.stderr);
    }
    let r = pfem(p, &["resume", "run", "-v"]).ok();
    let lines = step_lines(&r.stderr);
    assert_eq!(lines.len(), 2, "{}", r.stderr);
    assert!(lines[0].starts_with("step    3/4  t 0.75  bc1 R ("), "{}", lines[0]);
    assert!(r.stderr.contains("reused: "), "{}", r.stderr);
    let q = pfem(p, &["run", "scene.toml", "-o", "x", "-q", "-v"]);
    assert_eq!(q.code, 2, "--quiet and --verbose conflict: {}", q.stderr);
}

/// The reduced simple shear loses segments: exactly one step line tells the
/// first separation, at the step `pfem separation` names, with the number
/// of segments lost there; a resume after it does not tell it again.
#[test]
fn the_first_separation_is_told_once_at_its_step() {
    let text = fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/pipelines/simple-shear/scene.toml"
    ))
    .unwrap();
    let d = scene_dir(&text);
    let p = d.path();
    let sets = ["particles.spacing=1.0", "steps.count=12", "alpha_shape.alpha=1.1"];
    let mut args = vec!["run", "scene.toml", "-o", "run"];
    for s in &sets {
        args.extend(["--set", s]);
    }
    let r = pfem(p, &args).ok();
    let sep: Value = serde_json::from_str(&pfem(p, &["separation", "run", "--json"]).ok().stdout).unwrap();
    let first = sep["first_separation"]["step"]
        .as_u64()
        .expect("the reduced shear separates") as usize;
    let lost = sep["steps"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["step"] == first)
        .unwrap()["lost"]
        .as_array()
        .unwrap()
        .len();
    let told: Vec<&str> = step_lines(&r.stderr)
        .into_iter()
        .filter(|l| l.contains("first separation: "))
        .collect();
    assert_eq!(told.len(), 1, "{}", r.stderr);
    assert!(told[0].starts_with(&format!("step {first:>4}/12  ")), "{}", told[0]);
    assert!(
        told[0].contains(&format!("first separation: {lost} segment(s) lost, largest h/H ")),
        "{}",
        told[0]
    );
    // Resume a copy from the step after the first separation: not told again.
    if first < 12 {
        fs::create_dir(p.join("c")).unwrap();
        for k in 0..=first + 1 {
            let f = format!("step-{k:04}.h5");
            fs::copy(p.join("run").join(&f), p.join("c").join(&f)).unwrap();
        }
        let text = fs::read_to_string(p.join("run/summary.jsonl")).unwrap();
        let kept: Vec<&str> = text.lines().take(first + 1).collect();
        fs::write(p.join("c/summary.jsonl"), kept.join("\n") + "\n").unwrap();
        let r = pfem(p, &["resume", "c"]).ok();
        assert!(!r.stderr.contains("first separation"), "{}", r.stderr);
    }
}
