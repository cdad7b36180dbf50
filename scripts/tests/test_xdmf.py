"""The XDMF sidecar (`pfem xdmf`, src/state/xdmf.rs) read with VTK's
vtkXdmfReader (the Xdmf2 reader of the pip VTK, the one behind ParaView's
legacy "XDMF Reader"): of a step file, of a run folder (`RUN/run.xdmf`,
written by `pfem run`) and of an archive (`ARCHIVE.xdmf`, written by
`pfem archive`). Points, cells, cell types and every array against h5py;
the time values against the load factors step / steps.count."""

import h5py
import numpy as np
import pytest
import vtk
from conftest import REPO, SMALL_SCENE
from vtk.util.numpy_support import vtk_to_numpy

STEPS = 4  # steps.count of the small scene


def read(path, t=None):
    r = vtk.vtkXdmfReader()
    r.SetFileName(str(path))
    r.UpdateInformation()
    info = r.GetOutputInformation(0)
    key = vtk.vtkStreamingDemandDrivenPipeline.TIME_STEPS()
    times = list(info.Get(key)) if info.Has(key) else []
    if t is not None:
        r.UpdateTimeStep(t)
    else:
        r.Update()
    out = r.GetOutputDataObject(0)
    blocks = {}
    for i in range(out.GetNumberOfBlocks()):
        # In a temporal collection VTK names the grids body[k], boundary[k], ... (k: the step's index).
        name = out.GetMetaData(i).Get(vtk.vtkCompositeDataSet.NAME())
        blocks[name.split("[")[0]] = out.GetBlock(i)
    return times, blocks


def arrays(fd):
    return {fd.GetArray(i).GetName(): vtk_to_numpy(fd.GetArray(i)) for i in range(fd.GetNumberOfArrays())}


def check_step(blocks, g):
    """The blocks of one step against the state's group g (h5py)."""
    x = g["particles/x"][...]
    n = len(x)
    body = blocks["body"]
    pts = vtk_to_numpy(body.GetPoints().GetData())
    np.testing.assert_array_equal(pts[:, :2], x)
    np.testing.assert_array_equal(pts[:, 2], 0.0)
    pd = arrays(body.GetPointData())
    np.testing.assert_array_equal(pd["id"], g["particles/id"][...])
    np.testing.assert_array_equal(pd["X0"][:, :2], g["particles/X0"][...])
    F = g["particles/F"][...].reshape(n, 4)
    for c, s in enumerate(["xx", "xy", "yx", "yy"]):
        np.testing.assert_array_equal(pd[f"F_{s}"], F[:, c])
    fd = arrays(body.GetFieldData())
    assert fd["step"][0] == g.attrs["step"]
    if "mesh" in g:
        tri = g["mesh/triangles"][...]
        assert body.GetNumberOfCells() == len(tri)
        assert {body.GetCellType(i) for i in range(body.GetNumberOfCells())} == {vtk.VTK_TRIANGLE}
        conn = vtk_to_numpy(body.GetCells().GetConnectivityArray()).reshape(-1, 3)
        np.testing.assert_array_equal(conn, tri)
        cd = arrays(body.GetCellData())
        np.testing.assert_array_equal(cd["mesh_area"], g["mesh/area"][...])
        np.testing.assert_array_equal(cd["gauss_eig_C"][:, :2], g["gauss/eig_C"][...])
        np.testing.assert_array_equal(pd["solution_u"][:, :2], g["solution/u"][...])
        for c, s in enumerate(["xx", "xy", "yx", "yy"]):
            np.testing.assert_array_equal(cd[f"gauss_F_{s}"], g["gauss/F"][...].reshape(-1, 4)[:, c])
    else:
        assert body.GetNumberOfCells() == n  # one vertex cell per particle
    if "boundary" in g and len(g["boundary/segments"]):
        b = blocks["boundary"]
        seg = g["boundary/segments"][...]
        assert b.GetNumberOfCells() == len(seg)
        assert {b.GetCellType(i) for i in range(b.GetNumberOfCells())} == {vtk.VTK_POLY_LINE}
        conn = vtk_to_numpy(b.GetCells().GetConnectivityArray()).reshape(-1, 2)
        np.testing.assert_array_equal(conn, seg)
        cd = arrays(b.GetCellData())
        for k in ["kind", "stretch", "continuum_stretch"]:
            np.testing.assert_array_equal(cd[k], g[f"boundary/{k}"][...])
    lost = g.get("boundary/lost")
    if lost is not None and lost.shape[0]:
        ids = g["particles/id"][...]
        row = {int(i): k for k, i in enumerate(ids)}
        want = np.array([[row[int(a)], row[int(b)]] for a, b in lost[...]])
        lb = blocks["lost"]
        np.testing.assert_array_equal(vtk_to_numpy(lb.GetCells().GetConnectivityArray()).reshape(-1, 2), want)
        np.testing.assert_array_equal(arrays(lb.GetCellData())["stretch"], g["boundary/lost_stretch"][...])
    else:
        assert "lost" not in blocks


