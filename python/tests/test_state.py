"""Step reading on synthetic files: tensors of schema v1/v2 (n x 2 x 2) and
v3 (n x 4 rows xx, xy, yx, yy) read the same; empty tables get their columns;
the pyvista mesh holds the arrays it was built from."""

import h5py
import numpy as np
import pytest

import pfem

RNG = np.random.default_rng(20240515)
N, T = 5, 3
TRI = np.array([[0, 1, 2], [1, 3, 2], [2, 3, 4]])


def write_state(path, version, with_mesh=True):
    """A minimal state: 5 particles, 3 triangles; tensors stored as the
    schema version stores them. Returns the tensors as n x 2 x 2."""
    F_p = RNG.normal(size=(N, 2, 2))
    F_g = RNG.normal(size=(T, 2, 2))
    S_g = RNG.normal(size=(T, 2, 2))
    store = (lambda a: a) if version < 3 else (lambda a: a.reshape(len(a), 4))
    with h5py.File(path, "w") as f:
        f.attrs.update(schema="pfem-state", schema_version=version, stage="solve" if with_mesh else "init", step=3)
        f["particles/id"] = np.arange(10, 10 + N)
        f["particles/X0"] = RNG.normal(size=(N, 2))
        f["particles/x"] = RNG.normal(size=(N, 2))
        f["particles/F"] = store(F_p)
        f.create_group("scene")
        f["scene"].attrs["toml"] = "[alpha_shape]\nalpha = 1.3\n"
        f["sets/bc0"] = np.array([0, 1])
        if with_mesh:
            f["boundary/segments"] = np.array([[0, 1], [1, 3], [3, 4], [4, 2], [2, 0]])
            f["boundary/stretch"] = RNG.uniform(1, 2, 5)
            f["boundary/kind"] = np.zeros(5, np.int64)
            f["boundary/lost"] = np.zeros((0,), np.int64)  # an empty table stored as (0,)
            f["boundary"].attrs.update(alpha=1.2, r=0.6, h_min=0.5)
            f["mesh/triangles"] = TRI
            f["mesh/area"] = RNG.uniform(0.1, 1, T)
            f["mesh/free"] = np.zeros(0, np.int64)
            f["gauss/F"] = store(F_g)
            f["gauss/stress"] = store(S_g)
            f["gauss/eig_C"] = RNG.uniform(1, 3, (T, 2))
            f["solution/u"] = RNG.normal(size=(N, 2))
            f["solution/bc_reaction"] = RNG.normal(size=(1, 2))
    return {"/particles/F": F_p, "/gauss/F": F_g, "/gauss/stress": S_g}


@pytest.mark.parametrize("version", [1, 2, 3])
def test_tensors_read_as_n_by_2_by_2_in_every_schema_version(tmp_path, version):
    want = write_state(tmp_path / "s.h5", version)
    st = pfem.read_step(tmp_path / "s.h5")
    assert st.schema_version == version and st.number == 3
    for name, a in want.items():
        got = st.arrays[name]
        assert got.shape == a.shape
        np.testing.assert_array_equal(got, a)
        # F[k] @ dX maps a reference vector: the row-major component order survives either layout
        dX = np.array([1.0, 0.0])
        np.testing.assert_array_equal(got[0] @ dX, a[0][:, 0])


def test_as_tensor_takes_both_layouts_and_refuses_others():
    A = np.arange(12.0).reshape(3, 2, 2)
    np.testing.assert_array_equal(pfem.as_tensor(A.reshape(3, 4)), A)
    np.testing.assert_array_equal(pfem.as_tensor(A), A)
    # xy is the second entry of a row: A[k, 0, 1]
    assert pfem.as_tensor(np.array([[1.0, 2.0, 3.0, 4.0]]))[0, 0, 1] == 2.0
    assert pfem.as_tensor(np.zeros((0,))).shape == (0, 2, 2)
    with pytest.raises(pfem.PfemFileError, match="n x 2 x 2 or n x 4"):
        pfem.as_tensor(np.zeros((3, 3)))


