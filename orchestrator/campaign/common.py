"""What every part of the campaign shares: the paths, the tolerances and case counts, the signals
of the haptic cases, printing and plain YAML."""
from __future__ import annotations

import math

import yaml

from telecosim import paths

SCENARIOS = paths.scenarios_dir()
PROJECT = SCENARIOS.parent        # what the report's scenario paths are relative to
STABILITY = SCENARIOS / "stability"
HAPTIC_BASE = SCENARIOS / "haptic_loop.yaml"
ROBOT_BASE = STABILITY / "robot_short.yaml"

TOL_J = 1e-9                 # rounding allowance on the passivity bound and the energy closure
QUICK = {"haptic": 30, "robot": 2}
FULL = {"haptic": 200, "robot": 25}
GRID_DELAYS = [0.0, 0.05, 0.1, 0.2, 0.4]
GRID_DELAYS_BEYOND = [0.6, 0.8, 1.0]   # --full also looks past the grid, for where it stops holding
GRID_LOSSES = [0.0, 0.1, 0.3]
ROBOT_CLAIM_RT_S = 1.0       # property 6 is claimed for round trips (mean uplink + downlink delay) up to this
QUICK_GRID = [(0.4, 0.3)]    # the worst corner
ROBOT_BOUNDS = {"task_angle_max_deg": 12.0, "task_angle_p95_deg": 5.0}   # as tests/experiments
SETTLE_S = 0.5
SINC_MIN = 0.21723362821122166    # -min_u sin(u)/u, at u = U_STAR
U_STAR = 4.493409457909064        # first positive root of tan u = u
PARAM_SETS = {"haptic_loop": (0.3, 2.0, 50.0), "experiment1": (0.3, 5.0, 200.0)}   # M, B_M, K_M

HAPTIC_SIGNALS = ["master.x_M", "master.v_M", "master.kinetic_energy", "master.spring_energy", "master.work_human",
                  "master.energy_dissipated", "pspm.y", "pspm.y_bar", "pspm.reservoir_energy",
                  "pspm.energy_harvested", "pspm.scale", "operator.tau_h", "operator.x_d"]


def say(*args):
    print(*args, flush=True)


class _Dumper(yaml.SafeDumper):
    def ignore_aliases(self, data):     # plain YAML, no &anchors for lists that appear twice
        return True


def dump_yaml(doc) -> str:
    return yaml.dump(doc, Dumper=_Dumper, sort_keys=False, width=120, allow_unicode=True)


def rnd(x, nd=4) -> float:
    """x rounded to nd digits, as a plain float (what the case files show)."""
    return float(round(float(x), nd))


def fmt(v, nd=3) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "—"
        return f"{v:.{nd}g}"
    return str(v)


def md_table(rows, cols, headers=None) -> str:
    headers = headers or cols
    cell = lambda text: str(text).replace("|", "\\|")
    out = ["| " + " | ".join(cell(h) for h in headers) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join(cell(fmt(r.get(c))) for c in cols) + " |")
    return "\n".join(out)


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt
