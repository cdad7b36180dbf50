"""The figure scripts draw non-empty PNGs from small runs (off-screen)."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = ROOT / "scripts"
PIPE = ROOT / "pipelines"


@pytest.fixture(scope="module")
def run(run_pfem):
    """run(example, out, *sets): `pfem run` of a pipeline's scene with --set overrides."""

    def go(example, out, *sets):
        run_pfem(out.parent, "run", PIPE / example / "scene.toml", "-o", out, "--keep-stages", "-q",
                 *[a for kv in sets for a in ("--set", kv)])
        return out

    return go


def script(name, *args):
    """A script's stdout (it finds the binary as pfemio.pfem_bin(): PFEM_BIN, set by the pfem_bin fixture)."""
    p = subprocess.run([sys.executable, str(SCRIPTS / name), *map(str, args)], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    return p.stdout


def assert_png(path, min_bytes=8000):
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > min_bytes, f"{path}: only {len(data)} bytes"
    assert len(data) < 300_000


@pytest.fixture(scope="module")
def shear(tmp_path_factory, run):
    return run("simple-shear", tmp_path_factory.mktemp("f") / "shear", "particles.spacing=1.0", "steps.count=12")


def test_plot_triangle(tmp_path, run):
    d = run("single-triangle", tmp_path / "tri", "steps.count=20")
    out = script("plot_triangle.py", d, "-o", tmp_path / "t.png")
    assert "crosses 4 between stretch 1.9" in out
    assert_png(tmp_path / "t.png")


def test_plot_lambda_c_state_and_run(shear, tmp_path):
    script("plot_lambda_c.py", shear / "step-0005.h5", "-o", tmp_path / "a.png")
    assert_png(tmp_path / "a.png")
    out = script("plot_lambda_c.py", shear, "--step", "critical", "-o", tmp_path / "b.png")
    assert "step" in out
    assert_png(tmp_path / "b.png")
    script("plot_lambda_c.py", shear / "step-0001.h5", "--undeformed", "-o", tmp_path / "c.png")
    assert_png(tmp_path / "c.png")


def test_plot_segment_stretch_and_circles(shear, tmp_path):
    script("plot_segment_stretch.py", shear, "-o", tmp_path / "s.png")
    assert_png(tmp_path / "s.png")
    script("plot_circles.py", shear, "-o", tmp_path / "c.png")
    assert_png(tmp_path / "c.png")


def test_sweep_figure_and_table(tmp_path, run):
    dirs = [run("uniaxial-tension", tmp_path / f"a{a}", "particles.spacing=2.0", "steps.count=8", f"alpha_shape.alpha={a}")
            for a in (0.9, 1.1)]
    script("plot_segment_stretch.py", *dirs, "-o", tmp_path / "sw.png")
    assert_png(tmp_path / "sw.png")
    script("sweep_table.py", *dirs, "-o", tmp_path / "t.md")
    rows = (tmp_path / "t.md").read_text().splitlines()
    assert len(rows) == 4 and rows[2].startswith("| 0.9 |") and rows[3].startswith("| 1.1 |")


def test_plot_lambda_c_pyvista_backend(shear, tmp_path):
    pytest.importorskip("pyvista")
    script("plot_lambda_c.py", shear, "--step", "critical", "--backend", "pyvista", "-o", tmp_path / "pv.png")
    assert_png(tmp_path / "pv.png")


def test_plot_lambda_c_on_an_archive_is_the_run_folders_figure(shear, tmp_path, run_pfem):
    run_pfem(tmp_path, "archive", shear, "-o", tmp_path / "a.h5")
    out_a = script("plot_lambda_c.py", tmp_path / "a.h5", "--step", "critical", "-o", tmp_path / "a.png")
    out_d = script("plot_lambda_c.py", shear, "--step", "critical", "-o", tmp_path / "d.png")
    assert out_a.replace("a.png", "") == out_d.replace("d.png", "")
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "d.png").read_bytes()
    for name in ("plot_segment_stretch.py", "plot_circles.py"):
        script(name, tmp_path / "a.h5", "-o", tmp_path / f"{name}.png")
        assert_png(tmp_path / f"{name}.png")
    # not a run: the path is named, no traceback
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    p = subprocess.run([sys.executable, str(SCRIPTS / "plot_lambda_c.py"), str(tmp_path / "junk.h5"), "-o", str(tmp_path / "j.png")],
                       capture_output=True, text=True)
    assert p.returncode != 0 and "junk.h5: not a readable HDF5 file" in p.stderr and "Traceback" not in p.stderr


