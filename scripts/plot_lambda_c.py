#!/usr/bin/env python3
"""Contour of lambda_C,max (largest eigenvalue of C = F^T F at each triangle's
Gauss point, /gauss/eig_C[:,0]) on the deformed mesh (/particles/x,
/mesh/triangles), the colour range fitted to the field (from min(1, smallest)
to the largest value) with the critical value 4 alpha^2 (alpha =
/boundary@alpha) marked on the colour bar, as a red line inside the range
or written at its end when the field stays below it; boundary segments
(/boundary/segments) in black.

    plot_lambda_c.py STATE.h5 -o fig.png            one state file
    plot_lambda_c.py RUNDIR|ARCHIVE.h5 --step critical -o fig.png
        a run folder or an archive (pfem archive): 'critical' = the last load
        step before the first lost boundary segment (or the last step that
        still has a mesh), 'last', or a step number. Segments lost at the
        next detection are drawn in red.

Off-screen (matplotlib Agg). One Gauss point per linear triangle, so the
field is drawn flat per triangle, as the paper's Figs. 8-11.
"""
import argparse

import numpy as np

import pfemplot
from pfemplot import plt


def plot(st, out, undeformed=False, lost=None, title=None):
    """Draw a pfem.Step; returns the colour limits (vmin, vmax) used, or None without a mesh."""
    x = st.X0 if undeformed else st.x
    tri = st.triangles
    lam = st.lambda_c_max
    alpha = st.alpha
    crit = 4 * alpha * alpha
    w = x[:, 0].max() - x[:, 0].min()
    h = x[:, 1].max() - x[:, 1].min()
    fig_h = 6.0
    fig_w = min(max(fig_h * w / max(h, 1e-9) + 1.8, 4.6), 10)
    fig, ax = plt.subplots(figsize=(fig_w, fig_h), dpi=110)
    clim = None
    if len(tri):
        clim = pfemplot.colour_range(lam, crit)
        pc = ax.tripcolor(x[:, 0], x[:, 1], tri, facecolors=lam, cmap="viridis", vmin=clim[0], vmax=clim[1],
                          edgecolors="none", zorder=pfemplot.Z_FIELD)
        pfemplot.lambda_colorbar(fig, pc, crit, ax=ax, shrink=0.85)
    pfemplot.segments(ax, x, st.segments, 0.8)
    if lost:
        pfemplot.lost_segments(ax, st, x, lost, "upper right")
    ax.plot(x[:, 0], x[:, 1], ",", color="0.3")
    ax.set_aspect("equal")
    ax.set_xlabel("X [mm] (reference)" if undeformed else "x [mm]")
    ax.set_ylabel("Y [mm] (reference)" if undeformed else "y [mm]")
    mx = float(lam.max()) if len(lam) else float("nan")
    ax.set_title(title or f"{st.scene.get('name', '')}: step {st.number}{' (undeformed)' if undeformed else ''}\n"
                 f"max $\\lambda_{{C,\\max}}$ = {mx:.3f}, $\\alpha$ = {alpha:g}, $4\\alpha^2$ = {crit:.3g}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return clim


def plot_pyvista(st, out, undeformed=False, lost=None):
    """The same picture rendered with pyvista (VTK) off-screen, from the
    Step's pyvista mesh and boundary lines (pfem.Step.to_pyvista)."""
    import pyvista as pv

    pv.OFF_SCREEN = True
    crit = 4 * st.alpha ** 2
    grid = st.to_pyvista()
    lines = st.boundary_lines()
    if undeformed:
        grid.points[:, :2] = st.X0
        lines.points[:, :2] = st.X0
    p = pv.Plotter(off_screen=True, window_size=(900, 900))
    if len(st.triangles):
        grid.cell_data["lambda_C_max"] = st.lambda_c_max
        lo, hi = pfemplot.colour_range(st.lambda_c_max, crit)
        note = f" (4 alpha^2 = {crit:.3g}{' above the range' if crit > hi else ''})"
        p.add_mesh(grid, scalars="lambda_C_max", clim=[lo, hi], cmap="viridis",
                   scalar_bar_args={"title": "lambda_C,max [-]" + note})
    if lines.n_lines:
        p.add_mesh(lines, color="black", line_width=2)
    if lost:
        ls = st.rows_of([e["ids"] for e in lost])
        p.add_mesh(pv.PolyData(grid.points, lines=np.column_stack([np.full(len(ls), 2), ls]).ravel()), color="red", line_width=5)
    p.view_xy()
    p.add_text(f"{st.scene.get('name', '')}: step {st.number}", font_size=10)
    p.screenshot(out)
    p.close()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("input", help="state file, run folder or archive")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--step", default="critical", help="run folder or archive: critical | last | N")
    ap.add_argument("--undeformed", action="store_true", help="draw on the reference positions X0")
    ap.add_argument("--auto-range", action="store_true", help="(the default now: the colour range always fits the field)")
    ap.add_argument("--backend", choices=["matplotlib", "pyvista"], default="matplotlib",
                    help="renderer (both off-screen; pyvista needs VTK's off-screen support)")
    a = ap.parse_args(argv)
    st, lost, _ = pfemplot.open_input(a.input, a.step)
    if a.backend == "pyvista":
        plot_pyvista(st, a.output, a.undeformed, lost)
        print(f"{a.output}: step {st.number}")
    else:
        clim = plot(st, a.output, a.undeformed, lost)
        print(f"{a.output}: step {st.number}" + (f", colour range {clim[0]:.4g}..{clim[1]:.4g}" if clim else ""))


if __name__ == "__main__":
    main()
