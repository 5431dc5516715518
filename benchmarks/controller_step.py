"""Cost of one step() of each robot unit, called directly (no FMI), on realistic inputs.

    .venv/bin/python benchmarks/controller_step.py [--base REV | --native] [--rounds 7] [--check]

The inputs are the 301 recorded rows of the golden scenario
(tests/fixtures/golden/experiment1_short.csv.gz: vision poses, joint angles, lambda, the gripper's v_G,
s and d), exact to the bit (the recorder writes 17 significant digits); the parameters are those of
the scenario; the cell is driven by the recorded joint-velocity commands. Prints the median µs per
step of SlaveCell, GripperController, CameraController and ForceCues.

With ``--base REV`` the units and the maths they call (``MODEL_FILES``: models/shared_control.py,
kinematics.py, poses.py, cell.py, cost_terms.py) are
also loaded as they were at git revision REV, side by side in the same process, and timed in
alternation with the working tree (rounds interleaved: the machines here are shared and noisy, so only
ratios measured in one invocation mean much). ``--check`` then also verifies that both versions give
bit-identical outputs on every recorded row and on random joint configurations (some singular), and
the cell on random commands (some past the speed bounds, into the scenario's joint limits and back); the
working tree's controllers are checked with ``native_maths`` false (their Python path).

With ``--native`` the working tree's controllers are timed with ``native_maths`` false ("python") and true
("native", models/native) side by side; ``--check`` then prints the largest |native - python| of each output
on the same inputs (the declared tolerance: models/native TOLERANCE).
"""
from __future__ import annotations

import argparse
import gzip
import importlib.util
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from harness import ROOT, print_table, rotation, source_at

GOLDEN = ROOT / "tests" / "fixtures" / "golden"
UNITS = {"cell": "SlaveCell", "gripper": "GripperController", "camera": "CameraController", "cues": "ForceCues"}
UNIT_FOLDER = "fmus/robot_side"    # where the units live (before issue 25: fmus/python)
MODEL_FILES = ("shared_control.py", "kinematics.py", "poses.py", "cell.py", "cost_terms.py")   # the units' maths

# unit input <- recorded column (without [i])
INPUTS = {
    "cell": {"qd_G_cmd": "gripper.qd_G", "qd_C_cmd": "camera.qd_C"},
    "gripper": {"cam_p_G": "vision.cam_p_G", "cam_q_G": "vision.cam_q_G", "cam_p_O": "vision.cam_p_O",
                "cam_q_O": "vision.cam_q_O", "age_G": "vision.age_G", "age_O": "vision.age_O",
                "lambda": "gripper.lambda", "q_G": "cell.q_G"},
    "camera": {"cam_p_G": "vision.cam_p_G", "cam_q_G": "vision.cam_q_G", "cam_p_O": "vision.cam_p_O",
               "age_G": "vision.age_G", "age_O": "vision.age_O", "v_G": "gripper.v_G", "q_C": "cell.q_C"},
    "cues": {"q_G": "cell.q_G", "s": "gripper.s", "d": "gripper.d"},
}


def recorded_inputs() -> dict[str, list[dict]]:
    """Per unit, one dict of input values per recorded row of the golden run."""
    from telecosim.orchestrator.core.recorder import read_csv
    with gzip.open(GOLDEN / "experiment1_short.csv.gz", "rt", encoding="utf-8", newline="") as f:
        columns, data = read_csv(f)
    rows = {}
    for unit, inputs in INPUTS.items():
        rows[unit] = []
        for row in data:
            values = {}
            for name, signal in inputs.items():
                idx = [i for i, c in enumerate(columns) if c == signal or c.startswith(signal + "[")]
                values[name] = row[idx].copy() if len(idx) > 1 else float(row[idx[0]])
            rows[unit].append(values)
    return rows


def scenario_parameters() -> dict[str, dict]:
    from telecosim.orchestrator.front.runner import load_scenario
    units = load_scenario(GOLDEN / "experiment1_short.yaml").units
    return {unit: dict(units[unit].parameters) for unit in UNITS}


# ------------------------------------------------------------------------------------- loading

