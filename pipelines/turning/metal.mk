# The metal (J2, F-bar) variant of the turning: `make metal` (full size,
# into out-metal/) or `make metal SMALL=1` (16 deg in 16
# steps with 0.4 mm feed, as the hyperelastic SMALL=1, into
# out-metal-small/). See README.md, section "Metal (J2)".
SCENE         := metal.toml
# The committed figures (figures/metal-*.png) are those of SMALL=1 as it is
# (the full size: figures/metal-full-*.png, drawn from the run README.md
# gives, with the energy line search); any
# other size or override draws into $(OUT)/figures.
ifeq ($(SMALL)|$(OUT)|$(SET)|$(SPACING)|$(STEPS),1||||)
FIGDIR ?= figures
endif
SMALL_STEPS   := 16
SMALL_SPACING := 0.25
ifeq ($(SMALL),1)
SET ?= --set tool.rotate_deg=-16.0 --set 'tool.translate=[0.0,-0.4]'
OUT ?= out-metal-small
endif
OUT ?= out-metal
include ../common.mk

# eps_p on the deformed shaft at 4 steps spread over the run, around the tool.
$(call FIG,metal-eps_p.png,plot_plastic_strain.py,$(OUT) --count 4 --zoom 2.0)
# The alpha-criterion analysis of the first separation (as the hyperelastic pipeline).
$(call FIG,metal-lambda_c_tool.png,plot_tool.py,$(OUT) --step critical --zoom 2.0)
$(call FIG,metal-critical_segment.png,plot_critical_segment.py,$(OUT))
