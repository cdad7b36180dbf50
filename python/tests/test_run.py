"""Run folders and archives of a real run (the small scene, debug binary):
the same steps and arrays from both, the pyvista mesh against h5py, the stop
marker, and the separation record of pfem itself."""

import json
import shutil
import subprocess

import h5py
import numpy as np
import pytest

import pfem


def test_folder_and_archive_hold_the_same_steps_and_arrays(small_run):
    folder, archive = small_run
    run, arc = pfem.open(folder), pfem.open(archive)
    assert isinstance(run, pfem.RunFolder) and isinstance(arc, pfem.Archive)
    assert run.steps == arc.steps == [0, 1, 2, 3, 4]
    for k in run.steps:
        a, b = run.step(k), arc.step(k)
        assert a.number == b.number == k
        assert list(a.arrays) == list(b.arrays)
        for name in a.arrays:
            np.testing.assert_array_equal(a.arrays[name], b.arrays[name], err_msg=f"step {k} {name}")
        assert a.scene == b.scene
        assert a.attrs("/provenance")["data_hash"] == b.attrs("/provenance")["data_hash"]
    with pytest.raises(KeyError, match="no step 7 \\(it holds 0..4\\)"):
        arc.step(7)


def test_step_arrays_are_the_files_datasets(small_run):
    folder, _ = small_run
    st = pfem.open(folder).step(3)
    with h5py.File(folder / "step-0003.h5") as f:
        for name in ("/particles/x", "/particles/F", "/gauss/F", "/gauss/eig_C", "/mesh/triangles", "/boundary/segments"):
            raw = f[name][()]
            # tensors are rows of 4 in the file (schema v3: xx, xy, yx, yy), 2 x 2 from the package
            want = raw.reshape(-1, 2, 2) if name.endswith("/F") else raw
            assert name.endswith("/F") == (raw.ndim == 2 and raw.shape[1] == 4 and "F" in name), name
            np.testing.assert_array_equal(st.arrays[name], want)
        assert st.alpha == f["boundary"].attrs["alpha"]
    assert st.arrays["/gauss/F"].shape[1:] == (2, 2)


def test_pyvista_mesh_of_a_real_step(small_run):
    pv = pytest.importorskip("pyvista")
    folder, archive = small_run
    for src in (folder, archive):
        st = pfem.open(src).step(4)
        g = st.to_pyvista()
        np.testing.assert_array_equal(g.cells_dict[pv.CellType.TRIANGLE], st.triangles)
        np.testing.assert_array_equal(g.cell_data["gauss/eig_C"], st.eig_C)
        np.testing.assert_array_equal(g.point_data["solution/u"], st.arrays["/solution/u"])
        # the grid's triangle areas are the shoelace areas at /particles/x (counter-clockwise, positive)
        p = st.x[st.triangles]
        e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        area = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        assert (area > 0).all()
        np.testing.assert_allclose(g.compute_cell_sizes()["Area"], area, rtol=1e-12)
        b = st.boundary_lines()
        np.testing.assert_array_equal(b.lines.reshape(-1, 3)[:, 1:], st.segments)
        # the boundary closes: every particle on it starts one segment and ends one
        s = st.segments
        assert sorted(s[:, 0]) == sorted(s[:, 1])


def test_stop_detection_counts_only_when_stopped_json_names_the_next_step(small_run, tmp_path):
    folder, _ = small_run
    d = tmp_path / "run"
    shutil.copytree(folder, d)
    for k in (4,):
        (d / f"step-{k:04d}.h5").unlink()  # the run ends at step 3; the kept detect of step 4 is there
    run = pfem.open(d)
    assert run.stopped is None and run.stop_detection() is None
    (d / "stopped.json").write_text(json.dumps({"reason": "came_apart", "step": 4, "message": "m"}))
    st = pfem.open(d).stop_detection()
    assert st is not None and st.number == 4 and st.stage == "detect"
    (d / "stopped.json").write_text(json.dumps({"reason": "came_apart", "step": 6, "message": "m"}))
    assert pfem.open(d).stop_detection() is None


def test_separation_is_pfems_record_for_folder_and_archive(small_run, pfem_bin):
    folder, archive = small_run
    want = json.loads(subprocess.run([str(pfem_bin), "separation", str(folder), "--json"], capture_output=True,
                                     text=True, check=True).stdout)
    assert pfem.open(folder).separation() == want
    assert pfem.open(archive).separation()["steps"] == want["steps"]
    ev = pfem.open(folder).separation_events()
    assert len(ev) == sum(len(s["lost"]) + len(s["gained"]) for s in want["steps"])


def test_archive_extract_is_the_step_file(small_run, tmp_path, pfem_bin):
    folder, archive = small_run
    out = pfem.open(archive).extract(2, tmp_path / "s2.h5")
    a, b = pfem.read_step(out), pfem.open(folder).step(2)
    for name in b.arrays:
        np.testing.assert_array_equal(a.arrays[name], b.arrays[name])


def test_listing_finds_datasets_the_view_links(small_run):
    """Schema v3's view holds hard links to the state's datasets (one object,
    two names): the listing goes by links, so /gauss/F and /particles/F are
    there under their own names, and nothing under /VTKHDF is."""
    folder, _ = small_run
    st = pfem.open(folder).step(2)
    names = list(st.arrays)
    for n in ("/gauss/F", "/particles/F", "/mesh/area", "/particles/x", "/boundary/segments"):
        assert n in names and n in st.arrays, n
    assert not any(n.startswith("/VTKHDF") for n in names)
    assert st.arrays["/gauss/F"].shape[1:] == (2, 2)
