"""Adept Viper S850: ViSP's standard-DH table, limits, the reference DH forward kinematics, and a URDF
generator (docs/design.md §4). ``python -m telecosim.models.viper850`` rewrites ``models/viper850.urdf``.

Standard DH: ``^{i-1}T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` with ``theta_i = q_i + offset_i``;
joint i turns about ``z_{i-1}``. At q = 0 the arm points straight up: frame 6 has the base orientation and
the tool changer (ViSP's Viper850 end-effector, ``d6 = 0.080 + 0.1016``) is at (0.35, 0, 0.9216).

URDF layout. A URDF link frame is the frame of the joint that moves it, so a link cannot both be DH frame
i and turn about ``z_{i-1}``. Each DH factor is therefore split as
``Rz(offset_i) · Rz(q_i) · C_i`` with the constant ``C_i = Tz(d_i) Tx(a_i) Rx(alpha_i)``:

- joint i: origin ``C_{i-1} Rz(offset_i)`` in link i-1 (``C_0 = I``), revolute about its local z;
- link i frame = ``F_{i-1} Rz(theta_i)`` = (DH frame i) · ``C_i^-1``: origin on joint axis i, z = axis i.

Row 6 has a = d = alpha = 0, so ``link6`` *is* DH frame 6. Fixed tool frames (URDF links on fixed joints):

- ``flange``: DH frame 6 translated by ``FLANGE_OFFSET`` = 0.080 m along z6;
- ``tool_changer``: flange + ``TOOL_CHANGER_OFFSET`` = 0.1016 m along z6 (ViSP's Viper850 frame "e");
- ``gripper_tcp``: tool changer + ``GRIPPER_TCP_OFFSET`` = 0.12 m along z6, same axes, so Z_G = z6 is the
  approach axis (0.12 m: a generic parallel gripper's fingertip centre; our choice, not ViSP's);
- ``camera_optical``: at the tool changer, rotated by ``Rz(-pi/2)``: Z_C = z6 (optical axis), X_C = -y6,
  Y_C = +x6; X_C is image-right and Y_C image-down (pinhole convention, u = px X/Z + u0). The rotation is
  ViSP's default Viper850 camera eMc (rz = -90.8 deg, rx, ry ~ 1 deg) rounded; its 4.6 cm lateral offset
  is dropped, so the optical centre is on the tool axis.

One URDF carries both tool frames; the gripper arm uses ``gripper_tcp`` and the camera arm
``camera_optical``. Masses are those of docs/design.md §4; inertias are APPROXIMATE (solid box/cylinder of that mass, the
same shape as the visual); effort limits are order-of-magnitude placeholders, not datasheet values (at
least 2.5x this model's worst static gravity torques, about 113 and 34 N m on joints 2 and 3). Tool-frame
links and the welded base carry a negligible placeholder inertia (``_NEGLIGIBLE_MASS``) because DART gives
a link without ``<inertial>`` a default 1 kg. ViSP's joint 5/6 coupling constant c56 is not part of the DH
product and is not modelled. ViSP's simulator limits are narrower except joint 3's lower one (-40 < -29).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from telecosim.models.poses import homogeneous

URDF_PATH = Path(__file__).with_suffix(".urdf")
GRIPPER_FRAME = "gripper_tcp"     # the tool frame of the gripper arm
CAMERA_FRAME = "camera_optical"   # the tool frame of the camera arm

# Standard DH rows (a [m], d [m], alpha [rad], theta offset [rad]), exactly as docs/design.md §4.
DH_TABLE = np.array(
    [
        [0.075, 0.335, -np.pi / 2, 0.0],
        [0.365, 0.0, 0.0, 0.0],
        [0.090, 0.0, -np.pi / 2, -np.pi],
        [0.0, 0.405, np.pi / 2, 0.0],
        [0.0, 0.0, -np.pi / 2, 0.0],
        [0.0, 0.0, 0.0, -np.pi],
    ]
)
FLANGE_OFFSET = 0.080
TOOL_CHANGER_OFFSET = 0.1016
END_EFFECTOR_OFFSET = FLANGE_OFFSET + TOOL_CHANGER_OFFSET  # ViSP's Viper850 d6 (frame 6 -> tool changer)
GRIPPER_TCP_OFFSET = 0.12

# Rows [min; max] in degrees.
JOINT_LIMITS_DEG = np.array(
    [[-170.0, -190.0, -29.0, -190.0, -120.0, -360.0], [170.0, 45.0, 256.0, 190.0, 120.0, 360.0]]
)
SIMULATOR_LIMITS_DEG = np.array(
    [[-50.0, -135.0, -40.0, -190.0, -110.0, -184.0], [50.0, -40.0, 215.0, 190.0, 110.0, 184.0]]
)
SPEED_LIMITS_DEG_S = np.array([250.0, 250.0, 250.0, 375.0, 375.0, 600.0])
EFFORT_LIMITS_NM = np.array([300.0, 300.0, 150.0, 40.0, 40.0, 20.0])
LINK_MASSES = np.array([10.1, 8.0, 7.8, 6.8, 2.7, 0.6])
for _table in (DH_TABLE, JOINT_LIMITS_DEG, SIMULATOR_LIMITS_DEG, SPEED_LIMITS_DEG_S, EFFORT_LIMITS_NM, LINK_MASSES):
    _table.setflags(write=False)  # shared constants: fail loudly rather than be edited in place

JOINT_NAMES = tuple(f"joint{i}" for i in range(1, 7))
LINK_NAMES = ("base_link",) + tuple(f"link{i}" for i in range(1, 7))
TOOL_FRAMES = ("flange", "tool_changer", "gripper_tcp", "camera_optical")

# Approximate link shapes in the link frame, axes aligned with it: (kind, dims, xyz of centre). Box dims =
# (x, y, z) sizes, cylinder dims = (radius, length) along z. Used for both the visual and the inertia.
_LINK_SHAPES = (
    ("cylinder", (0.10, 0.30), (0.03, 0.0, 0.19)),  # column, base to shoulder
    ("box", (0.365, 0.10, 0.12), (0.1825, 0.0, 0.0)),  # upper arm along x (a2)
    ("box", (0.14, 0.16, 0.12), (0.045, 0.05, 0.0)),  # elbow housing (a3, start of z3 = +y)
    ("cylinder", (0.05, 0.30), (0.0, 0.0, 0.22)),  # forearm along z (d4)
    ("cylinder", (0.045, 0.10), (0.0, 0.0, 0.0)),  # wrist housing on axis 5
    ("cylinder", (0.035, FLANGE_OFFSET), (0.0, 0.0, FLANGE_OFFSET / 2)),  # wrist to flange
)
_NEGLIGIBLE_MASS = 1e-3
_NEGLIGIBLE_INERTIA = 1e-8


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def dh_transform(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """One standard-DH factor ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``."""
    return homogeneous(rot_z(theta)) @ homogeneous(p=(a, 0.0, d)) @ homogeneous(rot_x(alpha))


def _constant_part(i: int) -> np.ndarray:
    """``C_i = Tz(d_i) Tx(a_i) Rx(alpha_i)`` for row i (1-based); ``C_0 = I``."""
    if i == 0:
        return np.eye(4)
    a, d, alpha, _ = DH_TABLE[i - 1]
    return dh_transform(a, d, alpha, 0.0)


def dh_frames(q) -> list[np.ndarray]:
    """Base-frame poses of DH frames 0..6 (7 matrices) at joint angles q [rad]."""
    frames = [np.eye(4)]
    for (a, d, alpha, offset), qi in zip(DH_TABLE, np.asarray(q, dtype=float)):
        frames.append(frames[-1] @ dh_transform(a, d, alpha, qi + offset))
    return frames


def dh_forward(q, d_tool: float = 0.0) -> np.ndarray:
    """Reference forward kinematics: base pose of DH frame 6, translated by ``d_tool`` along z6.

    ``d_tool = END_EFFECTOR_OFFSET`` gives ViSP's Viper850 fMe (tool changer); at q = 0 its origin is
    (0.35, 0, 0.9216).
    """
    return dh_frames(q)[-1] @ homogeneous(p=(0.0, 0.0, d_tool))


CAMERA_IN_TOOL_CHANGER = homogeneous(rot_z(-np.pi / 2))  # X_C = -y6, Y_C = x6, Z_C = z6 (module docstring)


def link_frame_in_dh(i: int) -> np.ndarray:
    """Pose of URDF ``link{i}`` in DH frame i: ``C_i^-1`` (identity for link6)."""
    return np.linalg.inv(_constant_part(i))


# --------------------------------------------------------------------------------------------- URDF


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw of R = Rz(yaw) Ry(pitch) Rx(roll) (no gimbal lock occurs for this table)."""
    return (
        float(np.arctan2(R[2, 1], R[2, 2])),
        float(np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))),
        float(np.arctan2(R[1, 0], R[0, 0])),
    )


