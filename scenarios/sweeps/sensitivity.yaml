# How fragile are experiment 1's claims? Its three tuned values swept around the chosen ones: the cue threshold
# q_th of H (20, 30, 40 deg; chosen: 30), PSPM's initial energy E(0) (0 to 2 J; chosen: 0.5 J, the smallest
# budget in 0.05 J steps with which every push ends on the cue in the rendered run) and the operator's hand
# stiffness K_h (150, 300 N/m on every axis; chosen: 300). Every run is experiment 1 itself with projected-corner
# vision (mode 0, the claim tests' short runs: about 20 s of wall time each, 30 runs). The claims of
# tests/experiments (orchestrator/post/claims.py) are evaluated in every run by tests/experiments/
# test_sensitivity.py (slow) and docs/figures/make_sensitivity.py, which draws the map of docs/experiments.md,
# Sensitivity.
scenario: ../experiment1.yaml
mode: grid
axes:
  units.cues.parameters.q_th: [0.3491, 0.5236, 0.6981]
  units.pspm.parameters.E_init: [0.0, 0.5, 0.75, 1.0, 2.0]
  units.operator.parameters.K_h: [[150.0, 150.0, 150.0, 150.0], [300.0, 300.0, 300.0, 300.0]]
  units.vision.parameters.mode: [0]
  units.vision.parameters.save_every: [0]
metrics: [passivity.min_margin_J, pspm.attenuated_fraction, pspm.cue_delivered_fraction,
          shared_control.image_error_max]
