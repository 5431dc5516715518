"""Network channels between the operator side and the robot side.

A link carries one signal (a whole vector per packet). Each time the
producer emits a sample, a packet is sent: it is lost (Bernoulli or
Gilbert–Elliott) or it arrives after ``delay + jitter`` seconds, rounded up to
the next base tick. Jitter is uniform in [-jitter, +jitter]. In ``fifo`` order a
packet never overtakes an earlier one (it waits behind it); in ``reorder``
order it may, and the receiver then discards the older packet when it arrives.
The receiver holds the newest packet by send time and counts accepted
packets, so a unit (PSPM) can tell that a new packet arrived.

All randomness comes from a per-link generator seeded from the scenario seed
and the link's stream name (``link_stream``: the channel and the link's place on
it): runs are reproducible bit for bit, and a renamed unit sees the same network.
"""
from __future__ import annotations

import heapq
import math
import zlib
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class LossModel:
    model: str = "none"            # none | bernoulli | gilbert_elliott
    p: float = 0.0                 # bernoulli loss probability
    p_good_to_bad: float = 0.0     # Gilbert–Elliott transition probabilities per packet
    p_bad_to_good: float = 1.0
    loss_good: float = 0.0         # loss probability in each state
    loss_bad: float = 1.0

    def stationary_loss(self) -> float:
        """Long-run loss rate, for tests and reports."""
        if self.model == "bernoulli":
            return self.p
        if self.model == "gilbert_elliott":
            total = self.p_good_to_bad + self.p_bad_to_good
            pi_bad = self.p_good_to_bad / total if total > 0 else 0.0
            return (1 - pi_bad) * self.loss_good + pi_bad * self.loss_bad
        # telecosim new channel-model: stationary_loss branches above this line
        return 0.0


@dataclass(frozen=True)
class LossParameter:
    """One field of a loss model: its scenario name (= LossModel attribute = NetworkChannel parameter)."""

    name: str
    ssp: str                   # its attribute in the SSP annotation's tc:Channel
    required: bool = False     # else it defaults to LossModel's value
    low: float = 0.0           # every loss parameter is a probability
    high: float = 1.0

    @property
    def default(self) -> float:
        return LossModel.__dataclass_fields__[self.name].default


@dataclass(frozen=True)
class LossKind:
    name: str
    code: int                  # the NetworkChannel FMU's loss_model parameter
    parameters: tuple = ()
    draws: int = 0             # uniform draws per packet (Link._lost)


# The catalogue of channel models: the scenario parser, the SSP writer and the campaign's
# random draws read it. A new loss model is a LossModel field, an entry here (with its draws per
# packet), its branch in Link._lost, stationary_loss and the native loop's link_lost (and its code in
# group_implements: until then the C loop declines it), and its code in fmus/network/NetworkChannel.
LOSS_KINDS = {kind.name: kind for kind in (
    LossKind("none", 0),
    LossKind("bernoulli", 1, (LossParameter("p", "p", required=True),), draws=1),
    LossKind("gilbert_elliott", 2, (LossParameter("p_good_to_bad", "pGoodToBad"),
                                    LossParameter("p_bad_to_good", "pBadToGood"),
                                    LossParameter("loss_good", "lossGood"), LossParameter("loss_bad", "lossBad")),
             draws=2),
    # telecosim new channel-model: LOSS_KINDS entries above this line
)}
LOSS_PARAMETERS = tuple(p for kind in LOSS_KINDS.values() for p in kind.parameters)   # every model's, in order
ORDERS = {"fifo": 0, "reorder": 1}     # packet order -> the NetworkChannel FMU's order parameter
CHANNEL_FIELDS = ("delay", "jitter", "order", "loss")


@dataclass(frozen=True)
class ChannelConfig:
    name: str
    delay: float = 0.0
    jitter: float = 0.0
    order: str = "fifo"            # fifo | reorder
    loss: LossModel = LossModel()


@dataclass
class LinkStats:
    sent: int = 0
    lost: int = 0
    delivered: int = 0             # accepted by the receiver (newer than what it held)
    stale: int = 0                 # arrived after a newer packet: reordered and discarded
    max_age: float = 0.0           # largest age of the held value seen at delivery checks, s

    def as_dict(self, in_flight: int) -> dict:
        return {"sent": self.sent, "lost": self.lost, "delivered": self.delivered,
                "reordered": self.stale, "in_flight": in_flight, "max_age_s": self.max_age}


#: Float noise allowed under an exact multiple of the tick: 0.003 s / 0.001 s is 3.0000000000000004.
DELAY_EPS = 1e-9


