#!/usr/bin/env python3
"""Orthogonal cutting against its closed form (pipelines/orthogonal-cutting, issue 16).

Rake angle 0, frictionless, rigid-perfectly plastic (Merchant, Lee-Shaffer):
shear angle phi = 45 deg, chip thickness t_c = h (the uncut thickness), cutting
force F_c = 2 k h per unit width (k = yield_stress / sqrt 3, plane strain),
thrust force F_t = 0 (docs: pipelines/orthogonal-cutting/README.md).

Reads a run folder or archive (package `pfem`) of a scene with a `[tool]`
whose polygon starts at the tip (vertex 0), whose rake face is the edge from
the last vertex down to the tip (x = const, the body on its -x side) and which
moves in -x. Per step it writes:

- travel: how far the tool has moved (|x_tip - x_tip,0|), and travel / h;
- fc, ft: the force of the body on the tool (`tool.fx`, `tool.fy` of
  `pfem results`), in N/mm; fc / (2 k h);
- n_chip: the chip particles: meshed, in the layer the tool removes
  (X0_y > y_tip) and lifted off the uncut surface, y > H + s/2 (H the top of
  the strip, s the spacing);
- thickness (geometric): in a band of the chip along the rake face, from
  `band_lo = H + h` (above the chip's root) to `band_hi = min(H + 2 h, chip
  top - h)` (the chip made last, and below the chip's free end), the largest distance of a chip particle from the
  rake face, `max (x_rake - x)`, divided by the same extent of the uncut layer
  in the reference (`H - min X0_y` of the layer: the particle rows the tool
  removes), times h. Particles are the body's boundary (the alpha shape runs
  through them), so both extents are measured the same way and their ratio
  is the chip thickness ratio t_c / h. Empty (NaN) until the band is at least
  a spacing long;
- thickness_v (kinematic): mass conservation of a steady chip, t_c = h V / w,
  V the cutting speed and w the mean speed of the band's chip particles
  relative to the tool, both over the last spacing of tool travel: t_c = h
  |d_tool| / mean |d_i - d_tool|, d_i the displacement of particle i (same
  row, particles keep their rows) and d_tool the tool's over the `lag` =
  round(s / travel per step) steps before (at least 1). Independent of the
  particle resolution and of how the chip curls, and of time (so a
  quasi-static run has it too). Not from `/particles/v`: the Bossak velocity
  of a step oscillates from step to step, and the mean of |v| is biased up
  by that noise (measured on the reduced run at 140 steps: V / mean|v| gave
  1.06 +- 0.50, the displacement over a spacing of travel 1.30 +- 0.12);
  NaN until `lag` steps exist;
- phi_deg: the shear-plane angle, from the plastic strain increment of the
  step: particles present in this step and the one before, `d = eps_p(now)
  - eps_p(before)` at the particles (`/particles/eps_p`, the projection of
  the Gauss points'), over the primary shear zone: more than a spacing in
  front of the rake face (which leaves out the layer sheared along the rake
  face), above the tip line, below the top surface H + s, and between h/4
  and 1.5 h from the tip (near the tip every direction is close); phi is the
  d-weighted median, over the particles with d >= d_max / 2 there, of their
  direction from the tip against the cutting direction, atan2(y - y_tip,
  x_rake - x). NaN without a plastic increment.

Steady state: the means and standard deviations over travel >= --steady-from
(in h, default 2) are printed with the closed-form values; --json writes them.

    orthogonal_cutting.py RUN [--csv OUT.csv] [--json OUT.json] [--force-plot F.png]
        [--chip-plot C.png] [--stages 4] [--steady-from 2]
    orthogonal_cutting.py RUN --figure force|chip -o OUT.png     (the Makefile's figures)

The geometry (H, h, s, V, k) is read from the run's resolved scene: H the
top of the particle rectangle, y_tip the tool's vertex 0, h = H - y_tip,
s = particles.spacing, V = |translate_x| / duration, k = yield_stress / sqrt 3.
"""
import argparse
import csv
import json
import math
import sys

import numpy as np

from pfemio import open_run

COLUMNS = ("step", "travel", "travel_over_h", "fc", "ft", "fc_over_2kh", "n_chip", "thickness", "thickness_v",
           "ratio", "ratio_v", "phi_deg")


def geometry(scene):
    """Dict of the closed-form inputs from the resolved scene (module doc)."""
    p, m, t, steps = scene["particles"], scene["material"], scene["tool"], scene["steps"]
    top = float(p.get("origin", [0.0, 0.0])[1]) + float(p["height"])
    tip = np.asarray(t["polygon"][0], float)
    h = top - tip[1]
    k = float(m["yield_stress"]) / math.sqrt(3.0)
    tx = float(t.get("translate", [0.0, 0.0])[0])
    dur = steps.get("duration")
    if dur is None and steps.get("dt") is not None:
        dur = float(steps["dt"]) * int(steps["count"])
    speed = abs(tx) / float(dur) if dur else float("nan")
    return {"H": top, "y_tip": float(tip[1]), "x_tip0": float(tip[0]), "h": h, "s": float(p["spacing"]),
            "k": k, "force": 2.0 * k * h, "V": speed, "count": int(steps["count"])}


def chip_of(st, g, x_rake, before=None, tool_shift=None):
    """(n_chip, thickness, thickness_v) of one step (module doc); `before` the
    step `lag` steps back and `tool_shift` the tool's displacement since then
    (thickness_v is NaN without them)."""
    x, X0 = np.asarray(st.x, float), np.asarray(st.X0, float)
    tris = np.asarray(st.triangles, np.int64)
    meshed = np.zeros(len(x), bool)
    if tris.size:
        meshed[tris.ravel()] = True
    layer = X0[:, 1] > g["y_tip"]
    chip = meshed & layer & (x[:, 1] > g["H"] + 0.5 * g["s"])
    n = int(chip.sum())
    if n == 0:
        return 0, math.nan, math.nan
    top = float(x[chip, 1].max())
    lo, hi = g["H"] + g["h"], min(g["H"] + 2.0 * g["h"], top - g["h"])
    if hi - lo < g["s"]:
        return n, math.nan, math.nan
    band = chip & (x[:, 1] >= lo) & (x[:, 1] <= hi)
    if not band.any():
        return n, math.nan, math.nan
    layer_extent = g["H"] - float(X0[layer, 1].min())
    thick = float((x_rake - x[band, 0]).max()) / layer_extent * g["h"]
    thick_v = math.nan
    if before is not None and len(before.x) == len(x):
        rel = x[band] - np.asarray(before.x, float)[band] - np.asarray(tool_shift, float)
        w = float(np.hypot(rel[:, 0], rel[:, 1]).mean())
        if w > 0.0:
            thick_v = g["h"] * float(np.hypot(*tool_shift)) / w
    return n, thick, thick_v


def shear_angle(st, before, g, x_rake):
    """Shear-plane angle in degrees from the step's plastic strain increment (module doc)."""
    if before is None or "/particles/eps_p" not in st.arrays or "/particles/eps_p" not in before.arrays:
        return math.nan
    ids_now, ids_b = np.asarray(st.ids), np.asarray(before.ids)
    e_now = np.asarray(st.arrays["/particles/eps_p"], float)
    e_b = dict(zip(ids_b.tolist(), np.asarray(before.arrays["/particles/eps_p"], float).tolist()))
    d = np.array([e_now[i] - e_b.get(int(p), 0.0) for i, p in enumerate(ids_now)])
    x = np.asarray(st.x, float)
    dx, dy = x_rake - x[:, 0], x[:, 1] - g["y_tip"]
    r = np.hypot(dx, dy)
    zone = (dx > g["s"]) & (dy > 0.0) & (x[:, 1] < g["H"] + g["s"]) & (r > 0.25 * g["h"]) & (r < 1.5 * g["h"])
    if not zone.any() or d[zone].max() <= 0.0:
        return math.nan
    sel = zone & (d >= 0.5 * d[zone].max())
    ang, w = np.degrees(np.arctan2(dy[sel], dx[sel])), d[sel]
    order = np.argsort(ang)
    cum = np.cumsum(w[order])
    return float(ang[order][np.searchsorted(cum, 0.5 * cum[-1])])  # the d-weighted median


