"""Experiment 1 with the Python units in the C loop or not: whole runs side by side.

    .venv/bin/python benchmarks/native_loop_python_units.py [SCENARIO] [--seconds 10] [--repeats 3]

Runs the scenario (default: scenarios/experiment1.yaml as shipped: rendered images, Vision's
frames in its worker process), its recording (Arrow) and saved frames going into a temporary run
folder, in three variants, alternating run by run:
- ``python``: every tick in the Python loop (``native_loop=False``);
- ``native C units``: only the plain-C units in the C loop (``native_loop_python=False``: the
  loop as before; experiment 1's stretches are then too short and it runs in Python);
- ``all units``: every unit, the Python ones too, in the C loop (the default).
Prints each run, then per variant the median wall time (loading included: from load_scenario to
the end of master.run, as the issue's figure is taken), the median real-time factor, and the
medians of the stepping alone (the master's own wall time, loading excluded), and the median CPU
time of this process (user + system, loading included; Vision's worker process not counted),
which moves less than wall time when other work shares the cores.
Every run's recording must be the same bytes as the first variant's (checked here).
Also the wall time of one C-loop stretch of the ``all units`` runs (median and longest):
a signal during a stretch ends the run when the stretch ends, so that bounds the latency of Ctrl-C.

With ``--profile``: instead, one run of each variant under cProfile, and the own time of the
master's Python (orchestrator/core/execution.py, fmu_loader.py, network.py) and of the C loop's call
(orchestrator/core/native_loop) against the total profiled.

Machines here are shared and noisy: compare the figures of one invocation only.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from harness import SCENARIOS, print_table, rotation, with_duration

VARIANTS = {"python": {"native_loop": False},
            "native C units": {"native_loop_python": False},
            "all units": {}}


STRETCH_WALLS: list[float] = []


def timed_stretches() -> None:
    """Wrap NativeLoop.run to note each stretch's wall time in STRETCH_WALLS."""
    from telecosim.orchestrator.core import native_loop

    def timed(self, n0, n1, run=native_loop.NativeLoop.run):
        t0 = time.perf_counter()
        try:
            return run(self, n0, n1)
        finally:
            STRETCH_WALLS.append(time.perf_counter() - t0)
    native_loop.NativeLoop.run = timed


def one_run(path: Path, folder: Path, options: dict) -> tuple[float, float, float, bytes, dict]:
    """(wall with loading, the master's stepping wall, CPU seconds, the recording's bytes, the native-loop summary)."""
    from telecosim.orchestrator.core import execution as master
    from telecosim.orchestrator.core.recorder import Recorder
    from telecosim.orchestrator.front.runner import in_run_folder, load_scenario
    folder.mkdir()
    t0, cpu0 = time.perf_counter(), time.process_time()
    scenario = load_scenario(path)
    summary = master.run(in_run_folder(scenario, folder), [Recorder(folder, scenario)], **options)
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    if not summary["completed"]:
        raise SystemExit(f"the run failed: {summary['error']}")
    recording = b"".join(p.read_bytes() for p in sorted(folder.glob("signals.*")))
    return wall, summary["wall_time_s"], cpu, recording, summary["native_loop"]


def profiled(path: Path, tmp: Path) -> None:
    """One run of each variant under cProfile: own seconds by file group."""
    import cProfile
    import pstats
    groups = {"master.py + fmu_loader.py + network.py": ("orchestrator/core/execution.py", "orchestrator/fmi/fmu_loader.py",
                                                         "orchestrator/core/network.py"),
              "orchestrator/core/native_loop": ("orchestrator/core/native_loop/",)}
    for name, options in VARIANTS.items():
        profile = cProfile.Profile()
        profile.enable()
        one_run(path, tmp / f"profiled-{name.replace(' ', '_')}", options)
        profile.disable()
        stats = pstats.Stats(profile).stats
        total = sum(v[2] for v in stats.values())
        parts = ", ".join(f"{group} {sum(v[2] for k, v in stats.items() if any(f in k[0] for f in files)):.2f} s"
                          for group, files in groups.items())
        print(f"{name:15s} profiled {total:.2f} s: {parts}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default=str(SCENARIOS / "experiment1.yaml"))
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--profile", action="store_true", help="one cProfile run per variant instead")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="native-python-units-"))
    path = with_duration(Path(args.scenario), args.seconds, tmp)
    if args.profile:
        return profiled(path, tmp)
    walls = {name: [] for name in VARIANTS}
    stepping = {name: [] for name in VARIANTS}
    cpus = {name: [] for name in VARIANTS}
    reference = None
    timed_stretches()
    for r in range(args.repeats):
        for name in rotation(list(VARIANTS), r):
            options = VARIANTS[name]
            counted = len(STRETCH_WALLS)
            wall, step_wall, cpu, recording, native = one_run(path, tmp / f"{r}-{name.replace(' ', '_')}", options)
            reference = reference or recording
            if name != "all units":
                del STRETCH_WALLS[counted:]
            if recording != reference:
                raise SystemExit(f"{name}: the recording differs from the first run's")
            walls[name].append(wall)
            stepping[name].append(step_wall)
            cpus[name].append(cpu)
            print(f"run {r + 1} {name:15s} wall {wall:6.2f} s (stepping {step_wall:6.2f} s, CPU {cpu:6.2f} s), "
                  f"{args.seconds / wall:5.2f}x real time; C loop: {native.get('units', native.get('reason'))}",
                  flush=True)
    rows = []
    for name in VARIANTS:
        wall, step, cpu = (statistics.median(v[name]) for v in (walls, stepping, cpus))
        rows.append([name, f"{wall:.2f} s", f"{args.seconds / wall:.2f}x", f"{step:.2f} s", f"{args.seconds / step:.2f}x",
                     f"{cpu:.2f} s"])
    print_table(["variant", "wall with loading", "real time", "stepping", "real time", "CPU"], rows,
                f"\n{Path(args.scenario).name}, {args.seconds:g} s simulated, median of {args.repeats} alternating runs:")
    if STRETCH_WALLS:
        print(f"C-loop stretches: {len(STRETCH_WALLS)}, wall per stretch median "
              f"{1e3 * statistics.median(STRETCH_WALLS):.1f} ms, longest {1e3 * max(STRETCH_WALLS):.1f} ms")


if __name__ == "__main__":
    main()