def _num(x: float) -> str:
    """Exact (round-trip) decimal, so the URDF FK matches the DH product; float dust like 1e-16 -> 0."""
    x = float(x)
    return "0" if abs(x) < 1e-12 else repr(x)


def _origin(T: np.ndarray) -> str:
    xyz = " ".join(_num(v) for v in T[:3, 3])
    rpy = " ".join(_num(v) for v in _rpy(T[:3, :3]))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def _shape_inertia(kind: str, dims, mass: float) -> np.ndarray:
    """Principal inertia of a solid box (sizes x, y, z) or cylinder (radius, length along z) at its COM."""
    if kind == "box":
        x, y, z = dims
        return mass / 12.0 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])
    r, length = dims
    side = mass * (3 * r * r + length * length) / 12.0
    return np.array([side, side, mass * r * r / 2.0])


def _geometry(kind: str, dims) -> str:
    if kind == "box":
        return f'<box size="{" ".join(_num(v) for v in dims)}"/>'
    return f'<cylinder radius="{_num(dims[0])}" length="{_num(dims[1])}"/>'


def _inertial(mass: float, diag, origin: str = '<origin xyz="0 0 0" rpy="0 0 0"/>') -> str:
    ixx, iyy, izz = (f"{v:.9g}" for v in diag)  # approximate anyway: 9 digits
    return (
        f"    <inertial>\n      {origin}\n      <mass value=\"{_num(mass)}\"/>\n"
        f'      <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>\n    </inertial>\n'
    )


