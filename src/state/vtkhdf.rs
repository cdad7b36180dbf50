//! The VTKHDF view inside every state file, so ParaView and pyvista open a
//! pfem file without conversion (VTK's `vtkHDFReader`, VTKHDF file format
//! 2.1, `MultiBlockDataSet`), and the time series of an archive.
//!
//! The group `/VTKHDF` is derived from the state on every write, excluded
//! from the data hash and never read back. It holds two blocks (both
//! `UnstructuredGrid`s on the same points), listed in that order by
//! `/VTKHDF/Assembly` (soft links):
//! - `body`: points `/particles/x` (z = 0); cells the triangles of
//!   `/mesh/triangles` when the state has a mesh, otherwise one `VTK_VERTEX`
//!   per particle; point data every per-particle dataset of `/particles`,
//!   `/solution`, `/contact` and `/boundary/on_boundary`; cell data (mesh
//!   only) every per-triangle dataset of `/gauss` and `/mesh`;
//! - `boundary`: `VTK_LINE` cells, the segments of `/boundary/segments`
//!   followed by those of `/boundary/lost` (the previous boundary's segments
//!   this step's detection lost, drawn at the current positions); cell data
//!   `kind`, `stretch`, `continuum_stretch` and `lost` (`boundary_block`);
//!   in an archive also `lost_next` ([`View::mark_lost_next`]). No cells
//!   before `detect`.
//!
//! Field data (of the whole view): `step` and `load_factor`, the load factor
//! of the positions `/particles/x` ([`load_factor`]).
//!
//! **No copies in a state file.** Every point- and cell-data array whose
//! dataset in the state already has the shape VTK reads (one row per point
//! or cell: `n` or `n x k`; the tensors of schema v3 are `n x 4` rows for
//! this) is an HDF5 hard link to that dataset: `/VTKHDF/body/CellData/gauss_F`
//! *is* `/gauss/F`. The boundary block's points and point data are hard links
//! to the body's. `Points` (`N x 3`) and the body's `Connectivity` (flat)
//! are HDF5 virtual datasets on `/particles/x` (z read as the fill value 0)
//! and `/mesh/triangles` (`write_points`, `write_connectivity`): no bytes
//! of their own. Only what VTK needs and the state does not hold is written:
//! `Offsets`, `Types`, the counts, the boundary block's cells and cell data
//! (a few rows per boundary segment), and a flattened copy of a tensor stored
//! `n x 2 x 2` (a v1/v2 state written back by `pfem extract`); `Offsets` and
//! `Types` compress to almost nothing and are stored compressed
//! (`Storage::Adaptive`). `Storage::Contiguous` (`State::write_contiguous`)
//! writes `Points` and `Connectivity` as copies.
//!
//! VTK (9.7) reads field data of a composite data set only at its top level
//! (`/VTKHDF/FieldData`), not of its blocks, so `step` and `load_factor` are
//! there. pyvista 0.49 wraps a `MultiBlockDataSet` (as `pyvista.MultiBlock`)
//! but not a `PartitionedDataSetCollection`, which is why the view is the
//! former. pyvista picks its reader from the file extension and `.h5` is not
//! VTKHDF's: `pyvista.read(path, force_ext=".vtkhdf")` or
//! `pyvista.HDFReader(path)`; ParaView: *File > Open*, "VTKHDF Reader".

use std::borrow::Cow;
use std::collections::{HashMap, HashSet};

use hdf5::types::FixedAscii;
use ndarray::{ArrayD, IxDyn};

use super::h5::{new_group, new_ordered_group, write_data_c, Storage};
use super::layout::{boundary, contact, mesh, particles, solution};
use super::tree::{Data, State};

pub const VTK_VERTEX: u8 = 1;
pub const VTK_LINE: u8 = 3;
pub const VTK_TRIANGLE: u8 = 5;

/// The blocks of the view, in the order of `/VTKHDF/Assembly`.
pub const BLOCKS: [&str; 2] = ["body", "boundary"];

/// One point- or cell-data array of a block: the values, and the state
/// dataset they are when the state stores them in VTK's shape (then the
/// view links to it instead of writing them).
#[derive(Clone, Debug)]
pub struct Array<'a> {
    pub name: String,
    pub data: Cow<'a, Data>,
    pub link: Option<String>,
}

/// One `UnstructuredGrid` block: cells and their data (points are the view's).
#[derive(Clone, Debug, Default)]
pub struct Block<'a> {
    pub connectivity: Vec<i64>,
    /// `n_cells + 1` offsets into `connectivity`, from 0.
    pub offsets: Vec<i64>,
    pub types: Vec<u8>,
    pub point_data: Vec<Array<'a>>,
    pub cell_data: Vec<Array<'a>>,
}

impl Block<'_> {
    /// No cells (its one offset is 0).
    pub fn empty() -> Self {
        Block {
            offsets: vec![0],
            ..Block::default()
        }
    }
    pub fn n_cells(&self) -> usize {
        self.types.len()
    }
}

/// The VTK view of one state.
#[derive(Clone, Debug)]
pub struct View<'a> {
    /// `N x 3`, row-major: `/particles/x` with z = 0.
    pub points: Vec<f64>,
    /// The state dataset (`N x 2`) the points are, with z = 0: a single
    /// state's view maps `Points` onto it instead of writing them.
    pub points_of: Option<&'static str>,
    /// The state dataset (`T x 3`) whose rows are the body block's cells in
    /// order: a single state's view maps `Connectivity` onto it.
    pub cells_of: Option<&'static str>,
    pub n_points: usize,
    pub body: Block<'a>,
    pub boundary: Block<'a>,
    /// The particle ids of each current boundary segment (smaller first), in
    /// the order of the boundary block's first cells.
    pub segment_ids: Vec<(i64, i64)>,
    pub step: i64,
    pub load_factor: f64,
}

