name: CameraController
kind: python
description: >-
  Image-based visual servo of the camera arm, eq. (6) with the corrected feed-forward of
  docs/design.md §2: keeps the projections of the object and gripper positions at p_d while compensating
  the gripper's own motion; joint velocities through the damped inverse of the LOCAL camera Jacobian.
default_step: 0.002
default_stop: 10.0
variables:
  - {name: k_C, type: Real, causality: parameter, start: 2.0, unit: 1/s, description: gain of the image task (p -> p_d)}
  - {name: p_d, type: Real, causality: parameter, size: 4, start: [0.1, 0.0, -0.1, 0.0], unit: "1", description: "desired normalized image coordinates (x_O, y_O, x_G, y_G)"}
  - {name: k_rest, type: Real, causality: parameter, start: 1.0, unit: 1/s, description: "gain pulling the camera arm back to its initial configuration inside the null space of the image task (0 = the paper's law alone)"}
  - {name: null_objective, type: Integer, causality: parameter, start: 0, description: "secondary task of the camera arm in the null space of the image task: 0 = joint centring (k_rest; the default, results unchanged), 1 = the paper's footnote 4, descend the visual-quality index of the measured poses (models/visual_quality.py; k_quality; replaces the centring)"}
  - {name: k_quality, type: Real, causality: parameter, start: 1.0, unit: 1/s, description: "rate of the visual-quality descent (null_objective = 1): q_dot = -k_quality (I - A^+ A) dh/dq_C with A = L J_C and h = H / k_V the dimensionless index (rad taken as 1)"}
  - {name: compensate_gripper, type: Boolean, causality: parameter, start: true, description: "true: the corrected law (6), which compensates the gripper's motion inside the pseudo-inverse; false: the law as printed, L^+ k_C (p_d - p) + [c_v_G; 0] (a counterfactual: p is dragged off p_d while the gripper moves)"}
  - {name: qd_limit, type: Real, causality: parameter, size: 6, start: [4.3633, 4.3633, 4.3633, 6.5450, 6.5450, 10.472], unit: rad/s, description: joint speed limits; the command is scaled down uniformly to respect them}
  - {name: max_age, type: Real, causality: parameter, start: 0.5, unit: s, description: "if either pose estimate is older than this, the arm is held still (a controller that cannot see stops)"}
  - {name: age_G, type: Real, causality: input, start: 0.0, unit: s, description: age of the gripper pose estimate (from the vision unit)}
  - {name: age_O, type: Real, causality: input, start: 0.0, unit: s, description: age of the object pose estimate (from the vision unit)}
  - {name: cam_p_G, type: Real, causality: input, size: 3, start: [0.0, 0.0, 1.0], unit: m, description: measured gripper (TCP) position in the camera frame}
  - {name: cam_q_G, type: Real, causality: input, size: 4, start: [1.0, 0.0, 0.0, 0.0], unit: "1", description: "measured gripper orientation in the camera frame, quaternion (w, x, y, z)"}
  - {name: cam_p_O, type: Real, causality: input, size: 3, start: [0.0, 0.0, 1.4], unit: m, description: measured object position in the camera frame}
  - {name: cam_q_O, type: Real, causality: input, size: 4, start: [1.0, 0.0, 0.0, 0.0], unit: "1", description: "measured object orientation in the camera frame, quaternion (w, x, y, z) (read by null_objective = 1 only: the object's markers)"}
  - {name: v_G, type: Real, causality: input, size: 3, start: 0.0, unit: m/s, description: gripper linear velocity in the gripper frame (from the gripper controller)}
  - {name: q_C, type: Real, causality: input, size: 6, start: 0.0, unit: rad, description: joint positions of the camera arm}
  - {name: qd_C, type: Real, causality: output, size: 6, unit: rad/s, description: commanded joint velocities of the camera arm}
  - {name: p, type: Real, causality: output, size: 4, unit: "1", description: "current normalized image coordinates (x_O, y_O, x_G, y_G)"}
  - {name: image_error, type: Real, causality: output, unit: "1", description: "|p_d - p| in normalized coordinates"}
  - {name: v_C, type: Real, causality: output, size: 3, unit: m/s, description: commanded camera linear velocity in the camera frame}
  - {name: w_C, type: Real, causality: output, size: 3, unit: rad/s, description: commanded camera angular velocity in the camera frame}
  - {name: holding, type: Boolean, causality: output, description: the arm is held still because a pose estimate is too old}
  - {name: quality_H, type: Real, causality: output, unit: J, description: "the visual-quality index of the measured poses (null_objective = 1; 0 otherwise, not computed)"}
  - {name: native_maths, type: Boolean, causality: parameter, start: true, description: "true (with null_objective = 0; 1 runs the Python path): the per-step maths (Jacobian, law, damped inverse, speed scale) in one native call (models/native/robot_maths.cpp), within 1e-9 of the Python path (1e-13 measured); false: the Python path (numpy, LAPACK) the goldens were recorded with"}
