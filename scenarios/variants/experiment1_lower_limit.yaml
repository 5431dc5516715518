# VARIANT of experiment 1: a push toward a LOWER joint limit. No null-space motion from the cell's start
# reaches a lower limit of the Viper S850 before an upper one (joint 6's -360 deg aside, a 330 deg roll
# away: docs/experiments.md), so this arm's joint 3 stops at 130 deg instead of -29 deg (the cell
# enforces it, the cues know it: the same q_min in both). The push up over the object (lambda_3 < 0)
# turns joint 3 down from 193 deg; its cue zone (q_th = 30 deg) starts at 160 deg, while joint 5 is
# still 50 deg from its own. H's lower-limit branch, dH/dq_3 = -2 k_H (q_min + q_th - q_3), is what
# raises H and the cue, and the push ends on it. Projected-corner vision (mode 0): a claim scenario of
# tests/experiments/test_experiments.py, short enough to run in the default suite.
extends: ../experiment1.yaml
name: experiment1_lower_limit
description: Experiment 1's cell with joint 3 stopping at 130 deg - a push up over the object until its lower-limit cue resists
duration: 30.0

units:
  operator:
    parameters: {push_axes: [0, 0, 1, 0]}
    script:
      - {t: 6.0, axis: 3, move: -0.03, duration: 1.0}    # toward -X_G (up, over the object) until the cues resist
  cell:
    parameters: {q_min_G: [-2.9671, -3.3161, 2.2689, -3.3161, -2.0944, -6.2832]}   # joint 3 >= 130 deg
  cues:
    parameters: {q_min: [-2.9671, -3.3161, 2.2689, -3.3161, -2.0944, -6.2832]}
  vision:
    parameters: {mode: 0, save_every: 0}
