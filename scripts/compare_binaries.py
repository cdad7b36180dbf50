#!/usr/bin/env python3
"""Run every committed scene with two pfem binaries and check that they agree
bit for bit: a refactor's proof that it changed no result.

Usage: compare_binaries.py BASE_PFEM NEW_PFEM [--out DIR] [--scenes a.toml ...]

For every scene (default: pipelines/*/scene.toml, pipelines/work-precision/
block.toml and tests/fixtures/small.toml) at the reduced size of its pipeline
(the `--set` overrides of `make SMALL=1 sets` in the pipeline's folder;
3 steps otherwise),
with each binary:
  1. `pfem run SCENE --keep-stages` into its own folder;
  2. the stage commands by hand for the first two load steps
     (init, detect, mesh, solve, project, detect, ...);
  3. `pfem separation RUN --json` and `pfem archive RUN` + `pfem extract`.
Then, per file of the two folders:
  - `pfem diff --atol 0 --rtol 0` says they are the same (exit 0);
  - the data hashes (`pfem info --json`) are equal;
  - the provenance records agree except command line, program and commit;
  - summary.jsonl agrees line by line except the wall times;
  - the separation JSON of the new binary holds every key of the base with
    the same value (new keys are allowed).
Exit 0 when everything agrees, 1 otherwise (each difference printed).
Run by `make compare BASE=<git ref>` (which builds the base in a worktree).
"""

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def small_sets(scene):
    """The `--set` overrides of the scene's pipeline in its reduced size
    (`make SMALL=1 sets`), and the step count they give; 3 steps for a scene
    without a pipeline Makefile."""
    mk = scene.parent / "Makefile"
    if mk.is_file() and "common.mk" in mk.read_text() and scene.name == "scene.toml":
        out = subprocess.run(["make", "-s", "-C", str(scene.parent), "SMALL=1", "sets"],
                             capture_output=True, text=True, check=True).stdout.split("\n")
        sets = [v for v in out if v and v != "--set"]
    else:
        sets = ["steps.count=3"]
    steps = next(int(v.split("=", 1)[1]) for v in sets if v.startswith("steps.count="))
    return sets, steps


def pfem(exe, *args, cwd=None, check=True):
    r = subprocess.run([str(exe), *map(str, args)], cwd=cwd, capture_output=True, text=True)
    if check and r.returncode != 0:
        raise RuntimeError(f"{exe} {' '.join(map(str, args))} exited {r.returncode}:\n{r.stderr}")
    return r


def produce(exe, scene, sets, steps, out):
    """Every output of one binary for one scene, in `out`."""
    sets = [a for v in sets for a in ("--set", v)]
    out.mkdir(parents=True, exist_ok=True)
    run = out / "run"
    # A run may stop early (the body came apart) with exit 0; a Newton failure is exit 3:
    # keep whatever it wrote, the other binary must do the same.
    r = pfem(exe, "run", scene, "-o", run, "--keep-stages", "-q", *sets, check=False)
    (out / "run.exit").write_text(f"{r.returncode}\n")
    manual = out / "manual"
    manual.mkdir(exist_ok=True)
    pfem(exe, "init", scene, "-o", manual / "step-0000.h5", *sets)
    prev = manual / "step-0000.h5"
    for k in range(1, min(steps, 2) + 1):
        d, m, s = (manual / f"step-{k:04d}-{x}.h5" for x in ("detect", "mesh", "solve"))
        p = manual / f"step-{k:04d}.h5"
        pfem(exe, "detect", prev, "-o", d)
        pfem(exe, "mesh", d, "-o", m)
        if pfem(exe, "solve", m, "-o", s, check=False).returncode != 0:
            break
        pfem(exe, "project", s, "-o", p)
        prev = p
    sep = pfem(exe, "separation", run, "--json", check=False)
    (out / "separation.json").write_text(sep.stdout if sep.returncode == 0 else f"exit {sep.returncode}\n")
    if any(run.glob("step-*.h5")):
        pfem(exe, "archive", run, "-o", out / "archive.h5")
        last = max(int(p.stem[5:9]) for p in run.glob("step-????.h5"))
        pfem(exe, "extract", out / "archive.h5", "--step", last, "-o", out / "extracted.h5")


def h5_files(folder):
    return sorted(p.relative_to(folder) for p in folder.rglob("*.h5"))


def info(exe, f):
    return json.loads(pfem(exe, "info", "--json", f).stdout)


def strip_prov(recs):
    return [{k: v for k, v in r.items() if k not in ("command_line", "program", "git_commit")} for r in recs]


def contains(base, new, path=""):
    """Every key of `base` is in `new` with the same value (lists element-wise)."""
    if isinstance(base, dict):
        if not isinstance(new, dict):
            return [f"{path}: not an object"]
        errs = []
        for k, v in base.items():
            if k == "source":
                continue
            if k not in new:
                errs.append(f"{path}/{k}: missing")
            else:
                errs += contains(v, new[k], f"{path}/{k}")
        return errs
    if isinstance(base, list):
        if not isinstance(new, list) or len(base) != len(new):
            return [f"{path}: list differs in length"]
        return [e for i, (a, b) in enumerate(zip(base, new)) for e in contains(a, b, f"{path}[{i}]")]
    return [] if base == new else [f"{path}: {base!r} != {new!r}"]


PROVENANCE_KEYS = ("command_line", "program", "git_commit")


def _attr(v):
    """An attribute value with the binary-specific provenance left out."""
    if isinstance(v, bytes):
        v = v.decode()
    if isinstance(v, str):
        try:
            j = json.loads(v)
        except ValueError:
            return v
        if isinstance(j, list) and all(isinstance(x, dict) for x in j):
            return json.dumps(strip_prov(j), sort_keys=True)
        return v
    v = v.tolist() if hasattr(v, "tolist") else v
    return v.decode() if isinstance(v, bytes) else v


