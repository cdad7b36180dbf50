"""Fixtures of the package's tests. The package is imported from the source
tree (python/src) when it is not installed, so `pytest python/tests` works in
a fresh checkout; `make test` installs it into .venv first.

The `pfem` binary is $PFEM_BIN (as `make test-python` sets it), else the
repository's target/release/pfem, else target/debug/pfem (pfem.find_binary).
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
try:
    import pfem  # noqa: F401
except ImportError:  # not installed: the source tree
    sys.path.insert(0, str(REPO / "python" / "src"))
import pfem  # noqa: E402

SMALL_SCENE = REPO / "tests" / "fixtures" / "small.toml"


@pytest.fixture(scope="session")
def pfem_bin():
    path = Path(pfem.find_binary())
    os.environ["PFEM_BIN"] = str(path)
    return path


@pytest.fixture(scope="session")
def small_run(tmp_path_factory, pfem_bin):
    """The small scene run (4 load steps, --keep-stages) and its archive: (folder, archive)."""
    d = tmp_path_factory.mktemp("run")
    for args in (["run", SMALL_SCENE, "-o", d / "run", "-q", "--keep-stages"], ["archive", d / "run", "-o", d / "a.h5"]):
        r = subprocess.run([str(pfem_bin), *map(str, args)], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
    return d / "run", d / "a.h5"
