"""Distance-to-collision cue term (issue 18): the gripper arm against the table, the object and the camera arm.

Geometry (all convex primitives, distances by Coal, the collision library shipped with Pinocchio):

- each arm's links are the URDF's own visual shapes (``models/viper850.urdf``: cylinders and boxes, read by
  ``pinocchio.buildGeomFromUrdf``; the URDF has no collision elements), the fixed base column left out;
- the gripper arm also carries the gripper: the 8 x 8 x 6 cm marker housing of ``telecosim.models.markers`` and the
  fingers (a 2 x 8 x 6 cm box filling the last 6 cm up to the TCP, our envelope of a parallel gripper), each
  as the cylinder about Z_G that holds the box under any roll. Round about the approach axis, so a roll
  about it (lambda_2 when s = Z_G) does not change a distance: the box's corners would trade places as the
  lowest point and the collision cue would chatter on the roll axis;
- the camera arm carries the camera body, a 6 x 8 x 8 cm box behind the optical centre (our envelope);
- the table is its box and the object the 6 cm cube at their poses in ``telecosim.models.cell``.

Pairs: every gripper-arm body against the table and against every camera-arm body; against the object
every gripper-arm body except the fingers. The object is the target the fingers must reach (at the closest
approach of experiment 1, d = 0.05 m, the housing is still 0.08 m from the cube), so the fingers are left out
of that pair rather than a second, smaller d_safe.

Cost: ``H = k_collision sum_pairs max(d_safe - d, 0)^2``, d the signed distance of the pair (negative when
they overlap). Gradient: ``dH/dq = sum -2 k (d_safe - d) n^T J_p``, with p the witness point on the gripper-arm
body, n the unit vector from the other body's witness point to it (``-normal`` of Coal, whose normal points
from body 1 to body 2) and J_p the world-frame translation Jacobian of p as a point fixed to its link; the
camera arm and the obstacles do not depend on q_G. Broad phase: a pair is passed to Coal only if a lower
bound of its distance is below d_safe: the gripper body's bounding sphere against the table's or the object's
box, or against the camera-arm body's bounding sphere (each sphere holds its body, so a pruned pair has
d >= d_safe and contributes exactly 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from telecosim.models.markers import GRIPPER_BODY_CENTER_IN_TCP, GRIPPER_BODY_SIZE
from telecosim.models.viper850 import GRIPPER_TCP_OFFSET

FINGERS_SIZE = (0.02, 0.08, 0.06)   # [m] along X_G, Y_G, Z_G (the box; the body is its roll envelope)
FINGERS_CENTER_IN_TCP = (0.0, 0.0, -0.03)
CAMERA_BODY_SIZE = (0.06, 0.08, 0.08)   # [m] along X_C, Y_C, Z_C
CAMERA_BODY_CENTER_IN_OPTICAL = (0.0, 0.0, -0.04)
_SKIPPED_LINKS = ("base_link",)   # welded to the floor, far from anything the gripper arm can reach
GJK_TOLERANCE = 1e-9   # [m] Coal's default 1e-6 leaves errors of ~3e-7 m on the cylinders (a rolled tool moved its distance)


@dataclass(frozen=True)
class Body:
    """A convex shape fixed to joint ``joint`` of an arm (0: the world, for the table and the object), at
    ``placement`` (4x4) in that joint's frame (the world for joint 0)."""

    name: str
    shape: object
    joint: int
    placement: np.ndarray
    radius: float
    """Radius of a sphere about the placement's origin that holds the shape (the broad phase)."""


@dataclass(frozen=True)
class PairDistance:
    gripper_body: str
    other_body: str
    distance: float
    """Signed distance [m] (< 0: overlap)."""
    point: np.ndarray
    """Witness point on the gripper-arm body (world)."""
    normal: np.ndarray
    """Unit vector along which moving ``point`` increases the distance (world)."""


def _box(size) -> tuple[coal.Box, float]:
    return coal.Box(*map(float, size)), 0.5 * math.sqrt(sum(float(s) ** 2 for s in size))


def _roll_envelope(size) -> tuple[coal.Cylinder, float]:
    """The cylinder about z that holds an (x, y, z) box under any rotation about z, and its bounding radius."""
    cylinder = coal.Cylinder(0.5 * math.hypot(size[0], size[1]), float(size[2]))
    return cylinder, _bounding_radius(cylinder)


