"""The visual-quality index (models/visual_quality.py): its features against the camera model, its analytic
gradients against finite differences (twists and joints, both arms), the descent property of the cue and of
the camera objective, and the soft count of markers."""

import dataclasses
import math

import numpy as np
import pytest

from telecosim.models import shared_control as sc
from telecosim.models import visual_quality as vqm
from telecosim.models.camera import CameraIntrinsics
from telecosim.models.cell import CellConfig, initial_state
from telecosim.models.cost_terms import CellKinematics
from telecosim.models.markers import gripper_layout
from telecosim.models.poses import homogeneous, inverse
from telecosim.models.vision import VISIBLE, marker_visibility

PRM = vqm.VisualQualityParams()
K = CameraIntrinsics()


def twist_step(T, xi, eps):
    """Pose of a frame after the small body twist ``eps xi`` (first order is all the tests need, the
    finite differences below are central, hence second-order accurate)."""
    import pinocchio as pin
    M = pin.exp6(pin.Motion(np.asarray(xi[:3]), np.asarray(xi[3:])) * eps)
    return T @ homogeneous(M.rotation, M.translation)


class Cell:
    """The experiments' cell (start tilt 15 deg) as the cue terms see it: evaluate(q_G, q_C) -> the term's
    (index, dH/dq_G, dH/dq_C) at a fresh CellConfiguration; poses(q_G, q_C) -> (cT_G, cT_O)."""

    def __init__(self):
        cell = dataclasses.replace(CellConfig(), gripper_start_tilt=15.0)
        self.start = initial_state(cell)
        self.kinematics = CellKinematics(cell)
        self.term = vqm.VisualQualityTerm()

    def evaluate(self, q_G, q_C):
        return self.term.evaluate(self.kinematics.configuration(q_G, q_C))

    def poses(self, q_G, q_C):
        return self.term.poses(self.kinematics.configuration(q_G, q_C))

    def jacobians(self, q_G, q_C):
        cfg = self.kinematics.configuration(q_G, q_C)
        return cfg.gripper_jacobian(), vqm.camera_jacobian(cfg)


_CELL = None


def the_cell() -> Cell:
    global _CELL
    if _CELL is None:
        _CELL = Cell()
    return _CELL


def random_views(n, seed):
    """Camera-frame poses of gripper and object around the experiments' layout, with markers in every state
    (well seen, small, oblique, near the border, lost)."""
    rng = np.random.default_rng(seed)
    c = the_cell()
    for _ in range(n):
        yield c.poses(c.start.q_G + rng.normal(0.0, 0.5, 6), c.start.q_C + rng.normal(0.0, 0.15, 6))


@pytest.fixture(scope="module")
def cell_term():
    c = the_cell()
    return None, c.start, c


def H_of(T_cam_G, T_cam_O):
    return vqm.visual_quality(T_cam_G, T_cam_O, PRM, K).H


# ------------------------------------------------------------------------------------------ features


def test_a_marker_facing_the_camera_square_and_large_costs_nothing_and_the_lost_limits_cost_one():
    """c_m = 0 inside every threshold; exactly 1 where one feature reaches the Vision unit's own limit (its
    80 deg view angle, its 4 px margin, the lost size), so g_m = e^-1 there."""
    arrays = vqm.marker_arrays(gripper_layout())
    one = vqm.MarkerArrays(arrays.centres[:1] * 0, np.array([[0.0, 0.0, -1.0]]), arrays.corners[:1] * 0,
                           arrays.sizes[:1])
    L = one.sizes[0]
    corners = np.array([[-L / 2, L / 2, 0], [L / 2, L / 2, 0], [L / 2, -L / 2, 0], [-L / 2, -L / 2, 0]])

    def marker_at(Z, angle_deg=0.0, shift_u=0.0):
        a = math.radians(angle_deg)
        R = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
        n = R @ np.array([0.0, 0.0, -1.0])
        c = np.array([shift_u * Z / K.px, 0.0, Z])   # on the optical axis (shifted by shift_u px)
        arr = vqm.MarkerArrays(c[None], n[None], (c + corners @ R.T)[None], one.sizes)
        return vqm.body_quality(K, np.eye(4), arr, dataclasses.replace(PRM, n_seen=5.0)).costs[0]

    f = 0.5 * (K.px + K.py)
    assert marker_at(0.8) == 0.0                                         # 49 px, square, centred
    assert marker_at(f * L / PRM.size_lost_px) == pytest.approx(1.0)    # the lost size
    assert marker_at(f * L / (0.5 * (PRM.size_th_px + PRM.size_lost_px))) == pytest.approx(0.25)  # halfway: 1/4
    # incidence at the 80 deg limit, measured from the ray to the centre (the marker is at the image centre)
    assert marker_at(0.8, PRM.view_lost_deg) == pytest.approx(1.0)
    assert marker_at(0.8, PRM.view_th_deg - 1.0) == 0.0
    # the border: the marker's right corners at the lost margin from the right image side
    half = 0.5 * f * L / 0.8 * K.px / f
    to_lost = (K.width - 0.5 - PRM.border_lost_px) - K.u0 - half
    assert marker_at(0.8, 0.0, to_lost) == pytest.approx(2.0, rel=1e-3)   # two corners, each 1
    assert marker_at(0.8, 0.0, to_lost - (PRM.border_th_px - PRM.border_lost_px) - 1.0) == 0.0


