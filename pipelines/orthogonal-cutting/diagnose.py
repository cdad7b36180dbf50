#!/usr/bin/env python3
"""What sets the chip thickness: the measurements of README.md's section
"What sets the chip thickness (measured)", on the step files of a run.

    diagnose.py RUN FIRST LAST [--lag N] [--figure OUT.png]

over the steps FIRST..LAST (each needs the step before it in RUN):

- velocity: the particles of the removed layer, their mean displacement
  relative to the tool over the `lag` steps before (default: one spacing of
  tool travel) divided by the time, in bins of h/4 above the tool tip (rows,
  bottom first) and one spacing in front of the rake face (columns), in
  units of V (vertical, then horizontal with +x towards the tool);
- growth: the step's plastic strain growth of each triangle, e_end - e_start
  (e_start: its own /transfer/eps_p of the step before when the triangle
  was in that mesh, else the mean of its particles' /particles/eps_p, as the
  solve starts it, docs/method.md §12.5), area-weighted in the same bins,
  and the fraction of the bins' triangles that are new each step;
- contact: the share of the force on the tool per h/4 above the tip and its
  centroid;
- added area: the triangles whose centroid lies in no triangle of the
  previous mesh (at the step-start positions), per step;
- volume: det F_old / J_e of the new triangles (J_e = sqrt(det b_e) of the
  history they start from);
- the angle from the tip of the first uncut-surface particle (from the
  left) with e >= 0.3.

--figure draws the chip of step LAST with each particle's velocity relative
to the tool (arrows, over the same lag) and its speed / V (colour).

The tool's polygon starts at its tip (vertex 0) and the rake face is x =
x_tip (scripts/orthogonal_cutting.py's conventions). Reads the HDF5 step
files with h5py; no plotting.
"""
import argparse
import glob
import os
import sys

import h5py
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "scripts"))
import orthogonal_cutting as oc  # noqa: E402
from pfemio import open_run  # noqa: E402

NX, NY = 10, 12


def areas(T, x):
    p = x[T]
    return 0.5 * ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1]))


