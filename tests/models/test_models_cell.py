"""telecosim.models.poses helpers and the DART robot cell (telecosim.models.cell): start poses, stepping, clamping, consistency."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from telecosim.models import poses
from telecosim.models import viper850 as vp
from telecosim.models.cell import (CellConfig, CellSetupError, SlaveCellWorld, camera_start_pose, gripper_start_pose,
                                   initial_state, limit_rows, project)
from telecosim.models.kinematics import ArmKinematics

SIM_LIMITS = limit_rows(vp.SIMULATOR_LIMITS_DEG)


# ------------------------------------------------------------------------------------------------ poses


def random_rotations(seed, n):
    rng = np.random.default_rng(seed)
    return [pin.exp3(rng.normal(size=3) * rng.uniform(0, np.pi / np.sqrt(3))) for _ in range(n)]


def test_quaternion_round_trips_and_canonical_sign():
    for R in random_rotations(1, 200):
        q = poses.quat_from_matrix(R)
        assert q[0] >= 0.0 and np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
        np.testing.assert_allclose(poses.matrix_from_quat(q), R, atol=1e-14)
        np.testing.assert_allclose(poses.quat_from_matrix(poses.matrix_from_quat(q)), q, atol=1e-14)
        np.testing.assert_allclose(poses.matrix_from_quat(-3.7 * q), R, atol=1e-14)  # normalizes, sign-free
        # agrees with Pinocchio's quaternion (x, y, z, w storage) up to the sign
        ref = pin.Quaternion(R).coeffs()
        ref = np.array([ref[3], *ref[:3]])
        np.testing.assert_allclose(q, ref if ref[0] >= 0 else -ref, atol=1e-14)


def test_quaternion_special_rotations():
    np.testing.assert_allclose(poses.quat_from_matrix(np.eye(3)), [1, 0, 0, 0], atol=0)
    for axis in np.eye(3):
        # exact rotations by pi: w = 0, the first nonzero of the vector part is made positive
        R = 2.0 * np.outer(axis, axis) - np.eye(3)
        np.testing.assert_array_equal(poses.quat_from_matrix(R), np.concatenate([[0.0], axis]))
        # rounded ones (w ~ 1e-17 of either sign): w is below SIGN_TOLERANCE, so the axis' first
        # component decides, and pi and -pi (the same rotation) give the same quaternion
        for angle in (np.pi, -np.pi):
            q = poses.quat_from_matrix(pin.exp3(angle * axis))
            assert abs(q[0]) < 1e-15 and abs(q[1:] @ axis - 1.0) < 1e-15
            np.testing.assert_allclose(poses.matrix_from_quat(q), pin.exp3(angle * axis), atol=1e-15)
    R = vp.rot_z(np.pi / 2)
    np.testing.assert_allclose(poses.quat_from_matrix(R), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-15)
    with pytest.raises(ValueError):
        poses.matrix_from_quat([0, 0, 0, 0])


def test_pose_vector_transform_and_inverse():
    rng = np.random.default_rng(2)
    for R in random_rotations(3, 50):
        T = poses.homogeneous(R, rng.normal(size=3))
        v = poses.pose_vector(T)
        assert v.shape == (7,)
        np.testing.assert_allclose(poses.transform_from_pose(v[:3], v[3:]), T, atol=1e-14)
        np.testing.assert_allclose(poses.inverse(T) @ T, np.eye(4), atol=1e-14)
        np.testing.assert_allclose(poses.inverse(T), np.linalg.inv(T), atol=1e-12)


def test_rotation_angle_is_the_geodesic_angle():
    rng = np.random.default_rng(4)
    for R in random_rotations(5, 50):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        for angle in (0.0, 1e-9, 1e-4, 0.5, 2.0, np.pi - 1e-6):
            R2 = R @ pin.exp3(angle * axis)
            got = poses.rotation_angle(R, R2)
            assert got == pytest.approx(angle, rel=1e-6, abs=1e-15)
            assert poses.rotation_angle(R2, R) == pytest.approx(got, abs=1e-12)
    assert poses.rotation_angle(np.eye(3), pin.exp3(np.array([0.0, 0.0, np.pi]))) == pytest.approx(np.pi, abs=1e-12)


# ------------------------------------------------------------------------------------------ start poses


@pytest.fixture(scope="module")
def start():
    return initial_state(CellConfig())


@pytest.fixture(scope="module")
def world():
    return SlaveCellWorld(CellConfig())


@pytest.fixture
def cell(world):
    world.reset()
    yield world
    world.reset()


def test_gripper_start_pose_points_at_object(start):
    cfg = CellConfig()
    O = np.asarray(cfg.object_position)
    T = start.T_world_G
    P = T[:3, :3].T @ (O - T[:3, 3])  # ^G P_O
    d = np.linalg.norm(P)
    assert d == pytest.approx(cfg.gripper_start_distance, abs=1e-12) and 0.3 <= d <= 0.5
    assert start.distance == pytest.approx(d, abs=1e-12)
    np.testing.assert_allclose(P / d, [0, 0, 1], atol=1e-12)  # s = Z_G = s_d: Z_G through the object centre
    # above-behind at 45 deg: Z_G points down 45 deg along +x, the TCP is on the gripper-arm side
    np.testing.assert_allclose(T[:3, 2], [np.sqrt(0.5), 0, -np.sqrt(0.5)], atol=1e-12)
    assert T[2, 3] > O[2] and T[0, 3] < O[0]
    assert abs(T[2, 1]) < 1e-12  # Y_G horizontal
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-14)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0, abs=1e-14)


def test_camera_start_pose_looks_at_midpoint_with_horizontal_x(start):
    cfg = CellConfig()
    T = start.T_world_C
    aim = start.T_world_G[:3, 3] - cfg.camera_aim_back * start.T_world_G[:3, 2]   # toward the marker housing
    M = 0.5 * (aim + np.asarray(cfg.object_position))
    assert np.linalg.norm(M - T[:3, 3]) == pytest.approx(cfg.camera_distance, abs=1e-12)
    assert 0.7 <= cfg.camera_distance <= 1.5
    np.testing.assert_allclose(T[:3, 2], (M - T[:3, 3]) / cfg.camera_distance, atol=1e-12)
    assert abs(T[2, 0]) < 1e-12  # X_C horizontal (image upright)
    assert T[2, 1] < 0  # Y_C (image down) has a downward component
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0, abs=1e-14)
    uv_M, _ = project(cfg, T, M)
    np.testing.assert_allclose(uv_M, [cfg.camera.u0, cfg.camera.v0], atol=1e-9)


def test_start_configurations_are_inside_limits_and_reach_the_poses(start):
    cfg = CellConfig()
    for arm, q, frame, T_base, T_target in (
        ("gripper", start.q_G, "gripper_tcp", cfg.T_world_gripper_base(), start.T_world_G),
        ("camera", start.q_C, "camera_optical", cfg.T_world_camera_base(), start.T_world_C),
    ):
        q_min, q_max = cfg.joint_limits(arm)
        margin = np.rad2deg(min(np.min(q - q_min), np.min(q_max - q)))
        assert margin >= 15.0, arm
        R, p = ArmKinematics(cfg.urdf_path, (frame,)).placement(q, frame)
        T = T_base @ poses.homogeneous(R, p)
        assert np.linalg.norm(T[:3, 3] - T_target[:3, 3]) < 1e-9
        assert poses.rotation_angle(T[:3, :3], T_target[:3, :3]) < 1e-9
    # also >= 15 deg inside ViSP's narrower simulator limits (usable for the joint-limit experiments)
    narrow = initial_state(dataclasses.replace(cfg, gripper_joint_limits=SIM_LIMITS, camera_joint_limits=SIM_LIMITS))
    assert narrow.margin_G >= 15.0 and narrow.margin_C >= 15.0
    np.testing.assert_allclose(narrow.q_G, start.q_G, atol=0)
    # H = 0 at the start with the Fig. 6 threshold: nothing within q_th = 10 deg of a limit
    from telecosim.models.shared_control import joint_limit_cost

    q_min, q_max = cfg.joint_limits("gripper")
    assert joint_limit_cost(start.q_G, q_min, q_max, np.deg2rad(10.0), 1.0) == 0.0


def test_tcp_and_object_project_inside_the_image(start):
    cfg = CellConfig()
    cam = cfg.camera
    width, height = cam.width, cam.height
    assert (width, height, cam.px, cam.py, cam.u0, cam.v0) == (640, 480, 868, 869, 315, 254)
    for uv, point in ((start.pixel_G, start.T_world_G[:3, 3]), (start.pixel_O, cfg.object_position)):
        got, depth = project(cfg, start.T_world_C, point)
        np.testing.assert_allclose(got, uv, atol=1e-12)
        assert depth > 0.3
        assert min(uv[0], width - uv[0], uv[1], height - uv[1]) >= 40.0
    assert np.linalg.norm(start.pixel_G - start.pixel_O) > 150.0  # well apart in the image


@pytest.mark.determinism
def test_initial_state_is_deterministic_and_checked():
    cfg = CellConfig()
    a = initial_state.__wrapped__(cfg)
    b = initial_state.__wrapped__(cfg)
    assert np.array_equal(a.q_G, b.q_G) and np.array_equal(a.q_C, b.q_C)
    with pytest.raises(CellSetupError, match="IK did not converge"):
        initial_state(dataclasses.replace(cfg, object_position=(2.5, 0.0, 0.28)))  # out of reach
    with pytest.raises(CellSetupError, match="from a joint limit"):
        initial_state(dataclasses.replace(cfg, gripper_start_margin=90.0))
    with pytest.raises(CellSetupError, match="inside the 640x480 image"):
        initial_state(dataclasses.replace(cfg, image_margin_px=200.0))
    np.testing.assert_allclose(camera_start_pose(cfg), camera_start_pose(cfg, gripper_start_pose(cfg)))


# --------------------------------------------------------------------------------------------- DART world


def test_world_layout_and_dart_naming(cell, start):
    cfg = cell.config
    np.testing.assert_allclose(cell.world.getGravity(), [0, 0, -9.81])
    assert cell.world.getTimeStep() == cfg.physics_dt == 0.001
    names = {cell.world.getSkeleton(i).getName() for i in range(cell.world.getNumSkeletons())}
    assert names == {"gripper_arm", "camera_arm", "table", "object"}
    skel = cell.world.getSkeleton("gripper_arm")
    assert skel.getRootJoint().getType() == "WeldJoint"
    bodies = [skel.getBodyNode(i).getName() for i in range(skel.getNumBodyNodes())]
    assert {"gripper_tcp", "camera_optical", "tool_changer", "flange"} <= set(bodies)  # fixed links kept
    np.testing.assert_array_equal(cell.q_G, start.q_G)
    np.testing.assert_array_equal(cell.q_C, start.q_C)
    np.testing.assert_allclose(cell.T_world_gripper(), start.T_world_G, atol=1e-9)
    np.testing.assert_allclose(cell.T_world_camera(), start.T_world_C, atol=1e-9)
    np.testing.assert_allclose(cell.T_world_object(), cfg.T_world_object(), atol=0)
    table_top = cell.world.getSkeleton("table").getBodyNode(0).getWorldTransform().translation()[2] * 2
    assert table_top == pytest.approx(cfg.object_position[2] - cfg.object_size / 2)  # object rests on it


def test_constant_velocity_integrates_exactly(cell, start):
    qd_G = np.deg2rad([10.0, -8.0, 6.0, 20.0, -15.0, 30.0])
    qd_C = np.deg2rad([-5.0, 4.0, -7.0, 12.0, 9.0, -25.0])
    for k in range(1, 6):
        assert cell.step(qd_G, qd_C, 0.1) == 100
        np.testing.assert_allclose(cell.q_G, start.q_G + qd_G * 0.1 * k, rtol=0, atol=1e-9)
        np.testing.assert_allclose(cell.q_C, start.q_C + qd_C * 0.1 * k, rtol=0, atol=1e-9)
        np.testing.assert_allclose(cell.qd_G, qd_G, rtol=0, atol=1e-12)
        np.testing.assert_allclose(cell.qd_C, qd_C, rtol=0, atol=1e-12)
        assert cell.limit_active == (False, False) and cell.speed_clamped == (False, False)
    assert cell.time == pytest.approx(0.5, abs=1e-15)
    np.testing.assert_allclose(cell.T_world_object(), cell.config.T_world_object(), atol=0)  # static


def test_speed_limits_clamp_each_joint(cell, start):
    speed = np.deg2rad(vp.SPEED_LIMITS_DEG_S)
    cmd = np.array([3.0, -3.0, 0.5, 0.0, 2.0, -0.1]) * speed  # joints 0, 1, 4 over the limit
    cell.step(cmd, np.zeros(6), 0.02)
    expected = np.clip(cmd, -speed, speed)
    np.testing.assert_allclose(cell.qd_G, expected, atol=1e-12)
    np.testing.assert_allclose(cell.q_G, start.q_G + expected * 0.02, atol=1e-9)
    np.testing.assert_array_equal(cell.speed_joints_G, [True, True, False, False, True, False])
    assert cell.speed_clamped == (True, False) and cell.limit_active == (False, False)
    cell.step(np.zeros(6), np.zeros(6), 0.001)  # flags describe the last step() call only
    assert cell.speed_clamped == (False, False)


def test_joint_driven_past_its_limit_stops_on_it(cell, start):
    q_min, q_max = cell.joint_limits_G
    cmd = np.zeros(6)
    cmd[4] = np.deg2rad(300.0)  # joint 5: 44 deg -> 120 deg limit in ~0.25 s
    cmd[0] = np.deg2rad(-20.0)  # joint 1 keeps moving meanwhile
    peak = -np.inf
    for k in range(400):
        cell.step(cmd, np.zeros(6), 0.001)
        q = cell.q_G
        assert np.all(q <= q_max) and np.all(q >= q_min)
        peak = max(peak, q[4])
    assert cell.q_G[4] == pytest.approx(q_max[4], abs=1e-12)
    assert peak <= q_max[4]
    assert cell.qd_G[4] == pytest.approx(0.0, abs=1e-9)
    assert cell.q_G[0] == pytest.approx(start.q_G[0] + cmd[0] * 0.4, abs=1e-9)
    assert cell.limit_active == (True, False)
    np.testing.assert_array_equal(cell.limit_joints_G, [False, False, False, False, True, False])
    cell.step(-cmd, np.zeros(6), 0.01)  # commanding away from the limit is not clamped
    assert cell.limit_active == (False, False)
    assert cell.q_G[4] == pytest.approx(q_max[4] - cmd[4] * 0.01, abs=1e-9)


def test_narrow_limits_clamp_the_camera_arm_too():
    cfg = dataclasses.replace(CellConfig(), camera_joint_limits=SIM_LIMITS)
    cell = SlaveCellWorld(cfg)
    q_min, q_max = cell.joint_limits_C
    cmd = np.zeros(6)
    cmd[0] = -np.deg2rad(250.0)  # joint 1: ~1 deg -> -50 deg in ~0.2 s
    cell.step(np.zeros(6), cmd, 0.3)
    assert cell.q_C[0] == pytest.approx(q_min[0], abs=1e-12) and cell.q_C[0] >= q_min[0]
    assert cell.limit_active == (False, True)


def test_dart_poses_equal_base_times_pinocchio_after_motion(cell):
    cfg = cell.config
    kin = ArmKinematics(cfg.urdf_path, ("gripper_tcp", "camera_optical"))
    rng = np.random.default_rng(11)
    for _ in range(5):
        cell.step(rng.uniform(-0.8, 0.8, 6), rng.uniform(-0.8, 0.8, 6), 0.05)
        R, p = kin.placement(cell.q_G, "gripper_tcp")
        np.testing.assert_allclose(cell.T_world_gripper(), cfg.T_world_gripper_base() @ poses.homogeneous(R, p),
                                   rtol=0, atol=1e-9)
        R, p = kin.placement(cell.q_C, "camera_optical")
        np.testing.assert_allclose(cell.T_world_camera(), cfg.T_world_camera_base() @ poses.homogeneous(R, p),
                                   rtol=0, atol=1e-9)


def test_two_worlds_with_the_same_commands_are_identical(world):
    other = SlaveCellWorld(CellConfig())
    world.reset()
    rng = np.random.default_rng(5)
    for _ in range(20):
        qd_G, qd_C = rng.uniform(-5, 5, 6), rng.uniform(-5, 5, 6)  # includes speed/limit clamping
        world.step(qd_G, qd_C, 0.01)
        other.step(qd_G, qd_C, 0.01)
        for a, b in ((world.q_G, other.q_G), (world.q_C, other.q_C), (world.qd_G, other.qd_G),
                     (world.T_world_gripper(), other.T_world_gripper()),
                     (world.T_world_camera(), other.T_world_camera())):
            np.testing.assert_array_equal(a, b)
        assert world.limit_active == other.limit_active
    world.reset()


def test_reset_restores_the_start(cell, start):
    first = []
    for _ in range(2):
        cell.step(np.full(6, 6.0), np.full(6, -6.0), 0.2)  # over the speed limits
        first.append((cell.q_G, cell.q_C))
        assert cell.limit_active.gripper or cell.speed_clamped.gripper
        cell.reset()
        assert cell.time == 0.0 and cell.world.getTime() == 0.0
        np.testing.assert_array_equal(cell.q_G, start.q_G)
        np.testing.assert_array_equal(cell.q_C, start.q_C)
        np.testing.assert_array_equal(cell.qd_G, np.zeros(6))
        np.testing.assert_array_equal(cell.qd_C, np.zeros(6))
        assert cell.limit_active == (False, False) and cell.speed_clamped == (False, False)
        np.testing.assert_allclose(cell.T_world_gripper(), start.T_world_G, atol=1e-9)
    np.testing.assert_array_equal(first[0][0], first[1][0])  # the run after reset repeats exactly
    q = start.q_G.copy()
    q[0] += 0.1
    cell.reset(q_G=q)
    np.testing.assert_array_equal(cell.q_G, q)
    with pytest.raises(ValueError):
        cell.reset(q_G=np.full(6, 10.0))


def test_step_rejects_bad_input(cell):
    with pytest.raises(ValueError):
        cell.step(np.zeros(6), np.zeros(6), 0.0015)  # not a whole number of physics steps
    with pytest.raises(ValueError):
        cell.step(np.zeros(6), np.zeros(6), -0.001)
    with pytest.raises(ValueError):
        cell.step(np.full(6, np.nan), np.zeros(6), 0.001)
    with pytest.raises(ValueError):
        cell.step(np.zeros(5), np.zeros(6), 0.001)
    for bad in (np.nan, np.inf):                  # one joint of a float64 6-vector, past the first
        cmd = np.zeros(6)
        cmd[3] = bad
        with pytest.raises(ValueError, match="qd_C_cmd"):
            cell.step(np.zeros(6), cmd, 0.001)
    assert cell.step(np.zeros(6), np.zeros(6), 0.0) == 0
    assert cell.step(np.zeros(6), np.zeros(6), 0.002 + 1e-12) == 2


def test_start_tilt_turns_s_off_s_d_and_keeps_the_layout():
    """gripper_start_tilt (issue 12): the gripper starts that far off s_d, turned about X_G at the TCP;
    the TCP and the camera start do not move, and tilt 0 is the goal pose exactly."""
    base = CellConfig()
    cfg = dataclasses.replace(base, gripper_start_tilt=15.0)
    T0, T = gripper_start_pose(base), gripper_start_pose(cfg)
    O = np.asarray(cfg.object_position)
    P = T[:3, :3].T @ (O - T[:3, 3])
    s = P / np.linalg.norm(P)
    assert np.degrees(np.arccos(s[2])) == pytest.approx(15.0, abs=1e-9)
    assert abs(s[0]) < 1e-12                              # turned about X_G: s moves in the Y_G-Z_G plane
    np.testing.assert_allclose(T[:3, 3], T0[:3, 3], atol=1e-15)
    np.testing.assert_allclose(T[:3, 0], T0[:3, 0], atol=1e-15)
    np.testing.assert_allclose(camera_start_pose(cfg), camera_start_pose(base), atol=1e-15)
    state = initial_state(cfg)
    np.testing.assert_allclose(state.T_world_C, initial_state(base).T_world_C, atol=1e-12)
    assert state.margin_G >= cfg.gripper_start_margin


def test_skipping_the_position_clamp_far_from_the_limits_changes_no_bit():
    """SlaveCellWorld.step skips clamp_position and settle for an arm that free_of_limits finds far from
    its limits for the whole hold. Against a world that clamps and settles at every DART step (the
    behaviour before), driven at up to twice the speed bound into the (narrow) limits of both arms and
    back, holds of 1, 2 and 5 ms: the joint states, the poses and the flags agree bit for bit at every
    step, and both ways were taken."""
    cfg = dataclasses.replace(CellConfig(), gripper_joint_limits=SIM_LIMITS, camera_joint_limits=SIM_LIMITS)
    fast, always_clamped = SlaveCellWorld(cfg), SlaveCellWorld(cfg)
    for arm in (always_clamped._gripper, always_clamped._camera):
        arm.free_of_limits = lambda q, n, dt: False
    taken = []
    for arm in (fast._gripper, fast._camera):
        arm.free_of_limits = (lambda check: lambda q, n, dt: taken.append(check(q, n, dt)) or taken[-1])(
            arm.free_of_limits)
    rng = np.random.default_rng(8)
    speed = np.deg2rad(vp.SPEED_LIMITS_DEG_S)
    limited = 0
    for segment in range(40):
        qd_G, qd_C = (rng.choice([-1.0, 1.0], 6) * rng.uniform(0.2, 2.0, 6) * speed for _ in range(2))
        h = (0.001, 0.002, 0.005)[segment % 3]
        for _ in range(25):
            for world in (fast, always_clamped):
                world.step(qd_G, qd_C, h)
            for a, b in ((fast.q_G, always_clamped.q_G), (fast.q_C, always_clamped.q_C),
                         (fast.qd_G, always_clamped.qd_G), (fast.qd_C, always_clamped.qd_C),
                         (fast.T_world_gripper(), always_clamped.T_world_gripper()),
                         (fast.T_world_camera(), always_clamped.T_world_camera()),
                         (fast.limit_joints_G, always_clamped.limit_joints_G),
                         (fast.limit_joints_C, always_clamped.limit_joints_C)):
                assert a.tobytes() == b.tobytes()
            assert fast.limit_active == always_clamped.limit_active == tuple(
                bool(j.any()) for j in (fast.limit_joints_G, fast.limit_joints_C))
            limited += any(fast.limit_active)
    assert limited > 100 and sum(taken) > 100 and taken.count(False) > 100


def test_tool_poses_are_read_bit_for_bit(cell):
    """The cell reads F_G and F_C through a frame on each tool at the identity (cheaper to reach): the rows
    and the pose vectors are the tool BodyNodes' own, bit for bit, at random configurations, at ones whose
    transforms hold exact zeros, after resets and after steps (the frame follows the tool)."""
    rng = np.random.default_rng(12)
    zeros = 0
    for k in range(300):
        for arm in (cell._gripper, cell._camera):
            if k % 2:
                q = rng.uniform(arm.q_min, arm.q_max)
            else:                                  # quarter turns: exact zeros in the rotations
                q = np.clip(rng.choice([0.0, -0.0, np.pi / 2, -np.pi / 2, np.pi], 6), arm.q_min, arm.q_max)
            arm.skel.setPositions(q)
            truth = arm.tool.getWorldTransform().matrix()
            assert np.array(arm.pose_rows()).tobytes() == truth.tobytes()
            zeros += bool((truth[:3] == 0.0).any())
        G, C = cell.pose_vectors()
        assert G.tobytes() == poses.pose_vector(cell.T_world_gripper()).tobytes()
        assert C.tobytes() == poses.pose_vector(cell.T_world_camera()).tobytes()
    assert zeros > 10
    cell.reset()
    for k in range(20):
        cell.step(rng.uniform(-3.0, 3.0, 6), rng.uniform(-3.0, 3.0, 6), 0.002)
        G, C = cell.pose_values()
        assert np.array(G).tobytes() == poses.pose_vector(cell.T_world_gripper()).tobytes()
        assert np.array(C).tobytes() == poses.pose_vector(cell.T_world_camera()).tobytes()
    cell.reset()


def test_reset_forgets_what_was_known_free_of_the_limits(cell):
    """A hold far from the limits lets the next ones skip the check (free_for: a horizon of DART steps);
    a reset to a configuration next to a limit must check again: the joint stops on its limit."""
    q_min, q_max = cell.joint_limits_G
    cell.reset()
    cell.step(np.zeros(6), np.zeros(6), 0.002)             # far from the limits: the horizon is known free
    assert cell._gripper.free_steps > 0
    q = cell.initial.q_G.copy()
    q[4] = q_max[4] - 1e-3
    cell.reset(q_G=q)
    cmd = np.zeros(6)
    cmd[4] = 1.0                                           # 2 mrad in 2 ms: past the limit
    cell.step(cmd, np.zeros(6), 0.002)
    assert cell.q_G[4] == q_max[4] and cell.limit_active == (True, False)
    cell.reset()
