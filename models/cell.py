"""The slave-side robot cell (docs/design.md §1, §4; paper Sect. II, IV), simulated in DART.

Two Adept Viper S850 arms, one carrying the gripper (``gripper_tcp``, Z_G = approach axis) and one the
camera (``camera_optical``, Z_C = optical axis, X_C image right, Y_C image down), a table and a static
target object. Plain Python (no FMI code); an FMU adapter wraps :class:`SlaveCellWorld`.

Layout (world frame: z up, origin at the gripper arm's base; all defaults in :class:`CellConfig`)::

        y
        ^           camera arm base (0.75, 1.5, 0), facing -y
        |
        |                 camera C (0.7232, 1.1276, 0.8672), 1.2 m from M, 20 deg above it
        |
        +-- gripper base (0,0,0) ---- TCP G ---- M ---- object O (0.9, 0, 0.28) on the table --> x
                                 (0.6172, 0, 0.5628)     table 0.6 x 0.8 m, top at z = 0.25
                                 M = (0.7232, 0, 0.4567): midpoint of O and the aim point 0.1 m behind G

- Gripper TCP starts ``gripper_start_distance`` = 0.4 m from the object centre, on the ray through it that
  points down at 45 deg along +x (above-behind the object as seen from the gripper arm), Z_G exactly at the
  object centre, Y_G horizontal. Start configuration q_G ~ (0, -102.2, 193.0, 0, 44.2, 0) deg.
  ``gripper_start_tilt`` turns F_G about X_G at the TCP so that the primary task starts off its goal.
- Camera 1.2 m (``camera_distance``) from M, on the +y side, 20 deg (``camera_elevation``) above M, Z_C
  through M, X_C horizontal. Start configuration q_C ~ (-7.6, -119.6, 180.3, 9.3, 49.9, -8.6) deg.
- Image (640x480, px 868, py 869, u0 315, v0 254): TCP near (394, 180), object near (193, 369).

Both start configurations are solved by damped-least-squares IK (Pinocchio) from a fixed seed, so they are
deterministic; :func:`initial_state` checks convergence, joint-limit margins and visibility, and raises
:class:`CellSetupError` otherwise. The object is WELDED to the world (static): the gripper law (4) and the
camera law (6) assume a static object (``p_O`` dot depends on the camera motion only), so a free body that
could be knocked away would break the model the controllers rely on.

Joints are VELOCITY-actuated (kinematic): DART sets each joint velocity to its command and integrates
``q += qd dt``; gravity is on but does not affect kinematic joints. DART's VELOCITY actuators ignore position
limits and reset their commands after every step, so :meth:`SlaveCellWorld.step` clamps and re-sets the
commands before every DART step. No contacts are modelled: ``models/viper850.urdf`` has no ``<collision>``
geometry, the table and object get collision shapes only with ``CellConfig.collisions``, and contacts could not
push kinematic arms anyway.

DART naming (DartLoader, FIXED root): each URDF link is a BodyNode of the same name, fixed-joint links
included (``flange``, ``tool_changer``, ``camera_optical``, ``gripper_tcp`` are separate BodyNodes on
WeldJoints, not merged into ``link6``); the root joint is a WeldJoint named ``rootJoint`` whose
``TransformFromParentBodyNode`` is the arm base pose in the world; DOFs are ``joint1`` .. ``joint6``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from telecosim.models import poses
from telecosim.models import viper850 as vp
from telecosim.models.camera import CameraIntrinsics
from telecosim.models.kinematics import ArmKinematics
from telecosim.models.markers import OBJECT_CUBE_SIZE

E_Z = np.array([0.0, 0.0, 1.0])


def limit_rows(a) -> tuple:
    """A (2, 6) limit table [min; max] as nested tuples, for :class:`CellConfig`'s hashable fields, e.g.
    ``limit_rows(vp.SIMULATOR_LIMITS_DEG)``."""
    return tuple(tuple(float(v) for v in row) for row in np.asarray(a))


class CellSetupError(RuntimeError):
    """The configured layout cannot be reached, or violates a margin (IK, joint limits, visibility)."""


@dataclass(frozen=True)
class CellConfig:
    """Layout and simulation parameters of the cell. Lengths in m, angles in degrees, world z up.

    Frozen (hashable: initial configurations are cached per config); vary it with
    ``dataclasses.replace(CellConfig(), field=value)``.
    """

    # --- layout
    gripper_base: tuple = (0.0, 0.0, 0.0, 0.0)
    """Gripper arm base pose in the world: (x, y, z, yaw about world z). Defines the world origin."""
    camera_base: tuple = (0.75, 1.5, 0.0, -90.0)
    """Camera arm base pose (x, y, z, yaw): 1.2 m to the +y side of the gripper arm, its x axis (the arm's
    'forward') pointing at the scene (-y)."""
    table_size: tuple = (0.6, 0.8, 0.25)
    """Table box sizes (x, y, z). It stands on the floor z = 0, so the top is at z = table_size[2]."""
    table_xy: tuple = (0.9, 0.0)
    """Table centre (x, y), under the object."""
    object_size: float = OBJECT_CUBE_SIZE
    """Edge of the cubic target object (the marker cube of ``telecosim.models.markers``)."""
    object_position: tuple = (0.9, 0.0, 0.28)
    """Object centre (F_O origin): resting on the table top (0.25 + 0.06 / 2), 0.9 m in front of the
    gripper arm (far enough that the arm is not folded at the start: the TCP is 0.30 m beyond the wrist)."""
    object_yaw: float = 0.0
    """F_O orientation: yaw about world z (F_O axes otherwise parallel to the world's)."""

    # --- start poses
    gripper_start_distance: float = 0.4
    """Initial d = |^G P_O| (the issue asks for 0.3-0.5 m)."""
    approach_elevation: float = 45.0
    """Initial approach direction Z_G: this many degrees below the horizontal ..."""
    approach_azimuth: float = 0.0
    """... heading this many degrees from world +x (0: away from the gripper arm's base, so the gripper is
    above-behind the object)."""
    gripper_roll: float = 0.0
    """Rotation of F_G about Z_G from the reference roll in which Y_G is horizontal (Y_G = e_z x Z_G)."""
    gripper_start_tilt: float = 0.0
    """Rotation of F_G about its own X_G axis at the TCP (right-handed; positive turns Z_G toward -Y_G): the
    gripper starts this many degrees off its goal direction, angle(s(0), s_d) = |tilt|, so the primary task
    has a transient to show (0: it starts at the goal). The TCP, and hence the camera layout, do not change.
    About X_G, the convergence moves the arm sideways (joints 1, 4, 6), where its margins are large; about
    Y_G it would move joints 2, 3, 5 toward the limits the pushes are about."""
    camera_distance: float = 1.2
    """Distance of the camera centre from M, the midpoint of the object centre and the gripper aim point."""
    camera_aim_back: float = 0.1
    """The gripper aim point is this far behind the TCP along -Z_G (toward the marker housing), so that
    the camera frames the gripper body rather than its fingertips."""
    camera_azimuth: float = 90.0
    """Direction from M to the camera: heading from world +x (90: from the +y side, across the approach
    ray, so TCP and object are well apart in the image) ..."""
    camera_elevation: float = 20.0
    """... and elevation above the horizontal. Z_C points at M and X_C is horizontal (image upright)."""

    # --- camera intrinsics (docs/design.md §4, the original setup; one definition, in telecosim.models.camera)
    camera: CameraIntrinsics = CameraIntrinsics()

    # --- start checks
    gripper_start_margin: float = 15.0
    """Minimum distance of q_G(0) from every gripper joint limit, so the experiments start with H = 0."""
    camera_start_margin: float = 15.0
    image_margin_px: float = 40.0
    """Minimum distance of the initial TCP and object projections from the image border."""
    ik_seed: tuple = (0.0, -90.0, 180.0, 0.0, 45.0, 0.0)
    """IK seed for both arms: elbow up, upper arm vertical, forearm horizontal, wrist pitched down."""

    # --- simulation
    physics_dt: float = 0.001
    gravity: tuple = (0.0, 0.0, -9.81)
    gripper_joint_limits: tuple = limit_rows(vp.JOINT_LIMITS_DEG)
    """Rows (min, max) per joint, deg. Default ViSP's; ``limit_rows(vp.SIMULATOR_LIMITS_DEG)`` (ViSP's
    simulator) is narrower and the default start is still > 15 deg inside it."""
    camera_joint_limits: tuple = limit_rows(vp.JOINT_LIMITS_DEG)
    gripper_speed_limits: tuple = tuple(float(v) for v in vp.SPEED_LIMITS_DEG_S)
    """|qd_i| bound, deg/s (ViSP's Viper850)."""
    camera_speed_limits: tuple = tuple(float(v) for v in vp.SPEED_LIMITS_DEG_S)
    collisions: bool = False
    """Give the table and the object DART collision shapes (the arm URDF has none, and contacts cannot push
    kinematic arms): for a future contact check only; it does not change the motion."""
    urdf_path: str = str(vp.URDF_PATH)

    # --- derived quantities
    def T_world_gripper_base(self) -> np.ndarray:
        return pose_xyz_yaw(*self.gripper_base)

    def T_world_camera_base(self) -> np.ndarray:
        return pose_xyz_yaw(*self.camera_base)

    def T_world_object(self) -> np.ndarray:
        return pose_xyz_yaw(*self.object_position, self.object_yaw)

    def T_world_table(self) -> np.ndarray:
        """Pose of the table box centre."""
        return pose_xyz_yaw(self.table_xy[0], self.table_xy[1], self.table_size[2] / 2.0, 0.0)

    def joint_limits(self, arm: str) -> tuple[np.ndarray, np.ndarray]:
        """(q_min, q_max) in rad of ``arm`` ('gripper' or 'camera')."""
        lim = np.deg2rad(np.asarray(self._per_arm(arm, self.gripper_joint_limits, self.camera_joint_limits)))
        return lim[0].copy(), lim[1].copy()

    def speed_limits(self, arm: str) -> np.ndarray:
        """|qd| bounds in rad/s of ``arm``."""
        return np.deg2rad(np.asarray(self._per_arm(arm, self.gripper_speed_limits, self.camera_speed_limits)))

    def camera_matrix(self) -> np.ndarray:
        return self.camera.K

    @staticmethod
    def _per_arm(arm, gripper_value, camera_value):
        if arm not in ("gripper", "camera"):
            raise ValueError(f"arm must be 'gripper' or 'camera', not {arm!r}")
        return gripper_value if arm == "gripper" else camera_value


def pose_xyz_yaw(x: float, y: float, z: float, yaw_deg: float) -> np.ndarray:
    """4x4 pose: translation (x, y, z), rotation ``yaw_deg`` about z."""
    return poses.homogeneous(vp.rot_z(np.deg2rad(yaw_deg)), (x, y, z))


def _direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    az, el = np.deg2rad(azimuth_deg), np.deg2rad(elevation_deg)
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def gripper_start_pose(cfg: CellConfig) -> np.ndarray:
    """World pose of F_G at the start: :func:`gripper_goal_pose` turned by ``gripper_start_tilt`` about its
    X_G axis at the TCP (the identity for tilt 0)."""
    T = gripper_goal_pose(cfg)
    if cfg.gripper_start_tilt == 0.0:
        return T
    tilt = np.deg2rad(cfg.gripper_start_tilt)
    c, s_ = math.cos(tilt), math.sin(tilt)
    R_tilt = np.array([[1.0, 0.0, 0.0], [0.0, c, -s_], [0.0, s_, c]])
    return poses.homogeneous(T[:3, :3] @ R_tilt, T[:3, 3])


def gripper_goal_pose(cfg: CellConfig) -> np.ndarray:
    """World pose of F_G with the primary task at its goal: TCP at ``gripper_start_distance`` from the object
    centre, Z_G along the approach direction through the object centre (s = e_z = s_d), Y_G = e_z x Z_G
    (horizontal) turned by ``gripper_roll`` about Z_G."""
    a = _direction(cfg.approach_azimuth, -cfg.approach_elevation)  # pointing down for elevation > 0
    y = np.cross(E_Z, a)
    if np.linalg.norm(y) < 1e-9:
        raise CellSetupError("vertical approach: Y_G = e_z x Z_G is undefined; use elevation < 90 deg")
    y /= np.linalg.norm(y)
    R = np.column_stack([np.cross(y, a), y, a]) @ vp.rot_z(np.deg2rad(cfg.gripper_roll))
    O = np.asarray(cfg.object_position, dtype=float)
    return poses.homogeneous(R, O - cfg.gripper_start_distance * a)


def camera_start_pose(cfg: CellConfig, T_world_G: np.ndarray | None = None) -> np.ndarray:
    """World pose of F_C at the start: ``camera_distance`` from the midpoint M of the TCP and the object
    centre in the (``camera_azimuth``, ``camera_elevation``) direction, Z_C pointing at M, X_C = Z_C x e_z
    (horizontal, image right), Y_C = Z_C x X_C (image down)."""
    if T_world_G is None:
        T_world_G = gripper_goal_pose(cfg)
    aim = T_world_G[:3, 3] - cfg.camera_aim_back * T_world_G[:3, 2]
    M = 0.5 * (aim + np.asarray(cfg.object_position, dtype=float))
    C = M + cfg.camera_distance * _direction(cfg.camera_azimuth, cfg.camera_elevation)
    z = (M - C) / np.linalg.norm(M - C)
    x = np.cross(z, E_Z)
    if np.linalg.norm(x) < 1e-9:
        raise CellSetupError("camera looking straight down/up: X_C = Z_C x e_z is undefined")
    x /= np.linalg.norm(x)
    return poses.homogeneous(np.column_stack([x, np.cross(z, x), z]), C)


def project(cfg: CellConfig, T_world_camera: np.ndarray, p_world) -> tuple[np.ndarray, float]:
    """Pixel (u, v) of a world point with the configured pinhole intrinsics, and its depth Z in F_C."""
    P = poses.inverse(T_world_camera) @ np.append(np.asarray(p_world, dtype=float), 1.0)
    return cfg.camera.pixel(P), float(P[2])


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray
    position_error: float
    rotation_error: float
    iterations: int

    @property
    def converged(self) -> bool:
        return self.position_error < 1e-6 and self.rotation_error < 1e-6


def solve_ik(kin: ArmKinematics, frame: str, T_base_target, q_seed, tol: float = 1e-12, max_iter: int = 200,
             damping: float = 1e-3, max_step: float = 0.2) -> IKResult:
    """Damped-least-squares IK of ``frame`` to the base-frame pose ``T_base_target`` from ``q_seed`` [rad].

    Error e = log6(T(q)^-1 T_target) (the LOCAL twist to the target); step
    ``dq = J^T (J J^T + damping^2 I)^-1 e`` with J the LOCAL frame Jacobian, scaled to at most ``max_step``
    rad. Deterministic: same inputs, same iterates. Stops when |e| < tol.
    """
    q = np.array(q_seed, dtype=float)
    target = pin.SE3(np.asarray(T_base_target)[:3, :3].copy(), np.asarray(T_base_target)[:3, 3].copy())
    for it in range(max_iter + 1):
        R, p = kin.placement(q, frame)
        e = pin.log6(pin.SE3(R, p).actInv(target)).vector
        if np.linalg.norm(e) < tol or it == max_iter:
            break
        J = kin.jacobian_local(q, frame)
        dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), e)
        n = np.linalg.norm(dq)
        q = q + (dq if n <= max_step else dq * (max_step / n))
    R, p = kin.placement(q, frame)
    T_base_target = np.asarray(T_base_target)
    return IKResult(q, float(np.linalg.norm(p - T_base_target[:3, 3])),
                    poses.rotation_angle(R, T_base_target[:3, :3]), it)


