"""pfem state files open in pyvista (the /VTKHDF view, see src/state/vtkhdf.rs and
docs/state-layout.md) with the same points, cells and data that h5py reads
from the state's own datasets."""

import h5py
import numpy as np
import pytest
import pyvista as pv

VTK_VERTEX = 1
VTK_TRIANGLE = 5


def view(path):
    # pyvista picks its reader by extension; a state file ends in .h5. The view
    # is a MultiBlock (schema v3): the body block is the particles and mesh.
    return pv.read(str(path), force_ext=".vtkhdf")["body"]


def triangles_of(grid):
    """The grid's cells as a T x 3 array (every cell a triangle)."""
    assert set(np.unique(grid.celltypes)) == {VTK_TRIANGLE}
    return np.asarray(grid.cells_dict[VTK_TRIANGLE])


def test_init_state_is_a_point_cloud(states):
    g = view(states["init"])
    with h5py.File(states["init"], "r") as h:
        assert h.attrs["schema"] == "pfem-state"
        assert int(h.attrs["schema_version"]) == 5
        assert h.attrs["stage"] == "init"
        ids = h["particles/id"][...]
        x = h["particles/x"][...]
        F = h["particles/F"][...]
        X0 = h["particles/X0"][...]
        assert "mesh" not in h
    n = len(ids)
    assert n == 25
    assert g.n_points == n
    # Before meshing: one vertex cell per particle.
    assert g.n_cells == n
    assert set(np.unique(g.celltypes)) == {VTK_VERTEX}
    np.testing.assert_array_equal(g.points[:, :2], x)
    np.testing.assert_array_equal(g.points[:, 2], 0.0)
    np.testing.assert_array_equal(g.point_data["id"], ids)
    np.testing.assert_array_equal(g.point_data["X0"], X0)
    # F is N x 4 in the state (rows xx, xy, yx, yy), the same 4 components in the view.
    assert F.shape == (n, 4)
    np.testing.assert_array_equal(g.point_data["F"], F.reshape(n, 4))
    np.testing.assert_array_equal(F.reshape(n, 2, 2), np.broadcast_to(np.eye(2), (n, 2, 2)))
    assert len(g.cell_data.keys()) == 0


def test_mesh_state_has_the_triangles(states):
    g = view(states["mesh"])
    with h5py.File(states["mesh"], "r") as h:
        assert h.attrs["stage"] == "mesh"
        ids = h["particles/id"][...]
        x = h["particles/x"][...]
        tris = h["mesh/triangles"][...]
        area = h["mesh/area"][...]
        piece = h["mesh/piece"][...]
        assert int(h["mesh"].attrs["n_triangles"]) == len(tris)
    n, t = len(ids), len(tris)
    assert (n, t) == (25, 32)
    assert g.n_points == n
    assert g.n_cells == t
    np.testing.assert_array_equal(triangles_of(g), tris)
    np.testing.assert_array_equal(g.points[:, :2], x)
    np.testing.assert_array_equal(g.point_data["id"], ids)
    np.testing.assert_array_equal(g.cell_data["mesh_area"], area)
    np.testing.assert_array_equal(g.cell_data["mesh_piece"], piece)
    # Oracle: the signed area of each triangle from its vertices (> 0: counter-clockwise).
    a, b, c = x[tris[:, 0]], x[tris[:, 1]], x[tris[:, 2]]
    signed = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    assert np.all(signed > 0)
    np.testing.assert_allclose(area, signed, rtol=1e-12)
    # ... and pyvista's own cell areas agree.
    np.testing.assert_allclose(g.compute_cell_sizes()["Area"], area, rtol=1e-12)
    assert g.area == pytest.approx(16.0)


def test_solved_state_has_gauss_and_solution_data(states):
    g = view(states["project"])
    with h5py.File(states["project"], "r") as h:
        assert (h.attrs["stage"], int(h.attrs["step"])) == ("project", 1)
        x = h["particles/x"][...]
        X0 = h["particles/X0"][...]
        F = h["particles/F"][...]
        u = h["solution/u"][...]
        xi = h["solution/xi"][...]
        gF = h["gauss/F"][...].reshape(-1, 2, 2)
        eig = h["gauss/eig_C"][...]
        tris = h["mesh/triangles"][...]
    n, t = len(x), len(tris)
    assert g.n_points == n and g.n_cells == t
    # The view shows the deformed configuration.
    np.testing.assert_array_equal(g.points[:, :2], x)
    np.testing.assert_allclose(xi + u, x, rtol=0, atol=1e-12)
    assert np.abs(x - X0).max() > 0.1
    np.testing.assert_array_equal(g.point_data["F"], F.reshape(n, 4))
    np.testing.assert_array_equal(g.point_data["solution_u"], u)
    np.testing.assert_array_equal(g.cell_data["gauss_F"], gF.reshape(t, 4))
    np.testing.assert_array_equal(g.cell_data["gauss_eig_C"], eig)
    # Oracle: eig_C are the eigenvalues of C = F^T F, larger first.
    C = np.einsum("tki,tkj->tij", gF, gF)
    lam = np.linalg.eigvalsh(C)[:, ::-1]
    np.testing.assert_allclose(eig, lam, rtol=1e-10)
    # ... and F of a linear triangle maps its reference edges to its current ones.
    a, b, c = tris[0]
    dX = np.column_stack([X0[b] - X0[a], X0[c] - X0[a]])
    dx = np.column_stack([x[b] - x[a], x[c] - x[a]])
    np.testing.assert_allclose(gF[0], dx @ np.linalg.inv(dX), rtol=1e-9, atol=1e-12)


def test_every_stage_opens_with_the_right_cell_count(states):
    for stage, path in states.items():
        g = view(path)
        with h5py.File(path, "r") as h:
            n = h["particles/id"].shape[0]
            cells = h["mesh/triangles"].shape[0] if "mesh" in h else n
        assert (g.n_points, g.n_cells) == (n, cells), stage
