name: MasterDevice
kind: native
description: >-
  Haptic master device with n = 4 decoupled axes, eqs (7), (8), (11) of Abi-Farraj et al.
  (IROS 2016) with constant diagonal inertia and C = 0:
  M dv/dt = tau + tau_h, tau = -B_M v - K_M (x - y_bar), lambda = K_lambda x.
  Each axis is integrated by the exact discretization (matrix exponential) of the
  mass-spring-damper with tau_h and y_bar held constant over the step, so the outputs
  are the exact samples of the continuous response. Energy outputs are exact for the
  held inputs: kinetic + spring - work_human + energy_dissipated is constant while
  y_bar is constant. Axis 2 is the roll command (lambda[2] in rad/s). tau, spring_energy and
  power_human also follow inputs set after a step (direct feedthrough of y_bar and tau_h).
default_step: 0.001
default_stop: 10.0
variables:
  - name: M
    type: Real
    causality: parameter
    min: 1.0e-9
    size: 4
    start: 0.5
    unit: kg
    description: device inertia per axis (diagonal of M, > 0)
  - name: B_M
    type: Real
    causality: parameter
    min: 0.0
    size: 4
    start: 2.0
    unit: N.s/m
    description: device damping per axis (diagonal of B_M, >= 0)
  - name: K_M
    type: Real
    causality: parameter
    min: 0.0
    size: 4
    start: 100.0
    unit: N/m
    description: stiffness of the spring towards the set-position y_bar (diagonal of K_M, >= 0)
  - name: K_lambda
    type: Real
    causality: parameter
    size: 4
    start: 1.0
    unit: ["1/s", "rad/(m.s)", "1/s", "1/s"]
    description: scaling from device position to pseudo-velocity command, eq (8) (axis 2 is the roll command)
  - name: x0
    type: Real
    causality: parameter
    size: 4
    start: 0.0
    unit: m
    description: initial device position
  - name: v0
    type: Real
    causality: parameter
    size: 4
    start: 0.0
    unit: m/s
    description: initial device velocity
  - name: tau_h
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: N
    description: force applied by the human operator (held over the step)
  - name: y_bar
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: m
    description: modulated set-position of the feedback spring, from PSPM (held over the step)
  - name: x_M
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: m
    description: device position at the end of the step
  - name: v_M
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: m/s
    description: device velocity at the end of the step
  - name: lambda
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: ["m/s", "rad/s", "m/s", "m/s"]
    description: pseudo-velocity command lambda = K_lambda x_M, eq (8)
  - name: tau
    type: Real
    causality: output
    depends_on: [y_bar, f_layer]
    size: 4
    unit: N
    description: feedback force tau = -B_M v_M - K_M (x_M - y_bar) + f_layer at the end of the step, eq (11) (refreshed when y_bar or f_layer is set)
  - name: kinetic_energy
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: kinetic energy 1/2 v_M . M v_M
  - name: spring_energy
    type: Real
    causality: output
    depends_on: [y_bar]
    unit: J
    description: energy of the feedback spring 1/2 (x_M - y_bar) . K_M (x_M - y_bar) with the current y_bar
  - name: work_human
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: cumulative work of the human force, integral of tau_h . v_M dt (exact for the held tau_h)
  - name: energy_dissipated
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: cumulative energy dissipated by the damping, integral of v_M . B_M v_M dt (exact, from the energy balance of each step)
  - name: power_human
    type: Real
    causality: output
    depends_on: [tau_h]
    unit: W
    description: power of the human force tau_h . v_M at the end of the step
  - name: f_layer
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: N
    description: additive force from a passivity layer that acts as a force (TDPA, wave variables), held over the step; 0 for PSPM
  - name: work_layer
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: cumulative work of f_layer on the device, sum of f_layer . (x_M(k+1) - x_M(k)) (exact for the held force)
