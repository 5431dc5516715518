"""The fiducial markers, once: which ArUco dictionary, their ids and sizes, and where they sit on the gripper
and the object (the marker layouts), with each body's hull box (numpy only).

Used by the pose measurement (:mod:`telecosim.models.vision`), the renderer (:mod:`telecosim.models.render`), the image-based
detection (:mod:`telecosim.models.marker_detection`) and the cell (:mod:`telecosim.models.cell`, the object's size).

Conventions
-----------
- Marker frame (OpenCV ArUco / ``SOLVEPNP_IPPE_SQUARE``): centre at the origin, x to the marker's right,
  y to its top, z = outward normal (towards a viewer who reads it). Corners of a marker of side L, in this
  order: 0 top-left (-L/2, L/2, 0), 1 top-right (L/2, L/2, 0), 2 bottom-right (L/2, -L/2, 0),
  3 bottom-left (-L/2, -L/2, 0) -- the order ``cv2.aruco`` reports detected corners in.
- A marker of the ``DICT_4X4_50`` dictionary is 6 x 6 cells: 4 x 4 data cells inside a one-cell black
  border; its size is the side of that black square.
- Poses are 4x4 homogeneous ``T_a_b`` (frame b in frame a: ``p_a = T_a_b p_b``).

Layouts (:func:`gripper_layout`, :func:`object_layout`):

- gripper: body frame = the TCP frame ``gripper_tcp`` of ``telecosim.models.viper850`` (the point the paper calls the
  gripper position, Z_G = approach axis). The gripper housing is an 8 x 8 x 6 cm box (x, y, z) whose
  centre is 9 cm back along -Z_G (the box spans z in [-0.12, -0.06], i.e. it sits on the tool changer,
  which is ``GRIPPER_TCP_OFFSET`` = 0.12 m behind the TCP; the fingers fill the last 6 cm). One 4.5 cm
  marker on each of its four side faces (+X, +Y, -X, -Y: ids 0, 1, 2, 3), marker top towards the flange.
- object: a 6 cm cube, body frame at its centre; one 4.5 cm marker on each face except the bottom (-Z, on
  the table): +X, +Y, -X, -Y, +Z = ids 10, 11, 12, 13, 14. Side markers' top = +Z_O; top marker's top = +Y_O.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from telecosim.models.poses import homogeneous, inverse, transform_points

ARUCO_DICTIONARY = "DICT_4X4_50"  # cv2.aruco.DICT_4X4_50; ids must be < 50
MARKER_BITS = 4  # DICT_4X4_50: 4 x 4 data cells ...
MARKER_CELLS = MARKER_BITS + 2  # ... inside a one-cell black border: a marker is 6 x 6 cells
MARKER_SIZE = 0.045  # [m] black-square side of every marker (a white border of >= 7.5 mm remains on a face)

# When the vision counts a marker as seen (telecosim.models.vision.marker_visibility; the visual-quality cue scales its
# deficits to these): every corner in front of the camera by NEAR, inside the image by VISIBLE_MARGIN_PX,
# and the marker's normal within MAX_VIEW_ANGLE_DEG of the ray to it.
NEAR = 0.05  # [m]
VISIBLE_MARGIN_PX = 4.0
MAX_VIEW_ANGLE_DEG = 80.0

GRIPPER_BODY_SIZE = (0.08, 0.08, 0.06)  # [m] housing box along X_G, Y_G, Z_G
GRIPPER_BODY_CENTER_IN_TCP = (0.0, 0.0, -0.09)  # [m] box centre, back along -Z_G towards the flange
GRIPPER_MARKER_IDS = (0, 1, 2, 3)  # faces +X, +Y, -X, -Y

OBJECT_CUBE_SIZE = 0.06  # [m]
OBJECT_MARKER_IDS = (10, 11, 12, 13, 14)  # faces +X, +Y, -X, -Y, +Z


def marker_corners(size: float) -> np.ndarray:
    """(4, 3) corners of a square marker in its own frame, ArUco order TL, TR, BR, BL (z = 0)."""
    h = 0.5 * size
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


@dataclass(frozen=True, eq=False)
class Marker:
    """A square fiducial: ArUco ``id``, black-square side ``size`` [m], pose ``T_body_marker`` on its body
    (marker frame: x right, y up, z outward normal)."""

    id: int
    size: float
    T_body_marker: np.ndarray

    def __post_init__(self):
        T = np.array(self.T_body_marker, dtype=float)
        T.setflags(write=False)
        object.__setattr__(self, "T_body_marker", T)
        # constant derived arrays, computed once (read-only; the properties below hand out copies)
        cm = marker_corners(self.size)
        cb = transform_points(T, cm)
        Ti = inverse(T)
        for a in (cm, cb, Ti):
            a.setflags(write=False)
        object.__setattr__(self, "_corners_marker", cm)
        object.__setattr__(self, "_corners_body", cb)
        object.__setattr__(self, "_T_marker_body", Ti)

    @property
    def corners_marker(self) -> np.ndarray:
        return self._corners_marker.copy()

    @property
    def corners_body(self) -> np.ndarray:
        """(4, 3) corners in the body frame, ArUco order."""
        return self._corners_body.copy()

    @property
    def normal_body(self) -> np.ndarray:
        return self.T_body_marker[:3, 2].copy()


@dataclass(frozen=True, eq=False)
class Box:
    """An oriented box (the body's hull, used as an occluder): centre pose ``T_body_box``, half extents."""

    T_body_box: np.ndarray
    half_extents: tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class MarkerLayout:
    """The markers of one rigid body, in the body frame, plus an optional hull box."""

    name: str
    markers: tuple[Marker, ...]
    hull: Box | None = None
    _by_id: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        by_id = {m.id: m for m in self.markers}
        if len(by_id) != len(self.markers):
            raise ValueError(f"layout {self.name!r}: duplicate marker ids")
        object.__setattr__(self, "_by_id", by_id)

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(m.id for m in self.markers)

    def __contains__(self, marker_id) -> bool:
        return marker_id in self._by_id

    def marker(self, marker_id: int) -> Marker:
        return self._by_id[marker_id]


def face_marker_pose(normal, up, center) -> np.ndarray:
    """``T_body_marker`` of a marker with outward normal ``normal`` (marker z), top direction ``up``
    (marker y) and centre ``center``, all in the body frame."""
    z = np.asarray(normal, dtype=float)
    z = z / np.linalg.norm(z)
    y = np.asarray(up, dtype=float)
    y = y - (y @ z) * z
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    return homogeneous(np.column_stack([x, y, z]), center)


def _box_face_markers(center, size, faces, ids, marker_size) -> tuple[Marker, ...]:
    """Markers centred on faces of an axis-aligned box; faces = [(normal, up), ...]."""
    center, half = np.asarray(center, dtype=float), 0.5 * np.asarray(size, dtype=float)
    markers = []
    for (normal, up), marker_id in zip(faces, ids, strict=True):
        n = np.asarray(normal, dtype=float)
        markers.append(Marker(marker_id, marker_size, face_marker_pose(n, up, center + n * half)))
    return tuple(markers)


_EX, _EY, _EZ = np.eye(3)


def gripper_layout(marker_size: float = MARKER_SIZE) -> MarkerLayout:
    """Gripper markers in the TCP frame: ids 0-3 on the +X, +Y, -X, -Y faces of the 8 x 8 x 6 cm housing
    centred 9 cm behind the TCP (along -Z_G); each marker's top points to the flange (-Z_G)."""
    faces = [(_EX, -_EZ), (_EY, -_EZ), (-_EX, -_EZ), (-_EY, -_EZ)]
    markers = _box_face_markers(GRIPPER_BODY_CENTER_IN_TCP, GRIPPER_BODY_SIZE, faces, GRIPPER_MARKER_IDS, marker_size)
    hull = Box(homogeneous(np.eye(3), GRIPPER_BODY_CENTER_IN_TCP), tuple(0.5 * np.asarray(GRIPPER_BODY_SIZE)))
    return MarkerLayout("gripper", markers, hull)


def object_layout(marker_size: float = MARKER_SIZE, cube_size: float = OBJECT_CUBE_SIZE) -> MarkerLayout:
    """Object markers on a cube centred at the body frame: ids 10-14 on the +X, +Y, -X, -Y, +Z faces
    (none on the bottom, it rests on the table)."""
    faces = [(_EX, _EZ), (_EY, _EZ), (-_EX, _EZ), (-_EY, _EZ), (_EZ, _EY)]
    markers = _box_face_markers(np.zeros(3), (cube_size,) * 3, faces, OBJECT_MARKER_IDS, marker_size)
    return MarkerLayout("object", markers, Box(np.eye(4), (0.5 * cube_size,) * 3))
