name: NetworkChannel
kind: native
description: >-
  One network link as an FMU, with the semantics of the orchestrator's channels
  (orchestrator/core/network.py): insert it in a connection (producer.y -> in, out ->
  consumer.u, packet_count -> the consumer's packet counter) to carry delay, jitter,
  reordering and loss into any FMI master. At every send_every-th step the input vector
  in[1..size] is one packet, sent at the step's start time. Its delay is delay + U(-jitter,
  jitter) rounded up to a whole number of steps, and it is then lost with the loss model:
  none, Bernoulli (probability p) or Gilbert-Elliott (per packet, the two-state chain
  moves good->bad with p_good_to_bad and bad->good with p_bad_to_good, and the packet is
  lost with loss_good or loss_bad in the new state; stationary loss pi_B loss_bad + (1 -
  pi_B) loss_good with pi_B = p_good_to_bad / (p_good_to_bad + p_bad_to_good)). In fifo
  order (order = 0) a packet never overtakes an earlier one (it waits behind it); in
  reorder order (order = 1) it may, and a packet older than the one held is discarded
  on arrival (counted in packets_reordered). The receiver holds the newest packet by send
  time: out is its value (in at initialization until the first packet) and packet_count
  the number of packets accepted, so that a consumer (PSPM) can tell a new packet from a
  held one. arrived_by_end = true (default): the outputs after the step from t to t + h
  hold every packet arrived by t + h (a zero-delay channel is then a direct connection,
  and the channel placed right after its producer reproduces exactly the timing of the
  orchestrator's links for a consumer stepped before the producer); false: by t (the
  orchestrator's timing for a consumer stepped after the producer). The step is assumed
  fixed. All randomness (jitter, loss) comes from one xoshiro256** stream seeded by seed,
  drawn per packet in the orchestrator's order (delay if jitter > 0, then one draw for
  Bernoulli or two for Gilbert-Elliott): runs are reproducible bit for bit for a seed, but
  the draws are not numpy's PCG64, so a given seed does not lose the same packets as the
  orchestrator with that seed (the statistics agree). At most 4096 packets in flight.
default_step: 0.001
default_stop: 10.0
variables:
  - name: delay
    type: Real
    causality: parameter
    min: 0.0
    start: 0.0
    unit: s
    description: nominal one-way delay (>= 0)
  - name: jitter
    type: Real
    causality: parameter
    min: 0.0
    start: 0.0
    unit: s
    description: half-width of the uniform delay jitter (0 <= jitter <= delay)
  - name: order
    type: Integer
    causality: parameter
    min: 0
    max: 1
    start: 0
    description: 0 = fifo (no overtaking), 1 = reorder (packets may overtake; stale ones are discarded)
  - name: loss_model
    type: Integer
    causality: parameter
    min: 0
    max: 2
    start: 0
    description: 0 = no loss, 1 = Bernoulli (p), 2 = Gilbert-Elliott (p_good_to_bad, p_bad_to_good, loss_good, loss_bad)
  - name: p
    type: Real
    causality: parameter
    min: 0.0
    max: 1.0
    start: 0.0
    unit: "1"
    description: Bernoulli loss probability per packet (in [0, 1])
  - name: p_good_to_bad
    type: Real
    causality: parameter
    min: 0.0
    max: 1.0
    start: 0.0
    unit: "1"
    description: Gilbert-Elliott probability per packet of the good -> bad transition (in [0, 1])
  - name: p_bad_to_good
    type: Real
    causality: parameter
    min: 0.0
    max: 1.0
    start: 1.0
    unit: "1"
    description: Gilbert-Elliott probability per packet of the bad -> good transition (in [0, 1])
  - name: loss_good
    type: Real
    causality: parameter
    min: 0.0
    max: 1.0
    start: 0.0
    unit: "1"
    description: Gilbert-Elliott loss probability in the good state (in [0, 1])
  - name: loss_bad
    type: Real
    causality: parameter
    min: 0.0
    max: 1.0
    start: 1.0
    unit: "1"
    description: Gilbert-Elliott loss probability in the bad state (in [0, 1])
  - name: seed
    type: Integer
    causality: parameter
    start: 0
    description: seed of the channel's random stream (jitter and loss)
  - name: size
    type: Integer
    causality: parameter
    min: 1
    max: 8
    start: 8
    description: number of elements carried, in[1..size] (1..8); out[size+1..8] stay 0
  - name: send_every
    type: Integer
    causality: parameter
    min: 1
    start: 1
    description: a packet is sent at every send_every-th step (>= 1; e.g. 2 for a 500 Hz producer with a 1 kHz channel)
  - name: arrived_by_end
    type: Boolean
    causality: parameter
    start: true
    description: true = the outputs after a step from t to t + h hold the packets arrived by t + h; false = by t
  - name: in
    type: Real
    causality: input
    size: 8
    start: 0.0
    unit: "1"
    description: the signal sent (one packet per send step), elements 1..size
  - name: out
    type: Real
    causality: output
    depends_on: []
    size: 8
    unit: "1"
    description: value of the newest packet received (in at initialization before the first packet)
  - name: packet_count
    type: Integer
    causality: output
    depends_on: []
    description: number of packets accepted by the receiver (a change means a new packet)
  - name: age
    type: Real
    causality: output
    depends_on: []
    unit: s
    description: time since the held packet was sent (0 before the first packet)
  - name: packets_sent
    type: Integer
    causality: output
    depends_on: []
    description: number of packets sent
  - name: packets_lost
    type: Integer
    causality: output
    depends_on: []
    description: number of packets lost
  - name: packets_reordered
    type: Integer
    causality: output
    depends_on: []
    description: number of packets that arrived after a newer one and were discarded
  - name: packets_in_flight
    type: Integer
    causality: output
    depends_on: []
    description: number of packets sent and neither lost nor arrived yet
