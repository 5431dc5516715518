"""telecosim.models.poses: the quaternion -> matrix conversion, against its textbook numpy form bit for bit."""
import numpy as np
import pytest

from telecosim.models import poses


def test_matrix_from_quat_is_a_rotation_and_equals_the_textbook_form_bit_for_bit():
    rng = np.random.default_rng(1)
    for q in list(rng.normal(size=(200, 4))) + [np.array([1.0, 0, 0, 0]), np.array([0.0, 0, 0, -3.0])]:
        R = poses.matrix_from_quat(q)
        w, x, y, z = q / np.linalg.norm(q)
        textbook = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ])
        assert R.tobytes() == textbook.tobytes()
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        assert np.allclose(poses.matrix_from_quat(poses.quat_from_matrix(R)), R, atol=1e-14)


@pytest.mark.parametrize("bad", [np.zeros(4), np.full(4, np.nan), np.ones(3), np.ones((2, 2))])
def test_matrix_from_quat_rejects_what_is_not_a_nonzero_4_vector(bad):
    with pytest.raises(ValueError, match="nonzero 4-vector"):
        poses.matrix_from_quat(bad)


def test_norm_is_numpy_norm():
    for v in np.random.default_rng(2).normal(size=(100, 3)):
        assert poses.norm(v) == float(np.linalg.norm(v))


def _textbook_quat(R):
    """Shepperd's method in numpy, element by element (the form quat_from_matrix had before it worked on
    Python floats): the largest of w, x, y, z from the diagonal, then q / |q| and the canonical sign."""
    R = np.asarray(R, dtype=float)
    trace = np.trace(R)
    k = int(np.argmax([trace, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        r = np.sqrt(1.0 + trace) * 2.0
        q = np.array([0.25 * r, (R[2, 1] - R[1, 2]) / r, (R[0, 2] - R[2, 0]) / r, (R[1, 0] - R[0, 1]) / r])
    elif k == 1:
        r = np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2.0
        q = np.array([(R[2, 1] - R[1, 2]) / r, 0.25 * r, (R[0, 1] + R[1, 0]) / r, (R[0, 2] + R[2, 0]) / r])
    elif k == 2:
        r = np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2.0
        q = np.array([(R[0, 2] - R[2, 0]) / r, (R[0, 1] + R[1, 0]) / r, 0.25 * r, (R[1, 2] + R[2, 1]) / r])
    else:
        r = np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2.0
        q = np.array([(R[1, 0] - R[0, 1]) / r, (R[0, 2] + R[2, 0]) / r, (R[1, 2] + R[2, 1]) / r, 0.25 * r])
    q = q / np.linalg.norm(q)
    leading = np.flatnonzero(np.abs(q) > poses.SIGN_TOLERANCE)
    return -q if q[leading[0]] < 0.0 else q


def _rotations(seed, n):
    """Random rotations (Rodrigues), and the exact and rounded rotations by pi about each axis."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
        angle = rng.uniform(-np.pi, np.pi)
        out.append(np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K)
    for axis in np.eye(3):
        out.append(2.0 * np.outer(axis, axis) - np.eye(3))           # w = 0 exactly
        out.append(-(2.0 * np.outer(axis, axis) - np.eye(3)) @ np.diag([-1.0, -1.0, -1.0]))
    out.append(np.diag([-1.0, -1.0, 1.0]) @ np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]))
    return out


def test_quat_from_matrix_and_pose_vector_equal_the_textbook_form_bit_for_bit():
    rng = np.random.default_rng(3)
    for R in _rotations(4, 400):
        expected = _textbook_quat(R)
        assert poses.quat_from_matrix(R).tobytes() == expected.tobytes(), R
        T = poses.homogeneous(R, rng.normal(size=3))
        assert poses.pose_vector(T).tobytes() == np.concatenate([T[:3, 3], expected]).tobytes()


def test_pose_vector_names_what_is_not_a_pose():
    with pytest.raises(ValueError, match="4x4 pose"):
        poses.pose_vector(np.eye(3))
    with pytest.raises(ValueError, match="rotation matrix"):
        poses.quat_from_matrix(np.full((3, 3), np.nan))


@pytest.mark.determinism
def test_a_half_turn_has_one_quaternion_whatever_the_rounding_of_w():
    """Near a half turn w is rounding noise: its sign comes from the CPU's and the BLAS kernel's rounding
    (the camera arm starts there: w = +-1e-16 on two kernels flipped every recorded component). The sign is
    decided by the first component above SIGN_TOLERANCE, so both roundings give one quaternion; a rule on
    the sign of w alone gives two (q and -q)."""
    rng = np.random.default_rng(5)
    for _ in range(100):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        for tiny in (1e-16, 1e-13, 1e-10):
            pair = [poses.quat_from_matrix(poses.matrix_from_quat([s * tiny, *axis])) for s in (1.0, -1.0)]
            np.testing.assert_allclose(pair[0], pair[1], atol=3e-10)
            assert pair[0][1] > 0.0 and abs(abs(pair[0][1:] @ axis) - 1.0) < 1e-12   # x decides here
    # above the tolerance, w decides as before
    q = poses.quat_from_matrix(poses.matrix_from_quat([-1e-6, 0.0, -1.0, 0.0]))
    assert q[0] > 0.0 and q[2] > 0.0
