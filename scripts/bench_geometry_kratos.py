#!/usr/bin/env python3
"""Kratos peer of `pfem detect` + `pfem mesh` (scripts/bench_geometry.sh, peers part).

Kratos' MeshingApplication.TriGenPFEMModeler (Triangle inside): Delaunay of
the nodes, alpha-shape test per triangle (circumradius < alpha * mean NODAL_H),
then the mesh and its boundary conditions (the edges with no neighbour). With
NODAL_H = pfem's h_min on every node, IS_FLUID = 0 (every triangle gets the
alpha test, none the internal one with 10 alpha), no node removed or added,
it is the alpha complex pfem's mesh stage writes.

Usage: bench_geometry_kratos.py POINTS.csv H_MIN ALPHA [MESH.h5 DETECT.h5]
Times the in-memory ReGenerateMesh call (the nodes are created before, not
timed) and prints one line `kratos n N remesh S s cpu C s triangles T
conditions B [equal to pfem]`. With MESH.h5 (pfem mesh's output) and
DETECT.h5 (pfem detect's), the triangles (as rotated row triples) and the
boundary edges (directed, body on the left) are checked equal to pfem's
/mesh/triangles and /boundary/segments; a difference exits 1.
"""
import os
import sys
import time

import numpy as np


def canonical_triangles(t):
    t = np.asarray(t, dtype=np.int64)
    k = np.argmin(t, axis=1)
    idx = (k[:, None] + np.arange(3)[None, :]) % 3
    t = np.take_along_axis(t, idx, axis=1)
    return t[np.lexsort((t[:, 2], t[:, 1], t[:, 0]))]


def sorted_rows(s):
    s = np.asarray(s, dtype=np.int64).reshape(-1, 2)
    return s[np.lexsort((s[:, 1], s[:, 0]))]


def main():
    pts = np.loadtxt(sys.argv[1], delimiter=",", dtype=np.float64).reshape(-1, 2)
    hmin, alpha = float(sys.argv[2]), float(sys.argv[3])
    # Kratos and Triangle print to stdout: keep ours on a saved descriptor
    out = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    import KratosMultiphysics as KM
    import KratosMultiphysics.MeshingApplication as MA

    model = KM.Model()
    mp = model.CreateModelPart("body")
    for v in [KM.IS_FREE_SURFACE, KM.IS_STRUCTURE, KM.IS_BOUNDARY, KM.IS_FLUID, KM.NODAL_H, KM.DISPLACEMENT]:
        mp.AddNodalSolutionStepVariable(v)
    mp.CreateNewProperties(1)
    for i, (x, y) in enumerate(pts.tolist()):
        mp.CreateNewNode(i + 1, x, y, 0.0)
    KM.VariableUtils().SetVariable(KM.NODAL_H, hmin, mp.Nodes)
    mesher = MA.TriGenPFEMModeler()
    erase = KM.NodeEraseProcess(mp)
    c0, t0 = time.process_time(), time.perf_counter()
    mesher.ReGenerateMesh("Element2D3N", "LineCondition2D2N", mp, erase, False, False, alpha, 0.5)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sys.stdout.flush()
    line = "kratos n %d remesh %.4f s cpu %.3f s triangles %d conditions %d" % (
        len(pts), wall, cpu, mp.NumberOfElements(), mp.NumberOfConditions())
    if len(sys.argv) > 5:
        import h5py
        tris = np.array([[n.Id - 1 for n in e.GetNodes()] for e in mp.Elements], dtype=np.int64)
        conds = np.array([[n.Id - 1 for n in c.GetNodes()] for c in mp.Conditions], dtype=np.int64)
        with h5py.File(sys.argv[4], "r") as f:
            ours_t = f["mesh/triangles"][...]
        with h5py.File(sys.argv[5], "r") as f:
            ours_s = f["boundary/segments"][...]
        same_t = np.array_equal(canonical_triangles(tris), canonical_triangles(ours_t))
        same_s = np.array_equal(sorted_rows(conds), sorted_rows(ours_s))
        if not (same_t and same_s):
            print(line + "  DIFFERENT from pfem (triangles %s, boundary edges %s)" % (
                "same" if same_t else "differ", "same" if same_s else "differ"), file=out)
            out.flush()
            sys.exit(1)
        line += "  (equal to pfem's mesh and boundary)"
    print(line, file=out)
    out.flush()


if __name__ == "__main__":
    main()
