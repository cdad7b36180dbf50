#!/usr/bin/env python3
"""The equivalent plastic strain eps_p (/gauss/eps_p, one value per
triangle, J2 plasticity: docs/method.md §12) on the deformed body
(/particles/x, /mesh/triangles) at several steps of a run, with the rigid
tool (/contact/polygon) in grey and the boundary segments in black; one
colour range for every panel (0 to the largest eps_p of the steps drawn).

    plot_plastic_strain.py RUNDIR|ARCHIVE.h5 [--steps N N ...|--count K] [--zoom HALFWIDTH] -o fig.png
        --steps: the step numbers (each must have a mesh); default --count 4
        steps spread evenly over the run's steps that have a mesh, the last
        included. --zoom: a square window of that half-width (mm) around the
        tool vertex nearest to the workpiece, in every panel.
"""
import argparse
import math

import numpy as np

from pfemplot import Z_BOUNDARY, Z_FIELD, Z_TOOL, open_input, plt, segments, tool_limits
import pfem
from matplotlib.patches import Polygon


def eps_p(st):
    """eps_p per triangle of a step; SystemExit when the step has none (not J2)."""
    if "/gauss/eps_p" not in st.arrays:
        raise SystemExit(f"{st.file}: step {st.number} has no /gauss/eps_p (not a J2 run, or no mesh)")
    return st.arrays["/gauss/eps_p"]


def pick_steps(run, steps, count):
    """The steps to draw: the given ones, or `count` spread over those with a mesh."""
    if steps:
        return [run.step(k) for k in steps]
    with_mesh = [k for k in run.steps if k > 0 and len(run.step(k).triangles)]
    if not with_mesh:
        raise SystemExit("the run has no step with a mesh")
    idx = sorted({int(round(i)) for i in np.linspace(0, len(with_mesh) - 1, min(count, len(with_mesh)))})
    return [run.step(with_mesh[i]) for i in idx]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("input", help="run folder or archive")
    ap.add_argument("--steps", type=int, nargs="+", default=None)
    ap.add_argument("--count", type=int, default=4)
    ap.add_argument("--zoom", type=float, default=None)
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args(argv)
    _, _, run = open_input(a.input, "last")
    if run is None:
        raise SystemExit(f"{a.input}: a run folder or archive is needed (several steps)")
    try:
        sts = pick_steps(run, a.steps, a.count)
    except KeyError as e:
        raise SystemExit(e.args[0]) from None
    fields = [eps_p(st) for st in sts]
    top = max(float(f.max()) if len(f) else 0.0 for f in fields)
    top = top if top > 0 else 1.0
    n = len(sts)
    cols = min(n, 2)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.0 * cols, 4.2 * rows), dpi=100, squeeze=False)
    pc = None
    for ax, st, f in zip(axes.flat, sts, fields):
        x, tri = st.x, st.triangles
        pc = ax.tripcolor(x[:, 0], x[:, 1], tri, facecolors=f, cmap="inferno", vmin=0.0, vmax=top,
                          edgecolors="none", zorder=Z_FIELD)
        segments(ax, x, st.segments, 0.6)
        if st.polygon is not None:
            ax.add_patch(Polygon(st.polygon, closed=True, facecolor="0.75", edgecolor="0.2", lw=1.0, alpha=0.9,
                                 zorder=Z_TOOL))
        ax.plot(x[:, 0], x[:, 1], ",", color="0.5", zorder=Z_BOUNDARY)
        ax.set_aspect("equal")
        xl, yl = tool_limits(st, a.zoom)
        ax.set_xlim(*xl)
        ax.set_ylim(*yl)
        ax.set_title(f"step {st.number}: max $\\varepsilon_p$ = {float(f.max()):.3f}, "
                     f"{int(np.count_nonzero(f > 0))}/{len(f)} triangles plastic", fontsize=9)
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle(f"{sts[0].scene.get('name', '')}: equivalent plastic strain $\\varepsilon_p$ (J2)", fontsize=11)
    fig.colorbar(pc, ax=axes.ravel().tolist(), shrink=0.85, label=r"$\varepsilon_p$ [-]")
    fig.savefig(a.output)
    print(a.output)


if __name__ == "__main__":
    main()
