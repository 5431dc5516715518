# Experiment 2 of Abi-Farraj et al. (IROS 2016, Sect. IV-B, Fig. 8), ideal network.
# The operator steers toward a joint limit along lambda_4 against the cues; when the cue on that
# axis is felt at 8 N she holds 1 s and lets go: the device, following the cues, brings the arm
# away from the limit (H falls); after 8 s she takes the handle again, backs off until no cue is
# felt and re-centres. Repeated along lambda_3. (The paper does lambda_3 first: in this cell the
# lambda_4 push then carries the gripper out of the camera arm's reach and its markers out of view
# before any cue, unless the camera arm's null space keeps them in view: variants/
# experiment2_paper_order.yaml, docs/experiments.md, The operator.)
# Phases end on the cue (the Operator's pushes), so
# the times here are the earliest starts. Everything not written here comes from experiment1.yaml.
extends: experiment1.yaml
name: experiment2
description: Shared-control experiment 2 - push toward a limit against the cues, then let the cues guide (ideal network)
duration: 110.0

units:
  pspm:
    parameters: {E_init: 0.4}   # the smallest budget (0.05 J steps) with which both pushes end on the cue
  operator:
    parameters: {cue_threshold: 8.0, push_hold: 1.0, push_release: 1, push_letgo: 8.0}
    script:
      - {t: 22.0, axis: 4, move: 0.04, duration: 1.0}     # toward +Y_G (sideways), against the cues; then let go
      - {t: 22.0, axis: 3, move: 0.04, duration: 1.0}     # toward +X_G (down), against the cues; then let go

plots:
  - {title: "Fig. 8: (a) s(t), (b) p(t), (c) lambda(t), (d) f(t), (e) H(q(t))", kind: stack, file: fig8.png,
     signals: [gripper.s, camera.p, master.lambda, cues.f, cues.H]}
  - {title: "Fig. 8(b) p on the image plane", kind: image_plane, signals: [camera.p], file: fig8_image_plane.png}
  - {title: "PSPM: y, y_bar and the reservoir", kind: stack, file: pspm.png, signals: [pspm.y, pspm.y_bar, pspm.reservoir_energy, pspm.scale]}
  - {title: Passivity at the operator port, kind: passivity, file: passivity.png,
     signals: [master.work_human, master.kinetic_energy, master.spring_energy, pspm.reservoir_energy]}

summary:
  shared_control:
    letgo_window: 3.0