def test_an_edge_on_or_lost_marker_is_costly_exactly_where_the_vision_unit_drops_it(cell_term):
    """Over random views: every marker the Vision unit's visibility rule drops has c_m >= 1 - (its features'
    small disagreement: the rule tests the ray to the centre and the margin of every corner, as the index
    does), and every marker with c_m = 0 is visible."""
    layout = gripper_layout()
    dropped, kept = [], []
    for T_cam_G, T_cam_O in random_views(60, 3):
        bq = vqm.visual_quality(T_cam_G, T_cam_O, PRM, K).gripper
        for m, c in zip(layout.markers, bq.costs):
            vis = marker_visibility(K, T_cam_G @ m.T_body_marker, m.size)
            (kept if vis == VISIBLE else dropped).append(c)
    dropped, kept = np.array(dropped), np.array(kept)
    assert len(dropped) > 20 and len(kept) > 20
    assert dropped.min() >= 0.999
    assert np.all(kept[kept == 0.0] == 0.0) and (kept == 0.0).sum() > 10


# ------------------------------------------------------------------------------------------ gradients


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_twist_gradients_match_finite_differences(seed):
    """dH/dxi_C (camera twist, F_C) and dH/dxi_G (gripper twist, F_G) against central differences of H at
    perturbed poses, over views where H > 0."""
    checked = 0
    eps = 1e-6
    for T_cam_G, T_cam_O in random_views(12, seed):
        vq = vqm.visual_quality(T_cam_G, T_cam_O, PRM, K)
        if vq.H == 0.0:
            continue
        fd_C, fd_G = np.zeros(6), np.zeros(6)
        for i, e in enumerate(np.eye(6)):
            # the camera moves: every body pose in F_C is premultiplied by the inverse camera motion
            Cp, Cm = inverse(twist_step(np.eye(4), e, eps)), inverse(twist_step(np.eye(4), e, -eps))
            fd_C[i] = (H_of(Cp @ T_cam_G, Cp @ T_cam_O) - H_of(Cm @ T_cam_G, Cm @ T_cam_O)) / (2 * eps)
            fd_G[i] = (H_of(twist_step(T_cam_G, e, eps), T_cam_O)
                       - H_of(twist_step(T_cam_G, e, -eps), T_cam_O)) / (2 * eps)
        scale = max(1.0, np.abs(fd_C).max(), np.abs(fd_G).max())
        np.testing.assert_allclose(vq.grad_camera, fd_C, atol=2e-6 * scale)
        np.testing.assert_allclose(vq.grad_gripper, fd_G, atol=2e-6 * scale)
        checked += 1
    assert checked >= 4


def test_joint_gradients_match_finite_differences_for_both_arms(cell_term):
    """dH/dq_G and dH/dq_C by the chain rule through the LOCAL Jacobians, against central differences of H
    through the arms' forward kinematics."""
    _, st, term = cell_term
    rng = np.random.default_rng(11)
    checked, eps = 0, 1e-6
    while checked < 4:
        q_G, q_C = st.q_G + rng.normal(0.0, 0.5, 6), st.q_C + rng.normal(0.0, 0.15, 6)
        vq, g_G, g_C = term.evaluate(q_G, q_C)
        if not (np.abs(g_G).max() > 1e-3 and np.abs(g_C).max() > 1e-3):   # a view where both arms matter
            continue
        E = np.eye(6) * eps
        fd_G = [(term.evaluate(q_G + e, q_C)[0].H - term.evaluate(q_G - e, q_C)[0].H) / (2 * eps) for e in E]
        fd_C = [(term.evaluate(q_G, q_C + e)[0].H - term.evaluate(q_G, q_C - e)[0].H) / (2 * eps) for e in E]
        scale = max(1.0, np.abs(fd_G).max(), np.abs(fd_C).max())
        np.testing.assert_allclose(g_G, fd_G, atol=2e-6 * scale)
        np.testing.assert_allclose(g_C, fd_C, atol=2e-6 * scale)
        checked += 1


