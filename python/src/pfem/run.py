"""A run: a run folder (``pfem run``, ``pfem resume`` or the Make pipelines)
or an archive (``pfem archive``), opened the same way.

- A **run folder** holds ``step-NNNN.h5`` (the state after load step NNNN,
  ``step-0000.h5`` from init), optionally ``stages/step-NNNN-{detect,mesh,
  solve}.h5`` (``--keep-stages``), ``summary.jsonl`` and, when the run
  stopped because the body came apart, ``stopped.json``
  (``{"reason": "came_apart", "step": N, "message": ...}``, N the load step
  that was not solved).
- An **archive** is one HDF5 file (root ``schema = "pfem-archive"``) with the
  tree of step NNNN under ``/steps/NNNN/`` and the steps held in
  ``/index/steps`` (src/pipeline/archive.rs).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import h5py

from .binary import run_pfem
from .results import results_from_json, separation_events
from .state import PfemFileError, Step

STEP_RE = re.compile(r"^step-(\d{4,})\.h5$")


class Run:
    """What a run folder and an archive have in common."""

    path: Path

    def __repr__(self):
        return f"{type(self).__name__}({str(self.path)!r}, steps {self.steps[0]}..{self.steps[-1]})"

    @property
    def steps(self) -> list[int]:
        """The step numbers held, ascending (0 = init)."""
        raise NotImplementedError

    def step(self, k: int) -> Step:
        raise NotImplementedError

    def __iter__(self):
        return (self.step(k) for k in self.steps)

    def __len__(self):
        return len(self.steps)

    @property
    def last(self) -> Step:
        return self.step(self.steps[-1])

    def _missing(self, k):
        from_to = f"{self.steps[0]}..{self.steps[-1]}" if self.steps else "none"
        return KeyError(f"{self.path}: no step {k} (it holds {from_to})")

    @property
    def stopped(self):
        """The run's ``stopped.json`` (a dict) when it stopped because the body
        came apart, else None (always None for an archive)."""
        return None

    def stop_detection(self):
        """The kept detect state (``stages/step-NNNN-detect.h5``) of the step
        where the run stopped because the body came apart, or None. As
        ``pfem separation``: it counts only when ``stopped.json`` names the
        step after the last step file (in a killed ``--keep-stages`` run the
        file is an interrupted step)."""
        return None

    def separation(self, pfem_bin=None) -> dict:
        """The record of ``pfem separation PATH --json``: alpha, r,
        critical_stretch, critical_lambda_C, per step (``steps``) the lost and
        gained segments (ids, stretch, cause, rerouted_via, covered, midpoint,
        midpoint_x0, ...), first_separation, first_opening (the first loss
        that is neither re-routed nor covered), first_interior_segment,
        first_gained, stopped_at,
        last_step. The binary: see :func:`pfem.find_binary`."""
        out = run_pfem(["separation", self.path, "--json"], pfem_bin)
        try:
            return json.loads(out)
        except ValueError as e:
            raise PfemFileError(f"pfem separation {self.path} --json: not JSON ({e})") from None

    def separation_events(self, pfem_bin=None, as_pandas=False):
        """The lost and gained segments of :meth:`separation` as a table
        (:func:`pfem.results.separation_events`)."""
        return separation_events(self.separation(pfem_bin), as_pandas)

    def results(self, pfem_bin=None, as_pandas=False):
        """The results table, ``pfem results PATH --json``, as a numpy
        structured array (null: NaN in float columns, -1 in integer columns)
        or with ``as_pandas=True`` a DataFrame (nullable ``Int64`` integer
        columns); see :mod:`pfem.results` for the columns."""
        out = run_pfem(["results", self.path, "--json"], pfem_bin)
        return results_from_json(out, f"pfem results {self.path} --json", as_pandas)


class RunFolder(Run):
    def __init__(self, path):
        self.path = Path(path)
        files = {}
        for p in self.path.iterdir():
            m = STEP_RE.match(p.name)
            if m and p.is_file():
                files[int(m.group(1))] = p
        if not files:
            raise PfemFileError(f"{self.path}: not a run folder (no step-NNNN.h5 files)")
        self.files = dict(sorted(files.items()))

    @property
    def steps(self):
        return list(self.files)

    def step(self, k):
        if k not in self.files:
            raise self._missing(k)
        return Step(self.files[k])

    def stage(self, k: int, stage: str):
        """The kept stage file ``stages/step-NNNN-STAGE.h5`` (detect, mesh,
        solve) as a Step, or None when the folder does not hold it."""
        p = self.path / "stages" / f"step-{k:04d}-{stage}.h5"
        return Step(p) if p.is_file() else None

    @property
    def stopped(self):
        try:
            s = json.loads((self.path / "stopped.json").read_text())
        except (OSError, ValueError):
            return None
        return s if isinstance(s, dict) else None

    def stop_detection(self):
        s, nxt = self.stopped, self.steps[-1] + 1
        if s and s.get("reason") == "came_apart" and s.get("step") == nxt:
            return self.stage(nxt, "detect")
        return None

    def summary(self) -> list[dict]:
        """The lines of ``summary.jsonl`` (one per finished step)."""
        p = self.path / "summary.jsonl"
        return [json.loads(line) for line in p.read_text().splitlines() if line.strip()] if p.is_file() else []


class Archive(Run):
    def __init__(self, path):
        self.path = Path(path)
        with h5py.File(self.path, "r") as f:
            if "index/steps" not in f or "steps" not in f:
                raise PfemFileError(f"{self.path}: a pfem archive without /index/steps or /steps")
            self._steps = [int(k) for k in f["index/steps"][()]]

    @property
    def steps(self):
        return list(self._steps)

    def step(self, k):
        if k not in self._steps:
            raise self._missing(k)
        return Step(self.path, f"/steps/{k:04d}")

    def extract(self, k: int, out, pfem_bin=None) -> Path:
        """``pfem extract ARCHIVE --step K -o OUT`` (checks the step's data hash)."""
        run_pfem(["extract", self.path, "--step", k, "-o", out], pfem_bin)
        return Path(out)


def schema_of(path) -> str | None:
    """The root attribute ``schema`` of an HDF5 file (``pfem-state``,
    ``pfem-archive``), None when it has none; PfemFileError when the file
    cannot be read as HDF5."""
    try:
        with h5py.File(path, "r") as f:
            s = f.attrs.get("schema")
    except OSError as e:
        raise PfemFileError(f"{path}: not a readable HDF5 file ({e})") from None
    return s.decode() if isinstance(s, bytes) else (None if s is None else str(s))


def open(path) -> Run:  # noqa: A001 - the package's entry point, pfem.open
    """A run folder or an archive, told apart by what the path is: a folder
    with ``step-NNNN.h5`` files, or an HDF5 file with root attribute
    ``schema = "pfem-archive"``. Anything else is a PfemFileError naming the
    path (a single state file too: read it with :func:`pfem.read_step`)."""
    p = Path(path)
    if p.is_dir():
        return RunFolder(p)
    if not p.exists():
        raise PfemFileError(f"{p}: no such file or folder")
    if not p.is_file():
        raise PfemFileError(f"{p}: not a regular file or folder")
    s = schema_of(p)
    if s == "pfem-archive":
        return Archive(p)
    if s == "pfem-state":
        raise PfemFileError(f"{p}: a single state file, not a run folder or an archive (read it with pfem.read_step)")
    raise PfemFileError(f"{p}: not a pfem archive (root attribute schema = {s!r})")
