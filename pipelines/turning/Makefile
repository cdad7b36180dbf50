# Paper Sec. 6.1, Figs. 17-19: turning of a hollow shaft by a rigid wedge, alpha = 1.0. `make` (or `make run`). See README.md.
SMALL_STEPS   := 16
SMALL_SPACING := 0.25
# SMALL=1: 16 deg in 16 steps with 0.4 mm feed (the scene's path at 0.25 deg per step needs 86 steps).
ifeq ($(SMALL),1)
SET ?= --set tool.rotate_deg=-16.0 --set 'tool.translate=[0.0,-0.4]'
endif
include ../common.mk

figures: $(FIGDIR)/lambda_c_tool.png $(FIGDIR)/eigvec.png $(FIGDIR)/critical_segment.png $(FIGDIR)/turning.gif
$(FIGDIR)/lambda_c_tool.png: $(FINAL) $(SCRIPTS)/plot_tool.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_tool.py $(OUT) --step last --zoom 2.0 -o $@
$(FIGDIR)/eigvec.png: $(FINAL) $(SCRIPTS)/plot_eigvec.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_eigvec.py $(OUT) -o $@
$(FIGDIR)/critical_segment.png: $(FINAL) $(SCRIPTS)/plot_critical_segment.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_critical_segment.py $(OUT) -o $@
$(FIGDIR)/turning.gif: $(FINAL) $(SCRIPTS)/animate.py $(SCRIPTS)/plot_tool.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/animate.py $(OUT) -o $@ --frames 20 --zoom 2.5
