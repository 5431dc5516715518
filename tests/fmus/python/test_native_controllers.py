"""GripperController and CameraController with ``native_maths`` (models/native) against their Python path.

Called directly (no FMI), on the cell's start scene with the estimates, joints, lambda and v_G moving (the wrist
now and then at or near its singularity, the estimates now and then too old): the native outputs within
``native.TOLERANCE`` of the Python path's; ``native_maths: false`` exactly the Python equations of
models/shared_control (bit for bit); the native law checked on its own equations (the image / direction task
it must achieve, J qd = twist); a library that cannot be used leaves the Python path, with a warning.
"""
import numpy as np
import pytest

from telecosim.models import native
from telecosim.models import shared_control as sc
from telecosim.models.camera import project_point
from telecosim.models.kinematics import ArmKinematics
from telecosim.models.poses import matrix_from_quat

from .conftest import make_robot_unit as make, start_estimates as start

OUTPUTS = {"GripperController": ("qd_G", "s", "d", "v_G", "w_G", "task_error", "speed_scale", "holding"),
           "CameraController": ("qd_C", "p", "image_error", "v_C", "w_C", "holding")}
NATIVE_OUTPUTS = {"GripperController": ("qd_G", "v_G", "w_G", "speed_scale"), "CameraController": ("qd_C", "v_C", "w_C")}
JOINTS = {"GripperController": "q_G", "CameraController": "q_C"}
FRAME = {"GripperController": "gripper_tcp", "CameraController": "camera_optical"}
CASES = [("GripperController", {}), ("GripperController", {"k_G": 0.0, "qd_limit": [0.2] * 6}),
         ("CameraController", {}), ("CameraController", {"compensate_gripper": False}),
         ("CameraController", {"k_rest": 0.0, "qd_limit": [0.05] * 6})]


