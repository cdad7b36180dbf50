"""The rigid-tool examples (pipelines/vertical-cutting, pipelines/turning,
paper Sec. 6.1) in reduced size: the runs finish, the material separates at
the tool where the stretch is highest, no particle sits inside the tool
deeper than the reported penetration, and (turning) the critical segment
leaves the alpha-shape by its stretch h > 2 r while lambda_C stays below
4 alpha^2 (paper Fig. 19).

The binary is the `pfem_bin` fixture (conftest.py); the reduced sizes are
the Makefiles' SMALL=1 (`make sets`). Each run takes a few seconds with the
debug build. `test_reduced_run_as_the_readme_states` checks what each README
states for its reduced run, to the digits it quotes (Newton converges to a
relative residual of 1e-10, far below them); steps, ids and counts exactly.
"""
import json
import math
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import pfemio

ROOT = Path(__file__).resolve().parents[2]
PIPE = ROOT / "pipelines"
EXAMPLES = ["vertical-cutting", "turning"]


@pytest.fixture(scope="module")
def small_value(small_sets):
    """small_value(ex, key): a value of the SMALL=1 overrides, e.g. ("turning", "steps.count")."""
    return lambda ex, key: next(float(a.split("=", 1)[1]) for a in small_sets(ex) if a.startswith(key + "="))


@pytest.fixture(scope="module")
def runs(tmp_path_factory, run_pfem, small_sets):
    base = tmp_path_factory.mktemp("toolruns")
    out = {}
    for ex in EXAMPLES:
        out[ex] = base / ex
        run_pfem(base, "run", PIPE / ex / "scene.toml", "-o", out[ex], "-q", "--json", *small_sets(ex))
    return out


@pytest.fixture(scope="module")
def seps(runs):
    """`pfem separation --json` of each run, once."""
    return {ex: pfemio.separation(d) for ex, d in runs.items()}


def quoted(value, text):
    """Whether `value` is what a README quotes as `text` (to the digits given; 9.4e-4 too)."""
    mant, _, exp = text.partition("e")
    digits = len(mant.split(".")[1]) if "." in mant else 0
    return abs(value - float(text)) <= 0.5 * 10.0 ** (-digits + (int(exp) if exp else 0))


def dist_to_polygon(p, P):
    """Distance from point p to the polygon's boundary (brute force over edges)."""
    best = np.inf
    for a, b in zip(P, np.roll(P, -1, axis=0)):
        t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        best = min(best, float(np.hypot(*(p - a - t * (b - a)))))
    return best


def inside_polygon(p, P):
    """Even-odd ray casting (independent of the Rust code's test)."""
    x, y = p
    c = False
    for (x1, y1), (x2, y2) in zip(P, np.roll(P, -1, axis=0)):
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            c = not c
    return c


def first_loss(rundir, sep):
    """(separation record, first_separation, state of the step before it, rows of the pair, adjacent element)."""
    f = sep["first_separation"]
    assert f, f"{rundir}: no boundary segment was lost"
    st = pfemio.read_state(pfemio.step_files(rundir)[f["step"] - 1])
    rows = pfemio.row_of(st["id"])
    ra, rb = rows[f["ids"][0]], rows[f["ids"][1]]
    return sep, f, st, ra, rb, pfemio.element_of(st, ra, rb)


@pytest.mark.parametrize("ex", EXAMPLES)
def test_runs_complete_every_step(runs, ex, small_value):
    n = int(small_value(ex, "steps.count"))
    files = pfemio.step_files(runs[ex])
    assert sorted(files) == list(range(n + 1))


@pytest.mark.parametrize("ex", EXAMPLES)
def test_first_loss_at_the_tool_in_the_most_stretched_element(runs, seps, ex):
    sep, f, st, ra, rb, e = first_loss(runs[ex], seps[ex])
    # The pair was a boundary segment of the step before and is now lost.
    segs = {tuple(sorted(map(int, st["id"][s]))) for s in st["segments"]}
    assert tuple(sorted(f["ids"])) in segs
    # In front of / at the tool: the segment's midpoint (positions at the
    # detection = end of the step before) within 2 spacings of the tool.
    mid = 0.5 * (st["x"][ra] + st["x"][rb])
    assert dist_to_polygon(mid, st["polygon"]) < 2.0 * st["h_min"]
    # Its element carries the largest lambda_C,max of the whole mesh (the run shows rank 0).
    assert e is not None
    lam = st["eig_C"][:, 0]
    assert lam[e] == lam.max()
    # Lost because it stretched beyond the alpha-circle diameter: h > 2 r.
    h = float(np.hypot(*(st["x"][ra] - st["x"][rb])))
    assert f["cause"] == "stretched"
    assert h > 2.0 * st["r"]


