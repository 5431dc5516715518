"""Haptic loop speed: the Python loop against the native loop, and where a tick's microseconds go.

    .venv/bin/python benchmarks/haptic_loop.py [SCENARIO] [--seconds 20] [--repeats 5] [--profile-ticks 5000]

1. Whole runs of the scenario, alternating Python loop / native loop (``native_loop=False``
   / ``True``), each with the scenario's recording (telecosim.orchestrator.core.recorder.Recorder into a
   temporary folder) and with no observer at all: median wall time (loading excluded), real-time
   factor, µs per tick, and the speed-up.
2. The Python loop's tick taken apart with timers (same calls as Simulation.step_tick): the
   scripted inputs, each unit's set inputs (with the link deliveries) / doStep / get outputs, the
   packets sent, the recorder's row.
3. The native loop's tick taken apart: the C call (every unit, link and row), and what Python does
   per stretch (link state in and out, the scripted samples, handing rows to the recorder).

Machines here are shared and noisy: compare the figures of one invocation only.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from harness import SCENARIOS, alternate, median, print_table, with_duration


def whole_run(path: Path, out: Path | None, native: bool) -> tuple[float, int]:
    """(wall seconds of the stepping, ticks) of one run; the recorder writes into ``out``."""
    from telecosim.orchestrator.core.execution import run
    from telecosim.orchestrator.core.recorder import Recorder
    from telecosim.orchestrator.front.runner import load_scenario
    scenario = load_scenario(path)
    observers = []
    if out is not None:
        out.mkdir()
        observers = [Recorder(out, scenario)]
    loaded = {}

    class Clock:      # starts the clock once the units are loaded (simulation_initialized)
        every = scenario.duration_ticks + 1

        def simulation_initialized(self, view):
            loaded["t"] = time.perf_counter()

        def step_complete(self, view, tick):
            pass

        def simulation_finished(self, view, ticks):
            loaded["end"] = time.perf_counter()

    summary = run(scenario, [Clock(), *observers], native_loop=native)
    assert summary["completed"], summary["error"]
    assert summary["native_loop"]["used"] is native, summary["native_loop"]
    return loaded["end"] - loaded["t"], scenario.duration_ticks


def python_tick_profile(path: Path, ticks: int) -> dict[str, float]:
    """Median µs per tick of each part of the Python loop's tick (Gauss–Seidel order)."""
    from telecosim.orchestrator.core.execution import Simulation
    from telecosim.orchestrator.core.recorder import MemoryRecorder
    from telecosim.orchestrator.front.runner import load_scenario
    from telecosim.orchestrator.core.execution import SimulationView
    scenario = load_scenario(path)
    sim = Simulation(scenario)
    sim.load()
    sampler = MemoryRecorder(scenario)
    sampler.simulation_initialized(SimulationView(sim))
    view = SimulationView(sim)
    parts = defaultdict(list)
    clock = time.perf_counter_ns
    start = clock()
    try:
        for n in range(ticks):
            sim.tick = n
            t0 = clock()
            if sim._scripted:
                sim._sample_scripted(n)
            t1 = clock()
            parts["scripted inputs (+ their sends)"].append(t1 - t0)
            for rt in sim.due(n):
                name = rt.config.name
                a = clock()
                sim._feed_inputs(rt, n)
                b = clock()
                rt.loaded.do_step(n * scenario.base_step, rt.step_size)
                c = clock()
                sim._read_outputs(rt, n * scenario.base_step + rt.step_size)
                d = clock()
                for link, positions in rt.sends:
                    link.send(n, rt.outputs[positions])
                e = clock()
                parts[f"{name}: set inputs (+ link deliveries)"].append(b - a)
                parts[f"{name}: doStep"].append(c - b)
                parts[f"{name}: get outputs + NaN check"].append(d - c)
                parts[f"{name}: packets sent"].append(e - d)
            f = clock()
            if (n + 1) % sampler.every == 0:
                sampler.step_complete(view, n + 1)
            parts["recording: the row (probes, links)"].append(clock() - f)
        whole = (clock() - start) / ticks / 1e3
    finally:
        sim.close()
    return {name: statistics.median(v) / 1e3 for name, v in parts.items()} | {"(whole tick: mean, timers included)": whole}


