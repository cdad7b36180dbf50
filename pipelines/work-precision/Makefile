# Work-precision study: error against run time over particle spacing, load-step
# count and the F transfer, for the plate with a hole, a clamped hex block and
# the punched strip. `make` runs the sweep (release build, ~10 min on the
# 2-core machine, timings median of 3) and draws figures/work_precision.png and
# figures/table.md. See README.md and docs/work-precision.md.
#
#   make            full study -> out/results.{json,csv}, figures/work_precision.png, figures/table.md
#   make SMALL=1    reduced sweep (the tests' size, 1 repeat) into out-small/
#   make report     redraw figure and table from out/results.json
#   PFEM=... PY=... REPEATS=... as in the other pipelines

ROOT    := $(abspath $(dir $(lastword $(MAKEFILE_LIST)))/../..)
PFEM    ?= $(ROOT)/target/release/pfem
PY      ?= $(if $(wildcard $(ROOT)/.venv/bin/python),$(ROOT)/.venv/bin/python,python3)
SCRIPT  := $(ROOT)/scripts/work_precision.py

ifeq ($(SMALL),1)
PRESET  ?= small
OUT     ?= out-small
FIGDIR  ?= $(OUT)/figures
endif
PRESET  ?= full
OUT     ?= out
FIGDIR  ?= figures
REPEATS ?=

.PHONY: all sweep report clean
.DELETE_ON_ERROR:

all: $(FIGDIR)/work_precision.png $(FIGDIR)/table.md

sweep: $(OUT)/results.json

$(OUT)/results.json: plate.toml block.toml ../punched-strip/scene.toml $(SCRIPT)
	$(PY) $(SCRIPT) sweep --preset $(PRESET) --out $(OUT) --pfem $(PFEM) $(if $(REPEATS),--repeats $(REPEATS))

$(FIGDIR)/work_precision.png $(FIGDIR)/table.md &: $(OUT)/results.json
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPT) report $(OUT) --figure $(FIGDIR)/work_precision.png --table $(FIGDIR)/table.md

report:
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPT) report $(OUT) --figure $(FIGDIR)/work_precision.png --table $(FIGDIR)/table.md

clean:
	rm -rf out out-small
