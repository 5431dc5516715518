"""Experiment 1 speed: this tree against a baseline commit, measured side by side.

    .venv/bin/python benchmarks/speed_vs_baseline.py [--baseline REF] [--seconds 10] [--repeats 3]
                                                     [--scenario scenarios/experiment1.yaml] [--projected]

The baseline (default: the commit before the performance pass of issue 7) is checked out
into a temporary git worktree and its FMUs are built there (benchmarks/harness.py). Runs of the
baseline and of this tree then alternate, each in a fresh process, and the script prints
the median wall time, the real-time factor and their ratio, and for this tree where the
time goes (each unit's share of the run: set inputs + doStep + read outputs; the rest is
the master loop, links and recording). Machines here are shared and noisy: only the
figures of one invocation compare. --projected runs the Vision unit in mode 0
(projected corners instead of rendered images), for comparison.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from harness import ROOT, SCENARIOS, alternate, checkout, medians, print_table, run_python, with_duration

BASELINE = "3f900f3"   # the golden recording's commit: the code before the performance pass

# Runs one scenario in a fresh interpreter started in the tree to run (harness.run_python); prints JSON.
RUNNER = r"""
import json, sys, time
from pathlib import Path
scenario, out, profile = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3] == "1"
from telecosim.orchestrator.core import execution as master
from telecosim.orchestrator.core.recorder import Recorder
try:                                   # this tree: one run path, observers
    from telecosim.orchestrator.front.runner import in_run_folder, load_scenario
    go = lambda sc, out: master.run(in_run_folder(sc, out), [Recorder(out, sc)])   # saved frames go into out
except ImportError:                    # an older tree: the CLI's loader, one recorder
    from telecosim.orchestrator.front.cli import load_scenario
    go = lambda sc, out: master.run(sc, Recorder(out, sc), log=lambda *a: None)
costs = {}
if profile:
    step_unit = master.Simulation.step_unit
    def timed(self, rt, n):
        t0 = time.perf_counter()
        step_unit(self, rt, n)
        costs[rt.config.name] = costs.get(rt.config.name, 0.0) + time.perf_counter() - t0
    master.Simulation.step_unit = timed
    load = master.Simulation.load
    def timed_load(self):
        t0 = time.perf_counter()
        load(self)
        costs["(loading)"] = time.perf_counter() - t0
    master.Simulation.load = timed_load
    try:                               # a tree with the native loop: its stretches as one entry
        from telecosim.orchestrator.core import native_loop
        stretch = native_loop.NativeLoop.run
        def timed_stretch(self, n0, n1):
            t0 = time.perf_counter()
            try:
                return stretch(self, n0, n1)
            finally:
                costs["(native loop)"] = costs.get("(native loop)", 0.0) + time.perf_counter() - t0
        native_loop.NativeLoop.run = timed_stretch
    except ImportError:
        pass
sc = load_scenario(scenario)
out.mkdir()
summary = go(sc, out)
print(json.dumps({"completed": summary["completed"], "error": summary["error"],
                  "wall": summary["wall_time_s"], "rtf": summary["real_time_factor"], "costs": costs}))
"""


def timing_copy(scenario: Path, seconds: float, folder: Path, projected: bool = False) -> Path:
    """No frames to disk while timing (and, if asked, projected corners instead of images)."""
    vision = "save_every: 0, mode: 0" if projected else "save_every: 0"
    return with_duration(scenario, seconds, folder, [(r"save_every: *\d+", vision)])


def run_once(tree: Path, scenario: Path, out: Path, profile: bool) -> dict:
    result = run_python(tree, RUNNER, scenario, out, "1" if profile else "0")
    if not result["completed"]:
        raise SystemExit(f"run of {tree} did not complete: {result['error']}")
    return result


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", default=BASELINE, help=f"git revision to compare with (default {BASELINE})")
    p.add_argument("--scenario", default=str(SCENARIOS / "experiment1.yaml"))
    p.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--projected", action="store_true", help="Vision mode 0 (projected corners) instead of images")
    p.add_argument("--baseline-scenario", action="store_true",
                   help="run the scenario file as the baseline has it (when this tree's copy uses fields the "
                        "baseline does not know)")
    p.add_argument("--own-scenarios", action="store_true",
                   help="each tree runs its own copy of the scenario file: the experiment as each version ships "
                        "it (before/after of the whole product, parameters included)")
    args = p.parse_args(argv)
    print(f"checking out and building the baseline {args.baseline} ...", flush=True)
    with tempfile.TemporaryDirectory(prefix="telecosim-bench-") as tmp, checkout(args.baseline) as baseline:
        tmp = Path(tmp)
        source = Path(args.scenario)
        if args.baseline_scenario:
            source = baseline / source.resolve().relative_to(ROOT)
        scenario = timing_copy(source, args.seconds, tmp, args.projected)
        scenarios = {"baseline": scenario, "current": scenario}
        if args.own_scenarios:
            for label, tree in (("baseline", baseline), ("current", ROOT)):
                folder = tmp / f"{label}-scenario"
                folder.mkdir()
                scenarios[label] = timing_copy(tree / Path(args.scenario).resolve().relative_to(ROOT),
                                               args.seconds, folder, args.projected)
        trees = {"baseline": baseline, "current": ROOT}
        results = alternate(
            {label: (lambda k, label=label: run_once(trees[label], scenarios[label], tmp / f"{label}{k}", False))
             for label in trees}, args.repeats,
            log=lambda label, k, r: print(f"  run {k + 1}/{args.repeats} {label:<8} wall {r['wall']:6.2f} s  "
                                          f"real-time factor {r['rtf']:5.2f}", flush=True))
        profiled = run_once(ROOT, scenarios["current"], tmp / "profiled", profile=True)
    wall = medians(results, "wall")
    has_vision = "fmu: Vision" in Path(args.scenario).read_text(encoding="utf-8")
    vision = (" (projected corners)" if args.projected else " (rendered images)") if has_vision else ""
    print_table(["tree", "wall", "real-time factor"],
                [[label, f"{wall[label]:.2f} s", f"{args.seconds / wall[label]:.2f}"] for label in ("baseline", "current")],
                f"\n{Path(args.scenario).name}{vision}, {args.seconds} s simulated, median of {args.repeats} "
                f"alternating runs (wall time includes loading the FMUs)")
    print(f"  speed-up (baseline wall / current wall): {wall['baseline'] / wall['current']:.2f}x")
    rest = profiled["wall"] - sum(profiled["costs"].values())
    shares = sorted(profiled["costs"].items(), key=lambda kv: -kv[1]) + [("the rest (master loop, links, recording)", rest)]
    print_table(["unit", "time", "share"],
                [[name, f"{seconds:.2f} s", f"{100 * seconds / profiled['wall']:.1f} %"] for name, seconds in shares],
                f"\nwhere the time goes (this tree, one profiled run of {profiled['wall']:.2f} s):")
    return 0


if __name__ == "__main__":
    sys.exit(main())
