"""The VTKHDF view of a state file and the time series of an archive, read
with VTK's own reader (vtkHDFReader) and with pyvista, against h5py reads of
the state's own datasets (docs/state-layout.md, "/VTKHDF"; src/state/vtkhdf.rs).

A state's view is a MultiBlockDataSet of two UnstructuredGrid blocks: `body`
(triangles, or one vertex per particle before meshing) and `boundary` (line
cells: the segments of /boundary/segments, then those of /boundary/lost),
with the field data `step` and `load_factor`. Its arrays are HDF5 hard links
to the state's datasets wherever VTK reads them in the state's shape.
"""

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import pyvista as pv
import vtk
from vtkmodules.util.numpy_support import vtk_to_numpy

REPO = Path(__file__).resolve().parents[2]
VTK_VERTEX, VTK_LINE, VTK_TRIANGLE = 1, 3, 5

# Per-particle datasets and the name of their point array; per-triangle ones.
POINT_ARRAYS = {
    "particles/id": "id",
    "particles/X0": "X0",
    "particles/F": "F",
    "particles/u_prev": "u_prev",
    "particles/u_prev2": "u_prev2",
    "solution/xi": "solution_xi",
    "solution/u": "solution_u",
    "solution/reaction": "solution_reaction",
    "boundary/on_boundary": "boundary_on_boundary",
}
CELL_ARRAYS = ["gauss/F", "gauss/F_old", "gauss/eig_C", "gauss/eig_vec", "gauss/stress", "mesh/area", "mesh/piece"]


def read_vtk(path, time=None):
    """The data object VTK's reader makes of `path` (at `time`, for a series)."""
    r = vtk.vtkHDFReader()
    r.SetFileName(str(path))
    r.UpdateInformation()
    if time is None:
        r.Update()
    else:
        r.UpdateTimeStep(time)
    return r.GetOutputDataObject(0)


def blocks(mb):
    """{name: block} of a vtkMultiBlockDataSet."""
    assert mb.IsA("vtkMultiBlockDataSet"), mb.GetClassName()
    return {mb.GetMetaData(i).Get(vtk.vtkCompositeDataSet.NAME()): mb.GetBlock(i) for i in range(mb.GetNumberOfBlocks())}


def arrays(data):
    """{name: numpy array} of a vtkPointData / vtkCellData / vtkFieldData."""
    return {data.GetArrayName(i): vtk_to_numpy(data.GetArray(i)) for i in range(data.GetNumberOfArrays())}


def cells(grid):
    """(types, list of point-index tuples) of a vtkUnstructuredGrid."""
    types = [grid.GetCellType(i) for i in range(grid.GetNumberOfCells())]
    conn = []
    for i in range(grid.GetNumberOfCells()):
        ids = grid.GetCell(i).GetPointIds()
        conn.append(tuple(ids.GetId(j) for j in range(ids.GetNumberOfIds())))
    return types, conn


def rows(a):
    """A state dataset as VTK shows it: one row per point or cell."""
    a = np.asarray(a)
    return a.reshape(len(a), -1) if a.ndim > 2 else a


def expected_boundary(h, series):
    """The boundary block pfem should write for the open state `h`: line cells,
    segments then lost segments (ids mapped to rows), and their cell fields.
    Before detect: no cells, and no cell fields (in an archive, those of the
    other steps, with no rows)."""
    if "boundary" not in h:
        return [], {k: np.zeros(0) for k in ("kind", "stretch", "continuum_stretch", "lost")} if series else {}
    ids = h["particles/id"][...]
    row = {int(i): k for k, i in enumerate(ids)}
    seg = h["boundary/segments"][...].reshape(-1, 2)
    lost = h["boundary/lost"][...].reshape(-1, 2)
    conn = [tuple(map(int, s)) for s in seg] + [(row[int(a)], row[int(b)]) for a, b in lost]
    m, n_lost = len(seg), len(lost)
    fields = {
        "kind": np.concatenate([h["boundary/kind"][...], -np.ones(n_lost, dtype=np.int64)]),
        "stretch": np.concatenate([h["boundary/stretch"][...], h["boundary/lost_stretch"][...]]),
        "continuum_stretch": np.concatenate([h["boundary/continuum_stretch"][...], np.full(n_lost, np.nan)]),
        "lost": np.concatenate([np.zeros(m, dtype=np.uint8), np.ones(n_lost, dtype=np.uint8)]),
    }
    return conn, fields


