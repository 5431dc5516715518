"""The shared-control equations, each checked against the kinematics it is meant to produce."""

import warnings

import numpy as np
import pinocchio as pin
import pytest

from telecosim.models import camera
from telecosim.models import shared_control as sc
from telecosim.models import viper850 as vp
from telecosim.models.kinematics import ArmKinematics
from telecosim.models.poses import norm as poses_norm

E_X, E_Y, E_Z = np.eye(3)


# ------------------------------------------------------------------------------------------ helpers


def random_unit(rng):
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def P_dot(P, twist):
    """Static object seen from the moving gripper: P_dot = -v - omega x P (docs/design.md §2)."""
    return -twist[:3] - np.cross(twist[3:], P)


def rk4_P(P, twist_of_P, dt, steps):
    """Integrate P under a (state-dependent) gripper twist; returns the trajectory, P0 included."""
    traj = [np.array(P, dtype=float)]
    f = lambda P: P_dot(P, twist_of_P(P))  # noqa: E731
    for _ in range(steps):
        P = traj[-1]
        k1 = f(P)
        k2 = f(P + dt / 2 * k1)
        k3 = f(P + dt / 2 * k2)
        k4 = f(P + dt * k3)
        traj.append(P + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    return np.array(traj)


def step_pose(R, p, twist, dt):
    """World pose after applying a body twist [v; omega] for dt (exact for a constant body twist)."""
    M = pin.exp6(pin.Motion(np.asarray(twist[:3]), np.asarray(twist[3:])) * dt)
    return R @ M.rotation, p + R @ M.translation


def null_space_twist(lam):
    """Gripper twist N(s, d) lambda as a function of the current P."""
    return lambda P: sc.null_space_basis(*sc.direction_and_distance(P)) @ np.asarray(lam, dtype=float)


def fly_gripper(R, p, p_O, twist_of_P, dt, steps):
    """World trajectory of the gripper when its twist is computed from the current P = R^T (p_O - p)."""
    poses = [(R, p)]
    for _ in range(steps):
        R, p = step_pose(R, p, twist_of_P(R.T @ (p_O - p)), dt)
        poses.append((R, p))
    return poses


# ------------------------------------------------------------------------------- geometry, (2), (3)


def test_skew_and_relative_pose():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(2, 3))
    np.testing.assert_allclose(sc.skew(a) @ b, np.cross(a, b), atol=1e-15)
    # World poses of camera, gripper, object; the camera-frame measurements; the gripper-frame result.
    (R_C, R_G, R_O), (p_C, p_G, p_O) = [pin.exp3(rng.normal(size=3)) for _ in range(3)], rng.normal(size=(3, 3))
    gR_O, gP_O = sc.relative_pose(R_C.T @ R_G, R_C.T @ (p_G - p_C), R_C.T @ R_O, R_C.T @ (p_O - p_C))
    np.testing.assert_allclose(gR_O, R_G.T @ R_O, atol=1e-12)
    np.testing.assert_allclose(gP_O, R_G.T @ (p_O - p_G), atol=1e-12)
    s, d = sc.direction_and_distance(gP_O)
    np.testing.assert_allclose(s * d, gP_O, atol=1e-15)
    assert np.linalg.norm(s) == pytest.approx(1.0, abs=1e-15)


def test_interaction_matrix_s_matches_the_kinematics():
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(20):
        P, twist = rng.normal(size=3), rng.normal(size=6)
        s, d = sc.direction_and_distance(P)
        Pd = P_dot(P, twist)
        s_dot_fd = (sc.direction_and_distance(P + h * Pd)[0] - sc.direction_and_distance(P - h * Pd)[0]) / (2 * h)
        np.testing.assert_allclose(sc.interaction_matrix_s(s, d) @ twist, s_dot_fd, atol=1e-7)


def test_null_space_basis_spans_kernel_and_pinv_closed_form():
    rng = np.random.default_rng(5)
    for _ in range(100):
        s, d = random_unit(rng), rng.uniform(0.05, 3.0)
        L, N = sc.interaction_matrix_s(s, d), sc.null_space_basis(s, d)
        np.testing.assert_allclose(L @ N, 0.0, atol=1e-12)
        assert np.linalg.matrix_rank(N, tol=1e-9) == 4
        assert np.linalg.matrix_rank(L, tol=1e-9) == 2
        np.testing.assert_allclose(sc.interaction_matrix_s_pinv(s, d), np.linalg.pinv(L, rcond=1e-10), atol=1e-12)


