#!/usr/bin/env python3
"""Contact invariants of a cutting run, step by step (docs/cutting-failures.md).

For every step file of a run folder: the largest particle penetration into
the tool (/contact/gap) and the largest depth of a convex tool vertex inside
a triangle of the mesh (the smallest distance of the corner to the
triangle's three edge lines, over the triangles holding it; 0 if none),
both also as a fraction of the spacing h.

    cutting_invariants.py RUN_DIR --spacing 0.25 [--csv]
"""
import argparse
import glob
import os
import sys

import h5py
import numpy as np


def convex_vertices(poly):
    m = len(poly)
    out = []
    for i in range(m):
        u, v, w = poly[i - 1], poly[i], poly[(i + 1) % m]
        if (v[0] - u[0]) * (w[1] - v[1]) - (v[1] - u[1]) * (w[0] - v[0]) > 0:
            out.append(i)
    return out


def corner_depth(poly, x, tris):
    a, b, c = x[tris[:, 0]], x[tris[:, 1]], x[tris[:, 2]]

    def orient(p, q, v):
        v = np.atleast_2d(v)
        return (q[:, 0] - p[:, 0]) * (v[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (v[:, 0] - p[:, 0])

    sign = np.sign(orient(a, b, c))
    worst = 0.0
    for k in convex_vertices(poly):
        v = poly[k]
        d = [sign * orient(p, q, v) / np.hypot(q[:, 0] - p[:, 0], q[:, 1] - p[:, 1]) for p, q in ((a, b), (b, c), (c, a))]
        depth = np.minimum(np.minimum(d[0], d[1]), d[2])
        if depth.size:
            worst = max(worst, float(depth.max()))
    return worst


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--spacing", type=float, required=True)
    ap.add_argument("--csv", action="store_true")
    args = ap.parse_args()
    files = sorted(glob.glob(os.path.join(args.run, "step-*.h5")))
    if not files:
        sys.exit(f"{args.run}: no step files")
    rows = []
    for f in files:
        with h5py.File(f, "r") as h:
            if "contact/polygon" not in h:
                continue
            x = h["particles/x"][()]
            tris = h["mesh/triangles"][()].astype(np.int64)
            poly = h["contact/polygon"][()]
            gap = float(h["contact/gap"][()].max()) if h["contact/gap"].size else 0.0
        step = int(os.path.basename(f)[5:9])
        rows.append((step, gap, corner_depth(poly, x, tris)))
    if args.csv:
        print("step,max_penetration,max_corner_depth")
        for r in rows:
            print(f"{r[0]},{r[1]:.6e},{r[2]:.6e}")
    h = args.spacing
    gmax = max(rows, key=lambda r: r[1])
    cmax = max(rows, key=lambda r: r[2])
    inside = [r[0] for r in rows if r[2] > 0.01 * h]
    print(
        f"{args.run}: {len(rows)} steps; largest penetration {gmax[1]:.3e} ({100 * gmax[1] / h:.2f} % of h) at step {gmax[0]}; "
        f"largest corner depth in a triangle {cmax[2]:.3e} ({100 * cmax[2] / h:.2f} % of h) at step {cmax[0]}; "
        f"steps with a corner deeper than 1 % of h: {len(inside)}"
        + (f" (first {inside[0]})" if inside else "")
    )


if __name__ == "__main__":
    main()