def wrap_into_range(q, q_min, q_max) -> np.ndarray:
    """Each angle shifted by a multiple of 2 pi to the representative nearest the middle of its range."""
    mid = 0.5 * (np.asarray(q_min) + np.asarray(q_max))
    return mid + (np.asarray(q) - mid + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True)
class InitialState:
    """Checked start of the cell (all world-frame)."""

    q_G: np.ndarray
    q_C: np.ndarray
    T_world_G: np.ndarray
    T_world_C: np.ndarray
    distance: float
    """d = |^G P_O| at the start."""
    pixel_G: np.ndarray
    """(u, v) of the TCP."""
    pixel_O: np.ndarray
    """(u, v) of the object centre."""
    margin_G: float
    """Smallest distance of q_G from a gripper joint limit [deg]."""
    margin_C: float


def _limit_margin_deg(q, q_min, q_max) -> float:
    return float(np.rad2deg(min(np.min(q - q_min), np.min(q_max - q))))


def _solve_arm(cfg: CellConfig, arm: str, frame: str, T_world_base, T_world_target, margin: float):
    kin = ArmKinematics(cfg.urdf_path, (frame,))
    sol = solve_ik(kin, frame, poses.inverse(T_world_base) @ T_world_target, np.deg2rad(cfg.ik_seed))
    if not sol.converged:
        raise CellSetupError(
            f"{arm} IK did not converge: position error {sol.position_error:.2e} m, rotation error "
            f"{sol.rotation_error:.2e} rad after {sol.iterations} iterations"
        )
    q_min, q_max = cfg.joint_limits(arm)
    q = wrap_into_range(sol.q, q_min, q_max)
    got = _limit_margin_deg(q, q_min, q_max)
    if got < margin:
        raise CellSetupError(
            f"{arm} start q = {np.round(np.rad2deg(q), 2).tolist()} deg is {got:.1f} deg from a joint limit "
            f"(< {margin} deg required)"
        )
    return q, got


