"""Loading time of a run: this tree against a baseline commit, side by side, where the loading goes.

    .venv/bin/python benchmarks/loading_time.py [--baseline a525aee] [--current REF] [--repeats 7]
                                                [--scenario scenarios/experiment1.yaml] [--seconds 0.01]

Each tree (the baseline and, by default, this working tree; ``--current REF`` checks out a commit instead)
is checked out into a temporary git worktree and its FMUs built there (benchmarks/harness.py). Then
the two alternate, each run a fresh interpreter that does what ``telecosim run`` does before the first
tick: import the orchestrator, ``load_scenario`` (parse, check the FMUs are built, resolve), and
``master.run`` of the tree's own copy of the scenario cut to ``--seconds`` (default 0.01 s: 5 robot
steps, so the run is almost all loading and closing). The phases are timed by wrapping the master's
functions; the script prints the median of each phase per tree and their difference.

With ``--seconds 10`` it is the whole-run comparison of issue 16 (``master.run`` including loading,
the real-time factor). ``--parts`` times two parts alone, alternating, medians:

- each Python unit's module imported in a fresh interpreter from its extracted FMU (the after tree's
  build), with the shipped byte-code and with the ``__pycache__`` folders removed (what every load did
  before: the third-party imports are the same in both, the difference is compiling the bundle);
- the Vision worker process started (up to its first answer: the Vision module imported, VisionFrames
  built) and stopped, by each tree's models/frame_pipeline.py, in one process;
- with the after tree's early start (``WorkerProcess``): the worker started, the parent busy (CPU) for 0, 100,
  200 and 300 ms, then ``VisionFrames`` asked for: how long the parent still waits (what loading the other
  units hides of the worker's start-up when a core is free for it).

Machines here are shared: only figures of one invocation compare.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from harness import (alternate, load_average, median, medians, print_table, rotation, run_python, trees as checked_out,
                     with_duration)

BASELINE = "a525aee"   # issue 16 before the loading work

# One run in a fresh interpreter started in the tree to run (harness.run_python); prints the phases as JSON.
PROBE = r"""
import json, sys, time
t_start = time.perf_counter()
from pathlib import Path
scenario, out = Path(sys.argv[1]), Path(sys.argv[2])
from telecosim.orchestrator.core import execution as master
from telecosim.orchestrator.core.recorder import Recorder
from telecosim.orchestrator.front.runner import in_run_folder, load_scenario
phases = {"import orchestrator": time.perf_counter() - t_start}

def timed(owner, name, label):
    original = getattr(owner, name)
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            phases[label] = phases.get(label, 0.0) + time.perf_counter() - t0
    setattr(owner, name, wrapper)

timed(master, "safe_extract", "extract FMUs")
load_unit = master.load_unit
def loading(name, *args):
    unit = load_unit(name, *args)
    kind = "python" if (Path(args[1]) / "resources" / "slavemodule.txt").is_file() else "native"
    timed(unit, "instantiate", f"instantiate {kind} units")
    label = "initialize vision" if name == "vision" else "initialize other units"
    timed(unit, "begin_initialization", label)
    timed(unit, "end_initialization", label)
    return unit
master.load_unit = loading
timed(master.Simulation, "load", "Simulation.load (all of the above)")
timed(master.Simulation, "close", "close units")
timed(Recorder, "simulation_initialized", "recorder start (pyarrow)")
t0 = time.perf_counter()
sc = load_scenario(scenario)
phases["load_scenario"] = time.perf_counter() - t0
out.mkdir()
import resource
t0, c0, k0 = time.perf_counter(), time.process_time(), resource.getrusage(resource.RUSAGE_CHILDREN)
summary = master.run(in_run_folder(sc, out), [Recorder(out, sc)])
phases["master.run"] = time.perf_counter() - t0
k1 = resource.getrusage(resource.RUSAGE_CHILDREN)
phases["master.run: CPU of the process"] = time.process_time() - c0
phases["master.run: CPU of the worker process"] = (k1.ru_utime + k1.ru_stime) - (k0.ru_utime + k0.ru_stime)
print(json.dumps({"completed": summary["completed"], "error": summary["error"], "phases": phases}))
"""

ORDER = ("import orchestrator", "load_scenario", "extract FMUs", "instantiate native units",
         "instantiate python units", "initialize other units", "initialize vision",
         "Simulation.load (all of the above)", "recorder start (pyarrow)", "close units", "master.run",
         "master.run: CPU of the process", "master.run: CPU of the worker process")


def probe(tree: Path, scenario: Path, out: Path) -> dict:
    result = run_python(tree, PROBE, scenario, out)
    if not result["completed"]:
        raise SystemExit(f"run of {tree} did not complete: {result['error']}")
    return result["phases"]


# Started in the FMU's extracted resources folder, which -c puts first on the path, as the FMU's front end does.
IMPORT_PROBE = r"""
import sys, time
t0 = time.perf_counter()
import importlib
importlib.import_module(sys.argv[1])
print(time.perf_counter() - t0)
"""

WORKER_PROBE = r"""
import importlib.util, json, sys, time
import numpy, cv2
root, path = sys.argv[1], sys.argv[2]
settings = dict(mode=1, blur_px=0.8, noise_std=2.0, noise_px=0.3, seed=7, track=True, full_search_every=10,
                occlusion=True, save_every=0, frames_dir="", latency_frames=1)
