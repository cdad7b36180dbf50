"""Read pfem's output in Python: state files, run folders and archives.

    import pfem
    run = pfem.open("out/run")            # a run folder, or an archive (pfem archive)
    run.steps                              # [0, 1, ..., N]
    st = run.step(5)                       # a Step
    st.arrays["/gauss/F"]                  # T x 2 x 2 (any schema version)
    grid = st.to_pyvista()                 # UnstructuredGrid with point and cell data
    lines = st.boundary_lines()            # PolyData of /boundary/segments
    table = run.results()                  # pfem results --json as a structured array
    events = run.separation_events()       # lost / gained segments, one row each
    rec = run.separation()                 # pfem separation --json as a dict

The numpy/h5py core has no other dependency; ``to_pyvista`` and
``boundary_lines`` need pyvista (``pip install ./python[pyvista]``),
``as_pandas=True`` needs pandas.
"""

from .binary import BinaryError, find_binary, run_pfem
from .results import INT_MISSING, ResultsError, results_from_json, separation_events, table_from_records
from .run import Archive, Run, RunFolder, open, schema_of
from .state import TENSORS, PfemFileError, Step, as_tensor, read_step

__all__ = [
    "open", "read_step", "Run", "RunFolder", "Archive", "Step", "schema_of",
    "as_tensor", "TENSORS", "PfemFileError",
    "find_binary", "run_pfem", "BinaryError",
    "results_from_json", "table_from_records", "separation_events", "INT_MISSING", "ResultsError",
]
__version__ = "0.1.0"