@functools.lru_cache(maxsize=16)
def initial_state(cfg: CellConfig = CellConfig()) -> InitialState:
    """Solve and check the start configurations of both arms (cached per config).

    Raises :class:`CellSetupError` unless: both IKs converge (position and rotation error < 1e-6); q_G and
    q_C are at least ``gripper_start_margin`` / ``camera_start_margin`` inside their joint limits; the TCP
    and the object centre are in front of the camera and project at least ``image_margin_px`` inside the
    image.
    """
    T_G = gripper_start_pose(cfg)
    T_C = camera_start_pose(cfg, gripper_goal_pose(cfg))   # the layout does not depend on the start tilt
    q_G, margin_G = _solve_arm(cfg, "gripper", "gripper_tcp", cfg.T_world_gripper_base(), T_G,
                               cfg.gripper_start_margin)
    q_C, margin_C = _solve_arm(cfg, "camera", "camera_optical", cfg.T_world_camera_base(), T_C,
                               cfg.camera_start_margin)
    width, height = cfg.camera.width, cfg.camera.height
    pixels = {}
    for name, point in (("TCP", T_G[:3, 3]), ("object", cfg.object_position)):
        uv, depth = project(cfg, T_C, point)
        inside = min(uv[0], width - uv[0], uv[1], height - uv[1])
        if depth <= 0.0 or inside < cfg.image_margin_px:
            raise CellSetupError(f"{name} projects at {uv.round(1).tolist()} (depth {depth:.3f} m): not "
                                 f"{cfg.image_margin_px} px inside the {width}x{height} image")
        pixels[name] = uv
    d = float(np.linalg.norm(T_G[:3, 3] - np.asarray(cfg.object_position)))
    state = InitialState(q_G, q_C, T_G, T_C, d, pixels["TCP"], pixels["object"], margin_G, margin_C)
    for value in (state.q_G, state.q_C, state.T_world_G, state.T_world_C, state.pixel_G, state.pixel_O):
        value.setflags(write=False)  # cached and shared: fail loudly rather than be edited in place
    return state


