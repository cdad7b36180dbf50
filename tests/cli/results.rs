//! `pfem results` through the binary (issue 15): the same table from a run
//! folder, the same scene run stage by stage, and its archive; the column
//! contract (order, names, nulls, CSV and JSON forms); the values against
//! the state files' own datasets; `summary.jsonl` holding each step's row,
//! also in a line `pfem resume` recovers; `info` and `separation` of an
//! archive; the input errors.

use std::fs;
use std::path::Path;

use serde_json::Value;

use super::support::*;

/// The small scene with its two entries named.
fn named_small() -> String {
    SMALL
        .replace("[[bc]]\non = \"bottom\"", "[[bc]]\nname = \"bottom\"\non = \"bottom\"")
        .replace("[[bc]]\non = \"top\"", "[[bc]]\nname = \"top\"\non = \"top\"")
}

fn results(dir: &Path, args: &[&str]) -> String {
    let mut a = vec!["results"];
    a.extend(args);
    pfem(dir, &a).ok().stdout
}

fn json_rows(dir: &Path, args: &[&str]) -> Vec<Value> {
    let mut a = args.to_vec();
    a.push("--json");
    serde_json::from_str::<Value>(&results(dir, &a))
        .unwrap()
        .as_array()
        .unwrap()
        .clone()
}

const COLUMNS: [&str; 20] = [
    "step",
    "load_factor",
    "time",
    "bottom.ux",
    "bottom.uy",
    "bottom.rx",
    "bottom.ry",
    "top.ux",
    "top.uy",
    "top.rx",
    "top.ry",
    "energy",
    "tool.fx",
    "tool.fy",
    "max_penetration",
    "lost",
    "gained",
    "pieces",
    "free",
    "newton_iterations",
];

/// "A run folder, a stage pipeline's output and an archive of the same run
/// give the same results table": in all three forms, byte for byte. The
/// solve outputs kept by `--keep-stages` give the rows of their steps too.
#[test]
fn run_folder_stage_pipeline_and_archive_give_the_same_table() {
    let d = scene_dir(&named_small());
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "run", "-q", "--keep-stages"]).ok();
    pfem(p, &["archive", "run", "-o", "a.h5"]).ok();
    chain(p, 4);
    let mut files = vec!["c-0.h5".to_string()];
    files.extend((1..=4).map(|s| format!("c-{s}-project.h5")));
    let files: Vec<&str> = files.iter().map(String::as_str).collect();
    for form in [&["--csv"][..], &["--json"], &[]] {
        let of = |src: &[&str]| {
            let mut a = src.to_vec();
            a.extend(form);
            results(p, &a)
        };
        let run = of(&["run"]);
        assert_eq!(run, of(&["a.h5"]), "archive, {form:?}");
        assert_eq!(run, of(&files), "stage pipeline, {form:?}");
        assert_eq!(run.lines().count(), if form == ["--json"] { 7 } else { 6 }, "{run}");
    }
    let csv = results(p, &["run", "--csv"]);
    let solves: Vec<String> = (1..=4).map(|s| format!("run/stages/step-{s:04}-solve.h5")).collect();
    let mut a: Vec<&str> = vec!["run/step-0000.h5"];
    a.extend(solves.iter().map(String::as_str));
    a.push("--csv");
    assert_eq!(results(p, &a), csv, "solve outputs");
}

