"""Open pfem's XDMF sidecars (and the VTKHDF view) with ParaView's readers.

Not part of the test suite (CI has no ParaView). Run it with ParaView's
pvbatch, e.g. Debian 12's ParaView 5.11 (`apt-get install paraview
python3-paraview`):

    pfem run tests/fixtures/small.toml -o /tmp/run && pfem archive /tmp/run -o /tmp/a.h5
    pvbatch scripts/check_paraview.py /tmp/run/run.xdmf /tmp/a.h5.xdmf /tmp/run/step-0004.h5

For each .xdmf file it prints, with the Xdmf3 reader (Xdmf3ReaderS) and the
legacy XDMF reader (XDMFReader), the time values and, at the last time, each
block's name, class, points, cells, cell types and arrays (name, tuples,
components). For each .h5 file it tries the VTKHDF reader on the state's
/VTKHDF view. Paths are made absolute first: ParaView 5.11's Xdmf3 reader
joins a bare relative file name and the sidecar's own paths wrongly.
"""

import os
import sys

from paraview import servermanager as sm
from paraview.simple import XDMFReader, Xdmf3ReaderS

try:
    from paraview.simple import VTKHDFReader
except ImportError:  # older ParaView
    VTKHDFReader = None


def arrays(fd):
    return [(fd.GetArray(i).GetName(), fd.GetArray(i).GetNumberOfTuples(), fd.GetArray(i).GetNumberOfComponents())
            for i in range(fd.GetNumberOfArrays()) if fd.GetArray(i) is not None]


def show(o, indent="  "):
    if o is None:
        print(indent + "no output")
        return
    if o.IsA("vtkMultiBlockDataSet"):
        for i in range(o.GetNumberOfBlocks()):
            md = o.GetMetaData(i)
            name = md.Get(o.NAME()) if md is not None and md.Has(o.NAME()) else f"block {i}"
            print(f"{indent}{name}:")
            show(o.GetBlock(i), indent + "  ")
        return
    if o.IsA("vtkMultiPieceDataSet"):
        for i in range(o.GetNumberOfPieces()):
            print(f"{indent}piece {i}:")
            show(o.GetPiece(i), indent + "  ")
        return
    types = sorted({o.GetCellType(i) for i in range(o.GetNumberOfCells())}) if o.IsA("vtkDataSet") else []
    print(f"{indent}{o.GetClassName()}: {o.GetNumberOfPoints()} points, {o.GetNumberOfCells()} cells, types {types}")
    print(f"{indent}  point data {arrays(o.GetPointData())}")
    print(f"{indent}  cell data  {arrays(o.GetCellData())}")
    print(f"{indent}  field data {arrays(o.GetFieldData())}")


def times_of(r):
    tv = r.TimestepValues
    return list(tv) if hasattr(tv, "__len__") else ([tv] if tv is not None else [])


for path in map(os.path.abspath, sys.argv[1:]):
    if path.endswith(".xdmf"):
        for label, make in [("Xdmf3ReaderS", lambda p: Xdmf3ReaderS(FileName=[p])),
                            ("XDMFReader (legacy)", lambda p: XDMFReader(FileNames=[p]))]:
            print(f"== {path}: {label}")
            r = make(path)
            r.UpdatePipelineInformation()
            t = times_of(r)
            print(f"  time values {t}")
            r.UpdatePipeline(t[-1] if t else 0.0)
            show(sm.Fetch(r))
    else:
        print(f"== {path}: VTKHDFReader")
        if VTKHDFReader is None:
            print("  this ParaView has no VTKHDF reader")
            continue
        try:
            r = VTKHDFReader(FileName=[path])
            r.UpdatePipeline()
            show(sm.Fetch(r))
        except Exception as e:  # report, go on with the next file
            print(f"  failed: {e}")