/// The load factor of the positions `/particles/x` of a state: `step /
/// steps.count` after `solve` and `project` (and 0 after `init`),
/// `(step - 1) / steps.count` after `detect` and `mesh` (their positions are
/// those the previous step ended with). `steps.count` is read from the stored
/// scene (`/scene@toml`, every default filled in); NaN without one.
pub fn load_factor(st: &State) -> f64 {
    let step = st.attr_i64("/", "step").unwrap_or(0);
    let count = st
        .attr_str(super::layout::SCENE, "toml")
        .and_then(|t| toml::from_str::<toml::Table>(t).ok())
        .and_then(|t| t.get("steps")?.get("count")?.as_integer());
    let done = match st.attr_str("/", "stage") {
        Some("detect" | "mesh") => step - 1,
        _ => step,
    };
    match count {
        Some(c) if c > 0 => done.max(0) as f64 / c as f64,
        _ => f64::NAN,
    }
}

/// `d` with one row per element of `rows`, as VTK reads it: itself (a link
/// is possible) when it is `rows` or `rows x k`, a copy with the trailing
/// dimensions flattened when it has more (`n x 2 x 2` tensors), `None` when
/// its row count is not `rows`.
fn per_row(d: &Data, rows: usize) -> Option<(Cow<'_, Data>, bool)> {
    let shape = d.shape();
    if shape.is_empty() || shape[0] != rows {
        return None;
    }
    if shape.len() <= 2 {
        return Some((Cow::Borrowed(d), true));
    }
    let comps: usize = shape[1..].iter().product();
    let sh = IxDyn(&[rows, comps]);
    let flat = match d {
        Data::F64(a) => Data::F64(ArrayD::from_shape_vec(sh, a.iter().copied().collect()).ok()?),
        Data::I64(a) => Data::I64(ArrayD::from_shape_vec(sh, a.iter().copied().collect()).ok()?),
        Data::U8(a) => Data::U8(ArrayD::from_shape_vec(sh, a.iter().copied().collect()).ok()?),
    };
    Some((Cow::Owned(flat), false))
}

/// The per-particle arrays of the view (named after their paths: `F`, `id`,
/// `X0`, `solution_u`, `contact_gap`, `boundary_on_boundary`, ...).
fn point_arrays(st: &State, n: usize) -> Vec<Array<'_>> {
    let not_per_particle = [
        particles::X.path,
        solution::BC_REACTION.path,
        solution::NEWTON.path,
        contact::POLYGON.path,
    ];
    let mut out = Vec::new();
    for (path, d) in &st.data {
        let candidate = ["/particles/", "/solution/", "/contact/"]
            .iter()
            .any(|g| path.starts_with(g))
            || path == boundary::ON_BOUNDARY;
        if !candidate || not_per_particle.contains(&path.as_str()) {
            continue;
        }
        if let Some((data, linkable)) = per_row(d, n) {
            out.push(Array {
                name: path[1..].replace('/', "_").replace("particles_", ""),
                data,
                link: linkable.then(|| path.clone()),
            });
        }
    }
    out
}

/// The per-triangle arrays of the view (`gauss_F`, `gauss_eig_C`, `mesh_area`, ...).
fn cell_arrays(st: &State, t: usize) -> Vec<Array<'_>> {
    let not_per_triangle = [mesh::TRIANGLES.path, mesh::FREE.path, mesh::DANGLING.path];
    let mut out = Vec::new();
    for (path, d) in &st.data {
        if !(path.starts_with("/gauss/") || path.starts_with("/mesh/")) || not_per_triangle.contains(&path.as_str()) {
            continue;
        }
        if let Some((data, linkable)) = per_row(d, t) {
            out.push(Array {
                name: path[1..].replace('/', "_"),
                data,
                link: linkable.then(|| path.clone()),
            });
        }
    }
    out
}

fn owned<'a>(name: &str, d: Data) -> Array<'a> {
    Array {
        name: name.into(),
        data: Cow::Owned(d),
        link: None,
    }
}

fn col<T>(v: Vec<T>) -> ArrayD<T> {
    let n = v.len();
    ArrayD::from_shape_vec(IxDyn(&[n]), v).unwrap()
}

/// The boundary block: `VTK_LINE` cells of the `M` segments of
/// `/boundary/segments`, then of the `L` segments of `/boundary/lost` (id
/// pairs, drawn between the current positions of those particles), with the
/// cell data
/// - `kind` (i64): `/boundary/kind` (0 regular, 1 singular), -1 for a lost segment;
/// - `stretch` (f64): `h/H` now, `/boundary/stretch` then `/boundary/lost_stretch`;
/// - `continuum_stretch` (f64): `/boundary/continuum_stretch`, NaN for a lost segment;
/// - `lost` (u8): 0 for a segment of this boundary, 1 for one of the previous
///   boundary that this step's detection lost.
///
/// Returns the block and the id pairs of the `M` segments. Without a
/// `/boundary` (before detect), a block of no cells.
fn boundary_block<'a>(st: &'a State, ids: &[i64]) -> (Block<'a>, Vec<(i64, i64)>) {
    let n = ids.len();
    let Ok(segs) = st.field(boundary::SEGMENTS, n) else {
        return (Block::empty(), Vec::new());
    };
    let lost_ids = st.i64s(boundary::LOST.path).unwrap_or_default();
    // rows of the lost segments' ids only (a map of all 1e6 ids was 7 % of `pfem detect`)
    let wanted: HashSet<i64> = lost_ids.iter().copied().collect();
    let row_of: HashMap<i64, i64> = if wanted.is_empty() {
        HashMap::new()
    } else {
        ids.iter()
            .enumerate()
            .filter(|(_, id)| wanted.contains(id))
            .map(|(k, &id)| (id, k as i64))
            .collect()
    };
    let lost_stretch = st.f64s(boundary::LOST_STRETCH.path).unwrap_or_default();
    let m = segs.len();
    let mut conn: Vec<i64> = segs.iter().flat_map(|s| [s[0] as i64, s[1] as i64]).collect();
    let mut kind = st.i64s(boundary::KIND.path).unwrap_or_else(|_| vec![-1; m]);
    let mut stretch = st.f64s(boundary::STRETCH.path).unwrap_or_else(|_| vec![f64::NAN; m]);
    let mut cont = st
        .f64s(boundary::CONTINUUM_STRETCH.path)
        .unwrap_or_else(|_| vec![f64::NAN; m]);
    kind.resize(m, -1);
    stretch.resize(m, f64::NAN);
    cont.resize(m, f64::NAN);
    let mut lost = vec![0u8; m];
    for (k, pair) in lost_ids.chunks_exact(2).enumerate() {
        let (Some(&a), Some(&b)) = (row_of.get(&pair[0]), row_of.get(&pair[1])) else {
            continue; // not a particle of this state (a damaged file): not drawn
        };
        conn.extend([a, b]);
        kind.push(-1);
        stretch.push(lost_stretch.get(k).copied().unwrap_or(f64::NAN));
        cont.push(f64::NAN);
        lost.push(1);
    }
    let cells = lost.len();
    let pairs = segs
        .iter()
        .map(|s| {
            let (a, b) = (ids[s[0] as usize], ids[s[1] as usize]);
            (a.min(b), a.max(b))
        })
        .collect();
    let block = Block {
        connectivity: conn,
        offsets: (0..=cells as i64).map(|i| 2 * i).collect(),
        types: vec![VTK_LINE; cells],
        point_data: Vec::new(),
        cell_data: vec![
            owned("kind", Data::I64(col(kind))),
            owned("stretch", Data::F64(col(stretch))),
            owned("continuum_stretch", Data::F64(col(cont))),
            owned("lost", Data::U8(col(lost))),
        ],
    };
    (block, pairs)
}

