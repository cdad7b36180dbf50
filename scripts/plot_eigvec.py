#!/usr/bin/env python3
"""Eigenvectors of the largest eigenvalue of C (/gauss/eig_vec, one per
triangle) near the tool tip, over the lambda_C,max contour, paper Fig. 18.
Drawn at the step before the detection that loses the run's first segment
(the critical segment, thick red; its adjacent element outlined in red).

/gauss/eig_vec is a material (reference) direction V of C = F^T F; on the
deformed mesh the figure draws its push-forward F V / |F V| (the direction
of largest stretch in the current configuration) as a line through each
triangle's centroid, length ~ 0.7 h_min. The title gives the angle between
the critical segment and the eigenvector of its element, both as material
directions (H vs V) and as current directions (h vs F V).

    plot_eigvec.py RUNDIR|ARCHIVE.h5 [--zoom 1.5] -o fig.png
"""
import argparse

import numpy as np
from matplotlib.collections import LineCollection

import pfemio
from pfem.analysis import critical_step, element_of
from pfemplot import draw_tool, plt


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rundir", help="run folder or archive")
    ap.add_argument("--zoom", type=float, default=1.5)
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args(argv)
    run = pfemio.open_run(a.rundir)
    sep = run.separation()
    if not sep.get("first_separation"):
        raise SystemExit(f"{a.rundir}: no lost segment")
    st, _ = critical_step(run, sep)
    ids = sep["first_separation"]["ids"]
    x, tri, F, V = st.x, st.triangles, st.arrays["/gauss/F"], st.arrays["/gauss/eig_vec"]
    ra, rb = st.rows_of(ids)
    fig, ax = plt.subplots(figsize=(6.8, 5.6), dpi=100)
    draw_tool(ax, st, None, None, fig=fig)
    mid = 0.5 * (x[ra] + x[rb])
    ax.set_xlim(mid[0] - a.zoom, mid[0] + a.zoom)
    ax.set_ylim(mid[1] - a.zoom, mid[1] + a.zoom)
    c = x[tri].mean(1)
    near = np.hypot(*(c - mid).T) < 1.5 * a.zoom
    d = np.einsum("eij,ej->ei", F[near], V[near])
    d /= np.hypot(*d.T)[:, None]
    L = 0.35 * st.h_min
    ax.add_collection(LineCollection(np.stack([c[near] - L * d, c[near] + L * d], 1), colors="w", linewidths=1.2, zorder=4))
    ax.plot(*x[[ra, rb]].T, "r-", lw=3, zorder=6, label=f"critical segment {ids}")
    e = element_of(st, ra, rb)
    title = f"step {st.number}: eigenvectors of $\\lambda_{{C,\\max}}$ (white, $FV/|FV|$)"
    if e is not None:
        ax.fill(*x[tri[e]].T, fill=False, edgecolor="r", lw=1.5, zorder=5)
        H = st.X0[ra] - st.X0[rb]
        h = x[ra] - x[rb]
        v = V[e]
        Fv = F[e] @ v
        a_ref = np.degrees(np.arccos(min(1, abs(H @ v) / (np.hypot(*H) * np.hypot(*v)))))
        a_cur = np.degrees(np.arccos(min(1, abs(h @ Fv) / (np.hypot(*h) * np.hypot(*Fv)))))
        title += f"\nadjacent element {e}: $\\lambda_{{C,\\max}}$ = {st.lambda_c_max[e]:.3f}; angle(H, V) = {a_ref:.1f} deg, angle(h, FV) = {a_cur:.1f} deg"
    ax.set_title(title, fontsize=9)
    ax.legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    fig.savefig(a.output)
    print(a.output)


if __name__ == "__main__":
    main()
