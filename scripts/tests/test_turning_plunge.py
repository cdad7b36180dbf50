"""The turning plunge (pipelines/turning/plunge.toml, issue 14) in its
reduced size, `make plunge SMALL=1` (spacing 0.5, the whole path: a plunge
to a 0.3 mm depth of cut in 10 steps, then 90 deg at that depth in 360):
the run reaches its end, no tool corner lies inside a triangle deeper than
1 % of the spacing at any step's end and no particle inside the tool by
more (issue 14), what the README states for it (to the digits it quotes),
the chip script's figures over the pass.
"""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import cutting_invariants
import pfemio

ROOT = Path(__file__).resolve().parents[2]
TURNING = ROOT / "pipelines" / "turning"


def quoted(value, text):
    """Whether `value` is what a README quotes as `text` (to the digits given; 3.7e-4 too)."""
    mant, _, exp = text.partition("e")
    digits = len(mant.split(".")[1]) if "." in mant else 0
    return abs(value - float(text)) <= 0.5 * 10.0 ** (-digits + (int(exp) if exp else 0))


@pytest.fixture(scope="module")
def plunge(tmp_path_factory, run_pfem):
    sets = subprocess.run(["make", "-s", "--no-print-directory", "-f", "plunge.mk", "SMALL=1", "sets"], cwd=TURNING,
                          capture_output=True, text=True, check=True).stdout.splitlines()
    assert "particles.spacing=0.5" in sets and "steps.count=370" in sets
    out = tmp_path_factory.mktemp("plunge") / "run"
    run_pfem(out.parent, "run", TURNING / "plunge.toml", "-o", out, "-q", *sets)
    return out


def test_reduced_plunge_as_the_readme_states(plunge):
    files = pfemio.step_files(plunge)
    assert sorted(files) == list(range(371))
    lines = [json.loads(s) for s in (plunge / "summary.jsonl").read_text().splitlines()]
    assert len(lines) == 370
    assert sum(s["newton_iterations"] for s in lines) == 1217
    assert max(s["results"]["pieces"] for s in lines) == 2 and max(s["free"] for s in lines) == 6
    assert quoted(max(s["dynamics"]["kinetic_energy"] for s in lines), "0.025")
    force = {s["step"]: float(np.hypot(s["results"]["tool.fx"], s["results"]["tool.fy"])) for s in lines}
    assert all(quoted(force[k], v) for k, v in [(130, "15"), (250, "36"), (370, "60")])
    pen = max(s["results"]["max_penetration"] for s in lines)
    assert quoted(pen, "3.7e-4") and pen < 0.01 * 0.5


def test_no_tool_corner_inside_a_triangle(plunge):
    """At every step's end (the step file's positions, mesh and tool), every
    convex tool vertex is outside every triangle or inside by less than 1 %
    of the spacing (cutting_invariants.corner_depth: its smallest distance
    to the triangle's edge lines)."""
    import h5py
    depths = []
    for k, path in sorted(pfemio.step_files(plunge).items()):
        if k == 0:
            continue
        with h5py.File(path, "r") as f:
            x, tris, poly = f["/particles/x"][()], f["/mesh/triangles"][()], f["/contact/polygon"][()]
        depths.append(cutting_invariants.corner_depth(poly, x, tris))
    assert len(depths) == 370
    assert max(depths) < 0.01 * 0.5, (max(depths), int(np.argmax(depths)) + 1)


def test_chip_script_over_the_pass(plunge, tmp_path):
    csv = tmp_path / "chip.csv"
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "chip.py"), str(plunge), "--radius", "6.0", "--depth", "0.3",
                        "--spacing", "0.5", "--csv", str(csv), "--plot", str(tmp_path / "chip.png")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    rows = np.genfromtxt(csv, delimiter=",", names=True)
    assert len(rows) == 370 and rows["rotation_deg"][-1] == pytest.approx(90.0)
    assert rows["length"][-1] > 0.0 and (tmp_path / "chip.png").stat().st_size > 1000