@pytest.fixture(scope="module")
def run(tmp_path_factory, run_pfem):
    d = tmp_path_factory.mktemp("xdmf")
    run_pfem(d, "run", SMALL_SCENE, "-o", "run", "-q")
    run_pfem(d, "archive", "run", "-o", "a.h5")
    return d


def test_step_file(run, run_pfem):
    for k in range(STEPS + 1):
        f = run / "run" / f"step-{k:04d}.h5"
        run_pfem(run, "xdmf", f)
        times, blocks = read(f.with_name(f.name + ".xdmf"))
        with h5py.File(f) as h:
            check_step(blocks, h)
            assert times == [] or times == [k / STEPS]


def test_run_folder_is_a_time_series_of_load_factors(run):
    times, _ = read(run / "run" / "run.xdmf")
    assert times == [k / STEPS for k in range(STEPS + 1)]
    for k, t in enumerate(times):
        _, blocks = read(run / "run" / "run.xdmf", t)
        with h5py.File(run / "run" / f"step-{k:04d}.h5") as h:
            check_step(blocks, h)


def test_archive_is_the_same_series(run):
    times, _ = read(run / "a.h5.xdmf")
    assert times == [k / STEPS for k in range(STEPS + 1)]
    with h5py.File(run / "a.h5") as h:
        for k, t in enumerate(times):
            _, blocks = read(run / "a.h5.xdmf", t)
            check_step(blocks, h[f"steps/{k:04d}"])


def test_a_moved_run_folder_still_opens(run, tmp_path):
    import shutil
    dst = tmp_path / "moved"
    shutil.copytree(run / "run", dst)
    times, blocks = read(dst / "run.xdmf", 1.0)
    with h5py.File(dst / f"step-{STEPS:04d}.h5") as h:
        check_step(blocks, h)


def test_a_detection_that_lost_segments_has_a_lost_grid(tmp_path, run_pfem):
    """Pulled 3 mm with alpha 0.75 the block comes apart at step 3; with
    --keep-stages that detection is kept and holds the lost segments."""
    text = SMALL_SCENE.read_text()
    (tmp_path / "s.toml").write_text(text.replace("uy = 0.8", "uy = 3.0").replace("alpha = 1.0", "alpha = 0.75"))
    run_pfem(tmp_path, "run", "s.toml", "-o", "run", "-q", "--keep-stages")
    det = tmp_path / "run" / "stages" / "step-0003-detect.h5"
    run_pfem(tmp_path, "xdmf", det)
    _, blocks = read(det.with_name(det.name + ".xdmf"))
    with h5py.File(det) as h:
        assert h["boundary/lost"].shape[0] > 0
        check_step(blocks, h)
    assert blocks["lost"].GetNumberOfCells() > 0


def test_v2_tensors_stored_n_x_2_x_2_read_as_components(tmp_path, run_pfem):
    """tests/fixtures/v2-run holds schema-v2 steps (tensors n x 2 x 2): the
    sidecar, written elsewhere, slices them by three-index hyperslabs."""
    src = REPO / "tests/fixtures/v2-run"
    run_pfem(tmp_path, "xdmf", src, "-o", tmp_path / "v2.xdmf")
    times, _ = read(tmp_path / "v2.xdmf")
    for k, t in enumerate(times):
        _, blocks = read(tmp_path / "v2.xdmf", t)
        with h5py.File(src / f"step-{k:04d}.h5") as h:
            check_step(blocks, h)
