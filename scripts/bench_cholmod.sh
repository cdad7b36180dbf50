#!/usr/bin/env bash
# Other sparse Cholesky codes on pfem's matrix: CHOLMOD (SuiteSparse,
# supernodal LL^T, AMD / METIS / CHOLMOD's nested dissection, OpenBLAS on 1
# and 2 threads) against faer 0.24 with each setting of its symbolic
# parameters, on the converged tangent of the clamped block that
# scripts/bench_solve.sh uses (M x M nodes, default 316: 99,856 nodes,
# 198,763 equations). A measurement only: CHOLMOD is not a dependency of pfem.
#
#   apt-get install libsuitesparse-dev libopenblas-dev     # once (Debian 12: SuiteSparse 5.12, METIS 5.1, OpenBLAS 0.3.21)
#   bash scripts/bench_cholmod.sh [M]                      # default M = 316
#   ROUNDS=5 RUNS=5 bash scripts/bench_cholmod.sh 316      # the defaults
#   CASE=strip bash scripts/bench_cholmod.sh                # the punched strip's matrix instead (below)
#   FAER_SETTINGS=default,perm-metis bash scripts/bench_cholmod.sh   # only these faer settings (benches/solve.rs --settings; keep default, the ratios' reference)
#   TWO=0 bash scripts/bench_cholmod.sh                     # 1-thread runs only
#
# Steps: `benches/solve.rs --m M --export-matrix K.bin` solves the load step
# and writes the tangent at the converged state (lower triangle, CSC); with
# CASE=strip, `benches/step.rs --spacing SPACING --steps 2 --no-fresh
# --threads 1 --export-matrix K.bin` writes the last Newton matrix of the
# second (warm) step of the punched strip (SPACING default 0.04255319149 mm:
# 100,316 particles);
# scripts/cholmod_factor.c is compiled against the system CHOLMOD and run
# once to write the METIS and nested-dissection orderings it chooses (so
# faer can also factor with them); then ROUNDS rounds, each running in this
# order: faer on 1 thread (`--factor-matrix K.bin --threads 1`, every
# setting or FAER_SETTINGS) and CHOLMOD with one OpenBLAS and one OpenMP
# thread, both pinned to core 0 (taskset -c 0); unless TWO=0, faer with
# Par::rayon(2) and CHOLMOD with 2 OpenBLAS threads, unpinned. Inside a
# process the settings are interleaved run by run, RUNS timed numeric
# factorisations each after one warm-up, each timed by wall clock and by the
# CPU time of the calling thread; the table is the median over the rounds
# of each round's median, and the ratios of faer's default 1-thread time
# (wall, CPU) to each. Every factorisation's residual ||K x - b|| / ||b||
# (b = 1) is printed. Load averages before and after. Results:
# docs/benchmarks-solve.md, "Other sparse Cholesky codes on the same matrix".
set -euo pipefail
cd "$(dirname "$0")/.."
M=${1:-316}
CASE=${CASE:-block}
SPACING=${SPACING:-0.04255319149}
TWO=${TWO:-1}
ROUNDS=${ROUNDS:-5}
RUNS=${RUNS:-5}
PY=${DOLFINX_PYTHON:-/usr/bin/python3}
unset OPENBLAS_CORETYPE OPENBLAS_L2_SIZE || true

BIN=$(cargo bench --bench solve --no-run 2>&1 | sed -n 's/.*Executable.*(\(.*\)).*/\1/p' | tail -1)
[ -x "$BIN" ] || { echo "bench binary not found" >&2; exit 1; }
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
gcc -O2 -Wall -o "$TMP/cholmod_factor" scripts/cholmod_factor.c -lcholmod -lsuitesparseconfig -ldl -lm
# Debian's CHOLMOD runs parts of its supernodal numeric factorisation in
# OpenMP regions with a compiled-in thread count (4) that OMP_NUM_THREADS
# does not lower; OMP_THREAD_LIMIT does (without it 3 extra threads spin on
# the pinned core: ~100,000 context switches per 20 factorisations at 1e4
# nodes, the main thread's CPU time 20 % higher).
one() { OMP_THREAD_LIMIT=1 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 taskset -c 0 "$@"; }
two() { OMP_THREAD_LIMIT=2 OMP_NUM_THREADS=2 OPENBLAS_NUM_THREADS=2 "$@"; }
SETTINGS=()
[ -n "${FAER_SETTINGS:-}" ] && SETTINGS=(--settings "$FAER_SETTINGS")
LOG=$TMP/log
: >"$LOG"