# ------------------------------------------------------------------------------------------- DART world


class PerArm(NamedTuple):
    gripper: bool
    camera: bool


_NO_LIMIT = PerArm(False, False)
_FLOAT64 = np.dtype(np.float64)


def _isometry(T) -> "dart.math.Isometry3":  # noqa: F821 (dartpy imported lazily)
    import dartpy as dart

    iso = dart.math.Isometry3()
    iso.set_matrix(np.asarray(T, dtype=float))
    return iso


FREE_HORIZON = 20
"""DART steps that :meth:`_Arm.free_for` checks at once (0.1 rad of travel at 250 deg/s and 1 ms)."""


class _Arm:
    """One VELOCITY-actuated Viper850 skeleton and its per-step clamping."""

    def __init__(self, dart, cfg: CellConfig, name: str, T_world_base, tool_frame: str):
        loader = dart.utils.DartLoader()
        options = loader.getOptions()
        options.mDefaultRootJointType = dart.utils.DartLoader.RootJointType.FIXED
        loader.setOptions(options)
        skel = loader.parseSkeleton(dart.common.Uri(cfg.urdf_path))
        if skel is None:
            raise CellSetupError(f"DartLoader could not parse {cfg.urdf_path}")
        skel.setName(f"{name}_arm")
        skel.getRootJoint().setTransformFromParentBodyNode(_isometry(T_world_base))
        self.q_min, self.q_max = cfg.joint_limits(name)
        self.speed = cfg.speed_limits(name)
        self._neg_speed = -self.speed
        for i, joint_name in enumerate(vp.JOINT_NAMES):
            joint = skel.getJoint(joint_name)
            joint.setActuatorType(dart.dynamics.ActuatorType.VELOCITY)
            joint.setPositionLowerLimit(0, self.q_min[i])  # informative: VELOCITY ignores them
            joint.setPositionUpperLimit(0, self.q_max[i])
        if [skel.getDof(i).getName() for i in range(skel.getNumDofs())] != list(vp.JOINT_NAMES):
            raise CellSetupError("unexpected DOF order in the Viper850 skeleton")
        self.skel = skel
        self.tool = skel.getBodyNode(tool_frame)
        # the tool's pose, read fast (pose_rows): a frame on the tool at the identity
        self._tool_frame = dart.dynamics.SimpleFrame(self.tool, f"{tool_frame}_reader")
        self.limit_joints = np.zeros(6, dtype=bool)
        self.speed_joints = np.zeros(6, dtype=bool)
        self.flagged = False        # whether limit_joints or speed_joints may hold a True
        self.free_steps = 0         # DART steps ahead that free_for has found free of the limits
        self._speed_list = self.speed.tolist()
        self._lowest_speed = min(self._speed_list)
        self._free_bounds = {}      # (DART steps, dt) -> the bounds of free_of_limits, as lists

    def pose_rows(self) -> list:
        """The rows of the tool's world transform, as lists: ``tool.getWorldTransform().matrix().tolist()``.

        Read through a SimpleFrame on the tool at the identity, whose world transform DART composes as the
        tool's times the identity: every nonzero entry comes out as it is (x * 1 plus zeros), and dartpy
        returns it in 0.4 µs where a BodyNode's Frame methods take ~6 µs (pybind11 casts ``self`` through
        the BodyNode's virtual bases). A zero there may be the tool's -0.0: then the tool is asked."""
        rows = self._tool_frame.getWorldTransform().matrix().tolist()
        if 0.0 in rows[0] or 0.0 in rows[1] or 0.0 in rows[2]:
            rows = self.tool.getWorldTransform().matrix().tolist()
        return rows

    def restart(self, q: np.ndarray) -> None:
        """At rest at ``q``: no command, no clamp flag, nothing known of the limits ahead."""
        self.skel.setPositions(q)
        self.skel.setVelocities(np.zeros(6))
        self.skel.resetCommands()
        self.limit_joints[:] = False
        self.speed_joints[:] = False
        self.flagged = False
        self.free_steps = 0

    def clear_flags(self) -> None:
        """No joint clamped (the flags describe the last step only)."""
        if self.flagged:
            self.limit_joints[:] = False
            self.speed_joints[:] = False
            self.flagged = False

    def within_speed(self, qd) -> bool:
        """Whether ``qd`` is a float64 6-vector within the speed bound (so finite, and :meth:`clamp_speed`
        would return its values, bit for bit): the commands of a run, checked on Python floats."""
        if type(qd) is not np.ndarray or qd.dtype is not _FLOAT64 or qd.shape != (6,):
            return False
        values = qd.tolist()
        if max(map(abs, values)) <= self._lowest_speed and math.isfinite(sum(values)):   # most commands
            return True
        for value, bound in zip(values, self._speed_list):
            if not -bound <= value <= bound:
                return False
        return True

    def clamp_speed(self, qd_cmd: np.ndarray) -> np.ndarray:
        """The speed bound |qd| <= speed (the same for every DART step of a held command)."""
        qd = np.minimum(np.maximum(qd_cmd, self._neg_speed), self.speed)
        self.speed_joints |= qd != qd_cmd
        self.flagged = True
        return qd

    def free_for(self, n: int, dt: float) -> bool:
        """:meth:`free_of_limits` for the next ``n`` DART steps from the current positions. A check over
        ``FREE_HORIZON`` steps covers every hold that ends within them (at any commands within the speed
        bound: the travel it allows is spent ``n`` steps at a time), so it is made once per horizon, and
        the positions are not even read in between; short of it, the ``n`` steps are checked."""
        if self.free_steps >= n:
            self.free_steps -= n
            return True
        q = self.skel.getPositions()
        if n < FREE_HORIZON and self.free_of_limits(q, FREE_HORIZON, dt):
            self.free_steps = FREE_HORIZON - n
            return True
        self.free_steps = 0
        return self.free_of_limits(q, n, dt)

    def free_of_limits(self, q: np.ndarray, n: int, dt: float) -> bool:
        """Whether ``n`` DART steps of ``dt`` from ``q``, at any command within the speed bound, keep every
        joint more than two steps' travel inside its limits. Then :meth:`clamp_position` returns its
        command unchanged (each bound (q_lim - q) / dt is beyond the speed, strictly) and :meth:`settle`
        finds nothing to undo in all of them, so :meth:`SlaveCellWorld.step` may skip both, bit for bit.

        The margin is (n + 1) steps at the speed bound, 1e-6 larger (relative) for the velocity DART
        integrates, which may differ from the command in its last bits, plus 1e-9 rad for the rounding of
        q and of the bounds: far more than either can be."""
        bounds = self._free_bounds.get((n, dt))
        if bounds is None:
            margin = (n + 1) * dt * (1.0 + 1e-6) * self.speed + 1e-9
            bounds = self._free_bounds[(n, dt)] = (self.q_min + margin).tolist(), (self.q_max - margin).tolist()
        for value, low, high in zip(q.tolist(), *bounds):
            if not low < value < high:
                return False
        return True

    def clamp_position(self, qd: np.ndarray, q: np.ndarray, dt: float) -> np.ndarray:
        """The position bound q_min <= q + qd dt <= q_max on a speed-bounded command, for one DART step."""
        qd_lim = np.minimum(np.maximum(qd, (self.q_min - q) / dt), (self.q_max - q) / dt)
        self.limit_joints |= qd_lim != qd
        self.flagged = True
        return qd_lim

    def settle(self) -> np.ndarray:
        """Positions after a DART step; undoes a rounding overshoot of ``q + ((q_max - q) / dt) dt`` past a
        limit (order 1e-16 rad), so q never leaves [q_min, q_max]."""
        q = self.skel.getPositions()
        if (q < self.q_min).any() or (q > self.q_max).any():
            q = np.minimum(np.maximum(q, self.q_min), self.q_max)
            self.skel.setPositions(q)
        return q


