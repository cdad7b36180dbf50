"""Reading pfem state files and run folders (h5py), and the separation analysis.

Two run-folder layouts are understood:

- `pfem run SCENE -o DIR [--keep-stages]`: DIR/step-NNNN.h5 (after project of
  step NNNN) and, with --keep-stages, DIR/stages/step-NNNN-{detect,mesh,solve}.h5;
- the Make pipelines (pipelines/*/Makefile): DIR/step-NNNN.h5 and
  DIR/step-NNNN-{detect,mesh,solve}.h5 side by side.

Timing convention of a step file (schemas/pfem-state-v1.json): /boundary in
step-NNNN.h5 is the boundary detected at the START of step NNNN, i.e. on the
positions at the END of step NNNN-1; /particles/x is the position at the END of
step NNNN. A run that stopped because the body came apart has no step file for
the step whose mesh did not connect the loads, but its detect file (kept stage
or Make output) holds the boundary that shows the loss; it is read too.

`separation(rundir)` returns the record `pfem separation RUNDIR --json` prints
(see `separation_py` for the fields); the Rust command is used when the binary
has it, the Python implementation otherwise.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import tomllib
from pathlib import Path

import h5py
import numpy as np

STEP_RE = re.compile(r"^step-(\d{4})\.h5$")
DETECT_RE = re.compile(r"^step-(\d{4})-detect\.h5$")


# ---------------------------------------------------------------- reading

def read_state(path, fields=None):
    """Read a state file into a dict of numpy arrays and attributes.

    Keys: 'step', 'stage', 'id', 'X0', 'x', 'F', 'scene' (dict), and when present
    'segments', 'stretch', 'continuum_stretch', 'lost', 'lost_stretch', 'gained',
    'gained_stretch', 'alpha', 'r', 'h_min', 'triangles', 'eig_C', 'sets' (dict
    name -> row indices).
    """
    out = {"path": str(path)}
    with h5py.File(path, "r") as f:
        out["step"] = int(f.attrs["step"])
        out["stage"] = _s(f.attrs["stage"])
        p = f["particles"]
        for k in ("id", "X0", "x", "F"):
            out[k] = p[k][()]
        out["scene"] = tomllib.loads(_s(f["scene"].attrs["toml"]))
        out["sets"] = {k: f["sets"][k][()] for k in f["sets"]} if "sets" in f else {}
        if "boundary" in f:
            b = f["boundary"]
            for k in ("segments", "stretch", "continuum_stretch", "lost", "lost_stretch", "gained", "gained_stretch", "kind"):
                if k in b:
                    out[k] = b[k][()]
            for k in ("alpha", "r", "h_min"):
                out[k] = float(b.attrs[k])
        if "mesh" in f and "triangles" in f["mesh"]:
            out["triangles"] = f["mesh/triangles"][()]
        if "gauss" in f and "eig_C" in f["gauss"]:
            out["eig_C"] = f["gauss/eig_C"][()]
    for k in ("lost", "gained", "segments", "triangles"):
        if k in out:
            out[k] = np.asarray(out[k]).reshape(-1, 3 if k == "triangles" else 2)
    return out


def _s(v):
    return v.decode() if isinstance(v, bytes) else str(v)


def step_files(rundir):
    """{step: path} of the step-NNNN.h5 files of a run folder."""
    d = Path(rundir)
    out = {}
    for p in d.iterdir():
        m = STEP_RE.match(p.name)
        if m:
            out[int(m.group(1))] = p
    return dict(sorted(out.items()))


def detect_files(rundir):
    """{step: path} of the detect outputs (Make layout or stages/ of pfem run)."""
    d = Path(rundir)
    out = {}
    for sub in (d, d / "stages"):
        if sub.is_dir():
            for p in sub.iterdir():
                m = DETECT_RE.match(p.name)
                if m:
                    out.setdefault(int(m.group(1)), p)
    return dict(sorted(out.items()))


def load_run(rundir):
    """All step states of a run folder, by step (step 0 = init), plus the detect
    state of a step that has no step file (where a run stopped), under key
    'stopped_detect' (or None)."""
    steps = {k: read_state(p) for k, p in step_files(rundir).items()}
    if not steps:
        raise SystemExit(f"{rundir}: no step-NNNN.h5 files")
    last = max(steps)
    det = detect_files(rundir)
    stopped = read_state(det[last + 1]) if (last + 1) in det else None
    return steps, stopped


def scene_kind(scene):
    """'shear' when a [[bc]] has an affine map, else 'tension'."""
    return "shear" if any("affine" in bc for bc in scene.get("bc", [])) else "tension"


def tan_gamma(scene):
    for bc in scene.get("bc", []):
        if "affine" in bc:
            return float(bc["affine"][0][1])
    return 0.0


def l_over_L(state):
    """The paper's l/L of a state (Fig. 7, 12-14): current height over initial
    height for tension; 1 + tan(gamma) (gamma the shear angle reached at this
    step, t = step/count) for shear."""
    sc = state["scene"]
    if scene_kind(sc) == "shear":
        t = state["step"] / float(sc["steps"]["count"])
        return 1.0 + t * tan_gamma(sc)
    x, X0 = state["x"], state["X0"]
    return float((x[:, 1].max() - x[:, 1].min()) / (X0[:, 1].max() - X0[:, 1].min()))


def vertical_stretch(state):
    """Current height over initial height of the particle set (single triangle)."""
    return l_over_L(dict(state, scene={"bc": []}))


# ---------------------------------------------------------------- geometry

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


def classify_lost(x_now, x_before, row_a, row_b, r):
    """Cause of the loss of segment (a, b) between two detections (SPEC §2, §6):

    - 'stretched': |h| > 2r now (no circle of radius r passes through both
      particles) and |h| <= 2r at the detection before;
    - 'particle_in_circle': each of the two circles holds some other particle
      strictly inside (eq. 6 fails for both orderings); blocking rows returned;
    - 'tie': neither (the CGAL-rule tie break of SPEC §2 dropped it: a particle
      exactly on a circle, or co-circular particles).
    """
    L = float(np.hypot(*(x_now[row_a] - x_now[row_b])))
    Lb = float(np.hypot(*(x_before[row_a] - x_before[row_b]))) if x_before is not None else float("nan")
    if L > 2 * r:
        return "stretched", [], L, Lb
    c = alpha_circle_centres(x_now[row_a], x_now[row_b], r)
    ins = [inside_circle(x_now, m, r, {row_a, row_b}) for m in c]
    if ins[0] and ins[1]:
        return "particle_in_circle", sorted(set(ins[0]) | set(ins[1])), L, Lb
    return "tie", [], L, Lb


# ---------------------------------------------------------------- separation

def pfem_bin():
    return os.environ.get("PFEM") or os.environ.get("PFEM_BIN") or "pfem"


def separation(rundir, pfem=None):
    """The separation record of a run: `pfem separation RUNDIR --json` when the
    binary has the command, else `separation_py`."""
    exe = pfem or pfem_bin()
    try:
        p = subprocess.run([exe, "separation", str(rundir), "--json"], capture_output=True, text=True, timeout=600)
        if p.returncode == 0 and p.stdout.strip().startswith("{"):
            rec = json.loads(p.stdout)
            rec.setdefault("source", "pfem separation")
            return _came_apart(_complete(rec, rundir), rundir)
    except (OSError, subprocess.TimeoutExpired, json.JSONDecodeError):
        pass
    return _came_apart(separation_py(rundir), rundir)


def _came_apart(rec, rundir):
    """The stage pipeline does not stop where `pfem run` does: its solve of a
    step whose mesh no longer joins the loads applies no load and sets
    /solution@came_apart = 1; report that step as `stopped_at`."""
    if rec.get("stopped_at") is None:
        rec["stopped_at"] = came_apart_step(rundir)
    return rec


def _complete(rec, rundir):
    """Fill the keys the scripts use beyond the documented `pfem separation`
    fields (X0_midpoint, first_gained, stopped_at, last_step) from the step
    files, without touching what the Rust command computed."""
    steps, stopped = load_run(rundir)
    s0 = steps[min(steps)]
    rows = _row_of(s0["id"])

    def x0mid(e):
        if "X0_midpoint" not in e and "ids" in e:
            a, b = rows[int(e["ids"][0])], rows[int(e["ids"][1])]
            e["X0_midpoint"] = [float(v) for v in (s0["X0"][a] + s0["X0"][b]) / 2]

    for st in rec.get("steps", []):
        for e in st.get("lost", []) + st.get("gained", []):
            x0mid(e)
    if rec.get("first_separation"):
        x0mid(rec["first_separation"])
    if "first_gained" not in rec:
        rec["first_gained"] = next((dict(e, step=st["step"]) for st in rec.get("steps", []) for e in st.get("gained", [])), None)
    rec.setdefault("stopped_at", stopped["step"] if stopped is not None else None)
    rec.setdefault("last_step", max(steps))
    return rec


def came_apart_step(rundir):
    """The first step whose solve found the body come apart, or None."""
    for k, p in sorted(step_files(rundir).items()):
        with h5py.File(p, "r") as f:
            if "solution" in f and int(f["solution"].attrs.get("came_apart", 0)) == 1:
                return k
    return None


def _row_of(ids):
    return {int(v): k for k, v in enumerate(ids)}


def _seg_lookup(state):
    """{(id_min, id_max): segment row} of a detected boundary."""
    ids = state["id"]
    out = {}
    for k, (a, b) in enumerate(state.get("segments", np.zeros((0, 2), int))):
        ia, ib = int(ids[a]), int(ids[b])
        out[(min(ia, ib), max(ia, ib))] = k
    return out


def separation_py(rundir):
    """Python implementation of `pfem separation RUNDIR --json`:

    {"alpha","r","critical_stretch","critical_lambda_C",
     "steps":[{"step","t","max_lambda_C","max_segment_stretch","triangles",
               "lost":[{"ids","stretch","stretch_before","length","diameter",
                        "cause","blocking_ids","continuum_stretch","midpoint"}],
               "gained":[{"ids","stretch","midpoint"}]}],
     "first_separation": {...lost entry..., "step"} or null,
     "first_gained": {...gained entry..., "step"} or null,
     "stopped_at": step whose mesh fell apart (no step file) or null}

    Step n's lost/gained come from the boundary detected at the start of step n
    (positions at the end of step n-1); 'stretch' is h/H there, 'stretch_before'
    at the detection before (positions at the end of step n-2).
    """
    steps, stopped = load_run(rundir)
    s0 = steps[min(steps)]
    count = int(s0["scene"]["steps"]["count"])
    det_states = {k: s for k, s in steps.items() if k > 0}
    if stopped is not None:
        det_states[stopped["step"]] = stopped
    alpha = r = None
    recs = []
    first = first_gained = None
    X0 = s0["X0"]
    for n in sorted(det_states):
        st = det_states[n]
        alpha, r = st["alpha"], st["r"]
        prev = steps.get(n - 1)  # its x = positions this boundary was detected on
        before = steps.get(n - 2)  # positions of the detection before
        x_now = prev["x"] if prev is not None else st["x"]
        x_before = before["x"] if before is not None else None
        rows = _row_of(st["id"])
        prev_segs = _seg_lookup(prev) if prev is not None and "segments" in prev else {}
        lost = []
        for (ia, ib), ls in zip(st.get("lost", []), st.get("lost_stretch", [])):
            a, b = rows[int(ia)], rows[int(ib)]
            cause, block, L, Lb = classify_lost(x_now, x_before, a, b, r)
            H = float(np.hypot(*(X0[a] - X0[b])))
            key = (min(int(ia), int(ib)), max(int(ia), int(ib)))
            cs = None
            if key in prev_segs and "continuum_stretch" in prev:
                cs = float(prev["continuum_stretch"][prev_segs[key]])
            e = {
                "ids": [int(ia), int(ib)],
                "stretch": float(ls),
                "stretch_before": (Lb / H) if x_before is not None else None,
                "length": L,
                "diameter": 2 * r,
                "cause": cause,
                "blocking_ids": [int(st["id"][k]) for k in block],
                "continuum_stretch": cs,
                "midpoint": [float(v) for v in (x_now[a] + x_now[b]) / 2],
                "X0_midpoint": [float(v) for v in (X0[a] + X0[b]) / 2],
            }
            lost.append(e)
        lost.sort(key=lambda e: (-e["stretch"], e["ids"]))
        gained = []
        for (ia, ib), gs in zip(st.get("gained", []), st.get("gained_stretch", [])):
            a, b = rows[int(ia)], rows[int(ib)]
            gained.append({
                "ids": [int(ia), int(ib)],
                "stretch": float(gs),
                "midpoint": [float(v) for v in (x_now[a] + x_now[b]) / 2],
                "X0_midpoint": [float(v) for v in (X0[a] + X0[b]) / 2],
            })
        has_step = n in steps
        eig = st.get("eig_C") if has_step else None
        rec = {
            "step": n,
            "t": n / count,
            "max_lambda_C": float(eig[:, 0].max()) if eig is not None and len(eig) else None,
            "max_segment_stretch": float(np.max(st["stretch"])) if len(st.get("stretch", [])) else None,
            "triangles": int(len(st["triangles"])) if has_step and "triangles" in st else None,
            "lost": lost,
            "gained": gained,
        }
        recs.append(rec)
        if first is None and lost:
            first = dict(lost[0], step=n)
        if first_gained is None and gained:
            first_gained = dict(gained[0], step=n)
    return {
        "source": "pfemio.separation_py",
        "alpha": alpha,
        "r": r,
        "critical_stretch": 2 * alpha if alpha else None,
        "critical_lambda_C": 4 * alpha * alpha if alpha else None,
        "steps": recs,
        "first_separation": first,
        "first_gained": first_gained,
        "stopped_at": stopped["step"] if stopped is not None else None,
        "last_step": max(steps),
    }


def segment_stretch_history(steps, ids):
    """h/H of the particle pair `ids` at the end of every step: {step: stretch}."""
    out = {}
    for k, s in steps.items():
        rows = _row_of(s["id"])
        a, b = rows[ids[0]], rows[ids[1]]
        out[k] = float(np.hypot(*(s["x"][a] - s["x"][b])) / np.hypot(*(s["X0"][a] - s["X0"][b])))
    return out


def main(argv=None):
    import argparse
    ap = argparse.ArgumentParser(description="Separation analysis of a run folder (JSON on stdout).")
    ap.add_argument("rundir")
    ap.add_argument("--python", action="store_true", help="use the Python implementation even if pfem has the command")
    ap.add_argument("--summary", action="store_true", help="only the first separation / gained and the stop")
    a = ap.parse_args(argv)
    rec = separation_py(a.rundir) if a.python else separation(a.rundir)
    if a.summary:
        rec = {k: rec.get(k) for k in ("alpha", "r", "critical_stretch", "critical_lambda_C", "first_separation", "first_gained", "stopped_at", "last_step", "source")}
    print(json.dumps(rec, indent=1))


if __name__ == "__main__":
    main()
