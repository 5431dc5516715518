name: Operator
kind: native
description: >-
  Scripted human hand: an impedance per axis pulling the device towards an intended
  position, tau_h = s (K_h (x_d(t) - x_M) - B_h v_M), with s = 1 when holding and
  s = letgo_scale when let go. The outputs are computed at the END of the step (time
  t + h) from the inputs set before fmi2DoStep, which are the device state at t + h when
  the Operator is stepped after the MasterDevice; tau_h and power also follow x_M and v_M
  set after a step (direct feedthrough), with x_d and s held. The script is a list of up to 64
  segments sorted by seg_t0, applied once each at the first step whose end time is >=
  seg_t0: kind 0 = move (ramp x_d from its value at seg_t0 to seg_target over
  seg_duration; 0 = step), kind 1 = let go (s = letgo_scale, x_d frozen at its value at
  seg_t0), kind 2 = grab (x_d = the device position at that step, s = 1, any ramp
  cancelled). seg_axis 0 applies to all axes, 1..4 to one axis. A move does not change s.
  Segments with t0 <= start time apply at initialization.
default_step: 0.001
default_stop: 10.0
variables:
  - name: K_h
    type: Real
    causality: parameter
    size: 4
    start: 200.0
    unit: N/m
    description: hand stiffness per axis (>= 0)
  - name: B_h
    type: Real
    causality: parameter
    size: 4
    start: 5.0
    unit: N.s/m
    description: hand damping per axis (>= 0)
  - name: letgo_scale
    type: Real
    causality: parameter
    start: 0.01
    unit: "1"
    description: stiffness and damping multiplier s while let go (in [0, 1])
  - name: x_d0
    type: Real
    causality: parameter
    size: 4
    start: 0.0
    unit: m
    description: initial intended device position
  - name: seg_count
    type: Integer
    causality: parameter
    start: 0
    description: number of script segments used (0..64)
  - name: seg_t0
    type: Real
    causality: parameter
    size: 64
    start: 0.0
    unit: s
    description: segment start time (segments sorted by seg_t0)
  - name: seg_duration
    type: Real
    causality: parameter
    size: 64
    start: 0.0
    unit: s
    description: ramp duration of a move segment (0 = step; >= 0)
  - name: seg_axis
    type: Integer
    causality: parameter
    size: 64
    start: 0
    description: axis of the segment (0 = all axes, 1..4 = that axis)
  - name: seg_kind
    type: Integer
    causality: parameter
    size: 64
    start: 0
    description: segment kind (0 = move, 1 = let go, 2 = grab)
  - name: seg_target
    type: Real
    causality: parameter
    size: 64
    start: 0.0
    unit: m
    description: intended position at the end of a move segment
  - name: x_M
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: m
    description: device position (at the end of the step)
  - name: v_M
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: m/s
    description: device velocity (at the end of the step)
  - name: tau_h
    type: Real
    causality: output
    size: 4
    unit: N
    description: force of the hand on the device, s (K_h (x_d - x_M) - B_h v_M)
  - name: x_d
    type: Real
    causality: output
    size: 4
    unit: m
    description: intended device position
  - name: stiffness_scale
    type: Real
    causality: output
    size: 4
    unit: "1"
    description: impedance multiplier s (1 = holding, letgo_scale = let go)
  - name: power
    type: Real
    causality: output
    unit: W
    description: power of the hand on the device tau_h . v_M
