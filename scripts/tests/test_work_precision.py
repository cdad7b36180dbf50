"""The work-precision study (scripts/work_precision.py) at reduced size, with
physics checks instead of stored numbers:

- spacing: linear triangles converge in the displacement at about second
  order (measured error against the finest spacing, fitted log-log slope);
- steps: with the projection every load step smooths the total F again, so
  the difference to the one-step solution (no transfer at all) grows with the
  step count and shrinks with the spacing;
- carry is per triangle: exactly the triangles the previous step had too keep
  their Gauss-point F (square lattice, whose mesh changes);
- carry: on a mesh that never changes the carried F = F_act F_old is exactly
  the gradient of the composed map, so the result does not depend on the step
  count (hyperelastic, path independent), while the projection does;
- homogeneous deformation: the projection of a uniform F is exact, so carry
  and project agree;
- the punched strip's first separation is located between the two detections
  that bracket it; repeats are bit-identical.

The binary is the `pfem_bin` fixture (conftest.py).
"""
import json
from pathlib import Path

import h5py
import numpy as np
import pytest

import work_precision as wp

ROOT = Path(__file__).resolve().parents[2]
WP = ROOT / "pipelines" / "work-precision"


def quiet(rec):
    pass


def by(rows, **kw):
    out = [r for r in rows if all(r.get(k) == v for k, v in kw.items())]
    assert len(out) == 1, (kw, len(out))
    return out[0]


@pytest.fixture(scope="module")
def plate(tmp_path_factory, pfem_bin):
    cfg = {"scene": str(WP / "plate.toml"), "spacings": [1.0, 0.5], "steps": [1, 2, 4], "lattices": ["square"],
           "transfers": ["project", "carry"], "ref": {"spacing": 0.25, "steps": 1}}
    return wp.sweep_field(pfem_bin, cfg, tmp_path_factory.mktemp("plate"), 1, quiet, name="plate")


@pytest.fixture(scope="module")
def block(tmp_path_factory, pfem_bin):
    cfg = {"scene": str(WP / "block.toml"), "spacings": [0.5, 0.25], "steps": [1, 2, 4], "lattices": ["hex"],
           "transfers": ["project", "carry"], "ref": {"spacing": 0.125, "steps": 1, "lattice": "hex"}}
    return wp.sweep_field(pfem_bin, cfg, tmp_path_factory.mktemp("block"), 1, quiet, name="block")


def test_plate_spacing_converges_at_second_order(plate):
    assert all(r["status"] == "ok" for r in plate)
    e1, e2 = by(plate, spacing=1.0, steps=1, transfer="project"), by(plate, spacing=0.5, steps=1, transfer="project")
    assert e1["common_points"] > 50  # the coarse lattice points every level shares, matched by X0
    for q in ("err_u", "err_R", "err_W"):
        assert e1[q] > e2[q] > 0, q
        order = wp.fit_order([1.0, 0.5], [e1[q], e2[q]])
        # linear triangles: O(h^2) for nodal displacements, reaction and energy
        # (measured 2.1-2.3); the polygonal hole is also an O(h^2) geometry error
        assert 1.5 <= order <= 3.0, (q, order)


def test_plate_projection_error_grows_with_steps(plate):
    for h in (1.0, 0.5):
        d = [by(plate, spacing=h, steps=n, transfer="project")["step_err_u"] for n in (1, 2, 4)]
        assert d[0] == 0.0  # one step: no transfer, the reference of the step error
        assert 0 < d[1] < d[2], (h, d)
        slope = wp.fit_order([2, 4], d[1:])
        # every step re-smooths the total F: at most linear accumulation
        assert 0.2 <= slope <= 1.2, (h, slope)
    # square lattice: the tie-broken diagonals of the squares flip as they
    # deform, so the mesh changes from step to step
    r = by(plate, spacing=0.5, steps=4, transfer="project")
    assert r["triangles_kept"] < 1.0
    # the smoothing error is a spacing effect: smaller on the finer lattice
    assert (by(plate, spacing=0.5, steps=4, transfer="project")["step_err_u"]
            < by(plate, spacing=1.0, steps=4, transfer="project")["step_err_u"])


def test_plate_carry_keeps_exactly_the_triangles_the_previous_step_had(plate):
    # per-triangle carry: a triangle of step k keeps its exact Gauss-point F
    # iff step k-1 had the same three particles; the projection carries none
    for h in (1.0, 0.5):
        for n in (2, 4):
            c = by(plate, spacing=h, steps=n, transfer="carry")
            p = by(plate, spacing=h, steps=n, transfer="project")
            assert len(c["kept_per_step"]) == n - 1
            assert c["carried_per_step"] == c["kept_per_step"], (h, n)
            assert p["carried_per_step"] == [0] * (n - 1)
            assert c["carried_steps"] == sum(k > 0 for k in c["kept_per_step"])
            # the diagonals flip, but most triangles survive a step: carry is partial
            assert 0 < c["f_carried"] < 1.0, c["f_carried"]


