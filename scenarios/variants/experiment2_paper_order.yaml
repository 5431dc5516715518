# VARIANT of experiment 2: the paper's order, lambda_3 (down) first, then lambda_4 (sideways, +Y_G), each pushed
# against the cues until they resist, then let go (Sect. IV-B). Not the shipped order, for a measured reason
# (docs/experiments.md, The operator): the lambda_3 push and its let-go leave the gripper arm elsewhere (q3 +30,
# q4 -35, q6 +40 deg), and from there the lambda_4 push carries the gripper out of reach of the camera arm, which
# stretches its elbow (q3_C about 103-108 deg) following it: the gripper's markers leave the view at 51.5 s,
# before joint 5 enters its cue zone (q5 80 deg, the zone starts at 90), both controllers hold for the rest of the
# run and the push never ends on the cue. Pushed the other way (-Y_G: `move: -0.04`) both pushes end on the cue
# and H falls after both let-gos, but the camera arm stretches the same way and the image error reaches 0.076.
extends: ../experiment2.yaml
name: experiment2_paper_order
description: Experiment 2 in the paper's order, lambda_3 then lambda_4 (the gripper leaves the camera's view)

units:
  operator:
    script:
      - {t: 22.0, axis: 3, move: 0.04, duration: 1.0}     # toward +X_G (down), against the cues; then let go
      - {t: 22.0, axis: 4, move: 0.04, duration: 1.0}     # toward +Y_G (sideways), against the cues; then let go
