"""Observers of a run: what watches the master without taking part in the co-simulation.

As in libcosim's observer interface, the master calls each observer

- ``simulation_initialized(view)`` once every unit is initialized (t = 0),
- ``step_complete(view, tick)`` after every ``every`` ticks (``tick`` = ticks done),
- ``simulation_finished(view, ticks_done)`` at the end, whether the run completed or
  not; what it returns (a dict or None) is added to the run summary.

``view`` is the read-only ``master.SimulationView``. The recorders are in
orchestrator/core/recorder.py; the progress reporter and the real-time pacer are here.
"""
from __future__ import annotations

import math
import time

import numpy as np


class Observer:
    """Does nothing; subclasses override what they need."""

    every = 1     # ticks between step_complete calls

    def simulation_initialized(self, view) -> None:
        pass

    def step_complete(self, view, tick: int) -> None:
        pass

    def simulation_finished(self, view, ticks_done: int) -> dict | None:
        return None


class Progress(Observer):
    """Calls ``report(ticks_done)`` about 200 times over a run (a progress bar)."""

    def __init__(self, report, total_ticks: int):
        self.report = report
        self.every = max(1, total_ticks // 200)

    def step_complete(self, view, tick):
        self.report(tick)


class RealtimePacer(Observer):
    """Holds the run to the wall clock at the rate of its fastest unit; measures lateness.

    The run is paced period by period, a period being the step of the fastest unit (the
    1 kHz haptic loop): the ticks inside one period run back to back, and the period's
    work must end by the period's end on the wall clock (its deadline). A period whose
    work ends later is a miss; `lateness` is how far past the deadline it ended (0 if on
    time).

    It busy-waits (one core at 100 %), as haptic loops do: on this machine a sleep
    overshoots by up to milliseconds and the caches go cold while it sleeps, so
    sleeping all but the last 0.5 ms of each period missed 5x as many deadlines
    (benchmarks/realtime_pacing.py; docs/sweeps_and_realtime.md). A smaller SPIN_S
    sleeps the part of the wait longer than it.
    """

    SPIN_S = math.inf

    def __init__(self, period_s: float, periods: int, period_ticks: int = 1):
        self.period = period_s
        self.every = period_ticks
        self.misses: list[float] = []      # lateness of the late periods only: memory grows with misses, not time
        self.start = None
        self.work = np.full(max(int(periods), 0), np.nan, dtype=np.float32)   # each period's work, s (NaN: unmeasured)
        self.resumed = None                # when the last wait ended: the current period's work began

    @classmethod
    def for_scenario(cls, scenario) -> RealtimePacer:
        """Paced per step of the scenario's fastest unit."""
        pace = min(u.step_ticks for u in scenario.units.values())    # ticks per paced period
        return cls(pace * scenario.base_step, scenario.duration_ticks // pace, pace)

    def step_complete(self, view, tick):
        self.wait(tick // self.every - 1)

    def simulation_finished(self, view, ticks_done):
        return {"realtime": self.stats(ticks_done // self.every)}

    def wait(self, k: int) -> None:
        """After the work of period k: hold until its end on the wall clock."""
        now = time.perf_counter()
        if self.resumed is not None and 0 <= k < len(self.work):
            self.work[k] = now - self.resumed
        self.resumed = now
        if self.start is None:
            self.start = now - (k + 1) * self.period     # the first period defines the clock
            return
        deadline = self.start + (k + 1) * self.period
        if now > deadline:
            self.misses.append(now - deadline)
            return
        if deadline - now > self.SPIN_S:
            time.sleep(deadline - now - self.SPIN_S)
        while (now := time.perf_counter()) < deadline:
            pass
        self.resumed = now

    def stats(self, periods_done: int) -> dict:
        misses = np.sort(np.array(self.misses[:periods_done]))
        return {"periods": int(periods_done), "deadline_misses": len(misses),
                "miss_fraction": float(len(misses) / max(periods_done, 1)),
                "max_lateness_ms": float(misses[-1] * 1e3) if len(misses) else 0.0,
                "p99_lateness_ms": percentile_with_zeros(misses, periods_done, 99) * 1e3,
                "period_ms": self.period * 1e3, **self.work_stats(periods_done)}

    def work_stats(self, periods_done: int) -> dict:
        """What the periods' work took (waits excluded): ``work_ms`` (median, p99, max) and ``headroom``, the
        period over the mean work: about the real-time factor this run would have reached unpaced."""
        work = self.work[:periods_done].astype(float)
        work = work[np.isfinite(work)]
        if not len(work):
            return {}
        return {"work_ms": {"median": float(np.median(work) * 1e3), "p99": float(np.percentile(work, 99) * 1e3),
                            "max": float(work.max() * 1e3)},
                "headroom": float(self.period / work.mean()) if work.mean() > 0 else math.inf}


def percentile_with_zeros(late_sorted: np.ndarray, n: int, q: float) -> float:
    """numpy's (linear) percentile of ``n`` values of which all but ``late_sorted`` are 0."""
    if n == 0:
        return 0.0
    zeros = n - len(late_sorted)
    position = q / 100 * (n - 1)
    lo, frac = int(np.floor(position)), position - np.floor(position)

    def value(i):
        return 0.0 if i < zeros else float(late_sorted[i - zeros])
    return value(lo) + frac * (value(min(lo + 1, n - 1)) - value(lo)) if frac else value(lo)
