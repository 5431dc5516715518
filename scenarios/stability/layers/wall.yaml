# A wall on the robot side, felt through the passivity layer (the contact case of the transparency metrics,
# docs/stability.md): wired like position_loop.yaml, with a VirtualWall in place of the echo. The device's
# position goes out over the uplink to the wall (200 N/m at x_w = 20 mm on axis 1), whose contact force
# comes back as the cue over the lossy downlink to the layer (PSPM here; a unit named `layer`). The hand
# pushes the device 50 mm along axis 1, into the wall, and holds there. The `transparency` summary compares
# the stiffness the operator feels (the slope of the rendered cue against the device's penetration) with K_w.
name: layers_wall
description: "Operator pushing into a 200 N/m virtual wall over a 0.1 s uplink and a lossy downlink, through a passivity layer (PSPM)"
duration: 6.0
seed: 5

units:                      # the wall before the layer: its force reaches the layer in the same tick
  master:
    fmu: MasterDevice
    step: 0.001
    parameters: {M: 0.3, B_M: 2.0, K_M: 50.0, K_lambda: [1.0, 5.0, 1.0, 1.0]}
  wall:
    fmu: VirtualWall
    step: 0.001
    parameters: {K_w: 200.0, B_w: 0.0, x_w: 0.02, axis: 1}
  layer:
    fmu: PSPM
    step: 0.001
    parameters: {K_M: 50.0, B_M: 2.0, E_init: 0.0, E_min: 0.0, enabled: true}
  operator:
    fmu: Operator
    step: 0.001
    parameters: {K_h: 200.0, B_h: 5.0}
    script:
      - {t: 0.5, axis: 1, move: 0.05, duration: 1.5}

channels:
  uplink: {delay: 0.1}                                      # the device position, to the wall
  downlink: {delay: 0.0, loss: {model: bernoulli, p: 0.1}}  # the wall's force, back to the layer

connections:
  - master.x_M -> layer.x_M
  - master.v_M -> layer.v_M
  - master.x_M -> operator.x_M
  - master.v_M -> operator.v_M
  - operator.tau_h -> master.tau_h
  - layer.y_bar -> master.y_bar
  - layer.force -> master.f_layer
  - {from: master.x_M, to: wall.x, channel: uplink}
  - {from: wall.f, to: layer.f, channel: downlink, counter: layer.packet_count}

record:
  every: 0.001
  signals: [master.x_M, master.v_M, master.kinetic_energy, master.spring_energy, master.work_human,
            master.work_layer, layer.f, layer.y_bar, layer.force, layer.stored_energy, layer.cue_rendered,
            operator.tau_h, operator.x_d, wall.x, wall.f, wall.penetration, wall.K_w, wall.x_w, wall.axis]

plots:
  - {title: Device position x_M against the wall, signals: [master.x_M, operator.x_d, wall.x_w], file: x_M.png}
  - {title: Wall force received f vs cue rendered, signals: [layer.f, layer.cue_rendered], file: cue.png}
  - {title: Passivity at the operator port, kind: passivity, file: passivity.png,
     signals: [master.work_human, master.kinetic_energy, master.spring_energy, layer.stored_energy]}

summary:
  passivity: [master.work_human, master.kinetic_energy, master.spring_energy, layer.stored_energy]
  transparency: {cue: layer.f, cue_rendered: layer.cue_rendered, x_M: master.x_M, x_remote: wall.x,
                 position_delay: 0.1, wall_stiffness: wall.K_w, wall_position: wall.x_w, wall_axis: wall.axis}