# --------------------------------------------------------------------- null-space motions, (4)-(5)


def test_n1_approaches_at_rate_lambda1_with_s_fixed():
    """Sign convention: d_dot = -lambda_1 (the paper prints +lambda_1)."""
    rng = np.random.default_rng(11)
    lam1, dt, steps = 0.2, 0.01, 100
    for _ in range(5):
        P0 = random_unit(rng) * rng.uniform(0.5, 1.5)
        s0, d0 = sc.direction_and_distance(P0)
        traj = rk4_P(P0, null_space_twist([lam1, 0, 0, 0]), dt, steps)
        t = dt * np.arange(steps + 1)
        np.testing.assert_allclose(np.linalg.norm(traj, axis=1), d0 - lam1 * t, atol=1e-12)
        np.testing.assert_allclose(traj / np.linalg.norm(traj, axis=1)[:, None], [s0] * (steps + 1), atol=1e-12)


def test_n2_rotates_about_s_in_place():
    rng = np.random.default_rng(12)
    lam2, dt, steps = 0.5, 0.01, 100
    R0, p0, p_O = pin.exp3(rng.normal(size=3)), rng.normal(size=3), rng.normal(size=3)
    s, d = sc.direction_and_distance(R0.T @ (p_O - p0))
    poses = fly_gripper(R0, p0, p_O, null_space_twist([0, lam2, 0, 0]), dt, steps)
    R_T, p_T = poses[-1]
    np.testing.assert_allclose(p_T, p0, atol=1e-12)
    np.testing.assert_allclose(R0.T @ R_T, pin.exp3(lam2 * dt * steps * s), atol=1e-12)
    np.testing.assert_allclose(R_T.T @ (p_O - p_T), s * d, atol=1e-12)  # s, d unchanged in F_G


@pytest.mark.parametrize("i, axis, rotation_axis", [(2, E_X, -E_Y), (3, E_Y, E_X)])
def test_n3_n4_move_on_the_sphere(i, axis, rotation_axis):
    """At s = e_z, n3 moves along +X_G (rotation -lambda/d about Y_G), n4 along +Y_G (+lambda/d about X_G),
    the object stays on Z_G at distance d. At any s, s and d stay constant in F_G."""
    rng = np.random.default_rng(13 + i)
    lam, dt, steps, d = 0.1, 0.01, 200, 0.6
    twist_of_P = null_space_twist(lam * np.eye(4)[i])
    for P0 in (d * E_Z, d * random_unit(rng)):  # P is exactly stationary in F_G: check with RK4
        np.testing.assert_allclose(rk4_P(P0, twist_of_P, dt, steps), np.tile(P0, (steps + 1, 1)), atol=1e-12)
    R0, p_O = pin.exp3(rng.normal(size=3)), rng.normal(size=3)
    p0 = p_O - R0 @ (d * E_Z)  # object straight ahead on Z_G
    poses = fly_gripper(R0, p0, p_O, twist_of_P, dt, steps)
    for R, p in poses:
        assert np.linalg.norm(p_O - p) == pytest.approx(d, abs=1e-12)
        np.testing.assert_allclose(R.T @ (p_O - p) / d, E_Z, atol=1e-12)
    R1, p1 = poses[1]
    np.testing.assert_allclose(R0.T @ (p1 - p0) / dt, lam * axis, atol=1e-3)  # initial velocity along +X_G / +Y_G
    np.testing.assert_allclose(R0.T @ poses[-1][0], pin.exp3(lam / d * dt * steps * rotation_axis), atol=1e-12)


def test_s_converges_to_s_d_under_law_4():
    """lambda = 0: s_dot = k_G P_s s_d, i.e. the angle to s_d obeys tan(theta/2) = tan(theta_0/2) e^{-k_G t}
    (the rate checks the pseudo-inverse scaling), and d does not change."""
    rng = np.random.default_rng(4)
    k_G, dt, steps = 1.0, 0.02, 600
    n = 0
    while n < 20:
        s_d = E_Z if n < 10 else random_unit(rng)
        P0 = random_unit(rng) * rng.uniform(0.3, 1.5)
        if P0 @ s_d / np.linalg.norm(P0) < -0.9:  # s = -s_d is the one unstable equilibrium
            continue
        n += 1
        traj = rk4_P(P0, lambda P: sc.gripper_twist(*sc.direction_and_distance(P), s_d, k_G, np.zeros(4)), dt, steps)
        d = np.linalg.norm(traj, axis=1)
        theta = np.arccos(np.clip(traj @ s_d / d, -1.0, 1.0))
        t = dt * np.arange(steps + 1)
        np.testing.assert_allclose(d, d[0], atol=1e-10)
        expected = np.tan(theta[0] / 2) * np.exp(-k_G * t[:200])
        np.testing.assert_allclose(np.tan(theta[:200] / 2), expected, rtol=1e-6, atol=1e-9)
        assert np.all(np.diff(theta) <= 1e-12)
        assert theta[-1] < 1e-4