def filler(a):
    """Whether `a` is the filler of an archive's step that lacks the array."""
    if a.dtype.kind == "f":
        return bool(np.isnan(a).all())
    return bool((a == (0 if a.dtype == np.uint8 else -1)).all())


def check_state_view(path, mb, series=False):
    """Blocks, cells, cell types, counts, array names and values of the view
    `mb` (a vtkMultiBlockDataSet) of the state file `path`. In an archive
    (`series`) the arrays of other steps are there too, filled."""
    b = blocks(mb)
    assert list(b) == ["body", "boundary"]
    body, bnd = b["body"], b["boundary"]
    with h5py.File(path, "r") as h:
        x = h["particles/x"][...]
        n = len(x)
        for grid in (body, bnd):
            assert grid.GetNumberOfPoints() == n
            pts = vtk_to_numpy(grid.GetPoints().GetData())
            np.testing.assert_array_equal(pts[:, :2], x)
            np.testing.assert_array_equal(pts[:, 2], 0.0)
        types, conn = cells(body)
        if "mesh" in h:
            tris = h["mesh/triangles"][...]
            assert types == [VTK_TRIANGLE] * len(tris)
            assert conn == [tuple(map(int, t)) for t in tris]
        else:
            assert types == [VTK_VERTEX] * n
            assert conn == [(k,) for k in range(n)]
        pd = arrays(body.GetPointData())
        want_pd = {p: name for p, name in POINT_ARRAYS.items() if p in h}
        extra = set(pd) - set(want_pd.values())
        assert set(want_pd.values()) <= set(pd) and (not extra or series), (sorted(pd), sorted(want_pd.values()))
        assert all(filler(pd[name]) for name in extra), extra
        for p, name in want_pd.items():
            np.testing.assert_array_equal(rows(pd[name]), rows(h[p][...]), err_msg=name)
        # The boundary block shows the body's point data too.
        assert set(arrays(bnd.GetPointData())) == set(pd)
        cd = arrays(body.GetCellData())
        want_cd = [p for p in CELL_ARRAYS if p in h] if "mesh" in h else []
        extra = set(cd) - {p.replace("/", "_") for p in want_cd}
        assert {p.replace("/", "_") for p in want_cd} <= set(cd) and (not extra or series), sorted(cd)
        assert all(filler(cd[name]) for name in extra), extra
        for p in want_cd:
            np.testing.assert_array_equal(rows(cd[p.replace("/", "_")]), rows(h[p][...]), err_msg=p)
        # Tensors: rows xx, xy, yx, yy, i.e. F[k] reshaped row-major to 2 x 2.
        if "gauss" in h:
            gF = h["gauss/F"][...]
            assert gF.shape == (len(gF), 4)
            np.testing.assert_array_equal(cd["gauss_F"].reshape(-1, 2, 2)[:, 0, 1], gF[:, 1])
        conn_b, fields = expected_boundary(h, series)
        types_b, got_b = cells(bnd)
        assert types_b == [VTK_LINE] * len(conn_b)
        assert got_b == conn_b
        cdb = arrays(bnd.GetCellData())
        assert set(cdb) == set(fields) | ({"lost_next"} if "lost_next" in cdb else set())
        for k, v in fields.items():
            np.testing.assert_array_equal(cdb[k], v, err_msg=k)
        return {"step": int(h.attrs["step"]), "stage": h.attrs["stage"], "n": n}


