"""One state of a run: a step file, a stage file, or one step inside an archive.

A :class:`Step` reads its datasets lazily (each the first time it is asked
for) by the state file's own names, ``step.arrays["/particles/x"]``, as
docs/state-layout.md lists them. Two kinds of dataset are normalised on
reading, so that code written against one schema version reads the others:

- **tensors** (:data:`TENSORS`, and any dataset whose trailing shape is 2 x 2)
  always come back as ``n x 2 x 2`` with ``A[k, i, j] = A_ij``: schema v1/v2
  store them so, schema v3 stores rows ``(xx, xy, yx, yy)`` (``n x 4``);
  :func:`as_tensor` is the one place that turns either into the other;
- **index tables** (:data:`TABLE_WIDTH`: segments, triangles, lost and gained
  ids, ...) come back as ``n x k`` even when an empty table is stored as
  shape ``(0,)``.

``step.to_pyvista()`` and ``step.boundary_lines()`` build pyvista meshes from
these arrays with numpy (not from the file's ``/VTKHDF`` view).
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

#: Datasets that hold one 2 x 2 tensor per row.
TENSORS = frozenset({"/particles/F", "/gauss/F", "/gauss/F_old", "/gauss/stress", "/transfer/gauss_F"})

#: Index tables and their row width (an empty one may be stored as ``(0,)``).
TABLE_WIDTH = {
    "/boundary/segments": 2,
    "/boundary/lost": 2,
    "/boundary/gained": 2,
    "/mesh/triangles": 3,
    "/mesh/dangling": 2,
    "/transfer/triangles": 3,
    "/contact/polygon": 2,
    "/solution/newton": 5,
}

#: Groups whose per-particle datasets (first dimension N) are point data of the pyvista mesh.
POINT_GROUPS = ("particles", "solution", "contact", "boundary")
#: Groups whose per-triangle datasets (first dimension T) are cell data of the pyvista mesh.
CELL_GROUPS = ("gauss", "mesh")


# per-particle or per-triangle by shape only by accident (B bc entries, K free particles), or the points themselves
_NOT_FIELDS = frozenset({"/particles/x", "/solution/bc_reaction", "/mesh/free"})


class PfemFileError(ValueError):
    """A file or folder that is not what pfem wrote, named in the message."""


def as_tensor(a) -> np.ndarray:
    """A tensor dataset as ``n x 2 x 2`` (``A[k, i, j] = A_ij``), from either
    layout: ``n x 2 x 2`` (schema v1, v2) or ``n x 4`` rows ``(xx, xy, yx, yy)``
    (schema v3). Row-major order makes both the same ``reshape(-1, 2, 2)``;
    anything else (``n x 3``, ``n x 2 x 3``) is refused."""
    a = np.asarray(a)
    if a.size == 0:
        return a.reshape(0, 2, 2)
    if a.shape[1:] not in ((2, 2), (4,)):
        raise PfemFileError(f"a tensor dataset must be n x 2 x 2 or n x 4, not {a.shape}")
    return a.reshape(-1, 2, 2)


def _text(v) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def _attr(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v


class Arrays(Mapping):
    """The datasets of one state by absolute path (``"/particles/x"``), read on
    first access and kept. Iterating lists every dataset's path."""

    def __init__(self, file: Path, prefix: str):
        self._file, self._prefix, self._cache, self._names = file, prefix, {}, None

    def _h5path(self, name: str) -> str:
        if not name.startswith("/"):
            name = "/" + name
        return self._prefix + name

    def __getitem__(self, name: str) -> np.ndarray:
        key = name if name.startswith("/") else "/" + name
        if key not in self._cache:
            with h5py.File(self._file, "r") as f:
                obj = f.get(self._h5path(key))
                if not isinstance(obj, h5py.Dataset):
                    raise KeyError(f"{self._file}: no dataset {key}" + (f" in {self._prefix}" if self._prefix else ""))
                a = obj[()]
            if key in TENSORS or (a.ndim == 3 and a.shape[1:] == (2, 2)):
                a = as_tensor(a)
            elif key in TABLE_WIDTH and a.size == 0:
                a = a.reshape(0, TABLE_WIDTH[key])
            self._cache[key] = a
        return self._cache[key]

    def _list(self):
        if self._names is None:
            names = []
            with h5py.File(self._file, "r") as f:
                root = f[self._prefix] if self._prefix else f

                # By links, not by objects: in schema v3 the view's arrays are
                # hard links to the state's datasets (one object, two names),
                # and visititems would list each object once, perhaps by its
                # /VTKHDF name only.
                def visit(name, link):
                    if not name.startswith("VTKHDF") and isinstance(root.get(name), h5py.Dataset):
                        names.append("/" + name)

                root.visititems_links(visit)
            self._names = sorted(names)
        return self._names

    def __contains__(self, name) -> bool:
        key = name if str(name).startswith("/") else "/" + str(name)
        return key in self._cache or key in self._list()

    def __iter__(self):
        return iter(self._list())

    def __len__(self) -> int:
        return len(self._list())