# -------------------------------------------------------------------------------- camera law (6)


def test_point_interaction_matrix_matches_the_kinematics():
    """Static point: p_dot = L_p [v_C; w_C]; point moving at c_v_G: p_dot = L_p [v_C - c_v_G; w_C]."""
    rng = np.random.default_rng(6)
    h = 1e-6
    for _ in range(20):
        P = rng.normal(size=3) * [0.3, 0.3, 0.1] + [0, 0, 1.0]
        twist, c_v_G = rng.normal(size=6), rng.normal(size=3)
        Pd = -twist[:3] - np.cross(twist[3:], P) + c_v_G
        (x, y), Z = camera.project_point(P)
        p_dot_fd = (camera.project_point(P + h * Pd)[0] - camera.project_point(P - h * Pd)[0]) / (2 * h)
        L_p = sc.point_interaction_matrix(x, y, Z)
        np.testing.assert_allclose(L_p @ (twist - np.r_[c_v_G, 0, 0, 0]), p_dot_fd, atol=1e-6)


def printed_camera_twist(p, p_d, Z_O, Z_G, c_v_G, k_C):
    """(6) as printed, the model's counterfactual (CameraController compensate_gripper = false)."""
    return sc.camera_twist_printed_from(sc.camera_interaction_matrix(p, Z_O, Z_G), p, p_d, c_v_G, k_C)


def test_printed_camera_law_is_the_textbook_form():
    rng = np.random.default_rng(12)
    for _ in range(20):
        p, p_d = rng.uniform(-0.3, 0.3, 4), rng.uniform(-0.3, 0.3, 4)
        Z_O, Z_G, c_v_G = rng.uniform(0.5, 2.0), rng.uniform(0.5, 2.0), rng.normal(size=3)
        L = np.vstack([sc.point_interaction_matrix(p[0], p[1], Z_O), sc.point_interaction_matrix(p[2], p[3], Z_G)])
        np.testing.assert_allclose(printed_camera_twist(p, p_d, Z_O, Z_G, c_v_G, 2.0),
                                   np.linalg.pinv(L) @ (2.0 * (p_d - p)) + np.r_[c_v_G, 0, 0, 0], atol=1e-12)


def run_camera(law, p_d=None, T=2.0, dt=1e-3, k_C=2.0):
    """Camera servoing the object point and the moving gripper origin; returns the feature trajectory."""
    R_C, p_C = np.eye(3), np.zeros(3)
    X_O, X_G = np.array([0.10, -0.05, 1.0]), np.array([-0.10, 0.05, 0.8])
    u = np.array([0.05, 0.03, -0.02])  # gripper velocity, world frame

    def features():
        (pO, Z_O), (pG, Z_G) = camera.project_point(R_C.T @ (X_O - p_C)), camera.project_point(R_C.T @ (X_G - p_C))
        return np.r_[pO, pG], Z_O, Z_G

    p, _, _ = features()
    p_d = p.copy() if p_d is None else np.asarray(p_d)
    history = [p]
    for _ in range(int(round(T / dt))):
        p, Z_O, Z_G = features()
        R_C, p_C = step_pose(R_C, p_C, law(p, p_d, Z_O, Z_G, R_C.T @ u, k_C), dt)
        X_G = X_G + u * dt
        history.append(features()[0])
    return np.array(history), p_d


def test_corrected_camera_law_regulates_p_while_the_gripper_moves():
    k_C, dt = 2.0, 1e-3
    hist, p_d = run_camera(sc.camera_twist, p_d=[0.05, 0.0, -0.05, 0.02], k_C=k_C, dt=dt)
    e = p_d - hist
    t = dt * np.arange(len(hist))
    # e_dot = -k_C e: exponential decay along a straight line in feature space.
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), np.linalg.norm(e[0]) * np.exp(-k_C * t), rtol=0.02, atol=2e-4)
    np.testing.assert_allclose(e[1000] / np.linalg.norm(e[1000]), e[0] / np.linalg.norm(e[0]), atol=1e-2)


