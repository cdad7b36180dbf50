# Paper Figs. 5, 10, 11, 14: punched strip in tension. `make` (or `make demo` at the top). See README.md.
SMALL_STEPS   := 8
SMALL_SPACING := 0.5
include ../common.mk

figures: $(FIGDIR)/lambda_c_undeformed.png $(FIGDIR)/lambda_c.png $(FIGDIR)/segment_stretch.png
$(FIGDIR)/lambda_c_undeformed.png: $(FINAL) $(SCRIPTS)/plot_lambda_c.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_lambda_c.py $(OUT)/step-0001.h5 --undeformed --auto-range -o $@
$(FIGDIR)/lambda_c.png: $(FINAL) $(SCRIPTS)/plot_lambda_c.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_lambda_c.py $(OUT) --step critical -o $@
$(FIGDIR)/segment_stretch.png: $(FINAL) $(SCRIPTS)/plot_segment_stretch.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_segment_stretch.py $(OUT) -o $@
