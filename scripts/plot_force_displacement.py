#!/usr/bin/env python3
"""Force-displacement curve of a run from its results table (`pfem results`).

Usage:
  pfem results RUN --csv > r.csv
  python scripts/plot_force_displacement.py r.csv -x top.uy -y top.ry -o fd.png
  python scripts/plot_force_displacement.py RUN -x top.uy -y top.ry -o fd.png   # calls pfem

SRC is a CSV file written by `pfem results --csv`, or a run folder or archive
(then `pfem results SRC --csv` is run; `--pfem` names the binary). -x and -y
name columns of the table (README, "Results"): a `[[bc]]` entry's prescribed
displacement `P.ux`/`P.uy` (mm) and reaction `P.rx`/`P.ry` (N/mm), or
`load_factor`, `energy`, `tool.fx`, ... Steps where either value is null
(empty) are left out.
"""

import argparse
import csv
import io
import subprocess
import sys
from pathlib import Path

UNITS = {"ux": "mm", "uy": "mm", "rx": "N/mm", "ry": "N/mm", "fx": "N/mm", "fy": "N/mm",
         "energy": "N mm/mm", "max_penetration": "mm", "load_factor": "-"}


def read_table(src, pfem="pfem"):
    """The results table as a list of dicts (None for empty fields)."""
    p = Path(src)
    if p.suffix == ".csv":
        text = p.read_text()
    else:
        text = subprocess.run([pfem, "results", str(p), "--csv"], check=True,
                              capture_output=True, text=True).stdout
    rows = list(csv.DictReader(io.StringIO(text)))
    return [{k: (float(v) if v != "" else None) for k, v in r.items()} for r in rows]


def label(col):
    unit = UNITS.get(col.rsplit(".", 1)[-1], "")
    return f"{col} ({unit})" if unit else col


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src", help="CSV of `pfem results --csv`, a run folder or an archive")
    ap.add_argument("-x", required=True, help="column on the x axis, e.g. top.uy")
    ap.add_argument("-y", required=True, help="column on the y axis, e.g. top.ry")
    ap.add_argument("-o", "--output", required=True, help="figure file (png, pdf, svg)")
    ap.add_argument("--pfem", default="pfem", help="the pfem binary (when SRC is not a CSV)")
    a = ap.parse_args(argv)
    rows = read_table(a.src, a.pfem)
    for c in (a.x, a.y):
        if rows and c not in rows[0]:
            sys.exit(f"{a.src}: no column {c!r} (columns: {', '.join(rows[0])})")
    pts = [(r[a.x], r[a.y]) for r in rows if r[a.x] is not None and r[a.y] is not None]
    if not pts:
        sys.exit(f"{a.src}: no step has both {a.x} and {a.y}")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5, 3.6))
    ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", ms=3)
    ax.set_xlabel(label(a.x))
    ax.set_ylabel(label(a.y))
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(a.output, dpi=150)
    print(f"{a.output}: {len(pts)} points")


if __name__ == "__main__":
    main()
