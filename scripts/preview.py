#!/usr/bin/env python3
"""Preview of a scene before running it: the particles, the first boundary
(the alpha shape `pfem detect` finds on them), the `[[bc]]` sets in colours
with a legend, and `pfem init`'s warnings in the title.

    preview.py SCENE.toml -o preview.png [--set KEY=VALUE ...]
    preview.py STEP-0000.h5 -o preview.png       an init state (pfem init's output)

For a scene, `pfem init` (with the --set overrides) and `pfem detect` run in a
temporary folder. For an init state, `pfem detect` runs on it, and the
warnings (which no state stores) come from `pfem init` of its stored scene
(`/scene@toml`; a `shape = "file"` scene reads the state's X0 instead of its
CSV). The binary is `pfemio.pfem_bin()`: $PFEM_BIN, else the repository's
release build, else its debug build.

Off-screen (matplotlib Agg); the image is --width x --height pixels
(default 1000 x 800).
"""
import argparse
import json
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np

import pfemio
import pfemplot
from pfemplot import plt

DPI = 100


def _pfem(*args, cwd=None):
    r = subprocess.run([pfemio.pfem_bin(), *map(str, args)], cwd=cwd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"preview: pfem {' '.join(map(str, args[:2]))} failed: {r.stderr.strip()}")
    return r


def _toml_value(v):
    """A Python value as TOML (the types of a stored scene)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML for {v!r}")


def _init_of_state(state, tmp):
    """`pfem init --json` of a state's stored scene in folder tmp: the same
    particles, sets and warnings (a file shape reads the state's X0)."""
    st = pfemio.pfem.read_step(state)
    text, x0 = st.attrs("/scene")["toml"], st.X0
    sets = []
    if 'shape = "file"' in text:
        # repr: the shortest text that reads back to the same double.
        (tmp / "x0.csv").write_text("x,y\n" + "".join(f"{float(p)!r},{float(q)!r}\n" for p, q in x0))
        sets = ["--set", 'particles.file="x0.csv"', "--set", "particles.origin=[0.0, 0.0]"]
    (tmp / "stored.toml").write_text(text)
    return _pfem("init", "stored.toml", "-o", "again.h5", "--json", *sets, cwd=tmp)


def prepare(source, sets=(), tmp=None):
    """Run init (for a scene) and detect in tmp. Returns (state dict of the
    detect output, the init report as a dict)."""
    source = Path(source).resolve()
    tmp = Path(tmp)
    tmp.mkdir(parents=True, exist_ok=True)
    if source.suffix == ".h5":
        init_state = source
        report = json.loads(_init_of_state(source, tmp).stdout)
    else:
        init_state = tmp / "init.h5"
        args = [a for kv in sets for a in ("--set", kv)]
        report = json.loads(_pfem("init", source, "-o", init_state, "--json", *args, cwd=tmp).stdout)
    _pfem("detect", init_state, "-o", tmp / "detect.h5", cwd=tmp)
    return pfemio.read_state(tmp / "detect.h5"), report


def _describe(bc):
    """`on = ...` of a [[bc]] entry and what it prescribes, for the legend."""
    on = bc.get("on")
    on = on if isinstance(on, str) else _toml_value(on)
    if "fix" in bc:
        what = "fix " + ", ".join(bc["fix"])
    elif "displace" in bc:
        what = "displace " + ", ".join(f"{k} = {v:g}" for k, v in bc["displace"].items())
    else:
        what = "affine"
    return f"{on}: {what}"


def figure(st, report, width=1000, height=800):
    """The preview figure of a detect state and its init report; returns
    (fig, ax)."""
    x = st["X0"]
    fig, ax = plt.subplots(figsize=(width / DPI, height / DPI), dpi=DPI, layout="constrained")
    ax.plot(x[:, 0], x[:, 1], ".", color="0.55", ms=2.5, label="particles", zorder=1)
    pfemplot.segments(ax, x, st.get("segments", np.zeros((0, 2), int)), 1.0)
    ax.plot([], [], "k-", lw=1.0, label="first boundary (alpha shape)")
    bcs = st["scene"].get("bc", [])
    colours = plt.get_cmap("tab10")
    for k, bc in enumerate(bcs):
        rows = st["sets"].get(f"bc{k}", np.zeros(0, int))
        # Later entries drawn smaller on top: where two overlap both show.
        ax.scatter(x[rows, 0], x[rows, 1], s=max(40 - 8 * k, 8), color=colours(k % 10), zorder=3 + k,
                   label=f"bc[{k}] {_describe(bc)} ({len(rows)})")
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    fig.legend(loc="outside lower center", ncols=2, fontsize=8)
    s = report.get("summary", {})
    head = (f"{s.get('name', '')}: {s.get('particles', len(x))} particles, alpha {st.get('alpha', 1.0):g}, "
            f"r = {st.get('r', float('nan')):g} mm, area {s.get('area', float('nan')):.6g} mm$^2$")
    warnings = s.get("warnings", [])
    lines = [head]
    if warnings:
        for w in warnings:
            lines += textwrap.wrap("warning: " + w, 130)
    else:
        lines.append("no warnings")
    ax.set_title("\n".join(lines), fontsize=8, loc="left", color="firebrick" if warnings else "black")
    return fig, ax


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("source", help="scene file (.toml) or init state (.h5)")
    ap.add_argument("-o", "--output", required=True, help="PNG to write")
    ap.add_argument("--set", action="append", default=[], dest="sets", metavar="KEY=VALUE",
                    help="override a scene key (a scene only), as pfem init --set")
    ap.add_argument("--width", type=int, default=1000, help="pixels")
    ap.add_argument("--height", type=int, default=800, help="pixels")
    a = ap.parse_args(argv)
    if a.sets and Path(a.source).suffix == ".h5":
        ap.error("--set applies to a scene file, not to a state")
    with tempfile.TemporaryDirectory(prefix="pfem-preview-") as tmp:
        st, report = prepare(a.source, a.sets, tmp)
    fig, _ = figure(st, report, a.width, a.height)
    fig.savefig(a.output, dpi=DPI)
    plt.close(fig)
    for w in report.get("summary", {}).get("warnings", []):
        print(f"warning: {w}", file=sys.stderr)
    print(a.output)


if __name__ == "__main__":
    main()
