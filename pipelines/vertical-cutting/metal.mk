# The metal (J2, F-bar) variant of the vertical cutting: `make metal` (full
# size, into out-metal/) or `make metal SMALL=1` (spacing 0.5,
# 18 steps, into out-metal-small/). See README.md, section "Metal (J2)".
SCENE         := metal.toml
# The committed figures (figures/metal-*.png) are those of SMALL=1 as it is
# (the full size, with implicit dynamics: figures/metal-full-*.png, drawn
# from the run README.md gives); any
# other size or override draws into $(OUT)/figures.
ifeq ($(SMALL)|$(OUT)|$(SET)|$(SPACING)|$(STEPS),1||||)
FIGDIR ?= figures
endif
SMALL_STEPS   := 18
SMALL_SPACING := 0.5
ifeq ($(SMALL),1)
OUT ?= out-metal-small
endif
OUT ?= out-metal
include ../common.mk

# eps_p on the deformed workpiece at 4 steps spread over the run, and around the blade.
$(call FIG,metal-eps_p.png,plot_plastic_strain.py,$(OUT) --count 4)
$(call FIG,metal-eps_p_tip.png,plot_plastic_strain.py,$(OUT) --count 4 --zoom 2.5)
# The alpha-criterion analysis of the first separation (as the hyperelastic pipeline).
$(call FIG,metal-lambda_c_tool.png,plot_tool.py,$(OUT) --step critical)
$(call FIG,metal-segment_stretch.png,plot_critical_segment.py,$(OUT))