/// The segments `/boundary/lost` of a state holds, as id pairs (smaller first).
pub fn lost_pairs(st: &State) -> HashSet<(i64, i64)> {
    st.i64s(boundary::LOST.path)
        .unwrap_or_default()
        .chunks_exact(2)
        .map(|p| (p[0].min(p[1]), p[0].max(p[1])))
        .collect()
}

/// Build the view of `st`; `None` when it has no `/particles/x`.
pub fn view_of(st: &State) -> Option<View<'_>> {
    let x = st.points(particles::X.path).ok()?;
    let n = x.len();
    let ids = st
        .i64s(particles::ID.path)
        .ok()
        .filter(|v| v.len() == n)
        .unwrap_or_else(|| (0..n as i64).collect());
    let points: Vec<f64> = x.iter().flat_map(|p| [p[0], p[1], 0.0]).collect();
    let tris = st.field(mesh::TRIANGLES, n).ok();
    let mut body = match &tris {
        Some(t) => Block {
            connectivity: t.iter().flat_map(|r| r.iter().map(|&v| v as i64)).collect(),
            offsets: (0..=t.len() as i64).map(|i| 3 * i).collect(),
            types: vec![VTK_TRIANGLE; t.len()],
            point_data: Vec::new(),
            cell_data: cell_arrays(st, t.len()),
        },
        None => Block {
            connectivity: (0..n as i64).collect(),
            offsets: (0..=n as i64).collect(),
            types: vec![VTK_VERTEX; n],
            point_data: Vec::new(),
            cell_data: Vec::new(),
        },
    };
    body.point_data = point_arrays(st, n);
    let (boundary, segment_ids) = boundary_block(st, &ids);
    Some(View {
        points,
        points_of: Some(particles::X.path),
        cells_of: tris.as_ref().filter(|t| !t.is_empty()).map(|_| mesh::TRIANGLES.path),
        n_points: n,
        body,
        boundary,
        segment_ids,
        step: st.attr_i64("/", "step").unwrap_or(0),
        load_factor: load_factor(st),
    })
}

impl View<'_> {
    /// A view that owns its arrays (for an archive, which keeps the views of
    /// every step until it writes them).
    pub fn into_owned(self) -> View<'static> {
        let own = |b: Block<'_>| Block {
            connectivity: b.connectivity,
            offsets: b.offsets,
            types: b.types,
            point_data: b.point_data.into_iter().map(Array::into_owned).collect(),
            cell_data: b.cell_data.into_iter().map(Array::into_owned).collect(),
        };
        View {
            points: self.points,
            points_of: self.points_of,
            cells_of: self.cells_of,
            n_points: self.n_points,
            body: own(self.body),
            boundary: own(self.boundary),
            segment_ids: self.segment_ids,
            step: self.step,
            load_factor: self.load_factor,
        }
    }

    /// Add the boundary block's cell array `lost_next` (i64): 1 for a segment
    /// of this boundary that the next detection loses (`next_lost`, the next
    /// step's `/boundary/lost`), 0 for one it keeps and for the segments
    /// already lost (`lost` = 1); -1 everywhere when there is no next
    /// detection (`None`: the last step of an archive).
    pub fn mark_lost_next(&mut self, next_lost: Option<&HashSet<(i64, i64)>>) {
        let cells = self.boundary.n_cells();
        let v: Vec<i64> = match next_lost {
            None => vec![-1; cells],
            Some(set) => (0..cells)
                .map(|k| match self.segment_ids.get(k) {
                    Some(p) => i64::from(set.contains(p)),
                    None => 0,
                })
                .collect(),
        };
        self.boundary.cell_data.push(owned("lost_next", Data::I64(col(v))));
    }
}

impl Array<'_> {
    fn into_owned(self) -> Array<'static> {
        Array {
            name: self.name,
            data: Cow::Owned(self.data.into_owned()),
            link: self.link,
        }
    }
}

/// A fixed-length ASCII attribute of exactly the string's length (VTK's `Type`).
fn type_attr(g: &hdf5::Group, value: &str) -> hdf5::Result<()> {
    macro_rules! put {
        ($n:literal) => {{
            let v = FixedAscii::<$n>::from_ascii(value.as_bytes()).map_err(|e| hdf5::Error::from(e.to_string()))?;
            g.new_attr::<FixedAscii<$n>>()
                .shape(())
                .create("Type")?
                .write_scalar(&v)?;
        }};
    }
    match value.len() {
        16 => put!(16),
        17 => put!(17),
        _ => put!(32),
    }
    Ok(())
}

