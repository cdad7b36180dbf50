"""Shared figure code of the scripts: off-screen matplotlib (Agg), the input
of a figure (state file, run folder or archive), boundary segments, the
segments lost at the next detection, the alpha-circles of a segment, the
lambda_C,max colour range and bar, and the lambda_C,max contour with the
rigid tool (paper Figs. 16-18). States are pfem.Step objects.

    from pfemplot import plt      # pyplot on the Agg backend
"""
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

import pfemio  # noqa: E402  (makes `import pfem` work from the source tree)
import pfem  # noqa: E402
from pfem.analysis import pick_step  # noqa: E402

__all__ = ["plt", "open_input", "segments", "lost_segments", "alpha_circle_centres", "inside_circle", "draw_tool",
           "tool_tip", "colour_range", "lambda_colorbar", "LAMBDA_LABEL"]

LAMBDA_LABEL = r"$\lambda_{C,\max}$ [-]"
# z-order: field < boundary < tool < lost segments (the subject of a figure is never hidden)
Z_FIELD, Z_BOUNDARY, Z_TOOL, Z_LOST = 1, 2, 3, 5


def open_input(path, which="critical"):
    """(Step, lost segments or None, Run or None) of a figure's input: a
    state file (that state), or a run folder or an archive (its step
    `which`: critical | last | N, pfem.analysis.pick_step)."""
    p = Path(path)
    try:
        if p.is_file() and pfem.schema_of(p) == "pfem-state":
            return pfem.read_step(p), None, None
        run = pfem.open(p)
        st, lost = pick_step(run, which)
    except (pfem.PfemFileError, pfem.BinaryError) as e:
        raise SystemExit(str(e)) from None
    except KeyError as e:  # a step the run does not hold
        raise SystemExit(e.args[0]) from None
    return st, lost, run


def segments(ax, x, segs, lw, color="k"):
    """Boundary segments (rows into the positions x) as lines."""
    if len(segs):
        ax.add_collection(LineCollection(x[segs], colors=color, linewidths=lw, zorder=Z_BOUNDARY))


def lost_segments(ax, st, x, lost, loc):
    """The segments lost at the next detection (separation entries, by ids)
    in red, above everything else (the tool included), with a legend at loc."""
    rows = st.rows_of([e["ids"] for e in lost])
    ax.add_collection(LineCollection(x[rows], colors="red", linewidths=2.5, zorder=Z_LOST, label="lost at next detection"))
    ax.legend(loc=loc, fontsize=7)


