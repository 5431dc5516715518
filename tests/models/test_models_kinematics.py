"""ArmKinematics: LOCAL Jacobian vs finite differences and vs DART's body Jacobian."""

import numpy as np
import pinocchio as pin
import pytest

from telecosim.models import viper850 as vp
from telecosim.models.kinematics import ArmKinematics


@pytest.fixture(scope="module")
def kin():
    return ArmKinematics()


def random_q(seed, n):
    lower, upper = np.deg2rad(vp.JOINT_LIMITS_DEG)
    return np.random.default_rng(seed).uniform(lower, upper, size=(n, 6))


@pytest.mark.parametrize("frame", ["gripper_tcp", "camera_optical"])
def test_jacobian_local_matches_finite_differences_of_placement(kin, frame):
    h = 1e-6
    for q in random_q(7, 10):
        R, _ = kin.placement(q, frame)
        J_fd = np.empty((6, 6))
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = h
            (R_p, p_p), (R_m, p_m) = kin.placement(q + dq, frame), kin.placement(q - dq, frame)
            J_fd[:3, j] = R.T @ (p_p - p_m) / (2 * h)  # v in the frame itself
            J_fd[3:, j] = pin.log3(R_m.T @ R_p) / (2 * h)  # omega in the frame itself
        np.testing.assert_allclose(kin.jacobian_local(q, frame), J_fd, atol=1e-7)


def test_cache_follows_q_even_when_mutated_in_place(kin):
    q = np.zeros(6)
    _, p0 = kin.placement(q, "gripper_tcp")
    q[1] = 0.3  # same array object, new value
    _, p1 = kin.placement(q, "gripper_tcp")
    np.testing.assert_allclose(p1, vp.dh_forward(q, vp.END_EFFECTOR_OFFSET + vp.GRIPPER_TCP_OFFSET)[:3, 3], atol=1e-12)
    assert np.linalg.norm(p1 - p0) > 0.1
    with pytest.raises(KeyError):
        kin.placement(q, "no_such_frame")


def test_pinocchio_local_jacobian_equals_dart_body_jacobian(kin):
    dart = pytest.importorskip("dartpy")
    loader = dart.utils.DartLoader()
    options = loader.getOptions()
    options.mDefaultRootJointType = dart.utils.DartLoader.RootJointType.FIXED
    loader.setOptions(options)
    skel = loader.parseSkeleton(dart.common.Uri(str(vp.URDF_PATH)))
    assert [skel.getDof(i).getName() for i in range(skel.getNumDofs())] == list(vp.JOINT_NAMES)
    # No link fell back to DART's default 1 kg inertia.
    assert skel.getMass() == pytest.approx(vp.LINK_MASSES.sum(), abs=0.01)
    tcp = skel.getBodyNode("gripper_tcp")
    for q in random_q(20, 20):
        skel.setPositions(q)
        J_dart = tcp.getJacobian(tcp)  # body Jacobian in the body frame, rows [omega; v]
        J_pin = kin.jacobian_local(q, "gripper_tcp")
        np.testing.assert_allclose(J_pin, np.vstack([J_dart[3:], J_dart[:3]]), atol=1e-10)
        R, p = kin.placement(q, "gripper_tcp")
        T = tcp.getWorldTransform().matrix()
        np.testing.assert_allclose(T[:3, :3], R, atol=1e-12)
        np.testing.assert_allclose(T[:3, 3], p, atol=1e-12)


def test_jacobian_without_frame_placements_and_placements_after_a_jacobian(kin):
    """jacobian_local skips updateFramePlacements (getFrameJacobian places its frame itself): the same
    bits as with it. A placement asked for after a Jacobian at the same q places the frames then."""
    reference = ArmKinematics()
    for q in random_q(9, 20):
        J = kin.jacobian_local(q, "gripper_tcp")
        pin.computeJointJacobians(reference.model, reference.data, q)
        pin.updateFramePlacements(reference.model, reference.data)
        fid = reference.frame_id("gripper_tcp")
        assert J.tobytes() == pin.getFrameJacobian(reference.model, reference.data, fid, pin.LOCAL).tobytes()
        for frame in ("camera_optical", "gripper_tcp"):
            R, p = kin.placement(q, frame)
            oMf = reference.data.oMf[reference.frame_id(frame)]
            assert R.tobytes() == oMf.rotation.tobytes() and p.tobytes() == oMf.translation.tobytes()
