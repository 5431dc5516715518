"""Cost of the cue cost's terms (issue 18): per evaluation, and on a whole run.

    .venv/bin/python benchmarks/cue_terms.py [--rounds 7] [--runs 3] [--run-duration 22]

1. Per step: ``CompositeCost.evaluate`` on a fresh ``CellConfiguration`` (what the ForceCues unit does every
   2 ms), plus eq. (10) when the gradient is nonzero, for the term sets joint limits alone (the default),
   + manipulability, + collision, all three; at three configurations: the start (every term inactive), the
   fingers 2.6 cm above the table (collision active) and the elbow near its singularity (manipulability
   active). Rounds interleave the variants; medians in µs.
2. Whole run (``--runs N``, 0 to skip): scenarios/beyond/table_push.yaml cut to ``--run-duration`` s, the
   collision term evaluated with no effect (``w_collision`` 1, ``k_collision`` 0: H and the cues are those of
   ``w_collision`` 0, so both runs follow the same trajectory) against not evaluated (``w_collision`` 0),
   alternating, N of each, in memory; median wall time and the ratio.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from harness import SCENARIOS, alternate, median, medians, print_table
from telecosim.models.cell import CellConfig, initial_state
from telecosim.models.cost_terms import CellKinematics, build_cost, object_direction_and_distance
from telecosim.models.shared_control import force_cues, null_space_basis
from telecosim.models.viper850 import JOINT_LIMITS_DEG

PARAMETERS = {"q_min": np.deg2rad(JOINT_LIMITS_DEG[0]), "q_max": np.deg2rad(JOINT_LIMITS_DEG[1]),
              "q_th": np.deg2rad(20.0), "k_H": 10.0, "sigma_th": 0.12, "k_sigma": 300.0,
              "d_safe": 0.10, "k_collision": 100.0}
VARIANTS = {"joint limits": {"joint_limits": 1.0},
            "+ manipulability": {"joint_limits": 1.0, "manipulability": 1.0},
            "+ collision": {"joint_limits": 1.0, "collision": 1.0},
            "all three": {"joint_limits": 1.0, "manipulability": 1.0, "collision": 1.0}}
START = initial_state(CellConfig())
CONFIGURATIONS = {"start": START.q_G,
                  "near table": np.deg2rad([0.0, -75.0, 200.0, 0.0, 20.0, 0.0]),   # the fingers 8 mm above the table
                  "near elbow": np.deg2rad([0.0, -55.0, 115.0, 5.0, 95.0, 3.0])}


def one_step(cost, kinematics, q, q_C, s, d):
    cfg = kinematics.configuration(q, q_C)
    e = cost.evaluate(cfg)
    if e.gradient.any():
        force_cues(e.gradient, cfg.gripper_jacobian(), null_space_basis(s, d))


def time_steps(cost, kinematics, q, steps=200) -> float:
    s, d = object_direction_and_distance(kinematics.configuration(q, START.q_C))
    jitter = np.linspace(0.0, 1e-6, steps)          # a new q every step, as in a run (no cached FK)
    t0 = time.perf_counter()
    for j in jitter:
        one_step(cost, kinematics, q + j, START.q_C, s, d)
    return (time.perf_counter() - t0) / steps * 1e6


def per_step(rounds: int) -> None:
    kinematics = CellKinematics()
    costs = {name: build_cost(w, PARAMETERS) for name, w in VARIANTS.items()}
    times = {(v, c): [] for v in VARIANTS for c in CONFIGURATIONS}
    for name, cost in costs.items():                # warm up: geometry built, code paths loaded
        for q in CONFIGURATIONS.values():
            time_steps(cost, kinematics, q, 5)
    for _ in range(rounds):
        for c, q in CONFIGURATIONS.items():
            for v, cost in costs.items():
                times[(v, c)].append(time_steps(cost, kinematics, q))
    print_table(["terms", *CONFIGURATIONS],
                [[v, *(f"{median(times[(v, c)]):.1f}" for c in CONFIGURATIONS)] for v in VARIANTS],
                f"median µs per step (evaluate + eq. (10) when active; {rounds} rounds x 200 steps, interleaved)")


def whole_run(runs: int, duration: float) -> None:
    from telecosim.orchestrator.front.runner import load_scenario, run_in_memory

    def timed(w: float) -> float:
        doc = {"extends": "beyond/table_push.yaml", "name": "bench", "duration": duration,
               "units": {"cues": {"parameters": {"w_collision": w, "k_collision": 0.0}}}}
        scenario = load_scenario(doc, origin=SCENARIOS / "bench.yaml")
        t0 = time.perf_counter()
        result = run_in_memory(scenario)
        if not result.summary["completed"]:
            raise SystemExit(f"the table_push run did not complete: {result.summary['error']}")
        return time.perf_counter() - t0

    walls = medians(alternate({1.0: lambda _: timed(1.0), 0.0: lambda _: timed(0.0)}, runs))
    on, off = walls[1.0], walls[0.0]
    print(f"table_push cut to {duration:g} s, {runs} runs each, alternating: median wall time with the collision "
          f"term evaluated (no effect): {on:.1f} s, not evaluated: {off:.1f} s, ratio {on / off:.2f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--run-duration", type=float, default=22.0)
    args = parser.parse_args()
    per_step(args.rounds)
    if args.runs:
        whole_run(args.runs, args.run_duration)
    return 0


if __name__ == "__main__":
    sys.exit(main())
