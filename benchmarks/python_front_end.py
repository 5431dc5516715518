"""The per-call cost of the Python units' front end: its fast path against pythonfmu's path.

    .venv/bin/python benchmarks/python_front_end.py [--calls 2000] [--repeats 5] [--steps 300]
                                                    [--check] [--plans [--base REF]]
    .venv/bin/python benchmarks/python_front_end.py --whole-run 10 [--runs 3]

Loads experiment 1 (projected corners: no camera frames needed) twice in the Python loop, once
with TELECOSIM_PYTHON_FAST_PATH=0 (every FMI call: fmus/fmi_python/export_shim.c -> pythonfmu's C++ ->
PyUnit.get_real / set_real / do_step) and once with the fast path (export_shim.c -> PyUnit's
_pyunit_fast_get / _pyunit_fast_set / do_step directly, memoryviews over the master's arrays),
steps both 0.2 s so that every unit holds real values, then for each Python-backed unit times,
alternating between the two paths, medians in µs per call, the FMI calls the master makes:
  - set inputs: the unit's Real input block (the master's one fmi2SetReal per step),
  - get outputs: its Real output block (one fmi2GetReal per step),
  - one scalar got: the fixed cost of any call,
  - none got: fmi2GetReal of no value reference (it returns at once: the ctypes call alone),
  - get Integer / get Boolean: its Integer and Boolean output blocks (also read every step),
  - fmi2DoStep (call by call, alternating), beside the unit's own do_step called from Python
    (in a loop of its own after them).
``--check`` also compares what the two paths get, value for value, before and after a set.
``--whole-run SECONDS --runs N``: instead, experiment 1 as shipped (rendered images, Vision in its
worker process), SECONDS simulated, N fresh processes per path, alternating: medians of the wall
time (loading included, as benchmarks/run_probe.py measures it) and of the CPU time (the process and its
children: the one figure a loaded machine does not blur much).
``--plans`` adds the earlier comparison of PyUnit's get_real/set_real of REF (default: the
commit before the plans) with this tree's, on pythonfmu's path (where those methods run),
swapped in and out of the live instances.
"""
from __future__ import annotations

import argparse
import gc
import importlib.util
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from harness import SCENARIOS, alternate, median, print_table, source_at, with_duration

BASE = "e22240c"      # the tree before the get/set plans of issue 16