def native_tick_profile(path: Path, runs: int = 3) -> dict[str, float]:
    """µs per tick of each part of a native-loop run with the scenario's recording (median of runs)."""
    profiles = [native_run_profile(path) for _ in range(runs)]
    return {name: statistics.median(p[name] for p in profiles) for name in profiles[0]}


def native_run_profile(path: Path) -> dict[str, float]:
    """Total µs per tick of each part of one native-loop run with the scenario's recording."""
    from telecosim.orchestrator.core import native_loop
    from telecosim.orchestrator.core.recorder import Recorder
    totals = defaultdict(float)
    originals = {}

    def timed(cls, name, label):
        fn = getattr(cls, name)
        originals[(cls, name)] = fn

        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                totals[label] += time.perf_counter() - t0
        setattr(cls, name, wrapper)

    loop = native_loop.NativeLoop
    timed(loop, "_take_links", "Python: link state into C")
    timed(loop, "_sample_scripted", "Python: scripted samples (batch)")
    timed(loop, "_publish_links", "Python: link state back")
    timed(loop, "run", "(stretch total)")
    timed(Recorder, "keep", "Python: rows to the recorder (keep, incl. writes)")
    if hasattr(Recorder, "keep_rows"):       # the block hand-over, where the recorder has one
        timed(Recorder, "keep_rows", "Python: rows to the recorder (keep_rows, incl. writes)")
    timed(Recorder, "flush", "   the recorder's writes (flush: in keep_rows and at the end)")
    with tempfile.TemporaryDirectory() as tmp:
        try:
            wall, ticks = whole_run(path, Path(tmp) / "run", True)
        finally:
            for (cls, name), fn in originals.items():
                setattr(cls, name, fn)
    stretch = totals.pop("(stretch total)")
    totals = {k: v for k, v in totals.items() if v or "rows to the recorder" not in k}
    python = sum(v for k, v in totals.items() if k.startswith("Python"))
    profile = {"C: units, links, rows (group_run)": stretch - python}
    profile.update(totals)
    profile["outside the stretches (set-up of observers, last write)"] = wall - stretch
    profile["(wall per tick)"] = wall
    return {name: seconds / ticks * 1e6 for name, seconds in profile.items()}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario", nargs="?", default=str(SCENARIOS / "haptic_loop.yaml"))
    p.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--profile-ticks", type=int, default=5000)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = with_duration(Path(args.scenario), args.seconds, tmp)
        variants = {(native, recording): (lambda r, native=native, recording=recording: whole_run(
                        path, tmp / f"run-{r}-{native}-{recording}" if recording else None, native))
                    for native, recording in [(False, True), (True, True), (False, False), (True, False)]}
        runs = alternate(variants, args.repeats)
        walls = {variant: [wall for wall, _ in results] for variant, results in runs.items()}
        ticks = runs[(False, True)][0][1]
        python_parts = python_tick_profile(path, args.profile_ticks)
        whole = python_parts.pop("(whole tick: mean, timers included)")
        native_parts = native_tick_profile(path)
    seconds = args.seconds
    rows = []
    for recording in (True, False):
        py, c = (median(walls[(native, recording)]) for native in (False, True))
        rows.append(["with its recording" if recording else "no observer",
                     f"{py:.3f} s {seconds / py:.1f}x {py / ticks * 1e6:.1f} us",
                     f"{c:.3f} s {seconds / c:.1f}x {c / ticks * 1e6:.1f} us", f"{py / c:.1f}x"])
    print_table(["", "Python loop", "native loop", "speed-up"], rows,
                f"scenario: {Path(args.scenario).name}, {args.seconds} s simulated ({ticks} ticks), {args.repeats} "
                f"alternating runs of each; wall time of the stepping (loading excluded)")
    for native in (False, True):
        for recording in (True, False):
            runs = ", ".join(f"{w:.3f}" for w in walls[(native, recording)])
            print(f"    runs, {'native' if native else 'python'}, {'recording' if recording else 'none'}: {runs}")
    print(f"\nPython loop: median µs per tick of each part ({args.profile_ticks} ticks):")
    for name, us in python_parts.items():
        print(f"  {name:<48} {us:7.2f}")
    print(f"  {'sum of the medians':<48} {sum(python_parts.values()):7.2f}")
    print(f"  {'whole tick: mean, timers included':<48} {whole:7.2f}")
    print("\nNative loop, with the recording: µs per tick of each part (totals / ticks, median of 3 runs):")
    for name, us in native_parts.items():
        print(f"  {name:<48} {us:7.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
