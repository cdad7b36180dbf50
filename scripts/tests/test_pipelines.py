"""The paper's examples in reduced size (pipelines/*): closed forms, the
geometry of every lost segment re-checked by brute force, where the punched
strip tears, and the Make pipeline against `pfem run`.

The binary is $PFEM_BIN (default target/debug/pfem). Runs go to a temporary
folder; each test runs in a few seconds with the debug build.
"""
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))
import pfemio  # noqa: E402

PFEM = os.environ.get("PFEM_BIN", str(ROOT / "target" / "debug" / "pfem"))
PIPE = ROOT / "pipelines"

# Reduced sizes of the examples (the SMALL=1 values of their Makefiles, or close).
SMALL = {
    "uniaxial-tension": ["--set", "particles.spacing=1.0", "--set", "steps.count=9"],
    "simple-shear": ["--set", "particles.spacing=1.0", "--set", "steps.count=12"],
    "punched-strip": ["--set", "particles.spacing=0.5", "--set", "steps.count=20"],
}


def run(example, out, extra=()):
    cmd = [PFEM, "run", str(PIPE / example / "scene.toml"), "-o", str(out), "--keep-stages", "-q", *extra]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("runs")
    out = {ex: run(ex, base / ex, args) for ex, args in SMALL.items()}
    out["uniaxial-tension-0.9"] = run("uniaxial-tension", base / "ut09", SMALL["uniaxial-tension"] + ["--set", "alpha_shape.alpha=0.9"])
    return out


# ------------------------------------------------------------ single triangle

def test_single_triangle_crosses_at_two_alpha(tmp_path):
    d = run("single-triangle", tmp_path / "tri", ["--set", "steps.count=20"])
    steps, _ = pfemio.load_run(d)
    alpha = steps[1]["alpha"]
    s, lam = [], []
    for k in sorted(steps):
        st = steps[k]
        if k == 0:
            continue
        x, X0 = st["x"], st["X0"]
        top = int(np.argmax(X0[:, 1]))
        stretch = (x[top, 1] - x[:, 1].min()) / (X0[top, 1] - X0[:, 1].min())
        # closed form: F = diag(1, s) (bottom fixed, top node above the base's middle), lambda_C,max = s^2
        assert st["eig_C"].shape == (1, 2)
        assert abs(st["eig_C"][0, 0] - stretch**2) <= 1e-9 * stretch**2, (k, st["eig_C"], stretch)
        assert abs(st["eig_C"][0, 1] - 1.0) <= 1e-9
        s.append(stretch)
        lam.append(st["eig_C"][0, 0])
    s, lam = np.array(s), np.array(lam)
    assert s.max() > 2 * alpha, "the run must go past the critical stretch"
    crit = 4 * alpha**2
    i = int(np.nonzero(s > 2 * alpha)[0][0])  # first step past 2 alpha
    assert i > 0 and s[i - 1] <= 2 * alpha < s[i]
    assert lam[i - 1] <= crit < lam[i], "lambda_C crosses 4 alpha^2 in the same step interval as h/H crosses 2 alpha"
    assert np.all((lam > crit) == (s > 2 * alpha))


# ------------------------------------------------------------ lost segments

def brute_circles(xi, xj, r):
    """Both circles of radius r through x_i, x_j, from eqs. (1)-(5) with the
    two orderings (i, j) and (j, i)."""
    out = []
    for p, q in ((xi, xj), (xj, xi)):
        h = p - q
        hn = math.sqrt(h[0] ** 2 + h[1] ** 2)
        n = np.array([-h[1], h[0]]) / hn
        d = math.sqrt(r * r - hn * hn / 4)
        out.append((p + q) / 2 + d * n)
    return out


def raw(path):
    with h5py.File(path, "r") as f:
        return {
            "id": f["particles/id"][()],
            "x": f["particles/x"][()],
            "X0": f["particles/X0"][()],
            "r": float(f["boundary"].attrs["r"]) if "boundary" in f else None,
            "lost": f["boundary/lost"][()].reshape(-1, 2) if "boundary" in f else None,
        }


def detection_files(d):
    """{step: file holding the boundary of step n} (step files + the kept
    detect file where the run stopped)."""
    files = {int(p.name[5:9]): p for p in d.glob("step-????.h5")}
    for p in (d / "stages").glob("step-????-detect.h5"):
        files.setdefault(int(p.name[5:9]), p)
    return files, {int(p.name[5:9]): p for p in d.glob("step-????.h5")}


