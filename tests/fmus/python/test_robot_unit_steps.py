"""The robot units' steps called directly (no FMI): what they keep from one step to the next changes no bit.

GripperController and CameraController keep the terms that depend on the pose estimates alone (s, d, L_s^+,
N; p, L, L^+, the projector onto ker L, the visual-quality index) while the estimates keep their bits; the
estimates change at the camera's rate, the joints, lambda and v_G every step. Here each controller is run
beside a twin that computes everything at every step (its memo cleared before each step), on inputs where
each estimate changes alone in turn: the outputs must agree bit for bit at every step.
"""
import numpy as np
import pytest

from .conftest import make_robot_unit as make, start_estimates

OUTPUTS = {"GripperController": ("qd_G", "s", "d", "v_G", "w_G", "task_error", "speed_scale", "holding"),
           "CameraController": ("qd_C", "p", "image_error", "v_C", "w_C", "holding", "quality_H")}
ESTIMATES = ("cam_p_G", "cam_q_G", "cam_p_O", "cam_q_O")
PER_STEP = {"GripperController": ("q_G", "lambda", "age_G", "age_O"),
            "CameraController": ("q_C", "v_G", "age_G", "age_O")}


def outputs(unit, name) -> bytes:
    return b"".join(np.asarray(getattr(unit, o), dtype=float).tobytes() for o in OUTPUTS[name])


@pytest.mark.parametrize("name, parameters", [("GripperController", {}),
                                              ("CameraController", {}),
                                              ("CameraController", {"null_objective": 1}),
                                              ("CameraController", {"compensate_gripper": False, "k_rest": 0.0})])
def test_terms_kept_while_the_estimates_hold_change_no_output_bit(name, parameters):
    estimates, st = start_estimates()
    if parameters.get("null_objective") == 1:   # the object near the image's left border: the index is active
        estimates["cam_p_O"] = estimates["cam_p_O"] + [-0.25, 0.0, 0.0]
    q = st.q_G if name == "GripperController" else st.q_C
    joints = "q_G" if name == "GripperController" else "q_C"
    inputs = {**estimates, joints: q}
    kept, recomputed = make(name, parameters, inputs), make(name, parameters, inputs)
    rng = np.random.default_rng(3)
    changed = active = 0
    for k in range(240):
        values = {joints: q + rng.normal(0.0, 0.2, 6), "lambda": rng.normal(0.0, 0.05, 4),
                  "v_G": rng.normal(0.0, 0.1, 3), "age_G": 0.1, "age_O": 0.9 if k % 50 == 49 else 0.1}
        if k % 6 == 0:                       # one estimate changes, alone, every sixth step
            which = ESTIMATES[(k // 6) % 4]
            estimates[which] = estimates[which] + rng.normal(0.0, 1e-3, estimates[which].size)
            values[which] = estimates[which]
            changed += 1
        for unit in (kept, recomputed):
            for key, value in values.items():
                if key in PER_STEP[name] or key in ESTIMATES:
                    setattr(unit, key, value)
        recomputed._estimates = None         # the twin computes every term again
        kept.step(k * 0.002, 0.002)
        recomputed.step(k * 0.002, 0.002)
        assert outputs(kept, name) == outputs(recomputed, name), f"step {k}"
        active += getattr(kept, "quality_H", 0.0) > 0.0
    assert changed == 40 and (active > 200) == (parameters.get("null_objective") == 1)