@pytest.mark.parametrize("stage", ["init", "detect", "mesh", "solve", "project"])
def test_the_view_of_every_stage_matches_the_state(states, stage):
    path = states[stage]
    with h5py.File(path, "r") as h:
        assert int(h.attrs["schema_version"]) == 5
        assert h["particles/F"].shape == (25, 4)
    info = check_state_view(path, read_vtk(path))
    fd = arrays(read_vtk(path).GetFieldData())
    # The small scene in 2 steps: step 1's positions are at load factor 1/2
    # after solve; detect and mesh still show step 0's (load factor 0).
    assert fd["step"].tolist() == [info["step"]]
    lf = {"init": 0.0, "detect": 0.0, "mesh": 0.0, "solve": 0.5, "project": 0.5}[stage]
    assert fd["load_factor"].tolist() == [lf]


def test_view_arrays_are_hard_links_to_the_state(states):
    with h5py.File(states["project"], "r") as h:
        v = h["VTKHDF/body"]
        pairs = [("PointData/F", "particles/F"), ("PointData/id", "particles/id"), ("PointData/solution_u", "solution/u"),
                 ("CellData/gauss_F", "gauss/F"), ("CellData/gauss_stress", "gauss/stress"), ("CellData/mesh_area", "mesh/area")]
        for view, state in pairs:
            a, b = v[view], h[state]
            # One object in the file: the same address, several links to it.
            assert h5py.h5o.get_info(a.id).addr == h5py.h5o.get_info(b.id).addr, view
            assert h5py.h5o.get_info(b.id).rc >= 2, state
        assert h5py.h5o.get_info(h["VTKHDF/boundary/Points"].id).addr == h5py.h5o.get_info(v["Points"].id).addr
        # What VTK needs in another shape is written: points with z, flat connectivity.
        assert v["Points"].shape == (25, 3) and v["Connectivity"].shape == (3 * h["mesh/triangles"].shape[0],)
        assert h["VTKHDF"].attrs["Type"] == b"MultiBlockDataSet"
        assert list(h["VTKHDF/Assembly"]) == ["body", "boundary"]


def test_pyvista_reads_a_state_as_a_multiblock(states):
    path = states["project"]
    # `.h5` sends pyvista.read to another reader: name the format, or use HDFReader.
    for mb in (pv.read(str(path), force_ext=".vtkhdf"), pv.HDFReader(str(path)).read()):
        assert isinstance(mb, pv.MultiBlock) and mb.keys() == ["body", "boundary"]
        body, bnd = mb["body"], mb["boundary"]
        with h5py.File(path, "r") as h:
            np.testing.assert_array_equal(body.cells_dict[VTK_TRIANGLE], h["mesh/triangles"][...])
            np.testing.assert_array_equal(body.cell_data["gauss_eig_C"], h["gauss/eig_C"][...])
            np.testing.assert_array_equal(body.point_data["F"], h["particles/F"][...])
            np.testing.assert_array_equal(bnd.cells_dict[VTK_LINE], h["boundary/segments"][...])
            np.testing.assert_array_equal(bnd.cell_data["stretch"], h["boundary/stretch"][...])
            assert mb.field_data["step"].tolist() == [int(h.attrs["step"])]