def steps(name, n=300, seed=4):
    """Per step the inputs to set: joints around the start (every third step the wrist within 3e-2 of its
    singularity, or at it), lambda, v_G; one estimate moved every fifth step; every 40th step too old."""
    estimates, st = start()
    q0 = st.q_G if name == "GripperController" else st.q_C
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        q = q0 + rng.normal(0.0, 0.3, 6)
        if k % 3 == 0:
            q[4] = rng.choice([0.0, 1e-7, 1e-3, 1e-2, 3e-2]) * rng.choice([-1.0, 1.0])
        values = {JOINTS[name]: q, "lambda": rng.normal(0.0, 0.05, 4), "v_G": rng.normal(0.0, 0.1, 3),
                  "age_G": 0.1, "age_O": 0.9 if k % 40 == 39 else 0.1}
        if k % 5 == 0:
            which = ("cam_p_G", "cam_q_G", "cam_p_O")[(k // 5) % 3]
            estimates[which] = estimates[which] + rng.normal(0.0, 2e-3, estimates[which].size)
            if which == "cam_q_G":
                estimates[which] = estimates[which] / np.linalg.norm(estimates[which])
            values[which] = estimates[which]
        out.append(values)
    return {**estimates, JOINTS[name]: q0}, out


def run_pair(name, parameters):
    """A unit with native_maths true beside one with false, stepped on the same inputs; yields both per step."""
    first, per_step = steps(name)
    units = [make(name, {**parameters, "native_maths": on}, first) for on in (True, False)]
    assert units[0]._native is not None and units[1]._native is None
    for k, values in enumerate(per_step):
        for unit in units:
            for key, value in values.items():
                setattr(unit, key, value)
            unit.step(k * 0.002, 0.002)
        yield units


@pytest.mark.parametrize("name, parameters", CASES)
def test_native_outputs_within_the_tolerance_of_the_python_path(project_fmus, name, parameters):
    worst = dict.fromkeys(OUTPUTS[name], 0.0)
    differ = 0
    for on, off in run_pair(name, parameters):
        for o in OUTPUTS[name]:
            a, b = np.asarray(getattr(on, o), dtype=float), np.asarray(getattr(off, o), dtype=float)
            worst[o] = max(worst[o], float(np.abs(a - b).max()))
            if o not in NATIVE_OUTPUTS[name]:       # computed by the same Python code on both paths
                assert a.tobytes() == b.tobytes(), o
        differ += on.qd_G.tobytes() != off.qd_G.tobytes() if name == "GripperController" else \
            on.qd_C.tobytes() != off.qd_C.tobytes()
    assert max(worst.values()) <= native.TOLERANCE, worst
    assert differ > 0          # the native path ran (it rounds otherwise than LAPACK)


def python_gripper(unit, arm):
    """The GripperController's step by the equations of models/shared_control, not holding."""
    s, d = sc.direction_and_distance(sc.relative_position(matrix_from_quat(unit.cam_q_G), unit.cam_p_G, unit.cam_p_O))
    twist = sc.gripper_twist(s, d, unit.s_d, unit.k_G, getattr(unit, "lambda"))
    qd = sc.joint_velocities(arm.jacobian_local(unit.q_G, "gripper_tcp"), twist)
    scale = sc.uniform_speed_scale(qd, unit.qd_limit)
    return (scale * qd, scale * twist) if scale != 1.0 else (qd, twist)


def python_camera(unit, arm, q_rest):
    (p_O, Z_O), (p_G, Z_G) = project_point(unit.cam_p_O), project_point(unit.cam_p_G)
    p = np.concatenate([p_O, p_G])
    L = sc.camera_interaction_matrix(p, Z_O, Z_G)
    c_v_G = matrix_from_quat(unit.cam_q_G) @ unit.v_G
    law = sc.camera_twist_from if unit.compensate_gripper else sc.camera_twist_printed_from
    twist = law(L, p, unit.p_d, c_v_G, unit.k_C)
    J = arm.jacobian_local(unit.q_C, "camera_optical")
    if unit.k_rest > 0:
        twist = twist + sc.camera_rest_twist(L, J, unit.q_C, q_rest, unit.k_rest)
    qd = sc.joint_velocities(J, twist)
    scale = sc.uniform_speed_scale(qd, unit.qd_limit)
    return (scale * qd, scale * twist) if scale != 1.0 else (qd, twist)


@pytest.mark.parametrize("name, parameters", CASES)
def test_native_maths_false_is_the_python_equations_bit_for_bit(project_fmus, name, parameters):
    arm = ArmKinematics()
    q_rest = start()[1].q_C
    checked = 0
    for _, off in run_pair(name, parameters):
        if off.holding:
            continue
        if name == "GripperController":
            qd, twist = python_gripper(off, arm)
            got = (off.qd_G, off.v_G, off.w_G)
        else:
            qd, twist = python_camera(off, arm, q_rest)
            got = (off.qd_C, off.v_C, off.w_C)
        assert [g.tobytes() for g in got] == [qd.tobytes(), twist[:3].tobytes(), twist[3:].tobytes()]
        checked += 1
    assert checked > 250


@pytest.mark.parametrize("name, parameters", CASES)
def test_the_native_law_achieves_its_task_and_its_twist(project_fmus, name, parameters):
    """Gripper: L_s [v_G; w_G] = scale k_G P_s s_d (s_dot of (4): the null-space motions leave s alone).
    Camera: L [v_C; w_C] = scale (k_C (p_d - p) + [0; L_v c_v_G]) (the corrected (6): p_dot = k_C (p_d - p)
    whatever the gripper does; the joint centring is in ker L), or the printed law's L (twist - [c_v_G; 0]).
    Both: J qd = twist away from the singularity."""
    arm = ArmKinematics()
    checked = 0
    for on, _ in run_pair(name, parameters):
        if on.holding:
            continue
        if name == "GripperController":
            twist, qd = np.concatenate([on.v_G, on.w_G]), on.qd_G
            expected = on.speed_scale * on.k_G * (np.eye(3) - np.outer(on.s, on.s)) @ on.s_d
            assert np.allclose(sc.interaction_matrix_s(on.s, on.d) @ twist, expected, rtol=0, atol=1e-12)
        else:
            twist, qd = np.concatenate([on.v_C, on.w_C]), on.qd_C
            (_, Z_O), (_, Z_G) = project_point(on.cam_p_O), project_point(on.cam_p_G)
            L = sc.camera_interaction_matrix(on.p, Z_O, Z_G)
            c_v_G = matrix_from_quat(on.cam_q_G) @ on.v_G
            scale = on._native.scale[0]     # the speed scale it applied (the unit has no output for it)
            image = on.k_C * (on.p_d - on.p)
            if on.compensate_gripper:
                assert np.allclose(L @ twist, scale * (image + np.r_[0.0, 0.0, L[2:, :3] @ c_v_G]), rtol=0, atol=1e-12)
            else:
                assert np.allclose(L @ (twist - scale * np.r_[c_v_G, 0.0, 0.0, 0.0]), scale * image, rtol=0, atol=1e-12)
        J = arm.jacobian_local(getattr(on, JOINTS[name]), FRAME[name])
        if np.linalg.svd(J, compute_uv=False)[-1] > sc.SINGULAR_EPS:
            assert np.allclose(J @ qd, twist, rtol=0, atol=1e-12)
            checked += 1
    assert checked > 100


def test_a_library_that_cannot_be_used_leaves_the_python_path_with_a_warning(project_fmus, monkeypatch):
    def unavailable():
        raise native.NativeMathsUnavailable("no library here")
    monkeypatch.setattr(native, "library", unavailable)
    first, per_step = steps("GripperController", n=30)
    fallen, python = (make("GripperController", {"native_maths": on}, first) for on in (True, False))
    assert fallen._native is None
    assert any("native_maths: no library here; the Python path runs" in m.msg for m in fallen.log_queue)
    for k, values in enumerate(per_step):
        for unit in (fallen, python):
            for key, value in values.items():
                setattr(unit, key, value)
            unit.step(k * 0.002, 0.002)
        assert fallen.qd_G.tobytes() == python.qd_G.tobytes()


@pytest.mark.parametrize("name", JOINTS)
def test_a_non_finite_input_fails_the_step_on_both_paths(project_fmus, name):
    first, _ = steps(name, n=1)
    for on in (True, False):
        unit = make(name, {"native_maths": on}, first)
        getattr(unit, JOINTS[name])[2] = np.nan
        with pytest.raises((RuntimeError, np.linalg.LinAlgError), match="not finite|did not converge"), \
                np.errstate(invalid="ignore"):
            unit.step(0.0, 0.002)
