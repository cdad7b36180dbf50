# Paper Sec. 6.1, Fig. 16: vertical cutting by a rigid blade, alpha = 0.8. `make` (or `make run`). See README.md.
SMALL_STEPS   := 18
SMALL_SPACING := 0.5
include ../common.mk

figures: $(FIGDIR)/lambda_c_tool.png $(FIGDIR)/lambda_c_tip.png $(FIGDIR)/lambda_c_mid.png $(FIGDIR)/lambda_c_last.png $(FIGDIR)/segment_stretch.png $(FIGDIR)/cutting.gif
$(FIGDIR)/lambda_c_tool.png: $(FINAL) $(SCRIPTS)/plot_tool.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_tool.py $(OUT) --step critical -o $@
$(FIGDIR)/lambda_c_tip.png: $(FINAL) $(SCRIPTS)/plot_tool.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_tool.py $(OUT) --step critical --zoom 1.5 -o $@
# Half way: the blade half through the workpiece.
$(FIGDIR)/lambda_c_mid.png: $(FINAL) $(SCRIPTS)/plot_tool.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_tool.py $(OUT) --step $(shell echo $$(( $(STEPS) / 2 ))) -o $@
$(FIGDIR)/lambda_c_last.png: $(FINAL) $(SCRIPTS)/plot_tool.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_tool.py $(OUT) --step last -o $@
$(FIGDIR)/segment_stretch.png: $(FINAL) $(SCRIPTS)/plot_critical_segment.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_critical_segment.py $(OUT) -o $@
$(FIGDIR)/cutting.gif: $(FINAL) $(SCRIPTS)/animate.py $(SCRIPTS)/plot_tool.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/animate.py $(OUT) -o $@ --frames 20