def table(run):
    """(geometry, rows) of a run: one dict per step (COLUMNS)."""
    steps = run.steps
    g = geometry(run.step(steps[0]).scene)
    res = {int(r["step"]): r for r in run.results()}
    tx = float(np.asarray(run.step(steps[0]).scene["tool"].get("translate", [0.0, 0.0]))[0])
    lag = max(1, round(g["s"] / (abs(tx) / g["count"]))) if tx else 1
    rows, before, kept = [], None, {}
    for k in steps:
        st = run.step(k)
        poly = np.asarray(st.arrays["/contact/polygon"], float) if k > 0 else None
        kept[k] = (st, poly)
        kept.pop(k - lag - 1, None)
        if k == 0:
            before = st
            continue
        x_rake = float(poly[0, 0])
        travel = abs(x_rake - g["x_tip0"])
        back = kept.get(k - lag)
        if back is not None and back[1] is None:  # step 0: the tool at its start
            back = (back[0], np.asarray(st.scene["tool"]["polygon"], float))
        if back is not None:
            n, thick, thick_v = chip_of(st, g, x_rake, back[0], poly[0] - back[1][0])
        else:
            n, thick, thick_v = chip_of(st, g, x_rake)
        r = res.get(k)
        fc = float(r["tool.fx"]) if r is not None else math.nan
        ft = float(r["tool.fy"]) if r is not None else math.nan
        rows.append({"step": k, "travel": travel, "travel_over_h": travel / g["h"], "fc": fc, "ft": ft,
                     "fc_over_2kh": fc / g["force"], "n_chip": n, "thickness": thick, "thickness_v": thick_v,
                     "ratio": thick / g["h"], "ratio_v": thick_v / g["h"],
                     "phi_deg": shear_angle(st, before, g, x_rake)})
        before = st
    return g, rows


def steady(g, rows, start):
    """Means and standard deviations of the steady part (travel >= start h)."""
    out = {"steady_from_h": start, "closed_form": {"fc": g["force"], "ft": 0.0, "ratio": 1.0, "phi_deg": 45.0},
           "k": g["k"], "h": g["h"], "spacing": g["s"]}
    part = [r for r in rows if r["travel_over_h"] >= start]
    out["steps"] = [part[0]["step"], part[-1]["step"]] if part else []
    for key in ("fc", "ft", "fc_over_2kh", "ratio", "ratio_v", "phi_deg"):
        v = np.array([r[key] for r in part], float)
        v = v[np.isfinite(v)]
        out[key] = {"mean": float(v.mean()), "std": float(v.std()), "n": int(v.size)} if v.size else None
    return out


def write_csv(rows, path):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if isinstance(r[k], float) and not math.isfinite(r[k]) else r[k]) for k in COLUMNS})


