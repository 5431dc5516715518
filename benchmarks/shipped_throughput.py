"""Throughput of the shipped sweeps and of the campaign: runs per minute, before and after (issue 30).

    .venv/bin/python benchmarks/shipped_throughput.py [--baseline REV] [--sweeps haptic_delay_loss layers_position]
                                                      [--workers 1 2] [--repeats 1] [--campaign]

Each sweep (scenarios/sweeps/<name>.yaml, as shipped) is run as a whole ``telecosim sweep FILE --out DIR
--workers N`` process by the baseline tree (``before``) and by this one (``after``), into a fresh folder each time
(a sweep resumes what a folder holds), with 1 and with 2 local Dask workers; the variants alternate sweep by
sweep (harness.alternate) and the medians are quoted. The wall time is what a user waits for: the cluster's start,
every run (each loads its scenario, runs it into its folder and analyses it, in a worker process that lives
through the sweep) and the sweep's report. Runs per minute = the sweep's runs / that time.
``--campaign`` adds ``telecosim campaign`` (the quick set; one process, no workers) by both trees: its wall
time and the runs it made per minute (counted as they pass through the master core's ``run``).

The children keep their byte-code (benchmarks/startup.py says why). Machines here are shared: only figures of one
invocation compare.
"""
from __future__ import annotations

import argparse
import itertools
import json
import sys
import tempfile
from pathlib import Path


from harness import SCENARIOS, alternate, load_average, medians, print_table, trees as checked_out
from startup import BASELINE, CLI, child_env, timed

SWEEPS = ("haptic_delay_loss", "layers_position")


def sweep_runs(path: Path) -> int:
    """How many runs the sweep file asks for (its grid, times its variants), as the sweep counts them."""
    from telecosim.orchestrator.front.sweep import parse_sweep, run_points
    return len(run_points(parse_sweep(path)))


# The campaign in the process of the tree it is started in, counting its runs (every run goes through the
# master core's run, in memory or into a folder), the count printed last.
CAMPAIGN = r"""
import json, sys
from telecosim.orchestrator.core import execution
runs, run = [0], execution.run
def counted(*args, **kwargs):
    runs[0] += 1
    return run(*args, **kwargs)
execution.run = counted
from telecosim.orchestrator.front.cli import main
code = main(sys.argv[1:])
print(json.dumps({"exit": code, "runs": runs[0]}))
sys.exit(code)
"""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", default=BASELINE, help=f"git revision to compare with (default {BASELINE})")
    p.add_argument("--current", default=None, help="git revision for the other side (default: this working tree)")
    p.add_argument("--sweeps", nargs="+", default=list(SWEEPS), help="names under scenarios/sweeps/")
    p.add_argument("--workers", nargs="+", type=int, default=[1, 2])
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--campaign", action="store_true", help="also the quick campaign (a few minutes a run)")
    args = p.parse_args(argv)
    counts = {name: sweep_runs(SCENARIOS / "sweeps" / f"{name}.yaml") for name in args.sweeps}
    print(f"checking out and building {args.baseline} and {args.current or 'the working tree'} ...", flush=True)
    with (tempfile.TemporaryDirectory(prefix="telecosim-throughput-") as tmp,
          checked_out({"before": args.baseline, "after": args.current}) as trees):
        tmp, fresh = Path(tmp), itertools.count()
        pycache = tmp / "pycache"
        variants = {}
        for name, workers, (label, tree) in itertools.product(args.sweeps, args.workers, trees.items()):
            sweep = f"scenarios/sweeps/{name}.yaml"
            variants[(name, workers, label)] = (lambda k, sweep=sweep, workers=workers, tree=tree: timed(
                [sys.executable, "-c", CLI, "sweep", sweep, "--out", str(tmp / f"sweep-{next(fresh)}"),
                 "--workers", str(workers)], tree, child_env(tree, pycache)))
        if args.campaign:
            for label, tree in trees.items():
                variants[("campaign", 1, label)] = (lambda k, tree=tree: campaign(tree, tmp / f"campaign-{next(fresh)}",
                                                                                   pycache))
        runs = alternate(variants, args.repeats, log=lambda key, k, r: print(
            f"  {k + 1}/{args.repeats} {key[0]:<18} {key[1]} worker(s) {key[2]:<6} {r['wall']:7.1f} s wall", flush=True))
        wall = medians(runs, "wall")
        made = {key: (counts[key[0]] if key[0] in counts else medians({key: runs[key]}, "runs")[key]) for key in runs}
    rows = []
    for name, workers in dict.fromkeys((key[0], key[1]) for key in runs):
        before, after = wall[(name, workers, "before")], wall[(name, workers, "after")]
        n = made[(name, workers, "after")]
        rows.append([name, workers, f"{n:.0f}", f"{before:.1f} s", f"{after:.1f} s", f"{60 * n / before:.1f}",
                     f"{60 * n / after:.1f}", f"{before / after:.2f}x"])
    print_table(["sweep", "workers", "runs", "before", "after", "runs/min before", "runs/min after", "speed-up"],
                rows, f"\nwhole sweeps (cluster start and report included), medians of {args.repeats} (before = "
                      f"{args.baseline}, after = {args.current or 'working tree'}), load average {load_average()}")
    return 0


def campaign(tree: Path, out: Path, pycache: Path) -> dict:
    """One quick campaign by ``tree`` into ``out``: {"wall", "cpu", "runs"}."""
    result = timed([sys.executable, "-c", CAMPAIGN, "campaign", "--out", str(out)], tree, child_env(tree, pycache))
    return {**result, "runs": json.loads(result["stdout"].strip().splitlines()[-1])["runs"]}


if __name__ == "__main__":
    sys.exit(main())
