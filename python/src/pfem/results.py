"""The results table of a run (``pfem results SRC --json``) as a numpy
structured array or a pandas DataFrame, and the separation events
(``pfem separation SRC --json``) as a table.

``pfem results --json`` prints a JSON array of objects, one per step in step
order, with the keys (columns) in this order: ``step``, ``load_factor``,
``time``, then for each ``[[bc]]`` entry k in scene order with prefix ``P`` =
its ``name`` or ``bc<k>``: ``P.ux``, ``P.uy``, ``P.rx``, ``P.ry``; then
``energy``, ``tool.fx``, ``tool.fy``, ``max_penetration``, ``lost``,
``gained``, ``pieces``, ``free``, ``newton_iterations``; ``null`` where a
value does not exist (step 0 has no reaction, a scene without a tool no
tool force).

**Missing values.** In the numpy array a ``null`` is NaN in a float column
and :data:`INT_MISSING` (-1) in an integer column (every integer column is a
count or a step number, never negative otherwise). With ``as_pandas=True``
integer columns are pandas' nullable ``Int64`` with ``<NA>`` instead.
"""

from __future__ import annotations

import json

import numpy as np

#: The integer columns of ``pfem results --json``; every other number column is a float.
INT_COLUMNS = frozenset({"step", "lost", "gained", "pieces", "free", "newton_iterations"})
#: The value of a null in an integer column of the numpy array.
INT_MISSING = -1


class ResultsError(ValueError):
    """Output of pfem that is not the documented JSON."""


def _column_kind(name, values):
    present = [v for v in values if v is not None]
    if name in INT_COLUMNS:
        return "i"
    if present and all(isinstance(v, bool) for v in present):
        return "b"
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return "i"
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return "f"
    return "U"


def table_from_records(records, source="pfem results --json", as_pandas=False):
    """A list of JSON objects (one per row, the same keys in the same order)
    as a structured array (columns in key order), or a DataFrame."""
    if not isinstance(records, list) or not all(isinstance(r, dict) for r in records):
        raise ResultsError(f"{source}: expected a JSON array of objects")
    if not records:
        arr = np.zeros(0, dtype=[("step", np.int64)])
        return _pandas(arr, []) if as_pandas else arr
    names = list(records[0])
    for k, r in enumerate(records):
        if list(r) != names:
            raise ResultsError(f"{source}: row {k} has the keys {list(r)}, row 0 has {names}")
    kinds = {n: _column_kind(n, [r[n] for r in records]) for n in names}
    dtype = []
    for n in names:
        if kinds[n] == "U":
            width = max(1, *(len(str(r[n])) for r in records if r[n] is not None))
            dtype.append((n, f"U{width}"))
        else:
            dtype.append((n, {"i": np.int64, "f": np.float64, "b": np.bool_}[kinds[n]]))
    arr = np.zeros(len(records), dtype=dtype)
    for n in names:
        miss = {"i": INT_MISSING, "f": np.nan, "b": False, "U": ""}[kinds[n]]
        try:
            arr[n] = [miss if r[n] is None else r[n] for r in records]
        except (TypeError, ValueError) as e:
            raise ResultsError(f"{source}: column {n!r}: {e}") from None
    if as_pandas:
        return _pandas(arr, [n for n in names if kinds[n] == "i"], {n: [r[n] is None for r in records] for n in names})
    return arr


def _pandas(arr, int_cols, missing=None):
    try:
        import pandas as pd
    except ImportError:
        raise ImportError("as_pandas=True needs pandas (pip install pandas); without it the table is a numpy structured array") from None
    df = pd.DataFrame({n: arr[n] for n in arr.dtype.names})
    for n in int_cols:
        col = df[n].astype("Int64")
        col[np.asarray(missing[n])] = pd.NA
        df[n] = col
    return df


def results_from_json(text, source="pfem results --json", as_pandas=False):
    """The JSON text of ``pfem results --json`` as a table (see the module doc)."""
    try:
        records = json.loads(text)
    except ValueError as e:
        raise ResultsError(f"{source}: not JSON ({e})") from None
    return table_from_records(records, source, as_pandas)


#: Columns of :func:`separation_events`, in order.
EVENT_COLUMNS = ("step", "event", "id_a", "id_b", "stretch", "cause")


def separation_events(record, as_pandas=False):
    """The lost and gained boundary segments of a separation record
    (``pfem separation --json``), one row per segment: ``step`` (the
    detection), ``event`` (``lost`` or ``gained``), the particle ids
    ``id_a``, ``id_b``, ``stretch`` (h/H) and ``cause`` (``""`` for a gained
    segment)."""
    rows = []
    for s in record.get("steps", []):
        for kind in ("lost", "gained"):
            for e in s.get(kind, []):
                rows.append({"step": s["step"], "event": kind, "id_a": e["ids"][0], "id_b": e["ids"][1],
                             "stretch": e.get("stretch"), "cause": e.get("cause") or ""})
    if not rows:
        arr = np.zeros(0, dtype=[("step", np.int64), ("event", "U6"), ("id_a", np.int64), ("id_b", np.int64),
                                 ("stretch", np.float64), ("cause", "U1")])
        return _pandas(arr, []) if as_pandas else arr
    return table_from_records(rows, "pfem separation --json", as_pandas)
