"""Orthogonal cutting (pipelines/orthogonal-cutting, issue 16) in reduced size,
and the measures of scripts/orthogonal_cutting.py on synthetic chips.

The reduced run (`make SMALL=1`: spacing 0.3, h = 2.5 spacings, 35 steps of
0.1 mm) is too coarse for the 10 % targets of the full run (its README): what
it shows reliably, and what is asserted here, is that the cut runs through
every step with one body and no particle deeper in the tool than 1 % of the
spacing, a chip that rises along the rake face as the tool travels, a steady
cutting force above the closed form 2 k h and within 40 % of it (measured
1.21 x 2kh), a thrust force near 0 (measured 0.25 % of 2kh), and the supports
carrying the tool's force (the body's inertia is small at 1 m/s). The
measures themselves are checked against chips whose thickness is known.
"""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))
import orthogonal_cutting as oc  # noqa: E402
import pfemio  # noqa: E402

PIPE = ROOT / "pipelines" / "orthogonal-cutting"


@pytest.fixture(scope="module")
def reduced(tmp_path_factory, run_pfem, small_sets):
    base = tmp_path_factory.mktemp("ortho")
    run_pfem(base, "run", PIPE / "scene.toml", "-o", base / "run", "-q", *small_sets("orthogonal-cutting"))
    run = pfemio.open_run(base / "run")
    g, rows = oc.table(run)
    return run, g, rows, oc.steady(g, rows, 2.0)


def test_closed_form_inputs_from_the_scene(reduced):
    _, g, _, _ = reduced
    assert g["h"] == pytest.approx(0.75, abs=1e-12)
    assert g["k"] == pytest.approx(200.0 / math.sqrt(3.0), rel=1e-12)
    assert g["force"] == pytest.approx(2.0 * 200.0 / math.sqrt(3.0) * 0.75, rel=1e-12)
    assert g["V"] == pytest.approx(1000.0, rel=1e-12)  # 3.5 mm in 3.5 ms


def test_reduced_run_cuts_through_every_step(reduced, small_sets):
    run, _, rows, _ = reduced
    n = int(next(a.split("=")[1] for a in small_sets("orthogonal-cutting") if a.startswith("steps.count=")))
    assert run.steps == list(range(n + 1))
    res = run.results()
    assert (res["pieces"][1:] == 1).all()
    assert np.nanmax(res["max_penetration"]) < 0.01 * 0.3
    assert rows[-1]["travel"] == pytest.approx(3.5, abs=1e-9)


def test_chip_rises_along_the_rake_face(reduced):
    run, g, rows, _ = reduced
    n_chip = [r["n_chip"] for r in rows]
    assert n_chip[0] == 0 and n_chip[-1] >= 20
    # The chip's top rises above the surface: more than 2 h at the end (measured
    # 2.3 h; the coarse chip curls away from the rake face, so less than the travel).
    st = run.step(run.steps[-1])
    x, X0 = np.asarray(st.x), np.asarray(st.X0)
    lifted = (X0[:, 1] > g["y_tip"]) & (x[:, 1] > g["H"] + 0.5 * g["s"])
    assert x[lifted, 1].max() - g["H"] > 2.0 * g["h"]


def test_reduced_steady_forces(reduced):
    _, g, _, s = reduced
    assert s["fc"]["n"] >= 15
    assert 1.0 < s["fc_over_2kh"]["mean"] < 1.4
    assert abs(s["ft"]["mean"]) < 0.03 * g["force"]


def test_supports_carry_the_tool_force(reduced):
    run, g, _, _ = reduced
    r = run.results()
    fx = r["base.rx"] + r["back.rx"]
    fy = r["base.ry"] + r["back.ry"]
    # Force of the body on the tool = force of the supports on the body,
    # less the inertia (kinetic energy below 0.01 N mm per mm; measured worst
    # step 4.7 % of 2kh in x, 4.1 % in y).
    assert np.abs(fx[1:] - r["tool.fx"][1:]).max() < 0.1 * g["force"]
    assert np.abs(fy[1:] - r["tool.fy"][1:]).max() < 0.1 * g["force"]


