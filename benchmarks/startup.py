"""Start-up: a short run as a whole process against a bare interpreter's start and against libcosim (issue 30).

    .venv/bin/python benchmarks/startup.py [--baseline REV] [--repeats 9] [--plots] [--phases] [--no-libcosim]
                                           [--cache-off]

Each figure is the median over fresh processes, timed from the parent (wall clock from the start to the exit;
CPU: the child's user + system time), the variants alternating run by run (harness.alternate):

- ``bare``: ``python -c "import numpy"``, the interpreter's own start (the target's unit);
- ``run``: ``telecosim run scenarios/haptic_loop.yaml --no-plots --quiet`` (20 s simulated; its run folder with
  the recording, the summary and the metadata), by the baseline tree (``before``) and this one (``after``);
- ``validate``: ``telecosim validate`` of the same scenario, by both;
- ``libcosim``: tests/export/libcosim_driver.py running, in libcosim, the SSP this tree exports of the same
  system (``telecosim export``'s, network channels as FMUs) for 20 s, observing the signals the scenario
  records (if libcosimpy is installed);
- with ``--plots``: ``telecosim run`` drawing the scenario's plots too (matplotlib: a cost of the plots, not of
  the start);
- with ``--cache-off``: this tree's run and validate with ``TELECOSIM_FMU_CACHE=0`` (every FMU's description read
  and checked, every FMU extracted into a temporary folder, as by a first run: docs/orchestrator.md, "Caches"),
  in the phases too.

The targets (issue 30): the run in at most 3x the bare start, and no slower than libcosim.
``--phases`` adds, for both trees, the phases of one run in the process (medians: the imports, the scenario
loaded with the build's check and the descriptions, the units loaded, the simulation, the results), those of
one validate (the CLI's imports, the command's, the scenario loaded, the checks), and the costliest top-level
imports of each (``python -X importtime``).

Byte-code: a user's interpreter keeps the compiled modules (__pycache__); a shell with
PYTHONDONTWRITEBYTECODE set, as some here are, compiles every module edited since from source on every start.
The children therefore run with their byte-code cached under one temporary PYTHONPYCACHEPREFIX, warmed by a
first run of each variant that is not counted (which also fills each tree's FMU caches, as a user's first run). Machines here are shared: only figures of one invocation compare.
"""
from __future__ import annotations

import argparse
import importlib.util
import itertools
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from harness import (ROOT, alternate, load_average, medians, print_table, run_python, trees as checked_out,
                     tree_env)

BASELINE = "af73cad"   # issue 30 before the start-up work
SCENARIO = "scenarios/haptic_loop.yaml"
SECONDS = 20.0
STEP = 0.001
TARGET_RATIO = 3.0
CLI = "import sys; from telecosim.orchestrator.front.cli import main; sys.exit(main(sys.argv[1:]))"
DRIVER = ROOT / "tests" / "export" / "libcosim_driver.py"


# ------------------------------------------------------------------------------------- one process

