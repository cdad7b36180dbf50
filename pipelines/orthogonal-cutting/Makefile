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

# The velocity field relative to the tool in the steady band (steps 90-108 of
# 140, the same fractions of STEPS) and the measurements of README.md's "What
# sets the chip thickness" (printed to $(OUT)/diagnose.txt).
DIAG_FIRST := $(shell echo $$(( $(STEPS) * 90 / 140 )))
DIAG_LAST  := $(shell echo $$(( $(STEPS) * 108 / 140 )))
figures: $(FIGDIR)/velocity.png
$(FIGDIR)/velocity.png: $(FINAL) diagnose.py $(SCRIPTS)/orthogonal_cutting.py
	@mkdir -p $(FIGDIR)
	$(PY) diagnose.py $(OUT) $(DIAG_FIRST) $(DIAG_LAST) --figure $@.tmp.png > $(OUT)/diagnose.txt && mv $@.tmp.png $@
