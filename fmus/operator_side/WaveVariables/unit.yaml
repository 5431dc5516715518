name: WaveVariables
kind: native
implements: [passivity_layer]
description: >-
  The master side of a wave-variable channel (Niemeyer and Slotine 1991, 2004) as a passivity layer
  (docs/design.md §3.11). Waves u = (b xdot + F)/sqrt(2b), v = (b xdot - F)/sqrt(2b), b > 0 the wave
  impedance, F the force the device pushes into the channel: the power into the channel is
  xdot F = u^2/2 - v^2/2. Each step, from the received wave v (input f, held between packets) and the
  device velocity v_M: the channel's force on the device is force = sqrt(2b) v - b v_M (F = -force)
  and the wave sent is u = sqrt(2b) v_M - v. The books E_L = E_init + the net work the device did on
  the layer (-force(n-1).(x_M(n) - x_M(n-1)), exact for the held force: -MasterDevice.work_layer) +
  the harvested lower bound of the device's damping loss sum_i B_i dx_i^2 / h (PSPM's harvest). The
  energy check (enabled) reconstructs the wave the layer uses as v_used = w0 + alpha (v - w0), with
  w0 = sqrt(b/2) v_M the wave at which the channel exerts no force, and alpha in [0, 1] the largest
  for which even the worst next device step keeps E_L >= E_min: a held force f costs at most
  sum_i f_i^2 h / (4 B_i) of E_L over a step (the minimum over dx of -f dx + B dx^2 / h), so alpha^2
  times that cost must fit in E_L - E_min. Lost, late, reordered or held waves and a time-varying
  delay then cannot make the operator port active, whatever the remote does (an energy-bounded
  reconstruction at the receiver, after Hirche and Buss). With enabled = false, alpha = 1: the
  plain wave transformation, passive for a constant delay only; E_L is still booked (it may go
  negative, showing the deficit).
default_step: 0.001
default_stop: 10.0
variables:
  - name: b
    type: Real
    causality: parameter
    min: 1.0e-9
    size: 4
    start: 2.0
    unit: N.s/m
    description: wave impedance per axis (> 0); the WaveRemote's b must be the same
  - name: K_M
    type: Real
    causality: parameter
    min: 0.0
    size: 4
    start: 50.0
    unit: N/m
    description: the device's spring stiffness (the contract's; the wave layer holds y_bar at x0 and does not use it)
  - name: B_M
    type: Real
    causality: parameter
    min: 0.0
    size: 4
    start: 2.0
    unit: N.s/m
    description: device damping the layer may count on (>= 0, at most the MasterDevice's), harvested into E_L; an axis with 0 gets no force under the check
  - name: x0
    type: Real
    causality: parameter
    size: 4
    start: 0.0
    unit: m
    description: initial device position (the held y_bar, the start of the books)
  - name: E_init
    type: Real
    causality: parameter
    start: 0.0
    unit: J
    description: initial energy E_L of the layer (>= E_min)
  - name: E_min
    type: Real
    causality: parameter
    min: 0.0
    start: 0.0
    unit: J
    description: floor the energy check keeps E_L above (>= 0)
  - name: enabled
    type: Boolean
    causality: parameter
    start: true
    description: true for the energy check; false for the plain wave transformation (the counterfactual)
  - name: f
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: "1"
    description: the returning wave v_m of the newest packet from the downlink, in sqrt(W) (no FMI unit has half exponents)
  - name: packet_count
    type: Integer
    causality: input
    start: 0
    description: count of accepted downlink packets; a change means f is new
  - name: x_M
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: m
    description: device position at the end of its step (books the work of the held force)
  - name: v_M
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: m/s
    description: device velocity at the end of its step (the wave transformation's xdot)
  - name: y_bar
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: m
    description: set-position of the device's spring, held at x0 (a force layer)
  - name: force
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: N
    description: the channel's force on the device, sqrt(2b) v_used - b v_M (MasterDevice.f_layer), held over its next step
  - name: stored_energy
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: the contract's E_L, E_init - work of the force on the device + harvested damping loss
  - name: cue_rendered
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: N
    description: the cue the device renders, K_M (y_bar - x0) + force (y_bar is held at x0, so the force)
  - name: u
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: "1"
    description: the wave sent to the robot side over the uplink, sqrt(2b) v_M - v_used, in sqrt(W)
  - name: v_used
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: "1"
    description: the reconstructed returning wave the layer used, w0 + scale (f - w0), w0 = sqrt(b/2) v_M, in sqrt(W)
  - name: scale
    type: Real
    causality: output
    depends_on: []
    unit: "1"
    description: alpha in [0, 1] of the last step (1 = the received wave used as it is)
  - name: energy_harvested
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: cumulative harvested damping loss sum_i B_i dx_i^2 / h (in E_L)
  - name: wave_energy
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: cumulative wave energy into the channel at this port, sum of h (u^2/2 - v_used^2/2)
  - name: packets_received
    type: Integer
    causality: output
    depends_on: []
    description: number of steps in which a new packet (a change of packet_count) was taken