def test_archive_time_series_from_step_0_with_the_lost_segments(tmp_path, run_pfem):
    """Simple shear, reduced (spacing 1.0, 12 steps), until step 10: segments
    are lost at the detections of steps 9 and 10 (its summary.jsonl)."""
    run_pfem(tmp_path, "run", REPO / "pipelines/simple-shear/scene.toml", "-o", "run", "-q", "--until", "10",
             "--set", "particles.spacing=1.0", "--set", "steps.count=12")
    run_pfem(tmp_path, "archive", "run", "-o", "a.h5")
    lost = [json.loads(line)["lost"] for line in (tmp_path / "run/summary.jsonl").read_text().splitlines()]
    assert lost[8:] == [3, 3] and sum(lost[:8]) == 0, lost  # steps 9 and 10
    reader = pv.HDFReader(str(tmp_path / "a.h5")).reader
    reader.UpdateInformation()
    times = reader.GetOutputInformation(0).Get(vtk.vtkStreamingDemandDrivenPipeline.TIME_STEPS())
    assert reader.GetNumberOfSteps() == 11
    np.testing.assert_allclose(times, np.arange(11) / 12, rtol=0, atol=1e-15)  # load factors, step 0 included
    with h5py.File(tmp_path / "a.h5", "r") as a:
        assert "load factor" in a["VTKHDF/Steps"].attrs["time_values"]
        assert "load factor" in a["VTKHDF/body/Steps"].attrs["time_values"]
    files = [tmp_path / "run" / f"step-{k:04d}.h5" for k in range(11)]
    for k, f in enumerate(files):
        reader.UpdateTimeStep(k / 12)
        mb = reader.GetOutputDataObject(0)
        fd = arrays(mb.GetFieldData())
        assert fd["step"].tolist() == [k] and fd["load_factor"].tolist() == [pytest.approx(k / 12, abs=1e-15)]
        check_state_view(f, mb, series=True)
        bnd = blocks(mb)["boundary"]
        cd = arrays(bnd.GetCellData())
        if k == 0:
            assert bnd.GetNumberOfCells() == 0  # no detection yet
            continue
        # lost_next: this step's segments that the next detection loses.
        with h5py.File(f, "r") as h:
            ids = h["particles/id"][...]
            seg = ids[h["boundary/segments"][...]]
            m = len(seg)
        if k == 10:
            assert (cd["lost_next"] == -1).all()  # the last step: no next detection
            continue
        with h5py.File(files[k + 1], "r") as h:
            gone = {tuple(sorted(p)) for p in h["boundary/lost"][...].reshape(-1, 2).tolist()}
        want = [int(tuple(sorted(s)) in gone) for s in seg.tolist()]
        assert cd["lost_next"][:m].tolist() == want
        assert (cd["lost_next"][m:] == 0).all()
        assert sum(want) == lost[k], k  # every lost segment was on this boundary
    # pyvista: the same MultiBlock at a time step.
    reader.UpdateTimeStep(9 / 12)
    mb = pv.wrap(reader.GetOutputDataObject(0))
    assert isinstance(mb, pv.MultiBlock) and mb.field_data["step"].tolist() == [9]
    assert int(mb["boundary"].cell_data["lost"].sum()) == 3


def test_listing_a_state_by_links_finds_every_dataset(states):
    """A hard-linked dataset is one object: visititems names it once, by its
    /VTKHDF name (the first in name order); visititems_links (the recipe of
    docs/state-layout.md) lists every state dataset, as a walk of keys() does."""
    with h5py.File(states["project"], "r") as h:

        def walk(g, prefix=""):
            for k in g.keys():
                if isinstance(g[k], h5py.Group):
                    yield from walk(g[k], f"{prefix}{k}/")
                else:
                    yield prefix + k

        by_keys = {n for n in walk(h) if not n.startswith("VTKHDF")}
        by_links = []
        h.visititems_links(lambda name, link: by_links.append(name)
                           if not name.startswith("VTKHDF") and isinstance(h.get(name), h5py.Dataset) else None)
        by_objects = []
        h.visititems(lambda name, obj: by_objects.append(name)
                     if not name.startswith("VTKHDF") and isinstance(obj, h5py.Dataset) else None)
        assert set(by_links) == by_keys
        assert {"gauss/F", "particles/F", "mesh/area"} <= by_keys
        assert "gauss/F" not in by_objects  # seen as VTKHDF/body/CellData/gauss_F
        assert "boundary/segments" in by_objects  # not linked: seen under its own name