def delay_ticks(delay, base_step: float):
    """A delay in seconds as whole ticks of ``base_step``, rounded up (never below 0): THE rule.

    Every place that needs a delay in ticks takes it from here: ``Link`` (per packet, jitter
    drawn), the native loop (given the ticks as data), the split plan (a link's lookahead).
    ``delay`` may be an array (the native loop's per-stretch draws): numpy's ceil gives the
    same value as math.ceil for every float (math's for one float: 20 times faster per packet).
    The NetworkChannel FMU, C for foreign masters, writes the same rule in C;
    tests/orchestrator/test_exchange_plan.py binds the two."""
    ticks = delay / base_step - DELAY_EPS
    if isinstance(ticks, float):
        return max(0, math.ceil(ticks))
    return np.maximum(np.ceil(ticks), 0).astype(np.int64)


#: How a link's random stream is named (the scenario's ``network_seeding``). ``channel``: by the channel's name
#: and the link's place among that channel's links (``downlink#0``), so renaming a unit or swapping the
#: passivity layer leaves every delay and loss draw as it was. ``link`` (before issue 27): by the link's name,
#: which holds the receiving unit's name (``downlink.pspm.f``).
NETWORK_SEEDINGS = ("channel", "link")


def link_stream(seeding: str, channel: str, place: int, name: str) -> str:
    """The name a link's random stream is seeded from (with the scenario seed): THE rule (see NETWORK_SEEDINGS)."""
    return f"{channel}#{place}" if seeding == "channel" else name


def link_rng(seed: int, name: str) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, zlib.crc32(name.encode())])))


@dataclass
class Link:
    """One signal over one channel: sender queue, loss state and receiver hold."""

    name: str
    config: ChannelConfig
    base_step: float
    rng: np.random.Generator
    initial: np.ndarray
    stats: LinkStats = field(default_factory=LinkStats)

    def __post_init__(self):
        self._queue: list = []                 # heap of (arrival_tick, seq, send_tick, value)
        self._seq = 0
        self._last_arrival = -1
        self._bad_state = False
        self.held = np.array(self.initial, dtype=float)
        self.held_seq = -1
        self.held_send_tick = 0
        self.count = 0                          # accepted packets: the "new packet" counter

    def _lost(self) -> bool:
        loss = self.config.loss
        if loss.model == "bernoulli":
            return self.rng.random() < loss.p
        if loss.model == "gilbert_elliott":
            flip = self.rng.random()
            if self._bad_state:
                self._bad_state = flip >= loss.p_bad_to_good
            else:
                self._bad_state = flip < loss.p_good_to_bad
            return self.rng.random() < (loss.loss_bad if self._bad_state else loss.loss_good)
        # telecosim new channel-model: Link._lost branches above this line
        return False

    def _delay_ticks(self) -> int:
        delay = self.config.delay
        if self.config.jitter > 0:
            delay += self.rng.uniform(-self.config.jitter, self.config.jitter)
        return delay_ticks(delay, self.base_step)

    def draw_ahead(self, count: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The random draws of this link's next ``count`` packets, taken now, in the order ``send`` takes them
        (per packet the jitter's, then the loss model's): (their delays in ticks, None without jitter; the loss
        draws, ``count`` rows, None without loss). The native loop sends those packets with them."""
        jitter = self.config.jitter > 0
        width = jitter + LOSS_KINDS[self.config.loss.model].draws
        if not count or not width:
            return None, None
        u = self.rng.random((count, width))     # next_double each, in order: what the scalar draws take
        delays = None
        if jitter:                              # Generator.uniform(low, high): low + (high - low) * next_double
            low = -self.config.jitter
            delays = delay_ticks(self.config.delay + (low + (self.config.jitter - low) * u[:, 0]), self.base_step)
        return delays, (np.ascontiguousarray(u[:, 1:] if jitter else u) if width > jitter else None)

    def send(self, tick: int, value: np.ndarray) -> None:
        self.stats.sent += 1
        seq = self._seq
        self._seq += 1
        delay = self._delay_ticks()   # drawn for lost packets too: the draw sequence stays fixed
        if self._lost():
            self.stats.lost += 1
            return
        arrival = tick + delay
        if self.config.order == "fifo":
            arrival = max(arrival, self._last_arrival)
        self._last_arrival = max(self._last_arrival, arrival)
        heapq.heappush(self._queue, (arrival, seq, tick, np.array(value, dtype=float)))

    def deliver(self, tick: int) -> None:
        """Move every packet due by `tick` to the receiver."""
        queue = self._queue
        while queue and queue[0][0] <= tick:
            _, seq, send_tick, value = heapq.heappop(queue)
            if seq > self.held_seq:
                self.held, self.held_seq, self.held_send_tick = value, seq, send_tick
                self.count += 1
                self.stats.delivered += 1
            else:
                self.stats.stale += 1
        if self.held_seq >= 0:
            self.stats.max_age = max(self.stats.max_age, (tick - self.held_send_tick) * self.base_step)

    def age(self, tick: int) -> float:
        """Seconds since the held value was sent (0 before the first packet)."""
        return (tick - self.held_send_tick) * self.base_step if self.held_seq >= 0 else 0.0

    @property
    def in_flight(self) -> int:
        return len(self._queue)
