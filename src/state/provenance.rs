//! Provenance: every file a command writes says which program (version, git
//! commit) wrote it, with which command line and resolved parameters, from
//! which input (its data hash), and the hash of its own data. Nothing here
//! enters the data hash, and no wall-clock time is recorded.
//!
//! Schema version 2: a file keeps, in `history`, the records of its own load
//! step before its own record (a step file of `pfem run`: detect, mesh and
//! solve of that step; init and detect outputs: none), so a file's provenance
//! does not grow with the run. The whole history of a run is rebuilt by
//! following the input hashes from step to step ([`rebuild`]: `pfem info
//! RUN_FOLDER`, `pfem info ARCHIVE`). Files of version 1 hold every record of
//! the run in `history`; every function here reads both.

use serde_json::{json, Value};

use super::tree::{Attr, State};

pub const PROGRAM: &str = concat!("pfem ", env!("CARGO_PKG_VERSION"));
pub const GIT_COMMIT: &str = env!("PFEM_GIT_COMMIT");

/// The command line of this process as one string, for the record. An
/// argument that is not valid UTF-8 (a file name, say) is kept with U+FFFD
/// in place of its bad bytes.
pub fn command_line() -> String {
    std::env::args_os()
        .map(|a| a.to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join(" ")
}

/// The record of one stage run.
pub struct Record<'a> {
    pub stage: &'a str,
    pub step: i64,
    pub command_line: &'a str,
    pub parameters: Value,
    /// Data hash of the input state, or of the scene file for `init`.
    pub input_hash: String,
    /// The options of the command as given (before resolution), for the
    /// up-to-date check of a re-run; `None` for stages run inside `pfem run`.
    pub options: Option<Value>,
}

/// The file's own record (its `/provenance` attributes), with its step.
fn current(st: &State) -> Option<Value> {
    let get = |k: &str| st.attr_str("/provenance", k).map(str::to_string);
    Some(json!({
        "program": get("program")?,
        "git_commit": get("git_commit")?,
        "command_line": get("command_line")?,
        "stage": get("stage")?,
        "step": st.attr_i64("/", "step"),
        "parameters": serde_json::from_str::<Value>(&get("parameters")?).unwrap_or(Value::Null),
        "input_hash": get("input_hash")?,
        "data_hash": get("data_hash")?,
    }))
}

fn stage_of(v: &Value) -> Option<&str> {
    v["stage"].as_str()
}

/// The stages whose output is a step file: they end a step.
fn ends_step(v: &Value) -> bool {
    matches!(stage_of(v), Some("init" | "project"))
}

/// The provenance records a state holds, oldest first, its own record last:
/// those of its load step (schema v2), or of the whole run (v1).
/// Records without a `step` (schema v1) get theirs from the file's: the
/// records before a detect belong to the step before.
pub fn history(st: &State) -> Vec<Value> {
    let mut h: Vec<Value> = st
        .attr_str("/provenance", "history")
        .and_then(|s| serde_json::from_str(s).ok())
        .unwrap_or_default();
    if let Some(c) = current(st) {
        h.push(c);
    }
    if let Some(mut s) = st.attr_i64("/", "step") {
        for r in h.iter_mut().rev() {
            match r["step"].as_i64() {
                Some(k) => s = k,
                None if r.is_object() => r["step"] = json!(s),
                None => {}
            }
            if stage_of(r) == Some("detect") {
                s -= 1;
            }
        }
    }
    h
}

/// The records of the state's own load step, oldest first, its own record
/// last: [`history`] from the record after the last step file (init or
/// project) before its own (the same as `history` in a v2 file).
pub fn step_records(st: &State) -> Vec<Value> {
    let mut h = history(st);
    let n = h.len();
    let from = h[..n.saturating_sub(1)]
        .iter()
        .rposition(ends_step)
        .map_or(0, |k| k + 1);
    h.split_off(from)
}

