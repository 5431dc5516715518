"""Experiment 1 in two or more trees, fresh processes alternating: medians of wall time and of CPU time.

    .venv/bin/python benchmarks/whole_run_cpu.py TREE TREE [...] [--seconds 10] [--repeats 7] [--units]

Each TREE is a folder holding the project at some commit with its FMUs built (a ``git worktree`` and
``telecosim build`` run there); each runs its own ``scenarios/experiment1.yaml`` for ``--seconds``,
recorded as it ships. Besides the wall time (loading included) it prints the CPU time of the master's
process over the run: the master, the links, the recorder and every unit stepped in that process (not
a Vision worker process). On a machine shared with other work the wall time varies by tens of per cent
from run to run; the CPU time of the one process much less, so it shows what a change in that
process's work saves (docs/performance.md, *Where the time goes now*). With ``--units`` each unit's own
time is measured too (the master's ``step_unit`` for it timed: set its inputs, ``fmi2DoStep``, read its
outputs), and its median printed per tree; such runs step every tick in Python (``native_loop=False``):
in the C loop, which now steps the Python units too, no ``step_unit`` is called.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from harness import alternate, median, print_table, run_python, with_duration

# One run in a fresh interpreter started in the tree to run (harness.run_python), of the tree's scenario
# copied with the run's duration; prints [wall, cpu, {unit: seconds in its step_unit}] (with units = 1).
RUNNER = r"""
import json, sys, time
from pathlib import Path
path, out, units = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3] == "1"
from telecosim.orchestrator.core import execution as master
from telecosim.orchestrator.core.recorder import Recorder
from telecosim.orchestrator.front.runner import in_run_folder, load_scenario
costs = {}
if units:
    step_unit = master.Simulation.step_unit
    def timed(self, rt, n):
        t0 = time.perf_counter()
        step_unit(self, rt, n)
        costs[rt.config.name] = costs.get(rt.config.name, 0.0) + time.perf_counter() - t0
    master.Simulation.step_unit = timed
scenario = load_scenario(path)
out.mkdir()
wall, cpu = time.perf_counter(), time.process_time()
summary = master.run(in_run_folder(scenario, out), [Recorder(out, scenario)], native_loop=not units)
wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
if not summary["completed"]:
    raise SystemExit(f"the run did not complete: {summary['error']}")
print(json.dumps([wall, cpu, costs]))
"""


def run_once(tree: Path, seconds: float, units: bool, folder: Path) -> tuple[float, float, dict]:
    folder.mkdir()
    path = with_duration(tree / "scenarios" / "experiment1.yaml", seconds, folder)
    wall, cpu, costs = run_python(tree, RUNNER, path, folder / "run", "1" if units else "0")
    return wall, cpu, costs


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("trees", nargs="+", type=Path, help="project folders with their FMUs built")
    p.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--units", action="store_true", help="also time each unit's step (set, doStep, get)")
    args = p.parse_args(argv)
    for tree in args.trees:
        if not (tree / "scenarios" / "experiment1.yaml").is_file() or not (tree / "build" / "fmus").is_dir():
            raise SystemExit(f"{tree}: expected a project folder with scenarios/experiment1.yaml and built "
                             f"FMUs in build/fmus (run `telecosim build` there)")
    with tempfile.TemporaryDirectory(prefix="telecosim-cpu-") as tmp:
        variants = {tree: (lambda r, k=k, tree=tree: run_once(tree, args.seconds, args.units, Path(tmp) / f"{k}-{r}"))
                    for k, tree in enumerate(args.trees)}
        runs = alternate(variants, args.repeats, log=lambda tree, r, res: print(
            f"  run {r + 1}/{args.repeats} {tree}: wall {res[0]:6.2f} s, CPU {res[1]:6.2f} s", flush=True))
    rows = []
    for tree, values in runs.items():
        wall, cpu = median(values, 0), median(values, 1)
        rows.append([str(tree), f"{wall:.2f} s", f"{args.seconds / wall:.2f}x", f"{cpu:.2f} s"])
    print_table(["tree", "wall", "real time", "CPU of the master's process"], rows,
                f"\nexperiment1.yaml, {args.seconds} s simulated, medians of {args.repeats} alternating runs")
    if args.units:
        names = sorted({name for values in runs.values() for v in values for name in v[2]})
        print_table(["unit", *(str(tree) for tree in runs)],
                    [[name, *(f"{median(values, lambda v: v[2].get(name, 0.0)):.3f}" for values in runs.values())]
                     for name in names],
                    "\neach unit's step_unit (set inputs, doStep, read outputs), median s per run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
