#!/usr/bin/env bash
# Warm load step, stage by stage, against the fresh path in the same process
# (benches/step.rs; table in docs/benchmarks-step.md).
#
#   bash scripts/bench_step.sh [STEPS]     (default 5 measured steps each)
#
# 1. The punched strip at about 1e5 particles (spacing 10/235 mm): detect +
#    mesh warm (previous triangulation repaired by edge flips, alpha-complex
#    handed from detect to mesh) against fresh (spade bulk construction, mesh
#    triangulating again); solve with the kept assembly pattern / symbolic
#    factorisation against a new one (they only differ when the mesh is
#    unchanged, which in the punched strip it is not: the ring at the hole
#    changes every step).
# 2. Uniaxial tension at 80,601 particles (spacing 0.05 mm, square lattice):
#    the homogeneous stretch keeps every cell a rectangle up to round-off, so
#    round-off decides the co-circular diagonals and the mesh changes every
#    step (no reuse possible).
# 3. The same block on a hex lattice (no ties: the mesh stays the same), where
#    the assembly pattern and symbolic factorisation are reused.
# Every warm result is checked to equal the fresh one (data hash).
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${1:-5}
cargo bench --locked --bench step -- --steps "$STEPS"
cargo bench --locked --bench step -- --scene pipelines/uniaxial-tension/scene.toml --spacing 0.05 --steps "$STEPS"
cargo bench --locked --bench step -- --scene pipelines/uniaxial-tension/scene.toml --spacing 0.05 --steps "$STEPS" --set 'particles.lattice="hex"' 
