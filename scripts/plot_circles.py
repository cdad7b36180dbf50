#!/usr/bin/env python3
"""Boundary segments and alpha-circles before and after a separation (paper
Fig. 15): the first segment lost because other particles entered both of its
alpha-circles (cause 'particle_in_circle'), drawn with its two circles of
radius r (eq. 5) at the detection before the loss (left) and at the detection
that lost it (right); particles strictly inside a circle are red.

    plot_circles.py RUNDIR|ARCHIVE.h5 -o fig.png
"""
import argparse

import numpy as np

import pfemio
import pfemplot
from pfemplot import plt


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rundir", help="run folder or archive")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args(argv)
    run = pfemio.open_run(a.rundir)
    sep = run.separation()
    hit = next(((s["step"], e) for s in sep["steps"] for e in s["lost"] if e["cause"] == "particle_in_circle"), None)
    if hit is None:
        hit = next(((s["step"], e) for s in sep["steps"] for e in s["lost"]), None)
    fig, axs = plt.subplots(1, 2, figsize=(9, 4.6), dpi=110)
    if hit is None:
        for ax in axs:
            ax.text(0.5, 0.5, "no segment lost", ha="center", transform=ax.transAxes)
        fig.savefig(a.output)
        print(f"{a.output}: no segment lost")
        return
    n, e = hit
    r = sep["r"]
    # Detections: step n-1 (on positions of step n-2) and step n (positions of step n-1).
    for ax, det, pos in ((axs[0], n - 1, n - 2), (axs[1], n, n - 1)):
        # the boundary of detection det: in step file det, or the kept detect file where the run stopped
        st_b = run.step(det) if det in run.steps else run.stop_detection()
        st_x = run.step(pos)
        x = st_x.x
        ia, ib = st_x.rows_of(e["ids"])
        if st_b is not None:
            pfemplot.segments(ax, x, st_b.segments, 1.0)
        ax.plot(x[:, 0], x[:, 1], ".", color="0.4", ms=4)
        ax.plot(x[[ia, ib], 0], x[[ia, ib], 1], "-", color="C0", lw=3, label=f"segment {e['ids']}")
        cs = pfemplot.alpha_circle_centres(x[ia], x[ib], r)
        inside = set()
        if cs is not None:
            for m in cs:
                ax.add_patch(plt.Circle(m, r, fill=False, color="C1", lw=1.2))
                inside |= set(pfemplot.inside_circle(x, m, r, {ia, ib}))
        if inside:
            k = sorted(inside)
            ax.plot(x[k, 0], x[k, 1], "o", color="red", ms=6, label="inside an alpha-circle")
        mid = (x[ia] + x[ib]) / 2
        ax.set_xlim(mid[0] - 3.2 * r, mid[0] + 3.2 * r)
        ax.set_ylim(mid[1] - 3.2 * r, mid[1] + 3.2 * r)
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        h = np.hypot(*(x[ia] - x[ib])) / np.hypot(*(st_x.X0[ia] - st_x.X0[ib]))
        ax.set_title(f"detection of step {det} (positions of step {pos}): h/H = {h:.3f}", fontsize=8)
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"first segment lost by '{e['cause']}' (step {n}); r = {r:g}, 2 alpha = {2*sep['alpha']:g}", fontsize=9)
    fig.tight_layout()
    fig.savefig(a.output, bbox_inches="tight")
    print(a.output)


if __name__ == "__main__":
    main()
