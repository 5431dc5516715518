"""Experiment 1 (rendered images) with the Vision unit as before issue 16 (latency 0, the whole image searched)
against its defaults (one frame of latency, the tracker, the frame computed within the step: worker 0) and the
defaults with the frame computed in a worker thread (worker 1) or in a worker process (worker 2), side by side.

    .venv/bin/python benchmarks/vision_latency_rtf.py [--seconds 10] [--repeats 3] [--scenario scenarios/experiment1.yaml]

Each run is a fresh interpreter on this tree (the runner of speed_vs_baseline.py); the variants alternate and
the script prints the median wall time, the real-time factor and the time spent in the Vision unit's steps
(inputs + doStep + outputs, in the master's thread: with worker 1 or 2 the frame runs in the worker
meanwhile). Wall time includes start-up (the worker process starts at setup).
No frames are saved. Machines here are shared and noisy: only the figures of one invocation compare.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from scenario_copy import with_duration
from speed_vs_baseline import RUNNER

ROOT = Path(__file__).resolve().parents[1]
VISION_PARAMETERS = r"(\n  vision:\n(?:    .*\n)*?    parameters: )\{[^}]*\}"
VARIANTS = {"latency 0, whole image": "{save_every: 0, latency_frames: 0, track: false}",
            "defaults (latency 1, tracker)": "{save_every: 0}",
            "defaults + worker 1 (thread)": "{save_every: 0, worker: 1}",
            "defaults + worker 2 (process)": "{save_every: 0, worker: 2}"}


def run_once(scenario: Path, out: Path) -> dict:
    proc = subprocess.run([sys.executable, "-c", RUNNER, str(ROOT), str(scenario), str(out), "1"],
                          capture_output=True, text=True, cwd=ROOT, encoding="utf-8")
    if proc.returncode:
        raise SystemExit(f"run of {scenario} failed:\n{proc.stderr[-3000:]}")
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    if not result["completed"]:
        raise SystemExit(f"run of {scenario} did not complete: {result['error']}")
    return result


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "experiment1.yaml")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="vision_rtf_") as tmp:
        scenarios = {}
        for k, (name, params) in enumerate(VARIANTS.items()):
            folder = Path(tmp) / f"v{k}"
            folder.mkdir()
            path = with_duration(a.scenario, a.seconds, folder, [(VISION_PARAMETERS, r"\g<1>" + params)])
            if params not in path.read_text(encoding="utf-8"):
                raise SystemExit(f"{a.scenario}: no 'vision: ... parameters: {{...}}' block to replace")
            scenarios[name] = path
        results = {name: [] for name in VARIANTS}
        for r in range(a.repeats):
            order = list(VARIANTS)[r % len(VARIANTS):] + list(VARIANTS)[:r % len(VARIANTS)]   # rotated
            for name in order:
                res = run_once(scenarios[name], Path(tmp) / f"run_{r}_{list(VARIANTS).index(name)}")
                results[name].append(res)
                print(f"  run {r + 1}: {name}: {res['wall']:.2f} s, {res['rtf']:.2f}x real time, "
                      f"vision steps {res['costs'].get('vision', 0.0):.2f} s", flush=True)
    print(f"{a.scenario.name}, {a.seconds:g} s simulated, medians of {a.repeats} alternating runs:")
    base = statistics.median(r["wall"] for r in results[list(VARIANTS)[0]])
    for name, rs in results.items():
        wall = statistics.median(r["wall"] for r in rs)
        rtf = statistics.median(r["rtf"] for r in rs)
        vision = statistics.median(r["costs"].get("vision", 0.0) for r in rs)
        print(f"  {name:36s} wall {wall:6.2f} s  {rtf:.2f}x real time  vision steps {vision:.2f} s  "
              f"speed-up {base / wall:.2f}x")


if __name__ == "__main__":
    main()
