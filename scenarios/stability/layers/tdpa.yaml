# Variant: TDPA (Hannaford & Ryu 2002; design.md §3.10), the time-domain passivity observer and controller at
# the device port, in place of PSPM: a force layer (y_bar held at x0, the cue rendered as the device's additive
# force). Its K_M, B_M must be the device's (B_M at most), as PSPM's were: both base files use K_M 50, B_M 2.
units:
  layer: !replace
    fmu: TDPA
    step: 0.001
    parameters: {K_M: 50.0, B_M: 2.0, E_init: 0.0, E_min: 0.0, enabled: true}
