"""Quantities of the paper's figures computed from the steps of a run:
the load measure l/L, the stretch of a particle pair, the element that holds
a segment, and which step a figure of a separation should show."""

from __future__ import annotations

import numpy as np

from .run import Run
from .state import Step


def scene_kind(scene: dict) -> str:
    """``shear`` when a ``[[bc]]`` entry has an affine map, else ``tension``."""
    return "shear" if any("affine" in bc for bc in scene.get("bc", [])) else "tension"


def tan_gamma(scene: dict) -> float:
    """tan(gamma) of the shear: the xy entry of the first affine ``[[bc]]`` map."""
    for bc in scene.get("bc", []):
        if "affine" in bc:
            return float(bc["affine"][0][1])
    return 0.0


def height_stretch(st: Step) -> float:
    """Current height over initial height of the particle set."""
    x, X0 = st.x, st.X0
    return float((x[:, 1].max() - x[:, 1].min()) / (X0[:, 1].max() - X0[:, 1].min()))


def l_over_L(st: Step) -> float:
    """The paper's l/L (Figs. 7, 12-14): current over initial height for
    tension; 1 + t tan(gamma) for shear, t = step / steps.count the load
    factor reached."""
    sc = st.scene
    if scene_kind(sc) == "shear":
        return 1.0 + st.number / float(sc["steps"]["count"]) * tan_gamma(sc)
    return height_stretch(st)


def pair_stretch(st: Step, ids) -> float:
    """h/H = |x_a - x_b| / |X0_a - X0_b| of the particle pair ``ids``."""
    a, b = st.rows_of(ids)
    return float(np.hypot(*(st.x[a] - st.x[b])) / np.hypot(*(st.X0[a] - st.X0[b])))


def element_of(st: Step, ra: int, rb: int):
    """Row of the mesh triangle that holds particle rows ra and rb, or None."""
    tri = st.triangles
    k = np.nonzero((tri == ra).any(1) & (tri == rb).any(1))[0]
    return int(k[0]) if len(k) else None


def critical_step(run: Run, sep: dict | None = None):
    """(Step, lost segments or None) to draw a separation: the last step
    before the detection that loses the run's first boundary segment, with
    those segments (entries of the separation record); without any loss the
    last step that has a mesh, and None."""
    sep = run.separation() if sep is None else sep
    f = sep.get("first_separation")
    if f:
        n = f["step"]
        lost = next(s["lost"] for s in sep["steps"] if s["step"] == n)
        return run.step(max(k for k in run.steps if k <= n - 1)), lost
    for k in reversed(run.steps):
        st = run.step(k)
        if k > 0 and len(st.triangles):
            return st, None
    return run.last, None


def pick_step(run: Run, which, sep: dict | None = None):
    """(Step, lost segments or None): ``which`` = ``last``, ``critical``
    (:func:`critical_step`) or a step number."""
    if which == "last":
        return run.last, None
    if which == "critical":
        return critical_step(run, sep)
    return run.step(int(which)), None