spec = importlib.util.spec_from_file_location("frame_pipeline_probe", path)
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
times = []
for k in range(3):           # the first start in a process, then two more
    t0 = time.perf_counter()
    pipe = module.ProcessFramePipeline(root, "telecosim.fmus.robot_side.Vision.unit", "VisionFrames", settings, 1)
    t1 = time.perf_counter()
    pipe.discard()
    times.append((t1 - t0, time.perf_counter() - t1))
print(json.dumps(times))
"""


# The after tree's early start (models/frame_pipeline.WorkerProcess): the worker started, the parent busy for a
# while (CPU, as loading the other units keeps it), then the object asked for; how long the parent then waits.
EARLY_PROBE = r"""
import importlib.util, json, sys, time
import numpy, cv2
root, path, delays = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
settings = dict(mode=1, blur_px=0.8, noise_std=2.0, noise_px=0.3, seed=7, track=True, full_search_every=10,
                occlusion=True, save_every=0, frames_dir="", latency_frames=1)
spec = importlib.util.spec_from_file_location("frame_pipeline_probe", path)
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
waits = {}
for delay in delays:
    worker = module.WorkerProcess(root, "telecosim.fmus.robot_side.Vision.unit", label="probe")
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < delay:
        sum(range(1000))
    t1 = time.perf_counter()
    pipe = module.ProcessFramePipeline(root, "telecosim.fmus.robot_side.Vision.unit", "VisionFrames", settings, 1, worker=worker)
    waits[delay] = time.perf_counter() - t1
    pipe.discard()
