"""Experiment 1 with rendered images, paced to the wall clock: one process against the split run.

    .venv/bin/python benchmarks/split_realtime.py [--duration 60] [--only single|split] [--rt-priority N]
                                                  [--unpaced | --only unpaced] [--baseline REV [--repeats K]]

With ``--rt-priority N`` a third run repeats the split with the haptic side SCHED_FIFO at priority N (the
robot side at N - 1, its Vision worker at N - 2; needs root or CAP_SYS_NICE).

Runs, back to back on the same machine, (1) ``run --realtime`` in one process (every unit in one thread)
and (2) the split run in real time (the haptic side in one process, the robot side in another, over UDP
on 127.0.0.1; each paces itself; the haptic side never waits). Prints, per run and side, the 1 ms (haptic)
and 2 ms (robot) periods that ended after their deadline, the lateness p99 and max, what each period's
work took (waits excluded) and the headroom (the period over the mean work: about the real-time factor
the side would reach unpaced), and what the robot side's lateness did to the age of the cue f that the
haptic side holds (``net.downlink.pspm.f.age``, sampled every 10 ms). The load average before and after
is printed too: on a shared machine other work takes cores away and every figure gets worse.

``--unpaced``: the split as fast as it can (exact mode) first. Experiment 1's ideal network cannot be split
exactly (a zero-delay exchange), so both channels get a 100 ms delay there, which only changes what the
robot side computes on, not how much; the robot side's real-time factor of its loop (its loading excluded).

``--baseline REV``: the same split runs with the code of git revision REV too (checked out and built in a
temporary worktree), in turn with this tree's, ``--repeats`` rounds (the order rotating), then both side by
side in one table. docs/split.md quotes the results.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from harness import RERUN_ENV, SCENARIOS, checkout, load_average, print_table, rerun_in, rotation, runs_code_of
from telecosim.orchestrator.core.recorder import load_signals
from telecosim.orchestrator.front.runner import load_scenario, run_to_folder
from telecosim.orchestrator.split.run import run_split_to_folder

AGE = "net.downlink.pspm.f.age"


def _scenario(duration: float, delay: float | None = None):
    raw = {"extends": "experiment1.yaml", "name": "experiment1_realtime_bench", "duration": duration}
    if delay is not None:
        raw["channels"] = {"uplink": {"delay": delay}, "downlink": {"delay": delay}}
    return load_scenario(raw, origin=SCENARIOS / "experiment1_realtime_bench.yaml")


def _rt_line(label: str, rt: dict) -> str:
    line = (f"{label:<22} {rt['deadline_misses']:>7} / {rt['periods']:<7} {100 * rt['miss_fraction']:7.2f} %"
            f"  p99 {rt['p99_lateness_ms']:8.3f} ms  max {rt['max_lateness_ms']:9.3f} ms")
    if "work_ms" in rt:
        work = rt["work_ms"]
        line += (f"  work median {work['median']:.3f} / p99 {work['p99']:.3f} / max {work['max']:.2f} ms,"
                 f" headroom {rt['headroom']:.2f}x")
    return line


def _ages(run_dir: Path) -> dict | None:
    columns, data = load_signals(run_dir)
    if AGE not in columns or not len(data):
        return None
    age = data[:, columns.index(AGE)] * 1e3
    return {"median": float(np.median(age)), "p99": float(np.percentile(age, 99)), "max": float(age.max())}


def _age_text(age: dict | None) -> str:
    return "n/a" if age is None else (f"cue age at the haptic side: median {age['median']:.1f} ms, "
                                      f"p99 {age['p99']:.1f} ms, max {age['max']:.1f} ms")


def run_single(scenario, out: Path) -> dict:
    meta = run_to_folder(scenario, out, ["benchmark"], realtime=True, plots=False)
    age = _ages(out)
    print(_rt_line("single process", meta["realtime"]), flush=True)
    print(f"{'':<22} {_age_text(age)}; real-time factor {meta['real_time_factor']:.3f}", flush=True)
    return {"run": "single process", "haptic": meta["realtime"], "robot": None, "age": age}


def run_split(scenario, out: Path, rt_priority=None, pin=None, peer_timeout=10.0, label="split") -> dict:
    meta = run_split_to_folder(scenario, out, ["benchmark"], realtime=True, plots=False, rt_priority=rt_priority,
                               pin=pin, peer_timeout=peer_timeout)
    if not meta["completed"]:
        print(f"split run failed: {meta['error']}", flush=True)
    for side, res in meta["split"]["sides"].items():
        if res.get("realtime"):
            print(_rt_line(f"split, {side} side", res["realtime"]) + f"  {res.get('scheduling', {})}", flush=True)
    net = meta["split"]["network"]
    for name, st in net.items():
        lat = st["latency_ms"] or {}
        print(f"{'':<22} {name}: transport latency p99 {lat.get('p99', 0):.3f} ms, max {lat.get('max', 0):.3f} ms; "
              f"late {st['late']} (max {st['late_max_ms']:.1f} ms), lost {st['lost']}, reordered {st['reordered']}",
              flush=True)
    age = _ages(out)
    print(f"{'':<22} {_age_text(age)}", flush=True)
    sides = meta["split"]["sides"]
    return {"run": label, "haptic": sides.get("operator", {}).get("realtime"),
            "robot": sides.get("robot", {}).get("realtime"), "age": age, "completed": meta["completed"]}


def run_unpaced(duration: float, out: Path) -> dict:
    """The split as fast as it can (exact mode; both channels 100 ms): the robot side's real-time factors."""
    meta = run_split_to_folder(_scenario(duration, delay=0.1), out, ["benchmark"], plots=False)
    robot = meta["split"]["sides"]["robot"]
    loop = robot.get("stepping_real_time_factor")        # this tree: the loop alone (older trees: n/a)
    print(f"{'split, unpaced':<22} robot side: {duration:g} s in {robot['wall_time_s']:.2f} s with its loading "
          f"(real-time factor {robot['real_time_factor']:.3f}); its loop alone "
          + (f"{robot['stepping_wall_s']:.2f} s, real-time factor {loop:.3f}" if loop else "n/a"), flush=True)
    return {"run": "split, unpaced", "robot_rtf": robot["real_time_factor"], "robot_loop_rtf": loop}