def test_the_static_object_has_no_gripper_gradient(cell_term):
    """H_O depends on the camera only: its part of dH/dq_G is exactly zero, its part of dH/dq_C is not."""
    _, st, term = cell_term
    rng = np.random.default_rng(5)
    for _ in range(30):
        vq, _, _ = term.evaluate(st.q_G, st.q_C + rng.normal(0.0, 0.3, 6))
        if vq.object.H > 0:
            np.testing.assert_array_equal(vq.grad_gripper, vq.gripper.grad_body)
            assert np.abs(vq.object.grad_camera).max() > 0
            return
    pytest.fail("no view with H_O > 0")


def test_with_the_camera_following_the_gradient_is_the_total_derivative_along_the_cells_motion(cell_term):
    """The cue term's dH/dq_G (camera_follows, the default) against central differences of H along the motion
    in which each gripper joint moves and the camera arm answers with the camera law's feed-forward
    L^+ [0; L_v cR_G v_G] (which keeps p still: checked too). The plain partial derivative (camera_follows
    False) differs from it there: the camera's answer matters."""
    _, st, c = cell_term
    rng = np.random.default_rng(13)
    plain = vqm.VisualQualityTerm(camera_follows=False)
    checked, eps = 0, 1e-6
    while checked < 3:
        q_G, q_C = st.q_G + rng.normal(0.0, 0.4, 6), st.q_C + rng.normal(0.0, 0.1, 6)
        cfg = c.kinematics.configuration(q_G, q_C)
        H, grad = c.term.value_and_gradient(cfg)
        if not np.abs(grad).max() > 1e-2:
            continue
        J_G, J_C = c.jacobians(q_G, q_C)
        T_cam_G, T_cam_O = c.poses(q_G, q_C)
        L = sc.camera_interaction_matrix(np.concatenate([T_cam_O[:2, 3] / T_cam_O[2, 3],
                                                         T_cam_G[:2, 3] / T_cam_G[2, 3]]), T_cam_O[2, 3], T_cam_G[2, 3])
        fd = np.zeros(6)
        for k in range(6):
            v_G = (J_G @ np.eye(6)[k])[:3]
            xi_C = sc.pseudo_inverse(L) @ np.concatenate([np.zeros(2), L[2:, :3] @ (T_cam_G[:3, :3] @ v_G)])
            dq_C = np.linalg.solve(J_C, xi_C)
            plus, minus = (q_G + eps * np.eye(6)[k], q_C + eps * dq_C), (q_G - eps * np.eye(6)[k], q_C - eps * dq_C)
            fd[k] = (c.evaluate(*plus)[0].H - c.evaluate(*minus)[0].H) / (2 * eps)
            p_of = lambda qs: np.concatenate([T[:2, 3] / T[2, 3] for T in c.poses(*qs)[::-1]])  # noqa: E731
            assert np.abs(p_of(plus) - p_of(minus)).max() < 1e-9        # the camera's answer keeps p still
        np.testing.assert_allclose(grad, fd, atol=2e-6 * max(1.0, np.abs(fd).max()))
        assert np.abs(plain.value_and_gradient(cfg)[1] - grad).max() > 1e-3 * np.abs(grad).max()
        checked += 1


# ------------------------------------------------------------------------------------------ descent