class _Step:
    """The few Step attributes the measures read."""

    def __init__(self, x, X0, tris, v=None, ids=None, eps_p=None):
        self.x, self.X0, self.triangles = x, X0, tris
        self.ids = np.arange(len(x)) if ids is None else ids
        self.arrays = {}
        if v is not None:
            self.arrays["/particles/v"] = v
        if eps_p is not None:
            self.arrays["/particles/eps_p"] = eps_p


GEOM = {"H": 1.5, "y_tip": 0.75, "x_tip0": 5.15, "h": 0.75, "s": 0.1, "k": 1.0, "force": 1.5, "V": 1000.0,
        "count": 1}


def _grid(x0, x1, y0, y1, s):
    xs, ys = np.arange(x0, x1 + 1e-9, s), np.arange(y0, y1 + 1e-9, s)
    X, Y = np.meshgrid(xs, ys)
    pts = np.c_[X.ravel(), Y.ravel()]
    nx = len(xs)
    tris = []
    for j in range(len(ys) - 1):
        for i in range(nx - 1):
            a = j * nx + i
            tris += [[a, a + 1, a + nx + 1], [a, a + nx + 1, a + nx]]
    return pts, np.asarray(tris)


@pytest.mark.parametrize("ratio", [0.8, 1.0, 1.25])
def test_chip_thickness_of_a_straight_chip(ratio):
    """A vertical strip against the rake face x = 3, made of the layer 0.8 <= X0_y <= 1.5
    (extent 0.7), compressed or stretched across to `ratio` times that extent and
    moving up at V / ratio relative to the tool (displacements over a step): both
    measures give t_c / h = ratio; without the step before there is no kinematic one."""
    s, x_rake = 0.1, 3.0
    X0, tris = _grid(0.0, 0.7, 0.8, 1.5, s)  # the removed layer: 8 columns x 8 rows
    # Deformed: the layer's depth H - X0_y becomes the distance from the rake face, stretched by `ratio`,
    # its length along the cut becomes the height above the surface.
    x = np.c_[x_rake - ratio * (1.5 - X0[:, 1]), 1.6 + 4.0 * X0[:, 0]]
    dt = 2.5e-5  # one step back; the tool moved (-V dt, 0), the chip with it and up at V / ratio
    before = _Step(x - dt * np.array([-1000.0, 1000.0 / ratio]), X0, tris)
    n, t, tv = oc.chip_of(_Step(x, X0, tris), GEOM, x_rake, before, np.array([-1000.0 * dt, 0.0]))
    assert n == len(x)
    assert t / GEOM["h"] == pytest.approx(ratio, rel=1e-12)
    assert tv / GEOM["h"] == pytest.approx(ratio, rel=1e-12)
    assert math.isnan(oc.chip_of(_Step(x, X0, tris), GEOM, x_rake)[2])


def test_chip_too_short_has_no_thickness():
    X0, tris = _grid(0.0, 0.3, 0.8, 1.5, 0.1)
    x = np.c_[3.0 - (1.5 - X0[:, 1]), 1.6 + X0[:, 0]]  # 0.3 mm tall: shorter than 2 h
    n, t, tv = oc.chip_of(_Step(x, X0, tris), GEOM, 3.0)
    assert n == len(x) and math.isnan(t) and math.isnan(tv)


@pytest.mark.parametrize("phi", [30.0, 45.0, 60.0])
def test_shear_angle_of_a_plastic_band(phi):
    """eps_p grows in this step on a line through the tip at phi to the cutting
    direction and nowhere else: the measured angle is phi (to the lattice's
    resolution of the band)."""
    x_rake, s = 3.0, 0.02
    pts, tris = _grid(1.0, 3.0, 0.0, 1.6, s)
    dist = np.abs(np.sin(np.radians(phi)) * (x_rake - pts[:, 0]) - np.cos(np.radians(phi)) * (pts[:, 1] - 0.75))
    e0 = np.full(len(pts), 0.3)
    e1 = e0 + np.where(dist < 0.5 * s, 1.0, 0.0)
    before, now = _Step(pts, pts, tris, eps_p=e0), _Step(pts, pts, tris, eps_p=e1)
    assert oc.shear_angle(now, before, GEOM, x_rake) == pytest.approx(phi, abs=1.0)