def test_colour_range_fits_the_field_and_marks_4_alpha_squared(shear, tmp_path):
    import numpy as np

    import pfem
    import pfemplot
    import plot_lambda_c

    st = pfem.open(shear).step(5)
    lam = st.lambda_c_max
    crit = 4 * st.alpha ** 2
    lo, hi = plot_lambda_c.plot(st, tmp_path / "x.png")
    # the range is the field's: up to its largest value (far below 4 alpha^2 here)
    assert lo == min(1.0, lam.min()) and hi == lam.max() < crit
    # oracle on made-up fields: inside, beyond, uniform, empty
    assert pfemplot.colour_range([1.2, 3.0, 5.0], 4.0) == (1.0, 5.0)
    assert pfemplot.colour_range([0.8, 1.5], 4.0) == (0.8, 1.5)
    lo, hi = pfemplot.colour_range([2.0, 2.0], 4.0)
    assert lo == 1.0 and hi == 2.0
    lo, hi = pfemplot.colour_range([0.5, 0.5], 4.0)
    assert lo == 0.5 and hi == pytest.approx(0.51)
    assert pfemplot.colour_range([], 4.0) == (1.0, 4.0)
    # on the bar: a tick at 4 alpha^2 inside the range, a note beyond it
    fig, ax = pfemplot.plt.subplots()
    pc = ax.tripcolor(st.x[:, 0], st.x[:, 1], st.triangles, facecolors=lam, vmin=1.0, vmax=5.0)
    cb = pfemplot.lambda_colorbar(fig, pc, crit, ax=ax)
    assert crit in list(cb.get_ticks())
    pc.set_clim(1.0, 2.0)
    cb2 = pfemplot.lambda_colorbar(fig, pc, crit, ax=ax)
    assert any("above" in t.get_text() for t in cb2.ax.texts)
    pfemplot.plt.close(fig)
    assert np.isfinite(lam).all()


def test_lost_segments_are_drawn_above_the_tool(tmp_path, run):
    import pfem
    import pfemplot

    d = run("vertical-cutting", tmp_path / "vc", "particles.spacing=0.5", "steps.count=18")
    st, lost, _ = pfemplot.open_input(d, "critical")
    assert lost, "the reduced vertical cutting loses a segment (pipelines/README.md)"
    fig, ax = pfemplot.plt.subplots()
    pfemplot.draw_tool(ax, st, lost, fig=fig)
    tool = [p for p in ax.patches if p.get_facecolor()[:3] == pfemplot.plt.matplotlib.colors.to_rgb("0.75")][0]
    red = [c for c in ax.collections if c.get_label() == "lost at next detection"][0]
    assert red.get_zorder() > tool.get_zorder()
    pfemplot.plt.close(fig)
    assert isinstance(st, pfem.Step)


def test_gif_is_wide_with_a_colour_bar_and_fixed_axes(tmp_path, run):
    from PIL import Image

    import animate

    d = run("vertical-cutting", tmp_path / "vc", "particles.spacing=0.5", "steps.count=18")
    drawn = animate.render(d, tmp_path / "c.gif", n_frames=6)
    im = Image.open(tmp_path / "c.gif")
    assert im.size[0] >= 800 and im.n_frames == len(drawn) == 6
    # the same window and colour range in every frame, holding every frame's particles
    assert len({(x, y, c) for _, x, y, c in drawn}) == 1
    import pfem
    run_ = pfem.open(d)
    (x0, x1), (y0, y1) = drawn[0][1], drawn[0][2]
    lo, hi = drawn[0][3]
    for k, *_ in drawn:
        st = run_.step(k)
        assert x0 <= st.x[:, 0].min() and st.x[:, 0].max() <= x1 and y0 <= st.x[:, 1].min() and st.x[:, 1].max() <= y1
        assert lo <= st.lambda_c_max.min() and st.lambda_c_max.max() <= hi
    # the colour bar: its axes are part of the figure (two axes per frame), seen as a strip right of the plot
    frame = np.asarray(im.convert("RGB"))
    right = frame[:, int(0.86 * im.size[0]):int(0.885 * im.size[0])]
    assert right.std() > 10, "no colour bar right of the plot"


def test_every_axis_has_a_label_with_units(shear, tmp_path):
    import matplotlib.pyplot as plt

    import plot_circles

    seen = []
    orig = plt.Figure.savefig

    def spy(fig, *a, **k):
        seen.extend(ax for ax in fig.axes if ax.get_label() != "<colorbar>")
        return orig(fig, *a, **k)

    plt.Figure.savefig = spy
    try:
        plot_circles.main([str(shear), "-o", str(tmp_path / "c.png")])
    finally:
        plt.Figure.savefig = orig
    assert seen
    for ax in seen:
        assert "[" in ax.get_xlabel() and "[" in ax.get_ylabel(), (ax.get_xlabel(), ax.get_ylabel())
