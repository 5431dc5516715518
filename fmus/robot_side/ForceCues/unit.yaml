name: ForceCues
kind: python
description: >-
  Haptic cues of eq. (10): f_i = -(dH/dq)^T J_G^-1 n_i, with H(q) = sum of w_term H_term (models/cost_terms.py):
  the quadratic joint-limit penalty of Sect. IV (zero inside [q_min + q_th, q_max - q_th]; weight 1 by
  default, alone: the paper's H), a barrier on the smallest singular value of J_G (manipulability) and one on
  the distances of the gripper arm to the table, the object and the camera arm (collision, Coal), and the
  visual quality of the gripper and object markers (visual_quality); these weigh
  0 (off) by default. Commanding lambda_i with the sign of f_i decreases H.
default_step: 0.002
default_stop: 10.0
variables:
  - {name: q_min, type: Real, causality: parameter, size: 6, start: [-2.9671, -3.3161, -0.5061, -3.3161, -2.0944, -6.2832], unit: rad, description: lower joint limits of the gripper arm (default ViSP's Viper850)}
  - {name: q_max, type: Real, causality: parameter, size: 6, start: [2.9671, 0.7854, 4.4680, 3.3161, 2.0944, 6.2832], unit: rad, description: upper joint limits of the gripper arm}
  - {name: q_th, type: Real, causality: parameter, start: 0.17453, unit: rad, description: activation threshold inside each limit}
  - {name: k_H, type: Real, causality: parameter, start: 10.0, unit: J/rad2, description: scale of the joint-limit cost H}
  - {name: f_max, type: Real, causality: parameter, start: 15.0, unit: N, description: "force limit of the master device: each cue is clipped to it, sign kept (the paper's Haption Virtuose 6D 35-45: about 31 N peak and 8.5 N continuous as earlier notes quote Haption's product sheet; not verified: no Haption sheet or other source giving these figures could be found from this project's environment; 15 N lies between). Not part of eq. (10); the run summary reports how long it is active"}
  - {name: cue_sign, type: Integer, causality: parameter, start: 1, description: "1: the cues of eq. (10); 0: no cues (f = 0, H still computed); -1: the opposite sign (a counterfactual: the cues then push toward the limits). 0 and -1 exist for the claim tests"}
  - {name: w_joint_limits, type: Real, causality: parameter, start: 1.0, unit: "1", description: "weight of the joint-limit term (q_min, q_max, q_th, k_H) in H"}
  - {name: w_manipulability, type: Real, causality: parameter, start: 0.0, unit: "1", description: "weight of the manipulability term (sigma_th, k_sigma) in H; 0: off, not evaluated"}
  - {name: sigma_th, type: Real, causality: parameter, start: 0.12, unit: "1", description: "manipulability term: active while the smallest singular value of J_G (LOCAL, gripper_tcp; rows m/s and rad/s per rad/s) is below this"}
  - {name: k_sigma, type: Real, causality: parameter, start: 300.0, unit: J, description: "manipulability term: k_sigma (sigma_th - sigma_min)^2"}
  - {name: w_collision, type: Real, causality: parameter, start: 0.0, unit: "1", description: "weight of the collision term (d_safe, k_collision) in H; 0: off, not evaluated"}
  - {name: d_safe, type: Real, causality: parameter, start: 0.06, unit: m, description: "collision term: active while a gripper-arm body is closer than this to the table, the object (the fingers excepted) or a camera-arm body"}
  - {name: k_collision, type: Real, causality: parameter, start: 100.0, unit: N/m, description: "collision term: k_collision sum (d_safe - d)^2 [J/m2]"}
  - {name: w_visual_quality, type: Real, causality: parameter, start: 0.0, unit: "1", description: "weight of the visual-quality term (models/visual_quality.py: how well the camera sees the gripper's and the object's markers; k_V = 10 J times this weight) in H; 0: off, not evaluated"}
  - {name: q_G, type: Real, causality: input, size: 6, start: 0.0, unit: rad, description: joint positions of the gripper arm}
  - {name: s, type: Real, causality: input, size: 3, start: [0.0, 0.0, 1.0], unit: "1", description: object direction in the gripper frame (from the gripper controller)}
  - {name: d, type: Real, causality: input, start: 0.4, unit: m, description: gripper-object distance (from the gripper controller)}
  - {name: q_C, type: Real, causality: input, size: 6, start: [-0.132, -2.0877, 3.1461, 0.1624, 0.8708, -0.1505], unit: rad, description: "joint positions of the camera arm (the collision term; start: the cell's camera start pose)"}
  - {name: f, type: Real, causality: output, size: 4, unit: N, description: "force cues along the four null-space directions, eq. (10), saturated at f_max"}
  - {name: H, type: Real, causality: output, unit: J, description: "the cue cost H(q), the sum of H_terms"}
  - {name: H_terms, type: Real, causality: output, size: 4, unit: J, description: "w_term H_term of each term: joint limits, manipulability, collision, visual quality (the order of telecosim.models.cost_terms.TERMS)"}
  - {name: grad_H, type: Real, causality: output, size: 6, unit: J/rad, description: gradient dH/dq}
  - {name: saturated, type: Boolean, causality: output, description: "a cue was clipped at f_max in this step (the device's force limit)"}
