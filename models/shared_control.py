"""The shared-control equations of Abi-Farraj, Pedemonte & Robuffo Giordano (IROS 2016), Sect. III-IV.

Plain functions, numpy arrays in and out; equation numbers are the paper's.

Conventions (DESIGN.md §2). F_G gripper (Z_G approach axis), F_C camera (Z_C optical axis), F_O object.
Twists are [v; omega] (linear first), each expressed in its own frame. P = ^G P_O, d = |P|, s = P / d,
P_s = I - s s^T. The object is static and the gripper moves, so ``P_dot = -v_G - omega_G x P``.

Sign of lambda_1: with this kinematics moving along n1 = [s; 0] (kept exactly as the paper) gives
``d_dot = -lambda_1``: lambda_1 > 0 APPROACHES the object. The paper writes d_dot = +lambda_1.
"""

from __future__ import annotations

import numpy as np

E_X = np.array([1.0, 0.0, 0.0])
E_Y = np.array([0.0, 1.0, 0.0])

# Variable damping of the joint-space inverse (see damped_inverse): none while the smallest singular value
# of J_G exceeds SINGULAR_EPS; MU_MAX = SINGULAR_EPS keeps the damped gain bounded by 1/SINGULAR_EPS.
SINGULAR_EPS = 0.02
MU_MAX = 0.02


