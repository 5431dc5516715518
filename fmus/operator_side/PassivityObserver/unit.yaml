name: PassivityObserver
kind: python
description: >-
  Time-domain passivity observer (Hannaford & Ryu 2002) of a 4-DOF port: the energy
  E_obs(n) = dT * sum_{k<=n} f(k).v(k) that flowed into the port, and whether the port
  has stayed passive (E_obs >= -tolerance).
default_step: 0.001
default_stop: 10.0
variables:
  - name: force
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: N
    description: force f(k) at the port (power-conjugate to velocity)
  - name: velocity
    type: Real
    causality: input
    size: 4
    start: 0.0
    unit: m/s
    description: velocity v(k) at the port
  - name: tolerance
    type: Real
    causality: parameter
    start: 1.0e-9
    unit: J
    description: the port counts as passive while E_obs >= -tolerance (>= 0)
  - name: power
    type: Real
    causality: output
    unit: W
    description: power f(n).v(n) flowing into the port at the last sample
  - name: energy_observed
    type: Real
    causality: output
    unit: J
    description: observed energy E_obs(n) = dT * sum_{k<=n} f(k).v(k)
  - name: passive
    type: Boolean
    causality: output
    description: E_obs(n) >= -tolerance
  - name: min_energy
    type: Real
    causality: output
    unit: J
    description: running minimum of E_obs over k <= n, starting from E_obs(-1) = 0 (<= 0)