/// The columns in the contract's order; values read back from the step
/// files' datasets: the prescribed displacement 0.8 t, the stored reactions,
/// null for a free component and for the tool; CSV's empty fields and
/// round-trip floats; JSON keys in column order.
#[test]
fn the_columns_and_their_values() {
    let d = scene_dir(&named_small());
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "run", "-q"]).ok();
    let csv = results(p, &["run", "--csv"]);
    let mut lines = csv.lines();
    assert_eq!(lines.next().unwrap(), COLUMNS.join(","));
    let rows = json_rows(p, &["run"]);
    assert_eq!(rows.len(), 5);
    let text = results(p, &["run", "--json"]);
    let first = text.lines().nth(1).unwrap();
    let at: Vec<usize> = COLUMNS
        .iter()
        .map(|c| first.find(&format!("\"{c}\":")).unwrap())
        .collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "keys in column order: {first}");
    for (k, (r, line)) in rows.iter().zip(lines).enumerate() {
        let o = r.as_object().unwrap();
        assert_eq!(o.len(), COLUMNS.len());
        assert_eq!(r["step"], k);
        assert_eq!(r["load_factor"].as_f64(), Some(k as f64 / 4.0));
        assert_eq!(r["top.uy"].as_f64(), Some(0.8 * (k as f64 / 4.0)));
        assert_eq!(r["bottom.ux"].as_f64(), Some(0.0));
        for null in ["time", "top.ux", "tool.fx", "tool.fy", "max_penetration"] {
            assert!(r[null].is_null(), "step {k} {null}: {r}");
        }
        // CSV: the same values, empty fields for null.
        for (field, c) in line.split(',').zip(COLUMNS) {
            match &r[c] {
                Value::Null => assert_eq!(field, "", "{c}"),
                v if v.is_f64() => assert_eq!(field.parse::<f64>().unwrap().to_bits(), v.as_f64().unwrap().to_bits()),
                v => assert_eq!(field, v.to_string(), "{c}"),
            }
        }
        let st = read(&p.join(format!("run/step-{k:04}.h5")));
        if k == 0 {
            assert_eq!(r["top.ry"].as_f64(), Some(0.0));
            assert_eq!(r["energy"].as_f64(), Some(0.0));
            assert!(r["lost"].is_null() && r["newton_iterations"].is_null());
            continue;
        }
        let bc = st.f64s("/solution/bc_reaction").unwrap();
        assert_eq!(
            [r["bottom.rx"].as_f64(), r["bottom.ry"].as_f64()],
            [Some(bc[0]), Some(bc[1])]
        );
        assert_eq!([r["top.rx"].as_f64(), r["top.ry"].as_f64()], [Some(bc[2]), Some(bc[3])]);
        let e = st.attr_f64("/solution", "energy").unwrap();
        let re = r["energy"].as_f64().unwrap();
        assert!((re - e).abs() <= 1e-12 * e, "energy {re} vs /solution@energy {e}");
        let newton = st.f64s("/solution/newton").unwrap();
        let iterations = newton.chunks(5).filter(|row| row[1] >= 1.0).count();
        assert_eq!(r["newton_iterations"].as_u64(), Some(iterations as u64));
        assert_eq!(
            (r["lost"].as_u64(), r["pieces"].as_u64(), r["free"].as_u64()),
            (Some(0), Some(1), Some(0))
        );
    }
    // The human table: a header and one aligned line per step.
    let human = results(p, &["run"]);
    let widths: Vec<usize> = human.lines().map(str::len).collect();
    assert_eq!(widths.len(), 6);
    assert!(widths.iter().all(|&w| w == widths[0]), "{human}");
    assert!(human.lines().next().unwrap().split_whitespace().eq(COLUMNS));
}

/// A tool scene: the tool's columns are the force of the body on the tool
/// and the largest penetration, as the solve recorded them (/contact@force_x,
/// force_y, max_penetration); a scene without names has bc<k> columns.
#[test]
fn the_tool_columns_are_the_solves_contact_figures() {
    let text = fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/contact_scenes/press.toml")).unwrap();
    let d = scene_dir(&text);
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "run", "-q", "--set", "steps.count=2"]).ok();
    let csv = results(p, &["run", "--csv"]);
    assert!(
        csv.starts_with("step,load_factor,time,bc0.ux,bc0.uy,bc0.rx,bc0.ry,bc1.ux,"),
        "{csv}"
    );
    let rows = json_rows(p, &["run"]);
    assert!(
        rows[0]["tool.fx"].is_null() && rows[0]["max_penetration"].is_null(),
        "step 0: no contact yet"
    );
    assert_eq!(rows.len(), 3);
    for (k, row) in rows.iter().enumerate().skip(1) {
        let st = read(&p.join(format!("run/step-{k:04}.h5")));
        for (col, attr) in [
            ("tool.fx", "force_x"),
            ("tool.fy", "force_y"),
            ("max_penetration", "max_penetration"),
        ] {
            assert_eq!(row[col].as_f64(), st.attr_f64("/contact", attr), "step {k} {col}");
        }
        assert!(row["tool.fy"].as_f64().unwrap() > 0.0, "the block pushes the tool up");
    }
}

