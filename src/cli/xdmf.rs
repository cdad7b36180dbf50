//! `pfem xdmf SRC [-o OUT]`: the XDMF sidecar of a state file, a run folder
//! or an archive ([`crate::state::xdmf`]).

use std::path::{Path, PathBuf};

use super::stage::check_output;
use crate::error::{Error, Result};
use crate::pipeline::{archive, run_dir};
use crate::state::{xdmf, State};

pub(super) const LONG_ABOUT: &str = "\
Write the XDMF sidecar of a state file, a run folder or an archive: an XML file
(XDMF 3) that references the HDF5 datasets (no copy), so that every ParaView
(Debian 12's 5.11 too: open it with the \"XDMF Reader\"; the \"Xdmf3 Reader\"
reads it too but skips the tensor components F_xx, ...), VTK's vtkXdmfReader
and pyvista (pyvista.get_reader(\"run/run.xdmf\")) draw the body (triangles
or, before meshing, the particles), its boundary and the segments lost at
each detection, as a time series whose time values are load factors (step / steps.count).

Default output: SRC.xdmf beside a state file or an archive, RUN/run.xdmf in a
run folder. Paths in the sidecar are relative to its folder: keep it beside
the HDF5 files it names (a run folder moves with its run.xdmf). `pfem run`
and `pfem resume` write RUN/run.xdmf, `pfem archive` ARCHIVE.xdmf.";

/// The default output of `pfem xdmf SRC`.
fn default_output(src: &Path) -> PathBuf {
    if src.is_dir() {
        src.join(xdmf::RUN_XDMF)
    } else {
        xdmf::sidecar_of(src)
    }
}

/// `pfem xdmf`.
pub(super) fn xdmf(src: &Path, output: Option<&Path>, json: bool) -> Result<u8> {
    let out = output.map_or_else(|| default_output(src), Path::to_path_buf);
    check_output(&out)?;
    let summary = if src.is_dir() {
        let files: Vec<PathBuf> = run_dir::step_files(src).into_iter().map(|(_, p)| p).collect();
        if files.is_empty() {
            return Err(Error::Input(format!(
                "{}: no step-NNNN.h5 files (is it a run folder of `pfem run`?)",
                src.display()
            )));
        }
        xdmf::write_run(&files, &out)?
    } else {
        let tree = State::read_tree(src)?;
        if archive::is_archive(&tree) {
            xdmf::write_archive(src, &tree, &out)?
        } else {
            tree.check_identity(src)?;
            xdmf::write_state(src, &tree, &out)?
        }
    };
    eprintln!(
        "xdmf: {} ({}, {} step{}) -> {}",
        src.display(),
        summary.source,
        summary.steps.len(),
        if summary.steps.len() == 1 { "" } else { "s" },
        out.display()
    );
    if json {
        println!("{}", serde_json::to_string_pretty(&summary).unwrap());
    }
    Ok(0)
}