def test_p_stays_at_p_d_with_corrected_law_but_not_with_the_printed_one():
    corrected, _ = run_camera(sc.camera_twist)
    printed, _ = run_camera(printed_camera_twist)
    err_corrected = np.abs(corrected - corrected[0]).max()
    err_printed = np.abs(printed - printed[0]).max()
    assert err_corrected < 1e-4
    assert err_printed > 1e-2 > 100 * err_corrected


# ------------------------------------------------------------------------- joint limits and cues


def test_joint_limit_cost_gradient_and_fig6_values():
    q_min, q_max, q_th, k_H = np.full(6, np.deg2rad(-50)), np.full(6, np.deg2rad(50)), np.deg2rad(10), 3.0
    h_5deg = np.deg2rad(5) ** 2
    q = np.deg2rad([45, -45, 35, -35, 0, 40])
    assert sc.joint_limit_cost(q, q_min, q_max, q_th, k_H) == pytest.approx(k_H * 2 * h_5deg, rel=1e-12)
    rng = np.random.default_rng(9)
    kinks = np.deg2rad([-40, 40])
    H = lambda q: sc.joint_limit_cost(q, q_min, q_max, q_th, k_H)  # noqa: E731
    for q in rng.uniform(np.deg2rad(-60), np.deg2rad(60), size=(50, 6)):
        q = np.where(np.min(np.abs(q[:, None] - kinks), axis=1) < 1e-4, q + 1e-3, q)  # keep FD off the kinks
        g_fd = [(H(q + dq) - H(q - dq)) / 2e-6 for dq in np.eye(6) * 1e-6]
        np.testing.assert_allclose(sc.joint_limit_gradient(q, q_min, q_max, q_th, k_H), g_fd, atol=1e-7)


@pytest.fixture(scope="module")
def gripper_arm():
    return ArmKinematics(vp.URDF_PATH, ["gripper_tcp"])


SIM_MIN, SIM_MAX = np.deg2rad(vp.SIMULATOR_LIMITS_DEG)
Q_TH, K_H = np.deg2rad(10.0), 1.0
Q_NOMINAL = np.deg2rad([0.0, -90.0, 150.0, 0.0, 45.0, 0.0])  # well inside the simulator limits


def test_cost_and_cues_vanish_inside_thresholds(gripper_arm):
    J = gripper_arm.jacobian_local(Q_NOMINAL, "gripper_tcp")
    assert sc.joint_limit_cost(Q_NOMINAL, SIM_MIN, SIM_MAX, Q_TH, K_H) == 0.0
    g = sc.joint_limit_gradient(Q_NOMINAL, SIM_MIN, SIM_MAX, Q_TH, K_H)
    assert np.all(g == 0.0)
    assert np.all(sc.force_cues(g, J, sc.null_space_basis(E_Z, 0.4)) == 0.0)


def test_following_the_cues_decreases_H(gripper_arm):
    """Joint 1 near its upper limit: each lambda_i = f_i lowers H to first order (H_dot = -f_i^2), a finite
    step lowers it, lambda_i = -f_i raises it, and letting the device follow f makes H fall (Experiment 2)."""
    q = Q_NOMINAL + np.deg2rad([47.0, 0, 0, 0, 0, 0])
    s, d = sc.direction_and_distance([0.05, -0.03, 0.4])
    N = sc.null_space_basis(s, d)
    H = lambda q: sc.joint_limit_cost(q, SIM_MIN, SIM_MAX, Q_TH, K_H)  # noqa: E731
    grad = sc.joint_limit_gradient(q, SIM_MIN, SIM_MAX, Q_TH, K_H)
    J = gripper_arm.jacobian_local(q, "gripper_tcp")
    f = sc.force_cues(grad, J, N)
    assert np.max(np.abs(f)) > 1e-3
    for i in range(4):
        q_dot = sc.joint_velocities(J, N[:, i] * f[i])
        assert grad @ q_dot == pytest.approx(-f[i] ** 2, rel=1e-9, abs=1e-15)
        if abs(f[i]) > 1e-6:
            assert H(q + 1e-3 * q_dot) < H(q) < H(q - 1e-3 * q_dot)
    H_trace = [H(q)]
    for _ in range(200):  # device follows the cues: lambda = f, dt = 10 ms
        J = gripper_arm.jacobian_local(q, "gripper_tcp")
        f = sc.force_cues(sc.joint_limit_gradient(q, SIM_MIN, SIM_MAX, Q_TH, K_H), J, N)
        q = q + 0.01 * sc.joint_velocities(J, N @ f)
        H_trace.append(H(q))
    assert np.all(np.diff(H_trace) <= 1e-15)
    assert H_trace[-1] < 0.5 * H_trace[0]