def colour_range(values, crit):
    """(vmin, vmax) of a lambda_C,max colour scale that fits the field: from
    min(1, smallest value) (1 = undeformed) to the largest value; crit
    (4 alpha^2) is drawn on the bar only when it lies inside. A field
    without spread (every value the same) gets a range of 1 % around it;
    no values: (1, crit)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if not len(v):
        return 1.0, float(crit)
    lo, hi = min(1.0, float(v.min())), float(v.max())
    if hi - lo < 1e-9 * max(abs(hi), 1.0):
        hi = lo + 0.01 * max(abs(lo), 1.0)
    return lo, hi


def lambda_colorbar(fig, mappable, crit, ax=None, cax=None, **kw):
    """The lambda_C,max colour bar; 4 alpha^2 (crit) as a red line with a
    tick when it lies in the range, else written (red) at the end of the bar
    it lies beyond. Returns the colour bar."""
    cb = fig.colorbar(mappable, ax=ax, cax=cax, **kw)
    cb.set_label(LAMBDA_LABEL)
    lo, hi = mappable.get_clim()
    if lo <= crit <= hi:
        cb.ax.axhline(crit, color="red", lw=2)
        ticks = [t for t in cb.get_ticks() if lo <= t <= hi and abs(t - crit) > 0.06 * (hi - lo)]
        cb.set_ticks(ticks + [crit])
        cb.set_ticklabels([f"{t:g}" for t in ticks] + [r"$4\alpha^2$=%.3g" % crit])
    else:
        above = crit > hi
        cb.ax.text(0.5, 1.02 if above else -0.02, (r"$4\alpha^2$ = %.3g" % crit) + ("\n(above)" if above else "\n(below)"),
                   transform=cb.ax.transAxes, ha="center", va="bottom" if above else "top", color="red", fontsize=7)
    return cb


def alpha_circle_centres(xi, xj, r):
    """Centres m of the two circles of radius r through x_i and x_j (eqs. 1-5):
    h = x_i - x_j, n = (-h_y, h_x)/|h|, d = sqrt(r^2 - |h|^2/4),
    m = (x_i + x_j)/2 +- d n. None when |h| > 2r (no such circle)."""
    h = np.asarray(xi, float) - np.asarray(xj, float)
    L = math.hypot(h[0], h[1])
    if L > 2 * r:
        return None
    n = np.array([-h[1], h[0]]) / L
    d = math.sqrt(max(r * r - L * L / 4, 0.0))
    mid = (np.asarray(xi, float) + np.asarray(xj, float)) / 2
    return mid + d * n, mid - d * n


def inside_circle(x, m, r, skip, rel=1e-12):
    """Row indices k (not in skip) with |x_k - m| < r strictly (with a relative
    margin so that points on the circle, the grid's ties, do not count)."""
    d = np.hypot(x[:, 0] - m[0], x[:, 1] - m[1])
    k = np.nonzero(d < r * (1 - rel))[0]
    return [int(i) for i in k if i not in skip]


def tool_tip(st):
    """The tool vertex nearest to a particle."""
    P, x = st.polygon, st.x
    d = [np.min(np.hypot(*(x - p).T)) for p in P]
    return P[int(np.argmin(d))]


def tool_limits(st, zoom=None, pad=0.03):
    """(xlim, ylim) of a tool figure: the workpiece and the tool with a 3 %
    margin, or with zoom a square of that half-width around the tool tip."""
    if zoom:
        c = tool_tip(st)
        return (c[0] - zoom, c[0] + zoom), (c[1] - zoom, c[1] + zoom)
    P = np.vstack([st.x] + ([st.polygon] if st.polygon is not None else []))
    lo, hi = P.min(0), P.max(0)
    m = pad * (hi - lo).max()
    return (lo[0] - m, hi[0] + m), (lo[1] - m, hi[1] + m)


def draw_tool(ax, st, lost=None, zoom=None, colorbar=True, fig=None, clim=None, limits=None):
    """lambda_C,max (/gauss/eig_C[:,0]) on the deformed workpiece, colour
    range fitted to the field (colour_range; clim to give one), boundary
    segments in black, the tool (/contact/polygon) in grey, the lost
    segments in red above it; zoom: a square window of that half-width
    around the tool tip (limits: given (xlim, ylim) instead). Returns the
    tripcolor (or None)."""
    x, tri = st.x, st.triangles
    crit = 4 * st.alpha ** 2
    pc = None
    if len(tri):
        lo, hi = clim or colour_range(st.lambda_c_max, crit)
        pc = ax.tripcolor(x[:, 0], x[:, 1], tri, facecolors=st.lambda_c_max, cmap="viridis", vmin=lo, vmax=hi,
                          edgecolors="none", zorder=Z_FIELD)
        if colorbar:
            lambda_colorbar(fig or ax.figure, pc, crit, ax=ax, shrink=0.85)
    segments(ax, x, st.segments, 0.7)
    if lost:
        lost_segments(ax, st, x, lost, "lower left")
    ax.plot(x[:, 0], x[:, 1], ",", color="0.3", zorder=Z_BOUNDARY)
    if st.polygon is not None:
        ax.add_patch(Polygon(st.polygon, closed=True, facecolor="0.75", edgecolor="0.2", lw=1.0, alpha=0.9, zorder=Z_TOOL))
    ax.set_aspect("equal")
    xl, yl = limits or tool_limits(st, zoom)
    ax.set_xlim(*xl)
    ax.set_ylim(*yl)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    return pc
