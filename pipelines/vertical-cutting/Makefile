# Paper Sec. 6.1, Fig. 16: vertical cutting by a rigid blade, alpha = 0.8. `make` (or `make run`). See README.md.
SMALL_STEPS   := 18
SMALL_SPACING := 0.5
include ../common.mk

$(call FIG,lambda_c_tool.png,plot_tool.py,$(OUT) --step critical)
$(call FIG,lambda_c_tip.png,plot_tool.py,$(OUT) --step critical --zoom 1.5)
# Half way: the blade half through the workpiece.
$(call FIG,lambda_c_mid.png,plot_tool.py,$(OUT) --step $(shell expr $(STEPS) / 2))
$(call FIG,lambda_c_last.png,plot_tool.py,$(OUT) --step last)
$(call FIG,segment_stretch.png,plot_critical_segment.py,$(OUT))
$(call FIG,cutting.gif,animate.py,$(OUT) --frames 20)

# The metal (J2) scene metal.toml: every step, its figures (figures/metal-*.png)
# and the first separation; `make metal SMALL=1` at reduced size. See metal.mk.
.PHONY: metal
metal:
	$(MAKE) -f metal.mk all separation summary
