name: TDPA
kind: native
implements: [passivity_layer]
description: >-
  Time-domain passivity approach (Hannaford and Ryu, IEEE T-RA 18(1), 2002; Ryu, Kim and
  Hannaford, ICRA 2004) at the device port, one-port and impedance-type: the layer renders the
  received cue f as an additive force on the device, watched by a passivity observer (PO) and
  limited by a passivity controller (PC, a variable damper). It reads only local signals (x_M,
  v_M and the force it applied), so nothing in it depends on the delay, jitter, loss or order
  of the packets. Each step (x_k = x_M after the device's step, F_k-1 the force held over that
  step): (a) PO: E_k = min(E_max, E_k-1 + sum_i [B_i dx_i^2 / h - F_k-1,i dx_i]), dx = x_k -
  x_k-1: the exact work the force did on the device (MasterDevice.work_layer) taken out, a
  lower bound of the device's damping loss (Cauchy-Schwarz, as PSPM) put in; (b) the cue f is
  the newest packet's, held when no new packet arrives; (c) PC: over the next step, whatever
  the hand does, E changes by -F dx + B dx^2 / h >= -h F^2 / (4 B) per axis, so the force is
  kept in the one-step-safe set sum_i h F_i^2 / (4 B_i) <= E_k - E_min: F = f when f is in it
  (the PC is inactive); otherwise F = f - alpha v_M with the least damping alpha >= 0 that
  brings it in; when no damping can (the device still, or f not pushing along v_M) the
  least-norm damped force is scaled down onto the set (force_scale < 1). Guarantee: E_k >=
  E_min at every step and d(KE + S + E) <= dW_h, so the human's work is bounded below by
  -(initial kinetic + spring energy + E_init) whatever the network does. With enabled =
  false the PC is off (F = f) and the observer still runs (it may go negative). The spring
  set-position y_bar is held at x0. The layer's step must be the device's (or a multiple).
default_step: 0.001
default_stop: 10.0
variables:
  - name: K_M
    type: Real
    causality: parameter
    min: 0.0
    size: 4
    start: 100.0
    unit: N/m
    description: stiffness of the device's spring (>= 0; must equal the MasterDevice's; the contract's)
  - name: B_M
    type: Real
    causality: parameter
    min: 1.0e-9
    size: 4
    start: 2.0
    unit: N.s/m
    description: >-
      device damping the layer counts on (> 0; at most the MasterDevice's): its loss is harvested and it bounds
      the next step's work of the force
  - name: E_init
    type: Real
    causality: parameter
    start: 0.0
    unit: J
    description: initial observed energy (E_min <= E_init <= E_max)
  - name: E_min
    type: Real
    causality: parameter
    min: 0.0
    start: 0.0
    unit: J
    description: lower bound of the observed energy kept by the controller (>= 0)
  - name: E_max
    type: Real
    causality: parameter
    start: 1.0e+9
    unit: J
    description: cap of the observed energy; harvested energy above it is discarded
  - name: enabled
    type: Boolean
    causality: parameter
    start: true
    description: true to control; false for the PC off (force = f, the observer still computed)
  - name: x0
    type: Real
    causality: parameter
    size: 4
    start: 0.0
    unit: m
    description: initial device position (start of the observer; y_bar, held)
  - name: f
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: N
    description: received force cue of the newest packet (read when packet_count changes)
  - name: packet_count
    type: Integer
    causality: input
    start: 0
    description: count of accepted packets, incremented by the network receiver; a change means f is new
  - name: x_M
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: m
    description: device position at the end of the device's step
  - name: v_M
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: m/s
    description: device velocity at the end of the device's step (the damper's)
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
    description: additive force on the device, f - alpha v_M (scaled by force_scale), held over its next step
  - name: stored_energy
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: the observed energy E (the contract's E_L) after the step
  - name: cue_rendered
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: N
    description: the cue the device renders, K_M (y_bar - x0) + force (y_bar is held at x0, so the force)
  - name: cue
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: N
    description: the held cue f of the newest packet (0 before the first packet)
  - name: alpha
    type: Real
    causality: output
    depends_on: []
    unit: N.s/m
    description: damping of the passivity controller in the last step (0 = inactive)
  - name: force_scale
    type: Real
    causality: output
    depends_on: []
    unit: "1"
    description: scaling in [0, 1] of the damped force when damping alone cannot keep it safe (1 = none)
  - name: energy_harvested
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: cumulative harvested damping loss, sum of B dx^2 / h
  - name: work_layer
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: cumulative work of the force on the device as observed, sum of F_k-1 dx (= MasterDevice.work_layer)
  - name: energy_pc
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: cumulative work the controller withheld from the device, sum of (f - F_k-1) dx (its dissipation)
  - name: packets_received
    type: Integer
    causality: output
    depends_on: []
    description: number of steps in which a new packet (a change of packet_count) was taken
