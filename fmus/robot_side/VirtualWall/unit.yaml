name: VirtualWall
kind: native
description: >-
  A virtual wall on the robot side (the contact case of the transparency metrics, docs/stability.md):
  from the device position it receives, x, the penetration p = x[axis] - x_w beyond the wall at x_w
  gives the contact force f[axis] = -max(0, K_w p + B_w dp/dt) while p > 0, else 0, and 0 on the other
  axes (a unilateral spring-damper: it pushes back, never pulls). dp/dt is the backward difference of
  the received position over the step (0 on the first step). f is computed at each step from the x held
  over it and is the output after the step (no direct feedthrough), like a sampled robot-side
  controller; sent back over a link, it is the cue a passivity layer receives.
default_step: 0.001
default_stop: 10.0
variables:
  - {name: K_w, type: Real, causality: parameter, start: 200.0, min: 0.0, unit: N/m, description: "stiffness of the wall (>= 0)"}
  - {name: B_w, type: Real, causality: parameter, start: 0.0, min: 0.0, unit: N.s/m, description: "damping of the wall while in contact (>= 0; 0: a pure spring)"}
  - {name: x_w, type: Real, causality: parameter, start: 0.02, unit: m, description: "position of the wall on its axis; contact where x[axis] > x_w"}
  - {name: axis, type: Integer, causality: parameter, start: 1, min: 1, max: 4, description: "the axis (1..4) the wall is normal to"}
  - {name: x, type: Real, causality: input, size: 4, start: 0.0, unit: m, description: the device position as received by the robot side}
  - {name: f, type: Real, causality: output, depends_on: [], size: 4, unit: N, description: "contact force, -max(0, K_w p + B_w dp/dt) on the wall's axis while p > 0, else 0"}
  - {name: penetration, type: Real, causality: output, depends_on: [], unit: m, description: "max(0, p), p = x[axis] - x_w, at the last step"}
