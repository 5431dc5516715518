"""One run of experiment 1 as it ships, taken apart: wall time, loading, stepping, CPU of the master's process
and of its children (the Vision worker with ``worker: 2``).

    .venv/bin/python benchmarks/run_probe.py [--seconds 10] [--set mode=0 --set render_regions=false]
                                             [--tree DIR] [--profile]

``--set NAME=VALUE`` adds a Vision parameter (mode=0: projected corners, no images). ``--tree DIR`` runs the
project code and FMUs of another checkout (its ``build/`` must be built), to compare trees in turn.
``--profile`` prints the 35 most expensive functions under cProfile (it slows the master's process, not the
worker). A single run on a shared machine is noisy: run it several times, alternate, compare medians.
"""
from __future__ import annotations

import argparse
import cProfile
import pstats
import resource
import sys
import tempfile
import time
from pathlib import Path

from harness import ROOT, rerun_in, runs_code_of, with_duration


def parse(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a Vision parameter")
    p.add_argument("--tree", type=Path, default=ROOT, help="the checkout whose code and build/ run")
    p.add_argument("--profile", action="store_true")
    return p.parse_args(argv)


def vision_substitutions(settings):
    """(pattern, replacement) pairs for harness.with_duration: the parameters go into the Vision unit's mapping."""
    extra = []
    for item in settings:
        name, sep, value = item.partition("=")
        if not sep or not name.isidentifier():
            raise SystemExit(f"--set {item!r}: expected NAME=VALUE")
        extra.append(f"{name}: {value}")
    return [(r"worker: 2}", "worker: 2, " + ", ".join(extra) + "}")] if extra else []


def main(argv=None):
    args = parse(argv)
    args.tree = args.tree.resolve()
    if not runs_code_of(args.tree):           # another checkout: this script again, on that tree's code
        return rerun_in(args.tree, __file__, [*(sys.argv[1:] if argv is None else argv), "--tree", str(args.tree)])
    from telecosim.orchestrator.core import execution as master
    from telecosim.orchestrator.core.recorder import Recorder
    from telecosim.orchestrator.front.runner import in_run_folder, load_scenario

    folder = Path(tempfile.mkdtemp(prefix="run_probe-"))
    text_path = with_duration(args.tree / "scenarios" / "experiment1.yaml", args.seconds, folder,
                              vision_substitutions(args.set))
    if args.set and "worker: 2," not in text_path.read_text(encoding="utf-8"):
        raise SystemExit(f"{text_path}: the Vision unit's 'worker: 2}}' was not found, --set cannot apply")
    scenario = load_scenario(text_path)
    out = folder / "run"
    out.mkdir()
    loading = {}
    load = master.Simulation.load

    def timed_load(self):
        t0 = time.perf_counter()
        load(self)
        loading["s"] = time.perf_counter() - t0

    master.Simulation.load = timed_load
    profiler = cProfile.Profile() if args.profile else None
    cpu0, wall0 = time.process_time(), time.perf_counter()
    if profiler:
        profiler.enable()
    summary = master.run(in_run_folder(scenario, out), [Recorder(out, scenario)])
    if profiler:
        profiler.disable()
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    step = wall - loading.get("s", 0.0)
    print(f"wall {wall:.2f} s ({args.seconds / wall:.2f}x real time), loading {loading.get('s', 0.0):.2f} s, "
          f"stepping {step:.2f} s ({args.seconds / step:.2f}x), CPU master {cpu:.2f} s, "
          f"children {children.ru_utime + children.ru_stime:.2f} s, completed {summary['completed']} "
          f"(the code and build of {args.tree})")
    if profiler:
        pstats.Stats(profiler).sort_stats("tottime").print_stats(35)
    return 0 if summary["completed"] else 1


if __name__ == "__main__":
    sys.exit(main())
