name: WaveRemote
kind: native
description: >-
  The robot side of a wave-variable channel (Niemeyer and Slotine 1991, 2004; docs/design.md §3.11),
  the partner of the WaveVariables layer. From the received wave u (held between packets) and the
  remote's force F_s (the force the remote opposes to the channel: an environment's reaction) less the
  cue (the force the remote side wants the device to feel: a scripted cue, an echo's tau), with u = (b xdot_s + F_s)/sqrt(2b), v = (b xdot_s - F_s)/sqrt(2b): the
  velocity command xdot_s = (sqrt(2b) u - F_s) / b and the returning wave v_s = u - sqrt(2/b) F_s.
  Impedance-matched: a remote damper F_s = b xdot_s reflects no wave (v_s = 0). Its books: the energy
  the channel delivered to the remote, sum of h xdot_s F_s = sum of h (u^2/2 - v_s^2/2) (the two agree
  at every sample). Both outputs feed through from both inputs.
default_step: 0.002
default_stop: 10.0
variables:
  - name: b
    type: Real
    causality: parameter
    min: 1.0e-9
    size: 4
    start: 2.0
    unit: N.s/m
    description: wave impedance per axis (> 0), the WaveVariables layer's
  - name: u
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: "1"
    description: the wave from the operator side of the newest uplink packet, in sqrt(W)
  - name: packet_count
    type: Integer
    causality: input
    start: 0
    description: count of accepted uplink packets; a change means u is new
  - name: F_s
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: N
    description: the force the remote opposes to the channel (at rest the device feels -F_s)
  - name: v_s
    type: Real
    causality: output
    depends_on: [u, F_s, cue]
    size: 4
    unit: "1"
    description: the returning wave u - sqrt(2/b) F_s, in sqrt(W)
  - name: xdot_s
    type: Real
    causality: output
    depends_on: [u, F_s, cue]
    size: 4
    unit: m/s
    description: the velocity command decoded, (sqrt(2b) u - F_s) / b
  - name: power
    type: Real
    causality: output
    depends_on: [u, F_s, cue]
    unit: W
    description: power the channel delivers to the remote, xdot_s . F (F = F_s - cue, plus b xdot_s with match_impedance)
  - name: energy_delivered
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: cumulative energy the channel delivered to the remote, sum of h xdot_s . F_s over the steps
  - name: wave_energy
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: the same from the waves, sum of h (u^2/2 - v_s^2/2) (equal to energy_delivered)
  - name: packets_received
    type: Integer
    causality: output
    depends_on: []
    description: number of steps in which a new uplink packet (a change of packet_count) was taken
  - name: cue
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: N
    description: the force the remote side wants the device to feel (the cue PSPM and TDPA receive as f); the channel carries F_s - cue, so at rest the device feels +cue
  - name: match_impedance
    type: Boolean
    causality: parameter
    start: true
    description: terminate the remote by a damper of the wave impedance (F = F_s - cue + b xdot_s), so that an incoming wave is absorbed, not reflected back and forth (the returning wave is then v_s = (cue - F_s) / sqrt(2b) for F_s = 0); false - the bare transformation