class Step:
    """One pfem state (see the module doc). ``file`` is the HDF5 file,
    ``prefix`` the group that holds the state (``""`` for a state file,
    ``"/steps/0007"`` inside an archive)."""

    def __init__(self, file, prefix: str = ""):
        self.file = Path(file)
        self.prefix = prefix.rstrip("/")
        self.arrays = Arrays(self.file, self.prefix)
        self._attrs = {}
        try:
            root = self.attrs("/")
        except OSError as e:
            raise PfemFileError(f"{self.file}: not a readable HDF5 file ({e})") from None
        if root.get("schema") != "pfem-state":
            where = f"{self.file}{' ' + self.prefix if self.prefix else ''}"
            raise PfemFileError(f"{where}: not a pfem state (root attribute schema = {root.get('schema')!r})")
        #: load step (``/@step``)
        self.number = int(root["step"])
        #: the stage that wrote it (``/@stage``): init, detect, mesh, solve or project
        self.stage = str(root["stage"])
        #: ``/@schema_version``
        self.schema_version = int(root["schema_version"])

    def __repr__(self):
        return f"Step({self.number}, stage={self.stage!r}, file={str(self.file)!r}{', ' + self.prefix if self.prefix else ''})"

    # ------------------------------------------------------------ attributes

    def attrs(self, group: str = "/") -> dict:
        """The attributes of a group (``"/"``, ``"/boundary"``, ``"/solution"``, ...)
        as Python values; ``{}`` when the state has no such group."""
        g = group if group.startswith("/") else "/" + group
        if g not in self._attrs:
            with h5py.File(self.file, "r") as f:
                path = (self.prefix + g) if g != "/" else (self.prefix or "/")
                obj = f.get(path)
                self._attrs[g] = {} if obj is None else {k: _attr(v) for k, v in obj.attrs.items()}
        return self._attrs[g]

    def has(self, group: str) -> bool:
        """Whether the state has the group (``"boundary"``, ``"mesh"``, ``"contact"``, ...)."""
        with h5py.File(self.file, "r") as f:
            return (self.prefix + "/" + group.strip("/")) in f

    @property
    def scene(self) -> dict:
        """The resolved scene (``/scene@toml``) as a dict."""
        if "_scene" not in self.__dict__:
            self._scene = tomllib.loads(_text(self.attrs("/scene")["toml"]))
        return self._scene

    @property
    def sets(self) -> dict:
        """``{name: row indices}`` of ``/sets``."""
        return {k[len("/sets/"):]: self.arrays[k] for k in self.arrays if k.startswith("/sets/")}

    def _get(self, name, empty_shape, dtype=float):
        return self.arrays[name] if name in self.arrays else np.zeros(empty_shape, dtype)

    # ------------------------------------------------------------ common arrays
    # (absent ones come back empty with the right number of columns)

    @property
    def ids(self):
        return self.arrays["/particles/id"]

    @property
    def x(self):
        return self.arrays["/particles/x"]

    @property
    def X0(self):
        return self.arrays["/particles/X0"]

    @property
    def F(self):
        return self.arrays["/particles/F"]

    @property
    def n_particles(self) -> int:
        return int(self.ids.shape[0])

    @property
    def triangles(self):
        return self._get("/mesh/triangles", (0, 3), np.int64)

    @property
    def segments(self):
        return self._get("/boundary/segments", (0, 2), np.int64)

    @property
    def eig_C(self):
        return self._get("/gauss/eig_C", (0, 2))

    @property
    def lambda_c_max(self):
        """lambda_C,max per triangle (``/gauss/eig_C[:, 0]``)."""
        return self.eig_C[:, 0]

    @property
    def polygon(self):
        """The tool polygon (``/contact/polygon``) or None without a tool."""
        return self.arrays["/contact/polygon"] if "/contact/polygon" in self.arrays else None

    @property
    def alpha(self) -> float:
        """``/boundary@alpha``, else the scene's ``alpha_shape.alpha``."""
        a = self.attrs("/boundary").get("alpha")
        return float(a if a is not None else self.scene.get("alpha_shape", {}).get("alpha", 1.0))

    @property
    def r(self):
        """``/boundary@r`` (mm) or None before detect."""
        return self.attrs("/boundary").get("r")

    @property
    def h_min(self):
        """``/boundary@h_min`` (mm), else ``/particles@h_min_reference``."""
        h = self.attrs("/boundary").get("h_min")
        return h if h is not None else self.attrs("/particles").get("h_min_reference")

    def rows_of(self, ids) -> np.ndarray:
        """Rows of particle ids, same shape (``/boundary/lost`` holds ids, not
        rows); a missing id is a KeyError naming it and the file."""
        if "_lut" not in self.__dict__:
            self._lut = {int(v): k for k, v in enumerate(self.ids)}
        ids = np.asarray(ids, dtype=np.int64)
        try:
            return np.array([self._lut[int(i)] for i in ids.ravel()], dtype=np.int64).reshape(ids.shape)
        except KeyError as e:
            raise KeyError(f"{self.file}: no particle with id {e.args[0]}") from None

    # ------------------------------------------------------------ pyvista

    def _points(self):
        x = self.x
        return np.column_stack([x, np.zeros(len(x))])

    def to_pyvista(self):
        """The state as a pyvista ``UnstructuredGrid``: points ``/particles/x``
        (z = 0); cells the triangles of ``/mesh/triangles`` (``VTK_TRIANGLE``),
        or one ``VTK_VERTEX`` per particle before meshing; point data every
        per-particle dataset of /particles, /solution, /contact and /boundary
        except ``x`` (named by path without the leading slash,
        ``particles/F``, ``solution/u``, ``contact/gap``; tensors flattened to
        ``n x 4`` rows xx, xy, yx, yy); cell data (meshed states) every
        per-triangle dataset of /gauss and /mesh except the triangles
        (``gauss/eig_C``, ``mesh/piece``, ...); field data ``step``."""
        import pyvista as pv

        n, tri = self.n_particles, self.triangles
        if len(tri):
            cells = np.column_stack([np.full(len(tri), 3), tri]).ravel()
            types = np.full(len(tri), pv.CellType.TRIANGLE, np.uint8)
        else:
            cells = np.column_stack([np.ones(n, np.int64), np.arange(n)]).ravel()
            types = np.full(n, pv.CellType.VERTEX, np.uint8)
        grid = pv.UnstructuredGrid(cells, types, self._points())
        for name in self.arrays:
            group = name.split("/")[1]
            if group not in POINT_GROUPS + CELL_GROUPS:
                continue
            a = self.arrays[name]
            if a.ndim == 0 or name in TABLE_WIDTH or name in _NOT_FIELDS or name.startswith("/sets/"):
                continue
            flat = a.reshape(len(a), -1) if a.ndim > 2 else a
            if group in POINT_GROUPS and a.shape[0] == n:
                grid.point_data[name[1:]] = flat
            elif group in CELL_GROUPS and len(tri) and a.shape[0] == len(tri):
                grid.cell_data[name[1:]] = flat
        grid.field_data["step"] = np.array([self.number])
        return grid

    def boundary_lines(self):
        """The boundary (``/boundary/segments``) as a pyvista ``PolyData`` of
        line cells on the points ``/particles/x`` (z = 0), with cell data
        ``kind``, ``stretch`` and ``continuum_stretch`` (one value per
        segment). Empty (no lines) before detect."""
        import pyvista as pv

        segs = self.segments
        poly = pv.PolyData(self._points(), lines=np.column_stack([np.full(len(segs), 2), segs]).ravel() if len(segs) else None)
        if len(segs):
            for k in ("kind", "stretch", "continuum_stretch"):
                if f"/boundary/{k}" in self.arrays:
                    poly.cell_data[k] = self.arrays[f"/boundary/{k}"]
        return poly


def read_step(path) -> Step:
    """One state file (a step file, a stage file or ``pfem extract``'s output)."""
    p = Path(path)
    if not p.is_file():
        raise PfemFileError(f"{p}: no such file")
    return Step(p, "")
