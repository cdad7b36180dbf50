#!/usr/bin/env python3
"""Peer for benches/geometry.rs: the same detect + mesh work in numpy/scipy.

scipy.spatial.Delaunay (Qhull) + circumradius filter + edge classification
(regular / singular, same rule as pfem::alpha_shape, in floating point) + mesh
report (areas, min angle, slivers, pieces through shared edges, free particles,
dangling segments), all vectorised numpy.

Usage: bench_geometry_peer.py POINTS.bin KIND RUNS
POINTS.bin: little-endian f64 pairs x0 y0 x1 y1 ... (written by the Rust bench
with --write). KIND selects r exactly as the Rust bench: uniform -> r = 1.0,
otherwise r = 1.3 h_min.
"""
import resource
import sys
import time

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay


def detect_and_mesh(pts, kind):
    c0 = time.process_time()
    t0 = time.perf_counter()
    tri = Delaunay(pts)
    s = tri.simplices.astype(np.int64)
    nb = tri.neighbors.astype(np.int64)  # nb[t, k] opposite vertex k
    # ccw orientation
    a, b, c = pts[s[:, 0]], pts[s[:, 1]], pts[s[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    cw = cross < 0
    s[cw] = s[cw][:, [0, 2, 1]]
    nb[cw] = nb[cw][:, [0, 2, 1]]
    cross = np.abs(cross)
    a, b, c = pts[s[:, 0]], pts[s[:, 1]], pts[s[:, 2]]
    lab = ((b - a) ** 2).sum(1)
    lbc = ((c - b) ** 2).sum(1)
    lca = ((a - c) ** 2).sum(1)
    hmin = np.sqrt(min(lab.min(), lbc.min(), lca.min()))
    t1 = time.perf_counter()
    r = 1.0 if kind == "uniform" else 1.3 * hmin
    # R^2 = lab lbc lca / (4 cross^2)
    inside = lab * lbc * lca <= 4.0 * r * r * cross * cross
    # edge k of a triangle is opposite vertex k: edge (s[(k+1)%3], s[(k+2)%3])
    T = len(s)
    ii = np.repeat(np.arange(T), 3)
    kk = np.tile(np.arange(3), T)
    g = nb.reshape(-1)
    # visit each edge once: hull edges, or from the lower triangle
    once = (g < 0) | (ii < g)
    ii, kk, g = ii[once], kk[once], g[once]
    u = s[ii, (kk + 1) % 3]
    v = s[ii, (kk + 2) % 3]
    opp = s[ii, kk]
    in_t = inside[ii]
    in_g = np.where(g >= 0, inside[np.maximum(g, 0)], False)
    reg1 = in_t & ~in_g
    reg2 = in_g & ~in_t
    none = ~in_t & ~in_g
    pu, pv = pts[u], pts[v]
    le = ((pv - pu) ** 2).sum(1) <= 4.0 * r * r

    def strictly_inside(p):
        return ((pu - p) * (pv - p)).sum(1) < 0.0

    gs = np.maximum(g, 0)
    opp_g = np.where(g >= 0, s[gs, 0] + s[gs, 1] + s[gs, 2] - u - v, opp)
    sing = none & le & ~strictly_inside(pts[opp]) & ~((g >= 0) & strictly_inside(pts[opp_g]))
    segs = np.concatenate([
        np.stack([u[reg1], v[reg1]], 1),
        np.stack([v[reg2], u[reg2]], 1),
        np.sort(np.stack([u[sing], v[sing]], 1), 1),
    ])
    segs = segs[np.lexsort((segs[:, 1], segs[:, 0]))]
    n_sing = int(sing.sum())
    t2 = time.perf_counter()
    # mesh report on the complex
    cx = s[inside]
    area = 0.5 * cross[inside]
    la, lb, lc = lab[inside], lbc[inside], lca[inside]
    # smallest angle: opposite the shortest edge, via law of cosines on squared lengths
    sq = np.stack([la, lb, lc], 1)
    so = np.sort(sq, 1)
    cosang = (so[:, 1] + so[:, 2] - so[:, 0]) / (2.0 * np.sqrt(so[:, 1] * so[:, 2]))
    ang = np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0)))
    rep = {
        "n": len(cx),
        "min_area": area.min() if len(cx) else 0.0,
        "max_area": area.max() if len(cx) else 0.0,
        "total": area.sum(),
        "min_angle": ang.min() if len(cx) else 0.0,
        "slivers": int((ang < 5.0).sum()),
    }
    # pieces through shared edges of in-complex triangles
    idx = -np.ones(T, dtype=np.int64)
    idx[inside] = np.arange(len(cx))
    nbi = nb[inside]
    src = np.repeat(np.arange(len(cx)), 3)
    dst = nbi.reshape(-1)
    ok = dst >= 0
    dst2 = idx[np.maximum(dst, 0)]
    ok &= dst2 >= 0
    m = coo_matrix((np.ones(ok.sum(), dtype=np.int8), (src[ok], dst2[ok])), shape=(len(cx), len(cx)))
    n_pieces, piece = connected_components(m, directed=False)
    used = np.zeros(len(pts), dtype=bool)
    used[cx.reshape(-1)] = True
    free = np.nonzero(~used)[0]
    dangling = n_sing  # singular segments bound no triangle
    t3 = time.perf_counter()
    c3 = time.process_time()
    return (c3 - c0, t1 - t0, t2 - t1, t3 - t2, t3 - t0, len(cx), len(segs), n_pieces, len(free), dangling, rep)


def main():
    path, kind, runs = sys.argv[1], sys.argv[2], int(sys.argv[3])
    pts = np.fromfile(path, dtype="<f8").reshape(-1, 2)
    res = [detect_and_mesh(pts, kind) for _ in range(runs)]
    med = lambda k: float(np.median([x[k] for x in res]))
    last = res[-1]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(
        f"peer {kind:8} {len(pts):>8} runs {runs:2}  total {med(4):8.4f} s  cpu {med(0):8.3f} s  (delaunay {med(1):7.4f}  "
        f"classify {med(2):7.4f}  mesh {med(3):7.4f})  tri {last[5]:8} seg {last[6]:7} pieces {last[7]:4}  "
        f"peakRSS {peak / 1e6:7.1f} MB"
    )


if __name__ == "__main__":
    main()
