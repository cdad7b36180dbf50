#!/usr/bin/env bash
# Geometry benchmark: pfem detect + mesh vs a numpy/scipy peer on the same points.
#
#   bash scripts/bench_geometry.sh [SIZES...]     (default: 10000 100000 1000000)
#
# Env: PYTHON (default .venv/bin/python from `make bench-deps`, else python3), KINDS
# (default "uniform jitter grid"). One process per case and side, so the peak
# RSS (/usr/bin/time -v "Maximum resident set size") belongs to that case only.
# Prints each side's line (medians) and the ratios ours/peer.
#
#   bash scripts/bench_geometry.sh peers [SIZES...]   (default: 10000 100000 1000000)
#
# The peers of the whole commands, on the `shuffled` points (jittered unit grid
# in a random order) written once as a scene's points file and a state by
# `pfem init` (not timed): per round, interleaved, (a) the spade baseline in one
# process without I/O (benches/geometry.rs --baseline), (b) `pfem detect` and
# (c) `pfem mesh` as whole processes (release binary, wall time with reading
# and writing), (d) Kratos' TriGenPFEMModeler in-memory call
# (scripts/bench_geometry_kratos.py, nodal h = pfem's h_min, alpha 1.3), its
# triangles and boundary edges checked equal to pfem's in round 1. ROUNDS
# (default 5) rounds; prints medians, b/a, (b+c)/d and the log-log slopes of
# detect and mesh between the sizes, and the CPU times (user + sys) of (b)
# and (c) next to the baseline's (in-proc: pfem's own detect without I/O,
# timed by the baseline's process). PFEM_BIN and BENCH_BIN name prebuilt
# binaries of pfem and of the geometry bench (default: built here).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" = peers ]; then
  shift
  SIZES=${*:-"10000 100000 1000000"}
  ROUNDS=${ROUNDS:-5}
  PY=${PYTHON:-.venv/bin/python}
  [ -x "$PY" ] || PY=python3
  # PFEM_BIN / BENCH_BIN: binaries built before (e.g. while the tree is being edited)
  if [ -n "${PFEM_BIN:-}" ]; then PFEM=$PFEM_BIN; else
    cargo build --release --bin pfem 2>/dev/null
    PFEM=target/release/pfem
  fi
  BIN=${BENCH_BIN:-$(cargo bench --bench geometry --no-run 2>&1 | sed -n 's/.*Executable.*(\(.*\)).*/\1/p' | tail -1)}
  TMP=$(mktemp -d)
  trap 'rm -rf "$TMP"' EXIT
  med() { sort -g | awk '{v[NR]=$1} END{ if (NR%2) print v[(NR+1)/2]; else print (v[NR/2]+v[NR/2+1])/2 }'; }
  # timed FILE CMD...: the wall time of CMD to FILE, its CPU time (user + sys) to FILE.cpu
  timed() {
    local f=$1; shift
    /usr/bin/time -f "%e %U %S" -o "$TMP/time" "$@" >/dev/null 2>&1 || { echo "failed: $*" >&2; exit 1; }
    awk -v f="$f" '{ print $1 >>f; print $2 + $3 >>(f ".cpu") }' "$TMP/time"
  }
  echo "# $(date -u +%FT%TZ) $(nproc) cores, load average: $(cut -d' ' -f1-3 /proc/loadavg); $ROUNDS rounds, medians (s)"
  printf '%8s | %9s %9s %9s %9s | %6s %9s | %7s %7s %7s %6s | %9s\n' n spade_a detect_b mesh_c kratos_d 'b/a' '(b+c)/d' cpu_a cpu_b cpu_c 'b/a' in-proc
  : >"$TMP/table"
  for n in $SIZES; do
    d="$TMP/$n"; mkdir -p "$d"
    "$BIN" --kind shuffled --n "$n" --csv "$d/points.csv"
    printf '[particles]\nshape = "file"\nfile = "points.csv"\n[alpha_shape]\nalpha = 1.3\n[steps]\ncount = 1\n' >"$d/scene.toml"
    "$PFEM" init "$d/scene.toml" -o "$d/s0.h5" 2>/dev/null
    : >"$d/a"; : >"$d/a.cpu"; : >"$d/p"; : >"$d/b"; : >"$d/b.cpu"; : >"$d/c"; : >"$d/c.cpu"; : >"$d/d"
    for r in $(seq "$ROUNDS"); do
      l=$("$BIN" --baseline --kind shuffled --n "$n" --runs 1)
      sed -n 's/.* total *\([0-9.]*\) s.*/\1/p' <<<"$l" >>"$d/a"
      sed -n 's/.* total *[0-9.]* s  cpu *\([0-9.]*\) s.*/\1/p' <<<"$l" >>"$d/a.cpu"
      sed -n 's/.*pfem in-process *\([0-9.]*\) s.*/\1/p' <<<"$l" >>"$d/p"
      timed "$d/b" "$PFEM" detect "$d/s0.h5" -o "$d/d1.h5" --force
      timed "$d/c" "$PFEM" mesh "$d/d1.h5" -o "$d/m1.h5" --force
      if [ "$r" = 1 ]; then
        h=$("$PY" -c 'import h5py,sys; print(repr(float(h5py.File(sys.argv[1])["boundary"].attrs["h_min"])))' "$d/d1.h5")
        k=$("$PY" scripts/bench_geometry_kratos.py "$d/points.csv" "$h" 1.3 "$d/m1.h5" "$d/d1.h5" 2>/dev/null) || { echo "$k" >&2; exit 1; }
        echo "  $k" >&2
      else
        k=$("$PY" scripts/bench_geometry_kratos.py "$d/points.csv" "$h" 1.3 2>/dev/null)
      fi
      sed -n 's/.* remesh *\([0-9.]*\) s.*/\1/p' <<<"$k" >>"$d/d"
    done
    a=$(med <"$d/a"); b=$(med <"$d/b"); c=$(med <"$d/c"); k=$(med <"$d/d")
    ca=$(med <"$d/a.cpu"); cb=$(med <"$d/b.cpu"); cc=$(med <"$d/c.cpu"); p=$(med <"$d/p")
    echo "$n $b $c" >>"$TMP/table"
    awk -v n="$n" -v a="$a" -v b="$b" -v c="$c" -v k="$k" -v ca="$ca" -v cb="$cb" -v cc="$cc" -v p="$p" 'BEGIN{ printf "%8d | %9.3f %9.3f %9.3f %9.3f | %6.2f %9.2f | %7.3f %7.3f %7.3f %6.2f | %9.3f\n", n, a, b, c, k, b/a, (b+c)/k, ca, cb, cc, cb/ca, p }'
    rm -rf "$d"
  done
  awk 'NR>1{ printf "# slope %d -> %d: detect %.3f, mesh %.3f\n", n0, $1, log($2/b0)/log($1/n0), log($3/c0)/log($1/n0) } {n0=$1; b0=$2; c0=$3}' "$TMP/table"
  exit 0
fi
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
