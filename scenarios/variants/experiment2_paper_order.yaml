# VARIANT of experiment 2 in the paper's order: lambda_3 (down) first, then lambda_4 (sideways, +Y_G), each pushed
# against the cues until they resist, then let go (Sect. IV-B), with the camera arm's null space descending the
# visual-quality index (camera.null_objective: 1, the paper's footnote 4) instead of centring its joints.
# Why the objective (docs/experiments.md, The operator): the lambda_3 push and its let-go leave the gripper arm
# elsewhere (q3 +30, q4 -35, q6 +40 deg), and from there the lambda_4 push carries the gripper farther than the
# camera arm, centring its joints, follows: its elbow straightens (q3_C 107.5 deg) and the gripper's markers leave
# the view at 51.5 s, before joint 5 enters its cue zone, and both controllers hold for the rest of the run
# (`camera: {parameters: {null_objective: 0}}` over this file shows it). The objective keeps them in view.
extends: ../experiment2.yaml
name: experiment2_paper_order
description: Experiment 2 in the paper's order, lambda_3 then lambda_4, the camera arm keeping the markers in view

units:
  camera:
    parameters: {null_objective: 1}
  operator:
    script:
      - {t: 22.0, axis: 3, move: 0.04, duration: 1.0}     # toward +X_G (down), against the cues; then let go
      - {t: 22.0, axis: 4, move: 0.04, duration: 1.0}     # toward +Y_G (sideways), against the cues; then let go

connections:                # experiment1.yaml's, and the object's orientation to the camera controller
  - master.x_M -> pspm.x_M
  - master.x_M -> operator.x_M
  - master.v_M -> operator.v_M
  - operator.tau_h -> master.tau_h
  - pspm.y_bar -> master.y_bar
  - pspm.y_bar -> operator.y_bar
  - {'from': 'master.lambda', 'to': 'gripper.lambda', 'channel': 'uplink'}
  - {'from': 'cues.f', 'to': 'pspm.f', 'channel': 'downlink', 'counter': 'pspm.packet_count'}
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
  - vision.cam_q_O -> camera.cam_q_O        # the object's markers, for the camera's visual-quality objective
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