@pytest.mark.parametrize("example", ["uniaxial-tension", "uniaxial-tension-0.9", "simple-shear", "punched-strip"])
def test_every_lost_segment_has_its_geometric_cause(runs, example):
    d = runs[example]
    sep = pfemio.separation(d)
    det, ends = detection_files(d)
    n_checked = 0
    by_step = {s["step"]: s for s in sep["steps"]}
    for n, path in sorted(det.items()):
        if n == 0:
            continue
        if n not in by_step and sep.get("source") == "pfem separation":
            continue  # the Rust record may leave out the detection where a run stopped
        b = raw(path)
        r = b["r"]
        now = raw(ends[n - 1])  # positions the boundary of step n was detected on
        before = raw(ends[n - 2]) if n - 2 in ends else None
        rows = {int(v): k for k, v in enumerate(now["id"])}
        causes = {tuple(sorted(e["ids"])): e for e in by_step[n]["lost"]}
        assert len(causes) == len(b["lost"])
        for ia, ib in b["lost"]:
            e = causes[tuple(sorted((int(ia), int(ib))))]
            a, c = rows[int(ia)], rows[int(ib)]
            L = float(np.linalg.norm(now["x"][a] - now["x"][c]))
            if L > 2 * r:
                Lb = float(np.linalg.norm(before["x"][a] - before["x"][c]))
                assert e["cause"] == "stretched", e
                assert Lb <= 2 * r * (1 + 1e-12), "a segment of the step before had |h| <= 2r"
            else:
                others = [k for k in range(len(now["x"])) if k not in (a, c)]
                dists = [np.array([np.linalg.norm(now["x"][k] - m) for k in others]) for m in brute_circles(now["x"][a], now["x"][c], r)]
                strictly = [bool(np.any(dd < r * (1 - 1e-9))) for dd in dists]
                if all(strictly):
                    assert e["cause"] == "particle_in_circle", e
                    blockers = {int(now["id"][others[k]]) for dd in dists for k in np.nonzero(dd < r * (1 - 1e-9))[0]}
                    assert blockers <= set(e["blocking_ids"])
                else:
                    # only an exact tie may drop a segment otherwise: some particle ON a circle
                    assert e["cause"] == "tie", e
                    assert any(np.any(np.abs(dd - r) <= 1e-9 * r) for dd in dists), (n, e)
            n_checked += 1
    if example in ("simple-shear", "punched-strip"):
        assert n_checked > 0, "this example must lose segments in its reduced run"


def test_simple_shear_separates_before_the_continuum_criterion(runs):
    """The first lost segment in shear comes while lambda_C,max of the
    homogeneous simple shear, (2 + g^2 + g sqrt(4 + g^2)) / 2 with g = tan(gamma),
    is still below 4 alpha^2."""
    d = runs["simple-shear"]
    sep = pfemio.separation(d)
    fs = sep["first_separation"]
    assert fs is not None
    steps, _ = pfemio.load_run(d)
    st = steps[fs["step"] - 1]
    g = pfemio.l_over_L(st) - 1
    lam_hom = (2 + g * g + g * math.sqrt(4 + g * g)) / 2
    assert lam_hom < sep["critical_lambda_C"]


def test_punched_strip_tears_at_the_hole_sides(runs):
    d = runs["punched-strip"]
    sep = pfemio.separation(d)
    steps, _ = pfemio.load_run(d)
    sc = steps[0]["scene"]["particles"]
    ox, oy = sc.get("origin", [0.0, 0.0])
    cx, cy, R = ox + sc["width"] / 2, oy + sc["height"] / 2, sc["hole_radius"]
    spacing = sc["spacing"]
    first = next(s for s in sep["steps"] if s["lost"])
    X0 = steps[0]["X0"]
    rows = {int(v): k for k, v in enumerate(steps[0]["id"])}
    for e in first["lost"]:
        m = (X0[rows[e["ids"][0]]] + X0[rows[e["ids"][1]]]) / 2
        # nearest hole side, within one particle spacing
        dist = min(math.hypot(m[0] - (cx - R), m[1] - cy), math.hypot(m[0] - (cx + R), m[1] - cy))
        assert dist <= 1.0 * spacing, (e, m)


