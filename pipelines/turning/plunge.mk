# The plunge to a 0.3 mm depth of cut and the 90 deg pass at that depth
# (plunge.toml, issue 14): `make plunge` (spacing 0.25, into out-plunge/) or
# `make plunge SMALL=1` (spacing 0.5, the same path, into out-plunge-small/);
# `make plunge SPACING=0.125 OUT=out-plunge-125` for the fine run. See
# README.md, section "The plunge and the 90 deg pass".
SCENE         := plunge.toml
# The committed figures (figures/plunge-*) are those of the scene as it is
# (spacing 0.25); any other size or override draws into $(OUT)/figures.
ifeq ($(SMALL)|$(OUT)|$(SET)|$(SPACING)|$(STEPS),||||)
FIGDIR ?= figures
endif
SMALL_STEPS   := 370
SMALL_SPACING := 0.5
ifeq ($(SMALL),1)
OUT ?= out-plunge-small
endif
OUT ?= out-plunge
include ../common.mk

# The chip at four stages: the end of the plunge, 30, 60 and 90 deg of the pass.
$(call FIG,plunge-step-0010.png,plot_tool.py,$(OUT) --step 10 --zoom 2.0)
$(call FIG,plunge-step-0130.png,plot_tool.py,$(OUT) --step 130 --zoom 2.0)
$(call FIG,plunge-step-0250.png,plot_tool.py,$(OUT) --step 250 --zoom 2.0)
$(call FIG,plunge-step-0370.png,plot_tool.py,$(OUT) --step 370 --zoom 2.0)
$(call FIG,plunge.gif,animate.py,$(OUT) --frames 20 --zoom 2.5 --width 800)

# The chip's length and thickness over the pass (scripts/chip.py): a figure and a CSV.
figures: $(FIGDIR)/plunge-chip.png
$(FIGDIR)/plunge-chip.png: $(FINAL) $(SCRIPTS)/chip.py $(SCRIPTS)/pfemio.py
	@mkdir -p $(@D)
	$(PY) $(SCRIPTS)/chip.py $(OUT) --radius 6.0 --depth 0.3 --spacing $(or $(SPACING),0.25) \
	    --csv $(FIGDIR)/plunge-chip.csv --plot $@
