#!/usr/bin/env bash
# Warm load steps of the punched strip, stage by stage (benches/step.rs;
# tables in docs/benchmarks-step.md).
#
#   bash scripts/bench_step.sh [scaling|warm|all]     (default: scaling)
#
# scaling: the punched strip at 10,090, 100,316 and 1,000,672 particles
#   (spacings 10/74, 10/235, 10/744 mm), STEPS steps each (default 4: step 1
#   cold, steps 2-4 warm; STEPS_1E6 for the largest, default 3), the fresh path
#   only at 1e4 and 1e5. Per size: the median warm step stage by stage, the
#   step file's size, the Newton iterations, one numeric factorisation of the
#   step's matrix and the ratio step / ((iterations + 1) x factorisation);
#   then the scaling table with the log-log slopes (least squares over the
#   sizes) of every stage, and of the factorisation next to nested
#   dissection's N^1.5. FRESH_BELOW (default 500): sizes from this many cells
#   across up skip the fresh path. SIZES="74 235" for a quicker run (cells across the
#   10 mm width); THREADS (default: all cores) as pfem --threads.
# warm: the earlier warm-against-fresh cases at about 1e5 particles:
#   1. the punched strip at 100,316 particles: detect + mesh warm (previous
#      triangulation repaired by edge flips, alpha-complex handed from detect
#      to mesh) against fresh (spade bulk construction, mesh triangulating
#      again); solve with the kept assembly pattern / symbolic factorisation
#      against a new one (the ring at the hole changes every step, so they
#      only differ when the mesh is unchanged);
#   2. uniaxial tension at 80,601 particles (spacing 0.05 mm, square lattice):
#      round-off decides the co-circular diagonals and the mesh changes every
#      step (no reuse possible);
#   3. the same block on a hex lattice (no ties: the mesh stays the same),
#      where the assembly pattern and symbolic factorisation are reused.
# Every warm result is checked to equal the fresh one (data hash).
set -euo pipefail
cd "$(dirname "$0")/.."
WHAT=${1:-scaling}
STEPS=${STEPS:-4}
STEPS_1E6=${STEPS_1E6:-3}
SIZES=${SIZES:-"74 235 744"}
# BIN: an already built bench binary (target/release/deps/step-*) instead of cargo's.
BIN=${BIN:-$(cargo bench --locked --bench step --no-run 2>&1 | sed -n 's/.*Executable.*(\(.*\)).*/\1/p' | tail -1)}
[ -x "$BIN" ] || { echo "bench binary not found" >&2; exit 1; }
THR=()
[ -n "${THREADS:-}" ] && THR=(--threads "$THREADS")

if [ "$WHAT" = warm ] || [ "$WHAT" = all ]; then
  "$BIN" --steps 5 "${THR[@]}"
  "$BIN" --scene pipelines/uniaxial-tension/scene.toml --spacing 0.05 --steps 5 "${THR[@]}"
  "$BIN" --scene pipelines/uniaxial-tension/scene.toml --spacing 0.05 --steps 5 --set 'particles.lattice="hex"' "${THR[@]}"
fi
[ "$WHAT" = warm ] && exit 0

LOG=$(mktemp)
trap 'rm -f "$LOG"' EXIT
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
for c in $SIZES; do
  spacing=$(python3 -c "print(repr(10 / $c))")
  if [ "$c" -ge "${FRESH_BELOW:-500}" ]; then
    "$BIN" --spacing "$spacing" --steps "$STEPS_1E6" --no-fresh "${THR[@]}" | tee -a "$LOG"
  else
    "$BIN" --spacing "$spacing" --steps "$STEPS" "${THR[@]}" | tee -a "$LOG"
  fi
  echo "load average: $(cut -d' ' -f1-3 /proc/loadavg)"
done

python3 - "$LOG" <<'EOF'
import math, sys
rows = []
for line in open(sys.argv[1]):
    if line.startswith("scaling "):
        rows.append({k: float(v) for k, v in (t.split("=", 1) for t in line.split()[1:])})
rows.sort(key=lambda r: r["particles"])
stages = ["detect", "mesh", "solve", "project", "hash", "write", "step", "fact"]
print()
print("| particles | equations | " + " | ".join(f"{s} [s]" for s in stages)
      + " | Newton its | step / ((its+1) fact) | file [MB] | nnz(L) | faer stored | stored / nnz(L) | flops |")
print("|---:" * (len(stages) + 9) + "|")
for r in rows:
    print(f"| {int(r['particles']):,} | {int(r['equations']):,} | "
          + " | ".join(f"{r[s]:.4g}" for s in stages)
          + f" | {r['iterations']:g} | {r['ratio']:.2f} | {r['bytes'] / 1e6:.1f} | {int(r['nnz_l']):,} | "
          f"{int(r['stored']):,} | {r['stored'] / r['nnz_l']:.3f} | {r['flops']:.3e} |")

def slope(key, per_iteration=False):
    pts = [(math.log(r["particles"]), math.log(r[key] / ((r["iterations"] + 1) if per_iteration else 1)))
           for r in rows if r[key] > 0]
    if len(pts) < 2:
        return float("nan")
    mx = sum(p[0] for p in pts) / len(pts)
    my = sum(p[1] for p in pts) / len(pts)
    return sum((x - mx) * (y - my) for x, y in pts) / sum((x - mx) ** 2 for x, _ in pts)

cpu = [s for s in stages if "cpu_" + s in rows[0]]
if cpu:
    print()
    print("CPU seconds (getrusage, all threads of the process; with THREADS=1 a stage's own work):")
    print("| particles | " + " | ".join(f"{s} [cpu s]" for s in cpu) + " |")
    print("|---:" * (len(cpu) + 1) + "|")
    for r in rows:
        print(f"| {int(r['particles']):,} | " + " | ".join(f"{r['cpu_' + s]:.4g}" for s in cpu) + " |")

if len(rows) >= 2:
    print()
    print("log-log slopes over", ", ".join(f"{int(r['particles']):,}" for r in rows), "particles (least squares):")
    print("| " + " | ".join(stages + ["solve per (its+1)", "nnz(L)", "flops"]) + " |")
    print("|---:" * (len(stages) + 3) + "|")
    print("| " + " | ".join(f"{slope(s):.2f}" for s in stages)
          + f" | {slope('solve', True):.2f} | {slope('nnz_l'):.2f} | {slope('flops'):.2f} |")
    if cpu:
        print("CPU-time slopes:")
        print("| " + " | ".join(cpu) + " |")
        print("|---:" * len(cpu) + "|")
        print("| " + " | ".join(f"{slope('cpu_' + s):.2f}" for s in cpu) + " |")
    print("nested dissection's bounds for a 2D mesh: factorisation time (flops) N^1.5, fill N log N (slope ~1.1 here)")
EOF
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
