//! The XDMF sidecar: an XDMF 3 file (XML) that describes a state file, the
//! step files of a run folder or the steps of an archive by **references**
//! into their HDF5 datasets, so that ParaView (measured with Debian 12's
//! 5.11: its legacy *XDMF Reader*, and its *Xdmf3 Reader* without the tensor
//! components), VTK's `vtkXdmfReader` and pyvista open pfem's files as a
//! time series without a copy of the data. `pfem xdmf` writes it; `pfem run`
//! and `pfem resume` write `RUN/run.xdmf`, `pfem archive` `ARCHIVE.xdmf`.
//!
//! One step is a spatial collection (`GridType="Collection"
//! CollectionType="Spatial"`, named `step-NNNN`, with `<Time Value=...>` the
//! load factor of [`super::vtkhdf::load_factor`]) of up to three uniform grids
//! on the same geometry (`GeometryType="XY"`, `/particles/x`):
//! - `body`: `Triangle` cells of `/mesh/triangles` when the state has
//!   triangles, otherwise one `Polyvertex` cell per particle; node
//!   attributes every per-particle dataset of `/particles` (except `x`),
//!   `/solution`, `/contact` and `/boundary/on_boundary` (named as in the
//!   VTKHDF view: `id`, `F`, `X0`, `solution_u`, ...), cell attributes
//!   every per-triangle dataset of `/gauss` and `/mesh` (`gauss_eig_C`,
//!   `mesh_area`, ...), and the grid attributes `step` and `load_factor`;
//! - `boundary` (from `detect` on, when `/boundary/segments` has rows):
//!   `Polyline` cells of two nodes (VTK reads them as `VTK_POLY_LINE`) from
//!   `/boundary/segments`, cell attributes `kind`, `stretch`,
//!   `continuum_stretch`;
//! - `lost` (when `/boundary/lost` has rows): the segments of the previous
//!   boundary this step's detection lost, cell attribute `stretch`
//!   (`/boundary/lost_stretch`). `/boundary/lost` holds particle **ids**:
//!   when the ids are the rows (`/particles/id[k] = k`, as in every file pfem
//!   writes) the topology references it, otherwise the few row pairs are
//!   written into the XML (with their stretches).
//!
//! A run folder or an archive is a temporal collection
//! (`CollectionType="Temporal"`) of these, one per step; the time values
//! are load factors (`step / steps.count`), not times.
//!
//! **Which attribute types the readers accept** (measured: ParaView 5.11.0's
//! `pvbatch` and VTK 9.7's `vtkXdmfReader`). The Xdmf3 reader takes the
//! number of components from the last dimension of the data whatever the
//! `AttributeType`; the Xdmf2 reader (VTK's `vtkXdmfReader`, ParaView's
//! legacy *XDMF Reader*) takes it from the type: `Scalar` 1, `Vector` 3
//! (an `n x 2` vector is padded with z = 0), `Tensor` 9, `Tensor6` 6, and
//! `Matrix` makes one tuple of everything. So an `n x 1` / `n` array is a
//! `Scalar`, an `n x 2` or `n x 3` array a `Vector`, and any other (the
//! `n x 4` tensors, rows `xx, xy, yx, yy`; an `n x 2 x 2` tensor of a v1/v2
//! state) is written as one `Scalar` per component, each a `HyperSlab` of the
//! dataset (still a reference): `F_xx`, `F_xy`, `F_yx`, `F_yy`
//! (`NAME_0`, `NAME_1`, ... for other widths). The Xdmf2 readers read them;
//! ParaView 5.11's Xdmf3 reader does not read `HyperSlab`s and skips them
//! ("Skipping unrecognized array type"), with everything else read. A
//! 4-component attribute instead would be right in Xdmf3 and wrong (9- or
//! 100-component tuples) in Xdmf2, so the components are the choice that is
//! never wrong.
//!
//! Paths in the sidecar (`file.h5:/particles/x`) are relative to the
//! sidecar's folder, so a run folder can be moved with its `run.xdmf`.

use std::fmt::Write as _;
use std::path::{Component, Path, PathBuf};

use super::layout::{boundary, contact, mesh, particles, solution};
use super::tree::{Data, State, StateError};
use super::vtkhdf::load_factor;

/// The sidecar of a run folder: `RUN/run.xdmf`.
pub const RUN_XDMF: &str = "run.xdmf";

/// The sidecar of a file (a state or an archive): `FILE.xdmf` beside it.
pub fn sidecar_of(file: &Path) -> PathBuf {
    let mut s = file.as_os_str().to_owned();
    s.push(".xdmf");
    PathBuf::from(s)
}

