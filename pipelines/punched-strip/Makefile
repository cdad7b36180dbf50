# Paper Figs. 5, 10, 11, 14: punched strip in tension. `make` (or `make demo` at the top). See README.md.
SMALL_STEPS   := 20
SMALL_SPACING := 0.5
include ../common.mk

$(call FIG,lambda_c_undeformed.png,plot_lambda_c.py,$(OUT)/step-0001.h5 --undeformed)
$(call FIG,lambda_c.png,plot_lambda_c.py,$(OUT) --step critical)
$(call FIG,segment_stretch.png,plot_segment_stretch.py,$(OUT))
