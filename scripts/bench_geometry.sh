#!/usr/bin/env bash
# Geometry benchmark: pfem detect + mesh vs a numpy/scipy peer on the same points.
#
#   bash scripts/bench_geometry.sh [SIZES...]     (default: 10000 100000 1000000)
#
# Env: PYTHON (default .venv/bin/python from `make bench-deps`, else python3), KINDS
# (default "uniform jitter grid"). One process per case and side, so the peak
# RSS (/usr/bin/time -v "Maximum resident set size") belongs to that case only.
# Prints each side's line (medians) and the ratios ours/peer.
set -euo pipefail
cd "$(dirname "$0")/.."
SIZES=${*:-"10000 100000 1000000"}
KINDS=${KINDS:-"uniform jitter grid"}
PY=${PYTHON:-.venv/bin/python}
[ -x "$PY" ] || PY=python3
# numpy is slowed by OPENBLAS_CORETYPE on some machines; this work does not use BLAS
unset OPENBLAS_CORETYPE OPENBLAS_L2_SIZE || true

BIN=$(cargo bench --bench geometry --no-run 2>&1 | sed -n 's/.*Executable.*(\(.*\)).*/\1/p' | tail -1)
[ -x "$BIN" ] || { echo "bench binary not found" >&2; exit 1; }
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT

rss() { sed -n 's/.*Maximum resident set size (kbytes): *//p' "$1"; }
field() { sed -n "s/.* $2 *\([0-9.]*\).*/\1/p" <<<"$1"; }

echo "# $(date -u +%FT%TZ) $(nproc) cores, load average: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "# wall = median wall time of detect+mesh, cpu = median CPU time (user+sys) of the same runs"
printf '%-8s %8s | %8s %8s %6s | %8s %8s %6s | %8s %8s %6s | %9s %9s\n' kind n ours_wall peer_wall ratio ours_cpu peer_cpu ratio oursMB peerMB ratio ours_B/pt peer_B/pt
for n in $SIZES; do
  runs=3; [ "$n" -le 100000 ] && runs=5; [ "$n" -le 10000 ] && runs=7
  for kind in $KINDS; do
    /usr/bin/time -v "$BIN" --kind "$kind" --n "$n" --runs "$runs" --write "$TMP/p.bin" >"$TMP/ours.out" 2>"$TMP/ours.time"
    /usr/bin/time -v "$PY" scripts/bench_geometry_peer.py "$TMP/p.bin" "$kind" "$runs" >"$TMP/peer.out" 2>"$TMP/peer.time"
    ours=$(cat "$TMP/ours.out"); peer=$(cat "$TMP/peer.out")
    echo "  $ours" >&2
    echo "  $peer" >&2
    to=$(field "$ours" total); tp=$(field "$peer" total)
    co=$(field "$ours" cpu); cp=$(field "$peer" cpu)
    ro=$(rss "$TMP/ours.time"); rp=$(rss "$TMP/peer.time")
    np=$(sed -n "s/^[a-z]* *[a-z]* *\([0-9]*\) runs.*/\1/p" <<<"$ours")
    awk -v k="$kind" -v n="$np" -v to="$to" -v tp="$tp" -v co="$co" -v cp="$cp" -v ro="$ro" -v rp="$rp" 'BEGIN{
      printf "%-8s %8d | %8.4f %8.4f %6.2f | %8.3f %8.3f %6.2f | %8.1f %8.1f %6.2f | %9.0f %9.0f\n",
        k, n, to, tp, to/tp, co, cp, (cp > 0 ? co/cp : 0), ro/1024, rp/1024, ro/rp, ro*1024/n, rp*1024/n }'
  done
done
