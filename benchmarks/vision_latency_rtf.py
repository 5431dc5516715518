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
import tempfile
from pathlib import Path

from harness import ROOT, SCENARIOS, alternate, median, print_table, run_python, with_duration
from speed_vs_baseline import RUNNER

VISION_PARAMETERS = r"(\n  vision:\n(?:    .*\n)*?    parameters: )\{[^}]*\}"
VARIANTS = {"latency 0, whole image": "{save_every: 0, latency_frames: 0, track: false}",
            "defaults (latency 1, tracker)": "{save_every: 0}",
            "defaults + worker 1 (thread)": "{save_every: 0, worker: 1}",
            "defaults + worker 2 (process)": "{save_every: 0, worker: 2}"}


def run_once(scenario: Path, out: Path) -> dict:
    result = run_python(ROOT, RUNNER, scenario, out, "1")
    if not result["completed"]:
        raise SystemExit(f"run of {scenario} did not complete: {result['error']}")
    return result


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenario", type=Path, default=SCENARIOS / "experiment1.yaml")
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
        variants = {name: (lambda r, name=name, k=k: run_once(scenarios[name], Path(tmp) / f"run_{r}_{k}"))
                    for k, name in enumerate(VARIANTS)}
        results = alternate(variants, a.repeats, log=lambda name, r, res: print(
            f"  run {r + 1}: {name}: {res['wall']:.2f} s, {res['rtf']:.2f}x real time, "
            f"vision steps {res['costs'].get('vision', 0.0):.2f} s", flush=True))
    base = median(results[list(VARIANTS)[0]], "wall")
    rows = []
    for name, rs in results.items():
        wall, rtf = median(rs, "wall"), median(rs, "rtf")
        vision = median(rs, lambda r: r["costs"].get("vision", 0.0))
        rows.append([name, f"{wall:.2f} s", f"{rtf:.2f}x", f"{vision:.2f} s", f"{base / wall:.2f}x"])
    print_table(["variant", "wall", "real time", "vision steps", "speed-up"], rows,
                f"{a.scenario.name}, {a.seconds:g} s simulated, medians of {a.repeats} alternating runs:")


if __name__ == "__main__":
    main()
