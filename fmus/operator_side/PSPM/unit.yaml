name: PSPM
kind: native
implements: [passivity_layer]
description: >-
  Passive set-position modulation (Lee and Huang, IEEE T-RO 26(2), 2010) of the master's
  feedback spring, eq (11) of Abi-Farraj et al. (IROS 2016). The received cue f gives the
  target y = K_M^-1 f; PSPM outputs the set-position y_bar actually rendered, keeping the
  master passive: an energy reservoir E harvests the damping loss of the master and pays
  for every change of the spring energy 1/2 |y_bar - x_M|^2_K caused by moving y_bar.
  Each step (x_k = x_M, the device position at the end of the master's step): (a) harvest
  D_k = sum_i B_i (x_k,i - x_k-1,i)^2 / h, a guaranteed lower bound of the true loss
  (Cauchy-Schwarz: (integral of v)^2 <= h integral of v^2), which is why the device
  velocity is not needed as an input; (b) the target y is the newest received
  set-position, held when no new packet arrives (a change of packet_count means a new
  packet); (c) with the budget b = E_k-1 + D_k - E_min + 1/2 |y_bar_k-1 - x_k|^2_K,
  y_bar_k is the K-norm projection of y onto the ball 1/2 |y_bar - x_k|^2_K <= b, i.e.
  y_bar_k = x_k + alpha (y - x_k) with alpha = min(1, sqrt(2 b) / |y - x_k|_K); (d)
  E_k = E_k-1 + D_k - [1/2 |y_bar_k - x_k|^2_K - 1/2 |y_bar_k-1 - x_k|^2_K], capped at
  E_max. An attenuated update keeps trying toward the held target on later steps, so
  y_bar approaches y as energy is harvested. Guarantee: the human's work on the master is
  bounded below by -(initial kinetic + spring energy + E_init) whatever the delay, loss,
  reordering or update rate. With enabled = false, y_bar = y (pass-through) and the
  would-be reservoir is still computed (it may then go negative, showing the deficit).
default_step: 0.001
default_stop: 10.0
variables:
  - name: K_M
    type: Real
    causality: parameter
    min: 1.0e-9
    size: 4
    start: 100.0
    unit: N/m
    description: stiffness of the master's feedback spring (diagonal of K_M, > 0; must equal the MasterDevice's)
  - name: B_M
    type: Real
    causality: parameter
    min: 0.0
    size: 4
    start: 2.0
    unit: N.s/m
    description: damping of the master (diagonal of B_M, >= 0; at most the MasterDevice's), whose loss is harvested
  - name: E_init
    type: Real
    causality: parameter
    start: 0.0
    unit: J
    description: initial reservoir energy (E_min <= E_init <= E_max)
  - name: E_min
    type: Real
    causality: parameter
    min: 0.0
    start: 0.0
    unit: J
    description: lower bound of the reservoir energy kept by the modulation (>= 0)
  - name: E_max
    type: Real
    causality: parameter
    start: 1.0e+9
    unit: J
    description: reservoir cap; harvested energy above it is discarded
  - name: enabled
    type: Boolean
    causality: parameter
    start: true
    description: true to modulate; false for pass-through y_bar = y (reservoir still computed)
  - name: x0
    type: Real
    causality: parameter
    size: 4
    start: 0.0
    unit: m
    description: initial device position (start of harvesting; initial y_bar and y)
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
    description: device position at the end of the master's step (where the new y_bar takes effect)
  - name: y_bar
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: m
    description: modulated set-position for the master's spring (x0 initially)
  - name: y
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: m
    description: target set-position y = f / K_M of the newest packet (x0 before the first packet)
  - name: reservoir_energy
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: energy E in the reservoir after the step
  - name: energy_harvested
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: cumulative harvested damping loss (sum of D_k)
  - name: scale
    type: Real
    causality: output
    depends_on: []
    unit: "1"
    description: alpha in [0, 1] of the last update (1 = not attenuated)
  - name: packets_received
    type: Integer
    causality: output
    depends_on: []
    description: number of steps in which a new packet (a change of packet_count) was taken
  # the passivity-layer contract (fmus/contracts.py, docs/design.md §3.9)
  - name: v_M
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: m/s
    description: device velocity (the contract's; PSPM harvests from positions and does not read it)
  - name: force
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: N
    description: additive force on the device; PSPM acts through y_bar only, so 0
  - name: stored_energy
    type: Real
    causality: output
    depends_on: []
    unit: J
    description: the contract's E_L, PSPM's reservoir energy E (= reservoir_energy)
  - name: cue_rendered
    type: Real
    causality: output
    depends_on: []
    size: 4
    unit: N
    description: the cue the device renders, K_M y_bar
