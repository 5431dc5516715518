"""The exchange, described once: who steps at which tick, every link and its delay in ticks, the order, what is recorded.

``ExchangePlan(scenario)`` is computed once from the resolved scenario; the executors only run it
(the separation of libcosim's execution, algorithm and observers):
- the Python loop (``execution.Simulation``) asks it which units are due at a tick, in which order;
- the C loop (``native_loop``) is handed, per stretch of ticks, the plan's table of who is due and
  which tick is recorded, and each link's delay in ticks, as data: nothing of it is derived in C;
- each side of a split run (``split/side.py``) is a ``Simulation`` over its own units: the same plan,
  cut, and ``split/plan.py`` takes the links (ids, lookaheads) from it.
The rules themselves, each written once: ``is_due`` (tick 0 and every multiple of a period),
``network.delay_ticks`` (a delay in seconds as whole ticks) and the link names (``link_name``).
A unit's FMI 3.0 periodic Clocks tick at the times ``ClockSchedule`` gives (the Python loop runs them).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from telecosim.orchestrator.core.network import delay_ticks, link_stream

#: Longest precomputed schedule (the rates' common period, in ticks); longer ones are computed per tick.
MAX_SCHEDULE = 100_000


def is_due(tick, every):
    """Whether what acts every ``every`` ticks (a unit's step, a scripted sample, a recorded row) acts at ``tick``.

    ``tick`` and ``every`` may be numpy arrays (the C loop's table is this rule over a stretch)."""
    return tick % every == 0


def next_due(tick: int, every: int) -> int:
    """The first tick >= ``tick`` at which what acts every ``every`` ticks acts."""
    return -(-tick // every) * every


def link_name(channel: str, target_label: str) -> str:
    """A link's name, the same in one process and on each side of a split run (its columns, its statistics)."""
    return f"{channel}.{target_label}"


def lookahead_ticks(channel, base_step: float) -> int:
    """The fewest ticks a packet on ``channel`` can take: Link._delay_ticks at the smallest jitter draw.

    Float addition and ceil are monotone, so fl(delay + u) >= fl(delay - jitter) for every draw u >= -jitter:
    this is exactly the minimum over the draws, computed the way the Link computes a delay."""
    return delay_ticks(channel.delay - channel.jitter, base_step)


@dataclass(frozen=True)
class LinkSpec:
    """One network link of the scenario, as every executor creates it."""

    id: int                       # position in the order Simulation creates the links (the wire id of a split run)
    name: str
    stream: str                   # what its random stream is seeded from (link_stream)
    channel: str
    kind: str                     # "connection" | "input"
    index: int                    # into scenario.connections or scenario.inputs
    width: int                    # values per sample
    producer: str | None          # the producing unit (None: a scripted input)
    sender_ticks: int             # ticks between its samples
    delay_ticks: int | None       # every packet's delay, when the channel has no jitter (else drawn per packet)
    lookahead: int                # the fewest ticks a packet takes (its delay at the smallest jitter draw)


def _links(scenario) -> list[LinkSpec]:
    """Connections on a channel in listed order (String ones never are: held in Python), then scripted inputs on one."""
    found = [("connection", i, c.channel, c.target.label, len(c.source.scalars), c.source.unit,
              scenario.units[c.source.unit].step_ticks)
             for i, c in enumerate(scenario.connections)
             if c.channel is not None and c.source.scalars[0].type != "String"]
    found += [("input", i, inp.channel, inp.target.label, len(inp.target.scalars), None, inp.rate_ticks)
              for i, inp in enumerate(scenario.inputs) if inp.channel is not None]
    specs, places = [], {}
    for k, (kind, index, channel, label, width, producer, every) in enumerate(found):
        ch = scenario.channels[channel]
        fixed = delay_ticks(ch.delay, scenario.base_step) if ch.jitter == 0 else None
        name, place = link_name(channel, label), places.setdefault(channel, 0)
        places[channel] += 1
        specs.append(LinkSpec(k, name, link_stream(scenario.network_seeding, channel, place, name), channel, kind,
                              index, width, producer, every, fixed, lookahead_ticks(ch, scenario.base_step)))
    return specs


class ExchangePlan:
    """The schedule of a resolved scenario (of the units it lists: a split side's scenario lists its own)."""

    def __init__(self, scenario, full=None):
        """``full``: the whole scenario when ``scenario`` is a split side's (the links are named from it)."""
        self.unit_names = list(scenario.units)
        self.step_ticks = np.array([scenario.units[u].step_ticks for u in self.unit_names], dtype=np.int64)
        self.input_ticks = [inp.rate_ticks for inp in scenario.inputs]
        self.jacobi = scenario.exchange == "jacobi"     # else Gauss-Seidel, in listed order
        self.record = list(scenario.record)
        self.record_ticks = scenario.record_ticks
        self.links = _links(full or scenario)
        self.connection_link = {lk.index: lk for lk in self.links if lk.kind == "connection"}
        self.input_link = {lk.index: lk for lk in self.links if lk.kind == "input"}
        period = math.lcm(1, *self.step_ticks.tolist())
        self._table = self.due_table(0, period) if period <= MAX_SCHEDULE else None

    def due_table(self, n0: int, n1: int, steps=None) -> np.ndarray:
        """Rows n0 .. n1 - 1, one column per period of ``steps`` (default: every unit's step): 1 where it acts."""
        steps = self.step_ticks if steps is None else np.asarray(steps, dtype=np.int64)
        return is_due(np.arange(n0, n1, dtype=np.int64)[:, None], steps[None, :]).astype(np.uint8)

    def due(self, n: int) -> list[int]:
        """The positions (in listed order) of the units stepped at tick n."""
        row = self._table[n % len(self._table)] if self._table is not None else self.due_table(n, n + 1)[0]
        return np.flatnonzero(row).tolist()

    def periods(self) -> list[list[int]]:
        """The units due at each tick of the rates' common period (None when longer than MAX_SCHEDULE)."""
        return None if self._table is None else [np.flatnonzero(row).tolist() for row in self._table]


def exact(seconds: float) -> Fraction:
    """A time in seconds as the decimal it is written as (its shortest repr): 0.3 is 3/10, not the double's 0.29999..."""
    return Fraction(repr(float(seconds)))


class ClockSchedule:
    """The ticks of a unit's periodic Clocks: clock c ticks at shift_c + k interval_c, k = 0, 1, ...

    Every tick time is computed from k in exact rational arithmetic (the decimal interval and shift, the
    scenario's base step), never accumulated, so an hour of ticks has no drift: a tick that is a whole
    number m of base steps is at the master's own float for that communication point, m * base_step (the
    step ends there exactly), any other at the float nearest to the exact time (the step is split there)."""

    def __init__(self, intervals: list[Fraction], shifts: list[Fraction], base: Fraction):
        self.intervals, self.shifts, self.base = intervals, shifts, base
        self.base_step = float(base)
        self._next = [0] * len(intervals)            # each clock's next tick index k

    def _time(self, c: int, k: int) -> Fraction:
        return self.shifts[c] + k * self.intervals[c]

    def seconds(self, exact_time: Fraction) -> float:
        """The float of a tick time: the master's m * base_step on its grid, else the nearest double."""
        ticks = exact_time / self.base
        return ticks.numerator * self.base_step if ticks.denominator == 1 else float(exact_time)

    def take(self, end: Fraction, after: Fraction | None = None) -> list[tuple[float, list[int]]]:
        """The ticks not taken yet at times <= ``end`` (all > ``after``), in time order, as (time, clocks
        ticking then); a tick at or before ``after`` would be one missed: ValueError."""
        due: dict[Fraction, list[int]] = {}
        for c in range(len(self.intervals)):
            while self._time(c, self._next[c]) <= end:
                t = self._time(c, self._next[c])
                if after is not None and t <= after:
                    raise ValueError(f"clock tick at {float(t)} s lies before the step from {float(after)} s")
                due.setdefault(t, []).append(c)
                self._next[c] += 1
        return [(self.seconds(t), due[t]) for t in sorted(due)]
