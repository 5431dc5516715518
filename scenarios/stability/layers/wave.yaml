# Variant of haptic_loop.yaml: the wave-variable channel (docs/design.md §3.11) in place of PSPM. The layer
# (WaveVariables, a force layer: y_bar held at x0) sends the wave u over a new uplink to the robot side's
# WaveRemote, whose `cue` input is the scripted cue, applied locally; the returning wave v_s comes back over
# the base's downlink (150 ms ± 20 ms, bursty loss) at the same 500 Hz as the base's cue, as the downlink's
# first link (downlink#0): its delay and loss draws are the other variants'. The uplink: 150 ms, constant and
# lossless, so that the loss and the jitter are the base's alone. At rest the device feels the cue, as with
# the other layers (the channel carries F_s - cue, F_s = 0: no remote environment). The position-loop base
# needs a file of its own (wave_position.yaml): its wiring (the echo) and its remote's rate differ.
units:
  layer: !replace
    fmu: WaveVariables
    step: 0.001
    parameters: {b: 2.0, K_M: 50.0, B_M: 2.0, E_init: 0.0, E_min: 0.0, enabled: true}
  remote:
    fmu: WaveRemote
    step: 0.002
    parameters: {b: 2.0}

channels:
  uplink: {delay: 0.150}

connections:
  - master.x_M -> layer.x_M
  - master.v_M -> layer.v_M
  - master.x_M -> operator.x_M
  - master.v_M -> operator.v_M
  - operator.tau_h -> master.tau_h
  - layer.y_bar -> master.y_bar
  - layer.force -> master.f_layer
  - {from: remote.v_s, to: layer.f, channel: downlink, counter: layer.packet_count}
  - {from: layer.u, to: remote.u, channel: uplink, counter: remote.packet_count}

inputs:
  - to: remote.cue
    rate: 0.002
    signal:
      type: sum
      terms:
        - {type: steps, times: [1.0, 6.0, 12.0, 14.0], values: [[1.5, 0, 0, 0], [0, 0, -2.0, 0], [2.0, -1.0, 1.0, 1.5], [-1.0, 1.0, -1.5, 0]]}
        - {type: sine, amplitude: [1.0, 0.8, 1.0, 0.8], frequency: 8.0, start: 10.0}

record:
  every: 0.001
  signals: [master.x_M, master.v_M, master.tau, master.kinetic_energy, master.spring_energy, master.work_human,
            master.work_layer, master.energy_dissipated, layer.f, layer.y_bar, layer.force, layer.stored_energy,
            layer.cue_rendered, layer.u, layer.v_used, layer.scale, layer.energy_harvested, layer.wave_energy,
            remote.cue, remote.u, remote.v_s, remote.xdot_s, remote.energy_delivered, remote.wave_energy,
            operator.tau_h, operator.x_d]

summary:   # the cue as the remote applied it: the wave's rendering lags it by the downlink's delay
  transparency: !replace {cue: remote.cue, cue_rendered: layer.cue_rendered}
