# VARIANT of experiment 1: the off-axis guidance (Sect. IV: "force cues along multiple axes").
# The operator pushes lambda_3 (down) 3 cm for 15 s whatever she feels (cue_threshold above the device's 15 N
# force limit: the push ends on push_timeout, so the commanded motion on the push axis is the same whatever the
# other axes do), and yields to the cues on the axes she does not push (off_axis_scale 0.1: K_h 30 N/m, B_h
# 0.5 N.s/m there while she pushes). The cues on those axes then move the device, the arm follows them away
# from the limit, and H peaks lower than with the stiff hand of the experiments (off_axis_scale: 1).
# Projected-corner vision (mode 0), a short run (about 3 s of wall time). The lambda_4 push is the same
# script on axis 4. tests/experiments/test_guidance.py; docs/experiments.md, Guidance.
extends: ../experiment1.yaml
name: experiment1_guidance
description: A timed lambda_3 push with a hand that yields to the cues on the other axes (experiment 1's cell)
duration: 20.0

units:
  vision:
    parameters: {mode: 0, save_every: 0}
  operator:
    parameters: {push_axes: [0, 0, 1, 1], push_multi: 0, cue_threshold: 100.0, push_timeout: 15.0,
                 off_axis_scale: 0.1}
    script:
      - {t: 3.0, axis: 3, move: 0.03, duration: 1.0}    # down, 15 s, then back off