def test_tension_loses_its_mesh_before_a_side_segment_reaches_two_alpha(runs):
    """Homogeneous tension: every triangle leaves the alpha-complex when its
    diagonal exceeds 2r (s^2 + c^2 > 4 alpha^2, c the lateral stretch), so the
    run stops with no side segment stretched past 2 alpha (alpha = 1)."""
    d = runs["uniaxial-tension"]
    steps, stopped = pfemio.load_run(d)
    assert stopped is not None, "the body comes apart within the reduced run"
    last = steps[max(steps)]  # its positions: where the mesh was found empty
    alpha = last["alpha"]
    x, X0 = last["x"], last["X0"]
    s = pfemio.l_over_L(last)
    c = (x[:, 0].max() - x[:, 0].min()) / (X0[:, 0].max() - X0[:, 0].min())
    assert s * s + c * c > 4 * alpha**2, "the lattice diagonals exceed 2r there"
    # the last mesh was built on the positions of the step before, with every
    # boundary segment (the sides included) still below 2 alpha
    assert len(last["triangles"]) > 0
    assert pfemio.l_over_L(steps[max(steps) - 1]) < 2 * alpha
    assert float(np.max(last["stretch"])) < 2 * alpha
    sep = pfemio.separation(d)
    fs = sep["first_separation"]
    assert fs is None or fs["step"] == sep["stopped_at"], "no segment lost while the body holds together"


# ------------------------------------------------------------ Make pipeline

def make(*args, cwd, env=None, check=True):
    p = subprocess.run(["make", "--no-print-directory", *args], cwd=cwd, capture_output=True, text=True, env=env)
    if check:
        assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return p


def test_make_pipeline_equals_pfem_run_and_recovers_from_a_failure(tmp_path):
    if shutil.which("make") is None:
        pytest.skip("no make")
    ex = PIPE / "simple-shear"
    out = tmp_path / "out"
    common = [f"PFEM={PFEM}", f"PY={sys.executable}", "SMALL=1", f"OUT={out}", "STEPS=4"]
    # A pfem that fails in `project` of step 3: the pipeline stops, no step-0003.h5.
    fake = tmp_path / "pfem-failing"
    fake.write_text(f"#!/bin/sh\ncase \"$*\" in *project*step-0003-solve.h5*) echo boom >&2; exit 3;; esac\nexec {PFEM} \"$@\"\n")
    fake.chmod(0o755)
    p = make("steps", *common[1:], f"PFEM={fake}", cwd=ex, check=False)
    assert p.returncode != 0
    assert (out / "step-0003-solve.h5").exists() and not (out / "step-0003.h5").exists()
    assert not list(out.glob("*.tmp*")), "no partial files"
    # Re-run: only what is missing is made.
    p = make("-n", "steps", *common, cwd=ex)
    planned = [ln for ln in p.stdout.splitlines() if ln.startswith(PFEM)]
    assert planned and all(("step-0003-solve.h5" in ln or "step-0004" in ln) for ln in planned), planned
    make("steps", *common, cwd=ex)
    # Same final state as pfem run, bit for bit.
    make("run", *common, cwd=ex)
    a, b = out / "run" / "step-0004.h5", out / "step-0004.h5"
    p = subprocess.run([PFEM, "diff", str(a), str(b), "--atol", "0", "--rtol", "0"], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    p = make("check", *common, cwd=ex)
    assert "identical" in p.stdout
    # Nothing left to do.
    p = make("-q", "steps", *common, cwd=ex, check=False)
    assert p.returncode == 0


def test_pfemio_uses_pfem_separation_when_the_binary_has_it(runs, tmp_path):
    """A pfem with the `separation` command (faked here with the documented
    fields only) is used, and the extra keys the scripts need are filled in."""
    d = runs["simple-shear"]
    rec = pfemio.separation_py(d)
    doc = __import__("copy").deepcopy({k: rec[k] for k in ("alpha", "r", "critical_stretch", "critical_lambda_C", "steps", "first_separation")})
    for st in doc["steps"]:
        for e in st["lost"] + st["gained"]:
            e.pop("X0_midpoint", None)
    doc["first_separation"].pop("X0_midpoint", None)
    doc["first_separation"]["stretch"] = 123.0  # marks the record as the binary's
    (tmp_path / "sep.json").write_text(__import__("json").dumps(doc))
    fake = tmp_path / "pfem"
    fake.write_text(f"#!/bin/sh\nif [ \"$1\" = separation ]; then cat {tmp_path / 'sep.json'}; exit 0; fi\nexec {PFEM} \"$@\"\n")
    fake.chmod(0o755)
    got = pfemio.separation(d, pfem=str(fake))
    assert got["source"] == "pfem separation"
    assert got["first_separation"]["stretch"] == 123.0
    assert got["first_separation"]["X0_midpoint"] == rec["first_separation"]["X0_midpoint"]
    assert got["first_gained"]["ids"] == rec["first_gained"]["ids"]
    assert got["last_step"] == rec["last_step"]
    # and the current binary (no such command yet, or the real one) gives a usable record
    real = pfemio.separation(d, pfem=PFEM)
    assert real["first_separation"]["ids"] == rec["first_separation"]["ids"]
