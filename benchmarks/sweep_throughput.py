"""Sweep throughput with 1 and 2 Dask workers (target: 2 workers >= 1.8x on 2 cores).

    .venv/bin/python benchmarks/sweep_throughput.py [--runs 8] [--seconds 60] [--repeats 3]

Runs the same grid of haptic-loop runs with 1 and with 2 workers, alternating, in one
invocation, and prints the median runs per minute and the ratio (cluster start-up included: it is what a user waits for).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from harness import SCENARIOS, alternate, medians, print_table


def timed_sweep(sweep_file: Path, out: Path, workers: int) -> float:
    from telecosim.orchestrator.front.sweep import parse_sweep, run_sweep
    sweep = parse_sweep(sweep_file)
    t0 = time.perf_counter()
    rows = run_sweep(sweep, out, workers=workers, log=lambda *a: None)
    assert all(r["completed"] for r in rows), [r.get("error") for r in rows]
    return time.perf_counter() - t0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=8)
    p.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per run")
    p.add_argument("--repeats", type=int, default=3, help="sweeps per worker count (medians reported)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sweep_file = tmp / "sweep.yaml"
        seeds = ", ".join(str(s) for s in range(args.runs))
        sweep_file.write_text(f"scenario: {SCENARIOS / 'haptic_loop.yaml'}\nduration: {args.seconds}\n"
                              f"axes:\n  seed: [{seeds}]\nmetrics: [passivity.min_margin_J]\n", encoding="utf-8")
        walls = alternate({w: (lambda k, w=w: timed_sweep(sweep_file, tmp / f"w{w}-{k}", w)) for w in (1, 2)},
                          args.repeats, log=lambda w, k, t: print(f"  sweep {k + 1}/{args.repeats}, {w} worker(s): "
                                                                  f"{t:6.1f} s", flush=True))
        times = medians(walls)
    print_table(["workers", "wall", "runs/min"],
                [[str(w), f"{t:.1f} s", f"{60 * args.runs / t:.1f}"] for w, t in times.items()],
                f"{args.runs} runs of {args.seconds} s simulated (haptic loop), local Dask cluster, cluster start "
                f"included, median of {args.repeats}")
    print(f"  speed-up 2 vs 1 workers: {times[1] / times[2]:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
