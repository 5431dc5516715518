"""Experiment 1 in two or more trees, fresh processes alternating: medians of wall time and of CPU time.

    .venv/bin/python benchmarks/whole_run_cpu.py TREE TREE [...] [--seconds 10] [--repeats 7]

Each TREE is a folder holding the project at some commit with its FMUs built (a ``git worktree`` and
``telecosim build`` run there); each runs its own ``scenarios/experiment1.yaml`` for ``--seconds``,
recorded as it ships. Besides the wall time (loading included) it prints the CPU time of the master's
process over the run: the master, the links, the recorder and every unit stepped in that process (not
a Vision worker process). On a machine shared with other work the wall time varies by tens of per cent
from run to run; the CPU time of the one process much less, so it shows what a change in that
process's work saves (docs/performance.md, *Robot units' steps*).
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
from pathlib import Path

# One run in a fresh interpreter whose project code is the tree given; prints "wall cpu".
RUNNER = r"""
import os, sys, tempfile, time
from pathlib import Path
root, seconds = sys.argv[1], float(sys.argv[2])
sys.path[:0] = [root, os.path.join(root, "benchmarks")]
os.chdir(root)
from scenario_copy import with_duration
from orchestrator import master
from orchestrator.recorder import Recorder
from orchestrator.runner import in_run_folder, load_scenario
folder = Path(tempfile.mkdtemp())
scenario = load_scenario(with_duration(Path("scenarios/experiment1.yaml"), seconds, folder))
out = folder / "run"
out.mkdir()
wall, cpu = time.perf_counter(), time.process_time()
summary = master.run(in_run_folder(scenario, out), [Recorder(out, scenario)])
wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
if not summary["completed"]:
    raise SystemExit(f"the run did not complete: {summary['error']}")
print(wall, cpu)
"""


def run_once(tree: Path, seconds: float) -> tuple[float, float]:
    proc = subprocess.run([sys.executable, "-c", RUNNER, str(tree), str(seconds)], capture_output=True,
                          text=True, cwd=tree)
    if proc.returncode != 0:
        raise SystemExit(f"run of {tree} failed:\n{proc.stderr[-3000:]}")
    wall, cpu = proc.stdout.strip().splitlines()[-1].split()
    return float(wall), float(cpu)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("trees", nargs="+", type=Path, help="project folders with their FMUs built")
    p.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args(argv)
    for tree in args.trees:
        if not (tree / "scenarios" / "experiment1.yaml").is_file() or not (tree / "build" / "fmus").is_dir():
            raise SystemExit(f"{tree}: expected a project folder with scenarios/experiment1.yaml and built "
                             f"FMUs in build/fmus (run `telecosim build` there)")
    runs = {tree: [] for tree in args.trees}
    for r in range(args.repeats):                 # alternate the trees, each in turn first
        order = args.trees if r % 2 == 0 else args.trees[::-1]
        for tree in order:
            runs[tree].append(run_once(tree, args.seconds))
            wall, cpu = runs[tree][-1]
            print(f"  run {r + 1}/{args.repeats} {tree}: wall {wall:6.2f} s, CPU {cpu:6.2f} s", flush=True)
    print(f"\nexperiment1.yaml, {args.seconds} s simulated, medians of {args.repeats} alternating runs")
    for tree, values in runs.items():
        wall, cpu = (statistics.median(v) for v in zip(*values))
        print(f"  {str(tree):<30} wall {wall:6.2f} s ({args.seconds / wall:.2f}x real time)   "
              f"CPU of the master's process {cpu:6.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