@pytest.mark.parametrize("ex", EXAMPLES)
def test_no_particle_deeper_in_the_tool_than_reported(runs, ex, small_value):
    deepest = 0.0
    for k, path in pfemio.step_files(runs[ex]).items():
        if k == 0:
            continue
        with h5py.File(path, "r") as hf:
            P = hf["contact/polygon"][()]
            reported = float(hf["contact"].attrs["max_penetration"])
            x = hf["particles/x"][()]
        depth = max([dist_to_polygon(p, P) for p in x if inside_polygon(p, P)] or [0.0])
        assert depth <= reported * (1 + 1e-9) + 1e-12, f"step {k}: particle {depth} inside the tool, reported {reported}"
        deepest = max(deepest, depth)
    # The tool does press into the workpiece (some particle inside it) and the
    # penalty keeps the penetration well below half a spacing.
    spacing = small_value(ex, "particles.spacing")
    assert 0.0 < deepest < 0.5 * spacing


def test_turning_segment_reaches_alpha_criterion_below_lambda_limit(runs, seps):
    sep, f, st, ra, rb, e = first_loss(runs["turning"], seps["turning"])
    alpha, hmin = sep["alpha"], st["h_min"]
    H = float(np.hypot(*(st["X0"][ra] - st["X0"][rb])))
    # Fig. 19: h/H reaches 2 alpha h_min / H (h = 2 r, the alpha-circle diameter) ...
    assert f["stretch"] >= 2 * alpha * hmin / H
    # ... while lambda_C,max of the adjacent element, and of every element in
    # every step up to the loss, stays below the continuum limit 4 alpha^2.
    assert st["eig_C"][e, 0] < 4 * alpha**2
    assert max(s["max_lambda_C"] for s in sep["steps"] if s["step"] <= f["step"]) < 4 * alpha**2
    # The eigenvector of that element is not aligned with the segment (Fig. 18):
    # the stretch along the segment, sqrt(N.CN) in the element, is below h/H.
    with h5py.File(pfemio.step_files(runs["turning"])[f["step"] - 1], "r") as hf:
        F = hf["gauss/F"][e].reshape(2, 2)  # rows xx, xy, yx, yy (v3) or 2 x 2 (v2)
    N = (st["X0"][ra] - st["X0"][rb]) / H
    v = st["eig_vec"][e]
    assert abs(abs(float(N @ v)) - 1.0) > 1e-3          # not parallel
    assert float(np.sqrt(N @ F.T @ F @ N)) < f["stretch"]
    # The element's exact deformation (from its three particles' X0 and x)
    # maps H to h, so its lambda_C,max >= (h/H)^2 (Rayleigh quotient) and here
    # exceeds 4 alpha^2: the reported value is low because F = F_act F_old uses
    # the projected F_old (eqs. 13-19).
    t = st["triangles"][e]
    dx = np.column_stack([st["x"][t[1]] - st["x"][t[0]], st["x"][t[2]] - st["x"][t[0]]])
    dX = np.column_stack([st["X0"][t[1]] - st["X0"][t[0]], st["X0"][t[2]] - st["X0"][t[0]]])
    Fx = dx @ np.linalg.inv(dX)
    lam_exact = float(np.linalg.eigvalsh(Fx.T @ Fx)[-1])
    assert lam_exact >= f["stretch"] ** 2 * (1 - 1e-9)
    assert lam_exact > 4 * alpha**2


# What the READMEs state for the reduced runs ("The reduced run").
REDUCED = {
    "vertical-cutting": dict(
        step=4, ids=[516, 517], x0=("12.25", "6.0"), tool_dist="0.75", stretch="1.818", before="1.359",
        lam="2.267", exact="3.507", angle="14.2", continuum="1.232", causes={"stretched": 15, "particle_in_circle": 2},
        penetration=("1.94e-3", 3), in_contact=(7, 6), force=("y", "1126", 6)),
    "turning": dict(
        step=10, ids=[999, 1000], x0=("0.382", "5.986"), tool_dist="0.31", stretch="1.985", before="1.633",
        lam="2.246", exact="5.03", angle="30.1", continuum="1.170", causes={"stretched": 5, "particle_in_circle": 8},
        penetration=("9.4e-4", 9), in_contact=(4, None), force=("x", "349", 9)),
}


