"""results(): `pfem results --json` turned into a table. The command is being
added to pfem in parallel, so a fake binary (a script that prints JSON of the
documented contract) stands in for it; separation_events() on a record."""

import json
import os
import stat
import sys

import numpy as np
import pytest

import pfem

# Two [[bc]] entries (one named "top", one unnamed: bc1), a scene without a tool.
ROWS = [
    {"step": 0, "load_factor": 0.0, "time": 0.0, "top.ux": 0.0, "top.uy": 0.0, "top.rx": None, "top.ry": None,
     "bc1.ux": 0.0, "bc1.uy": 0.0, "bc1.rx": None, "bc1.ry": None, "energy": 0.0, "tool.fx": None, "tool.fy": None,
     "max_penetration": None, "lost": None, "gained": None, "pieces": None, "free": None, "newton_iterations": None},
    {"step": 1, "load_factor": 0.5, "time": 0.5, "top.ux": 0.0, "top.uy": 0.25, "top.rx": -0.0, "top.ry": 12.5,
     "bc1.ux": 0.0, "bc1.uy": 0.0, "bc1.rx": 0.0, "bc1.ry": -12.5, "energy": 1.5625, "tool.fx": None, "tool.fy": None,
     "max_penetration": None, "lost": 0, "gained": 0, "pieces": 1, "free": 0, "newton_iterations": 4},
    {"step": 2, "load_factor": 1.0, "time": 1.0, "top.ux": 0.0, "top.uy": 0.5, "top.rx": 0.0, "top.ry": 24.0,
     "bc1.ux": 0.0, "bc1.uy": 0.0, "bc1.rx": 0.0, "bc1.ry": -24.0, "energy": 6.0, "tool.fx": None, "tool.fy": None,
     "max_penetration": None, "lost": 3, "gained": 1, "pieces": 2, "free": 5, "newton_iterations": 6},
]


def fake_pfem(tmp_path, stdout, code=0, name="pfem"):
    """An executable that records its arguments and prints stdout."""
    p = tmp_path / name
    p.write_text(f"#!{sys.executable}\nimport sys, json\n"
                 f"open({str(tmp_path / 'args.json')!r}, 'w').write(json.dumps(sys.argv[1:]))\n"
                 f"sys.stdout.write({stdout!r})\nsys.stderr.write('fake error\\n' if {code} else '')\nsys.exit({code})\n")
    p.chmod(p.stat().st_mode | stat.S_IXUSR)
    return p


def test_results_is_a_structured_array_in_column_order(small_run, tmp_path, monkeypatch):
    folder, _ = small_run
    exe = fake_pfem(tmp_path, json.dumps(ROWS))
    monkeypatch.setenv("PFEM_BIN", str(exe))
    t = pfem.open(folder).results()
    assert json.loads((tmp_path / "args.json").read_text()) == ["results", str(folder), "--json"]
    assert list(t.dtype.names) == list(ROWS[0])
    assert len(t) == 3
    for n in ("step", "lost", "gained", "pieces", "free", "newton_iterations"):
        assert t.dtype[n] == np.int64, n
    for n in ("load_factor", "time", "top.ry", "bc1.rx", "energy", "tool.fx", "max_penetration"):
        assert t.dtype[n] == np.float64, n
    # null: NaN in a float column, -1 in an integer column
    assert np.isnan(t["top.ry"][0]) and np.isnan(t["tool.fx"]).all()
    assert t["newton_iterations"][0] == pfem.INT_MISSING == -1
    np.testing.assert_array_equal(t["step"], [0, 1, 2])
    np.testing.assert_array_equal(t["top.ry"][1:], [12.5, 24.0])
    np.testing.assert_array_equal(t["newton_iterations"], [-1, 4, 6])
    # equilibrium of the fake data: the two sets' reactions balance
    np.testing.assert_array_equal(t["top.ry"][1:] + t["bc1.ry"][1:], 0.0)


def test_results_as_pandas_has_nullable_integers(small_run, tmp_path):
    pd = pytest.importorskip("pandas")
    folder, _ = small_run
    df = pfem.open(folder).results(pfem_bin=fake_pfem(tmp_path, json.dumps(ROWS)), as_pandas=True)
    assert list(df.columns) == list(ROWS[0])
    assert str(df["lost"].dtype) == "Int64" and df["lost"].isna().tolist() == [True, False, False]
    assert df["lost"][2] == 3 and np.isnan(df["top.rx"][0]) and df["energy"][2] == 6.0
    assert pd.isna(df["newton_iterations"][0])


def test_results_without_pandas_says_so(small_run, tmp_path, monkeypatch):
    folder, _ = small_run
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas fails
    with pytest.raises(ImportError, match="as_pandas=True needs pandas"):
        pfem.open(folder).results(pfem_bin=fake_pfem(tmp_path, json.dumps(ROWS)), as_pandas=True)


