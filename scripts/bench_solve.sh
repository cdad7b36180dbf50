#!/usr/bin/env bash
# Mechanics benchmark: pfem (benches/solve.rs) vs a scikit-fem peer
# (scripts/bench_solve_peer.py) on the same plane-strain neo-Hooke block.
#
#   bash scripts/bench_solve.sh [M...]     (default: 32 100 316 -> 1024, 10000, 99856 nodes)
#
# Env: PYTHON (default .venv/bin/python from `make bench-deps`, else python3; needs numpy,
# scipy, scikit-fem), RUNS (repetitions; default 5, and 3 for M >= 300).
# For each size, in one invocation: our bench writes the mesh and its
# converged displacement to a temporary directory, then the peer solves the
# same problem from those files. Both print medians; this script prints the
# table (ratios peer/ours) and the correctness check. The shares are of the
# sum of the medians of the parts (so they add up to 100 %).
set -euo pipefail
cd "$(dirname "$0")/.."
SIZES=${*:-"32 100 316"}
PY=${PYTHON:-.venv/bin/python}
[ -x "$PY" ] || PY=python3
unset OPENBLAS_CORETYPE OPENBLAS_L2_SIZE || true

"$PY" scripts/bench_solve_peer.py --selftest >&2
BIN=$(cargo bench --bench solve --no-run 2>&1 | sed -n 's/.*Executable.*(\(.*\)).*/\1/p' | tail -1)
[ -x "$BIN" ] || { echo "bench binary not found" >&2; exit 1; }
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT

# value of key=... in a line
kv() { sed -n "s/.* $2=\([^ ]*\).*/\1/p" <<<" $1"; }

rows=()
for m in $SIZES; do
  runs=${RUNS:-5}; [ -z "${RUNS:-}" ] && [ "$m" -ge 300 ] && runs=3
  ours=$("$BIN" --m "$m" --runs "$runs" --write "$TMP")
  peer=$("$PY" scripts/bench_solve_peer.py "$TMP" "$runs")
  echo "  $ours" >&2
  echo "  $peer" >&2
  rows+=("$(awk -v n="$(kv "$ours" nodes)" -v e="$(kv "$ours" eqs)" \
    -v oi="$(kv "$ours" iter)" -v pi="$(kv "$peer" iter)" \
    -v os="$(kv "$ours" step)" -v ps="$(kv "$peer" step)" \
    -v oa="$(kv "$ours" asm)" -v of="$(kv "$ours" fact)" -v ov="$(kv "$ours" solve)" \
    -v pa="$(kv "$peer" asm)" -v pc="$(kv "$peer" condense)" -v pl="$(kv "$peer" linsolve)" \
    -v io="$(kv "$ours" its)" -v ip="$(kv "$peer" its)" -v ck="$(kv "$peer" check)" 'BEGIN{
      printf "| %6d | %6d | %8.4f | %8.4f | **%5.1f** | %8.4f | %8.4f | **%5.1f** | %d / %d | %4.1f / %4.1f / %4.1f | %4.1f / %4.1f | %.1e %s |\n",
        n, e, oi, pi, pi/oi, os, ps, ps/os, io, ip, 100*oa/(oa+of+ov), 100*of/(oa+of+ov), 100*ov/(oa+of+ov), 100*(pa+pc)/(pa+pc+pl), 100*pl/(pa+pc+pl), ck, (ck < 1e-8 ? "ok" : "FAIL") }')")
done

echo "| nodes | equations | ours iter [s] | peer iter [s] | peer/ours | ours step [s] | peer step [s] | peer/ours | solves ours / peer | ours asm / fact / solve [%] | peer asm / spsolve [%] | max abs(u_ours - u_peer) / max abs(u) |"
echo "|---:|---:|---:|---:|---:|---:|---:|---:|:---:|:---:|:---:|---:|"
printf '%s\n' "${rows[@]}"
