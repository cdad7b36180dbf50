#!/usr/bin/env bash
# Mechanics benchmark: one Newton iteration and a load step of pfem
# (benches/solve.rs) against DOLFINx + PETSc + MUMPS Cholesky
# (scripts/bench_solve_dolfinx.py) and scikit-fem (scripts/bench_solve_peer.py)
# on the same plane-strain neo-Hooke block, the same mesh (pfem writes it, the
# peers read it), the results checked equal.
#
#   bash scripts/bench_solve.sh [M...]     (default: 32 100 316 -> 1024, 10000, 99856 nodes)
#
# Env: ROUNDS (interleaved rounds, default 5), RUNS (repetitions inside a
# round, default 3), PEERS (default "dolfinx skfem"; drop skfem for a quicker
# run), PYTHON (scikit-fem's Python, default .venv/bin/python),
# DOLFINX_PYTHON (default /usr/bin/python3, Debian's python3-dolfinx).
#
# For each size: our bench writes the mesh, our converged displacement and
# reaction to a temporary directory; then ROUNDS rounds, each running every
# contender once in the same order (pfem 1 thread and DOLFINx pinned to core
# 0 with OMP_NUM_THREADS=OPENBLAS_NUM_THREADS=1; pfem 2 threads (element loops;
# the factorisation on 1 thread, pfem's default, and on 2); DOLFINx with
# 2 BLAS threads; scikit-fem), so all see the same machine load. The table
# gives the median over the rounds of each round's median, the ratio of
# DOLFINx-1-core's iteration to each, and the checks.
set -euo pipefail
cd "$(dirname "$0")/.."
SIZES=${*:-"32 100 316"}
ROUNDS=${ROUNDS:-5}
RUNS=${RUNS:-3}
PEERS=${PEERS:-"dolfinx skfem"}
PY=${PYTHON:-.venv/bin/python}
[ -x "$PY" ] || PY=python3
DPY=${DOLFINX_PYTHON:-/usr/bin/python3}
unset OPENBLAS_CORETYPE OPENBLAS_L2_SIZE || true

case " $PEERS " in *" skfem "*) "$PY" scripts/bench_solve_peer.py --selftest >&2 ;; esac
BIN=$(cargo bench --bench solve --no-run 2>&1 | sed -n 's/.*Executable.*(\(.*\)).*/\1/p' | tail -1)
[ -x "$BIN" ] || { echo "bench binary not found" >&2; exit 1; }
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
LOG=$TMP/log
: >"$LOG"
one() { OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 taskset -c 0 "$@"; }
two() { OMP_NUM_THREADS=2 OPENBLAS_NUM_THREADS=2 "$@"; }

echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)" >&2
for m in $SIZES; do
  "$BIN" --m "$m" --runs 1 --write "$TMP/m$m" >/dev/null
  for r in $(seq "$ROUNDS"); do
    echo "size $m round $r/$ROUNDS (load $(cut -d' ' -f1 /proc/loadavg))" >&2
    { echo "pfem-1 $(one "$BIN" --m "$m" --runs "$RUNS" --threads 1)"
      two "$BIN" --m "$m" --runs "$RUNS" --threads 2 >"$TMP/p2"
      grep '^threads' "$TMP/p2" >&2
      echo "pfem-2 $(grep '^ours' "$TMP/p2")"
      echo "pfem-2f2 $(two "$BIN" --m "$m" --runs "$RUNS" --threads 2 --factor-threads 2 | grep '^ours')"
      case " $PEERS " in *" dolfinx "*)
        echo "dolfinx-1 $(one "$DPY" scripts/bench_solve_dolfinx.py "$TMP/m$m" "$RUNS" 2>/dev/null)"
        echo "dolfinx-2 $(two "$DPY" scripts/bench_solve_dolfinx.py "$TMP/m$m" "$RUNS" 2>/dev/null)" ;; esac
      case " $PEERS " in *" skfem "*)
        echo "skfem-1 $(one "$PY" scripts/bench_solve_peer.py "$TMP/m$m" "$RUNS")" ;; esac
    } | tee -a "$LOG" | cut -c1-200 >&2
  done
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)" >&2

"$DPY" - "$LOG" <<'EOF'
import statistics, sys
rows = {}
for line in open(sys.argv[1]):
    who, rest = line.split(" ", 1)
    kv = dict(t.split("=", 1) for t in rest.split()[1:] if "=" in t)
    rows.setdefault((int(kv["nodes"]), who), []).append(kv)
med = lambda rs, k: statistics.median(float(r[k]) for r in rs) if all(k in r for r in rs) else float("nan")
print("| nodes | equations | code | cores | iter [s] | fact [s] | asm [s] | solve [s] | step [s] | solves | DOLFINx-1 iter / this | check u | check reaction |")
print("|---:|---:|:---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for n in sorted({k[0] for k in rows}):
    ref = med(rows.get((n, "dolfinx-1"), [{}]), "iter") if (n, "dolfinx-1") in rows else float("nan")
    for who in ["pfem-1", "pfem-2", "pfem-2f2", "dolfinx-1", "dolfinx-2", "skfem-1"]:
        rs = rows.get((n, who))
        if not rs:
            continue
        code, cores = who.split("-")
        if code == "pfem" and cores != "1":
            cores = {"2": "2 (factorisation 1)", "2f2": "2 (factorisation 2)"}[cores]
        it = med(rs, "iter")
        fact = med(rs, "fact") if code != "skfem" else med(rs, "splu_fact")
        solve = med(rs, "solve") if code != "skfem" else med(rs, "splu_solve")
        asm = med(rs, "asm")
        ck = max(float(r.get("check", 0)) for r in rs) if code != "pfem" else 0.0
        rk = max(float(r.get("rcheck", "nan")) for r in rs) if code == "dolfinx" else float("nan")
        print(f"| {n} | {rs[0]['eqs']} | {code} | {cores} | {it:.4f} | {fact:.4f} | {asm:.4f} | {solve:.4f} | "
              f"{med(rs, 'step'):.3f} | {rs[0]['its']} | **{ref / it:.2f}** | "
              f"{'-' if code == 'pfem' else f'{ck:.1e}'} | {'-' if rk != rk else f'{rk:.1e}'} |")
bad = [(k, r) for k, rs in rows.items() for r in rs if not k[1].startswith("pfem-")
       and (float(r.get("check", 1)) > 1e-8 or float(r.get("rcheck", 0)) > 1e-10)]
if bad:
    sys.exit(f"CHECK FAILED: {bad[0]}")
EOF
