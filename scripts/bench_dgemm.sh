#!/bin/bash
# Does dense BLAS scale over this machine's cores? numpy's 3000 x 3000
# matrix product on 1 and 2 OpenBLAS threads, two rounds, each the median of
# 5 products after a warm-up (docs/benchmarks-step.md, "Orderings and the
# factorisation's threads": the reference for faer's parallel factorisation).
#   bash scripts/bench_dgemm.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-.venv/bin/python}
for t in 1 2 1 2; do
  OPENBLAS_NUM_THREADS=$t OMP_NUM_THREADS=$t "$PYTHON" -c "
import numpy as np, time
a = np.random.rand(3000, 3000); b = np.random.rand(3000, 3000)
a @ b
ts = []
for i in range(5):
    t0 = time.perf_counter(); a @ b; ts.append(time.perf_counter() - t0)
ts.sort()
print($t, 'threads: dgemm 3000 median', round(ts[2], 4), 's,', round(2 * 3000**3 / ts[2] / 1e9, 1), 'GF/s')
"
done