print(json.dumps(waits))
"""
EARLY_DELAYS = (0.0, 0.1, 0.2, 0.3)


def early_start(tree: Path, root: Path, tmp: Path, repeats: int) -> None:
    """How much of the worker's start-up a busy parent hides, by the after tree's frame_pipeline.py."""
    path = tree / "models" / "frame_pipeline.py"
    if "class WorkerProcess" not in path.read_text(encoding="utf-8"):
        print("\n(the after tree has no WorkerProcess: no early start to time)")
        return
    runs = [run_python(tree, EARLY_PROBE, root, path, json.dumps(EARLY_DELAYS), cwd=tmp, env=os.environ)
            for _ in range(repeats)]
    print(f"\nthe Vision worker started early (the after tree), the parent busy for a while, then VisionFrames asked "
          f"for: the parent's wait, medians of {repeats} fresh processes:")
    for delay in EARLY_DELAYS:
        wait = statistics.median(r[str(delay)] for r in runs)
        print(f"  busy {1000 * delay:4.0f} ms first: waits {1000 * wait:6.0f} ms")


def import_time(resources: Path, module: str) -> float:
    proc = subprocess.run([sys.executable, "-c", IMPORT_PROBE, module], capture_output=True,
                          text=True, cwd=resources, encoding="utf-8")
    if proc.returncode != 0:
        raise SystemExit(f"importing {module} from {resources} failed:\n{proc.stderr[-2000:]}")
    return float(proc.stdout.split()[-1])


def parts(trees: dict, tmp: Path, repeats: int) -> None:
    import shutil
    import zipfile
    units = ("SlaveCell", "Vision", "GripperController", "CameraController", "ForceCues")
    print(f"\neach unit's module imported from its extracted FMU ({trees['after']}), medians of {repeats}:")
    print(f"  {'unit':<18} {'byte-code shipped':>18} {'compiled (before)':>18} {'saved':>8}")
    total = 0.0
    for unit in units:
        folders = {}
        for label in ("shipped", "compiled"):
            folders[label] = tmp / f"{unit}-{label}"
            with zipfile.ZipFile(trees["after"] / "build" / "fmus" / f"{unit}.fmu") as zf:
                zf.extractall(folders[label])
        for cache in list((folders["compiled"] / "resources").rglob("__pycache__")):
            shutil.rmtree(cache)
        times = {"shipped": [], "compiled": []}
        for k in range(repeats):
            for label in rotation(["shipped", "compiled"], k):
                times[label].append(import_time(folders[label] / "resources", f"telecosim.fmus.fmi_python.{unit}.unit"))
        med = {label: statistics.median(v) for label, v in times.items()}
        total += med["compiled"] - med["shipped"]
        print(f"  {unit:<18} {1000 * med['shipped']:15.0f} ms {1000 * med['compiled']:15.0f} ms "
              f"{1000 * (med['compiled'] - med['shipped']):5.0f} ms")
    print(f"  {'all five':<18} {'':>18} {'':>18} {1000 * total:5.0f} ms")
    root = tmp / "Vision-shipped" / "resources"
    runs = alternate({label: (lambda _, label=label: run_python(
        trees[label], WORKER_PROBE, root, trees[label] / "models" / "frame_pipeline.py", cwd=tmp, env=os.environ))
        for label in ("before", "after")}, repeats)
    print(f"\nthe Vision worker process of each tree's models/frame_pipeline.py, started (to its first answer: the "
          f"Vision module imported, VisionFrames built) and stopped; 3 starts in each of {repeats} fresh processes, "
          f"medians:")
    rows = {"first start in a process": lambda r: r[0][0], "later starts": lambda r: r[1][0],
            "stop": lambda r: r[1][1]}
    for what, pick in rows.items():
        b, a = (statistics.median(pick(r) for r in runs[label]) for label in ("before", "after"))
        print(f"  {what:<26} before {1000 * b:6.0f} ms   after {1000 * a:6.0f} ms   {1000 * (a - b):+6.0f} ms")
    early_start(trees["after"], root, tmp, repeats)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", default=BASELINE, help=f"git revision to compare with (default {BASELINE})")
    p.add_argument("--current", default=None, help="git revision for the other side (default: this working tree)")
    p.add_argument("--scenario", default="scenarios/experiment1.yaml", help="relative to each tree")
    p.add_argument("--seconds", type=float, default=0.01, help="simulated seconds per run")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--parts", action="store_true", help="time the bundle imports and the worker start alone")
    args = p.parse_args(argv)
    print(f"checking out and building {args.baseline} and {args.current or 'the working tree'} ...", flush=True)
    with (tempfile.TemporaryDirectory(prefix="telecosim-loading-") as tmp,
          checked_out({"before": args.baseline, "after": args.current}) as trees):
        tmp = Path(tmp)
        if args.parts:
            parts(trees, tmp, args.repeats)
            return 0
        scenarios = {}
        for label, tree in trees.items():
            (tmp / f"{label}-scenario").mkdir()
            scenarios[label] = with_duration(tree / args.scenario, args.seconds, tmp / f"{label}-scenario")
        runs = alternate(
            {label: (lambda k, label=label: probe(trees[label], scenarios[label], tmp / f"{label}{k}"))
             for label in trees}, args.repeats,
            log=lambda label, k, phases: print(f"  run {k + 1}/{args.repeats} {label:<6} load_scenario "
                                               f"{phases['load_scenario']:5.2f} s  master.run "
                                               f"{phases['master.run']:5.2f} s", flush=True))
    rows = []
    for phase in ORDER:
        med = medians(runs, lambda r, phase=phase: r.get(phase, 0.0))
        rows.append([phase, f"{1000 * med['before']:.0f} ms", f"{1000 * med['after']:.0f} ms",
                     f"{1000 * (med['after'] - med['before']):+.0f} ms"])
    print_table(["phase (wall time unless CPU)", "before", "after", "after-before"], rows,
                f"\n{args.scenario}, {args.seconds} s simulated, medians of {args.repeats} alternating fresh processes "
                f"(before = {args.baseline}, after = {args.current or 'working tree'}), load average {load_average()}")
    if args.seconds >= 1:
        for label, rs in runs.items():
            wall = median(rs, "master.run")
            print(f"  {label}: master.run {wall:.2f} s, real-time factor {args.seconds / wall:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
