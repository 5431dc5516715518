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
  On an axis with push_axes = 1 (default 0 everywhere: the behaviour above, bit for bit), a move
  of that ONE axis to a nonzero target is a push that ends on the cue, as an operator does by feel: x_d
  ramps to seg_target over seg_duration and stays there until the felt cue on that axis,
  K_cue y_bar, opposes the push by cue_threshold; the hand then holds x_d for push_hold s and
  backs off (push_release 0: ramps x_d to -push_back times the target and holds it for the time
  it pushed (pushing and holding) divided by push_back, so about as far back as it went, and at
  least until every felt cue is below cue_off, then ramps to 0) or lets go (push_release 1: let go for
  push_letgo s, grab, then backs off as in 0); after push_rest s at rest the push is over. A
  push that feels no cue for push_timeout s backs off anyway. The script's clock stops while a
  push runs: every later segment applies at seg_t0 plus the total duration of the pushes before
  it (so a phase ends on the cue, and the script's times count only the time outside pushes).
  With push_multi = 1 (default 0: the behaviour above, bit for bit) a move of all axes (seg_axis
  0) to a nonzero target is one push of several axes at once, if some push_axes is 1: every axis
  ramps to that target, except the one-axis moves with the same seg_t0 right after it, which join
  the push with their own target (0 leaves that axis out); it holds when the felt cue opposes the
  target of any push axis by cue_threshold (every axis of the push holds), then backs off each
  axis of the push to -push_back times its own target, as a one-axis push does.
  While a push pushes or holds, the impedance on the axes it does not command (target 0) is
  multiplied by off_axis_scale (default 1: unchanged, bit for bit): below 1 the hand keeps
  commanding its push and yields to the cues on the other axes.
default_step: 0.001
default_stop: 10.0
variables:
  - name: K_h
    type: Real
    causality: parameter
    min: 0.0
    size: 4
    start: 200.0
    unit: N/m
    description: hand stiffness per axis (>= 0)
  - name: B_h
    type: Real
    causality: parameter
    min: 0.0
    size: 4
    start: 5.0
    unit: N.s/m
    description: hand damping per axis (>= 0)
  - name: letgo_scale
    type: Real
    causality: parameter
    min: 0.0
    max: 1.0
    start: 0.01
    unit: "1"
    description: stiffness and damping multiplier s while let go (in [0, 1])
  - name: off_axis_scale
    type: Real
    causality: parameter
    min: 0.0
    max: 1.0
    start: 1.0
    unit: "1"
    description: "stiffness and damping multiplier on the axes a push does not command, while it pushes or holds (in [0, 1]; 1: as stiff as on the push axes, the behaviour before it, bit for bit; < 1: a hand that keeps commanding the push axis and yields to the cues on the others)"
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
  - name: push_axes
    type: Integer
    causality: parameter
    min: 0
    max: 1
    size: 4
    start: 0
    description: "1: a move of this axis alone to a nonzero target is a push that ends on the felt cue (see the unit description); 0: scripted moves only"
  - name: K_cue
    type: Real
    causality: parameter
    size: 4
    start: 200.0
    unit: N/m
    description: stiffness turning the rendered set-position into the felt cue force K_cue y_bar (set it to the device's K_M; > 0)
  - name: cue_threshold
    type: Real
    causality: parameter
    start: 5.0
    unit: N
    description: felt cue opposing a push at which the hand stops pushing (> 0)
  - name: cue_off
    type: Real
    causality: parameter
    start: 0.01
    unit: N
    description: "backing off ends when every felt cue is below this (>= 0, < cue_threshold)"
  - name: push_hold
    type: Real
    causality: parameter
    min: 0.0
    start: 1.0
    unit: s
    description: time the hand holds x_d after the cue threshold is reached (>= 0)
  - name: push_back
    type: Real
    causality: parameter
    start: 0.5
    unit: "1"
    description: backing off ramps x_d to -push_back times the push target, for the pushing time over push_back (in (0, 1])
  - name: push_multi
    type: Integer
    causality: parameter
    min: 0
    max: 1
    start: 0
    description: "1: a move of all axes to a nonzero target is a push of several axes at once (one-axis moves at the same time join it; see the unit description); 0: pushes are one-axis"
  - name: push_release
    type: Integer
    causality: parameter
    min: 0
    max: 1
    start: 0
    description: what the hand does after the hold (0 = back off, 1 = let go for push_letgo s, grab, then back off)
  - name: push_letgo
    type: Real
    causality: parameter
    min: 0.0
    start: 8.0
    unit: s
    description: duration of the let-go of push_release 1 (>= 0)
  - name: push_rest
    type: Real
    causality: parameter
    min: 0.0
    start: 4.0
    unit: s
    description: rest at x_d = 0 after backing off before the push is over (>= 0)
  - name: push_timeout
    type: Real
    causality: parameter
    start: 60.0
    unit: s
    description: a push, or its backing off, that sees no cue change for this long moves on (> 0)
  - name: y_bar
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: m
    description: set-position rendered by the device's spring (from PSPM); the hand feels K_cue y_bar as the cue (used by pushes only)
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
    depends_on: [x_M, v_M]
    size: 4
    unit: N
    description: force of the hand on the device, s (K_h (x_d - x_M) - B_h v_M)
  - name: x_d
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: m
    description: intended device position
  - name: stiffness_scale
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: "1"
    description: impedance multiplier s (1 = holding, letgo_scale = let go)
  - name: power
    type: Real
    causality: output
    depends_on: [x_M, v_M]
    unit: W
    description: power of the hand on the device tau_h . v_M
  - name: push_stage
    type: Integer
    causality: output
    depends_on: []
    description: "stage of the current push (0 none, 1 pushing, 2 holding, 3 let go, 4 backing off, 5 returning to 0, 6 resting)"
  - name: push_index
    type: Integer
    causality: output
    depends_on: []
    description: number of pushes started so far (the current push while push_stage > 0)
  - name: push_axis
    type: Integer
    causality: output
    depends_on: []
    description: axis of the current or last push (0 before the first)