fn version_attr(g: &hdf5::Group) -> hdf5::Result<()> {
    g.new_attr_builder().with_data(&[2i64, 1]).create("Version")?;
    Ok(())
}

fn i64s(v: Vec<i64>) -> Data {
    Data::I64(col(v))
}

/// `a` rows of every step, concatenated; a step without the array (or with
/// another dtype or row shape) contributes `rows` filler rows: NaN (f64), -1
/// (i64), 0 (u8).
fn concat(parts: &[(Option<&Data>, usize)], like: &Data) -> Data {
    let tail: Vec<usize> = like.shape()[1..].to_vec();
    let per: usize = tail.iter().product::<usize>().max(1);
    let rows: usize = parts.iter().map(|p| p.1).sum();
    let mut shape = vec![rows];
    shape.extend(&tail);
    macro_rules! cat {
        ($variant:ident, $fill:expr) => {{
            let mut v = Vec::with_capacity(rows * per);
            for (d, r) in parts {
                match d {
                    Some(Data::$variant(a)) if a.shape()[1..] == tail[..] => v.extend(a.iter().copied()),
                    _ => v.extend(std::iter::repeat($fill).take(r * per)),
                }
            }
            Data::$variant(ArrayD::from_shape_vec(IxDyn(&shape), v).unwrap())
        }};
    }
    match like {
        Data::F64(_) => cat!(F64, f64::NAN),
        Data::I64(_) => cat!(I64, -1i64),
        Data::U8(_) => cat!(U8, 0u8),
    }
}

/// The names of the arrays of `list` over all views, first appearance first
/// (the first one's dtype and row shape).
fn union<'v, 'a: 'v>(
    views: &'v [(f64, View<'a>)],
    list: impl Fn(&'v View<'a>) -> &'v [Array<'a>],
) -> Vec<(String, &'v Data)> {
    let mut out: Vec<(String, &Data)> = Vec::new();
    for (_, v) in views {
        for a in list(v) {
            if !out.iter().any(|(n, _)| *n == a.name) {
                out.push((a.name.clone(), &a.data));
            }
        }
    }
    out
}

/// Write `/VTKHDF` for `st` into the open file `h`, its own datasets stored
/// as `storage` says: the arrays the state holds in VTK's shape as hard
/// links to its datasets, and (unless [`Storage::Contiguous`]) `Points` a
/// virtual dataset on `/particles/x` ([`write_points`]).
pub(crate) fn write_view(h: &hdf5::File, st: &State, storage: Storage) -> hdf5::Result<()> {
    match view_of(st) {
        Some(v) => write_views(h, &[(0.0, v)], false, storage),
        None => Ok(()), // nothing to show (e.g. an archive's root)
    }
}

/// The body block's `Points` (`N x 3`) of a single view whose points are
/// the state's `N x 2` dataset `source`: an HDF5 virtual dataset that maps
/// columns 0 and 1 onto `source` in the same file (`"."`, so the mapping
/// survives the rename of the atomic write and any later move) and reads
/// its unmapped column 2 as the fill value 0. No bytes of its own (2.4 MB
/// less at 100,316 particles); the virtual layout needs HDF5 1.10 or later
/// to read (VTK 9.4+ and h5py bundle 1.12 or later), the state's own
/// datasets keep the 1.8 format.
fn write_points(g: &hdf5::Group, source: &str, n: usize) -> hdf5::Result<()> {
    g.new_dataset::<f64>()
        .shape([n, 3])
        .obj_track_times(false)
        .fill_value(0.0f64)
        .virtual_map(".", source, [n, 2], (.., ..), [n, 3], (.., 0..2))
        .create("Points")?;
    Ok(())
}

