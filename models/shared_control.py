"""The shared-control equations of Abi-Farraj, Pedemonte & Robuffo Giordano (IROS 2016), Sect. III-IV.

Plain functions, numpy arrays in and out; equation numbers are the paper's.

Conventions (docs/design.md §2). F_G gripper (Z_G approach axis), F_C camera (Z_C optical axis), F_O object.
Twists are [v; omega] (linear first), each expressed in its own frame. Image points are normalized
coordinates p = (X/Z, Y/Z) (``telecosim.models.camera.project_point``). P = ^G P_O, d = |P|, s = P / d,
P_s = I - s s^T. The object is static and the gripper moves, so ``P_dot = -v_G - omega_G x P``.

Sign of lambda_1: with this kinematics moving along n1 = [s; 0] (kept exactly as the paper) gives
``d_dot = -lambda_1``: lambda_1 > 0 APPROACHES the object. The paper writes d_dot = +lambda_1.
"""

from __future__ import annotations

import math

import numpy as np

from telecosim.models.poses import norm

# Speed (results unchanged bit for bit): these functions run every 2 ms in three units, on 3- to 6-element
# arrays, where numpy's per-call overhead dominates. So small matrices are assembled from Python floats,
# element by element with the same operations as the textbook form (each IEEE operation rounds the same
# way in Python and numpy), while every product-sum stays a numpy matmul on operands of the same layout
# (OpenBLAS's kernels fuse multiply-adds: plain-float sums would round differently).
# tests/models/test_models_shared_control.py checks each assembly against its textbook numpy form.

E_X = np.array([1.0, 0.0, 0.0])
E_Y = np.array([0.0, 1.0, 0.0])

# Variable damping of the joint-space inverse (see damped_inverse): none while the smallest singular value
# of J_G exceeds SINGULAR_EPS; MU_MAX = SINGULAR_EPS keeps the damped gain bounded by 1/SINGULAR_EPS.
SINGULAR_EPS = 0.02
MU_MAX = 0.02
PINV_RCOND = 1e-15  # numpy's default for pinv

_I6 = np.eye(6)
_I6.flags.writeable = False


def _svd_lapack():
    """np.linalg.svd's own LAPACK gufuncs (full, reduced), called without its ~3.5 us of argument handling
    (same routine, same results); None on a numpy whose private layout differs (then np.linalg.svd)."""
    try:
        from numpy.linalg import _umath_linalg
        return _umath_linalg.svd_f, _umath_linalg.svd_s
    except (ImportError, AttributeError):
        return None


_SVD_GUFUNCS = _svd_lapack()


