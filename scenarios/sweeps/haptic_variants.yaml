# Three variants of the haptic loop over the downlink delay: the base (PSPM on), PSPM off, and PSPM on over a
# link without loss. Each variant is an overlay merged onto the base as `extends:` merges a file (`!replace`
# replaces the loss model whole); a variant may also be a file of its own, a path relative to this file.
# One numeric axis: each metric is drawn against the delay, one line per variant, the passivity bound as a
# dashed line and the runs below it as red crosses; report.md puts the variants side by side.
scenario: ../haptic_loop.yaml
mode: grid
duration: 10.0
variants:
  pspm: {}
  pspm_off: {units: {pspm: {parameters: {enabled: false}}}}
  lossless: {channels: {downlink: {loss: !replace {model: bernoulli, p: 0.0}}}}
axes:
  channels.downlink.delay: [0.05, 0.15, 0.3, 0.5]
metrics: [passivity.min_margin_J, passivity.final_reservoir_J]
