"""Resident memory over a long run: does anything accumulate per step?

    .venv/bin/python benchmarks/memory_growth.py [SCENARIO] [--seconds 3600] [--samples 60]

Runs the scenario (default: experiment 1, rendered vision) for the given simulated time
in this process, exactly as `telecosim run` does (streamed recording into a temporary
folder, no plots), and samples the resident set size (VmRSS) as it goes. Prints the RSS
after loading, at every sample, and the growth from the first sample after loading to
the end. Target (issue 7): a 1-hour simulated run grows by less than 50 MB.
"""
from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

from harness import SCENARIOS, with_duration


def rss_mb() -> float:
    """This process's resident set size in MiB (Linux /proc)."""
    text = Path("/proc/self/status").read_text(encoding="utf-8")
    return int(re.search(r"^VmRSS:\s+(\d+) kB", text, re.M).group(1)) / 1024


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario", nargs="?", default=str(SCENARIOS / "experiment1.yaml"))
    p.add_argument("--seconds", type=float, default=3600.0, help="simulated seconds")
    p.add_argument("--samples", type=int, default=60, help="RSS samples over the run")
    args = p.parse_args(argv)
    from telecosim.orchestrator.core.execution import run
    from telecosim.orchestrator.core.observers import Progress
    from telecosim.orchestrator.core.recorder import Recorder, recording_path
    from telecosim.orchestrator.front.runner import in_run_folder, load_scenario

    with tempfile.TemporaryDirectory(prefix="telecosim-memory-") as tmp:
        tmp = Path(tmp)
        scenario = load_scenario(with_duration(Path(args.scenario), args.seconds, tmp))
        out = tmp / "run"
        out.mkdir()
        every = max(1, scenario.duration_ticks // args.samples)
        samples = []          # (simulated s, wall s, RSS MiB)
        wall0 = time.perf_counter()

        def progress(ticks_done):   # called every 1/200 of the run
            if not samples or ticks_done >= samples[-1][0] / scenario.base_step + every:
                samples.append((ticks_done * scenario.base_step, time.perf_counter() - wall0, rss_mb()))
                t, w, m = samples[-1]
                print(f"  t = {t:7.0f} s simulated   {w:7.1f} s wall   RSS {m:7.1f} MiB", flush=True)

        print(f"{Path(args.scenario).name}: {args.seconds:.0f} s simulated; RSS before loading {rss_mb():.1f} MiB",
              flush=True)
        summary = run(in_run_folder(scenario, out), [Recorder(out, scenario), Progress(progress, scenario.duration_ticks)])
        end_rss = rss_mb()
        csv_mb = recording_path(out).stat().st_size / 2**20
    if not summary["completed"]:
        print(f"run failed: {summary['error']}")
        return 1
    first = samples[0]
    print(f"\nsimulated {summary['simulated_time_s']:.0f} s in {summary['wall_time_s']:.0f} s "
          f"(real-time factor {summary['real_time_factor']:.2f}); recording {csv_mb:.0f} MiB on disk")
    print(f"RSS at t = {first[0]:.0f} s: {first[2]:.1f} MiB; at the end: {end_rss:.1f} MiB; "
          f"max {max(s[2] for s in samples):.1f} MiB")
    print(f"growth over the run: {end_rss - first[2]:+.1f} MiB (target < 50 MiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
