# The haptic side alone: operator, master device and PSPM at 1 kHz, with a
# scripted remote cue f(t) (steps and a fast oscillation, as a robot near its
# joint limits would send) reaching PSPM through a bad network link:
# 150 ms ± 20 ms, Gilbert–Elliott burst loss of 20 % on average.
name: haptic_loop_pspm_off
description: Operator + MasterDevice + PSPM with a delayed, jittered, bursty-lossy cue link (PSPM off, set-position passed through unmodulated)
duration: 20.0
seed: 42

units:                      # stepped in this order every tick (Gauss–Seidel)
  master:
    fmu: MasterDevice
    step: 0.001
    parameters:
      M: 0.3                # kg per axis
      B_M: 2.0              # N·s/m  (Colgate–Schenkel: B_M > K_M T / 2 = 0.025)
      K_M: 50.0             # N/m, the 'soft spring' of (9)
      K_lambda: [1.0, 5.0, 1.0, 1.0]
  pspm:
    fmu: PSPM
    step: 0.001
    parameters:
      K_M: 50.0
      B_M: 2.0
      E_init: 0.0
      E_min: 0.0
      enabled: false         # pass-through: the counter-example
  operator:
    fmu: Operator
    step: 0.001
    parameters:
      K_h: 200.0            # N/m, hand stiffness
      B_h: 5.0              # N·s/m, hand damping
      letgo_scale: 0.01
    script:                 # intended device position per axis
      - {t: 0.5,  axis: 1, move: 0.05, duration: 1.0}
      - {t: 2.0,  axis: 1, move: 0.0,  duration: 0.5}
      - {t: 3.0,  axis: 2, move: -0.04, duration: 0.8}
      - {t: 4.5,  axis: 2, move: 0.0,  duration: 0.5}
      - {t: 5.5,  axis: 3, move: 0.06, duration: 1.0}
      - {t: 7.0,  axis: 3, move: 0.0,  duration: 0.5}
      - {t: 8.0,  axis: 4, move: 0.05}              # a step
      - {t: 9.5,  axis: 4, move: 0.0,  duration: 0.5}
      - {t: 11.0, axis: all, letgo: true}           # the device follows the cues alone
      - {t: 16.0, axis: all, grab: true}

channels:
  downlink:                 # robot side -> operator side
    delay: 0.150
    jitter: 0.020
    order: fifo
    loss: {model: gilbert_elliott, p_good_to_bad: 0.05, p_bad_to_good: 0.2, loss_good: 0.0, loss_bad: 1.0}

connections:
  - master.x_M -> pspm.x_M
  - master.x_M -> operator.x_M
  - master.v_M -> operator.v_M
  - operator.tau_h -> master.tau_h
  - pspm.y_bar -> master.y_bar

inputs:
  - to: pspm.f
    rate: 0.002             # the robot side sends cues at 500 Hz
    channel: downlink
    counter: pspm.packet_count
    signal:
      type: sum
      terms:
        - {type: steps, times: [1.0, 6.0, 12.0, 14.0], values: [[1.5, 0, 0, 0], [0, 0, -2.0, 0], [2.0, -1.0, 1.0, 1.5], [-1.0, 1.0, -1.5, 0]]}
        - {type: sine, amplitude: [1.0, 0.8, 1.0, 0.8], frequency: 8.0, start: 10.0}

record:
  every: 0.001
  signals: [master.x_M, master.v_M, master.tau, master.lambda, master.kinetic_energy, master.spring_energy,
            master.work_human, master.energy_dissipated, pspm.y, pspm.y_bar, pspm.reservoir_energy,
            pspm.energy_harvested, pspm.scale, operator.tau_h, operator.x_d, operator.power]

plots:
  - {title: Device position x_M, signals: [master.x_M, operator.x_d], file: x_M.png}
  - {title: Set-position y (received) vs PSPM output y_bar, signals: [pspm.y, pspm.y_bar], file: y_vs_ybar.png}
  - {title: PSPM reservoir energy, signals: [pspm.reservoir_energy, pspm.energy_harvested], file: reservoir.png}
  - {title: Passivity at the operator port, kind: passivity, file: passivity.png,
     signals: [master.work_human, master.kinetic_energy, master.spring_energy, pspm.reservoir_energy]}

summary:
  passivity: [master.work_human, master.kinetic_energy, master.spring_energy, pspm.reservoir_energy]
