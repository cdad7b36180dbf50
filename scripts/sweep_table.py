#!/usr/bin/env python3
"""Markdown table of an alpha sweep: per run (folder or archive) the first
lost boundary segment (step, l/L, h/H, cause; marked when it was lost in the
detection where the body came apart) and the first new (gained) segment.

    sweep_table.py RUN [RUN ...] -o summary.md [--csv events.csv] [--results results.csv]

--csv also writes the sweep's separation events merged into one table, one
row per lost or gained segment of every run, with the run's alpha and path
in front (pfem.Run.separation_events). --results writes the runs' results
tables (`pfem results`, pfem.Run.results) merged into one: alpha and run in
front of the results columns, one row per step of every run (the runs of a
sweep share their scene's columns).
"""
import argparse
import csv
from pathlib import Path

import pfemio
from pfem.analysis import l_over_L


def row(run, sep):
    def lL(n):
        return f"{l_over_L(run.step(n - 1)):.3f}" if n - 1 in run.steps else "?"

    fs, fg = sep.get("first_separation"), sep.get("first_gained")
    meshed = [k for k in run.steps if k > 0 and len(run.step(k).triangles) > 0]
    stop = sep.get("stopped_at")
    lost = (f"step {fs['step']}, l/L {lL(fs['step'])}, h/H {fs['stretch']:.3f}, {fs['cause']}" if fs else "none")
    if fs and fs["step"] == stop:
        # lost with the mesh, not while the body held together (see the uniaxial README)
        lost += ", in the detection where the body came apart"
    gained = (f"step {fg['step']}, l/L {lL(fg['step'])}, h/H {fg['stretch']:.3f}, at X0 {fg['midpoint_x0']}" if fg else "none")
    maxlam = max((s["max_lambda_C"] or 0) for s in sep["steps"])
    return (f"| {sep['alpha']:g} | {2*sep['alpha']:g} | {4*sep['alpha']**2:.3g} | {lost} | {gained} | "
            f"{max(meshed) if meshed else '-'} | {stop if stop else '-'} | {maxlam:.3f} |")


def merged_events(runs_seps):
    """Rows (dicts) of every run's separation events, alpha and run first."""
    import pfem
    out = []
    for run, sep in runs_seps:
        for e in pfem.separation_events(sep):
            out.append({"alpha": sep["alpha"], "run": str(run.path), **{k: e[k].item() for k in e.dtype.names}})
    return out


def write_csv(path, cols, rows):
    """Write rows (dicts) atomically: a temporary beside the file, then renamed."""
    tmp = Path(path).with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


def merged_results(runs_seps):
    """(columns, rows) of every run's results table, alpha and run first;
    a missing value (NaN, or -1 in an integer column) is an empty field."""
    import math
    cols, out = None, []
    for run, sep in runs_seps:
        t = run.results()
        names = list(t.dtype.names)
        if cols is None:
            cols = ["alpha", "run"] + names
        elif cols[2:] != names:
            raise SystemExit(f"sweep_table.py: {run.path}: its results columns differ from the first run's")
        for r in t:
            row = {"alpha": sep["alpha"], "run": str(run.path)}
            for n in names:
                v = r[n].item()
                missing = (isinstance(v, float) and math.isnan(v)) or (t.dtype[n].kind == "i" and v == -1)
                row[n] = "" if missing else repr(v) if isinstance(v, float) else v
            out.append(row)
    return cols or ["alpha", "run"], out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rundirs", nargs="+", help="run folders or archives")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--csv", default=None, help="also write the merged separation events here")
    ap.add_argument("--results", default=None, help="also write the merged results tables here")
    a = ap.parse_args(argv)
    runs = [pfemio.open_run(rd) for rd in a.rundirs]
    seps = [r.separation() for r in runs]
    lines = ["| alpha | 2 alpha | 4 alpha^2 | first lost segment (detection step, l/L there, h/H, cause) | "
             "first new segment | last meshed step | run stopped at | max lambda_C |",
             "|---|---|---|---|---|---|---|---|"] + [row(r, s) for r, s in zip(runs, seps)]
    Path(a.output).write_text("\n".join(lines) + "\n")
    if a.csv:
        write_csv(a.csv, ["alpha", "run", "step", "event", "id_a", "id_b", "stretch", "cause"],
                  merged_events(zip(runs, seps)))
    if a.results:
        write_csv(a.results, *merged_results(zip(runs, seps)))


if __name__ == "__main__":
    main()