/// One step of a sidecar: where its datasets are and what it holds.
#[derive(Clone, Debug)]
pub struct StepRef<'a> {
    /// The HDF5 file as the sidecar names it (relative to the sidecar's folder).
    pub href: String,
    /// The group the state's tree sits under in that file: `""` for a state
    /// file, `/steps/NNNN` in an archive.
    pub prefix: String,
    /// The state (its datasets' names, types and shapes; the values of
    /// `/particles/id` and `/boundary/lost` only).
    pub state: &'a State,
}

/// What a sidecar describes (the `--json` summary of `pfem xdmf`).
#[derive(Clone, Debug, serde::Serialize)]
pub struct Summary {
    pub output: PathBuf,
    /// `state`, `run` or `archive`.
    pub source: &'static str,
    /// The step numbers, in order.
    pub steps: Vec<i64>,
    /// The time value of each step: its load factor.
    pub time_values: Vec<f64>,
}

fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c => o.push(c),
        }
    }
    o
}

/// `NumberType` and `Precision` of a dataset's type.
fn number_type(d: &Data) -> (&'static str, u8) {
    match d {
        Data::F64(_) => ("Float", 8),
        Data::I64(_) => ("Int", 8),
        Data::U8(_) => ("UChar", 1),
    }
}

fn dims(shape: &[usize]) -> String {
    shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(" ")
}

/// A time value as XML text: Rust's shortest round-trip form of the f64.
fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:?}")
    } else {
        "NaN".into()
    }
}

