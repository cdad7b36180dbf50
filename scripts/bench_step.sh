#!/usr/bin/env bash
# Warm load steps of the punched strip, stage by stage (benches/step.rs;
# tables in docs/benchmarks-step.md).
#
#   bash scripts/bench_step.sh [scaling|warm|all|malloc]     (default: scaling)
#
# scaling: the punched strip at 10,090, 100,316 and 1,000,672 particles
#   (spacings 10/74, 10/235, 10/744 mm), STEPS steps each (default 4: step 1
#   cold, steps 2-4 warm; STEPS_1E6 for the largest, default 3), the fresh path
#   only at 1e4 and 1e5. Per size: the median warm step stage by stage, the
#   step file's size, the Newton iterations, one numeric factorisation of the
#   step's matrix and the ratio step / ((iterations + 1) x factorisation);
#   then the scaling table with the log-log slopes (least squares over the
#   sizes) of every stage, and of the factorisation next to nested
#   dissection's N^1.5. After each size, `pfem run` (PFEM, default
#   target/release/pfem, built unless PFEM_BUILT is set) runs the same
#   steps of the same scene; its median warm step wall time from
#   summary.jsonl (`seconds.step`, the step file written on the writer
#   thread as in any run) goes in a second table against the bench's
#   factorisation: the issue's `pfem run` step / ((iterations + 1) x
#   factorisation). FRESH_BELOW (default 500): sizes from this many cells
#   across up skip the fresh path. SIZES="74 235" for a quicker run (cells across the
#   10 mm width); THREADS (default: all cores) as pfem --threads.
# malloc: the punched strip at 1e5 and 1e6 particles with freed memory kept
#   (as pfem runs, pfem::cli::keep_freed_memory) and with glibc's default
#   malloc settings (the bench's --malloc-default), alternating ROUNDS
#   (default 2) times; a table of the stage medians and their ratios.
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
PFEM=${PFEM:-target/release/pfem}
[ -n "${PFEM_BUILT:-}" ] || cargo build --release --locked --quiet --bin pfem
THR=()
[ -n "${THREADS:-}" ] && THR=(--threads "$THREADS")

if [ "$WHAT" = warm ] || [ "$WHAT" = all ]; then
  "$BIN" --steps 5 "${THR[@]}"
  "$BIN" --scene pipelines/uniaxial-tension/scene.toml --spacing 0.05 --steps 5 "${THR[@]}"
  "$BIN" --scene pipelines/uniaxial-tension/scene.toml --spacing 0.05 --steps 5 --set 'particles.lattice="hex"' "${THR[@]}"
fi
[ "$WHAT" = warm ] && exit 0

if [ "$WHAT" = malloc ]; then
  # Freed memory kept (pfem::cli::keep_freed_memory, as pfem runs) against
  # glibc's default malloc settings, alternating, ROUNDS times, at the
  # sizes of SIZES (default here: 1e5 and 1e6); medians of the warm steps.
  ML=$(mktemp)
  for r in $(seq "${ROUNDS:-2}"); do
    for c in ${SIZES_MALLOC:-235 744}; do
      spacing=$(python3 -c "print(repr(10 / $c))")
      for m in kept default; do
        flag=(); [ $m = default ] && flag=(--malloc-default)
        echo "round $r, $c cells, malloc $m, load $(cut -d' ' -f1-3 /proc/loadavg)"
        "$BIN" --spacing "$spacing" --steps "$STEPS_1E6" --no-fresh "${THR[@]}" "${flag[@]}" \
          | sed -n "s/^scaling /scaling malloc=$m /p" | tee -a "$ML"
      done
    done
  done
  python3 - "$ML" <<'PY'
import statistics, sys
from collections import defaultdict
by = defaultdict(list)
for line in open(sys.argv[1]):
    kv = dict(t.split("=", 1) for t in line.split()[1:])
    by[(int(float(kv["particles"])), kv["malloc"])].append({k: float(v) for k, v in kv.items() if k != "malloc"})
keys = ["detect", "mesh", "solve", "project", "hash", "write", "step"]
print("\n| particles | malloc | " + " | ".join(f"{k} [s]" for k in keys) + " |")
print("|---:|:---|" + "---:|" * len(keys))
for n in sorted({n for n, _ in by}):
    for m in ["kept", "default"]:
        rs = by.get((n, m), [])
        if rs:
            print(f"| {n:,} | {m} | " + " | ".join(f"{statistics.median(r[k] for r in rs):.4g}" for k in keys) + " |")
    if by.get((n, "kept")) and by.get((n, "default")):
        print(f"| {n:,} | kept / default | " + " | ".join(
            f"{statistics.median(r[k] for r in by[(n, 'kept')]) / statistics.median(r[k] for r in by[(n, 'default')]):.2f}"
            for k in keys) + " |")