def force_plot(g, rows, summary, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = np.array([r["travel_over_h"] for r in rows])
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    ax.plot(t, [r["fc"] for r in rows], "-", color="C0", label="cutting force $F_c$ (tool.fx)")
    ax.plot(t, [r["ft"] for r in rows], "-", color="C1", label="thrust force $F_t$ (tool.fy)")
    ax.axhline(g["force"], color="k", ls="--", lw=1, label=f"$2kh$ = {g['force']:.1f} N/mm")
    ax.axhspan(0.9 * g["force"], 1.1 * g["force"], color="0.85", zorder=0, label="$2kh \\pm 10\\%$")
    ax.axvline(summary["steady_from_h"], color="0.5", ls=":", lw=1)
    ax.set_ylabel("force on the tool (N/mm)")
    ax.legend(fontsize=8, loc="best")
    bx.plot(t, [r["ratio"] for r in rows], ".-", color="C2", label="$t_c/h$, geometric (rake-face distance)")
    bx.plot(t, [r["ratio_v"] for r in rows], ".-", color="C3", label="$t_c/h$, kinematic ($V/w$)")
    bx.axhline(1.0, color="k", ls="--", lw=1, label="closed form 1")
    bx.axhspan(0.9, 1.1, color="0.85", zorder=0)
    bx.axvline(summary["steady_from_h"], color="0.5", ls=":", lw=1)
    bx.set_xlabel("tool travel / h")
    bx.set_ylabel("chip thickness ratio")
    bx.legend(fontsize=8, loc="best")
    fig.suptitle(f"orthogonal cutting, rake 0, frictionless, h = {g['h']:g} mm, spacing {g['s']:g} mm")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def chip_plot(run, g, stages, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    steps = [k for k in run.steps if k > 0]
    pick = sorted({steps[min(len(steps) - 1, round(i * (len(steps) - 1) / max(stages - 1, 1)))]
                   for i in range(stages)})
    states = [run.step(k) for k in pick]
    emax = max(float(np.asarray(s.arrays["/gauss/eps_p"]).max(initial=0.0)) for s in states)
    fig, axs = plt.subplots(1, len(states), figsize=(3.6 * len(states), 4.2), squeeze=False)
    pc = None
    for ax, st in zip(axs[0], states):
        x, T = np.asarray(st.x, float), np.asarray(st.triangles, np.int64)
        e = np.asarray(st.arrays["/gauss/eps_p"], float)
        pc = PolyCollection(x[T], array=e, cmap="viridis", edgecolors="none")
        pc.set_clim(0.0, emax)
        ax.add_collection(pc)
        P = np.asarray(st.arrays["/contact/polygon"], float)
        ax.fill(P[:, 0], P[:, 1], color="0.6", alpha=0.6, lw=0)
        xt, yt = P[0]
        ax.plot([xt, xt - 3 * g["h"]], [yt, yt + 3 * g["h"]], "w--", lw=0.8)  # 45 deg through the tip
        ax.set_xlim(xt - 4 * g["h"], xt + 1.5 * g["h"])
        ax.set_ylim(g["y_tip"] - 2 * g["h"], g["H"] + 5 * g["h"])
        ax.set_aspect("equal")
        ax.set_title(f"step {st.number}, travel {abs(xt - g['x_tip0']) / g['h']:.2f} h", fontsize=9)
    fig.colorbar(pc, ax=axs[0].tolist(), label="equivalent plastic strain $e$ (Gauss points)", shrink=0.8)
    fig.savefig(path, dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="run folder or archive")
    ap.add_argument("--csv", help="per-step table (COLUMNS)")
    ap.add_argument("--json", help="the steady-state summary as JSON")
    ap.add_argument("--force-plot", help="force and chip ratio against travel (PNG)")
    ap.add_argument("--chip-plot", help="the chip with eps_p at --stages steps (PNG)")
    ap.add_argument("--stages", type=int, default=4)
    ap.add_argument("--steady-from", type=float, default=2.0, help="steady part: travel >= this many h")
    ap.add_argument("--figure", choices=("force", "chip"), help="with -o: which figure -o is (the pipelines' FIG rule)")
    ap.add_argument("-o", dest="out", help="the --figure to draw (PNG)")
    a = ap.parse_args(argv)
    run = open_run(a.run)
    g, rows = table(run)
    summ = steady(g, rows, a.steady_from)
    if a.csv:
        write_csv(rows, a.csv)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(summ, f, indent=1)
    if a.out and not a.figure:
        ap.error("-o needs --figure force|chip")
    force_out = a.force_plot or (a.out if a.figure == "force" else None)
    chip_out = a.chip_plot or (a.out if a.figure == "chip" else None)
    if force_out:
        force_plot(g, rows, summ, force_out)
    if chip_out:
        chip_plot(run, g, a.stages, chip_out)

    def fmt(key, unit=""):
        s = summ[key]
        return "n/a" if s is None else f"{s['mean']:.4g} +- {s['std']:.2g}{unit} ({s['n']} steps)"
    print(f"steady (travel >= {a.steady_from} h, steps {summ['steps']}): Fc {fmt('fc', ' N/mm')} "
          f"= {fmt('fc_over_2kh')} x 2kh ({g['force']:.2f}); Ft {fmt('ft', ' N/mm')}; "
          f"t_c/h {fmt('ratio')} (geometric), {fmt('ratio_v')} (kinematic); phi {fmt('phi_deg', ' deg')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
