# Experiment 1 over a bad network: 100 ms one-way delay (+-10 ms jitter) and 10 % Bernoulli loss
# on both links between the operator side and the robot side, PSPM on. Everything else is
# experiment1.yaml.
extends: experiment1.yaml
name: experiment1_delay100ms_loss10
description: Experiment 1 with 100 ms delay, 10 ms jitter and 10 % loss on both links (PSPM on)

channels:
  uplink: {delay: 0.100, jitter: 0.010, order: fifo, loss: {model: bernoulli, p: 0.1}}
  downlink: {delay: 0.100, jitter: 0.010, order: fifo, loss: {model: bernoulli, p: 0.1}}

units:
  pspm:
    parameters: {E_init: 10.0}   # delayed, lossy cues cost more energy to render (see docs/experiments.md)
