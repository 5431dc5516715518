# Variant of position_loop.yaml: the wave-variable channel (docs/design.md §3.11) in place of PSPM. The echo's
# cue K_M x_M(t - T) is the `cue` of the robot side's WaveRemote (applied locally); the returning wave v_s
# comes back over the base's lossy downlink at 1 kHz, as its first link (downlink#0: the other variants'
# draws), and the layer's wave u goes out over the base's 0.3 s uplink beside the position the echo needs
# (that one first, uplink#0, as in the base). At rest the device feels the cue, as with the other layers: the
# pull toward x_M(t - T) of the base. A file apart from wave.yaml: the wiring (the echo) differs, and the
# remote runs at the echo's 1 kHz here (the downlink's rate in this base) against 500 Hz there.
units:
  layer: !replace
    fmu: WaveVariables
    step: 0.001
    parameters: {b: 2.0, K_M: 50.0, B_M: 2.0, E_init: 0.0, E_min: 0.0, enabled: true}
  remote:
    fmu: WaveRemote
    step: 0.001
    parameters: {b: 2.0}

connections:
  - master.x_M -> layer.x_M
  - master.v_M -> layer.v_M
  - master.x_M -> operator.x_M
  - master.v_M -> operator.v_M
  - operator.tau_h -> master.tau_h
  - layer.y_bar -> master.y_bar
  - layer.force -> master.f_layer
  - {from: master.x_M, to: echo.y_bar, channel: uplink}
  - {from: layer.u, to: remote.u, channel: uplink, counter: remote.packet_count}
  - echo.tau -> remote.cue
  - {from: remote.v_s, to: layer.f, channel: downlink, counter: layer.packet_count}

record:
  every: 0.001
  signals: [master.x_M, master.v_M, master.kinetic_energy, master.spring_energy, master.work_human,
            master.work_layer, master.energy_dissipated, layer.f, layer.y_bar, layer.force, layer.stored_energy,
            layer.cue_rendered, layer.u, layer.v_used, layer.scale, layer.energy_harvested, layer.wave_energy,
            remote.cue, remote.u, remote.v_s, remote.xdot_s, remote.energy_delivered, remote.wave_energy,
            operator.tau_h, echo.tau]

summary:   # the cue as the remote applied it: the wave's rendering lags it by the downlink's delay
  transparency: !replace {cue: remote.cue, cue_rendered: layer.cue_rendered}