echo "case $CASE; load average before: $(cat /proc/loadavg)" | tee -a "$LOG" >&2
case $CASE in
  block) "$BIN" --m "$M" --runs 1 --export-matrix "$TMP/K.bin" >/dev/null ;;
  strip)
    SBIN=$(cargo bench --bench step --no-run 2>&1 | sed -n 's/.*Executable.*(\(.*\)).*/\1/p' | tail -1)
    [ -x "$SBIN" ] || { echo "step bench binary not found" >&2; exit 1; }
    "$SBIN" --spacing "$SPACING" --steps 2 --no-fresh --threads 1 --export-matrix "$TMP/K.bin" | grep -E '^  fill|particles' >&2 ;;
  *) echo "CASE=$CASE: expected block or strip" >&2; exit 2 ;;
esac
one "$TMP/cholmod_factor" "$TMP/K.bin" 1 metis nesdis --perm-out "$TMP/K" >/dev/null
PERMS=(--perm "metis=$TMP/K.metis.perm" --perm "nesdis=$TMP/K.nesdis.perm")
for r in $(seq "$ROUNDS"); do
  echo "round $r/$ROUNDS (load $(cut -d' ' -f1-3 /proc/loadavg))" >&2
  { one "$BIN" --factor-matrix "$TMP/K.bin" --runs "$RUNS" --threads 1 "${PERMS[@]}" ${SETTINGS[@]+"${SETTINGS[@]}"}
    one "$TMP/cholmod_factor" "$TMP/K.bin" "$RUNS" amd metis nesdis
    if [ "$TWO" = 1 ]; then
      two "$BIN" --factor-matrix "$TMP/K.bin" --runs "$RUNS" --threads 2 "${PERMS[@]}" ${SETTINGS[@]+"${SETTINGS[@]}"}
      two "$TMP/cholmod_factor" "$TMP/K.bin" "$RUNS" amd metis nesdis
    fi
  } | sed "s/^/round=$r /" | tee -a "$LOG" >&2
done
echo "load average after: $(cat /proc/loadavg)" | tee -a "$LOG" >&2

"$PY" - "$LOG" <<'EOF'
import statistics, sys
rows, order = {}, []
for line in open(sys.argv[1]):
    t = line.split()
    if len(t) < 3 or t[1] not in ("faer", "cholmod"):
        continue
    kv = dict(x.split("=", 1) for x in t if "=" in x)
    if t[1] == "faer":
        key = ("faer", kv["setting"], int(kv["threads"]))
    else:
        key = ("CHOLMOD", kv["ordering"], int(kv["blas_threads"]))
    if key not in rows:
        order.append(key)
    rows.setdefault(key, []).append(kv)
med = lambda rs, k: statistics.median(float(r[k]) for r in rs)
ref = med(rows[("faer", "default", 1)], "fact")
n = rows[order[0]][0]["n"]
print(f"matrix: n = {n}, nnz(lower) = {rows[order[0]][0]['nnzA_lower']}; {len(rows[order[0]])} rounds")
cref = med(rows[("faer", "default", 1)], "cpu")
print("| code | setting | threads | numeric fact, wall [s] | min [s] | faer default 1-thread / this, wall | CPU of the calling thread [s] | faer default / this, CPU | symbolic [s] | stored entries | supernodes | residual |")
print("|:---|:---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for key in sorted(order, key=lambda k: (k[2], k[0] != "faer", order.index(k))):
    rs = rows[key]
    f = med(rs, "fact")
    fmin = min(float(r["fact_min"]) for r in rs)
    if key[0] == "faer":
        sym, stored, sn = med(rs, "sym"), rs[0]["len_val"], rs[0]["supernodes"]
    else:
        sym, stored, sn = med(rs, "analyze"), rs[0]["xsize"], rs[0]["supernodes"]
    res = max((float(r["resid"]) for r in rs if "resid" in r), default=float("nan"))
    cpu = med(rs, "cpu")
    cr = f"**{cref / cpu:.2f}**" if key[2] == 1 else "-"
    print(f"| {key[0]} | {key[1]} | {key[2]} | {f:.3f} | {fmin:.3f} | **{ref / f:.2f}** | {cpu:.3f} | {cr} | {sym:.3f} | {int(stored):,} | {sn} | {res:.1e} |")
for key in order:
    if key[0] == "CHOLMOD":
        r0 = rows[key][0]
        print(f"CHOLMOD {key[1]}: nnz(L) = {float(r0['lnz']):.0f}, flops = {r0['flops']}, solve = {med(rows[key], 'solve'):.4f} s ({key[2]} BLAS threads)")
EOF