def _static_box(dart, name: str, size, T_world, rgba, collidable: bool):
    skel = dart.dynamics.Skeleton(name)
    joint, body = skel.createWeldJointAndBodyNodePair()
    joint.setName(f"{name}_weld")
    body.setName(name)
    joint.setTransformFromParentBodyNode(_isometry(T_world))
    shape = body.createShapeNode(dart.dynamics.BoxShape(np.asarray(size, dtype=float)))
    shape.createVisualAspect().setColor(np.asarray(rgba, dtype=float))
    if collidable:
        shape.createCollisionAspect()
        shape.createDynamicsAspect()
    skel.setMobile(False)
    return skel, body


class SlaveCellWorld:
    """The cell in DART: two Viper850 arms (VELOCITY-actuated), the table and the welded object.

    ``step(qd_G_cmd, qd_C_cmd, duration)`` holds the commands for ``duration`` (zero-order hold) over
    ``round(duration / physics_dt)`` DART steps. Before each DART step the command of each arm is clamped to
    ``|qd| <= speed limit`` and then to ``q_min <= q + qd dt <= q_max``, so a joint driven into a limit stops
    exactly on it (an arm that :meth:`_Arm.free_for` finds far from its limits for the whole hold skips
    the position clamp, which could change nothing there). ``limit_active`` / ``speed_clamped`` tell, per arm,
    whether that clamp changed the command in any DART step of the last ``step`` call (``limit_joints_*`` /
    ``speed_joints_*``: per joint).
    """

    def __init__(self, config: CellConfig | None = None):
        import dartpy as dart

        self.config = cfg = config if config is not None else CellConfig()
        self.initial = initial_state(cfg)
        self.dt = float(cfg.physics_dt)
        self.T_world_gripper_base = cfg.T_world_gripper_base()
        self.T_world_camera_base = cfg.T_world_camera_base()
        world = dart.simulation.World()
        world.setName("slave_cell")
        world.setTimeStep(self.dt)
        world.setGravity(np.asarray(cfg.gravity, dtype=float))
        self._gripper = _Arm(dart, cfg, "gripper", self.T_world_gripper_base, "gripper_tcp")
        self._camera = _Arm(dart, cfg, "camera", self.T_world_camera_base, "camera_optical")
        table, _ = _static_box(dart, "table", cfg.table_size, cfg.T_world_table(), (0.55, 0.4, 0.25, 1.0),
                               cfg.collisions)
        obj, self._object = _static_box(dart, "object", (cfg.object_size,) * 3, cfg.T_world_object(),
                                        (0.9, 0.2, 0.1, 1.0), cfg.collisions)
        for skel in (self._gripper.skel, self._camera.skel, table, obj):
            world.addSkeleton(skel)
        if not cfg.collisions:
            for arm in (self._gripper, self._camera):
                for i in range(arm.skel.getNumBodyNodes()):
                    arm.skel.getBodyNode(i).setCollidable(False)
        self.world = world
        self._steps = 0
        self._dart_steps = {}        # duration -> DART steps, for the durations step() was given
        self.reset()

    # --- state
    def reset(self, q_G=None, q_C=None) -> None:
        """Back to time 0, zero velocities and the initial configurations (or the given ones, which must be
        inside the joint limits); clears the clamp flags."""
        self.world.reset()
        self._steps = 0
        for arm, q in ((self._gripper, q_G if q_G is not None else self.initial.q_G),
                       (self._camera, q_C if q_C is not None else self.initial.q_C)):
            q = np.array(q, dtype=float)
            if q.shape != (6,) or np.any(q < arm.q_min) or np.any(q > arm.q_max):
                raise ValueError(f"{arm.skel.getName()}: q = {q} is not a 6-vector inside the joint limits")
            arm.restart(q)
        self._limit_active = _NO_LIMIT

    @property
    def time(self) -> float:
        """Simulated time [s] (= DART steps x physics_dt, no accumulated rounding)."""
        return self._steps * self.dt

    @property
    def q_G(self) -> np.ndarray:
        return np.array(self._gripper.skel.getPositions(), dtype=float)

    @property
    def qd_G(self) -> np.ndarray:
        """Joint velocities applied in the last DART step (the clamped command)."""
        return np.array(self._gripper.skel.getVelocities(), dtype=float)

    @property
    def q_C(self) -> np.ndarray:
        return np.array(self._camera.skel.getPositions(), dtype=float)

    @property
    def qd_C(self) -> np.ndarray:
        return np.array(self._camera.skel.getVelocities(), dtype=float)

    @property
    def limit_active(self) -> PerArm:
        return self._limit_active

    @property
    def speed_clamped(self) -> PerArm:
        return PerArm(bool(self._gripper.speed_joints.any()), bool(self._camera.speed_joints.any()))

    @property
    def limit_joints_G(self) -> np.ndarray:
        return self._gripper.limit_joints.copy()

    @property
    def limit_joints_C(self) -> np.ndarray:
        return self._camera.limit_joints.copy()

    @property
    def speed_joints_G(self) -> np.ndarray:
        return self._gripper.speed_joints.copy()

    @property
    def speed_joints_C(self) -> np.ndarray:
        return self._camera.speed_joints.copy()

    @property
    def joint_limits_G(self) -> tuple[np.ndarray, np.ndarray]:
        return self._gripper.q_min.copy(), self._gripper.q_max.copy()

    @property
    def joint_limits_C(self) -> tuple[np.ndarray, np.ndarray]:
        return self._camera.q_min.copy(), self._camera.q_max.copy()

    def joint_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q_G, qd_G, q_C, qd_C) at once: the values of the four properties (new arrays)."""
        g, c = self._gripper.skel, self._camera.skel
        return g.getPositions(), g.getVelocities(), c.getPositions(), c.getVelocities()

    def pose_vectors(self) -> tuple[np.ndarray, np.ndarray]:
        """:func:`telecosim.models.poses.pose_vector` (position, quaternion w x y z) of F_G and of F_C: what the cell
        publishes after every step (DART computes each pose once per step, when it is asked for)."""
        return tuple(np.array(v) for v in self.pose_values())

    def pose_values(self) -> tuple[list, list]:
        """:meth:`pose_vectors` as two lists of 7 floats (for a caller that copies them anyway)."""
        return poses.pose_values(self._gripper.pose_rows()), poses.pose_values(self._camera.pose_rows())

    # --- poses (world frame, 4x4)
    def T_world_gripper(self) -> np.ndarray:
        """F_G (the ``gripper_tcp`` BodyNode of the gripper arm)."""
        return np.array(self._gripper.tool.getWorldTransform().matrix(), dtype=float)

    def T_world_camera(self) -> np.ndarray:
        """F_C (the ``camera_optical`` BodyNode of the camera arm)."""
        return np.array(self._camera.tool.getWorldTransform().matrix(), dtype=float)

    def T_world_object(self) -> np.ndarray:
        """F_O (the object BodyNode: box centre, static)."""
        return np.array(self._object.getWorldTransform().matrix(), dtype=float)

    # --- stepping
    def step(self, qd_G_cmd, qd_C_cmd, duration: float) -> int:
        """Hold the joint-velocity commands [rad/s] for ``duration`` s; returns the number of DART steps.

        ``duration`` must be a whole number of ``physics_dt`` (within 1e-6 of a step), so time never drifts.
        """
        g, c = self._gripper, self._camera
        bounded_G, bounded_C = g.within_speed(qd_G_cmd), c.within_speed(qd_C_cmd)   # then used as they are
        if not bounded_G:
            qd_G_cmd = self._command(qd_G_cmd, "qd_G_cmd")
        if not bounded_C:
            qd_C_cmd = self._command(qd_C_cmd, "qd_C_cmd")
        n = self._dart_steps.get(duration) if type(duration) is float else None
        if n is None:
            n = self._dart_steps_of(duration)
        g.clear_flags()
        c.clear_flags()
        self._limit_active = _NO_LIMIT
        if n == 0:
            return 0
        qd_G = qd_G_cmd if bounded_G else g.clamp_speed(qd_G_cmd)
        qd_C = qd_C_cmd if bounded_C else c.clamp_speed(qd_C_cmd)
        gs, cs, dt, step = g.skel, c.skel, self.dt, self.world.step
        # an arm far from its limits for the whole hold needs neither the position clamp nor settle
        # (free_for: they would change nothing); near them, both run at every DART step
        free_G, free_C = g.free_for(n, dt), c.free_for(n, dt)
        if free_G and free_C:
            gs.setCommands(qd_G)
            cs.setCommands(qd_C)
            for _ in range(n - 1):
                step(False)    # DART keeps the commands (and the joint forces, which VELOCITY joints never read)
            step()             # and resets them after the last
        else:
            q_G, q_C = gs.getPositions(), cs.getPositions()
            for _ in range(n):
                gs.setCommands(qd_G if free_G else g.clamp_position(qd_G, q_G, dt))
                cs.setCommands(qd_C if free_C else c.clamp_position(qd_C, q_C, dt))
                step()         # (which resets the commands)
                if not free_G:
                    q_G = g.settle()
                if not free_C:
                    q_C = c.settle()
            # an arm that skipped the clamp has no flag set
            self._limit_active = PerArm(not free_G and bool(g.limit_joints.any()),
                                        not free_C and bool(c.limit_joints.any()))
        self._steps += n
        return n

    def _dart_steps_of(self, duration) -> int:
        """The DART steps of a hold of ``duration`` s, checked (and remembered per duration)."""
        ratio = float(duration) / self.dt
        n = int(round(ratio))
        if n < 0 or abs(ratio - n) > 1e-6:
            raise ValueError(f"duration {duration!r} s is not a non-negative multiple of physics_dt {self.dt}")
        if type(duration) is float and len(self._dart_steps) < 64:
            self._dart_steps[duration] = n
        return n

    @staticmethod
    def _command(qd, name: str) -> np.ndarray:
        qd = np.array(qd, dtype=float).reshape(-1)
        if qd.shape != (6,) or not (math.isfinite(qd.sum()) or np.all(np.isfinite(qd))):   # the sum: one cheap test
            raise ValueError(f"{name} must be 6 finite joint velocities [rad/s], got {qd!r}")
        return qd