/// The input hash of the step a state belongs to: the data hash of the state
/// the first stage of this step (detect, or init for step 0) started from, so
/// that `step_input_hash(step k) == data_hash(step k-1)` along a run folder.
/// The records of the step are the last ones of the history whose stages run
/// detect, mesh, solve, project (a `project` state) or init (an `init` state).
/// `None` when the history does not show a complete step.
pub fn step_input_hash(st: &State) -> Option<String> {
    let h = history(st);
    let last = h.last()?;
    let first = match stage_of(last)? {
        "init" => last,
        "project" => {
            let n = h.len();
            let four = h.get(n.checked_sub(4)?..)?;
            let names: Vec<_> = four.iter().filter_map(stage_of).collect();
            if names != ["detect", "mesh", "solve", "project"] {
                return None;
            }
            &four[0]
        }
        _ => return None,
    };
    first["input_hash"].as_str().map(str::to_string)
}

/// What [`rebuild`] needs of one step file of a run.
#[derive(Clone, Debug)]
pub struct StepProvenance {
    pub step: u32,
    /// The root attribute `stage`.
    pub stage: Option<String>,
    /// `/provenance@data_hash`.
    pub data_hash: Option<String>,
    /// Whether the data still match `data_hash`.
    pub data_ok: bool,
    /// [`step_input_hash`].
    pub input_hash: Option<String>,
    /// [`step_records`].
    pub records: Vec<Value>,
    /// Why the step could not be read (then nothing else is known of it).
    pub unreadable: Option<String>,
}

impl StepProvenance {
    pub fn of(step: u32, st: &State) -> StepProvenance {
        let data_hash = st.attr_str("/provenance", "data_hash").map(str::to_string);
        StepProvenance {
            step,
            stage: st.attr_str("/", "stage").map(str::to_string),
            data_ok: data_hash.as_deref() == Some(st.data_hash().as_str()),
            data_hash,
            input_hash: step_input_hash(st),
            records: step_records(st),
            unreadable: None,
        }
    }

    /// A step file that could not be read, and why.
    pub fn unreadable(step: u32, why: String) -> StepProvenance {
        StepProvenance {
            step,
            stage: None,
            data_hash: None,
            data_ok: false,
            input_hash: None,
            records: Vec::new(),
            unreadable: Some(why),
        }
    }
}

/// The history of a run rebuilt from its step files, and where the chain
/// of input hashes is broken.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Chain {
    /// The records of every step, step by step, oldest first.
    pub records: Vec<Value>,
    /// One sentence per break of the chain, ascending by step; empty when
    /// every step starts from the data of the step before (step 0 from the
    /// scene file).
    pub breaks: Vec<String>,
}

fn short(h: &str) -> &str {
    &h[..h.len().min(12)]
}

/// Follow the input hashes back from step to step: step k must be the
/// output of a complete step (project; init for step 0) whose input is the
/// data of step k-1, every step's data must match its data hash, and no step
/// may be missing. `steps` ascending by step.
pub fn rebuild(steps: &[StepProvenance]) -> Chain {
    let mut breaks = Vec::new();
    let mut records = Vec::new();
    for (i, s) in steps.iter().enumerate() {
        records.extend(s.records.iter().cloned());
        let k = s.step;
        if let Some(why) = &s.unreadable {
            breaks.push(format!("step {k}: unreadable: {why}"));
            continue;
        }
        if !s.data_ok {
            breaks.push(format!(
                "step {k}: its data do not match its data hash (changed or damaged after it was written)"
            ));
        }
        let stage = s.stage.as_deref().unwrap_or("?");
        match (k, stage) {
            (0, "init") => continue,
            (0, _) => {
                breaks.push(format!("step 0: the output of '{stage}', not of 'init'"));
                continue;
            }
            (_, "project") => {}
            _ => {
                breaks.push(format!(
                    "step {k}: the output of '{stage}', not of 'project' (not a complete load step)"
                ));
                continue;
            }
        }
        let prev = i.checked_sub(1).map(|j| &steps[j]).filter(|p| p.step + 1 == k);
        if prev.is_some_and(|p| p.unreadable.is_some()) {
            continue; // said above
        }
        let Some(input) = s.input_hash.as_deref() else {
            breaks.push(format!(
                "step {k}: its provenance does not show a complete load step (detect, mesh, solve, project)"
            ));
            continue;
        };
        if prev.is_some_and(|p| p.data_hash.as_deref() == Some(input)) {
            continue;
        }
        let from = steps.iter().find(|o| o.data_hash.as_deref() == Some(input));
        breaks.push(match (prev, from) {
            (_, Some(o)) => format!(
                "step {k} starts from the data of step {}, not of step {}",
                o.step,
                k - 1
            ),
            (None, None) => format!("no step {}, which step {k} starts from", k - 1),
            (Some(_), None) => format!(
                "step {k} does not start from the data of step {} (its input, data hash {}..., is no step of this run)",
                k - 1,
                short(input)
            ),
        });
    }
    Chain { records, breaks }
}

