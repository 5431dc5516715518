"""Cost per step of the visual-quality term (models/visual_quality.py) in ForceCues and of the camera objective
in CameraController (issue 18 B): the cue cost with and without the term, and the camera's secondary task with
joint centring (null_objective 0) and with the visual-quality descent (1), timed in alternation, medians.

    .venv/bin/python benchmarks/visual_quality_cost.py [--rounds 7] [--calls 500]

Two configurations: the experiments' start (the index is 0: its features are computed, no cue) and one along
the visual orbit where the index is active (H > 0, its gradients and the camera's answer computed).
"""
import argparse
import dataclasses
import time

import numpy as np

from harness import alternate, median, print_table
from telecosim.models.camera import project_point
from telecosim.models.cell import CellConfig, initial_state
from telecosim.models.cost_terms import CellKinematics, build_cost
from telecosim.models.kinematics import ArmKinematics
from telecosim.models.poses import homogeneous
from telecosim.models.shared_control import (camera_interaction_matrix, camera_quality_twist, camera_rest_twist,
                                             pseudo_inverse)
from telecosim.models.visual_quality import VisualQualityParams, VisualQualityTerm, visual_quality

LIMITS = dict(q_min=np.deg2rad([-170, -190, -29, -190, -120, -360]), q_max=np.deg2rad([170, 45, 256, 190, 120, 360]),
              q_th=0.5236, k_H=10.0)


def configurations():
    start = initial_state(dataclasses.replace(CellConfig(), gripper_start_tilt=15.0))
    active = (start.q_G + np.deg2rad([-5.0, 20.0, -30.0, 10.0, 20.0, -15.0]), start.q_C)
    return {"start (index 0)": (start.q_G, start.q_C), "orbit (index > 0)": active}


def cue_cost(weights):
    cost, kin = build_cost(weights, LIMITS), CellKinematics()
    return lambda q_G, q_C: cost.evaluate(kin.configuration(q_G, q_C))


def camera_objective(kind):
    arm, kin, term, prm = ArmKinematics(), CellKinematics(), VisualQualityTerm(), VisualQualityParams()

    def step(q_G, q_C):
        T_cam_G, T_cam_O = term.poses(kin.configuration(q_G, q_C))
        (p_O, Z_O), (p_G, Z_G) = project_point(T_cam_O[:3, 3]), project_point(T_cam_G[:3, 3])
        L = camera_interaction_matrix(np.concatenate([p_O, p_G]), Z_O, Z_G)
        J_C = arm.jacobian_local(q_C, "camera_optical")
        if kind == 0:
            return camera_rest_twist(L, J_C, q_C, q_C * 0.99, 1.0, pseudo_inverse(L))
        vq = visual_quality(homogeneous(T_cam_G[:3, :3], T_cam_G[:3, 3]), T_cam_O, prm)
        return camera_quality_twist(L, J_C, J_C.T @ vq.grad_camera / prm.k_V, 1.0)
    return step


def per_call_us(fn, args, calls):
    q_G, q_C = args
    jitter = 1e-12 * np.arange(calls)              # a new q each call: no cached forward kinematics
    t0 = time.perf_counter()
    for k in range(calls):
        fn(q_G + jitter[k], q_C)
    return (time.perf_counter() - t0) / calls * 1e6


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--calls", type=int, default=500)
    a = ap.parse_args()
    variants = {
        "cues: joint limits alone": cue_cost({"joint_limits": 1.0}),
        "cues: joint limits + visual quality": cue_cost({"joint_limits": 1.0, "visual_quality": 1.0}),
        "camera: joint centring (null_objective 0)": camera_objective(0),
        "camera: visual quality (null_objective 1)": camera_objective(1),
    }
    for label, args in configurations().items():
        times = alternate({name: (lambda _, fn=fn: per_call_us(fn, args, a.calls)) for name, fn in variants.items()},
                          a.rounds)
        print_table(["variant", "median", "min", "max"],
                    [[name, f"{median(ts):.1f}", f"{min(ts):.1f}", f"{max(ts):.1f}"] for name, ts in times.items()],
                    f"{label}: median of {a.rounds} rounds x {a.calls} calls, us per call")


if __name__ == "__main__":
    main()
