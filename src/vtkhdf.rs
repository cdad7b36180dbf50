//! The VTKHDF view inside every state file, so ParaView and pyvista open a
//! pfem file without conversion (VTK's `vtkHDFReader`, file format 2.x,
//! `UnstructuredGrid`).
//!
//! The group `/VTKHDF` is derived from the state on every write and excluded
//! from the content hash:
//! - points: `/particles/x` (z = 0);
//! - cells: the triangles of `/mesh/triangles` when the state has a mesh,
//!   otherwise one `VTK_VERTEX` per particle (particles as points);
//! - point data: every array under `/particles` and `/solution` with one row
//!   per particle (trailing dimensions flattened into components);
//! - cell data (mesh only): every array under `/gauss` and `/mesh` with one
//!   row per triangle.
//!
//! pyvista picks its reader from the file extension and `.h5` is not VTKHDF's,
//! so open a state with `pyvista.read(path, force_ext=".vtkhdf")` or
//! `pyvista.get_reader(path)` after renaming; ParaView: *File > Open*, choose
//! "VTKHDF Reader".

use hdf5::types::FixedAscii;
use ndarray::{ArrayD, IxDyn};

use crate::state::{write_data, Data, State};

const VTK_VERTEX: u8 = 1;
const VTK_TRIANGLE: u8 = 5;

fn flatten_rows(d: &Data, rows: usize) -> Option<Data> {
    let shape = d.shape();
    if shape.is_empty() || shape[0] != rows {
        return None;
    }
    let comps: usize = shape[1..].iter().product();
    let new_shape: Vec<usize> = if comps == 1 { vec![rows] } else { vec![rows, comps] };
    Some(match d {
        Data::F64(a) => Data::F64(ArrayD::from_shape_vec(IxDyn(&new_shape), a.iter().copied().collect()).ok()?),
        Data::I64(a) => Data::I64(ArrayD::from_shape_vec(IxDyn(&new_shape), a.iter().copied().collect()).ok()?),
        Data::U8(a) => Data::U8(ArrayD::from_shape_vec(IxDyn(&new_shape), a.iter().copied().collect()).ok()?),
    })
}

fn i64_1d(v: Vec<i64>) -> Data {
    let n = v.len();
    Data::I64(ArrayD::from_shape_vec(IxDyn(&[n]), v).unwrap())
}

/// Write `/VTKHDF` for `st` into the open file `h`.
pub fn write_view(h: &hdf5::File, st: &State) -> hdf5::Result<()> {
    let Ok(x) = st.points("/particles/x") else {
        return Ok(()); // nothing to show (e.g. a hand-made partial state)
    };
    let n = x.len();
    let g = h.create_group("VTKHDF")?;
    g.new_attr_builder().with_data(&[2i64, 0]).create("Version")?;
    let ty = FixedAscii::<16>::from_ascii(b"UnstructuredGrid").map_err(|e| hdf5::Error::from(e.to_string()))?;
    g.new_attr::<FixedAscii<16>>().shape(()).create("Type")?.write_scalar(&ty)?;

    let pts: Vec<f64> = x.iter().flat_map(|p| [p[0], p[1], 0.0]).collect();
    write_data(&g, "Points", &Data::F64(ArrayD::from_shape_vec(IxDyn(&[n, 3]), pts).unwrap()))?;

    let tris = st.index_rows::<3>("/mesh/triangles", n).ok();
    let (conn, offsets, types, ncells) = match &tris {
        Some(t) => {
            let conn: Vec<i64> = t.iter().flat_map(|r| r.iter().map(|&v| v as i64)).collect();
            let offs: Vec<i64> = (0..=t.len() as i64).map(|i| 3 * i).collect();
            (conn, offs, vec![VTK_TRIANGLE; t.len()], t.len())
        }
        None => ((0..n as i64).collect(), (0..=n as i64).collect(), vec![VTK_VERTEX; n], n),
    };
    let nconn = conn.len();
    write_data(&g, "NumberOfPoints", &i64_1d(vec![n as i64]))?;
    write_data(&g, "NumberOfCells", &i64_1d(vec![ncells as i64]))?;
    write_data(&g, "NumberOfConnectivityIds", &i64_1d(vec![nconn as i64]))?;
    write_data(&g, "Connectivity", &i64_1d(conn))?;
    write_data(&g, "Offsets", &i64_1d(offsets))?;
    write_data(&g, "Types", &Data::U8(ArrayD::from_shape_vec(IxDyn(&[ncells]), types).unwrap()))?;

    let pd = g.create_group("PointData")?;
    for (path, d) in &st.data {
        if !(path.starts_with("/particles/") || path.starts_with("/solution/")) || path == "/particles/x" {
            continue;
        }
        if let Some(f) = flatten_rows(d, n) {
            write_data(&pd, &path[1..].replace('/', "_").replace("particles_", ""), &f)?;
        }
    }
    let cd = g.create_group("CellData")?;
    if let Some(t) = &tris {
        for (path, d) in &st.data {
            if !(path.starts_with("/gauss/") || path.starts_with("/mesh/")) || path == "/mesh/triangles" {
                continue;
            }
            if let Some(f) = flatten_rows(d, t.len()) {
                write_data(&cd, &path[1..].replace('/', "_"), &f)?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Mat2;

    #[test]
    fn view_has_points_cells_and_data() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.h5");
        let mut s = State::new();
        let x = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [5.0, 5.0]];
        s.set_points("/particles/x", &x);
        s.set_i64("/particles/id", &[0, 1, 2, 3, 4]);
        s.set_tensors("/particles/F", &[Mat2::identity(); 5]);
        s.write(&p).unwrap();
        let h = hdf5::File::open(&p).unwrap();
        let types = h.dataset("VTKHDF/Types").unwrap().read_raw::<u8>().unwrap();
        assert_eq!(types, vec![VTK_VERTEX; 5]);
        s.set_index_rows("/mesh/triangles", &[[0u32, 1, 2], [0, 2, 3]]);
        s.set_f64("/mesh/area", &[0.5, 0.5]);
        s.write(&p).unwrap();
        let h = hdf5::File::open(&p).unwrap();
        assert_eq!(h.dataset("VTKHDF/Types").unwrap().read_raw::<u8>().unwrap(), vec![VTK_TRIANGLE; 2]);
        assert_eq!(h.dataset("VTKHDF/Offsets").unwrap().read_raw::<i64>().unwrap(), vec![0, 3, 6]);
        assert_eq!(h.dataset("VTKHDF/CellData/mesh_area").unwrap().read_raw::<f64>().unwrap(), vec![0.5, 0.5]);
        assert_eq!(h.dataset("VTKHDF/PointData/F").unwrap().shape(), vec![5, 4]);
        if let Ok(keep) = std::env::var("PFEM_KEEP_VIEW") {
            std::fs::copy(&p, keep).unwrap();
        }
    }
}
