"""Fixtures for the Python tests of pfem's state files.

The `pfem` binary comes from the environment variable PFEM_BIN (as `make
test-python` sets it), by default <repo>/target/debug/pfem; build it first
with `cargo build`.
"""

import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# A 5 x 5 particle block (spacing 1 mm): 25 particles, 32 triangles.
SMALL_SCENE = """\
name = "small"
[particles]
shape = "rectangle"
width = 4.0
height = 4.0
spacing = 1.0
[material]
model = "neo-hooke"
mu = 925.0
lambda = 2160.0
[steps]
count = 2
[[bc]]
on = "bottom"
fix = ["ux", "uy"]
[[bc]]
on = "top"
displace = { uy = 0.8 }
"""


@pytest.fixture(scope="session")
def pfem_bin():
    path = Path(os.environ.get("PFEM_BIN", REPO / "target" / "debug" / "pfem"))
    assert path.is_file() and os.access(path, os.X_OK), (
        f"pfem binary not found at {path}: run `cargo build` or set PFEM_BIN"
    )
    return path


@pytest.fixture(scope="session")
def run_pfem(pfem_bin):
    """run_pfem(cwd, *args) -> CompletedProcess, asserting success."""

    def run(cwd, *args):
        r = subprocess.run([str(pfem_bin), *map(str, args)], cwd=cwd, capture_output=True, text=True)
        assert r.returncode == 0, f"pfem {' '.join(map(str, args))} failed:\n{r.stderr}"
        return r

    return run


@pytest.fixture(scope="session")
def states(tmp_path_factory, run_pfem):
    """State files of one load step of the small scene, by stage name."""
    d = tmp_path_factory.mktemp("states")
    (d / "scene.toml").write_text(SMALL_SCENE)
    files = {"init": d / "init.h5"}
    run_pfem(d, "init", "scene.toml", "-o", files["init"])
    prev = files["init"]
    for stage in ["detect", "mesh", "solve", "project"]:
        files[stage] = d / f"{stage}.h5"
        run_pfem(d, stage, prev, "-o", files[stage])
        prev = files[stage]
    return files