@pytest.mark.parametrize("version", [2, 3])
def test_pyvista_mesh_and_boundary_lines_hold_the_arrays(tmp_path, version):
    pv = pytest.importorskip("pyvista")
    want = write_state(tmp_path / "s.h5", version)
    st = pfem.read_step(tmp_path / "s.h5")
    g = st.to_pyvista()
    assert isinstance(g, pv.UnstructuredGrid)
    assert (g.n_points, g.n_cells) == (N, T)
    assert set(g.celltypes) == {pv.CellType.TRIANGLE}
    np.testing.assert_array_equal(g.cells_dict[pv.CellType.TRIANGLE], TRI)
    np.testing.assert_array_equal(g.points[:, :2], st.x)
    assert not g.points[:, 2].any()
    # tensors flattened to xx, xy, yx, yy whatever the stored layout
    np.testing.assert_array_equal(g.cell_data["gauss/F"], want["/gauss/F"].reshape(T, 4))
    np.testing.assert_array_equal(g.point_data["particles/F"], want["/particles/F"].reshape(N, 4))
    np.testing.assert_array_equal(g.cell_data["gauss/eig_C"], st.eig_C)
    np.testing.assert_array_equal(g.point_data["solution/u"], st.arrays["/solution/u"])
    np.testing.assert_array_equal(g.point_data["particles/id"], st.ids)
    assert "particles/x" not in g.point_data and "solution/bc_reaction" not in g.point_data
    assert "mesh/triangles" not in g.cell_data
    b = st.boundary_lines()
    assert b.n_lines == 5
    np.testing.assert_array_equal(b.lines.reshape(-1, 3)[:, 1:], st.segments)
    np.testing.assert_array_equal(b.cell_data["stretch"], st.arrays["/boundary/stretch"])


def test_a_state_before_meshing_is_one_vertex_per_particle(tmp_path):
    pv = pytest.importorskip("pyvista")
    write_state(tmp_path / "s.h5", 2, with_mesh=False)
    st = pfem.read_step(tmp_path / "s.h5")
    g = st.to_pyvista()
    assert g.n_cells == N and set(g.celltypes) == {pv.CellType.VERTEX}
    assert st.boundary_lines().n_lines == 0
    assert st.triangles.shape == (0, 3) and st.segments.shape == (0, 2) and st.polygon is None
    # no /boundary: the scene's alpha
    assert st.alpha == 1.3 and st.r is None


def test_empty_tables_get_their_columns_and_ids_map_to_rows(tmp_path):
    write_state(tmp_path / "s.h5", 2)
    st = pfem.read_step(tmp_path / "s.h5")
    assert st.arrays["/boundary/lost"].shape == (0, 2)
    assert st.alpha == 1.2 and st.r == 0.6 and st.h_min == 0.5
    np.testing.assert_array_equal(st.rows_of([[14, 10]]), [[4, 0]])
    with pytest.raises(KeyError, match="no particle with id 99"):
        st.rows_of([99])
    assert "/gauss/F" in st.arrays and "/contact/gap" not in st.arrays
    with pytest.raises(KeyError, match="no dataset /contact/gap"):
        st.arrays["/contact/gap"]
    assert set(st.sets) == {"bc0"}


def test_not_a_state_is_named(tmp_path):
    with h5py.File(tmp_path / "x.h5", "w") as f:
        f.attrs["schema"] = "something-else"
    with pytest.raises(pfem.PfemFileError, match=r"x.h5: not a pfem state \(root attribute schema = 'something-else'\)"):
        pfem.read_step(tmp_path / "x.h5")
    with pytest.raises(pfem.PfemFileError, match="x.h5: not a pfem archive"):
        pfem.open(tmp_path / "x.h5")
    (tmp_path / "t.txt").write_text("hello")
    with pytest.raises(pfem.PfemFileError, match="t.txt: not a readable HDF5 file"):
        pfem.open(tmp_path / "t.txt")
    with pytest.raises(pfem.PfemFileError, match="nowhere: no such file or folder"):
        pfem.open(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(pfem.PfemFileError, match="empty: not a run folder"):
        pfem.open(tmp_path / "empty")
