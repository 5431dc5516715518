"""Deadline misses of the 1 kHz haptic loop paced to wall-clock time.

    .venv/bin/python benchmarks/realtime_pacing.py [--seconds 60] [--compare-sleep]

Runs scenarios/haptic_loop.yaml with real-time pacing and prints how many 1 ms
ticks finished after their deadline, and the lateness distribution. With
--compare-sleep it also runs the pacer sleeping all but the last 0.5 ms of each
wait, for comparison with the default busy-wait. Figures depend on the load of
this shared machine: run it alone.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from harness import SCENARIOS, with_duration


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--compare-sleep", action="store_true", help="also run with a sleeping pacer")
    args = p.parse_args(argv)
    from telecosim.orchestrator.core.observers import RealtimePacer
    modes = [("busy-wait", RealtimePacer.SPIN_S)] + ([("sleep + 0.5 ms spin", 0.0005)] if args.compare_sleep else [])
    for label, spin in modes:
        RealtimePacer.SPIN_S = spin
        paced_run(args.seconds, label)
    return 0


def paced_run(seconds: float, label: str) -> None:
    from telecosim.orchestrator.core.execution import run
    from telecosim.orchestrator.core.observers import RealtimePacer
    from telecosim.orchestrator.core.recorder import Recorder
    from telecosim.orchestrator.front.runner import load_scenario
    with tempfile.TemporaryDirectory() as tmp:
        scenario = load_scenario(with_duration(SCENARIOS / "haptic_loop.yaml", seconds, Path(tmp)))
        out = Path(tmp) / "run"
        out.mkdir()
        summary = run(scenario, [Recorder.for_run(out, scenario, realtime=True),
                                 RealtimePacer.for_scenario(scenario)])
    rt = summary["realtime"]
    print(f"haptic loop paced to wall clock for {seconds} s ({rt['periods']} periods of {rt['period_ms']} ms), "
          f"pacer: {label}")
    print(f"  deadline misses: {rt['deadline_misses']} ({100 * rt['miss_fraction']:.3f} %)")
    print(f"  lateness: p99 {rt['p99_lateness_ms']:.3f} ms, max {rt['max_lateness_ms']:.3f} ms", flush=True)


if __name__ == "__main__":
    sys.exit(main())