PY
  rm -f "$ML"
  exit 0
fi

LOG=$(mktemp)
RUNS=$(mktemp -d)
trap 'rm -rf "$LOG" "$RUNS"' EXIT
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
for c in $SIZES; do
  spacing=$(python3 -c "print(repr(10 / $c))")
  if [ "$c" -ge "${FRESH_BELOW:-500}" ]; then
    k=$STEPS_1E6
    "$BIN" --spacing "$spacing" --steps "$k" --no-fresh "${THR[@]}" | tee -a "$LOG"
  else
    k=$STEPS
    "$BIN" --spacing "$spacing" --steps "$k" "${THR[@]}" | tee -a "$LOG"
  fi
  # The same steps in `pfem run` itself (the same scene, spacing and step
  # count, so the same matrices): its per-step wall time from summary.jsonl
  # (`seconds.step`: the step file is written on the writer thread while the
  # next step computes), against the bench's factorisation of that step.
  "$PFEM" "${THR[@]}" run pipelines/punched-strip/scene.toml --quiet --set "particles.spacing=$spacing" \
    --set steps.count=40 --until "$k" -o "$RUNS/c$c"
  python3 - "$RUNS/c$c/summary.jsonl" >> "$LOG" <<'PY'
import json, statistics, sys
lines = [json.loads(l) for l in open(sys.argv[1])]
warm = [l for l in lines if l["step"] >= 2]
print("run particles=%d run_step=%.6f run_its=%g" % (
    lines[0]["particles"], statistics.median(l["seconds"]["step"] for l in warm),
    statistics.median(l["newton_iterations"] for l in warm)))
PY
  tail -1 "$LOG"
  echo "load average: $(cut -d' ' -f1-3 /proc/loadavg)"
done

python3 - "$LOG" <<'EOF'
import math, sys
rows, runs = [], {}
for line in open(sys.argv[1]):
    kv = lambda: {k: float(v) for k, v in (t.split("=", 1) for t in line.split()[1:])}
    if line.startswith("scaling "):
        rows.append(kv())
    elif line.startswith("run "):
        runs[int(kv()["particles"])] = kv()
rows.sort(key=lambda r: r["particles"])
for r in rows:
    # The solve without what scales with the factor: its numeric
    # factorisations and triangular solves (both grow with nnz(L)).
    r["solve_own"] = r["solve"] - r["s_numeric"] - r["s_triangular"]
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

if runs:
    print()
    print("`pfem run` of the same steps (median warm step from summary.jsonl, the write on the writer thread):")
    print("| particles | pfem run step [s] | Newton its | bench fact [s] | run step / ((its+1) fact) | write / run step |")
    print("|---:" * 6 + "|")
    for r in rows:
        u = runs.get(int(r["particles"]))
        if u:
            print(f"| {int(r['particles']):,} | {u['run_step']:.4g} | {u['run_its']:g} | {r['fact']:.4g} | "
                  f"{u['run_step'] / ((u['run_its'] + 1) * r['fact']):.2f} | {r['write'] / u['run_step']:.3f} |")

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
    extra = [("solve per (its+1)", slope("solve", True)), ("solve without fact. + triangular", slope("solve_own")),
             ("its triangular solves", slope("s_triangular")), ("its symbolic (wait)", slope("s_symbolic")),
             ("its assembly", slope("s_assembly")), ("nnz(L)", slope("nnz_l")), ("flops", slope("flops"))]
    print("| " + " | ".join(stages + [k for k, _ in extra]) + " |")
    print("|---:" * (len(stages) + len(extra)) + "|")
    print("| " + " | ".join(f"{slope(s):.2f}" for s in stages) + " | "
          + " | ".join(f"{v:.2f}" for _, v in extra) + " |")
    if cpu:
        print("CPU-time slopes:")
        print("| " + " | ".join(cpu) + " |")
        print("|---:" * len(cpu) + "|")
        print("| " + " | ".join(f"{slope('cpu_' + s):.2f}" for s in cpu) + " |")
    print("nested dissection's bounds for a 2D mesh: factorisation time (flops) N^1.5, fill N log N (slope ~1.1 here)")
EOF
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