def skew(v) -> np.ndarray:
    """[v]x, so that ``skew(a) @ b == cross(a, b)``."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


# ------------------------------------------------------------------------------------ gripper, (1)-(5)


def relative_pose(cR_G, cP_G, cR_O, cP_O) -> tuple[np.ndarray, np.ndarray]:
    """Object pose in the gripper frame from both poses in the camera frame (Sect. II):
    ``gR_O = cR_G^T cR_O``, ``gP_O = cR_G^T (cP_O - cP_G)``."""
    cR_G = np.asarray(cR_G)
    return cR_G.T @ cR_O, cR_G.T @ (np.asarray(cP_O) - cP_G)


def direction_and_distance(P) -> tuple[np.ndarray, float]:
    """Eq. (2): s = P / |P| and d = |P|, with P = ^G P_O."""
    P = np.asarray(P, dtype=float)
    d = float(np.linalg.norm(P))
    return P / d, d


def interaction_matrix_s(s, d) -> np.ndarray:
    """Eq. (3): ``L_s = [-P_s / d, [s]x]`` (3x6, rank 2), ``s_dot = L_s [v_G; omega_G]``."""
    s = np.asarray(s, dtype=float)
    P_s = np.eye(3) - np.outer(s, s)
    return np.hstack([-P_s / d, skew(s)])


def interaction_matrix_s_pinv(s, d) -> np.ndarray:
    """Moore-Penrose pseudo-inverse of (3) in closed form: ``L_s^+ = d^2 / (1 + d^2) L_s^T`` (s unit).

    Why: ``L_s L_s^T = P_s / d^2 + [s]x [s]x^T = (1 + 1/d^2) P_s`` and ``L_s^T P_s = L_s^T``. Exact, and it
    avoids an SVD whose third singular value is rounding noise (rank 2).
    """
    return d * d / (1.0 + d * d) * interaction_matrix_s(s, d).T


def null_space_basis(s, d) -> np.ndarray:
    """Eq. (5): N = [n1 n2 n3 n4] (6x4), a basis of ker L_s.

    n1 = [s; 0]: ``d_dot = -lambda_1`` (approach for lambda_1 > 0; the paper writes +lambda_1), s fixed.
    n2 = [0; s]: rotation about s at rate lambda_2; P unchanged.
    n3 = [-[s]x e_y; -P_s e_y / d], n4 = [[s]x e_x; P_s e_x / d]: motions on the sphere of radius d around the
    object, P unchanged in F_G; at s = e_z, n3 is +X_G translation with rotation -lambda_3/d about Y_G, n4 is
    +Y_G translation with rotation +lambda_4/d about X_G. n3 and n4 are not orthogonal in general.
    """
    s = np.asarray(s, dtype=float)
    P_s = np.eye(3) - np.outer(s, s)
    S = skew(s)
    zero = np.zeros(3)
    return np.column_stack(
        [
            np.concatenate([s, zero]),
            np.concatenate([zero, s]),
            np.concatenate([-S @ E_Y, -P_s @ E_Y / d]),
            np.concatenate([S @ E_X, P_s @ E_X / d]),
        ]
    )


def gripper_twist(s, d, s_d, k_G, lam) -> np.ndarray:
    """Eq. (4): ``[v_G; omega_G] = k_G L_s^+ s_d + N lambda``.

    (1)'s ``-L_s^+ s`` term vanishes since ``L_s^T s = 0``. Then ``s_dot = k_G P_s s_d`` (s -> s_d from any
    s != -s_d, d unchanged) and lambda drives the null-space motions of :func:`null_space_basis`, with
    ``d_dot = -lambda_1``.
    """
    s_d, lam = np.asarray(s_d, dtype=float), np.asarray(lam, dtype=float)
    return k_G * interaction_matrix_s_pinv(s, d) @ s_d + null_space_basis(s, d) @ lam


# ------------------------------------------------------------------------------------- camera, (6)


def project_point(P_cam) -> tuple[np.ndarray, float]:
    """Normalized image coordinates (x, y) = (X/Z, Y/Z) and depth Z of a point given in the camera frame."""
    X, Y, Z = np.asarray(P_cam, dtype=float)
    return np.array([X / Z, Y / Z]), float(Z)


def point_interaction_matrix(x, y, Z) -> np.ndarray:
    """L_p (2x6) of a normalized point (x, y) at depth Z, static point, camera twist [v_C; omega_C]
    (Chaumette & Hutchinson 2006): ``p_dot = L_p [v_C; omega_C]``."""
    return np.array(
        [
            [-1.0 / Z, 0.0, x / Z, x * y, -(1.0 + x * x), y],
            [0.0, -1.0 / Z, y / Z, 1.0 + y * y, -x * y, -x],
        ]
    )


def camera_interaction_matrix(p, Z_O, Z_G) -> np.ndarray:
    """L (4x6) stacking the point interaction matrices of the object and gripper points, p = [p_O; p_G]."""
    p = np.asarray(p, dtype=float)
    return np.vstack([point_interaction_matrix(p[0], p[1], Z_O), point_interaction_matrix(p[2], p[3], Z_G)])


def camera_twist(p, p_d, Z_O, Z_G, c_v_G, k_C) -> np.ndarray:
    """Eq. (6), CORRECTED (DESIGN.md §2): ``[v_C; omega_C] = L^+ (k_C (p_d - p) + [0; L_v(p_G) c_v_G])``.

    p = [p_O; p_G] (normalized coordinates), L = [L_p(p_O, Z_O); L_p(p_G, Z_G)], L_v = the first three
    (linear) columns of L_p(p_G, Z_G), c_v_G = ^C R_G v_G the gripper linear velocity in F_C.
    Why: ``p_G_dot = L_p(p_G)[v_C - c_v_G; omega_C]``, so ``p_dot = L [v_C; omega_C] - [0; L_v c_v_G]``; with
    L of full row rank (4) this law gives ``p_dot = k_C (p_d - p)`` whatever the gripper does. The printed
    law instead adds ``[c_v_G; 0]`` to the camera twist, which drags the object point off its target.
    """
    p = np.asarray(p, dtype=float)
    return camera_twist_from(camera_interaction_matrix(p, Z_O, Z_G), p, p_d, c_v_G, k_C)


def camera_twist_from(L, p, p_d, c_v_G, k_C) -> np.ndarray:
    """:func:`camera_twist` with the stacked interaction matrix L already computed (a caller that
    also needs L, e.g. for :func:`camera_rest_twist`, builds it once per step)."""
    feed_forward = np.concatenate([np.zeros(2), L[2:, :3] @ np.asarray(c_v_G, dtype=float)])
    return np.linalg.pinv(L) @ (k_C * (np.asarray(p_d, dtype=float) - np.asarray(p, dtype=float)) + feed_forward)


def camera_rest_twist(L, J_C, q_C, q_rest, k_rest) -> np.ndarray:
    """Secondary task of the camera arm in the 2-D null space of the image task (our extension).

    Four image features leave two camera DOFs free; the min-norm law (6) lets the arm drift along them
    into singularities. This adds ``(I - L^+ L) J_C (-k_rest (q_C - q_rest))``: the twist that pulls the
    joints back to a rest configuration, projected so that ``L`` times it is zero — p_dot is unchanged.
    """
    projector = np.eye(6) - np.linalg.pinv(L) @ L
    return projector @ (np.asarray(J_C, dtype=float) @ (-k_rest * (np.asarray(q_C) - np.asarray(q_rest))))


# ------------------------------------------------------------------------- joint space and cues, (10)


def damped_inverse(J, damping: float = MU_MAX, eps: float = SINGULAR_EPS) -> np.ndarray:
    """Singularity-robust inverse ``J^T (J J^T + mu^2 I)^-1`` with variable damping on sigma_min.

    ``mu^2 = 0`` if sigma_min >= eps, else ``damping^2 (1 - (sigma_min / eps)^2)`` (damped least squares of
    Nakamura & Hanafusa 1986 with the smallest-singular-value rule of Chiaverini 1997). So it is exactly
    J^-1 away from singularities and continuous at sigma_min = eps; with damping = eps (the defaults) its
    2-norm never exceeds 1/eps. Computed via the SVD J = U S V^T as ``V diag(sigma / (sigma^2 + mu^2)) U^T``.
    """
    U, sigma, Vt = np.linalg.svd(np.asarray(J, dtype=float))
    sigma_min = sigma[-1]
    mu2 = 0.0 if sigma_min >= eps else damping**2 * (1.0 - (sigma_min / eps) ** 2)
    return (Vt.T * (sigma / (sigma**2 + mu2))) @ U.T


def joint_velocities(J_G, twist, damping: float = MU_MAX, eps: float = SINGULAR_EPS) -> np.ndarray:
    """``q_dot = J_G^-1 [v_G; omega_G]``, damped near singularities (:func:`damped_inverse`)."""
    return damped_inverse(J_G, damping, eps) @ np.asarray(twist, dtype=float)


def joint_limit_cost(q, q_min, q_max, q_th, k_H) -> float:
    """Sect. IV: ``H = k_H sum_i h_i``, h_i quadratic outside [q_min + q_th, q_max - q_th], 0 inside.
    (Assumes q_max - q_min > 2 q_th, so that at most one side is active per joint.)"""
    above, below = _limit_excess(q, q_min, q_max, q_th)
    return float(k_H * np.sum(above**2 + below**2))


def joint_limit_gradient(q, q_min, q_max, q_th, k_H) -> np.ndarray:
    """dH/dq of :func:`joint_limit_cost`: ``2 k_H (excess above - excess below)`` per joint."""
    above, below = _limit_excess(q, q_min, q_max, q_th)
    return 2.0 * k_H * (above - below)


def _limit_excess(q, q_min, q_max, q_th) -> tuple[np.ndarray, np.ndarray]:
    q = np.asarray(q, dtype=float)
    return np.maximum(q - (np.asarray(q_max) - q_th), 0.0), np.maximum(np.asarray(q_min) + q_th - q, 0.0)


def force_cues(grad_H, J_G, N, damping: float = MU_MAX, eps: float = SINGULAR_EPS) -> np.ndarray:
    """Eq. (10): ``f_i = -(dH/dq)^T J_G^-1 n_i`` for all i at once, ``f = -(J_G^-1 N)^T dH/dq``.

    Same damped inverse as :func:`joint_velocities`, so the cues describe the motion the robot will
    execute: its null-space part ``q_dot = J_G^-1 N lambda`` changes H at rate ``H_dot = -f^T lambda``, and
    commanding lambda_i with the sign of f_i decreases H.
    """
    joint_motions = damped_inverse(J_G, damping, eps) @ np.asarray(N, dtype=float)  # column i: J_G^-1 n_i
    return -joint_motions.T @ np.asarray(grad_H, dtype=float)


def uniform_speed_scale(q_dot, q_dot_max) -> float:
    """Largest factor in (0, 1] that brings every |q_dot_i| within q_dot_max_i.

    Scaling all joints by one factor keeps the direction of the commanded twist (so the
    primary task and the null-space motion stay decoupled), only slower.
    """
    ratio = np.abs(np.asarray(q_dot, dtype=float)) / np.asarray(q_dot_max, dtype=float)
    worst = float(np.max(ratio))
    return 1.0 if worst <= 1.0 else 1.0 / worst