/// Write `/VTKHDF` as one view (`temporal = false`: a static data set, its
/// arrays linked to the state's datasets where [`Array::link`] says so) or a
/// time series of views (`temporal = true`, VTKHDF `Steps` in each block and
/// at the top for the field data; every array written, the steps'
/// concatenated; an array missing in a step is filled, see [`concat`]). The
/// time values are the first element of each pair.
pub fn write_series(
    h: &hdf5::File,
    views: &[(f64, View<'_>)],
    temporal: bool,
    compress_above: usize,
) -> hdf5::Result<()> {
    write_views(h, views, temporal, Storage::Above(compress_above))
}

/// The body block's `Connectivity` (`3 T`, flat) of a single view whose
/// cells are the rows of the state's `T x 3` dataset `source`
/// (`/mesh/triangles`): a virtual dataset that maps the whole of `source`,
/// row after row, onto it (like [`write_points`]; HDF5 reads the `T x 3`
/// selection into the flat one in row-major order). No bytes of its own.
fn write_connectivity(g: &hdf5::Group, source: &str, t: usize) -> hdf5::Result<()> {
    g.new_dataset::<i64>()
        .shape([3 * t])
        .obj_track_times(false)
        .virtual_map(".", source, [t, 3], (.., ..), [3 * t], ..)
        .create("Connectivity")?;
    Ok(())
}

/// [`write_series`] with the datasets stored as `storage` says.
fn write_views(h: &hdf5::File, views: &[(f64, View<'_>)], temporal: bool, storage: Storage) -> hdf5::Result<()> {
    if views.is_empty() {
        return Ok(());
    }
    let write = |g: &hdf5::Group, name: &str, d: &Data| write_data_c(g, name, d, storage).map(drop);
    let root = new_ordered_group(h, "VTKHDF")?;
    version_attr(&root)?;
    type_attr(&root, "MultiBlockDataSet")?;
    let assembly = new_ordered_group(&root, "Assembly")?;
    for (k, name) in BLOCKS.iter().enumerate() {
        let g = new_group(&root, name)?;
        version_attr(&g)?;
        type_attr(&g, "UnstructuredGrid")?;

        // Points and point data: the body's; the boundary's are links to them.
        let pd = new_group(&g, "PointData")?;
        let pd_names = union(views, |v| &v.body.point_data);
        if k == 0 {
            match views[0].1.points_of {
                Some(src) if !temporal && storage != Storage::Contiguous && views[0].1.n_points > 0 => {
                    write_points(&g, src, views[0].1.n_points)?
                }
                _ => {
                    let pts: Vec<f64> = views.iter().flat_map(|(_, v)| v.points.iter().copied()).collect();
                    let rows = pts.len() / 3;
                    write(
                        &g,
                        "Points",
                        &Data::F64(ArrayD::from_shape_vec(IxDyn(&[rows, 3]), pts).unwrap()),
                    )?;
                }
            }
            for (name, like) in &pd_names {
                let first = views[0].1.body.point_data.iter().find(|a| a.name == *name);
                match first.and_then(|a| a.link.as_ref()) {
                    Some(path) if !temporal => pd.link_hard(path, name)?,
                    _ => {
                        let parts: Vec<(Option<&Data>, usize)> = views
                            .iter()
                            .map(|(_, v)| {
                                let d = v.body.point_data.iter().find(|a| a.name == *name).map(|a| &*a.data);
                                (d, v.n_points)
                            })
                            .collect();
                        write(&pd, name, &concat(&parts, like))?;
                    }
                }
            }
        } else {
            g.link_hard("/VTKHDF/body/Points", "Points")?;
            for (name, _) in &pd_names {
                pd.link_hard(&format!("/VTKHDF/body/PointData/{name}"), name)?;
            }
        }
        let counts = |f: &dyn Fn(&View<'_>) -> usize| i64s(views.iter().map(|(_, v)| f(v) as i64).collect());
        write(&g, "NumberOfPoints", &counts(&|v| v.n_points))?;
        write(&g, "NumberOfCells", &counts(&|v| block_of(v, k).n_cells()))?;
        write(
            &g,
            "NumberOfConnectivityIds",
            &counts(&|v| block_of(v, k).connectivity.len()),
        )?;
        match views[0].1.cells_of {
            Some(src) if k == 0 && !temporal && storage != Storage::Contiguous => {
                write_connectivity(&g, src, views[0].1.body.n_cells())?
            }
            _ => {
                let conn: Vec<i64> = views
                    .iter()
                    .flat_map(|(_, v)| block_of(v, k).connectivity.iter().copied())
                    .collect();
                write(&g, "Connectivity", &i64s(conn))?;
            }
        }
        let offsets: Vec<i64> = views
            .iter()
            .flat_map(|(_, v)| block_of(v, k).offsets.iter().copied())
            .collect();
        write(&g, "Offsets", &i64s(offsets))?;
        let types: Vec<u8> = views
            .iter()
            .flat_map(|(_, v)| block_of(v, k).types.iter().copied())
            .collect();
        write(&g, "Types", &Data::U8(col(types)))?;
        let cd = new_group(&g, "CellData")?;
        let cd_names = if k == 0 {
            union(views, |v| &v.body.cell_data)
        } else {
            union(views, |v| &v.boundary.cell_data)
        };
        for (name, like) in &cd_names {
            let first = block_of(&views[0].1, k).cell_data.iter().find(|a| a.name == *name);
            match first.and_then(|a| a.link.as_ref()) {
                Some(path) if !temporal => cd.link_hard(path, name)?,
                _ => {
                    let parts: Vec<(Option<&Data>, usize)> = views
                        .iter()
                        .map(|(_, v)| {
                            let b = block_of(v, k);
                            (
                                b.cell_data.iter().find(|a| a.name == *name).map(|a| &*a.data),
                                b.n_cells(),
                            )
                        })
                        .collect();
                    write(&cd, name, &concat(&parts, like))?;
                }
            }
        }
        if temporal {
            let steps = new_group(&g, "Steps")?;
            steps_header(&steps, views, &write)?;
            let cum = |f: &dyn Fn(&View<'_>) -> usize| -> Data {
                let mut acc = 0i64;
                i64s(
                    views
                        .iter()
                        .map(|(_, v)| {
                            let o = acc;
                            acc += f(v) as i64;
                            o
                        })
                        .collect(),
                )
            };
            write(&steps, "PartOffsets", &i64s((0..views.len() as i64).collect()))?;
            write(&steps, "NumberOfParts", &i64s(vec![1; views.len()]))?;
            write(&steps, "PointOffsets", &cum(&|v| v.n_points))?;
            write(&steps, "CellOffsets", &cum(&|v| block_of(v, k).n_cells()))?;
            write(
                &steps,
                "ConnectivityIdOffsets",
                &cum(&|v| block_of(v, k).connectivity.len()),
            )?;
            let pdo = new_group(&steps, "PointDataOffsets")?;
            for (name, _) in &pd_names {
                write(&pdo, name, &cum(&|v| v.n_points))?;
            }
            let cdo = new_group(&steps, "CellDataOffsets")?;
            for (name, _) in &cd_names {
                write(&cdo, name, &cum(&|v| block_of(v, k).n_cells()))?;
            }
        }
        assembly.link_soft(&format!("/VTKHDF/{name}"), name)?;
    }
    // Field data of the whole view (VTK reads a composite's field data at its
    // top level only), one value per step.
    let fd = new_group(&root, "FieldData")?;
    write(&fd, "step", &i64s(views.iter().map(|(_, v)| v.step).collect()))?;
    write(
        &fd,
        "load_factor",
        &Data::F64(col(views.iter().map(|(_, v)| v.load_factor).collect())),
    )?;
    if temporal {
        let steps = new_group(&root, "Steps")?;
        steps_header(&steps, views, &write)?;
        let fdo = new_group(&steps, "FieldDataOffsets")?;
        let fds = new_group(&steps, "FieldDataSizes")?;
        let n = views.len();
        for name in ["step", "load_factor"] {
            write(&fdo, name, &i64s((0..=n as i64).collect()))?;
            // One component, one tuple per step.
            write(&fds, name, &Data::I64(ArrayD::from_elem(IxDyn(&[n, 2]), 1)))?;
        }
    }
    Ok(())
}

/// Block `k` of [`BLOCKS`] of a view.
fn block_of<'v, 'a>(v: &'v View<'a>, k: usize) -> &'v Block<'a> {
    if k == 0 {
        &v.body
    } else {
        &v.boundary
    }
}

/// `NSteps` and `Values` of a `Steps` group, and what the values are.
fn steps_header(
    steps: &hdf5::Group,
    views: &[(f64, View<'_>)],
    write: &dyn Fn(&hdf5::Group, &str, &Data) -> hdf5::Result<()>,
) -> hdf5::Result<()> {
    steps
        .new_attr::<i64>()
        .shape(())
        .create("NSteps")?
        .write_scalar(&(views.len() as i64))?;
    write(
        steps,
        "Values",
        &Data::F64(col(views.iter().map(|(t, _)| *t).collect())),
    )?;
    let what: hdf5::types::VarLenUnicode = TIME_VALUES.parse().map_err(|e| hdf5::Error::from(format!("{e}")))?;
    steps
        .new_attr::<hdf5::types::VarLenUnicode>()
        .shape(())
        .create("time_values")?
        .write_scalar(&what)?;
    Ok(())
}

/// What the time values of an archive's time series are (attribute
/// `time_values` of every `Steps` group).
pub const TIME_VALUES: &str =
    "load factor step / steps.count (0 at step 0, 1 = the scene's whole prescribed motion), not a time";

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::Attr;
    use crate::Mat2;

    /// A state of 5 particles: `mesh` adds two triangles and a boundary.
    fn sample(mesh: bool) -> State {
        let mut s = State::new();
        let x = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [5.0, 5.0]];
        s.set_points("/particles/x", &x);
        s.set_points("/particles/X0", &x);
        s.set_i64("/particles/id", &[10, 11, 12, 13, 14]);
        s.set_tensors(
            "/particles/F",
            &[
                Mat2::identity(),
                Mat2::new(1.0, 2.0, 3.0, 4.0),
                Mat2::identity(),
                Mat2::identity(),
                Mat2::identity(),
            ],
        );
        s.set_attr("/", "step", Attr::I64(3));
        s.set_attr("/", "stage", Attr::Str("project".into()));
        s.set_attr("/scene", "toml", Attr::Str("[steps]\ncount = 4\n".into()));
        if mesh {
            s.set_index_rows("/mesh/triangles", &[[0u32, 1, 2], [0, 2, 3]]);
            s.set_f64("/mesh/area", &[0.5, 0.5]);
            s.set_tensors("/gauss/F", &[Mat2::new(1.0, 0.5, 0.0, 2.0), Mat2::identity()]);
            s.set_index_rows("/boundary/segments", &[[0u32, 1], [1, 2], [2, 3], [3, 0]]);
            s.set_i64("/boundary/kind", &[0, 0, 0, 0]);
            s.set_f64("/boundary/stretch", &[1.0, 1.0, 1.0, 1.0]);
            s.set_f64("/boundary/continuum_stretch", &[1.0, 1.0, 1.0, 1.0]);
            s.set(
                "/boundary/lost",
                Data::I64(ArrayD::from_shape_vec(IxDyn(&[1, 2]), vec![10, 12]).unwrap()),
            );
            s.set_f64("/boundary/lost_stretch", &[1.5]);
        }
        s
    }

    fn object(h: &hdf5::File, path: &str) -> (hdf5::LocationToken, usize) {
        let i = h.loc_info_by_name(path).unwrap();
        (i.token, i.num_links)
    }

    #[test]
    fn load_factor_is_that_of_the_positions() {
        let mut s = sample(false);
        assert_eq!(load_factor(&s), 0.75);
        s.set_attr("/", "stage", Attr::Str("detect".into()));
        assert_eq!(load_factor(&s), 0.5);
        s.set_attr("/", "stage", Attr::Str("init".into()));
        s.set_attr("/", "step", Attr::I64(0));
        assert_eq!(load_factor(&s), 0.0);
        s.remove_group("/scene");
        assert!(load_factor(&s).is_nan());
    }

    #[test]
    fn view_has_points_cells_and_data() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.h5");
        let s = sample(false);
        s.write(&p).unwrap();
        let h = hdf5::File::open(&p).unwrap();
        let types = h.dataset("VTKHDF/body/Types").unwrap().read_raw::<u8>().unwrap();
        assert_eq!(types, vec![VTK_VERTEX; 5]);
        assert_eq!(
            h.dataset("VTKHDF/boundary/NumberOfCells")
                .unwrap()
                .read_raw::<i64>()
                .unwrap(),
            [0]
        );
        let s = sample(true);
        s.write(&p).unwrap();
        let h = hdf5::File::open(&p).unwrap();
        assert_eq!(
            h.dataset("VTKHDF/body/Types").unwrap().read_raw::<u8>().unwrap(),
            vec![VTK_TRIANGLE; 2]
        );
        assert_eq!(
            h.dataset("VTKHDF/body/Offsets").unwrap().read_raw::<i64>().unwrap(),
            vec![0, 3, 6]
        );
        assert_eq!(
            h.dataset("VTKHDF/body/Connectivity")
                .unwrap()
                .read_raw::<i64>()
                .unwrap(),
            vec![0, 1, 2, 0, 2, 3]
        );
        assert_eq!(
            h.dataset("VTKHDF/body/CellData/mesh_area")
                .unwrap()
                .read_raw::<f64>()
                .unwrap(),
            vec![0.5, 0.5]
        );
        assert_eq!(h.dataset("VTKHDF/body/PointData/F").unwrap().shape(), vec![5, 4]);
        assert_eq!(
            h.dataset("VTKHDF/body/Points").unwrap().read_raw::<f64>().unwrap()[3..6],
            [1.0, 0.0, 0.0]
        );
        // The boundary: 4 segments, then the lost one (ids 10, 12 = rows 0, 2).
        let b = |n: &str| format!("VTKHDF/boundary/{n}");
        assert_eq!(
            h.dataset(&b("Types")).unwrap().read_raw::<u8>().unwrap(),
            vec![VTK_LINE; 5]
        );
        assert_eq!(
            h.dataset(&b("Connectivity")).unwrap().read_raw::<i64>().unwrap(),
            vec![0, 1, 1, 2, 2, 3, 3, 0, 0, 2]
        );
        assert_eq!(
            h.dataset(&b("CellData/lost")).unwrap().read_raw::<u8>().unwrap(),
            vec![0, 0, 0, 0, 1]
        );
        assert_eq!(
            h.dataset(&b("CellData/kind")).unwrap().read_raw::<i64>().unwrap(),
            vec![0, 0, 0, 0, -1]
        );
        assert_eq!(
            h.dataset(&b("CellData/stretch")).unwrap().read_raw::<f64>().unwrap()[4],
            1.5
        );
        assert_eq!(
            h.dataset("VTKHDF/FieldData/step").unwrap().read_raw::<i64>().unwrap(),
            [3]
        );
        assert_eq!(
            h.dataset("VTKHDF/FieldData/load_factor")
                .unwrap()
                .read_raw::<f64>()
                .unwrap(),
            [0.75]
        );
        if let Ok(keep) = std::env::var("PFEM_KEEP_VIEW") {
            std::fs::copy(&p, keep).unwrap();
        }
    }

    /// Per-particle arrays of /contact are point data; tables that happen to
    /// have N rows (the tool polygon, the reactions per [[bc]] entry, the
    /// Newton log) are not, nor are /mesh/free and /mesh/dangling with T rows.
    #[test]
    fn point_data_are_the_per_particle_datasets_only() {
        let mut s = sample(true);
        let five = [[0.0, 1.0]; 5];
        s.set_f64("/contact/gap", &[0.0, 0.1, 0.0, 0.0, 0.0]);
        s.set_points("/contact/force", &five);
        s.set_points("/contact/polygon", &five);
        s.set_f64_2d("/solution/bc_reaction", &[0.0; 10], 2);
        s.set_f64_2d("/solution/newton", &[0.0; 25], 5);
        s.set_points("/solution/u", &five);
        // Two rows, as many as triangles: still not per triangle.
        s.set_i64("/mesh/free", &[4, 4]);
        s.set_index_rows("/mesh/dangling", &[[0u32, 1], [1, 2]]);
        let v = view_of(&s).unwrap();
        let mut names: Vec<&str> = v.body.point_data.iter().map(|a| a.name.as_str()).collect();
        names.sort_unstable();
        assert_eq!(names, ["F", "X0", "contact_force", "contact_gap", "id", "solution_u"]);
        let mut cells: Vec<&str> = v.body.cell_data.iter().map(|a| a.name.as_str()).collect();
        cells.sort_unstable();
        assert_eq!(cells, ["gauss_F", "mesh_area"]);
    }

    #[test]
    fn the_view_links_to_the_state_datasets() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.h5");
        sample(true).write(&p).unwrap();
        let h = hdf5::File::open(&p).unwrap();
        for (view, state) in [
            ("/VTKHDF/body/PointData/F", "/particles/F"),
            ("/VTKHDF/body/PointData/id", "/particles/id"),
            ("/VTKHDF/body/PointData/X0", "/particles/X0"),
            ("/VTKHDF/body/CellData/gauss_F", "/gauss/F"),
            ("/VTKHDF/body/CellData/mesh_area", "/mesh/area"),
        ] {
            let (a, b) = (object(&h, view), object(&h, state));
            assert_eq!(a.0, b.0, "{view} is not {state}");
            // The state's name, the body's, the boundary's (point data only).
            let links = if view.contains("PointData") { 3 } else { 2 };
            assert_eq!(a.1, links, "{view}");
        }
        assert_eq!(
            object(&h, "/VTKHDF/boundary/Points").0,
            object(&h, "/VTKHDF/body/Points").0,
            "one Points dataset"
        );
        // The copies VTK needs: Points (N x 3) is no state dataset.
        assert_eq!(object(&h, "/VTKHDF/body/Points").1, 2);
        // A tensor of the v2 layout (n x 2 x 2) is copied flattened, not linked.
        let mut s = sample(true);
        let f: Vec<f64> = s.f64s("/gauss/F").unwrap();
        s.set(
            "/gauss/F",
            Data::F64(ArrayD::from_shape_vec(IxDyn(&[2, 2, 2]), f.clone()).unwrap()),
        );
        s.write(&p).unwrap();
        let h = hdf5::File::open(&p).unwrap();
        assert_ne!(object(&h, "/VTKHDF/body/CellData/gauss_F").0, object(&h, "/gauss/F").0);
        let d = h.dataset("/VTKHDF/body/CellData/gauss_F").unwrap();
        assert_eq!(d.shape(), vec![2, 4]);
        assert_eq!(d.read_raw::<f64>().unwrap(), f);
    }

    /// The file is the state's data plus the view's own datasets (and
    /// metadata): the linked arrays are not stored twice.
    #[test]
    fn the_view_adds_only_what_vtk_needs_in_another_shape() {
        let t = 20_000;
        let mut s = sample(true);
        s.set_index_rows("/mesh/triangles", &vec![[0u32, 1, 2]; t]);
        s.set_f64("/mesh/area", &vec![0.5; t]);
        s.set_i64("/mesh/piece", &vec![0; t]);
        s.set_tensors("/gauss/F", &vec![Mat2::new(1.0, 0.5, 0.0, 2.0); t]);
        s.set_tensors("/gauss/F_old", &vec![Mat2::identity(); t]);
        s.set_f64_2d("/gauss/eig_C", &vec![1.0; 2 * t], 2);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big.h5");
        // Contiguous, so that the file's size is the sum of its datasets'.
        s.write_contiguous(&p).unwrap();
        let bytes = |d: &Data| d.shape().iter().product::<usize>() * if matches!(d, Data::U8(_)) { 1 } else { 8 };
        let state: usize = s.data.values().map(bytes).sum();
        let linked: usize = ["/mesh/area", "/mesh/piece", "/gauss/F", "/gauss/F_old", "/gauss/eig_C"]
            .iter()
            .map(|k| bytes(s.get(k).unwrap()))
            .sum();
        // Connectivity 3t and offsets t + 1 (i64), types t (u8), points 5 x 3.
        let own = 8 * (3 * t + t + 1) + t + 8 * 15;
        let size = std::fs::metadata(&p).unwrap().len() as usize;
        assert!(size > state + own, "{size} vs {state} + {own}");
        assert!(
            size < state + own + (64 << 10),
            "{size} vs {state} + {own} (copies: {linked})"
        );
        assert!(linked > 64 << 10, "a copy would be seen");
    }

    /// The default write maps `Points` onto `/particles/x` (a virtual
    /// dataset with no bytes of its own, z read as the fill value 0) and the
    /// body's `Connectivity` onto `/mesh/triangles`, also after the file is
    /// moved to another folder; the contiguous write (copies) and the
    /// compressed one read the same.
    #[test]
    fn points_are_a_virtual_dataset_on_the_positions() {
        let n = 30_000;
        let mut s = sample(true);
        let x: Vec<crate::Point> = (0..n).map(|k| [k as f64 * 0.25, (k % 7) as f64 - 1e-3]).collect();
        s.set_points("/particles/x", &x);
        s.set_i64("/particles/id", &(0..n as i64).collect::<Vec<_>>());
        for path in ["/particles/X0", "/particles/F"] {
            s.data.remove(path);
        }
        let dir = tempfile::tempdir().unwrap();
        let moved = tempfile::tempdir().unwrap();
        let want: Vec<f64> = x.iter().flat_map(|p| [p[0], p[1], 0.0]).collect();
        for (k, write) in [State::write, State::write_contiguous, State::write_deflated]
            .iter()
            .enumerate()
        {
            let p = dir.path().join(format!("v{k}.h5"));
            write(&s, &p).unwrap();
            let q = moved.path().join("elsewhere.h5");
            std::fs::rename(&p, &q).unwrap();
            let h = hdf5::File::open(&q).unwrap();
            let pts = h.dataset("VTKHDF/body/Points").unwrap();
            assert_eq!(pts.shape(), vec![n, 3]);
            assert_eq!(pts.read_raw::<f64>().unwrap(), want, "write {k}");
            let virtual_ = pts.layout() == hdf5::plist::dataset_create::Layout::Virtual;
            assert_eq!(virtual_, k != 1, "write {k}");
            if virtual_ {
                assert_eq!(pts.storage_size(), 0);
            } else {
                assert_eq!(pts.storage_size() as usize, 24 * n);
            }
            let b = h.dataset("VTKHDF/boundary/Points").unwrap();
            assert_eq!(b.read_raw::<f64>().unwrap(), want);
            // The body's cells: the rows of /mesh/triangles, flat.
            let c = h.dataset("VTKHDF/body/Connectivity").unwrap();
            assert_eq!(c.read_raw::<i64>().unwrap(), [0, 1, 2, 0, 2, 3], "write {k}");
            assert_eq!(
                c.layout() == hdf5::plist::dataset_create::Layout::Virtual,
                k != 1,
                "write {k}"
            );
        }
    }

    #[test]
    fn a_series_fills_what_a_step_lacks_and_marks_the_next_losses() {
        let a = sample(false);
        let b = sample(true);
        let mut va = view_of(&a).unwrap().into_owned();
        let mut vb = view_of(&b).unwrap().into_owned();
        va.mark_lost_next(Some(&lost_pairs(&b)));
        let next: HashSet<(i64, i64)> = [(11, 12)].into();
        vb.mark_lost_next(Some(&next));
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.h5");
        State::default()
            .write_compressed_with(&p, |h| write_series(h, &[(0.0, va), (1.0, vb)], true, 1 << 16))
            .unwrap();
        let h = hdf5::File::open(&p).unwrap();
        let read = |n: &str| h.dataset(n).unwrap().read_raw::<f64>().unwrap();
        // mesh_area: 5 vertex cells of step a (NaN), then the 2 triangles.
        let area = read("VTKHDF/body/CellData/mesh_area");
        assert_eq!(area.len(), 7);
        assert!(area[..5].iter().all(|v| v.is_nan()) && area[5..] == [0.5, 0.5]);
        let lost_next = h
            .dataset("VTKHDF/boundary/CellData/lost_next")
            .unwrap()
            .read_raw::<i64>()
            .unwrap();
        // Step b's segments (10,11) (11,12) (12,13) (10,13), then its lost one.
        assert_eq!(lost_next, vec![0, 1, 0, 0, 0]);
        assert_eq!(read("VTKHDF/Steps/Values"), [0.0, 1.0]);
        assert_eq!(
            h.dataset("VTKHDF/FieldData/step").unwrap().read_raw::<i64>().unwrap(),
            [3, 3]
        );
        assert_eq!(
            h.dataset("VTKHDF/boundary/Steps/CellOffsets")
                .unwrap()
                .read_raw::<i64>()
                .unwrap(),
            [0, 0]
        );
        // n_cells + 1 offsets per step: 1 for the empty boundary of step a, 6 for b.
        let offsets = h.dataset("VTKHDF/boundary/Offsets").unwrap().read_raw::<i64>().unwrap();
        assert_eq!(offsets, [0, 0, 2, 4, 6, 8, 10]);
    }
}
