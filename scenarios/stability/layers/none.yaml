# Variant: the layer removed (the counterfactual). PSPM with `enabled: false` passes the cue through
# (y_bar = y = f / K_M): the device renders the cue as it arrives, with no energy check.
units:
  layer:
    parameters: {enabled: false}
