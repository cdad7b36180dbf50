#!/usr/bin/env python3
"""Chip length and thickness over a turning pass (pipelines/turning, issue 14).

For every step file of a run folder or archive with a tool (/contact/polygon,
the tool at the end of the step): the chip is the particles of the mesh
(not free) that were in the layer the tool removes, reference radius
|X0 - c| > R_cut, and have been lifted off the original surface by more than
half a spacing, |x - c| > R0 + h/2 (c the shaft centre, R0 the shaft's outer
radius, R_cut = R0 - depth the radius the tool's tip cuts at). With the
tool's tip p0 (vertex --tip of the polygon) and the rake face p0 -> p1
(vertex --tip + 1), unit direction t and normal n pointing out of the tool:

- length L = max over the chip of t . (x - p0): how far the chip has run up
  the rake face (the chip's extent along it);
- thickness T = max over the chip of n . (x - p0) for the chip particles
  whose projection falls on the rake face (0 <= t . (x - p0) <= |p1 - p0|):
  the distance of the chip's back from the rake face;
- the chip ratio T / depth (the uncut chip thickness is the depth of cut).

Positions are particles, so both figures resolve to about a spacing.

    chip.py RUN --centre 0 0 --radius 6.0 --depth 0.3 --spacing 0.25 [--csv OUT.csv] [--plot OUT.png]

Prints one line (the last step's figures and the largest ones) and writes the
CSV (step, rotation_deg, n_chip, length, thickness) and the figure (length
and thickness against the tool's rotation).
"""
import argparse
import csv
import math
import sys

import numpy as np

from pfemio import open_run


def chip_of(st, centre, r0, r_cut, h, tip=0):
    """(n_chip, length, thickness) of one step (module doc)."""
    poly = np.asarray(st.arrays["/contact/polygon"], float)
    x, X0 = np.asarray(st.x, float), np.asarray(st.X0, float)
    tris = np.asarray(st.triangles, np.int64)
    meshed = np.zeros(len(x), bool)
    meshed[tris.ravel()] = True
    c = np.asarray(centre, float)
    chip = meshed & (np.hypot(*(X0 - c).T) > r_cut) & (np.hypot(*(x - c).T) > r0 + 0.5 * h)
    p0, p1 = poly[tip], poly[(tip + 1) % len(poly)]
    face = p1 - p0
    flen = float(np.hypot(*face))
    t = face / flen
    n = np.array([t[1], -t[0]])  # right of a -> b on a ccw polygon: out of the tool
    if not chip.any():
        return 0, 0.0, 0.0
    d = x[chip] - p0
    along, normal = d @ t, d @ n
    on_face = (along >= 0.0) & (along <= flen)
    length = float(max(along.max(), 0.0))
    thickness = float(normal[on_face].max()) if on_face.any() else 0.0
    return int(chip.sum()), length, thickness


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="run folder or archive")
    ap.add_argument("--centre", type=float, nargs=2, default=[0.0, 0.0])
    ap.add_argument("--radius", type=float, required=True, help="R0, the shaft's outer radius (mm)")
    ap.add_argument("--depth", type=float, required=True, help="depth of cut (mm)")
    ap.add_argument("--spacing", type=float, required=True, help="particle spacing h (mm)")
    ap.add_argument("--tip", type=int, default=0, help="polygon vertex of the tip; the rake face is tip -> tip+1")
    ap.add_argument("--csv")
    ap.add_argument("--plot")
    a = ap.parse_args(argv)
    run = open_run(a.run)
    r_cut = a.radius - a.depth
    rows = []
    tip0 = None
    for k in run.steps:
        st = run.step(k)
        if "/contact/polygon" not in st.arrays or "/mesh/triangles" not in st.arrays:
            continue
        poly = np.asarray(st.arrays["/contact/polygon"], float)
        p = poly[a.tip] - np.asarray(a.centre)
        ang = math.atan2(p[1], p[0])
        if tip0 is None:
            tip0 = ang
        rot = math.degrees(tip0 - ang)
        n, length, thick = chip_of(st, a.centre, a.radius, r_cut, a.spacing, a.tip)
        rows.append((k, rot, n, length, thick))
    if not rows:
        sys.exit(f"{a.run}: no step with a tool and a mesh")
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["step", "rotation_deg", "n_chip", "length", "thickness"])
            for r in rows:
                w.writerow([r[0], f"{r[1]:.6f}", r[2], f"{r[3]:.6e}", f"{r[4]:.6e}"])
    last = rows[-1]
    lmax = max(rows, key=lambda r: r[3])
    tmax = max(rows, key=lambda r: r[4])
    print(
        f"{a.run}: {len(rows)} steps, last step {last[0]} at {last[1]:.2f} deg: chip of {last[2]} particles, "
        f"length {last[3]:.3f} mm, thickness {last[4]:.3f} mm (ratio {last[4] / a.depth:.2f} to the depth {a.depth:g}); "
        f"longest {lmax[3]:.3f} mm at step {lmax[0]}, thickest {tmax[4]:.3f} mm at step {tmax[0]}"
    )
    if a.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        r = np.array([row[1:] for row in rows], float)
        fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
        ax.plot(r[:, 0], r[:, 2], label="length L (along the rake face)")
        ax.plot(r[:, 0], r[:, 3], label="thickness T (normal to the rake face)")
        ax.axhline(a.depth, color="grey", ls="--", lw=0.8, label=f"depth of cut {a.depth:g}")
        ax.set_xlabel("tool rotation (deg)")
        ax.set_ylabel("mm")
        ax.set_title(f"chip over the pass, h = {a.spacing:g}", fontsize=10)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(a.plot)
        print(a.plot)


if __name__ == "__main__":
    main()