def in_any(T, x, pts):
    """For each point, whether it lies in a triangle of positive area of T (closed test)."""
    a, b, q = x[T[:, 0]], x[T[:, 1]], x[T[:, 2]]
    det = (b[:, 0] - a[:, 0]) * (q[:, 1] - a[:, 1]) - (q[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    out = np.zeros(len(pts), bool)
    for i, p in enumerate(pts):
        l1 = ((b[:, 0] - p[0]) * (q[:, 1] - p[1]) - (q[:, 0] - p[0]) * (b[:, 1] - p[1])) / det
        l2 = ((q[:, 0] - p[0]) * (a[:, 1] - p[1]) - (a[:, 0] - p[0]) * (q[:, 1] - p[1])) / det
        out[i] = ((det > 0) & (l1 >= -1e-12) & (l2 >= -1e-12) & (1 - l1 - l2 >= -1e-12)).any()
    return out


def figure(files, g, k, lag, dt, path):
    """Particles of step k coloured by their speed relative to the tool / V, with arrows."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    cur, old = h5py.File(files[k], "r"), h5py.File(files[k - lag], "r")
    x, T, P = cur["particles/x"][:], cur["mesh/triangles"][:], cur["contact/polygon"][:]
    vel = (x - old["particles/x"][:] - (P[0] - old["contact/polygon"][0])) / (lag * dt) / g["V"]
    meshed = np.unique(T)
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.add_collection(PolyCollection(x[T], facecolors="none", edgecolors="0.8", linewidths=0.3))
    sp = np.hypot(vel[meshed, 0], vel[meshed, 1])
    sc = ax.scatter(x[meshed, 0], x[meshed, 1], c=sp, s=6, cmap="viridis", vmin=0.0, vmax=1.2)
    ax.quiver(x[meshed, 0], x[meshed, 1], vel[meshed, 0], vel[meshed, 1], sp, cmap="viridis", clim=(0.0, 1.2),
              angles="xy", scale_units="xy", scale=1.0 / (2.0 * g["s"]), width=0.002)
    ax.fill(P[:, 0], P[:, 1], color="0.6", alpha=0.6, lw=0)
    xt, yt = P[0]
    ax.plot([xt, xt - 3 * g["h"]], [yt, yt + 3 * g["h"]], "k--", lw=0.8)
    ax.set_xlim(xt - 4 * g["h"], xt + 0.5 * g["h"])
    ax.set_ylim(yt - g["h"], g["H"] + 3.5 * g["h"])
    ax.set_aspect("equal")
    ax.set_title(f"step {k}: velocity relative to the tool (arrow of V = 2 spacings), dashed: 45 deg", fontsize=9)
    fig.colorbar(sc, ax=ax, label="speed relative to the tool / V", shrink=0.8)
    fig.savefig(path, dpi=110)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run")
    ap.add_argument("first", type=int)
    ap.add_argument("last", type=int)
    ap.add_argument("--lag", type=int, help="steps of the displacement (default: one spacing of travel)")
    ap.add_argument("--figure", help="the velocity field of step LAST (PNG)")
    a = ap.parse_args(argv)
    files = {int(os.path.basename(f)[5:9]): f for f in glob.glob(os.path.join(a.run, "step-*.h5"))}
    g = oc.geometry(open_run(a.run).step(0).scene)
    s, h, V = g["s"], g["h"], g["V"]
    dt = float(open_run(a.run).step(0).scene["steps"]["duration"]) / g["count"]
    lag = a.lag or max(1, round(s / (V * dt)))
    shape = (NY, NX)
    vx, vy, nv = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    grow, garea, new_n, all_n = np.zeros(shape), np.zeros(shape), np.zeros(shape), np.zeros(shape)
    cbins, ctot = np.zeros(16), 0.0
    added, n_new, vol = 0.0, [], []
    phis = []
    for k in range(a.first, a.last + 1):
        cur, prev = h5py.File(files[k], "r"), h5py.File(files[k - 1], "r")
        x, xs = cur["particles/x"][:], prev["particles/x"][:]
        X0 = cur["particles/X0"][:]
        xr, yt = cur["contact/polygon"][0]
        layer = X0[:, 1] > g["y_tip"]
        # velocity relative to the tool over `lag` steps
        if k - lag in files:
            old = h5py.File(files[k - lag], "r")
            tip_old = old["contact/polygon"][0] if "contact/polygon" in old else np.array([g["x_tip0"], g["y_tip"]])
            shift = cur["contact/polygon"][0] - tip_old
            vel = (x - old["particles/x"][:] - shift) / (lag * dt)
            ix = np.floor((xr - x[:, 0]) / s).astype(int)
            iy = np.floor((x[:, 1] - yt) / h * 4).astype(int)
            ok = layer & (ix >= 0) & (ix < NX) & (iy >= 0) & (iy < NY)
            np.add.at(vx, (iy[ok], ix[ok]), vel[ok, 0])
            np.add.at(vy, (iy[ok], ix[ok]), vel[ok, 1])
            np.add.at(nv, (iy[ok], ix[ok]), 1.0)
        # plastic strain growth in the solve, new triangles
        T, Tp = cur["mesh/triangles"][:], prev["transfer/triangles"][:]
        key = {tuple(sorted(t)): i for i, t in enumerate(Tp)}
        ep_prev, nod = prev["transfer/eps_p"][:], prev["particles/eps_p"][:]
        e_start = np.empty(len(T))
        new = np.zeros(len(T), bool)
        for i, t in enumerate(T):
            j = key.get(tuple(sorted(t)))
            new[i] = j is None
            e_start[i] = nod[t].mean() if j is None else ep_prev[j]
        c = x[T].mean(1)
        ix = np.floor((xr - c[:, 0]) / s).astype(int)
        iy = np.floor((c[:, 1] - yt) / h * 4).astype(int)
        ok = (ix >= 0) & (ix < NX) & (iy >= 0) & (iy < NY)
        A = areas(T, x)
        np.add.at(grow, (iy[ok], ix[ok]), ((cur["gauss/eps_p"][:] - e_start) * A)[ok])
        np.add.at(garea, (iy[ok], ix[ok]), A[ok])
        np.add.at(new_n, (iy[ok], ix[ok]), new[ok].astype(float))
        np.add.at(all_n, (iy[ok], ix[ok]), 1.0)
        n_new.append(int(new.sum()))
        # volume of the new triangles' F_old against their history
        if new.any():
            L = prev["particles/log_be"][:][T[new]].mean(1)
            Fo = cur["gauss/F_old"][:][new]
            vol += list((Fo[:, 0] * Fo[:, 3] - Fo[:, 1] * Fo[:, 2]) / np.exp(0.5 * (L[:, 0] + L[:, 2] + L[:, 3])))
            # area the alpha shape added outside the previous mesh (step-start positions)
            Tn = T[new]
            out = ~in_any(prev["mesh/triangles"][:], xs, xs[Tn].mean(1))
            added += areas(Tn[out], xs).sum()
        # contact force per height above the tip
        f = cur["contact/force"][:]
        act = np.hypot(f[:, 0], f[:, 1]) > 0
        ib = np.clip(np.floor((x[act, 1] - yt) / h * 4).astype(int), 0, 15)
        np.add.at(cbins, ib, np.abs(f[act, 0]))
        ctot += np.abs(f[act, 0]).sum()
        # where the uncut surface starts to yield
        e = cur["particles/eps_p"][:]
        surf = (np.abs(X0[:, 1] - g["H"]) < 1e-9) & (x[:, 0] < xr) & (x[:, 1] < g["H"] + h)
        o = np.argsort(x[surf, 0])
        es, xsurf = e[surf][o], x[surf][o]
        if es.size and es.max() >= 0.3:
            p = xsurf[np.argmax(es >= 0.3)]
            phis.append(np.degrees(np.arctan2(p[1] - yt, xr - p[0])))
    if a.figure:
        figure(files, g, a.last, lag, dt, a.figure)
    n = a.last - a.first + 1
    np.set_printoptions(precision=3, suppress=True, linewidth=160)
    m = nv > 0
    print(f"steps {a.first}-{a.last}; bins: rows h/4 above the tip (bottom first), columns one spacing from the rake face")
    print(f"vertical velocity / V (displacement over {lag} steps, relative to the tool)")
    print(np.where(m, vy / np.maximum(nv, 1) / V, np.nan))
    print("horizontal velocity / V (+x towards the tool)")
    print(np.where(m, vx / np.maximum(nv, 1) / V, np.nan))
    print("plastic strain growth a step (area-weighted)")
    print(grow / np.maximum(garea, 1e-300))
    print("fraction of triangles new a step")
    print(new_n / np.maximum(all_n, 1))
    print(f"new triangles a step: median {np.median(n_new):g}")
    print("contact force share per h/4 above the tip:", np.round(cbins / ctot, 3) if ctot else "none",
          f"centroid {((cbins * (np.arange(16) + 0.5) / 4).sum() / ctot):.3f} h" if ctot else "")
    print(f"area added outside the previous mesh: {added / n:.5f} mm^2 a step (chip fed {h * V * dt:.5f})")
    if vol:
        r = np.asarray(vol)
        print(f"new triangles det F_old / J_e: median {np.median(r):.4f}, range {r.min():.3f}-{r.max():.3f}, "
              f"off by > 10 %: {(np.abs(r - 1) > 0.1).mean():.2f} of {r.size}")
    if phis:
        print(f"uncut surface starts to yield (e >= 0.3) at {np.mean(phis):.1f} +- {np.std(phis):.1f} deg from the tip")
    return 0


if __name__ == "__main__":
    sys.exit(main())
