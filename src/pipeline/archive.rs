//! `pfem archive`: every step of a run in one compressed HDF5 file, and
//! `pfem extract`: one step back out of it as an ordinary state file.
//!
//! Layout (`schema = "pfem-archive"`, `schema_version = 1` at the root, with
//! `n_steps`):
//! - `/steps/NNNN/...`: the complete state tree of `step-NNNN.h5` (same paths
//!   and attributes as a state file, provenance included), so any step can be
//!   extracted bit for bit and resumed from;
//! - `/index/steps`: the steps held, ascending (`pfem archive` refuses a run
//!   folder with a gap; an archive made otherwise may have one, and
//!   `extract` names what it holds); `/index@data_hash`: their data hashes (a
//!   JSON list in the same order), which `extract` checks the step against,
//!   besides the step's own `/provenance@data_hash` and its schema;
//! - `/VTKHDF`: a VTKHDF 2.1 time series (`MultiBlockDataSet` of the blocks
//!   `body` and `boundary`, [`crate::state::vtkhdf`]) of every step held,
//!   step 0 included (its body is the particles as vertices, its boundary
//!   empty). The time values are load factors, `t = n / steps.count`
//!   (attribute `time_values` of each `Steps` group says so), and the field
//!   data `step` and `load_factor` hold each step's number and load factor.
//!   The boundary block's cell array `lost_next` marks the segments of step
//!   `n` that the detection of step `n + 1` loses (-1 in the last step).
//!   Open it with `pyvista.HDFReader(path).reader` (VTK's `vtkHDFReader`:
//!   `UpdateTimeStep(t)`, then `pyvista.wrap(reader.GetOutputDataObject(0))`)
//!   or ParaView's VTKHDF reader.
//!
//! Datasets of 4,096 values or more are chunked and compressed (deflate; a
//! chunked dataset costs kilobytes of index, more than a small one holds). The steps
//! may be of state schema v1 to v5 (a run resumed by a newer pfem holds several).

use std::path::Path;

use super::loaded::check_data_hash;
use super::run_dir;
use crate::error::{Error, Result};
use crate::state::provenance::StepProvenance;
use crate::state::vtkhdf;
use crate::state::{schema, Attr, State};

pub const ARCHIVE_SCHEMA: &str = crate::state::ARCHIVE_SCHEMA_NAME;

/// Steps as ranges: `0..=19, 21..=40` (`none` when empty).
pub fn ranges(steps: &[u32]) -> String {
    let runs = run_dir::step_runs(steps);
    if runs.is_empty() {
        "none".into()
    } else {
        runs.join(", ")
    }
}