def test_commanding_lambda_along_the_cue_lowers_H_and_against_it_raises_it(cell_term):
    """Eq. (10) with this term's dH/dq_G: the null-space motion q_dot = J_G^-1 N lambda along the cue,
    lambda = f (the operator follows the force), with the camera arm answering as the camera law's
    feed-forward does, lowers H over a small step; lambda = -f raises it."""
    _, st, c = cell_term
    rng = np.random.default_rng(21)
    checked = 0
    while checked < 5:
        q_G, q_C = st.q_G + rng.normal(0.0, 0.5, 6), st.q_C + rng.normal(0.0, 0.1, 6)
        cfg = c.kinematics.configuration(q_G, q_C)
        H0, g_G = c.term.value_and_gradient(cfg)
        if H0 == 0.0:
            continue
        T_cam_G, T_cam_O = c.poses(q_G, q_C)
        s, d = sc.direction_and_distance(sc.relative_position(T_cam_G[:3, :3], T_cam_G[:3, 3], T_cam_O[:3, 3]))
        J_G, J_C = c.jacobians(q_G, q_C)
        N = sc.null_space_basis(s, d)
        f = sc.force_cues(g_G, J_G, N)
        if np.linalg.norm(f) < 1e-3:
            continue
        qd_G = sc.damped_inverse(J_G) @ N @ f
        L = sc.camera_interaction_matrix(np.concatenate([T_cam_O[:2, 3] / T_cam_O[2, 3],
                                                         T_cam_G[:2, 3] / T_cam_G[2, 3]]), T_cam_O[2, 3], T_cam_G[2, 3])
        v_G = (J_G @ qd_G)[:3]
        qd_C = np.linalg.solve(J_C, sc.pseudo_inverse(L) @ np.concatenate([np.zeros(2), L[2:, :3] @ (T_cam_G[:3, :3] @ v_G)]))
        dt = 1e-4 / np.linalg.norm(qd_G)
        assert c.evaluate(q_G + dt * qd_G, q_C + dt * qd_C)[0].H < H0
        assert c.evaluate(q_G - dt * qd_G, q_C - dt * qd_C)[0].H > H0
        checked += 1


def test_the_camera_objective_lies_in_the_image_tasks_null_space_and_descends(cell_term):
    """camera_quality_twist: L times it is zero (p_dot unchanged, to rounding), and a small step of the camera
    arm along it lowers H; the same step backwards (the wrong sign) raises it."""
    cell, st, term = cell_term
    rng = np.random.default_rng(8)
    checked = 0
    while checked < 5:
        q_C = st.q_C + rng.normal(0.0, 0.2, 6)
        vq, _, grad_q_C = term.evaluate(st.q_G, q_C)
        if vq.H == 0.0:
            continue
        T_cam_G, T_cam_O = term.poses(st.q_G, q_C)
        (p_O, Z_O), (p_G, Z_G) = [(T[:2, 3] / T[2, 3], T[2, 3]) for T in (T_cam_O, T_cam_G)]
        L = sc.camera_interaction_matrix(np.concatenate([p_O, p_G]), Z_O, Z_G)
        J_C = term.jacobians(st.q_G, q_C)[1]
        xi = sc.camera_quality_twist(L, J_C, grad_q_C, 1.0)
        if np.linalg.norm(xi) < 1e-6:
            continue
        assert np.abs(L @ xi).max() < 1e-12 * max(1.0, np.abs(grad_q_C).max())
        qd = np.linalg.solve(J_C, xi)
        assert grad_q_C @ qd < 0
        dt = 1e-4 / np.linalg.norm(qd)
        assert term.evaluate(st.q_G, q_C + dt * qd)[0].H < vq.H
        assert term.evaluate(st.q_G, q_C - dt * qd)[0].H > vq.H
        checked += 1


# ------------------------------------------------------------------------------------------ combination


def test_the_soft_count_charges_the_loss_of_a_marker_but_is_no_cliff():
    """With g = exp(-c): two well-seen markers cost nothing, one k_V (n_seen - 1)^2, none k_V n_seen^2;
    H is continuous in each marker's cost (a small change of c gives a small change of H)."""
    def H_of_costs(costs, prm=PRM):
        n_eff = float(np.exp(-np.asarray(costs)).sum())
        return prm.k_V * max(prm.n_seen - n_eff, 0.0) ** 2

    inf = np.inf
    assert H_of_costs([0, 0, inf, inf]) == 0.0
    assert H_of_costs([0, inf, inf, inf]) == pytest.approx(PRM.k_V * (PRM.n_seen - 1) ** 2)
    assert H_of_costs([inf] * 4) == pytest.approx(PRM.k_V * PRM.n_seen**2)
    # the same formula as the module: a body whose markers have these costs
    arrays = vqm.marker_arrays(gripper_layout())
    T = homogeneous(np.eye(3), [0.0, 0.0, 0.6])
    bq = vqm.body_quality(K, T, arrays, PRM)
    assert bq.H == pytest.approx(H_of_costs(bq.costs))
    assert bq.n_eff == pytest.approx(np.exp(-bq.costs).sum())


def test_bad_parameters_are_refused_with_the_field_named():
    with pytest.raises(ValueError, match="size"):
        vqm.VisualQualityParams(size_th_px=5.0, size_lost_px=8.0)
    with pytest.raises(ValueError, match="view_lost_deg"):
        vqm.VisualQualityParams(view_lost_deg=95.0)
    with pytest.raises(ValueError, match="n_seen"):
        vqm.VisualQualityParams(n_seen=0.0)