def child_env(tree: Path, pycache: Path) -> dict:
    """The environment of a child running ``tree``'s code with its byte-code cached (module docstring)."""
    env = tree_env(tree, PYTHONPYCACHEPREFIX=str(pycache))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def timed(argv: list[str], cwd: Path, env: dict) -> dict:
    """{"wall", "cpu", "stdout"} of one process, from its start to its exit; a failure ends the benchmark with its
    stderr."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, encoding="utf-8")
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, argv))} (in {cwd}) failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall": wall, "cpu": cpu, "stdout": proc.stdout}


CACHE_OFF = {"TELECOSIM_FMU_CACHE": "0"}
OFF = "after, cache off"


def configurations(trees: dict, cache_off: bool) -> dict:
    """{label: (tree, extra environment)}: each tree as it is, and with ``cache_off`` this one without FMU caches."""
    out = {label: (tree, {}) for label, tree in trees.items()}
    if cache_off:
        out[OFF] = (trees["after"], CACHE_OFF)
    return out


def variants(configs: dict, tmp: Path, pycache: Path, plots: bool, ssp: tuple | None) -> dict:
    """{label: function of the round}: each starts one process (a run into a fresh folder each time)."""
    out, fresh = {}, itertools.count()
    after = configs["after"][0]

    def bare(k):
        return timed([sys.executable, "-c", "import numpy"], tmp, child_env(after, pycache))
    out["bare: python -c 'import numpy'"] = bare
    for label, (tree, extra) in configs.items():
        env = {**child_env(tree, pycache), **extra}

        def run(k, tree=tree, env=env, label=label, extra=("--no-plots",), kind="run"):
            folder = tmp / f"{kind}-{label}-{next(fresh)}"
            return timed([sys.executable, "-c", CLI, "run", SCENARIO, "--out", str(folder), "--quiet", *extra],
                         tree, env)
        out[f"run --no-plots ({label})"] = run
        out[f"validate ({label})"] = (lambda k, tree=tree, env=env:
                                      timed([sys.executable, "-c", CLI, "validate", SCENARIO], tree, env))
        if plots:
            out[f"run with plots ({label})"] = (lambda k, run=run: run(k, extra=(), kind="plots"))
    if ssp is not None:
        path, labels = ssp
        out["libcosim (the exported SSP)"] = (lambda k: timed(
            [sys.executable, str(DRIVER), str(path), str(SECONDS), str(STEP), *labels], tmp,
            child_env(after, pycache)))
    return out


# ------------------------------------------------------------------------------------- libcosim

def exported_system(tmp: Path) -> tuple[Path, list[str]] | None:
    """(the SSP this tree exports of the haptic loop, the recorded signals' columns), None without libcosimpy."""
    if importlib.util.find_spec("libcosimpy") is None:
        print("libcosimpy is not installed: no libcosim comparison (pip install 'telecosim[test]')")
        return None
    from telecosim.orchestrator.fmi.export import export
    from telecosim.orchestrator.front.runner import load_scenario
    scenario = load_scenario(ROOT / SCENARIO)
    columns = [c for port in scenario.record for c in port.columns]
    ssp = export([], tmp / "export", ROOT / SCENARIO, network_fmus=True, log=None).ssp.path
    return ssp, columns


# ------------------------------------------------------------------------------------- phases

# The phases of one command in the process of the tree it is started in, marked where each tree has the same
# names: the marks and the timed parts (PROBE_HEAD), the command's own (RUN_PHASES, VALIDATE_PHASES), the table
# of their times (PROBE_TAIL).
PROBE_HEAD = r"""
import json, sys, time
t_start, c_start = time.perf_counter(), time.process_time()
marks = []
def mark(label):
    marks.append((label, time.perf_counter(), time.process_time()))
from pathlib import Path
import numpy
mark("import numpy")
def after(owner, name, label):
    original = getattr(owner, name)
    def wrapper(*args, **kwargs):
        result = original(*args, **kwargs)
        mark(label)
        return result
    setattr(owner, name, wrapper)
def before(owner, name, label):
    original = getattr(owner, name)
    def wrapper(*args, **kwargs):
        mark(label)
        return original(*args, **kwargs)
    setattr(owner, name, wrapper)
spent = {}
def inside(owner, name, label):
    original = getattr(owner, name, None)
    if original is None:                      # an older tree without this part
        return
    def wrapper(*args, **kwargs):
        t, c = time.perf_counter(), time.process_time()
        try:
            return original(*args, **kwargs)
        finally:
            total = spent.setdefault(label, [0.0, 0.0])
            total[0] += time.perf_counter() - t
            total[1] += time.process_time() - c
    setattr(owner, name, wrapper)
"""

RUN_PHASES = r"""
from telecosim.orchestrator.front import cli
cli.build_parser()
from telecosim.orchestrator.front import runner
from telecosim.orchestrator.core import execution
mark("import the CLI and the core")
from telecosim.orchestrator.core import loading, resolve
inside(loading, "build_project_units", "  of which: the build's check (build_project_units)")
inside(resolve, "read_interface", "  of which: the FMUs' descriptions (read_interface)")
inside(execution.Simulation, "_open", "  of which: the FMUs extracted and opened (Simulation._open)")
after(runner, "base_metadata", "metadata started (versions, platform, FMU digests)")
after(execution.Simulation, "load", "units loaded (extracted, instantiated)")
before(runner, "write_results", "simulated (recorder started, stepped, closed)")
scenario = runner.load_scenario(sys.argv[1])
mark("scenario loaded (parsed, build checked, resolved)")
out = Path(sys.argv[2]); out.mkdir()
meta = runner.run_to_folder(scenario, out, [], plots=False, video=True, video_note=lambda line: None)
mark("results (summary, video check, metadata)")
assert meta["completed"], meta["error"]
"""

# validate through the command line itself (its own imports are what is measured), its output discarded
VALIDATE_PHASES = r"""
import contextlib, io
from telecosim.orchestrator.front import cli
mark("import the CLI")
from telecosim.orchestrator.core import loading, resolve
inside(loading, "build_project_units", "  of which: the build's check (build_project_units)")
inside(resolve, "read_interface", "  of which: the FMUs' descriptions (read_interface)")
before(loading, "load_scenario", "the command's imports (parser, loading, checks)")
after(loading, "load_scenario", "scenario loaded (parsed, build checked, resolved)")
with contextlib.redirect_stdout(io.StringIO()):
    code = cli.main(["validate", sys.argv[1]])
assert code == 0, code
mark("checks (warnings, the split's plan) printed")
"""

PROBE_TAIL = r"""
phases, last = {}, (t_start, c_start)
for label, t, c in marks:
    phases[label] = [t - last[0], c - last[1]]
    last = (t, c)
phases["total in the process"] = [last[0] - t_start, last[1] - c_start]
within = {"scenario loaded": ("check", "descriptions"), "units loaded": ("extracted",)}   # each phase, its parts
ordered = {}
for label, value in phases.items():
    ordered[label] = value
    ordered.update((k, v) for k, v in spent.items() if any(w in k for w in within.get(label.split(" (")[0], ())))
print(json.dumps(ordered))
"""
PROBES = {"run": PROBE_HEAD + RUN_PHASES + PROBE_TAIL, "validate": PROBE_HEAD + VALIDATE_PHASES + PROBE_TAIL}


def phase_table(configs: dict, tmp: Path, pycache: Path, repeats: int) -> None:
    """For the run and for validate: the phases in the process (medians), each tree side by side, and the costliest
    top-level imports of each tree's command."""
    for command, probe in PROBES.items():
        runs = alternate({label: (lambda k, label=label, tree=tree, extra=extra: run_python(
            tree, probe, ROOT / SCENARIO, tmp / f"phases-{command}-{label}-{k}".replace(" ", "_").replace(",", ""),
            env={**child_env(tree, pycache), **extra}))
            for label, (tree, extra) in configs.items()}, repeats)
        names = list(dict.fromkeys(name for label in configs for name in runs[label][0]))
        rows = []
        for name in names:
            wall = medians(runs, lambda r, name=name: r.get(name, [0.0, 0.0])[0])
            cpu = medians(runs, lambda r, name=name: r.get(name, [0.0, 0.0])[1])
            rows.append([name] + [f"{1000 * wall[label]:.0f} / {1000 * cpu[label]:.0f} ms" for label in configs])
        what = "run (--no-plots)" if command == "run" else command
        print_table(["phase (wall / CPU)", *configs], rows,
                    f"\nthe phases of one {what} in its process ({SCENARIO}), medians of {repeats}, "
                    f"load average {load_average()}")
    for command, argv in (("run", ["run", SCENARIO, "--no-plots", "--quiet", "--out"]),
                          ("validate", ["validate", SCENARIO])):
        for label, (tree, extra) in configs.items():
            if extra:
                continue
            print(f"\ncostliest top-level imports of {command} ({label}, python -X importtime, one process):")
            for name, us in top_imports(tree, argv, tmp / f"importtime-{command}-{label}", pycache):
                print(f"  {name:<48} {us / 1000:6.1f} ms")


def top_imports(tree: Path, argv: list[str], out: Path, pycache: Path, count: int = 14) -> list[tuple[str, int]]:
    """The top-level imports of one command (``argv``; one ending in ``--out`` is given ``out``) by cumulative
    time (µs), costliest first."""
    argv = [*argv, str(out)] if argv[-1] == "--out" else argv
    proc = subprocess.run([sys.executable, "-X", "importtime", "-c", CLI, *argv], cwd=tree,
                          env=child_env(tree, pycache), capture_output=True, text=True, encoding="utf-8")
    if proc.returncode != 0:
        raise SystemExit(f"the importtime {argv[0]} in {tree} failed:\n{proc.stderr[-3000:]}")
    found = []
    for line in proc.stderr.splitlines():
        match = re.match(r"import time:\s+\d+ \|\s+(\d+) \| (\S.*)$", line)   # depth 0: no indent
        if match:
            found.append((match.group(2), int(match.group(1))))
    return sorted(found, key=lambda item: -item[1])[:count]


# ------------------------------------------------------------------------------------- main

def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--baseline", default=BASELINE, help=f"git revision to compare with (default {BASELINE})")
    p.add_argument("--current", default=None, help="git revision for the other side (default: this working tree)")
    p.add_argument("--repeats", type=int, default=9)
    p.add_argument("--plots", action="store_true", help="also time the run that draws its plots")
    p.add_argument("--phases", action="store_true", help="also the phases in the process and the costliest imports")
    p.add_argument("--no-libcosim", action="store_true", help="leave libcosim out")
    p.add_argument("--cache-off", action="store_true",
                   help="also this tree without its FMU caches (TELECOSIM_FMU_CACHE=0), in the phases too")
    args = p.parse_args(argv)
    print(f"checking out and building {args.baseline} and {args.current or 'the working tree'} ...", flush=True)
    with (tempfile.TemporaryDirectory(prefix="telecosim-startup-") as tmp,
          checked_out({"before": args.baseline, "after": args.current}) as trees):
        tmp = Path(tmp)
        pycache = tmp / "pycache"
        ssp = None if args.no_libcosim else exported_system(tmp)
        configs = configurations(trees, args.cache_off)
        timers = variants(configs, tmp, pycache, args.plots, ssp)
        alternate(timers, 1)                                    # warm-up: byte-code compiled, files cached
        runs = alternate(timers, args.repeats, log=lambda label, k, r: print(
            f"  {k + 1}/{args.repeats} {label:<34} {r['wall']:6.3f} s wall {r['cpu']:6.3f} s CPU", flush=True))
        wall, cpu = medians(runs, "wall"), medians(runs, "cpu")
        bare = next(label for label in runs if label.startswith("bare"))
        print_table(["process", "wall", "CPU", "wall / bare"],
                    [[label, f"{wall[label]:.3f} s", f"{cpu[label]:.3f} s", f"{wall[label] / wall[bare]:.2f}x"]
                     for label in runs],
                    f"\nwhole processes, medians of {args.repeats} alternating (before = {args.baseline}, after = "
                    f"{args.current or 'working tree'}), {SECONDS:g} s of {SCENARIO}, load average {load_average()}")
        after = wall["run --no-plots (after)"]
        print(f"  target: the run <= {TARGET_RATIO:g}x the bare start ({TARGET_RATIO * wall[bare]:.3f} s): "
              f"{'met' if after <= TARGET_RATIO * wall[bare] else 'NOT met'} ({after / wall[bare]:.2f}x)")
        if ssp is not None:
            cosim = wall["libcosim (the exported SSP)"]
            print(f"  target: no slower than libcosim ({cosim:.3f} s): {'met' if after <= cosim else 'NOT met'}")
        if args.phases:
            phase_table(configs, tmp, pycache, max(3, args.repeats // 3))
    return 0


if __name__ == "__main__":
    sys.exit(main())
