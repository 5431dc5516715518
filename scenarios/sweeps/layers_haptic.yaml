# The passivity layers compared under the same network (issue 27): the scripted-cue haptic loop
# (scenarios/stability/layers/haptic_loop.yaml: an active cue over the downlink) for delays of 0 to 500 ms and
# losses of 0 to 30 % (Bernoulli and Gilbert–Elliott bursts), every layer. The wave layer's uplink is its
# variant's (150 ms, lossless); the downlink's draws are every variant's. `enabled: false` removes each
# layer's energy check (PSPM's: the layer removed): the counterfactuals.
scenario: ../stability/layers/haptic_loop.yaml
mode: grid
duration: 20.0
variants:
  pspm: ../stability/layers/pspm.yaml
  tdpa: ../stability/layers/tdpa.yaml
  wave: ../stability/layers/wave.yaml
axes:
  units.layer.parameters.enabled: [true, false]     # each layer's energy check on, and removed (the counterfactual)
  channels.downlink.delay: [0.0, 0.1, 0.25, 0.5]
  channels.downlink.jitter: [0.0]
  channels.downlink.loss:
    - {model: none}
    - {model: bernoulli, p: 0.1}
    - {model: bernoulli, p: 0.3}
    - {model: gilbert_elliott, p_good_to_bad: 0.05, p_bad_to_good: 0.2, loss_good: 0.0, loss_bad: 1.0}
metrics:
  - passivity.min_margin_J                          # its bound: >= -1e-9 J
  - {name: transparency.cue_delivered_fraction, worse: lower}
  - {name: transparency.cue_error_ratio, worse: higher}
