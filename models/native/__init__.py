"""The robot controllers' per-step maths at native speed: ``robot_maths.cpp`` through ctypes.

One native call per control step does the LOCAL Jacobian (Pinocchio's compiled algorithms, on a model built
from :class:`~telecosim.models.kinematics.ArmKinematics`' joint placements: the same numbers, no URDF parser),
the law (the gripper twist (4) from its cached parts, or the corrected camera law (6) with the joint-centring
term), the damped inverse of (10) and the uniform speed scale. The pose terms (functions of the pose estimates
alone, which change at the camera's rate) stay the Python ones of :mod:`telecosim.models.shared_control`.

Not bit for bit with the Python path: the SVD is Eigen's Jacobi SVD where numpy calls LAPACK, and the small
products are Eigen's where numpy calls OpenBLAS; the Jacobian is. The outputs agree within ``TOLERANCE``
(tests/models/test_native_maths.py); the units' ``native_maths`` parameter switches back to the Python path.

The library is built by ``telecosim build`` (fmus/builder/native_maths.py) into ``<build>/native/`` and
bundled beside this file in every Python FMU; :func:`library` takes the one beside this file, else the
build's, and refuses one built from another ``robot_maths.cpp`` than the one here (stale) or any that does
not load (:class:`NativeMathsUnavailable`: the units then run the Python path and say so).
"""
from __future__ import annotations

import ctypes
import functools
import hashlib
from pathlib import Path

import numpy as np

from telecosim.models.shared_control import MU_MAX, SINGULAR_EPS

LIBRARY = "libtelecosim_robot_maths.so"
SOURCE = Path(__file__).resolve().with_name("robot_maths.cpp")
#: |native - Python| bound on the controllers' outputs (rad/s, m/s, rad/s), declared for the switch; measured
#: ~1e-13 on recorded and random (near-singular) inputs (benchmarks/controller_step.py --native --check), and
#: ~5e-14 on every recorded signal of 3 s of experiment 1 in closed loop (goldens unchanged at 1e-9).
TOLERANCE = 1e-9
_AXES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}

_p = ctypes.c_void_p


class NativeMathsUnavailable(RuntimeError):
    """The native library cannot be used here; the message says why."""


class _GripperIO(ctypes.Structure):
    _fields_ = [(name, _p) for name in ("q", "lambda_", "terms", "qd_limit", "qd", "v", "w", "scale")]


class _CameraIO(ctypes.Structure):
    _fields_ = ([(name, _p) for name in ("q", "v_G", "terms", "p_d", "q_rest", "qd_limit")]
                + [("k_C", ctypes.c_double), ("k_rest", ctypes.c_double),
                   ("compensate_gripper", ctypes.c_int), ("use_rest", ctypes.c_int)]
                + [(name, _p) for name in ("qd", "v", "w", "scale")])


def source_digest() -> str:
    """SHA-256 of robot_maths.cpp: compiled into the library (``tc_source_digest``), checked at load."""
    return hashlib.sha256(SOURCE.read_bytes()).hexdigest()


def candidates() -> list[Path]:
    """Where the library is looked for, in order: beside this file (inside an FMU), the build folder."""
    bundled = SOURCE.with_name(LIBRARY)
    if bundled.is_file():
        return [bundled]
    # lazy: telecosim.paths is not in a Python FMU's bundle, whose library is beside this file
    from telecosim import paths
    return [bundled, paths.build_dir() / "native" / LIBRARY]


@functools.cache
def library() -> ctypes.CDLL:
    """The loaded library (once per process), or :class:`NativeMathsUnavailable`."""
    # lazy (the units import pinocchio already): the library's libpinocchio_default.so is the one it loads
    import pinocchio  # noqa: F401
    found = [p for p in candidates() if p.is_file()]
    if not found:
        raise NativeMathsUnavailable(f"{LIBRARY} not built (looked in {', '.join(map(str, candidates()))}): "
                                     f"run `telecosim build`")
    try:
        lib = ctypes.CDLL(str(found[0]))
    except OSError as e:
        raise NativeMathsUnavailable(f"{found[0]} does not load: {e}") from None
    digest = getattr(lib, "tc_source_digest", None)       # None: not this library at all
    if digest is not None:
        digest.restype = ctypes.c_char_p
    if digest is None or digest().decode() != source_digest():
        raise NativeMathsUnavailable(f"{found[0]} was built from another {SOURCE.name} (stale): run `telecosim build`")
    lib.tc_last_error.restype = ctypes.c_char_p
    lib.tc_arm_new.restype = _p
    lib.tc_arm_new.argtypes = [ctypes.c_int, _p, _p, _p, ctypes.c_int, _p, ctypes.c_double, ctypes.c_double]
    lib.tc_arm_free.argtypes = [_p]
    lib.tc_gripper_step.argtypes = lib.tc_camera_step.argtypes = [_p, _p]
    lib.tc_arm_jacobian.argtypes = [_p, _p, _p]
    lib.tc_arm_joint_velocities.argtypes = [_p, _p, _p, _p]
    return lib


def _ptr(array: np.ndarray) -> int:
    if array.dtype != np.float64 or not array.flags.c_contiguous:
        raise TypeError("native maths: buffers must be C-contiguous float64 arrays")
    return array.ctypes.data


def _check(lib, rc: int, what: str) -> None:
    if rc != 0:
        raise RuntimeError(f"native maths, {what}: {lib.tc_last_error().decode()}")