/// Every line of summary.jsonl holds its step's row (`results`, keys
/// sorted), equal to `pfem results`; a line lost to a kill and recovered by
/// `pfem resume` from the step file holds the same values.
#[test]
fn summary_lines_hold_the_row_also_when_recovered() {
    let d = scene_dir(&named_small());
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "run", "-q", "--until", "3"]).ok();
    let lines = |dir: &str| -> Vec<Value> {
        fs::read_to_string(p.join(dir).join("summary.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    let before = lines("run");
    assert_eq!(before.len(), 3);
    let rows = json_rows(p, &["run"]);
    for (k, v) in before.iter().enumerate() {
        assert_eq!(v["results"], rows[k + 1], "step {}", k + 1);
    }
    // A kill between the file of step 3 and its line.
    let text = fs::read_to_string(p.join("run/summary.jsonl")).unwrap();
    let kept: Vec<&str> = text.lines().take(2).collect();
    fs::write(p.join("run/summary.jsonl"), kept.join("\n") + "\n").unwrap();
    pfem(p, &["resume", "run", "-q"]).ok();
    let after = lines("run");
    assert_eq!(after.len(), 4);
    assert_eq!(after[2]["recovered"], true);
    assert_eq!(after[2]["results"], before[2]["results"], "recovered = written");
    let rows = json_rows(p, &["run"]);
    for (k, v) in after.iter().enumerate() {
        assert_eq!(v["results"], rows[k + 1], "step {}", k + 1);
    }
}

/// `pfem info`, `pfem separation` and `pfem results` take an archive as
/// they take its run folder.
#[test]
fn info_separation_and_results_accept_an_archive() {
    let d = scene_dir(&named_small());
    let p = d.path();
    pfem(p, &["run", "scene.toml", "-o", "run", "-q"]).ok();
    pfem(p, &["archive", "run", "-o", "a.h5"]).ok();
    let info: Value = serde_json::from_str(&pfem(p, &["info", "a.h5", "--json"]).ok().stdout).unwrap();
    let text = info.to_string();
    assert!(text.contains("pfem-archive") || text.contains("archive"), "{text}");
    let human = pfem(p, &["info", "a.h5"]).ok().stdout;
    assert!(human.contains("0..=4"), "{human}");
    let sep =
        |src: &str| -> Value { serde_json::from_str(&pfem(p, &["separation", src, "--json"]).ok().stdout).unwrap() };
    assert_eq!(sep("a.h5"), sep("run"));
    assert_eq!(results(p, &["a.h5"]), results(p, &["run"]));
}

/// Bad sources: one-line errors (exit 2) naming the file.
#[test]
fn bad_sources_are_named() {
    let d = scene_dir(&named_small());
    let p = d.path();
    pfem(
        p,
        &["run", "scene.toml", "-o", "run", "-q", "--until", "1", "--keep-stages"],
    )
    .ok();
    pfem(p, &["archive", "run", "-o", "a.h5"]).ok();
    assert_error(
        &pfem(p, &["results", "run/stages/step-0001-detect.h5"]),
        2,
        &[
            "step-0001-detect.h5",
            "the output of 'detect' (step 1) has no solution yet",
        ],
    );
    assert_error(
        &pfem(p, &["results", "run/step-0001.h5", "a.h5"]),
        2,
        &["a.h5: an archive; give it alone"],
    );
    assert_error(
        &pfem(p, &["results", "run", "run/step-0001.h5"]),
        2,
        &["run: a run folder; give it alone"],
    );
    assert_error(&pfem(p, &["results", "missing.h5"]), 2, &["missing.h5"]);
    // A state of another scene: other columns.
    let other = scene_dir(SMALL);
    pfem(other.path(), &["init", "scene.toml", "-o", "s0.h5"]).ok();
    let s0 = other.path().join("s0.h5");
    let r = pfem(p, &["results", "run/step-0001.h5", s0.to_str().unwrap()]);
    assert_error(&r, 2, &["s0.h5 (step 0)", "bc0.ux", "bottom.ux", "not one run"]);
    let r = pfem(p, &["results", "run", "--csv", "--json"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
}

/// A run that stopped because the body came apart (`--keep-stages` keeps the
/// detection it stopped at, for `pfem separation`) has rows up to its last
/// solved step, in the folder and in its archive alike.
#[test]
fn a_run_that_came_apart_has_rows_up_to_its_last_solved_step() {
    // The small scene pulled apart: it comes apart before load step 4.
    let d = scene_dir(&named_small().replace("uy = 0.8", "uy = 4.8"));
    let p = d.path();
    let r = pfem(p, &["run", "scene.toml", "-o", "run", "-q", "--keep-stages"]).ok();
    assert!(r.stderr.contains("come apart before load step 4"), "{}", r.stderr);
    assert!(p.join("run/stages/step-0004-detect.h5").exists());
    pfem(p, &["archive", "run", "-o", "a.h5"]).ok();
    let rows = json_rows(p, &["run"]);
    let steps: Vec<i64> = rows.iter().map(|r| r["step"].as_i64().unwrap()).collect();
    assert_eq!(steps, [0, 1, 2, 3]);
    assert_eq!(results(p, &["run", "--csv"]), results(p, &["a.h5", "--csv"]));
    // the separation analysis still sees the stop detection
    let sep: Value = serde_json::from_str(&pfem(p, &["separation", "run", "--json"]).ok().stdout).unwrap();
    assert_eq!(sep["stopped_at"], 4, "{sep}");
}