def svd(A, full_matrices: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.linalg.svd(A, full_matrices)`` of a real (float64) matrix: U, sigma, V^T."""
    A = np.asarray(A, dtype=float)
    if _SVD_GUFUNCS is None or A.ndim != 2:
        return tuple(np.linalg.svd(A, full_matrices=full_matrices))
    U, sigma, Vt = _SVD_GUFUNCS[0 if full_matrices else 1](A, signature="d->ddd")
    if not sigma[0] == sigma[0]:   # NaN: LAPACK failed (np.linalg.svd raises then too)
        raise np.linalg.LinAlgError("SVD did not converge")
    return U, sigma, Vt


def skew(v) -> np.ndarray:
    """[v]x, so that ``skew(a) @ b == cross(a, b)``."""
    return np.array(_skew_rows(*v))


def _skew_rows(x, y, z) -> list[list[float]]:
    return [[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]


def _projector_rows(s0, s1, s2) -> list[list[float]]:
    """P_s = I - s s^T, element by element as ``np.eye(3) - np.outer(s, s)``."""
    return [[1.0 - s0 * s0, 0.0 - s0 * s1, 0.0 - s0 * s2],
            [0.0 - s1 * s0, 1.0 - s1 * s1, 0.0 - s1 * s2],
            [0.0 - s2 * s0, 0.0 - s2 * s1, 1.0 - s2 * s2]]


def _floats(v) -> list[float]:
    return np.asarray(v, dtype=float).tolist()


# ------------------------------------------------------------------------------------ gripper, (1)-(5)


def relative_pose(cR_G, cP_G, cR_O, cP_O) -> tuple[np.ndarray, np.ndarray]:
    """Object pose in the gripper frame from both poses in the camera frame (Sect. II):
    ``gR_O = cR_G^T cR_O``, ``gP_O = cR_G^T (cP_O - cP_G)``."""
    cR_G = np.asarray(cR_G)
    return cR_G.T @ cR_O, relative_position(cR_G, cP_G, cP_O)


def relative_position(cR_G, cP_G, cP_O) -> np.ndarray:
    """The position part of :func:`relative_pose`, ``gP_O = cR_G^T (cP_O - cP_G)`` (all eq. (2) needs)."""
    return np.asarray(cR_G).T @ (np.asarray(cP_O) - cP_G)


def direction_and_distance(P) -> tuple[np.ndarray, float]:
    """Eq. (2): s = P / |P| and d = |P|, with P = ^G P_O."""
    P = np.asarray(P, dtype=float)
    d = norm(P)
    return P / d, d


def interaction_matrix_s(s, d) -> np.ndarray:
    """Eq. (3): ``L_s = [-P_s / d, [s]x]`` (3x6, rank 2), ``s_dot = L_s [v_G; omega_G]``."""
    return np.array(_interaction_s_flat(*_direction_rows(s), d)).reshape(3, 6)


def _direction_rows(s) -> tuple[list[float], list[list[float]], list[list[float]]]:
    """s as floats, P_s and [s]x as rows of floats: what (3) and (5) are built from."""
    s = _floats(s)
    return s, _projector_rows(*s), _skew_rows(*s)


def _interaction_s_flat(s, P_s, S, d) -> list[float]:
    """The 18 elements of L_s (3), row by row."""
    flat = []
    for P_row, S_row in zip(P_s, S):
        flat += [-P_row[0] / d, -P_row[1] / d, -P_row[2] / d, *S_row]
    return flat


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
    return np.array(_null_space_flat(*_direction_rows(s), d)).reshape(6, 4)


def _null_space_flat(s, P_s, S, d) -> list[float]:
    """The 24 elements of N (5), row by row."""
    zero = [0.0, 0.0, 0.0]
    # M @ e_j is column j of M (``+ 0.0``: that product returns +0.0 where the column holds -0.0)
    n1 = s + zero
    n2 = zero + s
    n3 = [-S[i][1] + 0.0 for i in range(3)] + [(-P_s[i][1] + 0.0) / d for i in range(3)]
    n4 = [S[i][0] + 0.0 for i in range(3)] + [(P_s[i][0] + 0.0) / d for i in range(3)]
    flat = []
    for i in range(6):
        flat += [n1[i], n2[i], n3[i], n4[i]]
    return flat


def direction_error(s, s_d) -> float:
    """The primary task's error: the angle [rad] between s and s_d, ``arccos(s . s_d)`` (the dot clipped to
    [-1, 1] against rounding)."""
    return float(np.arccos(min(max(s @ s_d, -1.0), 1.0)))


def gripper_twist(s, d, s_d, k_G, lam) -> np.ndarray:
    """Eq. (4): ``[v_G; omega_G] = k_G L_s^+ s_d + N lambda``.

    (1)'s ``-L_s^+ s`` term vanishes since ``L_s^T s = 0``. Then ``s_dot = k_G P_s s_d`` (s -> s_d from any
    s != -s_d, d unchanged) and lambda drives the null-space motions of :func:`null_space_basis`, with
    ``d_dot = -lambda_1``.
    """
    return gripper_twist_from(gripper_primary_twist(s, d, s_d, k_G), null_space_basis(s, d), lam)


def gripper_twist_from(primary, N, lam) -> np.ndarray:
    """:func:`gripper_twist` from its two parts, ``k_G L_s^+ s_d`` (:func:`gripper_primary_twist`) and
    N (:func:`null_space_basis`), which depend on the measured poses only: ``primary + N lambda``."""
    return primary + N @ np.asarray(lam, dtype=float)


def gripper_primary_twist(s, d, s_d, k_G) -> np.ndarray:
    """The primary task's part of (4), ``k_G L_s^+ s_d``: a function of s and d alone (the measured poses),
    so a controller may keep it while they do not change, and add ``N lambda`` every step.

    Computed as ``(k_G * (d^2 / (1 + d^2) * L_s^T)) @ s_d``, its matrix built element by element from
    floats in the layout that form has (the transpose of a row-major L_s): the same product, bit for bit."""
    rows = _direction_rows(s)
    gain = d * d / (1.0 + d * d)
    A = np.array([k_G * (gain * x) for x in _interaction_s_flat(*rows, d)]).reshape(3, 6).T
    return A @ np.asarray(s_d, dtype=float)


# ------------------------------------------------------------------------------------- camera, (6)


def point_interaction_matrix(x, y, Z) -> np.ndarray:
    """L_p (2x6) of a normalized point (x, y) at depth Z, static point, camera twist [v_C; omega_C]
    (Chaumette & Hutchinson 2006): ``p_dot = L_p [v_C; omega_C]``."""
    return np.array(_point_interaction_rows(x, y, Z))


def _point_interaction_rows(x, y, Z) -> list[list[float]]:
    return [
        [-1.0 / Z, 0.0, x / Z, x * y, -(1.0 + x * x), y],
        [0.0, -1.0 / Z, y / Z, 1.0 + y * y, -x * y, -x],
    ]


def camera_interaction_matrix(p, Z_O, Z_G) -> np.ndarray:
    """L (4x6) stacking the point interaction matrices of the object and gripper points, p = [p_O; p_G]."""
    x_O, y_O, x_G, y_G = _floats(p)
    return np.array(_point_interaction_rows(x_O, y_O, Z_O) + _point_interaction_rows(x_G, y_G, Z_G))


def camera_twist(p, p_d, Z_O, Z_G, c_v_G, k_C) -> np.ndarray:
    """Eq. (6), CORRECTED (docs/design.md §2): ``[v_C; omega_C] = L^+ (k_C (p_d - p) + [0; L_v(p_G) c_v_G])``.

    p = [p_O; p_G] (normalized coordinates), L = [L_p(p_O, Z_O); L_p(p_G, Z_G)], L_v = the first three
    (linear) columns of L_p(p_G, Z_G), c_v_G = ^C R_G v_G the gripper linear velocity in F_C.
    Why: ``p_G_dot = L_p(p_G)[v_C - c_v_G; omega_C]``, so ``p_dot = L [v_C; omega_C] - [0; L_v c_v_G]``; with
    L of full row rank (4) this law gives ``p_dot = k_C (p_d - p)`` whatever the gripper does. The printed
    law instead adds ``[c_v_G; 0]`` to the camera twist, which drags the object point off its target.
    """
    p = np.asarray(p, dtype=float)
    return camera_twist_from(camera_interaction_matrix(p, Z_O, Z_G), p, p_d, c_v_G, k_C)


def camera_twist_from(L, p, p_d, c_v_G, k_C, L_pinv=None) -> np.ndarray:
    """:func:`camera_twist` with the stacked interaction matrix L (and optionally ``L_pinv`` =
    :func:`pseudo_inverse` (L)) already computed: a caller that also needs them, e.g. for
    :func:`camera_rest_twist`, builds them once per step."""
    if L_pinv is None:
        L_pinv = pseudo_inverse(L)
    feed_forward = [0.0, 0.0, *(L[2:, :3] @ np.asarray(c_v_G, dtype=float)).tolist()]
    error = [k_C * (a - b) for a, b in zip(_floats(p_d), _floats(p))]
    return L_pinv @ np.array([e + f for e, f in zip(error, feed_forward)])


def camera_twist_printed_from(L, p, p_d, c_v_G, k_C, L_pinv=None) -> np.ndarray:
    """Eq. (6) AS PRINTED, the counterfactual of :func:`camera_twist_from`:
    ``[v_C; omega_C] = L^+ k_C (p_d - p) + [c_v_G; 0]``.

    Translating the camera with the gripper keeps p_G still but drags the object point by
    ``L_v(p_O) c_v_G``, so p does not stay at p_d while the gripper moves (docs/design.md §2.6). Kept so
    that the CameraController can run it (``compensate_gripper = false``) and the claim tests can show
    that the image-error claim fails with it.
    """
    if L_pinv is None:
        L_pinv = pseudo_inverse(L)
    error = np.array([k_C * (a - b) for a, b in zip(_floats(p_d), _floats(p))])
    return L_pinv @ error + np.concatenate([np.asarray(c_v_G, dtype=float), np.zeros(3)])


def camera_rest_twist(L, J_C, q_C, q_rest, k_rest, L_pinv=None, projector=None) -> np.ndarray:
    """Secondary task of the camera arm in the 2-D null space of the image task (our extension).

    Four image features leave two camera DOFs free; the min-norm law (6) lets the arm drift along them
    into singularities. This adds ``(I - L^+ L) J_C (-k_rest (q_C - q_rest))``: the twist that pulls the
    joints back to a rest configuration, projected so that ``L`` times it is zero — p_dot is unchanged.
    ``projector`` = :func:`image_null_projector` (L), if the caller keeps it (it depends on p alone).
    """
    if projector is None:
        projector = image_null_projector(L, L_pinv)
    return projector @ (np.asarray(J_C, dtype=float) @ (-k_rest * (np.asarray(q_C) - np.asarray(q_rest))))


def image_null_projector(L, L_pinv=None) -> np.ndarray:
    """``I - L^+ L``, the orthogonal projector onto ker L (6x6): the camera twists that leave p unchanged."""
    if L_pinv is None:
        L_pinv = pseudo_inverse(L)
    return _I6 - L_pinv @ L


def camera_quality_twist(L, J_C, grad_h_q_C, k_quality) -> np.ndarray:
    """The camera objective of the paper's footnote 4 (our implementation): the camera arm's secondary task
    descends a visual-quality index h(q_C) (``telecosim.models.visual_quality``, dimensionless: H / k_V) in the null space
    of the image task, by Liegeois' projected gradient in joint space,

        q_dot = -k_quality (I - A^+ A) dh/dq_C,     A = L J_C (image features per joint rate),

    returned as the camera twist ``J_C q_dot`` (so that it adds to the image-task twist as
    :func:`camera_rest_twist` does). ``I - A^+ A`` is the orthogonal projector onto ker A, so ``L`` times the
    twist is zero (p_dot unchanged) and ``h_dot = dh/dq . q_dot = -k_quality |(I - A^+ A) dh/dq|^2 <= 0``:
    descent, as far as the image task allows (exactly, where the camera arm's damped inverse is J_C^-1). It
    replaces :func:`camera_rest_twist` when the CameraController's ``null_objective`` = 1.
    """
    J_C = np.asarray(J_C, dtype=float)
    A = np.asarray(L, dtype=float) @ J_C
    grad = np.asarray(grad_h_q_C, dtype=float)
    q_dot = -k_quality * (grad - pseudo_inverse(A) @ (A @ grad))
    return J_C @ q_dot


def pseudo_inverse(A) -> np.ndarray:
    """Moore-Penrose pseudo-inverse of a real matrix, exactly ``np.linalg.pinv(A)`` (the same SVD, the same
    cutoff of singular values below 1e-15 sigma_max and the same products) without its generic overhead."""
    U, sigma, Vt = svd(A, full_matrices=False)
    sigma = sigma.tolist()
    cutoff = PINV_RCOND * max(sigma)
    sigma_inv = np.array([1.0 / s if s > cutoff else 0.0 for s in sigma])
    return Vt.T @ (sigma_inv[:, np.newaxis] * U.T)


# ------------------------------------------------------------------------- joint space and cues, (10)


def damped_inverse(J, damping: float = MU_MAX, eps: float = SINGULAR_EPS) -> np.ndarray:
    """Singularity-robust inverse ``J^T (J J^T + mu^2 I)^-1`` with variable damping on sigma_min.

    ``mu^2 = 0`` if sigma_min >= eps, else ``damping^2 (1 - (sigma_min / eps)^2)`` (damped least squares of
    Nakamura & Hanafusa 1986 with the smallest-singular-value rule of Chiaverini 1997). So it is exactly
    J^-1 away from singularities and continuous at sigma_min = eps; with damping = eps (the defaults) its
    2-norm never exceeds 1/eps. Computed via the SVD J = U S V^T as ``V diag(sigma / (sigma^2 + mu^2)) U^T``.
    """
    U, sigma, Vt = svd(J)
    sigma_min = sigma[-1]
    mu2 = 0.0 if sigma_min >= eps else float(damping**2 * (1.0 - (sigma_min / eps) ** 2))
    gains = np.array([s / (s * s + mu2) for s in sigma.tolist()])   # sigma / (sigma**2 + mu2), from floats
    return (Vt.T * gains) @ U.T


def joint_velocities(J_G, twist, damping: float = MU_MAX, eps: float = SINGULAR_EPS) -> np.ndarray:
    """``q_dot = J_G^-1 [v_G; omega_G]``, damped near singularities (:func:`damped_inverse`)."""
    return damped_inverse(J_G, damping, eps) @ np.asarray(twist, dtype=float)


def joint_limit_cost(q, q_min, q_max, q_th, k_H) -> float:
    """Sect. IV: ``H = k_H sum_i h_i``, h_i quadratic outside [q_min + q_th, q_max - q_th], 0 inside.
    (Assumes q_max - q_min > 2 q_th, so that at most one side is active per joint.)"""
    return joint_limit_cost_and_gradient(q, q_min, q_max, q_th, k_H)[0]


def joint_limit_gradient(q, q_min, q_max, q_th, k_H) -> np.ndarray:
    """dH/dq of :func:`joint_limit_cost`: ``2 k_H (excess above - excess below)`` per joint."""
    return joint_limit_cost_and_gradient(q, q_min, q_max, q_th, k_H)[1]


def joint_limit_cost_and_gradient(q, q_min, q_max, q_th, k_H) -> tuple[float, np.ndarray]:
    """H and dH/dq (:func:`joint_limit_cost`, :func:`joint_limit_gradient`) from one evaluation of the
    excesses over the thresholds."""
    q = np.asarray(q, dtype=float)
    if _inside_thresholds(q, q_min, q_max, q_th):   # every excess is +0.0: what the general form gives then
        return float(k_H * 0.0), np.full(q.shape, 2.0 * k_H * 0.0)
    above, below = _limit_excess(q, q_min, q_max, q_th)
    return float(k_H * (above**2 + below**2).sum()), 2.0 * k_H * (above - below)


def _inside_thresholds(q, q_min, q_max, q_th) -> bool:
    """Whether every joint is strictly inside [q_min + q_th, q_max - q_th], with the differences of
    :func:`_limit_excess` computed the same way on floats (both excesses then come out +0.0 exactly). Vectors
    of one length only (anything else: False, and the general form decides)."""
    q_min, q_max = np.asarray(q_min, dtype=float), np.asarray(q_max, dtype=float)
    if not q.ndim == q_min.ndim == q_max.ndim == 1 or not q.size == q_min.size == q_max.size:
        return False
    q_th = float(q_th)
    for value, low, high in zip(q.tolist(), q_min.tolist(), q_max.tolist()):
        if not (value - (high - q_th) < 0.0 and (low + q_th) - value < 0.0):
            return False
    return True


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
    q_dot, q_dot_max = np.asarray(q_dot, dtype=float), np.asarray(q_dot_max, dtype=float)
    worst = _worst_speed_ratio(q_dot, q_dot_max)
    if worst is None:                    # not two vectors of positive limits: numpy's broadcasting and IEEE
        worst = float((np.abs(q_dot) / q_dot_max).max())    # division by zero decide
    return 1.0 if worst <= 1.0 else 1.0 / worst


def _worst_speed_ratio(q_dot, q_dot_max) -> float | None:
    """``max(|q_dot| / q_dot_max)`` on floats, as numpy's maximum (a NaN wins); None unless both are vectors
    of one length with every limit > 0."""
    if not q_dot.ndim == q_dot_max.ndim == 1 or not 0 < q_dot.size == q_dot_max.size:
        return None
    worst = -math.inf
    for value, limit in zip(q_dot.tolist(), q_dot_max.tolist()):
        if not limit > 0.0:
            return None
        ratio = abs(value) / limit
        if not ratio <= worst:           # larger, or NaN
            worst = ratio
            if ratio != ratio:
                return ratio
    return worst
