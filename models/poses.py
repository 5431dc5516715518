"""Rigid poses, once: quaternions, rotation matrices, homogeneous transforms, point transforms and pose
errors (numpy only), used across the project.

Conventions: a pose is a 4x4 homogeneous matrix ``T = [[R, p], [0, 1]]`` mapping coordinates in the child
frame to the parent frame. Quaternions are unit, **scalar first** ``(w, x, y, z)``, with one canonical sign:
the first of w, x, y, z whose magnitude exceeds ``SIGN_TOLERANCE`` is made positive (so ``w > 0`` unless the
rotation is within ``2 SIGN_TOLERANCE`` rad of a half turn), so that one rotation has one quaternion on
every machine: near a half turn, w is rounding noise whose sign depends on the CPU's and the BLAS
kernel's rounding, and a rule on the sign of w alone would flip the whole quaternion there. A pose vector is 7 numbers ``(px, py, pz, w, x, y, z)``.
"""

from __future__ import annotations

import math

import numpy as np


def norm(v) -> float:
    """Euclidean norm of a real vector: exactly ``np.linalg.norm(v)`` (which is ``sqrt(v.dot(v))``),
    without its generic overhead (a few microseconds, paid several times per control step)."""
    v = np.asarray(v, dtype=float)
    return math.sqrt(v @ v)


# A unit quaternion's component at or below this magnitude cannot decide its sign: it is rounding noise
# (1e-16 for a matrix rounded once, ~1e-12 after seconds of a closed loop on another CPU) far below it,
# and no shipped pose is designed to sit at it.
SIGN_TOLERANCE = 1e-9


def _canonical(q) -> list[float]:
    """The unit quaternion of the 4 floats ``q`` (w, x, y, z) with the canonical sign, as a list: exactly
    ``q / norm(q)``, then ``-q`` if the first component of magnitude above ``SIGN_TOLERANCE`` is negative.
    The norm is numpy's (``norm``: a dot product, whose rounding is BLAS's: ``ndarray.dot`` of a contiguous
    vector calls the same ddot as ``@``, with less overhead); the divisions and negations are IEEE
    operations on Python floats, the same as numpy's element-wise ones."""
    a = np.array(q, dtype=float)
    n = math.sqrt(a.dot(a))
    w, x, y, z = q
    w, x, y, z = w / n, x / n, y / n, z / n
    t = SIGN_TOLERANCE
    leading = w if abs(w) > t else x if abs(x) > t else y if abs(y) > t else z if abs(z) > t else 0.0
    return [-w, -x, -y, -z] if leading < 0.0 else [w, x, y, z]   # |q| = 1: one is >= 0.5


