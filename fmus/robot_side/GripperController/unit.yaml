name: GripperController
kind: python
description: >-
  Shared-control law of the gripper arm, eq. (4) with the null-space basis (5): the autonomous
  position-based visual servo keeps s = gP_O/|gP_O| at s_d while the operator's pseudo-velocities
  lambda drive the four null-space motions; the twist is mapped to joint velocities through the
  damped inverse of the LOCAL gripper Jacobian (Pinocchio). Sign convention: lambda[1] > 0 approaches
  the object (d_dot = -lambda[1]).
default_step: 0.002
default_stop: 10.0
variables:
  - {name: k_G, type: Real, causality: parameter, start: 2.0, unit: 1/s, description: "gain of the primary task (s -> s_d); 0 turns the primary task off (a counterfactual: s then drifts with the null-space motions)"}
  - {name: s_d, type: Real, causality: parameter, size: 3, start: [0.0, 0.0, 1.0], unit: "1", description: desired direction of the object in the gripper frame (unit vector)}
  - {name: qd_limit, type: Real, causality: parameter, size: 6, start: [4.3633, 4.3633, 4.3633, 6.5450, 6.5450, 10.472], unit: rad/s, description: joint speed limits; the command is scaled down uniformly (direction kept) to respect them}
  - {name: max_age, type: Real, causality: parameter, start: 0.5, unit: s, description: "if either pose estimate is older than this, the arm is held still (a controller that cannot see stops)"}
  - {name: age_G, type: Real, causality: input, start: 0.0, unit: s, description: age of the gripper pose estimate (from the vision unit)}
  - {name: age_O, type: Real, causality: input, start: 0.0, unit: s, description: age of the object pose estimate (from the vision unit)}
  - {name: cam_p_G, type: Real, causality: input, size: 3, start: [0.0, 0.0, 1.0], unit: m, description: measured gripper (TCP) position in the camera frame}
  - {name: cam_q_G, type: Real, causality: input, size: 4, start: [1.0, 0.0, 0.0, 0.0], unit: "1", description: "measured gripper orientation in the camera frame, quaternion (w, x, y, z)"}
  - {name: cam_p_O, type: Real, causality: input, size: 3, start: [0.0, 0.0, 1.4], unit: m, description: measured object position in the camera frame}
  - {name: cam_q_O, type: Real, causality: input, size: 4, start: [1.0, 0.0, 0.0, 0.0], unit: "1", description: "measured object orientation in the camera frame, quaternion (w, x, y, z)"}
  - {name: lambda, type: Real, causality: input, size: 4, start: 0.0, unit: [m/s, rad/s, m/s, m/s], description: "operator pseudo-velocities: approach (d_dot = -lambda[1]), roll about s, motions on the sphere along X_G and Y_G"}
  - {name: q_G, type: Real, causality: input, size: 6, start: 0.0, unit: rad, description: joint positions of the gripper arm}
  - {name: qd_G, type: Real, causality: output, size: 6, unit: rad/s, description: commanded joint velocities of the gripper arm}
  - {name: s, type: Real, causality: output, size: 3, unit: "1", description: "measured object direction in the gripper frame, eq. (2)"}
  - {name: d, type: Real, causality: output, unit: m, description: measured gripper-object distance}
  - {name: v_G, type: Real, causality: output, size: 3, unit: m/s, description: commanded gripper linear velocity in the gripper frame (after speed scaling)}
  - {name: w_G, type: Real, causality: output, size: 3, unit: rad/s, description: commanded gripper angular velocity in the gripper frame (after speed scaling)}
  - {name: task_error, type: Real, causality: output, unit: rad, description: angle between s and s_d}
  - {name: speed_scale, type: Real, causality: output, unit: "1", description: "factor applied to respect the joint speed limits (1 = none)"}
  - {name: holding, type: Boolean, causality: output, description: the arm is held still because a pose estimate is too old}
  - {name: native_maths, type: Boolean, causality: parameter, start: true, description: "true: the per-step maths (Jacobian, law, damped inverse, speed scale) in one native call (models/native/robot_maths.cpp), within 1e-9 of the Python path (1e-13 measured); false: the Python path (numpy, LAPACK) the goldens were recorded with"}