def old_methods(ref: str) -> dict:
    """PyUnit.get_real / set_real as they were at ``ref``."""
    source = source_at(ref, "fmus/fmi_python/pyunit.py")
    path = Path(tempfile.mkdtemp()) / "old_pyunit.py"
    path.write_text(source, encoding="utf-8")
    spec = importlib.util.spec_from_file_location("old_pyunit", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["old_pyunit"] = module
    spec.loader.exec_module(module)
    return {name: module.PyUnit.__dict__[name] for name in ("get_real", "set_real")}


def is_pyunit(obj) -> bool:
    try:
        return any(c.__name__ == "PyUnit" for c in type(obj).__mro__) and hasattr(obj, "instance_name")
    except Exception:  # noqa: BLE001 — gc holds every kind of object
        return False


class Classes:
    """setattr on every PyUnit class object of the process (each FMU may import its own copy)."""

    def __init__(self, classes):
        self.classes = classes

    def __setattr__(self, name, value):
        if name == "classes":
            return object.__setattr__(self, name, value)
        for cls in self.classes:
            setattr(cls, name, value)


def timed(fn, calls: int) -> float:
    t0 = time.perf_counter_ns()
    for _ in range(calls):
        fn()
    return (time.perf_counter_ns() - t0) / calls / 1e3


FAST_PATH_ENV = "TELECOSIM_PYTHON_FAST_PATH"
PATHS = ("pythonfmu", "fast")


def loaded(path: Path, fast: bool):
    """The scenario loaded with the fast path on or off (read at each fmi2Instantiate), stepped
    0.2 s; with its PyUnit instances (name -> instance: those this load created)."""
    from telecosim.orchestrator.core.execution import Simulation
    from telecosim.orchestrator.front.runner import load_scenario
    before = {id(o) for o in gc.get_objects() if is_pyunit(o)}
    saved = os.environ.get(FAST_PATH_ENV)
    os.environ[FAST_PATH_ENV] = "1" if fast else "0"
    try:
        sim = Simulation(load_scenario(path))
        sim.load()
    finally:
        if saved is None:
            del os.environ[FAST_PATH_ENV]
        else:
            os.environ[FAST_PATH_ENV] = saved
    for n in range(int(0.2 / sim.scenario.base_step)):
        sim.step_tick(n)
    instances = {o.instance_name: o for o in gc.get_objects() if is_pyunit(o) and id(o) not in before}
    return sim, instances


def calls_of(rt) -> dict:
    """The FMI calls the master makes on one unit: case -> (scalars, function)."""
    real_in = next((g.block for g in rt.inputs if g.block.type == "Real"), None)
    cases = {}
    if real_in is not None:
        cases["set inputs"] = (real_in.n, real_in.write)
    if rt.real_block is not None:
        cases["get outputs"] = (rt.real_block.n, rt.real_block.read)
        one = rt.loaded.block("Real", [rt.real_block.vr[0]])
        cases["one scalar got"] = (1, one.read)
        cases["none got"] = (0, rt.loaded.block("Real", []).read)   # nvr = 0: the call alone
    for block, _ in rt.out_blocks:            # the Integer and Boolean outputs, read every step too
        cases[f"get {block.type}"] = (block.n, block.read)
    return cases


def compare_calls(units: dict, calls: int, repeats: int) -> dict:
    """(unit, case) -> (scalars, median µs on pythonfmu's path, on the fast path), alternating."""
    results = {}
    for name, rts in units.items():
        cases = {path: calls_of(rt) for path, rt in zip(PATHS, rts)}
        for case, (n, _) in cases["fast"].items():
            runs = {path: [] for path in PATHS}
            for r in range(repeats):
                for path in PATHS if r % 2 == 0 else PATHS[::-1]:
                    runs[path].append(timed(cases[path][case][1], calls))
            results[(name, case)] = (n, *(statistics.median(runs[path]) for path in PATHS))
    return results


def compare_steps(units: dict, instances: dict, steps: int) -> dict:
    """unit -> (median µs of fmi2DoStep on pythonfmu's path, on the fast path, alternating call by
    call; then of the fast instance's own do_step called from Python, in a loop of its own: called
    between its FMI steps it would change what they do, e.g. the Vision unit's frame pipeline)."""
    out = {}
    for name, rts in units.items():
        h, t = rts[0].step_size, 0.2
        times = [[], [], []]
        for k in range(steps):
            for which in ((0, 1) if k % 2 == 0 else (1, 0)):
                t0 = time.perf_counter_ns()
                rts[which].loaded.do_step(t, h)
                times[which].append(time.perf_counter_ns() - t0)
            t += h
        unit = instances["fast"][name]
        for k in range(steps):
            t0 = time.perf_counter_ns()
            unit.do_step(t, h)
            times[2].append(time.perf_counter_ns() - t0)
            t += h
        out[name] = tuple(statistics.median(x) / 1e3 for x in times)
    return out


def check_paths(units: dict) -> None:
    """Both paths get the same outputs, bit for bit, before and after a set of the same inputs."""
    for name, rts in units.items():
        cases = {path: calls_of(rt) for path, rt in zip(PATHS, rts)}
        if "get outputs" not in cases["fast"]:
            continue
        got = {path: cases[path]["get outputs"][1]().tobytes() for path in PATHS}
        assert got["pythonfmu"] == got["fast"], name
        if "set inputs" in cases["fast"]:
            for path in PATHS:
                cases[path]["set inputs"][1]()
            after = {path: cases[path]["get outputs"][1]().tobytes() for path in PATHS}
            assert after["pythonfmu"] == after["fast"], name
        print(f"  {name}: both paths get the same {cases['fast']['get outputs'][0]} outputs"
              f"{', and the same after a set' if 'set inputs' in cases['fast'] else ''}")


def one_run(seconds: float) -> None:
    """The child of --whole-run: experiment 1 as shipped for ``seconds``; prints wall and CPU seconds."""
    import resource
    from telecosim.orchestrator.core import execution as master
    from telecosim.orchestrator.core.recorder import Recorder
    from telecosim.orchestrator.front.runner import in_run_folder, load_scenario
    folder = Path(tempfile.mkdtemp())
    scenario = load_scenario(with_duration(SCENARIOS / "experiment1.yaml", seconds, folder))
    out = folder / "run"
    out.mkdir()
    t0 = time.perf_counter()
    master.run(in_run_folder(scenario, out), [Recorder(out, scenario)])
    wall = time.perf_counter() - t0
    cpu = sum(getattr(resource.getrusage(who), f) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
              for f in ("ru_utime", "ru_stime"))
    print(f"{wall} {cpu}")


def whole_run(seconds: float, runs: int) -> None:
    """Experiment 1 in fresh processes, alternating pythonfmu's path and the fast path: medians."""
    def run(path: str) -> tuple[float, float]:
        env = dict(os.environ, **{FAST_PATH_ENV: "1" if path == "fast" else "0"})
        done = subprocess.run([sys.executable, __file__, "--one-run", str(seconds)], env=env, check=True,
                              capture_output=True, text=True, encoding="utf-8")
        wall, cpu = map(float, done.stdout.split()[-2:])
        return wall, cpu

    got = alternate({path: (lambda _, path=path: run(path)) for path in PATHS}, runs,
                    log=lambda path, _, r: print(f"  {path:<10} wall {r[0]:6.2f} s ({seconds / r[0]:.2f}x real time), "
                                                 f"CPU {r[1]:6.2f} s", flush=True))
    rows = [[path, f"{median(got[path], 0):.2f} s", f"{seconds / median(got[path], 0):.2f}x", f"{median(got[path], 1):.2f} s"]
            for path in PATHS]
    print_table(["path", "wall (loading included)", "real time", "CPU"], rows,
                f"experiment 1 as shipped, {seconds:g} s simulated, median of {runs} fresh processes per path:")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--whole-run", type=float, metavar="SECONDS")
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--one-run", type=float, help=argparse.SUPPRESS)
    p.add_argument("--calls", type=int, default=2000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--steps", type=int, default=300, help="steps of each unit for the doStep comparison")
    p.add_argument("--check", action="store_true")
    p.add_argument("--plans", action="store_true", help="also PyUnit's get/set of --base against this tree's")
    p.add_argument("--base", default=BASE)
    args = p.parse_args(argv)
    if args.one_run:
        return one_run(args.one_run) or 0
    if args.whole_run:
        return whole_run(args.whole_run, args.runs) or 0
    tmp = Path(tempfile.mkdtemp())
    # Vision: projected corners, within the step (worker 0): a front-end cost, not a frame pipeline's
    path = with_duration(SCENARIOS / "experiment1.yaml", 1.0, tmp,
                         [(r"parameters: \{save_every: 150, frames_dir: frames[^}]*\}", "parameters: {save_every: 0, mode: 0}")])
    if "parameters: {save_every: 0, mode: 0}" not in path.read_text(encoding="utf-8"):
        raise SystemExit("scenarios/experiment1.yaml: the Vision parameters changed; update the substitution here")
    sims, instances = {}, {}
    try:
        for which in PATHS:
            sims[which], instances[which] = loaded(path, which == "fast")
        names = [n for n, rt in sims["fast"].units.items() if n in instances["fast"]]
        units = {n: (sims["pythonfmu"].units[n], sims["fast"].units[n]) for n in names}
        if args.check:
            check_paths(units)
        calls = compare_calls(units, args.calls, args.repeats)
        steps = compare_steps(units, instances, args.steps)
        plans = plans_comparison(sims["pythonfmu"], instances["pythonfmu"], args) if args.plans else None
    finally:
        for sim in sims.values():
            sim.close()
    print(f"{len(units)} Python units. µs per FMI call as the master makes it, median of {args.repeats} x "
          f"{args.calls} calls, alternating: pythonfmu = {FAST_PATH_ENV}=0, fast = the front end's fast path")
    print(f"  {'unit':<10}{'call':<17}{'scalars':>8}{'pythonfmu':>11}{'fast':>9}{'ratio':>8}")
    for (unit, case), (n, slow, fast) in calls.items():
        print(f"  {unit:<10}{case:<17}{n:>8}{slow:11.2f}{fast:9.2f}{slow / fast:8.2f}")
    total = {path: sum(r[1 + k] for (u, c), r in calls.items() if c not in ("one scalar got", "none got"))
             for k, path in enumerate(PATHS)}
    print(f"  the sets and gets of every Python unit, one step each: pythonfmu {total['pythonfmu']:.1f} µs, "
          f"fast {total['fast']:.1f} µs")
    print(f"\nµs per step, median of {args.steps} steps: fmi2DoStep on each path (alternating call by call), and "
          "the unit's own do_step called from Python (after them)")
    print(f"  {'unit':<10}{'pythonfmu':>11}{'fast':>9}{'do_step':>9}{'front end: pythonfmu':>22}{'fast':>7}")
    for unit, (slow, fast, direct) in steps.items():
        print(f"  {unit:<10}{slow:11.1f}{fast:9.1f}{direct:9.1f}{slow - direct:22.1f}{fast - direct:7.1f}")
    if plans is not None:
        print_plans(plans, args)
    return 0


def plans_comparison(sim, instances: dict, args) -> dict:
    """PyUnit's get_real/set_real of ``args.base`` against this tree's, through pythonfmu's path
    (the FMI calls) and called from Python, swapped in and out of the live instances."""
    old = old_methods(args.base)
    classes = {next(c for c in type(o).__mro__ if c.__name__ == "PyUnit") for o in instances.values()}
    PyUnit = Classes(classes)
    new = {name: next(iter(classes)).__dict__[name] for name in ("get_real", "set_real")}
    results = {}
    try:
        for rt in [rt for rt in sim.units.values() if rt.config.name in instances]:
            unit = instances[rt.config.name]
            cases = {case: fn for case, (_, fn) in calls_of(rt).items()}
            in_vrs = [int(v) for v in next((g.block.vr for g in rt.inputs if g.block.type == "Real"), [])]
            out_vrs = [int(v) for v in rt.real_block.vr] if rt.real_block is not None else []
            in_values = unit.get_real(in_vrs)
            if in_vrs:
                cases["PyUnit.set_real"] = lambda u=unit, v=in_vrs, x=in_values: u.set_real(v, x)
            if out_vrs:
                cases["PyUnit.get_real"] = lambda u=unit, v=out_vrs: u.get_real(v)
            sizes = {"set inputs": len(in_vrs), "get outputs": len(out_vrs), "one scalar got": 1,
                     "PyUnit.set_real": len(in_vrs), "PyUnit.get_real": len(out_vrs)}
            for case, fn in cases.items():
                runs = {"old": [], "new": []}
                for r in range(args.repeats):
                    for label, methods in (("old", old), ("new", new)) if r % 2 == 0 else (("new", new), ("old", old)):
                        for name, method in methods.items():
                            setattr(PyUnit, name, method)
                        runs[label].append(timed(fn, args.calls))
                results[(rt.config.name, case)] = (sizes[case], *(statistics.median(runs[k]) for k in ("old", "new")))
    finally:
        for name, method in new.items():
            setattr(PyUnit, name, method)
    return results


def print_plans(results: dict, args) -> None:
    print(f"\nµs per call on pythonfmu's path, median of {args.repeats} x {args.calls} calls, "
          f"old = PyUnit of {args.base}, new = this tree")
    print("  (the FMI calls as the master makes them; PyUnit.*: the Python method alone, called from Python)")
    print(f"  {'unit':<10}{'call':<17}{'scalars':>8}{'old':>9}{'new':>9}{'ratio':>8}")
    for (unit, case), (n, o, w) in results.items():
        print(f"  {unit:<10}{case:<17}{n:>8}{o:9.2f}{w:9.2f}{o / w:8.2f}")


if __name__ == "__main__":
    sys.exit(main())
