#!/usr/bin/env python3
"""Contour of lambda_C,max (/gauss/eig_C[:,0]) on the deformed workpiece
(/particles/x, /mesh/triangles) with the rigid tool (/contact/polygon, the
tool at the end of the step) drawn in grey, boundary segments
(/boundary/segments) in black, the colour range fitted to the field with the
critical value 4 alpha^2 marked on the colour bar (pfemplot.lambda_colorbar).
The segments lost at the next detection are drawn in red above the tool.
Paper Figs. 16 and 17.

    plot_tool.py STATE.h5 -o fig.png
    plot_tool.py RUNDIR|ARCHIVE.h5 --step critical|last|N [--zoom HALFWIDTH] -o fig.png
        'critical' = the last step before the detection that loses the first
        boundary segment (those segments drawn in red; without any loss the
        last step that has a mesh); 'last' = the last step file. --zoom: a square window of that half-width (mm) around the
        tool vertex nearest to the workpiece.
"""
import argparse

from pfemplot import draw_tool, open_input, plt


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("input", help="state file, run folder or archive")
    ap.add_argument("--step", default="critical")
    ap.add_argument("--zoom", type=float, default=None, help="half-width (mm) of a window around the tool tip")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args(argv)
    st, lost, _ = open_input(a.input, a.step)
    fig, ax = plt.subplots(figsize=(7.5, 5.2 if not a.zoom else 6.0), dpi=100)
    draw_tool(ax, st, lost, a.zoom, fig=fig)
    mx = float(st.lambda_c_max.max()) if len(st.lambda_c_max) else float("nan")
    ax.set_title(f"{st.scene.get('name', '')}: step {st.number}, alpha = {st.alpha:g}, "
                 f"max $\\lambda_{{C,\\max}}$ = {mx:.3f}", fontsize=10)
    fig.tight_layout()
    fig.savefig(a.output)
    print(a.output)


if __name__ == "__main__":
    main()
