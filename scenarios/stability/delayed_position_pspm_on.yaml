# delayed_position_pspm_off.yaml with PSPM on: the same delayed position cue, and the hand's
# work stays above the bound (PSPM attenuates the set-point changes it cannot pay for).
extends: delayed_position_pspm_off.yaml
name: delayed_position_pspm_on
description: "Set-point y = x_M delayed by 0.3 s (position-position over a delay), PSPM on"
units:
  pspm:
    parameters: {enabled: true}
