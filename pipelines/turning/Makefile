# Paper Sec. 6.1, Figs. 17-19: turning of a hollow shaft by a rigid wedge, alpha = 1.0. `make` (or `make run`). See README.md.
SMALL_STEPS   := 16
SMALL_SPACING := 0.25
# SMALL=1: 16 deg in 16 steps with 0.4 mm feed (the scene's path at 0.25 deg per step needs 86 steps).
ifeq ($(SMALL),1)
SET ?= --set tool.rotate_deg=-16.0 --set 'tool.translate=[0.0,-0.4]'
endif
include ../common.mk

$(call FIG,lambda_c_tool.png,plot_tool.py,$(OUT) --step last --zoom 2.0)
$(call FIG,eigvec.png,plot_eigvec.py,$(OUT))
$(call FIG,critical_segment.png,plot_critical_segment.py,$(OUT))
$(call FIG,turning.gif,animate.py,$(OUT) --frames 20 --zoom 2.5)

# The metal (J2) scene metal.toml: every step, its figures (figures/metal-*.png)
# and the first separation; `make metal SMALL=1` at reduced size. See metal.mk.
.PHONY: metal
metal:
	$(MAKE) -f metal.mk all separation summary

# The plunge and the 90 deg pass (plunge.toml, issue 14): `make plunge`
# (spacing 0.25: every step, the figures figures/plunge-*), `make plunge
# SMALL=1` (spacing 0.5). See plunge.mk.
.PHONY: plunge
plunge:
	$(MAKE) -f plunge.mk all
