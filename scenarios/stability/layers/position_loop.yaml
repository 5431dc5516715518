# The closed position–position loop over a lossy round trip (the case where the layers differ): the
# device's position goes out over the uplink, an immobile MasterDevice `echo` turns it into the cue
# f = K_M x_M(t − T) (y = f / K_M = x_M(t − T)), which comes back over the lossy downlink to the layer.
# The spring to a delayed copy of the device's own position is active for T > B_M / (0.2172 K_M) = 0.184 s
# (docs/stability.md, property 5): here T = 0.3 s. After a small push the hand rests lightly on the
# device (let go). With the layer off (none.yaml) the oscillation grows and the passivity bound fails.
name: layers_position_loop
description: "Set-point y = x_M delayed by 0.3 s, 10 % Bernoulli loss on the way back, through a passivity layer (PSPM)"
duration: 10.0
seed: 3

units:                      # echo before the layer: its cue reaches the layer in the same tick
  master:
    fmu: MasterDevice
    step: 0.001
    parameters: {M: 0.3, B_M: 2.0, K_M: 50.0, K_lambda: [1.0, 5.0, 1.0, 1.0]}
  echo:
    fmu: MasterDevice
    step: 0.001
    parameters: {M: 1.0e+12, B_M: 1.0, K_M: 50.0}
  layer:
    fmu: PSPM
    step: 0.001
    parameters: {K_M: 50.0, B_M: 2.0, E_init: 0.0, E_min: 0.0, enabled: true}
  operator:
    fmu: Operator
    step: 0.001
    parameters: {K_h: 200.0, B_h: 5.0, letgo_scale: 0.05}
    script:
      - {t: 0.2, axis: 1, move: 0.03, duration: 0.3}
      - {t: 1.0, axis: all, letgo: true}

channels:
  uplink: {delay: 0.3}                                  # the round trip's delay, all on the way out
  downlink: {delay: 0.0, loss: {model: bernoulli, p: 0.1}}   # the loss, on the way back

connections:
  - master.x_M -> layer.x_M
  - master.v_M -> layer.v_M
  - master.x_M -> operator.x_M
  - master.v_M -> operator.v_M
  - operator.tau_h -> master.tau_h
  - layer.y_bar -> master.y_bar
  - layer.force -> master.f_layer
  - {from: master.x_M, to: echo.y_bar, channel: uplink}
  - {from: echo.tau, to: layer.f, channel: downlink, counter: layer.packet_count}

record:
  every: 0.001
  signals: [master.x_M, master.v_M, master.kinetic_energy, master.spring_energy, master.work_human,
            master.work_layer, master.energy_dissipated, layer.f, layer.y_bar, layer.force, layer.stored_energy,
            layer.cue_rendered, operator.tau_h, echo.tau, echo.y_bar]

plots:
  - {title: Device position x_M, signals: [master.x_M], file: x_M.png}
  - {title: Cue received f vs cue rendered, signals: [layer.f, layer.cue_rendered], file: cue.png}
  - {title: Passivity at the operator port, kind: passivity, file: passivity.png,
     signals: [master.work_human, master.kinetic_energy, master.spring_energy, layer.stored_energy]}

summary:
  passivity: [master.work_human, master.kinetic_energy, master.spring_energy, layer.stored_energy]
  transparency: {cue: layer.f, cue_rendered: layer.cue_rendered}   # the cue as the layer received it
