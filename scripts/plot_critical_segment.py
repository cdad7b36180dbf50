#!/usr/bin/env python3
"""Stretch h/H of the critical boundary segment over the load steps, paper
Fig. 19. The critical segment is the run's first lost segment by stretch
(`pfem separation`: first_separation; its ids are a particle pair). Drawn
per step file (positions at the end of the step):

  h/H                  |x_a - x_b| / |X_a - X_b| of the pair
  sqrt(N . C N)        continuum stretch along the segment (N = H/|H|) in the
                       adjacent element (the mesh triangle holding both particles)
  sqrt(lambda_C,max)   of that element: the largest stretch anywhere in it
  (printed, not drawn: lambda_C_max_exact, the largest eigenvalue of C of
  the element's exact deformation from its three particles' X0 and x; the
  reported Gauss-point F = F_act F_old uses the projected F_old)
  2 alpha h_min / H    the alpha criterion: the segment leaves the alpha-shape
                       when h exceeds the alpha-circle diameter 2 r = 2 alpha h_min
                       (the paper says "reaching the critical value alpha"; in
                       terms of h/H with H = h_min the line is at 2 alpha).

The loss is detected at the step after the last drawn step where the pair is
still a segment (vertical dotted line). Also prints a JSON record.

    plot_critical_segment.py RUNDIR|ARCHIVE.h5 -o fig.png
"""
import argparse
import json
from pathlib import Path

import numpy as np

import pfemio
from pfem.analysis import element_of
from pfemplot import plt


def history(rundir):
    run = pfemio.open_run(rundir)
    sep = run.separation()
    f = sep.get("first_separation")
    if not f:
        raise SystemExit(f"{rundir}: no lost segment")
    ids = f["ids"]
    out = {"ids": ids, "loss_step": f["step"], "cause": f["cause"], "stretch_at_loss": f["stretch"],
           "alpha": sep["alpha"], "steps": []}
    for k in run.steps:
        if k == 0 or k >= f["step"]:
            continue
        st = run.step(k)
        X0, x = st.X0, st.x
        ra, rb = st.rows_of(ids)
        H = X0[ra] - X0[rb]
        h = x[ra] - x[rb]
        e = element_of(st, ra, rb)
        rec = {"step": k, "h_over_H": float(np.hypot(*h) / np.hypot(*H)), "H_over_hmin": float(np.hypot(*H) / st.h_min)}
        if e is not None:
            Fe = st.arrays["/gauss/F"][e]
            C = Fe.T @ Fe
            N = H / np.hypot(*H)
            v = st.arrays["/gauss/eig_vec"][e]
            Fv = Fe @ v
            ang_ref = np.degrees(np.arccos(min(1.0, abs(float(N @ v)) / np.hypot(*v))))
            ang_cur = np.degrees(np.arccos(min(1.0, abs(float(h @ Fv)) / (np.hypot(*h) * np.hypot(*Fv)))))
            t3 = st.triangles[e]
            Fx = np.column_stack([x[t3[1]] - x[t3[0]], x[t3[2]] - x[t3[0]]]) @ np.linalg.inv(
                np.column_stack([X0[t3[1]] - X0[t3[0]], X0[t3[2]] - X0[t3[0]]]))
            rec["lambda_C_max_exact"] = float(np.linalg.eigvalsh(Fx.T @ Fx)[-1])
            rec.update(element=e, lambda_C_max=float(st.lambda_c_max[e]), continuum=float(np.sqrt(N @ C @ N)),
                       angle_ref_deg=float(ang_ref), angle_cur_deg=float(ang_cur))
        out["steps"].append(rec)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rundir", help="run folder or archive")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--json", default=None, help="also write the record here")
    a = ap.parse_args(argv)
    h = history(a.rundir)
    s = h["steps"]
    k = [r["step"] for r in s]
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=100)
    ax.plot(k, [r["h_over_H"] for r in s], "o-", ms=3, label="segment $h/H$")
    ke = [r["step"] for r in s if "continuum" in r]
    ax.plot(ke, [r["continuum"] for r in s if "continuum" in r], "s--", ms=3, label=r"adjacent element $\sqrt{N\cdot CN}$")
    ax.plot(ke, [np.sqrt(r["lambda_C_max"]) for r in s if "continuum" in r], "^:", ms=3, label=r"adjacent element $\sqrt{\lambda_{C,\max}}$")
    crit = 2 * h["alpha"] / s[-1]["H_over_hmin"]
    ax.axhline(crit, color="r", lw=1, label=r"criterion $2\alpha\,h_{min}/H$ = %.3f" % crit)
    ax.plot([h["loss_step"]], [h["stretch_at_loss"]], "r*", ms=10, label="at its loss (detection of step %d): %.3f" % (h["loss_step"], h["stretch_at_loss"]))
    ax.axvline(h["loss_step"], color="0.5", ls=":", lw=1)
    ax.set_xlabel("load step")
    ax.set_ylabel("stretch [-]")
    ax.set_title(f"critical segment {h['ids']} (alpha = {h['alpha']:g}), lost: {h['cause']}", fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(a.output)
    txt = json.dumps(h, indent=1)
    if a.json:
        Path(a.json).write_text(txt)
    last = s[-1]
    print(json.dumps({k2: last.get(k2) for k2 in ("step", "h_over_H", "lambda_C_max", "lambda_C_max_exact", "continuum", "angle_ref_deg", "angle_cur_deg")}
                     | {"loss_step": h["loss_step"], "stretch_at_loss": h["stretch_at_loss"], "cause": h["cause"]}))


if __name__ == "__main__":
    main()