def _load_unit_classes(tag: str, unit_dirs: dict[str, Path]) -> dict[str, type]:
    classes = {}
    for unit, cls_name in UNITS.items():
        name = f"_controller_step_{tag}_{cls_name}"
        spec = importlib.util.spec_from_file_location(name, unit_dirs[unit] / "unit.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module          # PyUnit finds unit.yaml next to the module's file
        spec.loader.exec_module(module)
        classes[unit] = getattr(module, cls_name)
    return classes


def working_tree_classes() -> dict[str, type]:
    return _load_unit_classes("new", {u: ROOT / UNIT_FOLDER / c for u, c in UNITS.items()})


def _unit_source(show, cls_name: str, name: str) -> str:
    """A unit's file at a revision, from today's folder or the one before issue 25."""
    try:
        return show(f"{UNIT_FOLDER}/{cls_name}/{name}")
    except Exception:
        return show(f"fmus/python/{cls_name}/{name}")


def revision_classes(rev: str, folder: Path) -> dict[str, type]:
    """The units and models/{MODEL_FILES} as of git revision ``rev``, imported next to the working tree's.

    The revision's files go to ``folder``; a fresh ``models`` package is imported whose search path
    puts ``folder/models`` first (the other submodules, e.g. viper850, come from the working tree).
    The classes keep their own module globals, so the working tree's ``models`` is restored after.
    """
    def show(path: str) -> str:
        return source_at(rev, path)

    (folder / "models").mkdir(parents=True)
    for f in MODEL_FILES:
        (folder / "models" / f).write_text(show(f"models/{f}"), encoding="utf-8")
    unit_dirs = {}
    for unit, cls_name in UNITS.items():
        d = unit_dirs[unit] = folder / UNIT_FOLDER / cls_name
        d.mkdir(parents=True)
        for f in ("unit.py", "unit.yaml"):
            (d / f).write_text(_unit_source(show, cls_name, f), encoding="utf-8")

    import telecosim

    def ours(k: str) -> bool:
        return k == "telecosim.models" or k.startswith("telecosim.models.")

    saved = {k: sys.modules.pop(k) for k in list(sys.modules) if ours(k)}
    try:
        import telecosim.models as models
        models.__path__.insert(0, str(folder / "models"))
        classes = _load_unit_classes(rev.replace("/", "_"), unit_dirs)
    finally:
        for k in [k for k in sys.modules if ours(k)]:
            del sys.modules[k]
        sys.modules.update(saved)
        if "telecosim.models" in saved:          # the fresh import rebound the attribute
            telecosim.models = saved["telecosim.models"]
    return classes


#: the units that have the switch, and its values per version of --native
NATIVE_UNITS = ("gripper", "camera")
NATIVE_VERSIONS = {"python": False, "native": True}


def version_parameters(params: dict, tag: str) -> dict:
    """The scenario's parameters, with ``native_maths`` set for the --native versions."""
    if tag not in NATIVE_VERSIONS:
        return params
    return {u: {**p, "native_maths": NATIVE_VERSIONS[tag]} if u in NATIVE_UNITS else p for u, p in params.items()}


def make_unit(cls, parameters: dict, first_inputs: dict):
    """An initialized instance: parameters and the first inputs set, setup() run (as the FMU does)."""
    unit = cls(instance_name=cls.__name__)
    for name, value in {**parameters, **first_inputs}.items():
        setattr(unit, name, value)
    unit.setup()
    return unit


# ------------------------------------------------------------------------------------- timing

PER_STEP = ("q_G", "q_C", "lambda", "v_G", "qd_G_cmd", "qd_C_cmd")   # inputs that change at every 2 ms step


def substeps(rows: list[dict], k: int) -> list[dict]:
    """The 10 ms rows as k steps each, the per-step inputs (PER_STEP) interpolated linearly to the next row,
    the others (the pose estimates, their age, s and d: new at the camera's 30 Hz) held: with k = 5, the
    controllers see the inputs of a run's 2 ms steps, where an estimate holds for about 17 steps."""
    if k == 1:
        return rows
    out = []
    for a, b in zip(rows, rows[1:] + rows[-1:]):
        for j in range(k):
            out.append({name: a[name] + (b[name] - a[name]) * (j / k) if name in PER_STEP else a[name]
                        for name in a})
    return out


def time_steps(unit, rows: list[dict]) -> list[float]:
    """ns of each step() over the rows (inputs set before the clock starts, as assignments). The cell starts
    every pass from its start configuration (the recorded commands, integrated open loop pass after pass,
    would otherwise drive it into its limits, which a run does not)."""
    out = []
    h = 0.002
    if hasattr(unit, "_world"):
        unit._world.reset()
    for n, values in enumerate(rows):
        for name, value in values.items():
            setattr(unit, name, value)
        t0 = time.perf_counter_ns()
        unit.step(n * h, h)
        out.append(time.perf_counter_ns() - t0)
    return out


OUTPUTS = {"cell": ("q_G", "qd_G", "q_C", "qd_C", "p_WG", "q_WG", "p_WC", "q_WC", "p_WO", "q_WO",
                    "limit_G", "limit_C"),
           "gripper": ("qd_G", "s", "d", "v_G", "w_G", "task_error", "speed_scale", "holding"),
           "camera": ("qd_C", "p", "image_error", "v_C", "w_C", "holding"),
           "cues": ("f", "H", "grad_H")}


def outputs(unit, kind) -> bytes:
    return b"".join(np.asarray(getattr(unit, n), dtype=float).tobytes() for n in OUTPUTS[kind])


def check_cases(unit: str, rows) -> list[dict]:
    """The recorded rows of ``unit`` and 300 random variations of them (singular, past the limits, holding)."""
    rng = np.random.default_rng(1)
    cases = list(rows[unit])
    for k in range(300):
        values = dict(rows[unit][k % len(rows[unit])])
        if unit == "cell":                                    # commands held for 0.1 s, up to 1.5x
            segment = np.random.default_rng(k // 50)          # the speed bounds: into the limits
            values = {name: segment.choice([-1.0, 1.0], 6) * segment.uniform(0.5, 6.0, 6) for name in values}
        for q in ("q_G", "q_C"):
            if q in values:
                values[q] = values[q] + rng.normal(0.0, 0.3, 6)
                if k % 3 == 0:
                    values[q][4] = rng.normal(0.0, 1e-3)     # wrist (near-)singular: damping active
                if k % 5 == 0 and unit == "cues":
                    values[q] = values[q] + rng.normal(0.0, 0.5, 6)   # past the thresholds
        if k % 7 == 0 and "age_G" in values:
            values["age_G"] = 1.0                             # holding
        cases.append(values)
    return cases


def check(versions: dict[str, dict], params, rows) -> bool:
    """Both versions' outputs bit for bit, on the recorded rows and on random (also singular) inputs."""
    ok = True
    for unit in UNITS:
        cases = check_cases(unit, rows)
        instances = {tag: make_unit(classes[unit], params[unit], rows[unit][0]) for tag, classes in versions.items()}
        bad = limited = 0
        for n, values in enumerate(cases):
            results = set()
            for inst in instances.values():
                for name, value in values.items():
                    setattr(inst, name, value)
                inst.step(n * 0.002, 0.002)
                results.add(outputs(inst, unit))
            bad += len(results) != 1
            limited += unit == "cell" and bool(inst.limit_G or inst.limit_C)
        print(f"  check {UNITS[unit]:<18} {len(cases)} steps: "
              f"{'bit-identical' if not bad else f'{bad} steps DIFFER'}"
              + (f" ({limited} of them at a joint limit)" if unit == "cell" else ""))
        ok &= not bad
    return ok


def native_differences(classes: dict, params, rows) -> dict[str, dict[str, float]]:
    """Per controller with the switch, the largest |native - python| of each output over the check's cases."""
    worst = {}
    for unit in NATIVE_UNITS:
        pair = [make_unit(classes[unit], version_parameters(params, tag)[unit], rows[unit][0]) for tag in NATIVE_VERSIONS]
        if pair[1]._native is None:
            raise SystemExit(f"{UNITS[unit]}: the native maths are unavailable (see its warning): telecosim build")
        worst[unit] = dict.fromkeys(OUTPUTS[unit], 0.0)
        for n, values in enumerate(check_cases(unit, rows)):
            for inst in pair:
                for name, value in values.items():
                    setattr(inst, name, value)
                inst.step(n * 0.002, 0.002)
            for name in OUTPUTS[unit]:
                a, b = (np.asarray(getattr(inst, name), dtype=float) for inst in pair)
                worst[unit][name] = max(worst[unit][name], float(np.abs(a - b).max()))
        print(f"  check {UNITS[unit]:<18} {n + 1} steps, max |native - python|: "
              + ", ".join(f"{name} {d:.2g}" for name, d in worst[unit].items()))
    return worst


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    which = p.add_mutually_exclusive_group()
    which.add_argument("--base", metavar="REV", help="also time the units as of this git revision, side by side")
    p.add_argument("--rounds", type=int, default=7, help="passes over the 301 recorded rows per version")
    which.add_argument("--native", action="store_true",
                   help="time the controllers with native_maths false and true, side by side")
    p.add_argument("--check", action="store_true", help="with --base: verify bit-identical outputs first; "
                   "with --native: print the largest differences")
    p.add_argument("--substeps", type=int, default=1, metavar="K",
                   help="time K steps per recorded 10 ms row (5: a run's 2 ms steps, the estimates held; see substeps)")
    args = p.parse_args(argv)

    rows, params = recorded_inputs(), scenario_parameters()
    with tempfile.TemporaryDirectory() as tmp:
        versions = {}
        if args.base:
            versions[args.base] = revision_classes(args.base, Path(tmp))
        if args.native:
            versions = dict.fromkeys(NATIVE_VERSIONS, working_tree_classes())
        else:
            versions["working tree"] = working_tree_classes()
        # bit for bit: the Python path (an older revision's units take the switch as a plain attribute)
        if args.check and args.base and not check(versions, version_parameters(params, "python"), rows):
            return 1
        if args.check and args.native:
            native_differences(versions["native"], params, rows)
        units = {tag: {u: make_unit(classes[u], version_parameters(params, tag)[u], rows[u][0]) for u in UNITS}
                 for tag, classes in versions.items()}
        times = {tag: {u: [] for u in UNITS} for tag in versions}
        for r in range(args.rounds):               # alternate versions within every round, in turn first
            for u in UNITS:
                for tag in rotation(list(versions), r):
                    times[tag][u] += time_steps(units[tag][u], substeps(rows[u], args.substeps))

    steps = args.rounds * len(rows["gripper"]) * args.substeps
    tags = list(versions)
    rows = []
    for u, cls_name in UNITS.items():
        med = [statistics.median(times[t][u]) / 1e3 for t in tags]
        rows.append([cls_name, *(f"{m:.1f}" for m in med)] + ([f"{med[0] / med[1]:.2f}x"] if len(tags) == 2 else []))
    print_table(["unit", *tags] + (["ratio"] if len(tags) == 2 else []), rows,
                f"median µs per step() ({steps} steps per unit and version, rounds interleaved)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
