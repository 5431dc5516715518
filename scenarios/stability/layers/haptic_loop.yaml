# The scripted-cue haptic loop of ../../haptic_loop.yaml with its passivity layer in a unit named
# `layer` (PSPM here), wired by the passivity-layer contract (docs/design.md §3.9): the layer reads the
# cue f, its counter and the device's x_M, v_M, and drives the device by y_bar and by the additive force.
# The variant files beside this one (pspm, tdpa, wave, none) swap the layer; the comparison sweep is
# ../../sweeps/layers.yaml. Cue over the downlink: 150 ms ± 20 ms, Gilbert–Elliott loss of 20 % on average.
name: layers_haptic_loop
description: "Operator + MasterDevice + a passivity layer (PSPM) with a scripted cue over a delayed, lossy downlink"
duration: 20.0
seed: 42

units:
  master:
    fmu: MasterDevice
    step: 0.001
    parameters: {M: 0.3, B_M: 2.0, K_M: 50.0, K_lambda: [1.0, 5.0, 1.0, 1.0]}
  layer:
    fmu: PSPM
    step: 0.001
    parameters: {K_M: 50.0, B_M: 2.0, E_init: 0.0, E_min: 0.0, enabled: true}
  operator:
    fmu: Operator
    step: 0.001
    parameters: {K_h: 200.0, B_h: 5.0, letgo_scale: 0.01}
    script:
      - {t: 0.5,  axis: 1, move: 0.05, duration: 1.0}
      - {t: 2.0,  axis: 1, move: 0.0,  duration: 0.5}
      - {t: 3.0,  axis: 2, move: -0.04, duration: 0.8}
      - {t: 4.5,  axis: 2, move: 0.0,  duration: 0.5}
      - {t: 5.5,  axis: 3, move: 0.06, duration: 1.0}
      - {t: 7.0,  axis: 3, move: 0.0,  duration: 0.5}
      - {t: 8.0,  axis: 4, move: 0.05}
      - {t: 9.5,  axis: 4, move: 0.0,  duration: 0.5}
      - {t: 11.0, axis: all, letgo: true}
      - {t: 16.0, axis: all, grab: true}

channels:
  downlink:
    delay: 0.150
    jitter: 0.020
    order: fifo
    loss: {model: gilbert_elliott, p_good_to_bad: 0.05, p_bad_to_good: 0.2, loss_good: 0.0, loss_bad: 1.0}

connections:
  - master.x_M -> layer.x_M
  - master.v_M -> layer.v_M
  - master.x_M -> operator.x_M
  - master.v_M -> operator.v_M
  - operator.tau_h -> master.tau_h
  - layer.y_bar -> master.y_bar
  - layer.force -> master.f_layer

inputs:
  - to: layer.f
    rate: 0.002
    channel: downlink
    counter: layer.packet_count
    signal:
      type: sum
      terms:
        - {type: steps, times: [1.0, 6.0, 12.0, 14.0], values: [[1.5, 0, 0, 0], [0, 0, -2.0, 0], [2.0, -1.0, 1.0, 1.5], [-1.0, 1.0, -1.5, 0]]}
        - {type: sine, amplitude: [1.0, 0.8, 1.0, 0.8], frequency: 8.0, start: 10.0}

record:
  every: 0.001
  signals: [master.x_M, master.v_M, master.tau, master.kinetic_energy, master.spring_energy, master.work_human,
            master.work_layer, master.energy_dissipated, layer.f, layer.y_bar, layer.force, layer.stored_energy,
            layer.cue_rendered, operator.tau_h, operator.x_d]

plots:
  - {title: Device position x_M, signals: [master.x_M, operator.x_d], file: x_M.png}
  - {title: Cue received f vs cue rendered, signals: [layer.f, layer.cue_rendered], file: cue.png}
  - {title: Passivity at the operator port, kind: passivity, file: passivity.png,
     signals: [master.work_human, master.kinetic_energy, master.spring_energy, layer.stored_energy]}

summary:
  passivity: [master.work_human, master.kinetic_energy, master.spring_energy, layer.stored_energy]
  transparency: {cue: layer.f, cue_rendered: layer.cue_rendered}   # the cue as the layer received it
