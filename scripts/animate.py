#!/usr/bin/env python3
"""GIF of a run with a rigid tool: lambda_C,max on the deformed workpiece and
the tool (scripts/plot_tool.py) for a few evenly spaced step files of a run
folder (Make layout or `pfem run` output), or of an archive written by
`pfem archive` (the chosen steps are taken out with `pfem extract ARCHIVE
--step N`, binary from $PFEM / $PFEM_BIN, into a temporary folder). Written
with matplotlib's PillowWriter (no imageio).

    animate.py RUNDIR|ARCHIVE.h5 -o run.gif [--frames 20] [--zoom HALFWIDTH] [--fps 4]
"""
import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import PillowWriter  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import pfemio  # noqa: E402
import plot_tool  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rundir")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--zoom", type=float, default=None)
    ap.add_argument("--fps", type=float, default=4)
    a = ap.parse_args(argv)
    tmp = None
    if Path(a.rundir).is_file():
        import h5py

        with h5py.File(a.rundir, "r") as f:
            ks = sorted(int(k) for k in f["steps"].keys() if int(k) > 0)
    else:
        files = pfemio.step_files(a.rundir)
        ks = sorted(k for k in files if k > 0)  # step 0 (init) has no mesh and no tool pose
    pick = sorted({ks[int(round(i))] for i in np.linspace(0, len(ks) - 1, min(a.frames, len(ks)))})
    if Path(a.rundir).is_file():
        tmp = tempfile.TemporaryDirectory()
        files = {}
        for k in pick:
            files[k] = Path(tmp.name) / f"step-{k:04d}.h5"
            subprocess.run([pfemio.pfem_bin(), "extract", a.rundir, "--step", str(k), "-o", str(files[k])], check=True, capture_output=True)
    fig, ax = plt.subplots(figsize=(5.0, 3.6 if not a.zoom else 4.2), dpi=60)
    w = PillowWriter(fps=a.fps)
    with w.saving(fig, a.output, dpi=60):
        for k in pick:
            ax.clear()
            st = plot_tool.read(files[k])
            plot_tool.draw(ax, st, None, a.zoom, colorbar=False)
            mx = float(st["eig_C"][:, 0].max()) if len(st.get("eig_C", [])) else float("nan")
            ax.set_title(f"step {k}: max $\\lambda_{{C,\\max}}$ {mx:.2f} (limit {4 * st.get('alpha', 1.0) ** 2:.2f})", fontsize=8)
            w.grab_frame()
    plt.close(fig)
    if tmp:
        tmp.cleanup()
    print(a.output)


if __name__ == "__main__":
    main()
