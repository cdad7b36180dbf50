# Issue 16: orthogonal cutting at rake angle 0, frictionless, perfectly plastic
# J2 (F-bar), against 2 k h and t_c = h. `make` (or `make run`). See README.md.
SMALL_STEPS   := 35
SMALL_SPACING := 0.3
include ../common.mk

# Per step: cutting and thrust force, chip thickness (two measures), shear
# angle; and the steady-state means (scripts/orthogonal_cutting.py).
.PHONY: cutting
cutting: $(OUT)/cutting.csv
$(OUT)/cutting.csv: $(FINAL) $(SCRIPTS)/orthogonal_cutting.py $(SCRIPTS)/pfemio.py
	$(PY) $(SCRIPTS)/orthogonal_cutting.py $(OUT) --csv $@.tmp --json $(OUT)/cutting.json && mv $@.tmp $@
all: cutting

$(call FIG,forces.png,orthogonal_cutting.py,$(OUT) --figure force)
$(call FIG,chip.png,orthogonal_cutting.py,$(OUT) --figure chip --stages 4)