# --------------------------------------------------------------------------- damped inverse


def test_joint_velocities_is_the_exact_inverse_away_from_singularities(gripper_arm):
    rng = np.random.default_rng(10)
    J_robot = gripper_arm.jacobian_local(Q_NOMINAL, "gripper_tcp")
    for J in [J_robot] + [rng.normal(size=(6, 6)) for _ in range(20)]:
        if np.linalg.svd(J, compute_uv=False)[-1] < 2 * sc.SINGULAR_EPS:
            continue
        twist = rng.normal(size=6)
        np.testing.assert_allclose(sc.joint_velocities(J, twist), np.linalg.solve(J, twist), rtol=1e-10, atol=1e-12)


def test_joint_velocities_stay_bounded_at_a_wrist_singularity(gripper_arm):
    q = Q_NOMINAL.copy()
    q[4] = 0.0  # q5 = 0 aligns axes 4 and 6
    J = gripper_arm.jacobian_local(q, "gripper_tcp")
    assert np.linalg.svd(J, compute_uv=False)[-1] < 1e-12
    J_inv = sc.damped_inverse(J)
    assert np.linalg.norm(J_inv, 2) <= (1 + 1e-9) / sc.SINGULAR_EPS
    rng = np.random.default_rng(12)
    x = rng.normal(size=6)
    twist = J @ x  # a feasible twist is still reproduced (up to the damping of the weakest directions)
    assert np.linalg.norm(J @ sc.joint_velocities(J, twist) - twist) < 0.02 * np.linalg.norm(twist)


def test_damping_switches_on_continuously():
    rng = np.random.default_rng(13)
    U, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    build = lambda s_min: U @ np.diag([2.0, 1.5, 1.0, 0.5, 0.3, s_min]) @ V.T  # noqa: E731
    eps = sc.SINGULAR_EPS
    below, above = sc.damped_inverse(build(eps * (1 - 1e-9))), sc.damped_inverse(build(eps * (1 + 1e-9)))
    np.testing.assert_allclose(below, above, atol=1e-6)


# ------------------------------------------------------------------ additions: speed scaling, camera rest task
from telecosim.models.shared_control import camera_interaction_matrix, camera_rest_twist, uniform_speed_scale  # noqa: E402


def test_uniform_speed_scale_keeps_direction_and_respects_limits():
    rng = np.random.default_rng(3)
    limit = np.array([4.0, 4.0, 4.0, 6.0, 6.0, 10.0])
    for _ in range(50):
        qd = rng.normal(0, 8, 6)
        k = uniform_speed_scale(qd, limit)
        assert 0 < k <= 1
        assert np.all(np.abs(k * qd) <= limit + 1e-12)
        if k < 1:
            assert np.isclose(np.max(np.abs(k * qd) / limit), 1.0), "scaled exactly onto the tightest limit"
    assert uniform_speed_scale(limit / 2, limit) == 1.0


def test_camera_rest_twist_leaves_the_image_task_untouched_and_pulls_back():
    rng = np.random.default_rng(4)
    for _ in range(20):
        p = rng.uniform(-0.3, 0.3, 4)
        L = camera_interaction_matrix(p, rng.uniform(0.5, 1.5), rng.uniform(0.5, 1.5))
        J = rng.normal(0, 1, (6, 6))
        q, q_rest = rng.normal(0, 0.3, 6), rng.normal(0, 0.3, 6)
        twist = camera_rest_twist(L, J, q, q_rest, 1.0)
        np.testing.assert_allclose(L @ twist, 0.0, atol=1e-10)      # p_dot unchanged
        # in twist space it never opposes the return twist -J (q - q_rest) (orthogonal projection)
        assert (J @ (q - q_rest)) @ twist <= 1e-12


# ------------------------------------------------------- speed: the assemblies equal the textbook forms
# shared_control builds its small matrices from Python floats (numpy's per-call overhead dominates at
# this size). They must equal the textbook numpy forms bit for bit (signed zeros included): the closed
# loop with rendered vision grows any last-bit difference (tests/performance).


