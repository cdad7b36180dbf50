#!/usr/bin/env python3
"""Stretch h/H of the first failing boundary segment against l/L, with the
critical stretch 2 alpha (paper Figs. 12-14). l/L is the current height over
the initial height for tension, 1 + tan(gamma) for shear (from the scene).

    plot_segment_stretch.py RUNDIR|ARCHIVE.h5 [... more] -o fig.png

The segment is the first one lost (`pfem separation`); its h/H is drawn at
the end of every load step, and the detection that lost it is marked
(positions of the step before). When no segment is lost while the body holds
together, the segment with the largest stretch at the last step that has a
mesh is drawn instead, and the step where the mesh vanished is marked.

Several runs (an alpha sweep) give one panel each, side by side with a
shared y axis, so that curves that coincide (a homogeneous block stretches
the same way whatever alpha) stay apart; one short legend explains the line
styles and each panel's title names its alpha and its segment.
"""
import argparse

import numpy as np

import pfemio
from pfem.analysis import l_over_L, pair_stretch, scene_kind
from pfemplot import plt


def first_segment(run, sep):
    """(ids, what, loss_step or None, mesh_gone_step or None) of a run."""
    meshed = [k for k in run.steps if k > 0 and len(run.step(k).triangles) > 0]
    gone = next((k for k in run.steps if k > 1 and k - 1 in meshed and k not in meshed), None)
    if gone is None and sep.get("stopped_at"):
        gone = sep["stopped_at"]
    fs = sep.get("first_separation")
    if fs:
        return fs["ids"], f"first lost segment {fs['ids']} ({fs['cause']})", fs["step"], gone
    st = run.step(max(meshed) if meshed else run.steps[-1])
    a, b = st.segments[int(np.argmax(st.arrays["/boundary/stretch"]))]
    ids = [int(st.ids[a]), int(st.ids[b])]
    return ids, f"most stretched segment {ids} (none lost)", None, gone


def draw_run(ax, src, colour):
    """One run's curve, its criteria and marks on ax; returns (alpha, y top, what, x label)."""
    run = pfemio.open_run(src)
    sep = run.separation()
    ids, what, loss, gone = first_segment(run, sep)
    steps = {k: run.step(k) for k in run.steps}
    ks = sorted(steps)
    lL = [l_over_L(steps[k]) for k in ks]
    hv = [pair_stretch(steps[k], ids) for k in ks]
    al = sep["alpha"]
    if loss is not None:
        # up to the detection that lost it; afterwards (no longer a segment) faint
        cut = next((i for i, k in enumerate(ks) if k >= loss - 1), len(ks) - 1) + 1
        ax.plot(lL[:cut], hv[:cut], "o-", ms=3, color=colour)
        ax.plot(lL[cut - 1:], hv[cut - 1:], ":", lw=1, color=colour, alpha=0.5)
        top = max(2 * al * 1.25, max(hv[:cut]) * 1.15)
    else:
        ax.plot(lL, hv, "o-", ms=3, color=colour)
        top = max(2 * al * 1.25, max(hv) * 1.1)
    ax.axhline(2 * al, color="r", ls="--", lw=1)
    # this segment's own critical stretch |h| = 2r: 2 alpha h_min / H (= 2 alpha for H = h_min)
    s0 = steps[ks[0]]
    ra, rb = s0.rows_of(ids)
    H = float(np.hypot(*(s0.X0[ra] - s0.X0[rb])))
    hmin = sep["r"] / al
    if abs(H - hmin) > 1e-9 * hmin:
        ax.axhline(2 * al * hmin / H, color="r", ls="-.", lw=1)
        ax.annotate(rf"$2\alpha\,h_{{min}}/H$ = {2 * al * hmin / H:.3f}", (lL[0], 2 * al * hmin / H),
                    textcoords="offset points", xytext=(2, 3), fontsize=7, color="r")
    ax.annotate(rf"$2\alpha$ = {2 * al:g}", (lL[0], 2 * al), textcoords="offset points", xytext=(2, 3), fontsize=7, color="r")
    if loss is not None and loss - 1 in steps:
        xl, yl = l_over_L(steps[loss - 1]), pair_stretch(steps[loss - 1], ids)
        ax.plot([xl], [yl], "kx", ms=12, mew=2)
        ax.annotate(f"lost at detection\nof step {loss}", (xl, yl), textcoords="offset points", xytext=(-10, -6), fontsize=7,
                    ha="right", va="top")
    if gone is not None and gone - 1 in steps:
        xg = l_over_L(steps[gone - 1])
        ax.axvline(xg, color="0.3", ls=":", lw=1.2)
        ax.annotate(f"mesh falls apart\nat step {gone}", (xg, 1.0), textcoords="offset points", xytext=(-4, 4),
                    fontsize=7, ha="right", color="0.3")
    kind = scene_kind(s0.scene)
    xlabel = r"l/L = 1 + tan $\gamma$ [-]" if kind == "shear" else "l/L (current / initial height) [-]"
    return al, top, what, xlabel


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rundirs", nargs="+", help="run folders or archives")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args(argv)
    n = len(a.rundirs)
    fig, axs = plt.subplots(1, n, figsize=(6.4 if n == 1 else 3.6 * n + 0.6, 4.6), dpi=110, sharex=True, sharey=True, squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    ymax = 0.0
    for k, (ax, rd) in enumerate(zip(axs[0], a.rundirs)):
        al, top, what, xlabel = draw_run(ax, rd, colours[k % len(colours)])
        ymax = max(ymax, top)
        ax.set_title((rf"$\alpha$ = {al:g}: " if n > 1 else "") + what, fontsize=8)
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    axs[0][0].set_ylabel("segment stretch h/H [-]")
    axs[0][0].set_ylim(0.95, ymax)
    # one short legend for the line styles
    h = [plt.Line2D([], [], color="k", marker="o", ms=3, label="h/H of the segment"),
         plt.Line2D([], [], color="r", ls="--", label=r"critical $2\alpha$"),
         plt.Line2D([], [], color="k", marker="x", ls="", ms=8, mew=2, label="lost"),
         plt.Line2D([], [], color="0.3", ls=":", label="mesh falls apart")]
    axs[0][0].legend(handles=h, fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(a.output)
    print(a.output)


if __name__ == "__main__":
    main()
