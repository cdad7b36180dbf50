# Paper Sec. 5, Fig. 6: one triangle, top node pulled up. See README.md.
SMALL_STEPS   := 20
SMALL_SPACING :=
include ../common.mk

figures: $(FIGDIR)/triangle.png
$(FIGDIR)/triangle.png: $(FINAL) $(SCRIPTS)/plot_triangle.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(FIGDIR)
	$(PY) $(SCRIPTS)/plot_triangle.py $(OUT) -o $@
