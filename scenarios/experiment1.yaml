# Experiment 1 of Abi-Farraj et al. (IROS 2016, Sect. IV-A, Fig. 7), ideal network.
# 0-32 s the operator rests (lambda = 0) while both visual tasks converge from their offset starts;
# from 32 s each null-space direction is pushed alone, in turn, until the cues resist (the operator
# feels the cue on the pushed axis pass 5 N, holds, backs off until no cue is felt, rests); then
# all directions at once, again until the cues resist (push_multi). The gripper arm has the Viper
# S850's own joint limits (the unit defaults: ViSP vpViper850 = the Adept datasheet, docs/design.md
# §4.2) and the paper's H with q_th = 30 deg.
# Phases end on the cue, not on timers: the script's times are the earliest a push may start.
# PSPM: E(0) = 0.5 J, the smallest budget (0.05 J steps) with which every push ends on the cue; the
# reservoir then runs dry at the pushes' peaks and PSPM scales the cue there (docs/experiments.md).
name: experiment1
description: Shared-control experiment 1 - each null-space motion in turn until the cues resist, then all at once (ideal network)
duration: 170.0
seed: 7

units:                      # stepped in this order every tick (Gauss-Seidel)
  # ---- operator side, 1 kHz
  master:
    fmu: MasterDevice
    step: 0.001
    parameters: {M: 0.3, B_M: 5.0, K_M: 200.0, K_lambda: [2.0, 8.0, 1.0, 1.0]}
  pspm:
    fmu: PSPM
    step: 0.001
    parameters: {K_M: 200.0, B_M: 5.0, E_init: 0.5, E_min: 0.0, enabled: true}
  operator:
    fmu: Operator
    step: 0.001
    parameters: {K_h: 300.0, B_h: 5.0, letgo_scale: 0.01,
                 push_axes: [0, 0, 1, 1], push_multi: 1, K_cue: 200.0, cue_threshold: 5.0, cue_off: 1.0,
                 push_hold: 0.5, push_back: 1.0, push_rest: 4.0, push_timeout: 40.0}
    script:                 # pushes (axes 3, 4: one axis, nonzero target) end on the felt cue; the script's clock stops during a push
      - {t: 32.0,  axis: 1, move: 0.02,  duration: 1.0}    # approach 9 cm and back (measured; timed: no limit on the way, docs/experiments.md)
      - {t: 36.0,  axis: 1, move: -0.02, duration: 1.0}
      - {t: 40.0,  axis: 1, move: 0.0,   duration: 1.0}
      - {t: 42.0,  axis: 2, move: 0.03,  duration: 1.0}    # roll about s by +47 deg and back (measured; timed: joint 6 has +-360 deg)
      - {t: 48.0,  axis: 2, move: -0.03, duration: 1.0}
      - {t: 54.0,  axis: 2, move: 0.0,   duration: 1.0}
      - {t: 56.0,  axis: 3, move: 0.03,  duration: 1.0}    # push on the sphere toward +X_G (down) until the cues resist
      - {t: 56.0,  axis: 3, move: -0.03, duration: 1.0}    # ... toward -X_G (up, over the object)
      - {t: 56.0,  axis: 4, move: 0.03,  duration: 1.0}    # ... toward +Y_G (sideways)
      - {t: 56.0,  axis: all, move: 0.03,  duration: 1.0}  # then all directions at once, down and sideways, until the cues resist ...
      - {t: 56.0,  axis: 1, move: 0.005, duration: 1.0}    # ... with a slow approach
      - {t: 56.0,  axis: 2, move: -0.01, duration: 1.0}    # ... and a slow roll
  # ---- robot side, 500 Hz (vision 30 Hz)
  cell:
    fmu: SlaveCell
    step: 0.002
    parameters: {start_tilt: 0.2618}   # Viper S850 limits (unit defaults); the gripper starts 15 deg off s_d
  vision:
    fmu: Vision
    rate: 30
    parameters: {save_every: 150, frames_dir: frames, worker: 2}   # rendered images (mode 1); a frame every 5 s into frames/; frames computed in a worker process (docs/vision.md, Latency)
  gripper:
    fmu: GripperController
    step: 0.002
    parameters: {k_G: 2.0, s_d: [0.0, 0.0, 1.0]}
  camera:
    fmu: CameraController
    step: 0.002
    parameters: {k_C: 2.0, k_rest: 1.0, p_d: [-0.1152, 0.1088, 0.1161, -0.1086]}   # p_d: the pair centred in the image
  cues:
    fmu: ForceCues
    step: 0.002
    parameters: {q_th: 0.5236, k_H: 10.0}   # Viper S850 limits (unit defaults), q_th = 30 deg

