#!/usr/bin/env python3
"""Contact invariants of a cutting run, step by step (docs/cutting-failures.md).

For every step file of a run folder: the largest particle penetration into
the tool (/contact/gap) and the largest depth of a convex tool vertex inside
a triangle of the mesh (the smallest distance of the corner to the
triangle's three edge lines, over the triangles holding it; 0 if none),
both also as a fraction of the spacing h. Between the mesh's pieces (its
node-connected components; tool.contact_pieces, docs/method.md §7.6): the
number of pieces, of free particles (in no triangle), and the largest depth
of a particle inside a triangle of another piece (its distance to that
piece's nearest boundary segment; 0 if none). Self-welds
(tool.self_contact, docs/method.md §7): the edges of a step's mesh that
were not edges of the step before and join two particles that were on the
boundary of one piece of it more than 8 boundary steps apart (the
breadth-first distance over its boundary edges): two faces of one piece
meshed together.

    cutting_invariants.py RUN_DIR --spacing 0.25 [--csv]
"""
import collections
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


def pieces_of(n, tris):
    """Node-connected pieces: a label per particle (-1: in no triangle)."""
    parent = np.arange(n)

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for t in tris:
        ra = root(t[0])
        for k in (1, 2):
            rb = root(t[k])
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
                ra = min(ra, rb)
    label = np.full(n, -1)
    used = np.zeros(n, bool)
    used[tris.ravel()] = True
    roots = np.array([root(i) for i in range(n)])
    _, dense = np.unique(roots[used], return_inverse=True)
    label[used] = dense
    return label


def boundary_segments(tris):
    """Edges of exactly one triangle, as (a, b) rows."""
    e = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    return uniq[count == 1]


def piece_penetration(x, tris):
    """(pieces, free particles, largest depth of a particle inside another piece)."""
    n = len(x)
    label = pieces_of(n, tris)
    tri_label = label[tris[:, 0]]
    worst = 0.0
    n_pieces = int(label.max()) + 1 if tris.size else 0
    if n_pieces > 1:
        for p in range(n_pieces):
            tp = tris[tri_label == p]
            a, b, c = x[tp[:, 0]], x[tp[:, 1]], x[tp[:, 2]]
            lo, hi = np.minimum(np.minimum(a, b), c).min(0), np.maximum(np.maximum(a, b), c).max(0)
            cand = np.nonzero((label >= 0) & (label != p) & np.all((x >= lo) & (x <= hi), axis=1))[0]
            if not cand.size:
                continue
            sign = np.sign((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
            segs = boundary_segments(tp)
            sa, sb = x[segs[:, 0]], x[segs[:, 1]]
            for i in cand:
                v = x[i]

                def o(p_, q_):
                    return sign * ((q_[:, 0] - p_[:, 0]) * (v[1] - p_[:, 1]) - (q_[:, 1] - p_[:, 1]) * (v[0] - p_[:, 0]))

                if not np.any((o(a, b) > 0) & (o(b, c) > 0) & (o(c, a) > 0)):
                    continue
                e = sb - sa
                t = np.clip(((v - sa) * e).sum(1) / (e * e).sum(1), 0.0, 1.0)
                d = np.hypot(sa[:, 0] + t * e[:, 0] - v[0], sa[:, 1] + t * e[:, 1] - v[1]).min()
                worst = max(worst, float(d))
    return n_pieces, int((label < 0).sum()), worst


FAR_STEPS = 8


def self_welds(prev_tris, tris, far=FAR_STEPS):
    """Edges of `tris` not in `prev_tris` joining boundary particles of one
    piece of `prev_tris` more than `far` boundary steps apart, as (a, b) rows."""
    if not prev_tris.size or not tris.size:
        return np.zeros((0, 2), np.int64)
    n = int(max(prev_tris.max(), tris.max())) + 1
    label = pieces_of(n, prev_tris)
    adj = collections.defaultdict(list)
    for a, b in boundary_segments(prev_tris):
        adj[int(a)].append(int(b))
        adj[int(b)].append(int(a))

    def edges(t):
        return np.unique(np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1), axis=0)

    old = set(map(tuple, edges(prev_tris).tolist()))
    near = {}
    out = []
    for a, b in edges(tris).tolist():
        if (a, b) in old or a not in adj or b not in adj or label[a] != label[b]:
            continue
        if a not in near:
            seen, front = {a}, [a]
            for _ in range(far):
                front = [r for q in front for r in adj[q] if r not in seen and not seen.add(r)]
            near[a] = seen
        if b not in near[a]:
            out.append((a, b))
    return np.array(out, np.int64).reshape(-1, 2)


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
    prev = np.zeros((0, 3), np.int64)
    for f in files:
        with h5py.File(f, "r") as h:
            if "contact/polygon" not in h:
                continue
            x = h["particles/x"][()]
            tris = h["mesh/triangles"][()].astype(np.int64)
            poly = h["contact/polygon"][()]
            gap = float(h["contact/gap"][()].max()) if h["contact/gap"].size else 0.0
        step = int(os.path.basename(f)[5:9])
        rows.append((step, gap, corner_depth(poly, x, tris)) + piece_penetration(x, tris) + (len(self_welds(prev, tris)),))
        prev = tris
    if args.csv:
        print("step,max_penetration,max_corner_depth,pieces,free,max_piece_penetration,self_welds")
        for r in rows:
            print(f"{r[0]},{r[1]:.6e},{r[2]:.6e},{r[3]},{r[4]},{r[5]:.6e},{r[6]}")
    h = args.spacing
    gmax = max(rows, key=lambda r: r[1])
    cmax = max(rows, key=lambda r: r[2])
    inside = [r[0] for r in rows if r[2] > 0.01 * h]
    pmax = max(rows, key=lambda r: r[5])
    print(
        f"{args.run}: {len(rows)} steps; largest penetration {gmax[1]:.3e} ({100 * gmax[1] / h:.2f} % of h) at step {gmax[0]}; "
        f"largest corner depth in a triangle {cmax[2]:.3e} ({100 * cmax[2] / h:.2f} % of h) at step {cmax[0]}; "
        f"steps with a corner deeper than 1 % of h: {len(inside)}"
        + (f" (first {inside[0]})" if inside else "")
        + f"; largest penetration between pieces {pmax[5]:.3e} ({100 * pmax[5] / h:.2f} % of h) at step {pmax[0]}; "
        f"most pieces {max(r[3] for r in rows)}, most free particles {max(r[4] for r in rows)}; "
        f"self-welds {sum(r[6] for r in rows)} (in {sum(1 for r in rows if r[6])} steps"
        + (f", first at step {next(r[0] for r in rows if r[6])})" if any(r[6] for r in rows) else ")")
    )


if __name__ == "__main__":
    main()