def _bounding_radius(shape) -> float:
    if isinstance(shape, coal.Box):
        return float(np.linalg.norm(shape.halfSide))
    if isinstance(shape, (coal.Cylinder, coal.Capsule)):
        return math.hypot(shape.radius, shape.halfLength) + (shape.radius if isinstance(shape, coal.Capsule) else 0.0)
    raise TypeError(f"no bounding sphere for {type(shape).__name__}")


def _translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def arm_bodies(model, urdf_path, tool_frame: str, tool_shapes) -> list[Body]:
    """The URDF's link shapes of one arm (``base_link`` left out) and the tool's shapes
    ``(name, make, size, centre in the tool frame)`` (``make(size) -> (shape, bounding radius)``), each on the
    joint that moves it."""
    geometry = pin.buildGeomFromUrdf(model, str(urdf_path), pin.GeometryType.VISUAL)
    bodies = []
    for obj in geometry.geometryObjects:
        if obj.name.rsplit("_", 1)[0] in _SKIPPED_LINKS:
            continue
        bodies.append(Body(obj.name, obj.geometry, int(obj.parentJoint), obj.placement.homogeneous,
                           _bounding_radius(obj.geometry)))
    tool = model.frames[model.getFrameId(tool_frame)]
    for name, make, size, centre in tool_shapes:
        shape, radius = make(size)
        bodies.append(Body(name, shape, int(tool.parentJoint), tool.placement.homogeneous @ _translation(centre),
                           radius))
    return bodies


GRIPPER_TOOL = (("housing", _roll_envelope, GRIPPER_BODY_SIZE, GRIPPER_BODY_CENTER_IN_TCP),
                ("fingers", _roll_envelope, FINGERS_SIZE, FINGERS_CENTER_IN_TCP))
CAMERA_TOOL = (("camera_body", _box, CAMERA_BODY_SIZE, CAMERA_BODY_CENTER_IN_OPTICAL),)
NOT_AGAINST_OBJECT = ("fingers",)
assert FINGERS_CENTER_IN_TCP[2] - FINGERS_SIZE[2] / 2 > -GRIPPER_TCP_OFFSET   # the fingers end at the TCP


class CellGeometry:
    """The bodies of :mod:`telecosim.models.collision` for one :class:`~telecosim.models.cost_terms.CellKinematics`: the gripper
    arm's, and the others (table, object, then the camera arm's) with which pairs they form."""

    def __init__(self, kinematics):
        urdf = kinematics.urdf_path
        self.gripper = arm_bodies(kinematics.gripper.model, urdf, "gripper_tcp", GRIPPER_TOOL)
        self.camera = arm_bodies(kinematics.camera.model, urdf, "camera_optical", CAMERA_TOOL)
        table, table_r = _box(kinematics.table_size)
        cube, cube_r = _box((kinematics.object_size,) * 3)
        self.table = Body("table", table, 0, kinematics.T_world_table, table_r)
        self.object = Body("object", cube, 0, kinematics.T_world_object, cube_r)
        self.others = [self.table, self.object, *self.camera]
        self.paired = np.array([[not (o is self.object and g.name in NOT_AGAINST_OBJECT) for o in self.others]
                                for g in self.gripper])
        """paired[i, j]: gripper body i and other body j form a pair of the term."""
        self.gripper_radii = np.array([b.radius for b in self.gripper])
        self.other_radii = np.array([b.radius for b in self.others])


def _world_poses(arm, bodies) -> list[np.ndarray]:
    oMi, T_wb = arm.data.oMi, arm.T_world_base
    return [T_wb @ oMi[b.joint].homogeneous @ b.placement for b in bodies]


def _point_box_gaps(points, box: Body) -> np.ndarray:
    """Distance from each point to the (static) box ``box`` (0 inside it)."""
    local = (points - box.placement[:3, 3]) @ box.placement[:3, :3]
    excess = np.maximum(np.abs(local) - np.asarray(box.shape.halfSide), 0.0)
    return np.linalg.norm(excess, axis=1)


