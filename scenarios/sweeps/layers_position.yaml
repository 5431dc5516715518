# The passivity layers compared under the same network (issue 27): the closed position–position loop over a
# lossy round trip (scenarios/stability/layers/position_loop.yaml: the device's position out over the uplink,
# the echo's cue K_M x_M(t − T) back over the downlink), for round trips of 0 to 500 ms (all on the uplink)
# and losses of 0 to 30 % on the way back (Bernoulli and Gilbert–Elliott bursts), every layer. Every variant
# sees the same delay and loss draws: a link's random stream is named by its channel and place.
# `enabled: false` removes each layer's energy check (PSPM's: the layer removed): the counterfactuals.
scenario: ../stability/layers/position_loop.yaml
mode: grid
duration: 10.0
variants:
  pspm: ../stability/layers/pspm.yaml
  tdpa: ../stability/layers/tdpa.yaml
  wave: ../stability/layers/wave_position.yaml
axes:
  units.layer.parameters.enabled: [true, false]     # each layer's energy check on, and removed (the counterfactual)
  channels.uplink.delay: [0.0, 0.1, 0.2, 0.3, 0.5]
  channels.downlink.loss:
    - {model: none}
    - {model: bernoulli, p: 0.1}
    - {model: bernoulli, p: 0.3}
    - {model: gilbert_elliott, p_good_to_bad: 0.05, p_bad_to_good: 0.2, loss_good: 0.0, loss_bad: 1.0}
metrics:
  - passivity.min_margin_J                          # its bound: >= -1e-9 J
  - {name: transparency.cue_delivered_fraction, worse: lower}
  - {name: transparency.cue_error_ratio, worse: higher}
