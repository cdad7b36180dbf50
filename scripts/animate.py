#!/usr/bin/env python3
"""GIF of a run with a rigid tool: lambda_C,max on the deformed workpiece and
the tool (pfemplot.draw_tool, as plot_tool.py) for a few evenly spaced steps
of a run folder or an archive (`pfem archive`; its steps read in place).
Every frame has the same axes (the union of every frame's window) and the
same colour range (fitted to the field over all frames, 4 alpha^2 marked on
the colour bar), and the colour bar is drawn; frames are --width pixels
wide (default 1000). Written with matplotlib's PillowWriter.

    animate.py RUNDIR|ARCHIVE.h5 -o run.gif [--frames 20] [--zoom HALFWIDTH] [--fps 4] [--width 1000]
"""
import argparse

import numpy as np
from matplotlib.animation import PillowWriter

import pfemio
import pfemplot
from pfemplot import draw_tool, plt

DPI = 100


def frames(run, n):
    """Up to n evenly spaced step numbers >= 1 (step 0 has no mesh and no tool pose)."""
    ks = [k for k in run.steps if k > 0]
    return sorted({ks[int(round(i))] for i in np.linspace(0, len(ks) - 1, min(n, len(ks)))})


def common_window(steps, zoom=None):
    """(xlim, ylim) holding every step's window (pfemplot.tool_limits)."""
    lims = [pfemplot.tool_limits(st, zoom if st.polygon is not None else None) for st in steps]
    return ((min(l[0][0] for l in lims), max(l[0][1] for l in lims)),
            (min(l[1][0] for l in lims), max(l[1][1] for l in lims)))


def render(src, out, n_frames=20, zoom=None, fps=4, width=1000):
    """Write the GIF; returns per frame (step, xlim, ylim, clim) as drawn."""
    run = pfemio.open_run(src)
    steps = [run.step(k) for k in frames(run, n_frames)]
    crit = 4 * steps[0].alpha ** 2
    clim = pfemplot.colour_range(np.concatenate([st.lambda_c_max for st in steps]), crit)
    (x0, x1), (y0, y1) = common_window(steps, zoom)
    # figure: the main axes with the window's aspect ratio, a colour bar on the right
    w_in = width / DPI
    ax_w = 0.72 * w_in
    h_in = min(max(ax_w * (y1 - y0) / (x1 - x0) + 1.0, 3.0), 1.2 * w_in)
    fig = plt.figure(figsize=(w_in, h_in), dpi=DPI)
    ax = fig.add_axes([0.09, 0.1, 0.72, 0.8])
    cax = fig.add_axes([0.86, 0.12, 0.025, 0.72])
    sm = plt.cm.ScalarMappable(norm=plt.Normalize(*clim), cmap="viridis")
    pfemplot.lambda_colorbar(fig, sm, crit, cax=cax)
    drawn = []
    w = PillowWriter(fps=fps)
    with w.saving(fig, out, dpi=DPI):
        for st in steps:
            ax.clear()
            draw_tool(ax, st, None, colorbar=False, clim=clim, limits=((x0, x1), (y0, y1)))
            ax.set_xlim(x0, x1)
            ax.set_ylim(y0, y1)
            mx = float(st.lambda_c_max.max()) if len(st.lambda_c_max) else float("nan")
            ax.set_title(f"step {st.number}: max $\\lambda_{{C,\\max}}$ = {mx:.2f} ($4\\alpha^2$ = {crit:.2f})", fontsize=10)
            drawn.append((st.number, ax.get_xlim(), ax.get_ylim(), ax.collections[0].get_clim() if ax.collections else None))
            w.grab_frame()
    plt.close(fig)
    return drawn


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rundir", help="run folder or archive")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--zoom", type=float, default=None, help="half-width (mm) of the window around the tool tip (the union over the frames is drawn)")
    ap.add_argument("--fps", type=float, default=4)
    ap.add_argument("--width", type=int, default=1000, help="frame width in pixels")
    a = ap.parse_args(argv)
    d = render(a.rundir, a.output, a.frames, a.zoom, a.fps, a.width)
    print(f"{a.output}: {len(d)} frames, steps {d[0][0]}..{d[-1][0]}")


if __name__ == "__main__":
    main()