@pytest.mark.parametrize("ex", EXAMPLES)
def test_reduced_run_as_the_readme_states(runs, seps, ex):
    want = REDUCED[ex]
    sep, f, st, ra, rb, e = first_loss(runs[ex], seps[ex])
    assert f["step"] == want["step"] and sorted(f["ids"]) == want["ids"] and f["cause"] == "stretched"
    assert all(quoted(v, t) for v, t in zip(f["midpoint_x0"], want["x0"]))
    assert quoted(dist_to_polygon(0.5 * (st["x"][ra] + st["x"][rb]), st["polygon"]) / st["h_min"], want["tool_dist"])
    assert quoted(f["stretch"], want["stretch"]) and quoted(f["stretch_before"], want["before"])
    assert quoted(f["continuum_stretch"], want["continuum"])
    # the element: reported lambda_C, exact lambda_C from its particles, eigenvector angle
    assert quoted(st["eig_C"][e, 0], want["lam"])
    t = st["triangles"][e]
    dx = np.column_stack([st["x"][t[1]] - st["x"][t[0]], st["x"][t[2]] - st["x"][t[0]]])
    dX = np.column_stack([st["X0"][t[1]] - st["X0"][t[0]], st["X0"][t[2]] - st["X0"][t[0]]])
    Fx = dx @ np.linalg.inv(dX)
    assert quoted(float(np.linalg.eigvalsh(Fx.T @ Fx)[-1]), want["exact"])
    H = st["X0"][ra] - st["X0"][rb]
    cos = abs(float(H @ st["eig_vec"][e])) / float(np.hypot(*H))
    assert quoted(math.degrees(math.acos(min(1.0, cos))), want["angle"])
    # afterwards: the losses by cause; the body never comes apart
    causes = {}
    for s in sep["steps"]:
        for x in s["lost"]:
            causes[x["cause"]] = causes.get(x["cause"], 0) + 1
    assert causes == want["causes"] and sep["stopped_at"] is None
    # contact: the largest penetration, particles in contact, tool force
    att = {k: pfemio.read_state(p)["contact"] for k, p in pfemio.step_files(runs[ex]).items() if k > 0}
    pen = max(att, key=lambda k: att[k]["max_penetration"])
    assert pen == want["penetration"][1] and quoted(att[pen]["max_penetration"], want["penetration"][0])
    n, at = want["in_contact"]
    assert max(a["n_active"] for a in att.values()) == n
    assert at is None or max(att, key=lambda k: att[k]["n_active"]) == at
    comp, value, at = want["force"]
    top = max(att, key=lambda k: abs(att[k][f"force_{comp}"]))
    assert top == at and quoted(abs(att[top][f"force_{comp}"]), value)


def test_vertical_cutting_losses_per_step(seps):
    """README: one loss per detection from step 4 on, 3 at step 13; the
    largest lambda_C,max goes above 2.56 at step 6 (3.164, the run's largest)."""
    sep = seps["vertical-cutting"]
    lost = {s["step"]: len(s["lost"]) for s in sep["steps"]}
    assert lost == {k: (0 if k < 4 else 3 if k == 13 else 1) for k in range(1, 19)}
    lam = {s["step"]: s["max_lambda_C"] for s in sep["steps"]}
    assert min(k for k, v in lam.items() if v > 2.56) == 6
    assert max(lam, key=lam.get) == 6 and quoted(lam[6], "3.164")


def test_turning_lambda_stays_below_four(seps):
    """README: the largest reported lambda_C anywhere in the reduced run is 2.864."""
    assert quoted(max(s["max_lambda_C"] for s in seps["turning"]["steps"]), "2.864")


def test_figure_scripts_and_animation(runs, tmp_path, pfem_bin):
    py = sys.executable
    S = ROOT / "scripts"
    cmds = [
        [S / "plot_tool.py", runs["vertical-cutting"], "--step", "critical", "-o", tmp_path / "a.png"],
        [S / "plot_critical_segment.py", runs["turning"], "-o", tmp_path / "b.png", "--json", tmp_path / "b.json"],
        [S / "plot_eigvec.py", runs["turning"], "-o", tmp_path / "c.png"],
        [S / "animate.py", runs["vertical-cutting"], "-o", tmp_path / "d.gif", "--frames", "3"],
    ]
    subprocess.run([pfem_bin, "archive", str(runs["turning"]), "-o", str(tmp_path / "arch.h5")], check=True, capture_output=True)
    cmds.append([S / "animate.py", tmp_path / "arch.h5", "-o", tmp_path / "e.gif", "--frames", "2", "--zoom", "2"])
    for c in cmds:
        p = subprocess.run([py, *map(str, c)], capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
    for name in ("a.png", "b.png", "c.png", "d.gif", "e.gif"):
        assert (tmp_path / name).stat().st_size > 1000
    rec = json.loads((tmp_path / "b.json").read_text())
    assert rec["steps"][-1]["step"] == rec["loss_step"] - 1
