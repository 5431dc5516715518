"""``python -m telecosim.orchestrator.split run|validate SCENARIO``: a split run from the command line.

    python -m telecosim.orchestrator.split validate SCENARIO [--sides operator=a,b robot=c,d]
    python -m telecosim.orchestrator.split run SCENARIO [--out DIR] [--realtime] [--sides ...] [--peer-timeout S] [--no-plots]
        [--device HOST:PORT [--device-timeout S]] [--rt-priority N | --nice N (with --realtime)] [--no-pin]

Exit codes as ``telecosim``: 0 success, 1 the run failed (the message names the side and why), 2 bad input
(including a cut that would need a zero-delay exchange).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from telecosim.errors import EXIT_BAD_INPUT, EXIT_OK, EXIT_RUN_FAILED, TelecosimError
from telecosim.orchestrator.core import interrupts
from telecosim.orchestrator.split import options


def print_summary(scenario, run_dir, meta) -> None:
    state = "completed" if meta["completed"] else "INCOMPLETE"
    print(f"{scenario.name} (split): {state} — {meta['simulated_time_s']:.3f} s simulated in "
          f"{meta['wall_time_s']:.2f} s (real-time factor {meta['real_time_factor']:.2f})")
    if meta.get("error"):
        print(f"  error: {meta['error']}")
    for side, res in meta["split"]["sides"].items():
        line = f"  side {side}: {', '.join(res.get('units') or []) or '(scripted inputs only)'}"
        rt = res.get("realtime")
        if rt:
            line += (f"; real time: {rt['deadline_misses']} of {rt['periods']} periods ({rt['period_ms']:.3g} ms) late "
                     f"({100 * rt['miss_fraction']:.2f} %), lateness p99 {rt['p99_lateness_ms']:.3f} ms, "
                     f"max {rt['max_lateness_ms']:.3f} ms")
        print(line)
    for name, st in meta["channels"].items():
        net = meta["split"]["network"].get(name)
        extra = ""
        if net:
            lat = net["latency_ms"] or {}
            extra = (f"; transport: lost {net['lost']}, reordered {net['reordered']}, late {net['late']}, "
                     f"latency p99 {lat.get('p99', 0):.3f} ms")
        print(f"  link {name}: sent {st['sent']}, delivered {st['delivered']}, lost {st['lost']}, "
              f"max age {st['max_age_s'] * 1e3:.1f} ms{extra}")
    for name, result in meta.get("summary", {}).items():
        print(f"  {name}: " + ", ".join(f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}"
                                       for k, v in result.items()))
    print(f"  results: {run_dir}")


def main(argv=None) -> int:
    from telecosim.orchestrator.core.recorder import new_run_dir
    from telecosim.orchestrator.core.loading import load_scenario
    from telecosim.orchestrator.split.plan import plan_split
    from telecosim.orchestrator.split.run import device_scenario, run_split_to_folder

    p = argparse.ArgumentParser(prog="python -m telecosim.orchestrator.split", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    v = sub.add_parser("validate")
    v.add_argument("scenario")
    v.add_argument("--sides", nargs="+", metavar="SIDE=UNIT,UNIT",
                   help="the two sides and their units (default: the scenario's sides:, else inferred)")
    r = sub.add_parser("run")
    r.add_argument("scenario")
    r.add_argument("--out")
    r.add_argument("--runs-dir", default="runs")
    r.add_argument("--realtime", action="store_true", help="each side paces itself; none waits")
    r.add_argument("--no-plots", action="store_true")
    options.add_run_options(r)
    args = p.parse_args(argv)
    try:
        with interrupts.handled():
            if args.command == "validate":
                plan = plan_split(load_scenario(args.scenario, log=print), options.sides(args.sides))
                print("\n".join(plan.describe()))
                return EXIT_OK
            kwargs = options.run_options(args)              # before anything is read or written
            scenario = load_scenario(args.scenario, log=print)
            plan_split(device_scenario(scenario, kwargs.get("device")), kwargs["sides"], args.realtime)
            try:
                run_dir = new_run_dir(Path(args.runs_dir), scenario.name, Path(args.out) if args.out else None)
            except (FileExistsError, OSError) as e:
                print(f"telecosim: error: {e}", file=sys.stderr)
                return EXIT_BAD_INPUT
            meta = run_split_to_folder(scenario, run_dir, sys.argv, plots=not args.no_plots, **kwargs)
            print_summary(scenario, run_dir, meta)
            if not meta["completed"]:
                print(f"telecosim: error: split run failed: {meta['error']}", file=sys.stderr)
            return EXIT_OK if meta["completed"] else EXIT_RUN_FAILED
    except KeyboardInterrupt as e:
        print(f"telecosim: error: {interrupts.reason(e)}: stopped", file=sys.stderr)
        return EXIT_RUN_FAILED
    except TelecosimError as e:
        print(f"telecosim: error: {e}", file=sys.stderr)
        return e.exit_code


if __name__ == "__main__":
    sys.exit(main())