def _placeholder_link(name: str, visual: str = "") -> str:
    inertia = _inertial(_NEGLIGIBLE_MASS, [_NEGLIGIBLE_INERTIA] * 3)
    return f'  <link name="{name}">\n{inertia}{visual}  </link>\n'


def _arm_link(i: int) -> str:
    kind, dims, xyz = _LINK_SHAPES[i - 1]
    origin = f'<origin xyz="{" ".join(_num(v) for v in xyz)}" rpy="0 0 0"/>'
    visual = (
        f'    <visual>\n      {origin}\n      <geometry>{_geometry(kind, dims)}</geometry>\n'
        f'      <material name="viper_grey"/>\n    </visual>\n'
    )
    inertial = _inertial(LINK_MASSES[i - 1], _shape_inertia(kind, dims, LINK_MASSES[i - 1]), origin)
    return f'  <link name="link{i}">\n{inertial}{visual}  </link>\n'


def _joint(name: str, kind: str, parent: str, child: str, T: np.ndarray, extra: str = "") -> str:
    return (
        f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
        f"    {_origin(T)}\n{extra}  </joint>\n"
    )


def urdf_string() -> str:
    """The Viper S850 URDF (see the module docstring for the frame layout)."""
    lower, upper = np.deg2rad(JOINT_LIMITS_DEG)
    speed = np.deg2rad(SPEED_LIMITS_DEG_S)
    base_visual = (
        '    <visual>\n      <origin xyz="0 0 0.05" rpy="0 0 0"/>\n'
        '      <geometry><cylinder radius="0.11" length="0.1"/></geometry>\n'
        '      <material name="viper_grey"/>\n    </visual>\n'
    )
    changer_visual = (
        f'    <visual>\n      <origin xyz="0 0 {_num(TOOL_CHANGER_OFFSET / 2)}" rpy="0 0 0"/>\n'
        f'      <geometry><cylinder radius="0.03" length="{_num(TOOL_CHANGER_OFFSET)}"/></geometry>\n'
        '      <material name="tool_dark"/>\n    </visual>\n'
    )
    parts = [
        '<?xml version="1.0"?>\n',
        "<!-- GENERATED by `python -m telecosim.models.viper850` from the standard-DH table of ViSP's Viper850\n"
        "     (docs/design.md §4). Do not edit by hand. Inertias and efforts are approximate. -->\n",
        '<robot name="viper850">\n',
        '  <material name="viper_grey"><color rgba="0.85 0.85 0.85 1"/></material>\n',
        '  <material name="tool_dark"><color rgba="0.2 0.2 0.2 1"/></material>\n',
        _placeholder_link("base_link", base_visual),
    ]
    for i in range(1, 7):
        limit = (
            f'    <axis xyz="0 0 1"/>\n    <limit lower="{_num(lower[i - 1])}" upper="{_num(upper[i - 1])}" '
            f'effort="{_num(EFFORT_LIMITS_NM[i - 1])}" velocity="{_num(speed[i - 1])}"/>\n'
        )
        origin = _constant_part(i - 1) @ homogeneous(rot_z(DH_TABLE[i - 1, 3]))
        parts.append(_joint(f"joint{i}", "revolute", LINK_NAMES[i - 1], f"link{i}", origin, limit))
        parts.append(_arm_link(i))
    tool_joints = (
        ("flange", "link6", _constant_part(6) @ homogeneous(p=(0.0, 0.0, FLANGE_OFFSET))),
        ("tool_changer", "flange", homogeneous(p=(0.0, 0.0, TOOL_CHANGER_OFFSET))),
        ("gripper_tcp", "tool_changer", homogeneous(p=(0.0, 0.0, GRIPPER_TCP_OFFSET))),
        ("camera_optical", "tool_changer", CAMERA_IN_TOOL_CHANGER),
    )
    for child, parent, T in tool_joints:
        parts.append(_joint(f"{child}_joint", "fixed", parent, child, T))
        parts.append(_placeholder_link(child, changer_visual if child == "flange" else ""))
    parts.append("</robot>\n")
    return "".join(parts)


def write_urdf(path=URDF_PATH) -> Path:
    """Write :func:`urdf_string` to ``path`` (default: ``models/viper850.urdf``) and return the path."""
    path = Path(path)
    path.write_text(urdf_string(), encoding="utf-8")
    return path


if __name__ == "__main__":
    print(write_urdf(sys.argv[1] if len(sys.argv) > 1 else URDF_PATH))
