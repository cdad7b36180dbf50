"""The metal (J2 plasticity, F-bar) scenes of the rigid-tool pipelines
(pipelines/vertical-cutting/metal.toml, pipelines/turning/metal.toml, README
sections "Metal (J2)") in a few steps of their reduced size (`make metal
SMALL=1`'s path per step, fewer steps): the runs finish; every step file
holds the J2 history (/gauss/eps_p, /gauss/be, /particles/eps_p,
/particles/log_be) with eps_p >= 0 and b_e a stretch (positive definite,
b_e33 > 0); the body yields, and only near the tool (vertical cutting: no
plastic triangle more than one spacing inside the clamp, where nothing
deforms; turning: every plastic triangle within 3 spacings of the tool);
the force on the tool resists its motion (vertical cutting: the blade, moved
down, is pushed up; turning: the wedge, fed inwards, is pushed outwards
along the shaft's radius at its tip); the first separation is at the tool,
by stretch; scripts/plot_plastic_strain.py draws the steps and refuses a
run without J2.

The binary is the `pfem_bin` fixture (conftest.py).
"""
import subprocess
import sys

import h5py
import numpy as np
import pytest

import pfemio
from test_tool_pipelines import dist_to_polygon

from conftest import REPO

PIPE = REPO / "pipelines"

# (pipeline, overrides): SMALL=1's spacing and per-step path (metal.mk), 3 steps.
RUNS = {
    "vertical-cutting": ["--set", "particles.spacing=0.5", "--set", "steps.count=3",
                         "--set", "tool.translate=[0.0,-1.2]"],
    "turning": ["--set", "steps.count=4", "--set", "tool.rotate_deg=-4.0",
                "--set", "tool.translate=[0.0,-0.1]"],
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory, run_pfem):
    base = tmp_path_factory.mktemp("metalruns")
    out = {}
    for ex, sets in RUNS.items():
        out[ex] = base / ex
        run_pfem(base, "run", PIPE / ex / "metal.toml", "-o", out[ex], "-q", "--json", *sets)
    return out


def steps(run):
    """[(k, dict of the arrays and attributes used)] of the run's step files after 0."""
    res = []
    for k, path in sorted(pfemio.step_files(run).items()):
        if k == 0:
            continue
        with h5py.File(path, "r") as f:
            d = {n: f[n][()] for n in ["gauss/eps_p", "gauss/be", "particles/eps_p", "particles/log_be",
                                      "particles/x", "particles/X0", "mesh/triangles", "contact/polygon"]}
            d["force"] = np.array([f["contact"].attrs["force_x"], f["contact"].attrs["force_y"]])
            d["h_min"] = float(f["particles"].attrs["h_min_reference"])
        res.append((k, d))
    return res


@pytest.mark.parametrize("ex", list(RUNS))
def test_metal_run_completes_with_the_j2_history_in_every_step(runs, ex):
    n = int(next(a.split("=")[1] for a in RUNS[ex] if a.startswith("steps.count")))
    assert sorted(pfemio.step_files(runs[ex])) == list(range(n + 1))
    for k, d in steps(runs[ex]):
        nt, npart = len(d["mesh/triangles"]), len(d["particles/x"])
        e, be = d["gauss/eps_p"], d["gauss/be"]
        assert e.shape == (nt,) and be.shape == (nt, 4), k
        assert d["particles/eps_p"].shape == (npart,) and d["particles/log_be"].shape == (npart, 4), k
        assert np.all(np.isfinite(e)) and np.all(e >= 0.0), k
        assert np.all(d["particles/eps_p"] >= 0.0), k
        # b_e (xx, xy, yy, zz): in-plane block positive definite, b_e33 > 0.
        assert np.all(be[:, 0] > 0) and np.all(be[:, 0] * be[:, 2] - be[:, 1] ** 2 > 0) and np.all(be[:, 3] > 0), k
    k, d = steps(runs[ex])[-1]
    assert d["gauss/eps_p"].max() > 0.0, f"{ex}: no plastic flow by step {k}"


def test_vertical_cutting_plastic_only_outside_the_clamp(runs):
    # The clamp holds x <= 11 in both dofs: triangles there do not deform.
    # A triangle made new at the clamp's edge gets the history interpolated
    # from its particles (docs/method.md §12.5), so allow one spacing.
    for k, d in steps(runs["vertical-cutting"]):
        tri, e = d["mesh/triangles"], d["gauss/eps_p"]
        c0 = d["particles/X0"][tri].mean(axis=1)
        plastic = e > 0
        assert np.all(c0[plastic, 0] > 11.0 - d["h_min"]), f"step {k}: {c0[plastic, 0].min()}"
        # and the blade, moved down, is pushed up by the workpiece
        assert d["force"][1] > 0.0, f"step {k}: {d['force']}"
    # Plastic flow starts at the blade: at step 1 every plastic triangle within 3 spacings of it.
    k, d = steps(runs["vertical-cutting"])[0]
    x, tri, e = d["particles/x"], d["mesh/triangles"], d["gauss/eps_p"]
    c = x[tri].mean(axis=1)
    assert (e > 0).any()
    assert max(dist_to_polygon(p, d["contact/polygon"]) for p in c[e > 0]) < 3.0 * d["h_min"]


def test_turning_plastic_only_at_the_tool(runs):
    touched = False
    for k, d in steps(runs["turning"]):
        x, tri, e = d["particles/x"], d["mesh/triangles"], d["gauss/eps_p"]
        c = x[tri].mean(axis=1)
        plastic = e > 0
        if plastic.any():
            assert max(dist_to_polygon(p, d["contact/polygon"]) for p in c[plastic]) < 3.0 * d["h_min"], k
        if np.any(d["force"] != 0.0):
            touched = True
            P = d["contact/polygon"]
            tip = P[np.argmin([np.min(np.hypot(*(x - p).T)) for p in P])]
            assert np.dot(d["force"], tip / np.hypot(*tip)) > 0.0, f"step {k}: {d['force']}"
    assert touched


def test_vertical_cutting_first_separation_at_the_blade_by_stretch(runs):
    sep = pfemio.separation(runs["vertical-cutting"])
    f = sep["first_separation"]
    assert f, "no boundary segment lost"
    assert f["cause"] == "stretched"
    st = pfemio.read_state(pfemio.step_files(runs["vertical-cutting"])[f["step"] - 1])
    rows = pfemio.row_of(st["id"])
    mid = 0.5 * (st["x"][rows[f["ids"][0]]] + st["x"][rows[f["ids"][1]]])
    assert dist_to_polygon(mid, st["polygon"]) < 2.0 * st["h_min"]


def test_plot_plastic_strain_draws_the_steps_and_refuses_a_run_without_j2(runs, tmp_path, run_pfem, small_scene):
    script = REPO / "scripts" / "plot_plastic_strain.py"
    out = tmp_path / "e.png"
    p = subprocess.run([sys.executable, str(script), str(runs["vertical-cutting"]), "--steps", "1", "3", "-o", str(out)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # A neo-Hooke run has no /gauss/eps_p: refused with the file and step named.
    nh = tmp_path / "nh"
    run_pfem(tmp_path, "run", small_scene, "-o", nh, "-q", "--set", "steps.count=1")
    p = subprocess.run([sys.executable, str(script), str(nh), "-o", str(tmp_path / "n.png")], capture_output=True, text=True)
    assert p.returncode != 0 and "no /gauss/eps_p" in p.stderr and "step 1" in p.stderr, p.stderr
    assert not (tmp_path / "n.png").exists()
