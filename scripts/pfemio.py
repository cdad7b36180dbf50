"""The scripts' and tests' reading helpers, on top of the package `pfem`
(python/src/pfem, installed into .venv by `make venv`; imported from the
source tree when it is not installed). New code should use the package:

    import pfem
    run = pfem.open("out/run")      # run folder or archive
    st = run.step(5)                # st.x, st.triangles, st.arrays["/gauss/F"], st.to_pyvista(), ...

What is left here: `read_state` / `load_run` (a state as a dict of arrays,
the form the tests and work_precision.py use; tensors always n x 2 x 2, as
the package reads them), the paper quantities on such dicts, and the command
line below (the pipelines' separation.json and `make summary`).

The pfem binary is `pfem_bin()`: $PFEM_BIN, else `pfem` on PATH, else the
repository's release build, else its debug build (pfem.find_binary).

    pfemio.py RUN [--summary]     separation record (JSON) of a run folder or
                                  archive; --summary: one line (RUN may also be
                                  a record written before, *.json)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
try:
    import pfem
except ImportError:  # not installed: the source tree
    sys.path.insert(0, str(ROOT / "python" / "src"))
    import pfem
from pfem.analysis import scene_kind, tan_gamma  # noqa: F401,E402 (re-exported)


def pfem_bin():
    """pfem.find_binary(), or exit with its message."""
    try:
        return pfem.find_binary()
    except pfem.BinaryError as e:
        raise SystemExit(str(e)) from None


def open_run(src):
    """pfem.open(src), or exit with the message naming the path."""
    try:
        return pfem.open(src)
    except pfem.PfemFileError as e:
        raise SystemExit(str(e)) from None


# ---------------------------------------------------------------- reading (dicts)

_BOUNDARY = ("segments", "stretch", "continuum_stretch", "lost", "lost_stretch", "gained", "gained_stretch", "kind")
_OTHER = (("triangles", "/mesh/triangles"), ("gauss_F", "/gauss/F"), ("eig_C", "/gauss/eig_C"),
          ("eig_vec", "/gauss/eig_vec"), ("polygon", "/contact/polygon"))


def as_dict(st: pfem.Step) -> dict:
    """A Step as a dict of arrays and attributes.

    Keys: 'path', 'step', 'stage', 'id', 'X0', 'x', 'F', 'scene' (dict), 'sets'
    (dict name -> row indices), and when present 'segments', 'stretch',
    'continuum_stretch', 'lost', 'lost_stretch', 'gained', 'gained_stretch',
    'kind', 'alpha', 'r', 'h_min' (/boundary), 'triangles', 'gauss_F'
    (/gauss/F), 'eig_C', 'eig_vec', 'polygon' (the tool, /contact/polygon),
    'contact' (its attributes), 'solution' (the attributes of /solution) and
    'bc_reaction'.
    """
    a = st.arrays
    out = {"path": str(st.file), "step": st.number, "stage": st.stage, "id": st.ids, "X0": st.X0, "x": st.x,
           "F": st.F, "scene": st.scene, "sets": st.sets}
    for k in _BOUNDARY:
        if f"/boundary/{k}" in a:
            out[k] = a[f"/boundary/{k}"]
    if st.has("boundary"):
        b = st.attrs("/boundary")
        for k in ("alpha", "r", "h_min"):
            out[k] = float(b[k])
    for key, name in _OTHER:
        if name in a:
            out[key] = a[name]
    if st.has("solution"):
        out["solution"] = st.attrs("/solution")
        if "/solution/bc_reaction" in a:
            out["bc_reaction"] = a["/solution/bc_reaction"]
    if st.has("contact"):
        out["contact"] = st.attrs("/contact")
    return out


def read_state(path) -> dict:
    """One state file as a dict (as_dict)."""
    return as_dict(pfem.read_step(path))


def step_files(rundir):
    """{step: path} of the step-NNNN.h5 files of a run folder."""
    return dict(open_run(rundir).files)


def load_run(src):
    """All step states of a run folder or an archive as dicts, by step (step
    0 = init), and the kept detect state of the step where the run stopped
    because the body came apart (or None): pfem.Run.stop_detection."""
    run = open_run(src)
    stop = run.stop_detection()
    return {k: as_dict(run.step(k)) for k in run.steps}, (as_dict(stop) if stop is not None else None)


def archive_steps(archive):
    """The step numbers an archive (`pfem archive`) holds."""
    return open_run(archive).steps


def extract(archive, step, out):
    """`pfem extract ARCHIVE --step STEP -o OUT`: one step of an archive as a state file."""
    return open_run(archive).extract(step, out)


def row_of(ids):
    """{particle id: row} of a state's /particles/id."""
    return {int(v): k for k, v in enumerate(ids)}


def element_of(st, ra, rb):
    """Row of the mesh triangle holding particle rows ra and rb, or None."""
    tri = st.get("triangles")
    if tri is None or not len(tri):
        return None
    k = np.nonzero((tri == ra).any(1) & (tri == rb).any(1))[0]
    return int(k[0]) if len(k) else None


# ---------------------------------------------------------------- paper quantities (dicts)

def l_over_L(state):
    """The paper's l/L of a state dict (pfem.analysis.l_over_L)."""
    sc = state["scene"]
    if scene_kind(sc) == "shear":
        return 1.0 + state["step"] / float(sc["steps"]["count"]) * tan_gamma(sc)
    x, X0 = state["x"], state["X0"]
    return float((x[:, 1].max() - x[:, 1].min()) / (X0[:, 1].max() - X0[:, 1].min()))


def vertical_stretch(state):
    """Current height over initial height of the particle set (single triangle)."""
    return l_over_L(dict(state, scene={"bc": []}))


def segment_stretch_history(steps, ids):
    """h/H of the particle pair `ids` at the end of every step: {step: stretch}."""
    out = {}
    for k, s in steps.items():
        rows = row_of(s["id"])
        a, b = rows[ids[0]], rows[ids[1]]
        out[k] = float(np.hypot(*(s["x"][a] - s["x"][b])) / np.hypot(*(s["X0"][a] - s["X0"][b])))
    return out


# ---------------------------------------------------------------- separation

def separation(run):
    """The record of `pfem separation RUN --json` (run folder or archive),
    pfem.Run.separation; exits with pfem's message when it fails."""
    try:
        return open_run(run).separation()
    except pfem.BinaryError as e:
        raise SystemExit(str(e)) from None


def summary(rec):
    """The first separation event of a record, in one line."""
    f = rec["first_separation"]
    lost = "none" if not f else (
        f"detection of step {f['step']}, ids {f['ids']}, h/H {f['stretch']:.4f} (before {f['stretch_before']:.4f}), "
        f"cause {f['cause']}, reference midpoint {[round(v, 3) for v in f['midpoint_x0']]}")
    stop = rec["stopped_at"]
    came = f"body came apart at step {stop}" if stop is not None else f"body did not come apart (run to step {rec['last_step']})"
    return f"alpha {rec['alpha']} | first lost segment: {lost} | {came}"


def main(argv=None):
    import argparse
    ap = argparse.ArgumentParser(description="Separation record of a run (JSON on stdout).")
    ap.add_argument("run", help="run folder or archive; with --summary also a record written before (*.json)")
    ap.add_argument("--summary", action="store_true", help="only the first separation and the stop, in one line")
    a = ap.parse_args(argv)
    rec = json.loads(Path(a.run).read_text()) if a.run.endswith(".json") else separation(a.run)
    print(summary(rec) if a.summary else json.dumps(rec, indent=1))


if __name__ == "__main__":
    main()