def test_block_carry_is_path_independent_projection_is_not(block):
    assert all(r["status"] == "ok" for r in block)
    for h in (0.5, 0.25):
        for n in (2, 4):
            c = by(block, spacing=h, steps=n, transfer="carry")
            p = by(block, spacing=h, steps=n, transfer="project")
            assert c["carried_steps"] == n - 1  # the mesh never changes: every later step carries F
            assert c["triangles_kept"] == 1.0 and p["triangles_kept"] == 1.0
            assert p["carried_steps"] == 0
            assert c["step_err_u"] < 1e-9 and c["step_err_R"] < 1e-9, c
            assert p["step_err_u"] > 1e-3, p
            one = by(block, spacing=h, steps=1, transfer="carry")
            assert c["err_u"] == pytest.approx(one["err_u"], rel=1e-6)
            assert p["err_u"] > c["err_u"]
    # spacing convergence of the one-step solution (hex lattices: the reference
    # interpolated linearly at the particles)
    e = [by(block, spacing=h, steps=1, transfer="project")["err_u"] for h in (0.5, 0.25)]
    assert 1.5 <= wp.fit_order([0.5, 0.25], e) <= 3.0, e


HOMOGENEOUS = """\
name = "homog"
[particles]
shape = "rectangle"
width = 3.0
height = 4.0
spacing = 0.5
[alpha_shape]
alpha = 1.1
[steps]
count = 3
[[bc]]
on = "bottom"
fix = ["uy"]
[[bc]]
on = { box = [0.0, 0.0, 0.0, 0.0] }
fix = ["ux"]
[[bc]]
on = "top"
displace = { uy = 0.8 }
[output]
fields = ["eig_C"]
"""


def test_homogeneous_carry_equals_project(tmp_path, pfem_bin):
    scene = tmp_path / "scene.toml"
    scene.write_text(HOMOGENEOUS)
    xs = {}
    for t in ("project", "carry"):
        _, out = wp.run_once(pfem_bin, scene, tmp_path / t, 0.5, 3, t)
        assert "error" not in out, out
        with h5py.File(tmp_path / t / "step-0003.h5") as f:
            X0, x, F = f["particles/X0"][()], f["particles/x"][()], f["particles/F"][()].reshape(-1, 2, 2)
        # uniform F: x = F X0 exactly (affine), and every nodal F is that F
        A = np.linalg.lstsq(X0, x, rcond=None)[0].T
        assert np.abs(X0 @ A.T - x).max() < 1e-9
        assert A[1, 1] == pytest.approx(1.2, abs=1e-12)
        assert np.abs(F - A).max() < 1e-9
        xs[t] = x
    assert np.abs(xs["project"] - xs["carry"]).max() < 1e-10


def test_strip_separation_event_and_reaction(tmp_path, pfem_bin):
    cfg = {"scene": str(ROOT / "pipelines" / "punched-strip" / "scene.toml"), "spacings": [1.0], "steps": [10],
           "transfers": ["project"], "ref": {"spacing": 0.5, "steps": 20}, "l_over_L_R": 1.2, "until_l_over_L": 1.6,
           "ref_R1": {"spacing": 0.5}}
    rows = wp.sweep_strip(pfem_bin, cfg, tmp_path, 1, quiet)
    ref, r1, r = rows
    assert r1["role"] == "ref_R1" and r1["steps"] == 5 and r1["steps_run"] == 1  # one load step to l/L 1.2
    assert "sep_lL" not in r1
    assert r["err_R1"] == pytest.approx(abs(r["R_top"] - r1["R_top"]) / r1["R_top"])
    for x in (ref, r):
        assert x["status"] == "ok"
        n, N = x["sep_step"], x["steps"]
        assert n is not None
        lo, hi = 1 + (n - 2) / N, 1 + (n - 1) / N  # the detections that bracket the loss
        assert lo - 1e-12 <= x["sep_lL"] <= hi + 1e-12
        assert x["sep_lL_step"] == pytest.approx(hi)
        assert x["R_top"] > 0  # tension at l/L = 1.2
    # the plate tears after l/L = 1.2 (where the reaction is read) and before 1.6
    assert 1.2 < ref["sep_lL"] < 1.6
    assert r["err_R"] == pytest.approx(abs(r["R_top"] - ref["R_top"]) / ref["R_top"])
    assert r["err_sep"] == pytest.approx(abs(r["sep_lL"] - ref["sep_lL"]))


def test_repeats_are_bit_identical_and_timed(tmp_path, pfem_bin):
    rec, st = wp.run_setting(pfem_bin, WP / "plate.toml", tmp_path, 1.0, 2, "project", 2, lambda last: [last])
    assert rec["status"] == "ok" and rec["bit_identical_repeats"] is True
    assert len(rec["wall_all_s"]) == 2 and rec["wall_s"] == pytest.approx(np.median(rec["wall_all_s"]))
    assert rec["solve_s"] > 0 and rec["compute_s"] <= rec["wall_s"]
    assert rec["steps_run"] == 2 and 2 in st


def test_report_table_and_figure(plate, block, tmp_path):
    rows = plate + block
    res = {"rows": rows, "orders": wp.orders(rows)}
    (tmp_path / "results.json").write_text(json.dumps(res))
    wp.main(["report", str(tmp_path), "--figure", str(tmp_path / "wp.png"), "--table", str(tmp_path / "t.md")])
    text = (tmp_path / "t.md").read_text()
    assert text.count("\n| ") >= len(rows)  # one table row per setting (+ the slopes)
    assert "**ref**" in text and "Fitted log-log slopes" in text
    assert (tmp_path / "wp.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    o = res["orders"]["plate"]["spacing"]
    assert any(e["quantity"] == "err_u" and e["steps"] == 1 and 1.5 <= e["order"] <= 3.0 for e in o)