/// Build the archive of a run folder and write it atomically to `out`.
/// Every step file must be a valid state whose data match its data hash,
/// and the steps one run without a gap ([`run_dir::for_each_step`]; a mixed
/// or incomplete folder is refused). Returns the number of steps archived.
pub fn archive(dir: &Path, out: &Path) -> Result<usize> {
    let mut all = State::default();
    all.set_attr("/", "schema", Attr::Str(ARCHIVE_SCHEMA.into()));
    all.set_attr("/", "schema_version", Attr::I64(1));
    let mut views: Vec<(f64, vtkhdf::View<'static>)> = Vec::new();
    let mut steps = Vec::new();
    let mut hashes = Vec::new();
    // Every step checked as one run, without a gap (run_dir::read_step_files:
    // schema, data hash, stage, step, scene, particles, the hash chain).
    run_dir::for_each_step(dir, |k, st| {
        let count = super::loaded::scene_of(&st)?.steps.count.max(1);
        if let Some(v) = vtkhdf::view_of(&st) {
            // The step before is k - 1 (no gap): mark its segments this detection lost.
            if let Some((_, prev)) = views.last_mut() {
                prev.mark_lost_next(Some(&vtkhdf::lost_pairs(&st)));
            }
            views.push((k as f64 / count as f64, v.into_owned()));
        }
        steps.push(k as i64);
        hashes.push(st.attr_str("/provenance", "data_hash").unwrap_or("").to_string());
        let sub = st.prefixed(&format!("/steps/{k:04}"));
        all.data.extend(sub.data);
        all.attrs.extend(sub.attrs);
        Ok(())
    })?;
    if let Some((_, last)) = views.last_mut() {
        last.mark_lost_next(None); // no next detection known
    }
    let n = steps.len();
    all.set_attr("/", "n_steps", Attr::I64(n as i64));
    all.set_i64("/index/steps", &steps);
    all.set_attr(
        "/index",
        "data_hash",
        Attr::Str(serde_json::to_string(&hashes).unwrap()),
    );
    all.write_compressed_with(out, |h| vtkhdf::write_series(h, &views, true, 1 << 16))?;
    // The XDMF sidecar ARCHIVE.xdmf for ParaView (state/xdmf.rs); the archive is complete without it.
    if let Err(e) = crate::state::xdmf::write_archive(out, &all, &crate::state::xdmf::sidecar_of(out)) {
        eprintln!("pfem: warning: the XDMF sidecar of {} not written: {e}", out.display());
    }
    Ok(n)
}

/// Whether a file read as a tree is an archive.
pub fn is_archive(st: &State) -> bool {
    st.attr_str("/", "schema") == Some(ARCHIVE_SCHEMA)
}

/// Read an archive file (checking that it is one).
pub fn read(file: &Path) -> Result<State> {
    let st = State::read_tree(file)?;
    if !is_archive(&st) {
        return Err(Error::Input(match st.attr_str("/", "schema") {
            Some(crate::state::SCHEMA_NAME) => format!(
                "{}: a pfem state file, not an archive (make one of a run folder with `pfem archive RUN -o FILE`)",
                file.display()
            ),
            Some(s) => format!(
                "{}: not a pfem archive (root attribute 'schema' is \"{s}\", expected \"{ARCHIVE_SCHEMA}\")",
                file.display()
            ),
            None => format!("{}: not a pfem archive (no root attribute 'schema')", file.display()),
        }));
    }
    Ok(st)
}

/// The steps an archive holds.
pub fn steps_of(arch: &State) -> Vec<u32> {
    arch.i64s("/index/steps")
        .unwrap_or_default()
        .into_iter()
        .map(|k| k as u32)
        .collect()
}

/// The data hash `/index@data_hash` recorded for the `i`-th step of the index.
fn indexed_hash(arch: &State, i: usize) -> Option<String> {
    let list: Vec<String> = serde_json::from_str(arch.attr_str("/index", "data_hash")?).ok()?;
    list.get(i).cloned()
}

/// One step of an archive as a state (bit for bit the archived step file),
/// checked as a stage input is: the step is in the archive, it is a valid
/// state of its schema, and its data match both its own data hash and the
/// one the index recorded. Anything else is an input error (exit 2).
pub fn extract(arch: &State, file: &Path, step: u32) -> Result<State> {
    let steps = steps_of(arch);
    let Some(i) = steps.iter().position(|&k| k == step) else {
        return Err(Error::Input(format!(
            "{}: no step {step} (the archive holds {})",
            file.display(),
            ranges(&steps)
        )));
    };
    let bad = |what: String| Error::Input(format!("{}: step {step}: {what}", file.display()));
    let st = arch.subtree(&format!("/steps/{step:04}"));
    if st.data.is_empty() && st.attrs.is_empty() {
        return Err(bad(format!(
            "listed in /index/steps but /steps/{step:04} is missing (a damaged archive)"
        )));
    }
    st.check_identity(file)?;
    let problems = schema::validate(&st);
    if let Some(p) = problems.first() {
        return Err(bad(format!(
            "not a valid pfem state ({} problem(s), first: {p}); `pfem validate {}` lists them",
            problems.len(),
            file.display()
        )));
    }
    check_data_hash(&st).map_err(|e| bad(e.to_string()))?;
    if let Some(h) = indexed_hash(arch, i) {
        if st.attr_str("/provenance", "data_hash") != Some(h.as_str()) {
            return Err(bad(format!(
                "its data hash is not the one /index@data_hash recorded when the archive was made ({}...)",
                &h[..h.len().min(12)]
            )));
        }
    }
    Ok(st)
}

/// The problems of an archive (`pfem validate ARCHIVE`): of its index, and
/// of every step as [`extract`] checks it (path `/steps/NNNN`).
pub fn problems(arch: &State, file: &Path) -> Vec<schema::Problem> {
    let steps = steps_of(arch);
    let mut out = Vec::new();
    let index = |what: &str| schema::Problem {
        path: "/index/steps".into(),
        what: what.into(),
    };
    if steps.is_empty() {
        out.push(index("missing or empty"));
    }
    if steps.windows(2).any(|w| w[0] >= w[1]) {
        out.push(index("not strictly ascending"));
    }
    for &k in &steps {
        if let Err(e) = extract(arch, file, k) {
            let msg = e.to_string();
            let prefix = format!("{}: step {k}: ", file.display());
            out.push(schema::Problem {
                path: format!("/steps/{k:04}"),
                what: msg.strip_prefix(&prefix).unwrap_or(&msg).to_string(),
            });
        }
    }
    out
}

/// What [`crate::state::provenance::rebuild`] needs of every step of an archive.
pub fn provenance_of(arch: &State) -> Vec<StepProvenance> {
    steps_of(arch)
        .into_iter()
        .map(|k| StepProvenance::of(k, &arch.subtree(&format!("/steps/{k:04}"))))
        .collect()
}

/// The step states of a run, ascending: of a run folder ([`run_dir::read_steps`])
/// or of an archive file (each step checked by [`extract`]).
pub fn load_steps(run: &Path) -> Result<Vec<(u32, State)>> {
    if run.is_dir() {
        return run_dir::read_steps(run);
    }
    let a = read(run)?;
    steps_of(&a)
        .into_iter()
        .map(|k| Ok((k, extract(&a, run, k)?)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_of_steps() {
        assert_eq!(ranges(&[]), "none");
        assert_eq!(ranges(&[3]), "3");
        assert_eq!(ranges(&[0, 1, 2]), "0..=2");
        let mut v: Vec<u32> = (0..=19).collect();
        v.extend(21..=40);
        assert_eq!(ranges(&v), "0..=19, 21..=40");
        assert_eq!(ranges(&[0, 2, 3, 5]), "0, 2..=3, 5");
    }
}