def _textbook_skew(s):
    x, y, z = s
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _test_directions():
    rng = np.random.default_rng(21)
    special = [np.array(v, dtype=float) for v in
               ([0, 0, 1], [0, 0, -1], [1, 0, 0], [0, -1, 0], [-0.0, 0.0, 1], [0.0, -0.0, -1], [0.6, -0.0, 0.8])]
    return special + [random_unit(rng) for _ in range(200)]


def _same_bits(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def test_gripper_matrices_equal_the_textbook_forms_bit_for_bit():
    for k, s in enumerate(_test_directions()):
        d = 0.05 + 0.1 * (k % 7)
        P_s, S = np.eye(3) - np.outer(s, s), _textbook_skew(s)
        assert _same_bits(sc.skew(s), S)
        assert _same_bits(sc.interaction_matrix_s(s, d), np.hstack([-P_s / d, S]))
        N = np.column_stack([np.concatenate([s, np.zeros(3)]), np.concatenate([np.zeros(3), s]),
                             np.concatenate([-S @ E_Y, -P_s @ E_Y / d]), np.concatenate([S @ E_X, P_s @ E_X / d])])
        assert _same_bits(sc.null_space_basis(s, d), N)
        P = s * d
        assert _same_bits(sc.direction_and_distance(P)[1], float(np.linalg.norm(P)))


def test_gripper_twist_and_damped_inverse_equal_the_textbook_forms_bit_for_bit():
    """(4) as ``k_G * L_s^+ @ s_d + N @ lambda`` with L_s^+ = d^2/(1+d^2) L_s^T, and the damped inverse as
    ``(V * (sigma / (sigma**2 + mu^2))) @ U^T``, in numpy: the same bits (the controllers' outputs)."""
    rng = np.random.default_rng(24)
    for k, s in enumerate(_test_directions()):
        d, k_G = 0.05 + 0.1 * (k % 7), (2.0, 0.0, 0.7)[k % 3]
        s_d, lam = random_unit(rng), rng.normal(size=4) * (k % 4 != 0)
        P_s, S = np.eye(3) - np.outer(s, s), _textbook_skew(s)
        N = np.column_stack([np.concatenate([s, np.zeros(3)]), np.concatenate([np.zeros(3), s]),
                             np.concatenate([-S @ E_Y, -P_s @ E_Y / d]), np.concatenate([S @ E_X, P_s @ E_X / d])])
        textbook = k_G * (d * d / (1.0 + d * d) * np.hstack([-P_s / d, S]).T) @ s_d + N @ lam
        assert _same_bits(sc.gripper_twist(s, d, s_d, k_G, lam), textbook)
    arm = ArmKinematics()
    for k in range(200):
        q = rng.uniform(-np.pi, np.pi, 6)
        if k % 2:
            q[4] = rng.normal(0.0, 0.01)               # near the wrist singularity: sigma_min < eps, damped
        J = arm.jacobian_local(q, "gripper_tcp")
        U, sigma, Vt = np.linalg.svd(J)
        mu2 = 0.0 if sigma[-1] >= sc.SINGULAR_EPS else sc.MU_MAX**2 * (1.0 - (sigma[-1] / sc.SINGULAR_EPS) ** 2)
        assert _same_bits(sc.damped_inverse(J), (Vt.T * (sigma / (sigma**2 + mu2))) @ U.T)


def test_uniform_speed_scale_equals_the_numpy_form_bit_for_bit():
    """The scale on floats against ``1 / max(|q_dot| / q_dot_max)`` in numpy: random commands within and
    beyond the limits, exactly at a limit, with NaN and infinities (a NaN scale where numpy's is NaN), and
    the limits numpy decides (zero, negative, a scalar)."""
    rng = np.random.default_rng(26)
    limits = np.array([4.3633, 4.3633, 4.3633, 6.5450, 6.5450, 10.472])

    def numpy_form(q_dot, q_dot_max):
        with np.errstate(divide="ignore", invalid="ignore"):
            worst = float((np.abs(np.asarray(q_dot, dtype=float)) / np.asarray(q_dot_max, dtype=float)).max())
        return 1.0 if worst <= 1.0 else 1.0 / worst

    cases = [(rng.normal(0.0, 4.0, 6) * rng.uniform(0.1, 3.0), limits) for _ in range(300)]
    cases += [(-limits, limits), (limits * np.array([1, 1, 1, 1, 1, 1.0000000000000002]), limits),
              (np.array([0.0, -0.0, 1.0, np.nan, 50.0, 0.0]), limits), (np.array([np.inf, 0, 0, 0, 0, 0]), limits),
              (np.full(6, np.inf), np.full(6, np.inf)), (np.ones(6), np.array([1.0, 0.0, 1, 1, 1, 1])),
              (np.zeros(6), np.array([1.0, 0.0, 1, 1, 1, 1])), (np.ones(6) * 3, -limits), (np.ones(6) * 3, 2.0)]
    for q_dot, q_dot_max in cases:
        with np.errstate(divide="ignore", invalid="ignore"):        # zero limits: numpy's path, as before
            got = sc.uniform_speed_scale(q_dot, q_dot_max)
        expected = numpy_form(q_dot, q_dot_max)
        if np.isnan(expected):        # a NaN (the run stops on it): its sign and payload are the CPU's
            assert np.isnan(got), (q_dot, q_dot_max)
        else:
            assert _same_bits(np.float64(got), np.float64(expected)), (q_dot, q_dot_max)


def test_camera_matrices_equal_the_textbook_forms_bit_for_bit():
    rng = np.random.default_rng(22)
    for _ in range(200):
        P_O, P_G = rng.normal(size=(2, 3)) * [0.3, 0.3, 0.1] + [0, 0, 1.0]
        (p_O, Z_O), (p_G, Z_G) = camera.project_point(P_O), camera.project_point(P_G)
        X, Y, Z = P_O
        assert _same_bits(p_O, np.array([X / Z, Y / Z])) and Z_O == Z
        p = np.concatenate([p_O, p_G])
        L = np.vstack([sc.point_interaction_matrix(p[0], p[1], Z_O), sc.point_interaction_matrix(p[2], p[3], Z_G)])
        assert _same_bits(sc.camera_interaction_matrix(p, Z_O, Z_G), L)
        assert _same_bits(sc.pseudo_inverse(L), np.linalg.pinv(L))
        p_d, c_v_G = rng.normal(0, 0.1, 4), rng.normal(size=3)
        textbook = np.linalg.pinv(L) @ (2.0 * (p_d - p) + np.concatenate([np.zeros(2), L[2:, :3] @ c_v_G]))
        assert _same_bits(sc.camera_twist(p, p_d, Z_O, Z_G, c_v_G, 2.0), textbook)
    A = np.array([[1.0, 0.0], [0.0, 1e-17], [0.0, 0.0]])      # a singular value below the cutoff
    assert _same_bits(sc.pseudo_inverse(A), np.linalg.pinv(A))


def test_svd_and_norm_equal_numpy_bit_for_bit():
    rng = np.random.default_rng(23)
    for A in [rng.normal(size=(6, 6)), rng.normal(size=(4, 6)), np.diag([1.0, 1e-3, 0.0, 2.0, 0.5, 0.0])]:
        for full in (True, False):
            assert all(_same_bits(a, b) for a, b in zip(sc.svd(A, full), np.linalg.svd(A, full_matrices=full)))
    for v in rng.normal(size=(50, 4)):
        assert _same_bits(poses_norm(v), float(np.linalg.norm(v))) and _same_bits(poses_norm(v[:3]), float(np.linalg.norm(v[:3])))
    with pytest.raises(np.linalg.LinAlgError), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # LAPACK's "invalid value" on the way
        sc.svd(np.full((6, 6), np.nan))


def test_joint_limit_cost_and_gradient_together():
    rng = np.random.default_rng(24)
    q_min, q_max = -np.ones(6), np.ones(6)
    for q in rng.uniform(-1.2, 1.2, (50, 6)):
        H, grad = sc.joint_limit_cost_and_gradient(q, q_min, q_max, 0.2, 3.0)
        assert H == sc.joint_limit_cost(q, q_min, q_max, 0.2, 3.0)
        assert _same_bits(grad, sc.joint_limit_gradient(q, q_min, q_max, 0.2, 3.0))
        above, below = np.maximum(q - 0.8, 0.0), np.maximum(-0.8 - q, 0.0)      # the textbook form
        assert H == float(3.0 * np.sum(above**2 + below**2)) and _same_bits(grad, 6.0 * (above - below))


def test_joint_limit_cost_inside_the_thresholds_is_the_general_form_bit_for_bit():
    """Inside every threshold the cost returns at once (no excess to compute): the same bits as the general
    form, also on the thresholds themselves, at signed zeros (q = -0.0 on a threshold of +0.0), with
    NaN and with k_H = inf (H and the gradient NaN there, as k_H * 0)."""
    rng = np.random.default_rng(25)
    q_min, q_max = np.deg2rad(vp.JOINT_LIMITS_DEG)
    q_th = np.deg2rad(30.0)

    def general(q, q_min, q_max, q_th, k_H):
        with np.errstate(invalid="ignore"):          # inf * 0
            return _general(q, q_min, q_max, q_th, k_H)

    def _general(q, q_min, q_max, q_th, k_H):
        above = np.maximum(np.asarray(q) - (np.asarray(q_max) - q_th), 0.0)
        below = np.maximum(np.asarray(q_min) + q_th - np.asarray(q), 0.0)
        return float(k_H * (above**2 + below**2).sum()), 2.0 * k_H * (above - below)

    cases = [(rng.uniform(q_min + q_th, q_max - q_th), q_min, q_max, q_th, k) for k in (1.0, 0.0, 2.5, np.inf)
             for _ in range(50)]
    cases += [(rng.uniform(q_min, q_max), q_min, q_max, q_th, 1.0) for _ in range(100)]
    on_threshold = (q_max - q_th).copy()
    cases += [(on_threshold, q_min, q_max, q_th, 1.0), (q_min + q_th, q_min, q_max, q_th, 1.0),
              (np.full(6, -0.0), -np.ones(6), np.full(6, 0.5), 0.5, 1.0),     # on the threshold +0.0
              (np.full(6, np.nan), q_min, q_max, q_th, 1.0),
              (np.zeros(6), -1.0, 1.0, 0.2, 1.0)]                               # scalar limits (broadcast)
    inside = 0
    for q, lo, hi, th, k_H in cases:
        H, grad = sc.joint_limit_cost_and_gradient(q, lo, hi, th, k_H)
        H_ref, grad_ref = general(q, lo, hi, th, k_H)
        assert _same_bits(np.float64(H), np.float64(H_ref)) and _same_bits(grad, grad_ref)
        inside += not np.any(grad_ref) and not np.isnan(H_ref)
    assert inside > 150


def _null_space_sweep(axis, rate, stop, dt=0.01, T=40.0):
    """Integrate law (4) with lambda_axis = rate from the cell's start on the true kinematics; returns the
    per-joint smallest margin to the Viper S850's limits [deg] and the last (q, d)."""
    from telecosim.models.cell import CellConfig, initial_state
    from telecosim.models.kinematics import ArmKinematics
    from telecosim.models import viper850 as vp
    kin, cfg = ArmKinematics(), CellConfig()
    q, O = initial_state(cfg).q_G.copy(), np.asarray(cfg.object_position)
    q_min, q_max = np.deg2rad(vp.JOINT_LIMITS_DEG)
    lam = np.zeros(4)
    lam[axis - 1] = rate
    margin = np.full(6, np.inf)
    for _ in range(int(T / dt)):
        R, p = kin.placement(q, "gripper_tcp")
        s, d = sc.direction_and_distance(R.T @ (O - p))
        margin = np.minimum(margin, np.degrees(np.minimum(q - q_min, q_max - q)))
        if stop(q, d):
            break
        q = q + dt * sc.joint_velocities(kin.jacobian_local(q, "gripper_tcp"), sc.gripper_twist(s, d, E_Z, 2.0, lam))
    return margin, q, d


def test_which_null_space_directions_reach_the_viper_limits():
    """docs/experiments.md: with the Viper S850's own limits (ViSP vpViper850 = the datasheet) and
    q_th = 30 deg, the approach meets the object with every joint > 60 deg from its limits (no cue can
    appear), the roll moves joint 6 alone (its +-360 deg limit is a 330 deg turn away), and the motions on
    the sphere enter the cue zone (joint 3 upper going down, joint 5 upper going up or sideways)."""
    margin, _, d = _null_space_sweep(1, 0.02, lambda q, d: d < 0.05)
    assert d < 0.05 and margin.min() > 60.0, margin
    from telecosim.models.cell import CellConfig, initial_state
    q0 = initial_state(CellConfig()).q_G
    margin, q, _ = _null_space_sweep(2, 0.2, lambda q, d: False, T=5.0)
    np.testing.assert_allclose(q[:5], q0[:5], atol=1e-6)     # the roll is joint 6 alone
    assert q[5] == pytest.approx(q0[5] + 1.0, abs=0.01) and margin[5] > 300.0
    for axis, rate, T in ((3, 0.02, 8.0), (3, -0.02, 8.0), (4, 0.02, 20.0)):
        margin, _, _ = _null_space_sweep(axis, rate, lambda q, d: False, T=T)
        assert margin.min() < 30.0, (axis, rate, margin)     # the cue zone q_th = 30 deg is entered
