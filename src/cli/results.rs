//! `pfem results`: the results table of a run folder, an archive or state
//! files ([`crate::pipeline::results`]), as JSON, CSV or an aligned table.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::pipeline::results::{self, Row};
use crate::pipeline::{archive, run_dir, scene_of};
use crate::scene::Scene;
use crate::state::State;

/// The long help of `pfem results` (the column contract).
pub const LONG_ABOUT: &str = "\
The results table of a run: one row per step, computed from each step's own state.

SRC is a run folder (`pfem run -o RUN`), an archive (`pfem archive`), or one or more
state files (outputs of init, solve or project, e.g. a stage pipeline's; rows in the
order given). A run that stopped because the body came apart has rows up to its last
solved step (the detection it stopped at, kept for `pfem separation`, has none).

Columns, in this order (null where a value does not exist):
  step, load_factor (t = step/steps.count), time (null: the solve is quasi-static),
  then for each [[bc]] entry k in scene order, P = its `name` or bc<k>:
    P.ux, P.uy   prescribed displacement at t (mm; null for a free component;
                 affine: the displacement of the set's centroid)
    P.rx, P.ry   reaction summed over the entry's set (N/mm, /solution/bc_reaction)
  energy (stored neo-Hooke energy, N mm/mm), tool.fx, tool.fy (force of the body on the
  tool, N/mm), max_penetration (mm) (these three null without a [tool]),
  lost, gained (boundary segments at the step's detection), pieces, free (particles in
  no triangle), newton_iterations (without the predictors).

Output: default an aligned table; --csv a header line and one line per step (empty field
for null, floats in Rust's shortest round-trip form); --json a JSON array of objects,
one per step, keys in column order.

Force-displacement curve: pfem results RUN --csv > r.csv, then plot top.uy against top.ry
(python scripts/plot_force_displacement.py r.csv -x top.uy -y top.ry -o fd.png).";

/// How `pfem results` prints the table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Human,
    Csv,
    Json,
}

/// One source's states: a run folder or an archive (all its steps), or one state file.
fn states_of(src: &Path, single: bool) -> Result<Vec<State>> {
    let only = |what: &str| -> Result<()> {
        if single {
            Ok(())
        } else {
            Err(Error::Input(format!(
                "{}: {what}; give it alone (several sources must be state files)",
                src.display()
            )))
        }
    };
    // A run that stopped because the body came apart ends with the detection
    // of the step it did not solve (run_dir::read_steps, kept for the
    // separation analysis): no load step was solved there, so it has no row.
    let solved = |st: &State| !matches!(st.attr_str("/", "stage"), Some("detect" | "mesh"));
    if src.is_dir() {
        only("a run folder")?;
        return Ok(run_dir::read_steps(src)?
            .into_iter()
            .map(|(_, st)| st)
            .filter(solved)
            .collect());
    }
    let tree = State::read_tree(src)?;
    if archive::is_archive(&tree) {
        only("an archive")?;
        let states: Result<Vec<State>> = archive::steps_of(&tree)
            .into_iter()
            .map(|k| archive::extract(&tree, src, k))
            .collect();
        return Ok(states?.into_iter().filter(solved).collect());
    }
    tree.check_identity(src)?;
    let l = crate::pipeline::Loaded::new(tree).map_err(|e| match e {
        Error::Input(m) => Error::Input(format!("{}: {m}", src.display())),
        other => other,
    })?;
    Ok(vec![l.state])
}

/// The rows of every source (see [`LONG_ABOUT`]) and the columns of the first
/// one's scene; every state's scene must have the same columns.
pub fn table(srcs: &[PathBuf]) -> Result<(Vec<String>, Vec<Row>)> {
    let mut columns: Option<(Vec<String>, PathBuf)> = None;
    let mut rows = Vec::new();
    for src in srcs {
        for st in states_of(src, srcs.len() == 1)? {
            let step = st.attr_i64("/", "step").unwrap_or(-1);
            let name = || format!("{} (step {step})", src.display());
            let scene: Scene = scene_of(&st).map_err(|e| Error::Input(format!("{}: {e}", name())))?;
            let cols = results::columns(&scene);
            match &columns {
                None => columns = Some((cols, src.clone())),
                Some((c, first)) if *c != cols => {
                    return Err(Error::Input(format!(
                        "{}: its scene's [[bc]] entries give the columns {} but {} gave {}: not one run",
                        name(),
                        cols[3..cols.len() - 9].join(","),
                        first.display(),
                        c[3..c.len() - 9].join(",")
                    )))
                }
                Some(_) => {}
            }
            rows.push(results::row(&st, &scene).map_err(|m| Error::Input(format!("{}: {m}", name())))?);
        }
    }
    let (columns, _) = columns.ok_or_else(|| Error::Input("no state to tabulate".into()))?;
    Ok((columns, rows))
}

/// `pfem results SRC... [--csv|--json]`.
pub(super) fn results(srcs: &[PathBuf], format: Format) -> Result<u8> {
    let (columns, rows) = table(srcs)?;
    let text = match format {
        Format::Human => results::human(&columns, &rows),
        Format::Csv => results::csv(&columns, &rows),
        Format::Json => results::json_array(&columns, &rows),
    };
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    // A closed pipe (`pfem results RUN | head`) is not an error worth a message.
    let _ = out.write_all(text.as_bytes()).and_then(|_| out.flush());
    Ok(0)
}
