"""Finding and running the ``pfem`` binary (for ``results()``, ``separation()``
and ``extract``)."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

# python/src/pfem/binary.py -> the repository (an editable install, or the source tree)
_REPO = Path(__file__).resolve().parents[3]


class BinaryError(RuntimeError):
    """No pfem binary, or a pfem command that failed (its stderr in the message)."""


def find_binary(pfem_bin=None) -> str:
    """The pfem binary: the ``pfem_bin`` argument when given, else ``$PFEM_BIN``,
    else ``pfem`` on ``PATH``, else the repository's ``target/release/pfem``
    or ``target/debug/pfem`` (when the package runs from its source tree, as
    ``pip install -e`` installs it). A named binary that does not exist is an
    error, not a reason to look further."""
    for given, what in ((pfem_bin, "pfem_bin="), (os.environ.get("PFEM_BIN"), "PFEM_BIN=")):
        if given:
            p = Path(given)
            if not (p.is_file() and os.access(p, os.X_OK)):
                raise BinaryError(f"{what}{given}: not an executable file")
            return str(p)
    on_path = shutil.which("pfem")
    if on_path:
        return on_path
    for build in ("release", "debug"):
        p = _REPO / "target" / build / "pfem"
        if p.is_file() and os.access(p, os.X_OK):
            return str(p)
    raise BinaryError("no pfem binary: pass pfem_bin=..., set PFEM_BIN, put pfem on PATH or build it (cargo build --release)")


def run_pfem(args, pfem_bin=None) -> str:
    """stdout of ``pfem ARGS``; a non-zero exit is a BinaryError with pfem's message."""
    exe = find_binary(pfem_bin)
    p = subprocess.run([exe, *map(str, args)], capture_output=True, text=True)
    if p.returncode != 0:
        raise BinaryError(f"pfem {' '.join(map(str, args))} (exit {p.returncode}): {p.stderr.strip()}")
    return p.stdout
