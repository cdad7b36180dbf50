#!/usr/bin/env python3
"""Single triangle (paper Sec. 5, Fig. 6): lambda_C,max of the element against
its vertical stretch (current height / initial height), with the closed form
lambda_C,max = stretch^2 (F = diag(1, stretch)), the limit 4 alpha^2 and the
stretch 2 alpha where they cross.

    plot_triangle.py RUNDIR|ARCHIVE.h5 -o fig.png
"""
import argparse

import numpy as np

import pfemio
from pfem.analysis import height_stretch
from pfemplot import plt


def curve(rundir):
    """(stretch, lambda_C,max, alpha) per step >= 1 that has a triangle."""
    s, lam, alpha = [], [], None
    for st in pfemio.open_run(rundir):
        if st.number == 0 or len(st.lambda_c_max) == 0:
            continue
        s.append(height_stretch(st))
        lam.append(float(st.lambda_c_max.max()))
        alpha = st.alpha
    return np.array(s), np.array(lam), alpha


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rundir", help="run folder or archive")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args(argv)
    s, lam, alpha = curve(a.rundir)
    crit = 4 * alpha**2
    fig, ax = plt.subplots(figsize=(6, 4.2), dpi=110)
    ss = np.linspace(1, max(s.max(), 2 * alpha) * 1.02, 200)
    ax.plot(ss, ss**2, "-", color="0.7", lw=3, label=r"closed form $\lambda_{C,\max}=(h/H)^2$")
    ax.plot(s, lam, "o", ms=3.5, label="pfem, per load step")
    ax.axhline(crit, color="r", ls="--", label=r"$4\alpha^2$ = %.3g" % crit)
    ax.axvline(2 * alpha, color="r", ls=":", label=r"$h/H = 2\alpha$ = %.3g" % (2 * alpha))
    ax.plot([2 * alpha], [crit], "rx", ms=10)
    ax.set_xlabel("vertical stretch of the element h/H [-]")
    ax.set_ylabel(r"$\lambda_{C,\max}$ [-]")
    ax.set_title(rf"single triangle, $\alpha$ = {alpha:g}", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.output)
    below = s[lam <= crit]
    above = s[lam > crit]
    print(f"{a.output}: {len(s)} steps; lambda_C crosses {crit:g} between stretch "
          f"{below.max() if len(below) else float('nan'):.4f} and {above.min() if len(above) else float('nan'):.4f} (2 alpha = {2*alpha:g})")


if __name__ == "__main__":
    main()
