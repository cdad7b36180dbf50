"""pipelines/Snakefile runs for real (local executor, reduced size): two
alphas of the uniaxial tension sweep, one of them preempted half way before
Snakemake starts (a .part folder with steps 0..3), which the rule `run`
continues with `pfem resume` to the same files as an uninterrupted run; the
merged events table holds every run's separation events. The SLURM profile
groups the runs into one job (dry run)."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

ROOT = Path(__file__).resolve().parents[2]
PIPE = ROOT / "pipelines"

import snakemake  # noqa: F401  (make venv installs scripts/requirements-snakemake.txt: missing is a failure, not a skip)
import snakemake_executor_plugin_slurm  # noqa: F401
SNAKE = [sys.executable, "-m", "snakemake", "-s", str(PIPE / "Snakefile")]


def data_hash(path):
    with h5py.File(path) as f:
        return f["provenance"].attrs["data_hash"]


def test_the_sweep_runs_resumes_a_preempted_run_and_merges_its_events(tmp_path, pfem_bin, run_pfem, small_sets):
    cfg = ["--config", "small=1", f"pfem={pfem_bin}", f"py={sys.executable}", "out=out", "alphas=0.9,1.0"]
    # alpha 1.0 was preempted after step 3: its work folder holds steps 0..3
    sets = [a for kv in small_sets("uniaxial-tension") if kv != "--set" for a in ("--set", kv)]
    part = tmp_path / "out" / "alpha-1.0.part"
    part.parent.mkdir()
    run_pfem(tmp_path, "run", PIPE / "uniaxial-tension" / "scene.toml", "-o", part, "--keep-stages", "-q", *sets,
             "--set", "alpha_shape.alpha=1.0", "--until", "3")
    # the same run uninterrupted, the oracle
    run_pfem(tmp_path, "run", PIPE / "uniaxial-tension" / "scene.toml", "-o", tmp_path / "whole", "--keep-stages", "-q",
             *sets, "--set", "alpha_shape.alpha=1.0")

    p = subprocess.run([*SNAKE, "-j2", "-d", str(tmp_path), *cfg], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    out = tmp_path / "out"
    assert not part.exists()
    assert "resuming" in (out / "logs" / "run-1.0.log").read_text()
    assert "resuming" not in (out / "logs" / "run-0.9.log").read_text()
    resumed, whole = out / "alpha-1.0", tmp_path / "whole"
    files = sorted(f.name for f in resumed.glob("step-*.h5"))
    assert files == sorted(f.name for f in whole.glob("step-*.h5"))
    for name in files:
        assert data_hash(resumed / name) == data_hash(whole / name), name
    assert json.loads((resumed / "outcome.json").read_text())["resumed_from"] == 3

    # the merged table: one row per lost or gained segment of every run, as the separation records say
    rows = list(csv.DictReader((out / "events.csv").open()))
    for a in ("0.9", "1.0"):
        rec = json.loads((out / f"separation-{a}.json").read_text())
        mine = [r for r in rows if r["run"].endswith(f"alpha-{a}")]
        assert len(mine) == sum(len(s["lost"]) + len(s["gained"]) for s in rec["steps"]) > 0
        assert {float(r["alpha"]) for r in mine} == {rec["alpha"]}
        lost = [r for r in mine if r["event"] == "lost"]
        assert len(lost) == sum(len(s["lost"]) for s in rec["steps"])
    # the merged results: every step of every run, the same values as each run's own table
    res = list(csv.DictReader((out / "results.csv").open()))
    for a in ("0.9", "1.0"):
        mine = [r for r in res if r["run"].endswith(f"alpha-{a}")]
        own = list(csv.DictReader(subprocess.run([str(pfem_bin), "results", str(out / f"alpha-{a}"), "--csv"],
                                                 capture_output=True, text=True, check=True).stdout.splitlines()))
        assert len(mine) == len(own) > 1
        for m, o in zip(mine, own):
            assert float(m["alpha"]) == float(a)
            for k, v in o.items():
                assert (float(m[k]) == float(v)) if v else m[k] == "", (a, k, m[k], v)
    summary = (out / "summary.md").read_text().splitlines()
    assert len(summary) == 4 and summary[2].startswith("| 0.9 |") and summary[3].startswith("| 1 |")
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # nothing left to do: a second snakemake runs no job
    p = subprocess.run([*SNAKE, "-j2", "-d", str(tmp_path), "-n", *cfg], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and "Nothing to be done" in p.stdout + p.stderr, p.stdout + p.stderr


def test_the_slurm_profile_groups_the_runs_into_one_job(tmp_path, pfem_bin):
    p = subprocess.run([*SNAKE, "-n", "-d", str(tmp_path), "--profile", str(PIPE / "profiles" / "slurm"),
                        "--config", "small=1", f"pfem={pfem_bin}", "out=out"], capture_output=True, text=True, timeout=120)
    text = p.stdout + p.stderr
    assert p.returncode == 0, text
    assert text.count("Group job sweep") == 1, text
    # the group (its jobs indented under it, up to the next rule at the margin) holds the 3 runs and their separations
    block = text.split("Group job sweep", 1)[1].split("\nrule ", 1)[0]
    assert block.count("    rule run:") == 3 and block.count("    rule separation:") == 3, block
    assert "slurm_partition=compute" in block
    # the figure and the tables are not in it
    assert "rule figure:" not in block and "rule table:" not in block