def quat_from_matrix(R) -> np.ndarray:
    """Unit quaternion (w, x, y, z), canonical sign, of the rotation matrix R (Shepperd's method: the largest of
    w, x, y, z is computed from the diagonal, the others from off-diagonal sums, so it is accurate for
    every rotation, including angles near pi). Scalar arithmetic on Python floats (the same IEEE
    operations numpy would do, without its per-call overhead)."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"expected a 3x3 rotation, got shape {R.shape}")
    return np.array(_quat_from_rows(R.tolist()))


def _quat_from_rows(rows) -> list[float]:
    """:func:`quat_from_matrix` of the rotation whose rows start ``rows`` (3 rows of at least 3 floats:
    the rows of a 4x4 pose will do), as a list."""
    r0, r1, r2 = rows[0], rows[1], rows[2]
    m00, m01, m02 = r0[0], r0[1], r0[2]
    m10, m11, m12 = r1[0], r1[1], r1[2]
    m20, m21, m22 = r2[0], r2[1], r2[2]
    trace = m00 + m11 + m22
    k, largest = 0, trace            # the first largest of trace, m00, m11, m22 (as np.argmax; a NaN first wins)
    if m00 > largest:
        k, largest = 1, m00
    if m11 > largest:
        k, largest = 2, m11
    if m22 > largest:
        k = 3
    if k == 0:
        square = 1.0 + trace
    elif k == 1:
        square = 1.0 + m00 - m11 - m22
    elif k == 2:
        square = 1.0 + m11 - m00 - m22
    else:
        square = 1.0 + m22 - m00 - m11
    if not square > 0.0:
        raise ValueError(f"expected a rotation matrix, got {[list(r[:3]) for r in rows[:3]]!r}")
    r = math.sqrt(square) * 2.0  # r = 4 times the largest component
    if k == 0:
        q = [0.25 * r, (m21 - m12) / r, (m02 - m20) / r, (m10 - m01) / r]
    elif k == 1:
        q = [(m21 - m12) / r, 0.25 * r, (m01 + m10) / r, (m02 + m20) / r]
    elif k == 2:
        q = [(m02 - m20) / r, (m01 + m10) / r, 0.25 * r, (m12 + m21) / r]
    else:
        q = [(m10 - m01) / r, (m02 + m20) / r, (m12 + m21) / r, 0.25 * r]
    return _canonical(q)


def is_orientation(q) -> bool:
    """A 4-vector that names an orientation: finite and nonzero (what matrix_from_quat accepts).

    Not so before a master has propagated its first values: FMI lets it set 0 anywhere in initialization."""
    q = np.asarray(q, dtype=float)
    return q.shape == (4,) and bool(np.all(np.isfinite(q))) and norm(q) > 0.0


def matrix_from_quat(q) -> np.ndarray:
    """Rotation matrix of the quaternion (w, x, y, z); q is normalized first (any nonzero scale)."""
    q = np.asarray(q, dtype=float)
    n = norm(q) if q.shape == (4,) else 0.0
    if not n > 0.0:
        raise ValueError(f"expected a nonzero 4-vector (w, x, y, z), got {q!r}")
    w, x, y, z = [c / n for c in q.tolist()]
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose_vector(T) -> np.ndarray:
    """7-vector (px, py, pz, w, x, y, z) of the 4x4 pose T."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"expected a 4x4 pose, got shape {T.shape}")
    return np.array(pose_values(T.tolist()))


def pose_values(rows) -> list[float]:
    """:func:`pose_vector` of the pose whose rows start ``rows`` (3 rows of 4 floats, e.g. ``T.tolist()``),
    as a list of 7 floats: for a caller that has the rows already (no array is made)."""
    return [rows[0][3], rows[1][3], rows[2][3], *_quat_from_rows(rows)]


def transform_from_pose(p, quat) -> np.ndarray:
    """4x4 pose from a position p (3) and a quaternion (w, x, y, z) (normalized here)."""
    T = np.eye(4)
    T[:3, :3] = matrix_from_quat(quat)
    T[:3, 3] = np.asarray(p, dtype=float)
    return T


def homogeneous(R=None, p=(0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 pose from a rotation R (default identity) and a position p."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = p
    return T


def inverse(T) -> np.ndarray:
    """Inverse of a rigid pose: ``[[R^T, -R^T p], [0, 1]]`` (exact transpose, no general inversion)."""
    T = np.asarray(T, dtype=float)
    R, p = T[:3, :3], T[:3, 3]
    Ti = np.eye(4)
    Ti[:3, :3] = R.T
    Ti[:3, 3] = -R.T @ p
    return Ti


def transform_points(T_a_b, points_b) -> np.ndarray:
    """(N, 3) points from frame b to frame a: ``p_a = R p_b + t`` for each row of ``points_b``."""
    T_a_b = np.asarray(T_a_b, dtype=float)
    P = np.atleast_2d(np.asarray(points_b, dtype=float))
    return P @ T_a_b[:3, :3].T + T_a_b[:3, 3]


def rotation_angle(R1, R2) -> float:
    """Geodesic distance on SO(3): the angle in [0, pi] of ``R1^T R2``.

    Computed as ``atan2(|vee(R - R^T)| / 2, (trace R - 1) / 2)``, which keeps full relative accuracy for
    small angles (``arccos`` of the trace loses half the digits there). ``math.atan2`` (the C library's),
    not ``np.arctan2``, whose SIMD kernels may round differently.
    """
    R = np.asarray(R1, dtype=float).T @ np.asarray(R2, dtype=float)
    s = 0.5 * np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    c = 0.5 * (np.trace(R) - 1.0)
    return math.atan2(s, c)


def pose_error(T_est, T_true) -> tuple[float, float]:
    """(translation error [m], rotation error [rad]) of a pose ``T_est`` against ``T_true``."""
    T_est, T_true = np.asarray(T_est), np.asarray(T_true)
    return float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3])), rotation_angle(T_est[:3, :3], T_true[:3, :3])
