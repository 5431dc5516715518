"""models.poses: the quaternion -> matrix conversion, against its textbook numpy form bit for bit."""
import numpy as np
import pytest

from models import poses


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
