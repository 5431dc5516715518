"""Experiment 1 with rendered images, paced to the wall clock: one process against the split run.

    .venv/bin/python benchmarks/split_realtime.py [--duration 60] [--only single|split] [--rt-priority N]

With ``--rt-priority N`` a third run repeats the split with the haptic side SCHED_FIFO at priority N
(needs root or CAP_SYS_NICE).

Runs, back to back on the same machine, (1) ``run --realtime`` in one process (every unit in one thread)
and (2) the split run in real time (the haptic side in one process, the robot side in another, over UDP
on 127.0.0.1; each paces itself; the haptic side never waits). Prints, per run and side, the 1 ms (haptic)
and 2 ms (robot) periods that ended after their deadline, the lateness p99 and max, and what the robot
side's lateness did to the age of the cue f that the haptic side holds (``net.downlink.pspm.f.age``,
sampled every 10 ms). The load average before and after is printed too: on a shared machine other work
takes cores away and every figure gets worse. docs/split.md quotes the results.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from harness import SCENARIOS, load_average
from telecosim.orchestrator.core.recorder import load_signals
from telecosim.orchestrator.front.runner import load_scenario, run_to_folder
from telecosim.orchestrator.split.run import run_split_to_folder

AGE = "net.downlink.pspm.f.age"


def _scenario(duration: float):
    raw = {"extends": "experiment1.yaml", "name": "experiment1_realtime_bench", "duration": duration}
    return load_scenario(raw, origin=SCENARIOS / "experiment1_realtime_bench.yaml")


def _rt_line(label: str, rt: dict) -> str:
    return (f"{label:<22} {rt['deadline_misses']:>7} / {rt['periods']:<7} {100 * rt['miss_fraction']:7.2f} %"
            f"  p99 {rt['p99_lateness_ms']:8.3f} ms  max {rt['max_lateness_ms']:9.3f} ms")


def _ages(run_dir: Path) -> str:
    columns, data = load_signals(run_dir)
    if AGE not in columns or not len(data):
        return "n/a"
    age = data[:, columns.index(AGE)] * 1e3
    return f"cue age at the haptic side: median {np.median(age):.1f} ms, p99 {np.percentile(age, 99):.1f} ms, max {age.max():.1f} ms"


def run_single(scenario, out: Path) -> dict:
    meta = run_to_folder(scenario, out, ["benchmark"], realtime=True, plots=False)
    print(_rt_line("single process", meta["realtime"]), flush=True)
    print(f"{'':<22} {_ages(out)}; real-time factor {meta['real_time_factor']:.3f}", flush=True)
    return meta


def run_split(scenario, out: Path, rt_priority=None, pin=None, peer_timeout=10.0) -> dict:
    meta = run_split_to_folder(scenario, out, ["benchmark"], realtime=True, plots=False, rt_priority=rt_priority,
                               pin=pin, peer_timeout=peer_timeout)
    if not meta["completed"]:
        print(f"split run failed: {meta['error']}", flush=True)
    for side, res in meta["split"]["sides"].items():
        if res.get("realtime"):
            print(_rt_line(f"split, {side} side", res["realtime"]) + f"  {res.get('scheduling', {})}", flush=True)
    net = meta["split"]["network"]
    for name, st in net.items():
        lat = st["latency_ms"] or {}
        print(f"{'':<22} {name}: transport latency p99 {lat.get('p99', 0):.3f} ms, max {lat.get('max', 0):.3f} ms; "
              f"late {st['late']} (max {st['late_max_ms']:.1f} ms), lost {st['lost']}, reordered {st['reordered']}",
              flush=True)
    print(f"{'':<22} {_ages(out)}", flush=True)
    return meta


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=60.0)
    p.add_argument("--only", choices=("single", "split"))
    p.add_argument("--rt-priority", type=int)
    p.add_argument("--no-pin", action="store_true")
    p.add_argument("--peer-timeout", type=float, default=10.0,
                   help="a side silent this long has stalled (a loaded machine can hold the robot side for seconds)")
    args = p.parse_args(argv)
    scenario = _scenario(args.duration)
    print(f"experiment 1, rendered images, {args.duration:g} s paced; {os.cpu_count()} CPUs; "
          f"load average before {load_average()}", flush=True)
    with tempfile.TemporaryDirectory(prefix="split-bench-") as tmp:
        if args.only != "split":
            (Path(tmp) / "single").mkdir()
            run_single(scenario, Path(tmp) / "single")
        if args.only != "single":
            (Path(tmp) / "split").mkdir()
            run_split(scenario, Path(tmp) / "split", None, False if args.no_pin else None, args.peer_timeout)
            if args.rt_priority:
                print(f"-- split again, the haptic side SCHED_FIFO {args.rt_priority}:", flush=True)
                (Path(tmp) / "split_fifo").mkdir()
                run_split(scenario, Path(tmp) / "split_fifo", args.rt_priority, False if args.no_pin else None,
                          args.peer_timeout)
    print(f"load average after {load_average()}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