class NativeArm:
    """The Pinocchio model of ``kinematics`` (an ArmKinematics) in the library, with one tool ``frame``."""

    def __init__(self, kinematics, frame: str, damping: float, eps: float):
        self._lib = lib = library()
        axes, parents, placements, frame_parent, frame_placement = kinematics.joint_table(frame)
        unknown = sorted(set(axes) - set(_AXES))
        if unknown:
            raise NativeMathsUnavailable(f"joints of type {', '.join(unknown)}: the native model has revolute "
                                         f"X/Y/Z joints only")
        self._buffers = (np.array([_AXES[a] for a in axes], dtype=np.int32), np.array(parents, dtype=np.int32),
                         np.ascontiguousarray(placements, dtype=float), np.ascontiguousarray(frame_placement, dtype=float))
        a, p, m, f = self._buffers
        self.handle = lib.tc_arm_new(len(axes), a.ctypes.data, p.ctypes.data, m.ctypes.data, frame_parent,
                                     f.ctypes.data, damping, eps)
        if not self.handle:
            raise NativeMathsUnavailable(f"the native arm model: {lib.tc_last_error().decode()}")

    def __del__(self):
        if getattr(self, "handle", None):
            self._lib.tc_arm_free(self.handle)

    def jacobian_local(self, q) -> np.ndarray:
        """The frame's LOCAL Jacobian at q (6x6), as ArmKinematics.jacobian_local."""
        q, J = np.ascontiguousarray(q, dtype=float), np.empty((6, 6))
        _check(self._lib, self._lib.tc_arm_jacobian(self.handle, _ptr(q), _ptr(J)), "jacobian")
        return J

    def joint_velocities(self, q, twist) -> np.ndarray:
        """``shared_control.joint_velocities(J(q), twist)`` natively."""
        q, twist, qd = np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(twist, dtype=float), np.empty(6)
        _check(self._lib, self._lib.tc_arm_joint_velocities(self.handle, _ptr(q), _ptr(twist), _ptr(qd)),
               "joint velocities")
        return qd



def arm_or_warn(kinematics, frame: str, warn) -> NativeArm | None:
    """The native arm of a controller unit with shared_control's damping, or None (the Python path runs) after
    ``warn`` said why the library cannot be used."""
    try:
        return NativeArm(kinematics, frame, MU_MAX, SINGULAR_EPS)
    except NativeMathsUnavailable as e:
        warn(f"native_maths: {e}; the Python path runs")
        return None

class GripperStep:
    """One native call per GripperController step, on the unit's own arrays (fixed for its lifetime):
    ``terms`` takes k_G L_s^+ s_d and N (5) whenever the pose estimates change (:meth:`set_terms`)."""

    def __init__(self, arm: NativeArm, q, lam, qd_limit, qd_out, v_out, w_out):
        self._arm, self._lib = arm, arm._lib
        self.terms, self.scale = np.zeros(6 + 24), np.zeros(1)
        self._keep = (q, lam, qd_limit, qd_out, v_out, w_out)
        self._io = _GripperIO(*map(_ptr, (q, lam, self.terms, qd_limit, qd_out, v_out, w_out, self.scale)))
        self._args = (arm.handle, ctypes.byref(self._io))

    def set_terms(self, primary, N) -> None:
        self.terms[:6], self.terms[6:] = primary, np.asarray(N).ravel()

    def __call__(self) -> float:
        """Writes qd_G, v_G, w_G; returns the speed scale."""
        _check(self._lib, self._lib.tc_gripper_step(*self._args), "gripper step")
        return self.scale[0]


class CameraStep:
    """One native call per CameraController step (null_objective 0), on the unit's own arrays: ``terms``
    takes ^C R_G, L[2:, :3], p, L^+ and I - L^+ L whenever the pose estimates change (:meth:`set_terms`)."""

    def __init__(self, arm: NativeArm, q, v_G, p_d, q_rest, qd_limit, k_C, k_rest, compensate_gripper,
                 qd_out, v_out, w_out):
        self._arm, self._lib = arm, arm._lib
        self.terms, self.scale = np.zeros(9 + 6 + 4 + 24 + 36), np.zeros(1)
        self._keep = (q, v_G, p_d, q_rest, qd_limit, qd_out, v_out, w_out)
        self._io = _CameraIO(*map(_ptr, (q, v_G, self.terms, p_d, q_rest, qd_limit)), float(k_C), float(k_rest),
                             int(bool(compensate_gripper)), 0, *map(_ptr, (qd_out, v_out, w_out, self.scale)))
        self._args = (arm.handle, ctypes.byref(self._io))

    def set_terms(self, cR_G, L, p, L_pinv, projector) -> None:
        """The pose terms; ``projector`` None: no joint-centring term (k_rest = 0)."""
        t = self.terms
        t[:9], t[9:15], t[15:19], t[19:43] = np.asarray(cR_G).ravel(), np.asarray(L)[2:, :3].ravel(), p, \
            np.asarray(L_pinv).ravel()
        self._io.use_rest = projector is not None
        if projector is not None:
            t[43:] = np.asarray(projector).ravel()

    def __call__(self) -> float:
        """Writes qd_C, v_C, w_C; returns the speed scale."""
        _check(self._lib, self._lib.tc_camera_step(*self._args), "camera step")
        return self.scale[0]