impl StepRef<'_> {
    fn step(&self) -> i64 {
        self.state.attr_i64("/", "step").unwrap_or(0)
    }

    /// The `DataItem` referencing dataset `path` of the state, with its own
    /// shape and type.
    fn item(&self, path: &str, d: &Data) -> String {
        let (nt, p) = number_type(d);
        format!(
            r#"<DataItem Dimensions="{}" NumberType="{nt}" Precision="{p}" Format="HDF">{}:{}{path}</DataItem>"#,
            dims(d.shape()),
            escape(&self.href),
            escape(&self.prefix)
        )
    }

    /// The attributes of one array of `rows` rows (see the module doc for
    /// why wider arrays are split into components).
    fn attributes(&self, out: &mut String, name: &str, path: &str, d: &Data, center: &str) {
        let shape = d.shape();
        let width: usize = shape[1..].iter().product();
        let kind = match (shape.len(), width) {
            (1, _) | (2, 1) => Some("Scalar"),
            (2, 2 | 3) => Some("Vector"),
            _ => None,
        };
        if let Some(kind) = kind {
            let _ = writeln!(
                out,
                r#"        <Attribute Name="{}" AttributeType="{kind}" Center="{center}">{}</Attribute>"#,
                escape(name),
                self.item(path, d)
            );
            return;
        }
        let rows = shape[0];
        let tensor = width == 4;
        for c in 0..width {
            let suffix = if tensor {
                ["xx", "xy", "yx", "yy"][c].to_string()
            } else {
                c.to_string()
            };
            // HyperSlab: start, stride, count per dimension: rows 0.., component c.
            let mut start = vec![0usize];
            let mut rest = c;
            let mut idx = Vec::new();
            for &n in shape[1..].iter().rev() {
                idx.push(rest % n);
                rest /= n;
            }
            idx.reverse();
            start.extend(idx);
            let stride = vec![1usize; shape.len()];
            let mut count = vec![1usize; shape.len()];
            count[0] = rows;
            let _ = writeln!(
                out,
                r#"        <Attribute Name="{}_{suffix}" AttributeType="Scalar" Center="{center}"><DataItem ItemType="HyperSlab" Dimensions="{}" Type="HyperSlab"><DataItem Dimensions="3 {}" NumberType="Int" Format="XML">{} {} {}</DataItem>{}</DataItem></Attribute>"#,
                escape(name),
                dims(&count),
                shape.len(),
                dims(&start),
                dims(&stride),
                dims(&count),
                self.item(path, d)
            );
        }
    }

    /// The spatial collection of this step (see the module doc).
    fn grid(&self, out: &mut String) -> Result<(), String> {
        let st = self.state;
        let x_path = particles::X.path;
        let x = st.get(x_path).ok_or(format!("{x_path}: missing"))?;
        let n = match x.shape() {
            [n, 2] if *n > 0 => *n,
            s => return Err(format!("{x_path}: expected N x 2 with N > 0, found {s:?}")),
        };
        let step = self.step();
        let lf = load_factor(st);
        let geometry = format!(r#"<Geometry GeometryType="XY">{}</Geometry>"#, self.item(x_path, x));
        let ids = st.i64s(particles::ID.path).ok().filter(|v| v.len() == n);
        let ids_are_rows = ids
            .as_ref()
            .is_some_and(|v| v.iter().enumerate().all(|(k, &id)| id == k as i64));
        let _ = writeln!(
            out,
            r#"    <Grid Name="step-{step:04}" GridType="Collection" CollectionType="Spatial">"#
        );
        let _ = writeln!(out, r#"      <Time Value="{}"/>"#, num(lf));

        // body
        let _ = writeln!(out, r#"      <Grid Name="body" GridType="Uniform">"#);
        let tris = st
            .get(mesh::TRIANGLES.path)
            .filter(|d| matches!(d, Data::I64(_)) && d.shape().len() == 2 && d.shape()[1] == 3 && d.shape()[0] > 0);
        match tris {
            Some(t) => {
                let _ = writeln!(
                    out,
                    r#"        <Topology TopologyType="Triangle" NumberOfElements="{}" NodesPerElement="3">{}</Topology>"#,
                    t.shape()[0],
                    self.item(mesh::TRIANGLES.path, t)
                );
            }
            None => {
                // The Xdmf3 reader needs the connectivity of a Polyvertex
                // (without it, it makes no cells): the ids when they are the
                // rows, otherwise the rows written out.
                let conn = if ids_are_rows {
                    self.item(particles::ID.path, st.get(particles::ID.path).unwrap())
                } else {
                    let rows: Vec<String> = (0..n).map(|k| k.to_string()).collect();
                    format!(
                        r#"<DataItem Dimensions="{n}" NumberType="Int" Precision="8" Format="XML">{}</DataItem>"#,
                        rows.join(" ")
                    )
                };
                let _ = writeln!(
                    out,
                    r#"        <Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1">{conn}</Topology>"#
                );
            }
        }
        let _ = writeln!(out, "        {geometry}");
        let not_per_particle = [
            particles::X.path,
            solution::BC_REACTION.path,
            solution::NEWTON.path,
            contact::POLYGON.path,
        ];
        for (path, d) in &st.data {
            let candidate = [particles::GROUP, solution::GROUP, contact::GROUP]
                .iter()
                .any(|g| path.starts_with(&format!("{g}/")))
                || path == boundary::ON_BOUNDARY;
            if candidate && !not_per_particle.contains(&path.as_str()) && d.shape().first() == Some(&n) {
                let name = path[1..].replace('/', "_").replace("particles_", "");
                self.attributes(out, &name, path, d, "Node");
            }
        }
        if let Some(t) = tris {
            let t = t.shape()[0];
            let not_per_triangle = [mesh::TRIANGLES.path, mesh::FREE.path, mesh::DANGLING.path];
            for (path, d) in &st.data {
                let candidate = path.starts_with("/gauss/") || path.starts_with(&format!("{}/", mesh::GROUP));
                if candidate && !not_per_triangle.contains(&path.as_str()) && d.shape().first() == Some(&t) {
                    self.attributes(out, &path[1..].replace('/', "_"), path, d, "Cell");
                }
            }
        }
        let _ = writeln!(
            out,
            r#"        <Attribute Name="step" AttributeType="Scalar" Center="Grid"><DataItem Dimensions="1" NumberType="Int" Precision="8" Format="XML">{step}</DataItem></Attribute>"#
        );
        let _ = writeln!(
            out,
            r#"        <Attribute Name="load_factor" AttributeType="Scalar" Center="Grid"><DataItem Dimensions="1" NumberType="Float" Precision="8" Format="XML">{}</DataItem></Attribute>"#,
            num(lf)
        );
        let _ = writeln!(out, "      </Grid>");

        // boundary
        let segs = st
            .get(boundary::SEGMENTS.path)
            .filter(|d| matches!(d, Data::I64(_)) && d.shape().len() == 2 && d.shape()[1] == 2 && d.shape()[0] > 0);
        if let Some(s) = segs {
            let m = s.shape()[0];
            let _ = writeln!(out, r#"      <Grid Name="boundary" GridType="Uniform">"#);
            let _ = writeln!(
                out,
                r#"        <Topology TopologyType="Polyline" NumberOfElements="{m}" NodesPerElement="2">{}</Topology>"#,
                self.item(boundary::SEGMENTS.path, s)
            );
            let _ = writeln!(out, "        {geometry}");
            for (name, path) in [
                ("kind", boundary::KIND.path),
                ("stretch", boundary::STRETCH.path),
                ("continuum_stretch", boundary::CONTINUUM_STRETCH.path),
            ] {
                if let Some(d) = st.get(path).filter(|d| d.shape().first() == Some(&m)) {
                    self.attributes(out, name, path, d, "Cell");
                }
            }
            let _ = writeln!(out, "      </Grid>");
        }

        // lost
        let lost = st
            .get(boundary::LOST.path)
            .filter(|d| matches!(d, Data::I64(_)) && d.shape().len() == 2 && d.shape()[1] == 2 && d.shape()[0] > 0);
        if let (Some(l), Some(ids)) = (lost, ids.as_ref()) {
            let pairs = st.i64s(boundary::LOST.path).unwrap_or_default();
            let stretch = st
                .get(boundary::LOST_STRETCH.path)
                .filter(|d| matches!(d, Data::F64(_)) && d.shape() == [l.shape()[0]]);
            let all_rows = pairs.iter().all(|&id| id >= 0 && (id as usize) < n);
            let _ = writeln!(out, r#"      <Grid Name="lost" GridType="Uniform">"#);
            if ids_are_rows && all_rows {
                let _ = writeln!(
                    out,
                    r#"        <Topology TopologyType="Polyline" NumberOfElements="{}" NodesPerElement="2">{}</Topology>"#,
                    l.shape()[0],
                    self.item(boundary::LOST.path, l)
                );
                let _ = writeln!(out, "        {geometry}");
                if let Some(d) = stretch {
                    self.attributes(out, "stretch", boundary::LOST_STRETCH.path, d, "Cell");
                }
            } else {
                // Ids are not rows: the (few) lost segments as row pairs in the XML.
                let row_of: std::collections::HashMap<i64, usize> =
                    ids.iter().enumerate().map(|(k, &id)| (id, k)).collect();
                let s = stretch
                    .map(|_| st.f64s(boundary::LOST_STRETCH.path).unwrap_or_default())
                    .unwrap_or_default();
                let mut conn = Vec::new();
                let mut vals = Vec::new();
                for (k, p) in pairs.chunks_exact(2).enumerate() {
                    if let (Some(a), Some(b)) = (row_of.get(&p[0]), row_of.get(&p[1])) {
                        conn.push(format!("{a} {b}"));
                        vals.push(s.get(k).map_or("NaN".to_string(), |v| num(*v)));
                    }
                }
                let _ = writeln!(
                    out,
                    r#"        <Topology TopologyType="Polyline" NumberOfElements="{}" NodesPerElement="2"><DataItem Dimensions="{} 2" NumberType="Int" Precision="8" Format="XML">{}</DataItem></Topology>"#,
                    conn.len(),
                    conn.len(),
                    conn.join(" ")
                );
                let _ = writeln!(out, "        {geometry}");
                if stretch.is_some() {
                    let _ = writeln!(
                        out,
                        r#"        <Attribute Name="stretch" AttributeType="Scalar" Center="Cell"><DataItem Dimensions="{}" NumberType="Float" Precision="8" Format="XML">{}</DataItem></Attribute>"#,
                        vals.len(),
                        vals.join(" ")
                    );
                }
            }
            let _ = writeln!(out, "      </Grid>");
        }
        let _ = writeln!(out, "    </Grid>");
        Ok(())
    }
}

/// The text of the sidecar of `steps`: one step as its spatial collection,
/// several (`temporal`: a run or an archive, even of one step) as a temporal
/// collection of them. An error names the step's file and the dataset.
pub fn document(steps: &[StepRef<'_>], temporal: bool) -> Result<String, String> {
    let mut body = String::new();
    for s in steps {
        s.grid(&mut body)
            .map_err(|e| format!("{}{}: {e}", s.href, if s.prefix.is_empty() { "" } else { &s.prefix }))?;
    }
    Ok(wrap(&body, temporal))
}

/// The document around the grids `body` (one per step, [`StepRef::grid`]).
fn wrap(body: &str, temporal: bool) -> String {
    let mut out = String::from("<?xml version=\"1.0\" encoding=\"utf-8\"?>\n");
    out.push_str(
        "<!-- written by pfem: references into the HDF5 files named below (paths relative to this file's folder) -->\n",
    );
    out.push_str("<Xdmf xmlns:xi=\"http://www.w3.org/2001/XInclude\" Version=\"3.0\">\n  <Domain>\n");
    if temporal {
        out.push_str("  <Grid Name=\"pfem\" GridType=\"Collection\" CollectionType=\"Temporal\">\n");
        out.push_str(body);
        out.push_str("  </Grid>\n");
    } else {
        out.push_str(body);
    }
    out.push_str("  </Domain>\n</Xdmf>\n");
    out
}

/// `target` relative to folder `from` (both made absolute first), with `..`
/// where they part: how the sidecar in `from` names the HDF5 file `target`.
pub fn relative(target: &Path, from: &Path) -> PathBuf {
    let abs = |p: &Path| -> PathBuf {
        let p = if p.is_absolute() {
            p.to_path_buf()
        } else {
            std::env::current_dir().unwrap_or_default().join(p)
        };
        // Canonical where it exists (symlinks, `..`), lexical otherwise.
        p.canonicalize().unwrap_or_else(|_| {
            let mut o = PathBuf::new();
            for c in p.components() {
                match c {
                    Component::ParentDir => {
                        o.pop();
                    }
                    Component::CurDir => {}
                    c => o.push(c),
                }
            }
            o
        })
    };
    let (t, f) = (abs(target), abs(from));
    let tc: Vec<_> = t.components().collect();
    let fc: Vec<_> = f.components().collect();
    let common = tc.iter().zip(&fc).take_while(|(a, b)| a == b).count();
    let mut o = PathBuf::new();
    for _ in common..fc.len() {
        o.push("..");
    }
    for c in &tc[common..] {
        o.push(c);
    }
    o
}

/// The folder a file is in (`.` for a bare name).
fn folder_of(file: &Path) -> &Path {
    match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

fn href(h5: &Path, out: &Path) -> String {
    relative(h5, folder_of(out)).to_string_lossy().replace('\\', "/")
}

/// Write `text` to `out` atomically: a temporary file in the same folder,
/// synced, renamed over `out`, the folder synced. A failure leaves `out` as
/// it was (exit 4).
pub fn write_text(out: &Path, text: &str) -> Result<(), StateError> {
    use std::io::Write as _;
    let io = |e: std::io::Error| StateError::Io {
        file: out.to_path_buf(),
        what: format!("writing failed: {e}"),
    };
    let name = out.file_name().map(|n| n.to_string_lossy()).unwrap_or_default();
    let tmp = out.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(text.as_bytes())?;
        f.sync_all()?;
        std::fs::rename(&tmp, out)?;
        if let Ok(d) = std::fs::File::open(folder_of(out)) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    res.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io(e)
    })
}

fn invalid(file: &Path, what: String) -> StateError {
    StateError::Invalid {
        file: file.to_path_buf(),
        path: "/".into(),
        what,
    }
}

fn summary(out: &Path, source: &'static str, steps: &[StepRef<'_>]) -> Summary {
    Summary {
        output: out.to_path_buf(),
        source,
        steps: steps.iter().map(StepRef::step).collect(),
        time_values: steps.iter().map(|s| load_factor(s.state)).collect(),
    }
}

/// The sidecar of one state file `file` (already read as `st`), written to `out`.
pub fn write_state(file: &Path, st: &State, out: &Path) -> Result<Summary, StateError> {
    let steps = [StepRef {
        href: href(file, out),
        prefix: String::new(),
        state: st,
    }];
    let text = document(&steps, false).map_err(|e| invalid(file, e))?;
    write_text(out, &text)?;
    Ok(summary(out, "state", &steps))
}

/// The sidecar of the step files of a run (`files`, ascending; each read as
/// a state), as a time series, written to `out` (`RUN/run.xdmf`).
pub fn write_run(files: &[PathBuf], out: &Path) -> Result<Summary, StateError> {
    // One state in memory at a time: each step file is read whole (only the
    // datasets' shapes and a few values are needed, but there is no
    // shape-only reader), its grid written, and its data dropped, so a long
    // run of big steps needs the memory of one step, not of the run.
    let mut body = String::new();
    let (mut steps, mut time_values) = (Vec::with_capacity(files.len()), Vec::with_capacity(files.len()));
    for f in files {
        let st = State::read(f)?;
        let s = StepRef {
            href: href(f, out),
            prefix: String::new(),
            state: &st,
        };
        s.grid(&mut body)
            .map_err(|e| invalid(out, format!("{}: {e}", s.href)))?;
        steps.push(s.step());
        time_values.push(load_factor(&st));
    }
    write_text(out, &wrap(&body, true))?;
    Ok(Summary {
        output: out.to_path_buf(),
        source: "run",
        steps,
        time_values,
    })
}

/// The sidecar of an archive `file` (read as the tree `arch`), its steps
/// `/steps/NNNN` of `/index/steps` as a time series, written to `out`.
pub fn write_archive(file: &Path, arch: &State, out: &Path) -> Result<Summary, StateError> {
    let ks = arch.i64s("/index/steps").map_err(|e| invalid(file, e))?;
    let subs: Vec<(String, State)> = ks
        .iter()
        .map(|k| {
            let p = format!("/steps/{k:04}");
            let s = arch.subtree(&p);
            (p, s)
        })
        .collect();
    if let Some((p, _)) = subs.iter().find(|(_, s)| s.data.is_empty()) {
        return Err(invalid(file, format!("{p}: listed in /index/steps but missing")));
    }
    let h = href(file, out);
    let steps: Vec<StepRef<'_>> = subs
        .iter()
        .map(|(p, s)| StepRef {
            href: h.clone(),
            prefix: p.clone(),
            state: s,
        })
        .collect();
    let text = document(&steps, true).map_err(|e| invalid(file, e))?;
    write_text(out, &text)?;
    Ok(summary(out, "archive", &steps))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::Attr;
    use crate::Mat2;

    /// A state of `n` particles on a row, meshed into `n - 2` triangles of a
    /// fan, with a boundary, lost segments and the generic arrays.
    fn sample(ids: Vec<i64>, meshed: bool) -> State {
        let n = ids.len();
        let mut s = State::new();
        s.set_attr("/", "step", Attr::I64(3));
        s.set_attr("/", "stage", Attr::Str("project".into()));
        s.set_attr("/scene", "toml", Attr::Str("[steps]\ncount = 8\n".into()));
        let x: Vec<[f64; 2]> = (0..n).map(|k| [k as f64, (k * k) as f64 * 0.1]).collect();
        s.set_points("/particles/x", &x);
        s.set_points("/particles/X0", &x);
        s.set_i64("/particles/id", &ids);
        s.set_tensors("/particles/F", &vec![Mat2::new(1.0, 0.5, 0.25, 2.0); n]);
        s.set_f64("/particles/unknown", &vec![7.0; n]); // an array pfem does not know
        s.set_f64_2d("/solution/newton", &[0.0; 5 * 3], 5); // not per particle (3 rows)
        if meshed {
            let t: Vec<[u32; 3]> = (1..n as u32 - 1).map(|k| [0, k, k + 1]).collect();
            s.set_index_rows("/mesh/triangles", &t);
            s.set_f64("/mesh/area", &vec![0.5; t.len()]);
            s.set_i64("/mesh/free", &[]); // not per triangle
            s.set_tensors("/gauss/F", &vec![Mat2::identity(); t.len()]);
            s.set_f64_2d("/gauss/eig_C", &vec![1.0; 2 * t.len()], 2);
            // a v2 tensor n x 2 x 2
            s.set(
                "/gauss/F_old",
                Data::F64(ndarray::ArrayD::zeros(ndarray::IxDyn(&[t.len(), 2, 2]))),
            );
            let segs: Vec<[u32; 2]> = (0..n as u32 - 1).map(|k| [k, k + 1]).collect();
            s.set_index_rows("/boundary/segments", &segs);
            s.set_i64("/boundary/kind", &vec![0; segs.len()]);
            s.set_f64("/boundary/stretch", &vec![1.0; segs.len()]);
            s.set_f64("/boundary/continuum_stretch", &vec![1.0; segs.len()]);
            s.set(
                "/boundary/on_boundary",
                Data::U8(ndarray::ArrayD::from_elem(ndarray::IxDyn(&[n]), 1)),
            );
            s.set(
                "/boundary/lost",
                Data::I64(ndarray::ArrayD::from_shape_vec(ndarray::IxDyn(&[1, 2]), vec![ids[0], ids[2]]).unwrap()),
            );
            s.set_f64("/boundary/lost_stretch", &[2.5]);
        }
        s
    }

    /// An element: name, attributes, text.
    type Element = (String, Vec<(String, String)>, String);

    /// A minimal XML reader for the tests: checks that every tag is closed in
    /// order, that attribute values are quoted, and returns every element as
    /// (name, attributes, text).
    fn parse(xml: &str) -> Vec<Element> {
        let mut out: Vec<Element> = Vec::new();
        let mut open: Vec<(String, usize)> = Vec::new();
        let mut rest = xml;
        let mut text = String::new();
        while let Some(i) = rest.find('<') {
            text.push_str(&rest[..i]);
            let j = rest[i..].find('>').expect("unclosed <") + i;
            let tag = &rest[i + 1..j];
            rest = &rest[j + 1..];
            if tag.starts_with('?') || tag.starts_with("!--") {
                assert!(tag.ends_with('?') || tag.ends_with("--"), "{tag}");
                continue;
            }
            if let Some(name) = tag.strip_prefix('/') {
                let (n, k) = open.pop().expect("close without open");
                assert_eq!(n, name.trim(), "tags closed in order");
                out[k].2 = std::mem::take(&mut text).trim().to_string();
                continue;
            }
            text.clear();
            let selfclose = tag.ends_with('/');
            let tag = tag.trim_end_matches('/');
            let (name, mut a) = tag.split_once(' ').unwrap_or((tag, ""));
            let mut attrs = Vec::new();
            loop {
                a = a.trim_start();
                if a.is_empty() {
                    break;
                }
                let (k, v) = a.split_once("=\"").expect("attribute value in quotes");
                let e = v.find('"').expect("closing quote");
                assert!(!v[..e].contains('<'));
                attrs.push((k.to_string(), v[..e].to_string()));
                a = &v[e + 1..];
            }
            out.push((name.to_string(), attrs, String::new()));
            if !selfclose {
                open.push((name.to_string(), out.len() - 1));
            }
        }
        assert!(open.is_empty(), "unclosed: {open:?}");
        out
    }

    fn attr<'a>(e: &'a Element, k: &str) -> Option<&'a str> {
        e.1.iter().find(|(n, _)| n == k).map(|(_, v)| v.as_str())
    }

    /// Every HDF reference names a dataset of `st` (below `prefix`) with the
    /// shape written in `Dimensions` and the type in `NumberType`/`Precision`;
    /// returns the paths referenced.
    fn check_refs(xml: &str, href: &str, prefix: &str, st: &State) -> Vec<String> {
        let mut seen = Vec::new();
        for e in parse(xml)
            .iter()
            .filter(|e| e.0 == "DataItem" && attr(e, "Format") == Some("HDF"))
        {
            let (file, path) = e.2.split_once(':').unwrap();
            assert_eq!(file, href);
            let path = path.strip_prefix(prefix).unwrap();
            let d = st.get(path).unwrap_or_else(|| panic!("{path} referenced but missing"));
            assert_eq!(attr(e, "Dimensions").unwrap(), dims(d.shape()), "{path}");
            let (nt, p) = number_type(d);
            assert_eq!(
                (attr(e, "NumberType").unwrap(), attr(e, "Precision").unwrap()),
                (nt, &*p.to_string())
            );
            seen.push(path.to_string());
        }
        seen
    }

    #[test]
    fn a_meshed_state_references_every_per_row_dataset_with_its_shape() {
        let st = sample((0..6).collect(), true);
        let xml = document(
            &[StepRef {
                href: "a&b.h5".into(),
                prefix: String::new(),
                state: &st,
            }],
            false,
        )
        .unwrap();
        assert!(xml.contains("a&amp;b.h5:/particles/x"), "the name is escaped");
        let seen = check_refs(&xml.replace("&amp;", "&"), "a&b.h5", "", &st);
        for p in [
            "/particles/x",
            "/particles/X0",
            "/particles/F",
            "/particles/id",
            "/particles/unknown",
            "/mesh/triangles",
            "/mesh/area",
            "/gauss/F",
            "/gauss/F_old",
            "/gauss/eig_C",
            "/boundary/segments",
            "/boundary/kind",
            "/boundary/stretch",
            "/boundary/continuum_stretch",
            "/boundary/on_boundary",
            "/boundary/lost",
            "/boundary/lost_stretch",
        ] {
            assert!(seen.iter().any(|s| s == p), "{p} not referenced");
        }
        for p in ["/solution/newton", "/mesh/free"] {
            assert!(!seen.iter().any(|s| s == p), "{p} is not per row");
        }
        let els = parse(&xml);
        let names: Vec<&str> = els
            .iter()
            .filter(|e| e.0 == "Attribute")
            .map(|e| attr(e, "Name").unwrap())
            .collect();
        for n in [
            "F_xx",
            "F_xy",
            "F_yx",
            "F_yy",
            "gauss_F_old_yx",
            "X0",
            "unknown",
            "step",
            "load_factor",
        ] {
            assert!(names.contains(&n), "{n} in {names:?}");
        }
        // Grids and topologies.
        let grids: Vec<&str> = els
            .iter()
            .filter(|e| e.0 == "Grid")
            .map(|e| attr(e, "Name").unwrap())
            .collect();
        assert_eq!(grids, ["step-0003", "body", "boundary", "lost"]);
        let topo: Vec<(&str, &str)> = els
            .iter()
            .filter(|e| e.0 == "Topology")
            .map(|e| (attr(e, "TopologyType").unwrap(), attr(e, "NumberOfElements").unwrap()))
            .collect();
        assert_eq!(topo, [("Triangle", "4"), ("Polyline", "5"), ("Polyline", "1")]);
        // The time is the load factor 3/8; the component hyperslab of F_yx starts at column 2.
        let time: Vec<&str> = els
            .iter()
            .filter(|e| e.0 == "Time")
            .map(|e| attr(e, "Value").unwrap())
            .collect();
        assert_eq!(time, ["0.375"]);
        assert!(xml.contains(r#"Name="F_yx""#));
        let slab = els
            .iter()
            .position(|e| e.0 == "Attribute" && attr(e, "Name") == Some("F_yx"))
            .unwrap();
        assert_eq!(els[slab + 2].2, "0 2 1 1 6 1");
        let slab3 = els
            .iter()
            .position(|e| e.0 == "Attribute" && attr(e, "Name") == Some("gauss_F_old_yx"))
            .unwrap();
        assert_eq!(els[slab3 + 2].2, "0 1 0 1 1 1 4 1 1");
    }

    #[test]
    fn before_meshing_the_body_is_vertices_and_ids_that_are_not_rows_are_mapped() {
        let ids: Vec<i64> = (0..5).map(|k| 10 + 3 * k).collect();
        let st = sample(ids.clone(), false);
        let xml = document(
            &[StepRef {
                href: "s.h5".into(),
                prefix: String::new(),
                state: &st,
            }],
            false,
        )
        .unwrap();
        let els = parse(&xml);
        let topo = els.iter().find(|e| e.0 == "Topology").unwrap();
        assert_eq!(attr(topo, "TopologyType"), Some("Polyvertex"));
        let conn = &els[els.iter().position(|e| e.0 == "Topology").unwrap() + 1];
        assert_eq!((attr(conn, "Format"), conn.2.as_str()), (Some("XML"), "0 1 2 3 4"));
        assert_eq!(els.iter().filter(|e| e.0 == "Grid").count(), 2, "no boundary, no lost");
        // Meshed, with ids 10, 13, ...: the lost pair (10, 16) is rows (0, 2), inline.
        let st = sample(ids, true);
        let xml = document(
            &[StepRef {
                href: "s.h5".into(),
                prefix: String::new(),
                state: &st,
            }],
            false,
        )
        .unwrap();
        check_refs(&xml, "s.h5", "", &st);
        let els = parse(&xml);
        let lost = els
            .iter()
            .position(|e| e.0 == "Grid" && attr(e, "Name") == Some("lost"))
            .unwrap();
        assert_eq!(els[lost + 2].2, "0 2");
        let stretch = els[lost..].iter().find(|e| e.0 == "DataItem" && e.2 == "2.5");
        assert!(stretch.is_some());
    }

    #[test]
    fn an_archive_references_its_step_groups_and_times_are_load_factors() {
        let mut arch = State::default();
        let mut states = Vec::new();
        for k in [0i64, 1, 2] {
            let mut s = sample((0..5).collect(), k > 0);
            s.set_attr("/", "step", Attr::I64(k));
            let sub = s.prefixed(&format!("/steps/{k:04}"));
            arch.data.extend(sub.data);
            arch.attrs.extend(sub.attrs);
            states.push(s);
        }
        arch.set_i64("/index/steps", &[0, 1, 2]);
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a.h5");
        let out = dir.path().join("a.h5.xdmf");
        let sum = write_archive(&file, &arch, &out).unwrap();
        assert_eq!(sum.steps, [0, 1, 2]);
        assert_eq!(sum.time_values, [0.0, 0.125, 0.25]);
        let xml = std::fs::read_to_string(&out).unwrap();
        assert!(xml.contains(r#"CollectionType="Temporal""#));
        for (k, s) in states.iter().enumerate() {
            let part: String = xml
                .lines()
                .filter(|l| l.contains(&format!("a.h5:/steps/{k:04}/")))
                .collect::<Vec<_>>()
                .join("\n");
            let n = check_refs(&format!("<r>{part}</r>"), "a.h5", &format!("/steps/{k:04}"), s).len();
            assert!(n >= 4, "step {k}: {n} references");
        }
        let times: Vec<String> = parse(&xml)
            .iter()
            .filter(|e| e.0 == "Time")
            .map(|e| attr(e, "Value").unwrap().to_string())
            .collect();
        assert_eq!(times, ["0.0", "0.125", "0.25"]);
        // A step listed but missing is refused, naming it; nothing is written.
        arch.set_i64("/index/steps", &[0, 1, 2, 3]);
        let out2 = dir.path().join("b.xdmf");
        let e = write_archive(&file, &arch, &out2).unwrap_err().to_string();
        assert!(e.contains("/steps/0003"), "{e}");
        assert!(!out2.exists());
    }

    #[test]
    fn no_particles_is_an_error_naming_the_file_and_dataset() {
        let mut st = State::new();
        st.set_points("/particles/x", &[]);
        let e = document(
            &[StepRef {
                href: "e.h5".into(),
                prefix: String::new(),
                state: &st,
            }],
            false,
        )
        .unwrap_err();
        assert!(e.starts_with("e.h5: /particles/x"), "{e}");
    }

    #[test]
    fn relative_paths() {
        let d = tempfile::tempdir().unwrap();
        let run = d.path().join("run");
        std::fs::create_dir_all(run.join("sub")).unwrap();
        assert_eq!(relative(&run.join("step-0001.h5"), &run), Path::new("step-0001.h5"));
        assert_eq!(
            relative(&run.join("step-0001.h5"), &run.join("sub")),
            Path::new("../step-0001.h5")
        );
        assert_eq!(
            relative(&d.path().join("a.h5"), &run.join("sub/../sub")),
            Path::new("../../a.h5")
        );
        assert_eq!(href(&run.join("s.h5"), &run.join("s.h5.xdmf")), "s.h5");
    }
}