/// Whether `out` already holds what a stage would write: written by this
/// program (version and commit) at this stage from an input with this data
/// hash and with these options, and its data are intact. Re-running a stage
/// then does no work (`pfem STAGE` says so); the stages are deterministic, so
/// the result would be the same.
pub fn up_to_date(out: &State, stage: &str, input_hash: &str, options: &Value) -> bool {
    let p = "/provenance";
    out.attr_str("/", "stage") == Some(stage)
        && out.attr_str(p, "input_hash") == Some(input_hash)
        && out.attr_str(p, "options") == Some(options.to_string().as_str())
        && out.attr_str(p, "program") == Some(PROGRAM)
        && out.attr_str(p, "git_commit") == Some(GIT_COMMIT)
        && out.attr_str(p, "data_hash") == Some(out.data_hash().as_str())
}

/// Set the root `stage`/`step` (and `schema_version`: the history is of
/// version 2 and later, the tensors of version 3: a state read from an older
/// file has its `n x 2 x 2` tensors rewritten as `n x 4` rows,
/// [`State::upgrade_tensors`]), keep in the history the records of this load step before this
/// one (none for init and detect, which start a step), write the new record
/// and finally the data hash (so call it last).
pub fn stamp(st: &mut State, rec: Record) {
    stamp_with(st, rec, true);
}

/// What `data_hash` (and the next record's `input_hash`) holds for a state
/// that `pfem run` handed to its next stage in memory without hashing it
/// ([`stamp_in_memory`]).
pub const NOT_HASHED: &str = "";

/// [`stamp`] without the data hash: `/provenance@data_hash` is
/// [`NOT_HASHED`]. For the outputs of detect, mesh and solve that `pfem run`
/// hands on in memory and never writes: nothing reads their hash (a resume
/// starts from a step file, whose own data hash and whose detect record's
/// input hash chain the run), and hashing them cost three passes over the
/// state per step. `pfem run` stamps the output of project (the step file)
/// this way too and computes its hash on the thread that writes the file,
/// which writes it into the file's `/provenance@data_hash`
/// ([`crate::state::State::write_as_replacing`]) and hands it to the next
/// step's detect record: the file holds what [`stamp`] would have put there.
pub fn stamp_in_memory(st: &mut State, rec: Record) {
    stamp_with(st, rec, false);
}

