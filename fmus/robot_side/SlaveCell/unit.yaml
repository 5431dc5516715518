name: SlaveCell
kind: python
description: >-
  The remote cell simulated in DART: two Adept Viper S850 arms (gripper arm, camera arm), a table
  and a static target object. Joint-velocity commands are applied kinematically at the physics step,
  clamped to the speed limits and so that no joint crosses its position limits. Outputs the joint
  states and the true world poses of gripper TCP, camera and object (quaternions w, x, y, z).
default_step: 0.002
default_stop: 10.0
variables:
  - {name: physics_dt, type: Real, causality: parameter, start: 0.001, unit: s, description: DART integration step (the communication step must be a multiple of it)}
  - {name: q_min_G, type: Real, causality: parameter, size: 6, start: [-2.9671, -3.3161, -0.5061, -3.3161, -2.0944, -6.2832], unit: rad, description: lower joint limits of the gripper arm (enforced)}
  - {name: q_max_G, type: Real, causality: parameter, size: 6, start: [2.9671, 0.7854, 4.4680, 3.3161, 2.0944, 6.2832], unit: rad, description: upper joint limits of the gripper arm (enforced)}
  - {name: start_distance, type: Real, causality: parameter, start: 0.4, unit: m, description: initial gripper-object distance (the gripper starts pointing at the object)}
  - {name: start_tilt, type: Real, causality: parameter, start: 0.0, unit: rad, description: "the gripper starts turned by this angle about its X_G axis at the TCP, so angle(s(0), s_d) = |start_tilt| (0: at the goal; |start_tilt| < 0.5 rad)"}
  - {name: qd_G_cmd, type: Real, causality: input, size: 6, start: 0.0, unit: rad/s, description: commanded joint velocities of the gripper arm}
  - {name: qd_C_cmd, type: Real, causality: input, size: 6, start: 0.0, unit: rad/s, description: commanded joint velocities of the camera arm}
  - {name: q_G, type: Real, causality: output, size: 6, unit: rad, description: joint positions of the gripper arm}
  - {name: qd_G, type: Real, causality: output, size: 6, unit: rad/s, description: joint velocities of the gripper arm (as applied)}
  - {name: q_C, type: Real, causality: output, size: 6, unit: rad, description: joint positions of the camera arm}
  - {name: qd_C, type: Real, causality: output, size: 6, unit: rad/s, description: joint velocities of the camera arm (as applied)}
  - {name: p_WG, type: Real, causality: output, size: 3, unit: m, description: true gripper TCP position in the world}
  - {name: q_WG, type: Real, causality: output, size: 4, unit: "1", description: "true gripper orientation in the world, quaternion (w, x, y, z)"}
  - {name: p_WC, type: Real, causality: output, size: 3, unit: m, description: true camera position in the world}
  - {name: q_WC, type: Real, causality: output, size: 4, unit: "1", description: "true camera orientation in the world, quaternion (w, x, y, z)"}
  - {name: p_WO, type: Real, causality: output, size: 3, unit: m, description: true object position in the world}
  - {name: q_WO, type: Real, causality: output, size: 4, unit: "1", description: "true object orientation in the world, quaternion (w, x, y, z)"}
  - {name: limit_G, type: Boolean, causality: output, description: a joint of the gripper arm was held at a position limit during the last step}
  - {name: limit_C, type: Boolean, causality: output, description: a joint of the camera arm was held at a position limit during the last step}
