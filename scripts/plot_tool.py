#!/usr/bin/env python3
"""Contour of lambda_C,max (/gauss/eig_C[:,0]) on the deformed workpiece
(/particles/x, /mesh/triangles) with the rigid tool (/contact/polygon, the
tool at the end of the step) drawn in grey, boundary segments
(/boundary/segments) in black, colour bar from 1 to the critical value
4 alpha^2 (values above in the 'over' colour, red). Paper Figs. 16 and 17.

    plot_tool.py STATE.h5 -o fig.png
    plot_tool.py RUNDIR --step critical|last|N [--zoom HALFWIDTH] -o fig.png
        'critical' = the last step before the detection that loses the first
        boundary segment (those segments drawn in red); 'last' = the last
        step file. --zoom: a square window of that half-width (mm) around the
        tool vertex nearest to the workpiece.
"""
import argparse
import sys
from pathlib import Path

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import pfemio  # noqa: E402


def read(path):
    """pfemio.read_state plus the tool polygon and the eigenvectors."""
    st = pfemio.read_state(path)
    with h5py.File(path, "r") as f:
        st["polygon"] = f["contact/polygon"][()] if "contact/polygon" in f else None
        st["eig_vec"] = f["gauss/eig_vec"][()] if "gauss/eig_vec" in f else None
        if "contact" in f:
            st["contact"] = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f["contact"].attrs.items()}
    return st


def pick(rundir, which):
    """(step path, lost segments of the next detection or None)."""
    files = pfemio.step_files(rundir)
    if which == "last":
        return files[max(files)], None
    if which != "critical":
        return files[int(which)], None
    sep = pfemio.separation(rundir)
    f = sep.get("first_separation")
    if not f:
        return files[max(files)], None
    n = f["step"]
    lost = next(s["lost"] for s in sep["steps"] if s["step"] == n)
    return files[max(k for k in files if k <= n - 1)], lost


def tool_tip(st):
    """The tool vertex nearest to a particle."""
    P, x = st["polygon"], st["x"]
    d = [np.min(np.hypot(*(x - p).T)) for p in P]
    return P[int(np.argmin(d))]


def draw(ax, st, lost=None, zoom=None, colorbar=True, fig=None):
    x = st["x"]
    tri = st.get("triangles", np.zeros((0, 3), int))
    eig = st.get("eig_C", np.zeros((0, 2)))
    alpha = st.get("alpha", 1.0)
    crit = 4 * alpha * alpha
    cmap = plt.get_cmap("viridis").copy()
    cmap.set_over("red")
    pc = None
    if len(tri):
        pc = ax.tripcolor(x[:, 0], x[:, 1], tri, facecolors=eig[:, 0], cmap=cmap, vmin=1.0, vmax=crit, edgecolors="none")
        if colorbar:
            cb = (fig or ax.figure).colorbar(pc, ax=ax, extend="max", shrink=0.85)
            cb.set_label(r"$\lambda_{C,\max}$  (limit $4\alpha^2$ = %.3g)" % crit)
    segs = st.get("segments", np.zeros((0, 2), int))
    if len(segs):
        ax.add_collection(LineCollection(x[segs], colors="k", linewidths=0.7))
    if lost:
        rows = {int(v): k for k, v in enumerate(st["id"])}
        ls = [[x[rows[e["ids"][0]]], x[rows[e["ids"][1]]]] for e in lost]
        ax.add_collection(LineCollection(ls, colors="red", linewidths=2.5, label="lost at next detection"))
        ax.legend(loc="lower left", fontsize=7)
    ax.plot(x[:, 0], x[:, 1], ",", color="0.3")
    if st.get("polygon") is not None:
        ax.add_patch(Polygon(st["polygon"], closed=True, facecolor="0.75", edgecolor="0.2", lw=1.0, alpha=0.9, zorder=3))
    ax.set_aspect("equal")
    if zoom:
        c = tool_tip(st)
        ax.set_xlim(c[0] - zoom, c[0] + zoom)
        ax.set_ylim(c[1] - zoom, c[1] + zoom)
    else:
        P = np.vstack([x] + ([st["polygon"]] if st.get("polygon") is not None else []))
        lo, hi = P.min(0), P.max(0)
        pad = 0.03 * (hi - lo).max()
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    return pc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("input", help="state file or run folder")
    ap.add_argument("--step", default="critical")
    ap.add_argument("--zoom", type=float, default=None, help="half-width (mm) of a window around the tool tip")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args(argv)
    p = Path(a.input)
    path, lost = (p, None) if p.is_file() else pick(p, a.step)
    st = read(path)
    fig, ax = plt.subplots(figsize=(7.5, 5.2 if not a.zoom else 6.0), dpi=100)
    draw(ax, st, lost, a.zoom, fig=fig)
    mx = float(st["eig_C"][:, 0].max()) if len(st.get("eig_C", [])) else float("nan")
    ax.set_title(f"{st['scene'].get('name', '')}: step {st['step']}, alpha = {st.get('alpha', 1.0):g}, "
                 f"max $\\lambda_{{C,\\max}}$ = {mx:.3f}", fontsize=10)
    fig.tight_layout()
    fig.savefig(a.output)
    print(a.output)


if __name__ == "__main__":
    main()