channels:
  uplink: {delay: 0.0}      # operator side -> robot side: lambda
  downlink: {delay: 0.0}    # robot side -> operator side: f

connections:
  # operator side
  - master.x_M -> pspm.x_M
  - master.x_M -> operator.x_M
  - master.v_M -> operator.v_M
  - operator.tau_h -> master.tau_h
  - pspm.y_bar -> master.y_bar
  - pspm.y_bar -> operator.y_bar
  # the network
  - {from: master.lambda, to: gripper.lambda, channel: uplink}
  - {from: cues.f, to: pspm.f, channel: downlink, counter: pspm.packet_count}
  # robot side
  - cell.p_WC -> vision.p_WC
  - cell.q_WC -> vision.q_WC
  - cell.p_WG -> vision.p_WG
  - cell.q_WG -> vision.q_WG
  - cell.p_WO -> vision.p_WO
  - cell.q_WO -> vision.q_WO
  - vision.cam_p_G -> gripper.cam_p_G
  - vision.cam_q_G -> gripper.cam_q_G
  - vision.cam_p_O -> gripper.cam_p_O
  - vision.cam_q_O -> gripper.cam_q_O
  - vision.cam_p_G -> camera.cam_p_G
  - vision.cam_q_G -> camera.cam_q_G
  - vision.cam_p_O -> camera.cam_p_O
  - vision.age_G -> gripper.age_G
  - vision.age_O -> gripper.age_O
  - vision.age_G -> camera.age_G
  - vision.age_O -> camera.age_O
  - cell.q_G -> gripper.q_G
  - cell.q_C -> camera.q_C
  - cell.q_G -> cues.q_G
  - gripper.v_G -> camera.v_G
  - gripper.s -> cues.s
  - gripper.d -> cues.d
  - gripper.qd_G -> cell.qd_G_cmd
  - camera.qd_C -> cell.qd_C_cmd

record:
  every: 0.01
  signals: [master.x_M, master.lambda, master.work_human, master.kinetic_energy, master.spring_energy,
            pspm.y, pspm.y_bar, pspm.reservoir_energy, pspm.scale, operator.x_d, operator.push_stage, operator.push_index, operator.push_axis,
            gripper.s, gripper.d, gripper.task_error, gripper.lambda, gripper.holding, camera.p, camera.holding, camera.image_error,
            cues.f, cues.H, cell.q_G, cell.q_C, cell.p_WG, cell.q_WG, cell.p_WO, cell.limit_G,
            vision.true_cam_p_G, vision.true_cam_p_O, vision.valid_G, vision.valid_O]

plots:
  - {title: "Fig. 7: (a) s(t), (b) p(t), (c) lambda(t), (d) f(t), (e) H(q(t))", kind: stack, file: fig7.png,
     signals: [gripper.s, camera.p, master.lambda, cues.f, cues.H]}
  - {title: "Fig. 7(b) p on the image plane", kind: image_plane, signals: [camera.p], file: fig7_image_plane.png}
  - {title: "PSPM: y, y_bar and the reservoir", kind: stack, file: pspm.png, signals: [pspm.y, pspm.y_bar, pspm.reservoir_energy, pspm.scale]}
  - {title: Passivity at the operator port, kind: passivity, file: passivity.png,
     signals: [master.work_human, master.kinetic_energy, master.spring_energy, pspm.reservoir_energy]}

summary:
  shared_control:
    q_WG: cell.q_WG
    p_WG: cell.p_WG
    p_WO: cell.p_WO
    true_cam_p_G: vision.true_cam_p_G
    true_cam_p_O: vision.true_cam_p_O
    x_d: operator.x_d
    f: cues.f
    H: cues.H
    p_d: [-0.1152, 0.1088, 0.1161, -0.1086]
    s_d: [0.0, 0.0, 1.0]
    settle: 5.0             # the claims while commanding are taken after the start transients (5 s = 10/k_G)
    push_stage: operator.push_stage
    push_index: operator.push_index
    push_axis: operator.push_axis
    lambda: gripper.lambda
    limit: cell.limit_G
    f_max: 15.0
  pspm: [pspm.y, pspm.y_bar, pspm.scale, pspm.reservoir_energy]
  passivity: [master.work_human, master.kinetic_energy, master.spring_energy, pspm.reservoir_energy]