def measure(args, tmp: Path) -> list[dict]:
    """Every run the options ask for, in this process (this interpreter's code), one record each."""
    scenario = _scenario(args.duration)
    pin = False if args.no_pin else None
    records = []
    if args.unpaced or args.only == "unpaced":
        (tmp / "unpaced").mkdir()
        records.append(run_unpaced(args.duration, tmp / "unpaced"))
    if args.only in (None, "single"):
        (tmp / "single").mkdir()
        records.append(run_single(scenario, tmp / "single"))
    if args.only in (None, "split"):
        (tmp / "split").mkdir()
        records.append(run_split(scenario, tmp / "split", None, pin, args.peer_timeout, "split, busy-wait"))
        if args.rt_priority:
            print(f"-- split again, the haptic side SCHED_FIFO {args.rt_priority}:", flush=True)
            (tmp / "split_fifo").mkdir()
            records.append(run_split(scenario, tmp / "split_fifo", args.rt_priority, pin, args.peer_timeout,
                                     f"split, SCHED_FIFO {args.rt_priority}"))
    return records


def _cell(rt: dict | None) -> str:
    if not rt:
        return "-"
    return f"{100 * rt['miss_fraction']:.2f} %, {rt['p99_lateness_ms']:.3f} / {rt['max_lateness_ms']:.1f} ms"


def print_side_by_side(results: dict[str, list[list[dict]]]) -> None:
    """One row per run, tree and round: late periods (%, p99 / max lateness) of each side, cue age, headroom."""
    rows = []
    for tree, rounds in results.items():
        for r, records in enumerate(rounds):
            for rec in records:
                if "robot_rtf" in rec:
                    loop = rec["robot_loop_rtf"]
                    rows.append([f"{rec['run']} ({tree}, round {r + 1})", "-", "-", "-",
                                 f"{rec['robot_rtf']:.3f}x with loading" + (f", {loop:.3f}x loop" if loop else "")])
                    continue
                age = rec["age"]
                rows.append([f"{rec['run']} ({tree}, round {r + 1})", _cell(rec["haptic"]), _cell(rec["robot"]),
                             "-" if age is None else f"{age['median']:.0f} / {age['p99']:.0f} / {age['max']:.0f} ms",
                             f"{rec['robot']['headroom']:.2f}x" if rec["robot"] and "headroom" in rec["robot"]
                             else "-"])
    rows.sort(key=lambda row: row[0])
    print_table(["run", "haptic side: late, p99 / max", "robot side: late, p99 / max", "cue age med / p99 / max",
                 "robot headroom"], rows, "side by side")


def _child_argv(args) -> list[str]:
    """This invocation's runs, for a child running another tree's code."""
    out = ["--duration", str(args.duration), "--peer-timeout", str(args.peer_timeout)]
    out += ["--only", args.only] if args.only else []
    out += ["--rt-priority", str(args.rt_priority)] if args.rt_priority else []
    return out + ["--no-pin"] * args.no_pin + ["--unpaced"] * args.unpaced


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=60.0)
    p.add_argument("--only", choices=("single", "split", "unpaced"))
    p.add_argument("--rt-priority", type=int)
    p.add_argument("--no-pin", action="store_true")
    p.add_argument("--peer-timeout", type=float, default=10.0,
                   help="a side silent this long has stalled (a loaded machine can hold the robot side for seconds)")
    p.add_argument("--unpaced", action="store_true", help="first the split as fast as it can (exact mode)")
    p.add_argument("--baseline", metavar="REV", help="the same runs with git revision REV's code too, in turn")
    p.add_argument("--repeats", type=int, default=1, help="with --baseline: rounds of both trees")
    p.add_argument("--json", type=Path, help=argparse.SUPPRESS)      # a baseline child: its records, as JSON
    args = p.parse_args(argv)
    if os.environ.get(RERUN_ENV) and not runs_code_of(Path(os.environ[RERUN_ENV])):
        raise SystemExit(f"{os.environ[RERUN_ENV]}: this child does not run that tree's code")
    print(f"experiment 1, rendered images, {args.duration:g} s paced; {os.cpu_count()} CPUs; "
          f"load average before {load_average()}", flush=True)
    with tempfile.TemporaryDirectory(prefix="split-bench-") as tmp:
        if not args.baseline:
            records = measure(args, Path(tmp))
            if args.json:
                args.json.write_text(json.dumps(records), encoding="utf-8")
        else:
            child_argv = _child_argv(args)
            results = {args.baseline: [], "this tree": []}
            with checkout(args.baseline) as tree:
                for r in range(args.repeats):
                    for label in rotation(list(results), r):
                        print(f"== {label}, round {r + 1}; load average {load_average()}", flush=True)
                        folder = Path(tmp) / f"{len(results[label])}_{'base' if label != 'this tree' else 'this'}"
                        folder.mkdir()
                        if label == "this tree":
                            results[label].append(measure(args, folder))
                            continue
                        out = folder / "records.json"
                        code = rerun_in(tree, __file__, [*child_argv, "--json", str(out)])
                        results[label].append(json.loads(out.read_text(encoding="utf-8")) if code == 0 else [])
            print_side_by_side(results)
    print(f"load average after {load_average()}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