def test_bad_output_and_failures_are_named(small_run, tmp_path, monkeypatch):
    folder, _ = small_run
    run = pfem.open(folder)
    with pytest.raises(pfem.ResultsError, match="not JSON"):
        run.results(pfem_bin=fake_pfem(tmp_path, "oops"))
    with pytest.raises(pfem.ResultsError, match="a JSON array of objects"):
        run.results(pfem_bin=fake_pfem(tmp_path, '{"step": 1}'))
    bad = [dict(ROWS[0]), {k: v for k, v in ROWS[1].items() if k != "energy"}]
    with pytest.raises(pfem.ResultsError, match="row 1 has the keys"):
        run.results(pfem_bin=fake_pfem(tmp_path, json.dumps(bad)))
    with pytest.raises(pfem.BinaryError, match=r"pfem results .* \(exit 2\): fake error"):
        run.results(pfem_bin=fake_pfem(tmp_path, "", code=2))
    assert len(run.results(pfem_bin=fake_pfem(tmp_path, "[]"))) == 0


def test_a_missing_binary_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("PFEM_BIN", str(tmp_path / "nope"))
    with pytest.raises(pfem.BinaryError, match="PFEM_BIN=.*nope: not an executable file"):
        pfem.find_binary()
    with pytest.raises(pfem.BinaryError, match="pfem_bin=.*nope2: not an executable file"):
        pfem.find_binary(tmp_path / "nope2")
    # the argument wins over the environment, the environment over PATH
    exe = fake_pfem(tmp_path, "[]", name="other")
    assert pfem.find_binary(exe) == str(exe)
    monkeypatch.setenv("PFEM_BIN", str(exe))
    monkeypatch.setenv("PATH", str(tmp_path) + os.pathsep + os.environ["PATH"])
    assert pfem.find_binary() == str(exe)
    # nothing anywhere
    monkeypatch.delenv("PFEM_BIN")
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    monkeypatch.setattr(pfem.binary, "_REPO", tmp_path)
    with pytest.raises(pfem.BinaryError, match="no pfem binary: pass pfem_bin=..., set PFEM_BIN, put pfem on PATH"):
        pfem.find_binary()


def test_separation_events_one_row_per_segment():
    rec = {"steps": [
        {"step": 1, "lost": [], "gained": []},
        {"step": 2, "lost": [{"ids": [3, 4], "stretch": 2.1, "cause": "stretched"},
                             {"ids": [5, 6], "stretch": 0.4, "cause": "particle_in_circle"}],
         "gained": [{"ids": [3, 5], "stretch": 1.0, "interior": False}]},
    ]}
    ev = pfem.separation_events(rec)
    assert list(ev.dtype.names) == ["step", "event", "id_a", "id_b", "stretch", "cause"]
    assert ev["event"].tolist() == ["lost", "lost", "gained"]
    assert ev["cause"].tolist() == ["stretched", "particle_in_circle", ""]
    np.testing.assert_array_equal(ev["id_b"], [4, 6, 5])
    assert len(pfem.separation_events({"steps": []})) == 0


def test_results_of_the_real_binary_match_the_step_files(small_run, pfem_bin):
    """The real `pfem results`: the run folder and its archive give the same
    table, and each row agrees with the step file it comes from (load factor
    step/count, the stored /solution/bc_reaction, the mesh's pieces) — read
    with h5py through the package, not through the binary."""
    folder, archive = small_run
    run = pfem.open(folder)
    t = run.results(pfem_bin=pfem_bin)
    ta = pfem.open(archive).results(pfem_bin=pfem_bin)
    assert t.dtype == ta.dtype
    for n in t.dtype.names:
        np.testing.assert_array_equal(t[n], ta[n], err_msg=n)
    np.testing.assert_array_equal(t["step"], run.steps)
    count = int(run.step(0).scene["steps"]["count"])
    bcs = run.step(0).scene["bc"]
    prefixes = [b.get("name", f"bc{k}") for k, b in enumerate(bcs)]
    for i, k in enumerate(run.steps):
        assert t["load_factor"][i] == k / count
        if k == 0:
            continue
        st = run.step(k)
        r = st.arrays["/solution/bc_reaction"].reshape(-1, 2)
        for j, p in enumerate(prefixes):
            assert t[f"{p}.rx"][i] == r[j, 0] and t[f"{p}.ry"][i] == r[j, 1], (k, p)
        assert t["pieces"][i] == len(np.unique(st.arrays["/mesh/piece"]))
        assert t["newton_iterations"][i] >= 1
    # a body in equilibrium without a tool or body force: the reactions balance
    if "tool" not in run.step(0).scene:
        for i in range(1, len(t)):
            for c in ("rx", "ry"):
                total = sum(t[f"{p}.{c}"][i] for p in prefixes)
                scale = max(abs(t[f"{p}.{c}"][i]) for p in prefixes) + 1.0
                assert abs(total) < 1e-6 * scale, (i, c, total)
