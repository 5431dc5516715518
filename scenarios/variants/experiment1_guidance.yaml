# VARIANT of experiment 1: the off-axis guidance (Sect. IV: "force cues along multiple axes").
# The operator pushes lambda_3 (down), then lambda_4 (sideways), 3 cm each for 15 s whatever she feels
# (cue_threshold above the device's 15 N force limit: each push ends on push_timeout, so the commanded
# motion on the push axis is the same whatever the other axes do), and yields to the cues on the axes she
# does not push (off_axis_scale 0.1: K_h 30 N/m, B_h 0.5 N.s/m there while she pushes). The cues on those
# axes then move the device, the arm follows them away from the limit, and H peaks lower than with the
# stiff hand of the experiments (off_axis_scale: 1). Projected-corner vision (mode 0), a short run.
# tests/experiments/test_guidance.py; docs/experiments.md, Guidance.
extends: ../experiment1.yaml
name: experiment1_guidance
description: Experiment 1's lambda_3 and lambda_4 pushes with a hand that yields to the cues on the other axes
duration: 56.0

units:
  vision:
    parameters: {mode: 0, save_every: 0}
  operator:
    parameters: {push_axes: [0, 0, 1, 1], push_multi: 0, cue_threshold: 100.0, push_timeout: 15.0,
                 off_axis_scale: 0.1}
    script:
      - {t: 3.0, axis: 3, move: 0.03, duration: 1.0}    # down, 15 s, then back off
      - {t: 5.0, axis: 4, move: 0.03, duration: 1.0}    # sideways, 15 s, then back off