def _coal_transform(T) -> coal.Transform3s:
    return coal.Transform3s(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


def _broad_phase_gaps(geometry: CellGeometry, g_centres, c_centres) -> np.ndarray:
    """Lower bounds of every pair's distance (gripper body i, other body j): the gripper body's bounding sphere
    against the table's and the object's boxes, and against the camera-arm bodies' bounding spheres."""
    radii = geometry.gripper_radii[:, None]
    static = np.column_stack([_point_box_gaps(g_centres, geometry.table),
                              _point_box_gaps(g_centres, geometry.object)]) - radii
    moving = np.linalg.norm(g_centres[:, None, :] - c_centres[None, :, :], axis=2) - radii - geometry.other_radii[None, 2:]
    return np.hstack([static, moving])


def pair_distances(cfg, geometry: CellGeometry, within: float = math.inf) -> list[PairDistance]:
    """The signed distances of the pairs whose broad-phase bound (:func:`_broad_phase_gaps`) is below
    ``within`` (all pairs for ``inf``), with their witness points on the gripper-arm body."""
    g_poses = _world_poses(cfg.gripper_arm(), geometry.gripper)
    o_poses = [geometry.table.placement, geometry.object.placement,
               *_world_poses(cfg.camera_arm(), geometry.camera)]
    gaps = _broad_phase_gaps(geometry, np.array([T[:3, 3] for T in g_poses]),
                             np.array([T[:3, 3] for T in o_poses[2:]]))
    request = coal.DistanceRequest()
    request.gjk_tolerance = GJK_TOLERANCE
    found = []
    for i, j in zip(*np.nonzero(geometry.paired & (gaps < within))):
        body, other = geometry.gripper[i], geometry.others[j]
        result = coal.DistanceResult()
        d = coal.distance(body.shape, _coal_transform(g_poses[i]), other.shape, _coal_transform(o_poses[j]),
                          request, result)
        found.append(PairDistance(body.name, other.name, float(d), np.array(result.getNearestPoint1()),
                                  -np.asarray(result.normal, dtype=float)))
    return found


def point_jacobian(arm, joint: int, p_world) -> np.ndarray:
    """3x6 world-frame translation Jacobian of the world point ``p_world`` taken as fixed to ``joint``:
    ``v_p = v_O + omega x p`` from Pinocchio's WORLD joint Jacobian (in the arm base frame), rotated to the world."""
    J = pin.getJointJacobian(arm.model, arm.data, joint, pin.WORLD)
    R, t = arm.T_world_base[:3, :3], arm.T_world_base[:3, 3]
    p = R.T @ (np.asarray(p_world, dtype=float) - t)
    px, py, pz = p
    skew_p = np.array([[0.0, -pz, py], [pz, 0.0, -px], [-py, px, 0.0]])
    return R @ (J[:3] - skew_p @ J[3:])


class CollisionTerm:
    """``k_collision sum max(d_safe - d, 0)^2`` over the pairs above."""

    name = "collision"
    parameters = ("d_safe", "k_collision")

    def __init__(self, d_safe, k_collision):
        self.d_safe, self.k = float(d_safe), float(k_collision)
        if not self.d_safe > 0:
            raise ValueError(f"d_safe must be > 0 m, got {self.d_safe}")
        if not self.k >= 0:
            raise ValueError(f"k_collision must be >= 0, got {self.k}")
        self._geometry = None

    def geometry(self, cfg) -> CellGeometry:
        if self._geometry is None or self._geometry_of is not cfg.kinematics:
            self._geometry, self._geometry_of = CellGeometry(cfg.kinematics), cfg.kinematics
        return self._geometry

    def value_and_gradient(self, cfg) -> tuple[float, np.ndarray]:
        geometry = self.geometry(cfg)
        H, grad = 0.0, np.zeros(6)
        arm = None
        joint_of = {b.name: b.joint for b in geometry.gripper}
        for pair in pair_distances(cfg, geometry, within=self.d_safe):
            deficit = self.d_safe - pair.distance
            if not deficit > 0.0:
                continue
            arm = arm or cfg.gripper_arm()
            H += self.k * deficit * deficit
            grad -= 2.0 * self.k * deficit * (pair.normal @ point_jacobian(arm, joint_of[pair.gripper_body], pair.point))
        return H, grad


def minimum_distance(cfg, geometry: CellGeometry, other: str) -> float:
    """Smallest signed distance of the gripper arm to ``other`` ('table', 'object' or 'camera_arm') over the
    term's pairs (no pruning)."""
    names = {"table": ("table",), "object": ("object",), "camera_arm": tuple(b.name for b in geometry.camera)}
    if other not in names:
        raise ValueError(f"other must be one of {list(names)}, got {other!r}")
    return min(p.distance for p in pair_distances(cfg, geometry) if p.other_body in names[other])
