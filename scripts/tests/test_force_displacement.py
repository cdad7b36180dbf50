"""scripts/plot_force_displacement.py on the small scene: the table read from
`pfem results --csv` (a file, or the binary called on the run folder) holds
every step, the displacement column is 0.8 t, and the figure is written."""

import subprocess
import sys

from conftest import REPO, SMALL_SCENE

sys.path.insert(0, str(REPO / "scripts"))
import plot_force_displacement as fd  # noqa: E402


def test_force_displacement_from_csv_and_from_the_run(tmp_path, run_pfem, pfem_bin):
    run_pfem(tmp_path, "run", SMALL_SCENE, "-o", "run", "-q")
    csv = run_pfem(tmp_path, "results", "run", "--csv").stdout
    (tmp_path / "r.csv").write_text(csv)
    a = fd.read_table(tmp_path / "r.csv")
    b = fd.read_table(tmp_path / "run", str(pfem_bin))
    assert a == b and len(a) == 5
    assert [r["bc1.uy"] for r in a] == [0.8 * (k / 4) for k in range(5)]
    assert a[0]["bc1.ry"] == 0.0 and all(r["bc1.ry"] > 0 for r in a[1:])
    assert a[0]["tool.fx"] is None
    for src in ("r.csv", "run"):
        out = tmp_path / f"fd-{src}.png"
        r = subprocess.run([sys.executable, str(REPO / "scripts/plot_force_displacement.py"), str(tmp_path / src),
                            "-x", "bc1.uy", "-y", "bc1.ry", "-o", str(out), "--pfem", str(pfem_bin)],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert r.stdout.strip() == f"{out}: 5 points" and out.stat().st_size > 1000
    bad = subprocess.run([sys.executable, str(REPO / "scripts/plot_force_displacement.py"), str(tmp_path / "r.csv"),
                          "-x", "top.uy", "-y", "bc1.ry", "-o", str(tmp_path / "x.png")], capture_output=True, text=True)
    assert bad.returncode != 0 and "no column 'top.uy'" in bad.stderr