fn stamp_with(st: &mut State, rec: Record, hash: bool) {
    let hist = if matches!(rec.stage, "init" | "detect") {
        Vec::new()
    } else {
        let mut h = history(st);
        let from = h.iter().rposition(ends_step).map_or(0, |k| k + 1);
        h.split_off(from)
    };
    st.upgrade_tensors();
    st.set_attr("/", "schema_version", Attr::I64(super::tree::SCHEMA_VERSION));
    st.set_attr("/", "stage", Attr::Str(rec.stage.into()));
    st.set_attr("/", "step", Attr::I64(rec.step));
    st.remove_group("/provenance");
    let p = "/provenance";
    st.set_attr(p, "program", Attr::Str(PROGRAM.into()));
    st.set_attr(p, "git_commit", Attr::Str(GIT_COMMIT.into()));
    st.set_attr(p, "command_line", Attr::Str(rec.command_line.into()));
    st.set_attr(p, "stage", Attr::Str(rec.stage.into()));
    st.set_attr(p, "parameters", Attr::Str(rec.parameters.to_string()));
    st.set_attr(p, "input_hash", Attr::Str(rec.input_hash));
    st.set_attr(p, "history", Attr::Str(Value::Array(hist).to_string()));
    if let Some(o) = rec.options {
        st.set_attr(p, "options", Attr::Str(o.to_string()));
    }
    let h = if hash { st.data_hash() } else { NOT_HASHED.to_string() };
    st.set_attr(p, "data_hash", Attr::Str(h));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::SCHEMA_VERSION;

    fn stamped(st: &mut State, stage: &str, step: i64, input: &str) -> String {
        stamp(
            st,
            Record {
                stage,
                step,
                command_line: "pfem test",
                parameters: Value::Null,
                input_hash: input.into(),
                options: None,
            },
        );
        st.attr_str("/provenance", "data_hash").unwrap().to_string()
    }

    fn stages(h: &[Value]) -> Vec<&str> {
        h.iter().filter_map(stage_of).collect()
    }

    /// A run of `n` steps stamped in memory as `pfem run` does; the state
    /// after each step (step 0: init).
    fn run(n: i64) -> Vec<State> {
        let mut st = State::new();
        st.set_i64("/particles/id", &[0, 1, 2]);
        let mut prev = stamped(&mut st, "init", 0, "scene-hash");
        let mut out = vec![st.clone()];
        for step in 1..=n {
            for stage in ["detect", "mesh", "solve", "project"] {
                st.set_i64("/particles/id", &[0, 1, 2, step]);
                prev = stamped(&mut st, stage, step, &prev);
            }
            out.push(st.clone());
        }
        out
    }

    #[test]
    fn step_input_hash_chains_the_steps() {
        let mut st = State::new();
        st.set_i64("/particles/id", &[0, 1, 2]);
        let h0 = stamped(&mut st, "init", 0, "scene-hash");
        assert_eq!(step_input_hash(&st).as_deref(), Some("scene-hash"));
        let mut prev = h0;
        for step in 1..=3 {
            let start = prev.clone();
            for stage in ["detect", "mesh", "solve"] {
                st.set_i64("/particles/id", &[0, 1, 2, step]);
                prev = stamped(&mut st, stage, step, &prev);
                assert_eq!(step_input_hash(&st), None, "{stage} does not end a step");
            }
            prev = stamped(&mut st, "project", step, &prev);
            assert_eq!(step_input_hash(&st), Some(start), "step {step}");
        }
    }

    #[test]
    fn a_state_holds_the_records_of_its_step_only() {
        let steps = run(5);
        for (k, st) in steps.iter().enumerate() {
            assert_eq!(st.attr_i64("/", "schema_version"), Some(SCHEMA_VERSION));
            let h = history(st);
            let want: &[&str] = if k == 0 {
                &["init"]
            } else {
                &["detect", "mesh", "solve", "project"]
            };
            assert_eq!(stages(&h), want, "step {k}");
            assert!(h.iter().all(|r| r["step"] == k as i64), "step {k}: {h:?}");
            assert_eq!(step_records(st), h);
            // Each record's input is the record before it.
            for w in h.windows(2) {
                assert_eq!(w[1]["input_hash"], w[0]["data_hash"]);
            }
            if k > 0 {
                assert_eq!(
                    step_input_hash(st).as_deref(),
                    steps[k - 1].attr_str("/provenance", "data_hash"),
                    "step {k} starts from step {}",
                    k - 1
                );
            }
        }
        // The stored history does not grow with the step count.
        let len = |st: &State| st.attr_str("/provenance", "history").unwrap().len();
        assert_eq!(len(&steps[1]), len(&steps[5]));
    }

    /// A state as pfem wrote it with schema version 1: every record of the
    /// run in the history, no `step` in the records.
    fn as_v1(steps: &[State]) -> State {
        let mut all: Vec<Value> = steps.iter().flat_map(history).collect();
        let mut st = steps.last().unwrap().clone();
        for r in &mut all {
            r.as_object_mut().unwrap().remove("step");
        }
        all.pop();
        st.set_attr("/", "schema_version", Attr::I64(1));
        st.set_attr("/provenance", "history", Attr::Str(Value::Array(all).to_string()));
        let h = st.data_hash(); // schema_version is data
        st.set_attr("/provenance", "data_hash", Attr::Str(h));
        st
    }

    #[test]
    fn version_1_histories_still_read() {
        let steps = run(3);
        let v1 = as_v1(&steps);
        let h = history(&v1);
        assert_eq!(h.len(), 1 + 3 * 4);
        let got: Vec<i64> = h.iter().map(|r| r["step"].as_i64().unwrap()).collect();
        assert_eq!(got, [0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3], "steps inferred");
        assert_eq!(stages(&step_records(&v1)), ["detect", "mesh", "solve", "project"]);
        assert_eq!(step_input_hash(&v1), step_input_hash(&steps[3]));
        // The next stage keeps this step's records only, as version 2.
        let mut d = v1.clone();
        let from = d.attr_str("/provenance", "data_hash").unwrap().to_string();
        stamped(&mut d, "detect", 4, &from);
        assert_eq!(stages(&history(&d)), ["detect"]);
        assert_eq!(d.attr_i64("/", "schema_version"), Some(SCHEMA_VERSION));
        // A detect output of version 1: the history of its input and the input's record.
        let p2 = as_v1(&steps[..3]);
        let mut full = history(&p2);
        full.iter_mut()
            .for_each(|r| drop(r.as_object_mut().unwrap().remove("step")));
        let mut m = p2.clone();
        m.set_attr("/", "stage", Attr::Str("detect".into()));
        m.set_attr("/", "step", Attr::I64(3));
        m.set_attr("/provenance", "stage", Attr::Str("detect".into()));
        m.set_attr("/provenance", "history", Attr::Str(Value::Array(full).to_string()));
        assert_eq!(history(&m).len(), 1 + 2 * 4 + 1);
        assert_eq!(stages(&step_records(&m)), ["detect"]);
        stamped(&mut m, "mesh", 3, "x");
        // The v1 history of a detect output: its own detect is kept, the run before it is not.
        assert_eq!(stages(&history(&m)), ["detect", "mesh"]);
    }

    #[test]
    fn rebuild_follows_the_input_hashes() {
        let steps = run(4);
        let prov = |sts: &[(u32, &State)]| -> Vec<StepProvenance> {
            sts.iter().map(|(k, s)| StepProvenance::of(*k, s)).collect()
        };
        let all: Vec<(u32, &State)> = steps.iter().enumerate().map(|(k, s)| (k as u32, s)).collect();
        let c = rebuild(&prov(&all));
        assert!(c.breaks.is_empty(), "{:?}", c.breaks);
        assert_eq!(c.records.len(), 1 + 4 * 4);
        for w in c.records.windows(2) {
            assert_eq!(w[1]["input_hash"], w[0]["data_hash"], "one chain");
        }
        // A v1 file among them gives the same history.
        let v1 = as_v1(&steps[..4]);
        let mut mixed = all[..4].to_vec();
        mixed[3] = (3, &v1);
        let m = rebuild(&prov(&mixed));
        assert!(m.breaks.is_empty(), "{:?}", m.breaks);
        assert_eq!(m.records[..9], c.records[..9]);
        assert_eq!(stages(&m.records[9..]), ["detect", "mesh", "solve", "project"]);

        // A gap.
        let gap: Vec<_> = all.iter().copied().filter(|(k, _)| *k != 2).collect();
        assert_eq!(rebuild(&prov(&gap)).breaks, ["no step 2, which step 3 starts from"]);
        // Another step's data under a step's name.
        let mut foreign = all.clone();
        foreign[3] = (3, &steps[1]);
        let b = rebuild(&prov(&foreign)).breaks;
        assert_eq!(b.len(), 2, "{b:?}");
        assert_eq!(b[0], "step 3 starts from the data of step 0, not of step 2");
        assert!(
            b[1].starts_with("step 4 does not start from the data of step 3"),
            "{b:?}"
        );
        // Changed data, and a stage output that is no step.
        let mut edited = steps[2].clone();
        edited.set_i64("/particles/id", &[9]);
        let mut d = steps[2].clone();
        d.set_attr("/", "stage", Attr::Str("detect".into()));
        let mut bad = all.clone();
        bad[1] = (1, &edited);
        bad[4] = (4, &d);
        let b = rebuild(&prov(&bad)).breaks;
        assert!(b[0].starts_with("step 1: its data do not match its data hash"), "{b:?}");
        assert!(
            b.iter().any(|x| x.starts_with("step 4: the output of 'detect'")),
            "{b:?}"
        );
    }

    #[test]
    fn command_line_of_this_process_is_text() {
        assert!(!command_line().is_empty());
    }
}
