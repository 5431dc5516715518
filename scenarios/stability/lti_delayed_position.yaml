# Time-domain counterpart of the LTI passivity analysis (docs/stability.md, property 5):
# the device alone (no hand), driven by a force source tau_h = F sin(w t), with its spring
# anchored to its own position delayed by T (y = x_M(t - T), PSPM off). The port admittance
# Y(s) = s / (M s^2 + B s + K (1 - e^{-sT})) has Re Z(jw) = B + K sin(wT) / w, negative near
# wT = 4.493 once T > B / (0.2172 K). The campaign sweeps T and w = 4.493 / T and measures the
# mean power F . v in steady state (negative: the port gives energy back).
# Parameters of experiment1.yaml (M 0.3, B_M 5, K_M 200): threshold 0.1151 s.
name: lti_delayed_position
description: "Device alone with y = x_M delayed (PSPM off), sine force at the worst frequency: time-domain passivity vs delay"
duration: 15.0
seed: 1

units:
  master:
    fmu: MasterDevice
    step: 0.001
    parameters: {M: 0.3, B_M: 5.0, K_M: 200.0}
  echo:
    fmu: MasterDevice
    step: 0.001
    parameters: {M: 1.0e+12, B_M: 1.0, K_M: 200.0}
  pspm:
    fmu: PSPM
    step: 0.001
    parameters: {K_M: 200.0, B_M: 5.0, E_init: 0.0, enabled: false}

channels:
  uplink: {delay: 0.12}
  downlink: {delay: 0.0}

connections:
  - master.x_M -> pspm.x_M
  - pspm.y_bar -> master.y_bar
  - {from: master.x_M, to: echo.y_bar, channel: uplink}
  - {from: echo.tau, to: pspm.f, channel: downlink, counter: pspm.packet_count}

inputs:
  - to: master.tau_h
    signal: {type: sine, amplitude: [1.0, 0.0, 0.0, 0.0], frequency: 5.96}   # 4.493 / (2 pi T)

record:
  every: 0.001
  signals: [master.x_M, master.v_M, master.kinetic_energy, master.spring_energy, master.work_human,
            master.energy_dissipated, pspm.y_bar, pspm.reservoir_energy, pspm.energy_harvested]

plots: []
