"""The generated Viper S850 URDF against the DH table it is written from (docs/design.md §4)."""

import numpy as np
import pytest

from telecosim.models import viper850 as vp
from telecosim.models.kinematics import ArmKinematics


@pytest.fixture(scope="module")
def kin():
    return ArmKinematics(vp.URDF_PATH, vp.TOOL_FRAMES + vp.LINK_NAMES[1:])


def pose(kin, q, frame):
    R, p = kin.placement(q, frame)
    return vp.homogeneous(R, p)


def test_urdf_fk_equals_dh_product_at_random_q(kin):
    rng = np.random.default_rng(850)
    lower, upper = np.deg2rad(vp.JOINT_LIMITS_DEG)
    for q in rng.uniform(lower, upper, size=(50, 6)):
        F = vp.dh_frames(q)
        expected = {f"link{i}": F[i] @ vp.link_frame_in_dh(i) for i in range(1, 7)}
        expected["flange"] = vp.dh_forward(q, vp.FLANGE_OFFSET)
        expected["tool_changer"] = vp.dh_forward(q, vp.END_EFFECTOR_OFFSET)
        expected["gripper_tcp"] = vp.dh_forward(q, vp.END_EFFECTOR_OFFSET + vp.GRIPPER_TCP_OFFSET)
        expected["camera_optical"] = vp.dh_forward(q, vp.END_EFFECTOR_OFFSET) @ vp.CAMERA_IN_TOOL_CHANGER
        for frame, T in expected.items():
            np.testing.assert_allclose(pose(kin, q, frame), T, rtol=0, atol=1e-9, err_msg=frame)


def test_link6_is_dh_frame_6_and_joint_axes_are_dh_z_axes(kin):
    rng = np.random.default_rng(6)
    q = rng.uniform(-1.0, 1.0, 6)
    F = vp.dh_frames(q)
    np.testing.assert_allclose(pose(kin, q, "link6"), F[6], atol=1e-12)
    for i in range(1, 7):  # link i turns about z_{i-1}: its z axis and origin lie on that axis
        T = pose(kin, q, f"link{i}")
        np.testing.assert_allclose(T[:3, 2], F[i - 1][:3, 2], atol=1e-12)
        np.testing.assert_allclose(np.cross(T[:3, 3] - F[i - 1][:3, 3], F[i - 1][:3, 2]), 0.0, atol=1e-12)


def test_end_effector_at_zero_is_visp_value(kin):
    T = vp.dh_forward(np.zeros(6), vp.END_EFFECTOR_OFFSET)
    np.testing.assert_allclose(T[:3, 3], [0.35, 0.0, 0.9216], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-12)  # arm straight up, z6 = z0
    np.testing.assert_allclose(pose(kin, np.zeros(6), "tool_changer"), T, atol=1e-12)


def test_tool_frame_conventions(kin):
    q = np.deg2rad([20.0, -70.0, 150.0, 10.0, 40.0, 30.0])
    changer = pose(kin, q, "tool_changer")
    tcp, cam = pose(kin, q, "gripper_tcp"), pose(kin, q, "camera_optical")
    np.testing.assert_allclose(tcp[:3, :3], changer[:3, :3], atol=1e-12)  # Z_G = z6 = approach
    np.testing.assert_allclose(tcp[:3, 3], changer[:3, 3] + vp.GRIPPER_TCP_OFFSET * changer[:3, 2], atol=1e-12)
    np.testing.assert_allclose(cam[:3, 3], changer[:3, 3], atol=1e-12)
    x6, y6, z6 = changer[:3, :3].T
    np.testing.assert_allclose(cam[:3, :3], np.column_stack([-y6, x6, z6]), atol=1e-12)  # X_C, Y_C, Z_C optical


def test_limits_and_masses_as_parsed_by_pinocchio(kin):
    m = kin.model
    np.testing.assert_allclose(m.lowerPositionLimit, np.deg2rad(vp.JOINT_LIMITS_DEG[0]), atol=1e-15)
    np.testing.assert_allclose(m.upperPositionLimit, np.deg2rad(vp.JOINT_LIMITS_DEG[1]), atol=1e-15)
    np.testing.assert_allclose(m.velocityLimit, np.deg2rad(vp.SPEED_LIMITS_DEG_S), atol=1e-15)
    np.testing.assert_allclose(m.effortLimit, vp.EFFORT_LIMITS_NM)
    # Pinocchio lumps the four negligible tool-frame links into link6.
    np.testing.assert_allclose([m.inertias[j].mass for j in range(1, 7)], vp.LINK_MASSES, atol=5e-3)
    assert np.all(vp.SPEED_LIMITS_DEG_S == [250, 250, 250, 375, 375, 600])


def test_committed_urdf_is_the_generator_output(tmp_path):
    assert vp.URDF_PATH.read_text(encoding="utf-8") == vp.urdf_string()
    assert vp.write_urdf(tmp_path / "v.urdf").read_text(encoding="utf-8") == vp.urdf_string()
