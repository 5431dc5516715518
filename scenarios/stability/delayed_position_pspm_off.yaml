# The counter-example of docs/stability.md (property 2): the haptic side with a cue that is the
# device's own position sent across a delayed link and back, f = K_M x_M(t - T), i.e. the
# set-position y = f / K_M = x_M(t - T): position-position coupling over a round trip T.
# The spring to a delayed copy of the device's own position is passive only for
# T < B_M / (0.2172 K_M) = 0.184 s (docs/stability.md, property 5). Here T = 0.3 s, PSPM off:
# after a small push the hand rests lightly on the device (let go) and the device oscillation
# grows exponentially, pushing energy into the hand (the passivity bound fails by joules).
# delayed_position_pspm_on.yaml is the same loop with PSPM on.
# 'echo' is a MasterDevice used as a gain block: immobile (M = 1e12 kg), its spring force
# tau = K (y_bar - x) = K_M x_M(t - T) is the cue.
name: delayed_position_pspm_off
description: "Counter-example: set-point y = x_M delayed by 0.3 s (position-position over a delay), PSPM off"
duration: 10.0
seed: 3

units:                      # echo before PSPM: its cue reaches PSPM in the same tick
  master:
    fmu: MasterDevice
    step: 0.001
    parameters: {M: 0.3, B_M: 2.0, K_M: 50.0, K_lambda: [1.0, 5.0, 1.0, 1.0]}
  echo:
    fmu: MasterDevice
    step: 0.001
    parameters: {M: 1.0e+12, B_M: 1.0, K_M: 50.0}
  pspm:
    fmu: PSPM
    step: 0.001
    parameters: {K_M: 50.0, B_M: 2.0, E_init: 0.0, E_min: 0.0, enabled: false}
  operator:
    fmu: Operator
    step: 0.001
    parameters: {K_h: 200.0, B_h: 5.0, letgo_scale: 0.05}
    script:
      - {t: 0.2, axis: 1, move: 0.03, duration: 0.3}   # a small push on axis 1 ...
      - {t: 1.0, axis: all, letgo: true}               # ... then the hand rests lightly on the device

channels:
  uplink: {delay: 0.3}      # the round trip, all on the way out
  downlink: {delay: 0.0}    # a link only so that PSPM sees each packet arrive (counter)

connections:
  - master.x_M -> pspm.x_M
  - master.x_M -> operator.x_M
  - master.v_M -> operator.v_M
  - operator.tau_h -> master.tau_h
  - pspm.y_bar -> master.y_bar
  - {from: master.x_M, to: echo.y_bar, channel: uplink}
  - {from: echo.tau, to: pspm.f, channel: downlink, counter: pspm.packet_count}

record:
  every: 0.001
  signals: [master.x_M, master.v_M, master.kinetic_energy, master.spring_energy, master.work_human,
            master.energy_dissipated, pspm.y, pspm.y_bar, pspm.reservoir_energy, pspm.energy_harvested,
            pspm.scale, operator.tau_h, echo.x_M]

plots:
  - {title: Device position x_M and set-point y, signals: [master.x_M, pspm.y], file: x_M.png}
  - {title: Passivity at the operator port, kind: passivity, file: passivity.png,
     signals: [master.work_human, master.kinetic_energy, master.spring_energy, pspm.reservoir_energy]}

summary:
  passivity: [master.work_human, master.kinetic_energy, master.spring_energy, pspm.reservoir_energy]