def h5_equal(fa, fb):
    """Every group, dataset (values and dtype, bit for bit) and attribute of two
    HDF5 files the same, but the provenance that names the binary."""
    import h5py
    import numpy as np

    def walk(f):
        items = {}
        # by links: a v3 file's view holds hard links to the state's datasets
        f.visititems_links(lambda name, link: items.__setitem__(name, f[name]))
        items[""] = f
        return items

    errs = []
    with h5py.File(fa, "r") as A, h5py.File(fb, "r") as B:
        ia, ib = walk(A), walk(B)
        if set(ia) != set(ib):
            errs.append(f": objects differ: {sorted(set(ia) ^ set(ib))[:10]}")
        for name in sorted(set(ia) & set(ib)):
            x, y = ia[name], ib[name]
            if isinstance(x, h5py.Dataset):
                if not isinstance(y, h5py.Dataset) or x.dtype != y.dtype or x.shape != y.shape:
                    errs.append(f"/{name}: dtype or shape differs")
                elif x.dtype.kind in "fc":
                    if not np.array_equal(x[()], y[()], equal_nan=True) or x[()].tobytes() != y[()].tobytes():
                        errs.append(f"/{name}: values differ")
                elif x[()].tobytes() != y[()].tobytes() if hasattr(x[()], "tobytes") else x[()] != y[()]:
                    errs.append(f"/{name}: values differ")
            for k in set(x.attrs) | set(y.attrs):
                if k in PROVENANCE_KEYS:
                    continue
                if k not in x.attrs or k not in y.attrs:
                    errs.append(f"/{name}@{k}: only in one file")
                elif json.dumps(_attr(x.attrs[k])) != json.dumps(_attr(y.attrs[k])):
                    errs.append(f"/{name}@{k}: differs")
    return errs


def compare(base_exe, new_exe, a, b):
    errs = []
    fa, fb = h5_files(a), h5_files(b)
    if fa != fb:
        errs.append(f"{a} and {b} hold different files: {sorted(set(fa) ^ set(fb))}")
    for rel in sorted(set(fa) & set(fb)):
        r = None if rel.name == "archive.h5" else pfem(new_exe, "diff", "--atol", "0", "--rtol", "0", a / rel, b / rel, check=False)
        if r is not None and r.returncode != 0:
            errs.append(f"{rel}: pfem diff exit {r.returncode}: {(r.stdout + r.stderr).strip()[:2000]}")
        if rel.name == "archive.h5":
            errs += [f"{rel}{e}" for e in h5_equal(a / rel, b / rel)]
            continue
        ia, ib = info(new_exe, a / rel), info(new_exe, b / rel)
        if ia.get("data_hash") != ib.get("data_hash"):
            errs.append(f"{rel}: data hash {ia.get('data_hash')} != {ib.get('data_hash')}")
        if strip_prov(ia.get("provenance", [])) != strip_prov(ib.get("provenance", [])):
            errs.append(f"{rel}: provenance records differ")
    for name in ("run.exit",):
        if (a / name).read_text() != (b / name).read_text():
            errs.append(f"{name}: {(a / name).read_text().strip()} != {(b / name).read_text().strip()}")
    sa, sb = a / "run" / "summary.jsonl", b / "run" / "summary.jsonl"
    if sa.exists() or sb.exists():
        la = [json.loads(x) for x in sa.read_text().splitlines()] if sa.exists() else []
        lb = [json.loads(x) for x in sb.read_text().splitlines()] if sb.exists() else []
        for x in la + lb:
            x.pop("seconds", None)
        if len(la) != len(lb):
            errs.append(f"summary.jsonl: {len(la)} lines != {len(lb)}")
        for i, (x, y) in enumerate(zip(la, lb)):
            errs += [f"summary.jsonl line {i + 1}{e}" for e in contains(x, y)]
    ja, jb = (a / "separation.json").read_text(), (b / "separation.json").read_text()
    if ja.startswith("{") and jb.startswith("{"):
        errs += [f"separation.json{e}" for e in contains(json.loads(ja), json.loads(jb))]
    elif ja != jb:
        errs.append(f"separation: {ja.strip()[:200]} != {jb.strip()[:200]}")
    return errs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base")
    ap.add_argument("new")
    ap.add_argument("--out", default=str(REPO / "build" / "compare"))
    ap.add_argument("--scenes", nargs="*")
    args = ap.parse_args(argv)
    scenes = [Path(s).resolve() for s in args.scenes] if args.scenes else sorted(
        list((REPO / "pipelines").glob("*/scene.toml")) + [REPO / "pipelines/work-precision/block.toml", REPO / "tests/fixtures/small.toml"])
    out = Path(args.out)
    bad = 0
    for scene in scenes:
        sets, steps = small_sets(scene)
        tag = f"{scene.parent.name}-{scene.stem}"
        a, b = out / tag / "base", out / tag / "new"
        for exe, d in ((args.base, a), (args.new, b)):
            subprocess.run(["rm", "-rf", str(d)], check=True)
            produce(Path(exe).resolve(), scene, sets, steps, d)
        errs = compare(args.base, Path(args.new).resolve(), a, b)
        n = len(h5_files(a))
        print(f"{tag}: {' '.join(sets)}, {n} files: " + ("same" if not errs else f"{len(errs)} difference(s)"))
        for e in errs:
            print(f"  {e}")
        bad += bool(errs)
    print("all the same" if not bad else f"{bad} scene(s) differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
