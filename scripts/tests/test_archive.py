"""The archive of a run: a VTKHDF time series that pyvista/VTK open with the
right number of steps and a changing mesh, and a store from which any step is
extracted bit for bit and resumed from."""

import shutil

import h5py
import numpy as np
import pyvista as pv


def test_archive_is_a_time_series_with_every_load_step(tmp_path, run_pfem, small_scene):
    run_pfem(tmp_path, "run", small_scene, "-o", "run", "-q")  # 4 load steps
    run_pfem(tmp_path, "archive", "run", "-o", "history.h5")
    reader = pv.HDFReader(str(tmp_path / "history.h5")).reader  # VTK's vtkHDFReader
    reader.UpdateInformation()
    assert reader.GetNumberOfSteps() == 5  # steps 0..4 (step 0: the particles, no mesh)
    for k in range(1, 5):
        reader.UpdateTimeStep(k / 4)
        mesh = pv.wrap(reader.GetOutputDataObject(0))["body"]
        with h5py.File(tmp_path / "run" / f"step-{k:04d}.h5") as f:
            assert mesh.n_points == f["particles/id"].shape[0]
            assert mesh.n_cells == f["mesh/triangles"].shape[0]
            np.testing.assert_array_equal(mesh.points[:, :2], f["particles/x"][:])
            np.testing.assert_array_equal(mesh.cell_data["gauss_eig_C"], f["gauss/eig_C"][:])


def test_extracted_step_resumes_to_the_uninterrupted_result(tmp_path, run_pfem, small_scene):
    run_pfem(tmp_path, "run", small_scene, "-o", "run", "-q")  # 4 load steps
    run_pfem(tmp_path, "archive", "run", "-o", "history.h5")
    # every archived step comes back identical to its step file
    for k in range(0, 5):
        run_pfem(tmp_path, "extract", "history.h5", "--step", k, "-o", f"x{k}.h5")
        run_pfem(tmp_path, "diff", f"x{k}.h5", f"run/step-{k:04d}.h5")
    # a run folder holding steps 0..2 extracted from the archive resumes to the same end
    (tmp_path / "again").mkdir()
    for k in range(0, 3):
        shutil.copy(tmp_path / f"x{k}.h5", tmp_path / "again" / f"step-{k:04d}.h5")
    run_pfem(tmp_path, "resume", "again", "-q")
    run_pfem(tmp_path, "diff", "again/step-0004.h5", "run/step-0004.h5")
    with h5py.File(tmp_path / "again/step-0004.h5") as a, h5py.File(tmp_path / "run/step-0004.h5") as b:
        assert a["provenance"].attrs["data_hash"] == b["provenance"].attrs["data_hash"]
