# Paper Figs. 9, 13, 15: block in simple shear. See README.md.
SMALL_STEPS   := 12
SMALL_SPACING := 1.0
include ../common.mk

figures: $(FIGDIR)/lambda_c.png $(FIGDIR)/segment_stretch.png $(FIGDIR)/circles.png
$(FIGDIR)/lambda_c.png: $(FINAL) $(SCRIPTS)/plot_lambda_c.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_lambda_c.py $(OUT) --step critical -o $@
$(FIGDIR)/segment_stretch.png: $(FINAL) $(SCRIPTS)/plot_segment_stretch.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_segment_stretch.py $(OUT) -o $@
$(FIGDIR)/circles.png: $(FINAL) $(SCRIPTS)/plot_circles.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_circles.py $(OUT) -o $@
