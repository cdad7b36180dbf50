# pfem — the two commands: `make demo` and `make test`. Both install what they
# need on a fresh Debian machine (libhdf5-dev via apt, a Python venv via pip).

SHELL := /bin/bash
VENV  ?= .venv
PY    := $(VENV)/bin/python
CARGO ?= cargo
STAMP := build/stamps

.PHONY: all demo test test-rust test-python deps venv release clean bench bench-deps stress compare lint

all: release

$(STAMP):
	@mkdir -p $(STAMP)

# System libraries: HDF5 (hdf5-metno links Debian's libhdf5) and pkg-config.
$(STAMP)/system: | $(STAMP)
	@if ! dpkg -s libhdf5-dev pkg-config >/dev/null 2>&1; then \
	  echo "installing libhdf5-dev pkg-config (apt)"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] && echo "" || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq libhdf5-dev pkg-config >/dev/null; \
	fi
	@touch $@

deps: $(STAMP)/system venv

# Python virtual environment for scripts/ and their tests: the package pfem
# (python/, installed editable, so the scripts and tests use the tree's code)
# and Snakemake for the sweeps (pipelines/Snakefile).
$(VENV)/.stamp: scripts/requirements.txt scripts/requirements-snakemake.txt python/pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r scripts/requirements.txt -r scripts/requirements-snakemake.txt
	$(PY) -m pip install -q -e ./python
	@touch $@

venv: $(VENV)/.stamp

release: $(STAMP)/system
	$(CARGO) build --release --locked

test: test-rust test-python

test-rust: $(STAMP)/system
	$(CARGO) test --locked

# `cargo test --no-run` builds target/debug/pfem with the same feature set as
# test-rust (a plain `cargo build` would resolve dev-dependency features
# differently and recompile the dependencies).
test-python: $(STAMP)/system venv
	$(CARGO) test --locked --no-run
	PFEM_BIN=$(CURDIR)/target/debug/pfem $(PY) -m pytest -q python/tests scripts/tests

# The punched strip end to end (full size, four stage commands per step), its
# figures in pipelines/punched-strip/figures/ and the first separation printed.
demo: release venv
	$(MAKE) -C pipelines/punched-strip PFEM=$(CURDIR)/target/release/pfem PY=$(CURDIR)/$(PY) all summary

# Fuzz and numerical stress tests in their long mode (more cases, bigger
# problems; `make test` runs them at reduced size): see README "Stress tests".
stress: $(STAMP)/system
	PFEM_STRESS=long $(CARGO) test --locked --release --test stress
	PFEM_STRESS=long $(CARGO) test --locked --release --test cli state_trust::a_run_folder_grows_linearly -- --nocapture

# Benchmarks next to their peers (scipy, spade, Kratos; scikit-fem): see docs/benchmarks-*.md.
bench-deps: venv
	$(PY) -m pip install -q -r scripts/requirements-bench.txt
	@# DOLFINx peer of scripts/bench_solve.sh: Debian's FEniCSx (PETSc, MUMPS) for
	@# the system python3, and OpenBLAS (else MUMPS runs on the reference BLAS).
	@if ! dpkg -s python3-dolfinx libopenblas0-pthread >/dev/null 2>&1; then \
	  echo "installing python3-dolfinx libopenblas0-pthread (apt)"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] && echo "" || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq python3-dolfinx libopenblas0-pthread >/dev/null; \
	fi

bench: $(STAMP)/system bench-deps
	PYTHON=$(CURDIR)/$(PY) bash scripts/bench_geometry.sh
	PYTHON=$(CURDIR)/$(PY) bash scripts/bench_geometry.sh peers
	PYTHON=$(CURDIR)/$(PY) bash scripts/bench_solve.sh

# Proof that a change kept every result: run every committed scene (reduced
# size) with the release build of BASE (a git ref, default origin's main or
# HEAD~1) and of the working tree, and check that every file is the same bit
# for bit (pfem diff --atol 0 --rtol 0, data hashes, provenance, summaries,
# separation, archive). See scripts/compare_binaries.py.
BASE ?= HEAD~1
compare: release venv
	rm -rf build/compare-base && git worktree prune
	git worktree add --detach build/compare-base $(BASE)
	cd build/compare-base && CARGO_TARGET_DIR=$(CURDIR)/build/compare-target $(CARGO) build --release --locked
	git worktree remove --force build/compare-base
	$(PY) scripts/compare_binaries.py build/compare-target/release/pfem target/release/pfem --out build/compare

# Formatting, lints and the API docs without a broken link, as CI runs them
# before `make test`.
lint: $(STAMP)/system
	$(CARGO) fmt --check
	$(CARGO) clippy --locked --all-targets -- -D warnings
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --locked --no-deps

clean:
	rm -rf build target/pfem-tmp
