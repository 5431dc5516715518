# Colgate-Schenkel's sampled-data condition in the time domain (docs/stability.md, property 3):
# a stiff virtual wall K = 2000 N/m computed every T = 2 ms from the sampled device position and
# held (an Operator unit with x_d = 0, B_h = 0, stepped every 2 ms, drives the device's tau_h),
# on a device of 0.3 kg with damping b. The wall is passive only for b > K T / 2 = 2 N.s/m.
# Here b = 2.5: the oscillation started by v0 decays. The campaign also runs b = 1.6 < K T / 2
# (telecosim.orchestrator.post.stability_checks warns about it), where it grows.
name: colgate_wall
description: "A 2000 N/m wall sampled every 2 ms on a 0.3 kg device with b = 2.5 N.s/m (> KT/2 = 2)"
duration: 3.0
seed: 1

units:
  master:
    fmu: MasterDevice
    step: 0.001
    parameters: {M: 0.3, B_M: 2.5, K_M: 0.0, v0: [0.1, 0.0, 0.0, 0.0]}
  wall:
    fmu: Operator
    step: 0.002
    parameters: {K_h: 2000.0, B_h: 0.0}

connections:
  - master.x_M -> wall.x_M
  - master.v_M -> wall.v_M
  - wall.tau_h -> master.tau_h

record:
  every: 0.001
  signals: [master.x_M, master.v_M, master.kinetic_energy, master.work_human, master.energy_dissipated, wall.tau_h]

plots:
  - {title: Device position against the sampled wall, signals: [master.x_M], file: x_M.png}
