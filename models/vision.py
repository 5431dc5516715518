"""Marker-based pose measurement of the gripper and the object in the camera frame (paper Sect. II, IV).

The paper reconstructs ^C T_G and ^C T_O at 30 Hz from segmented fiducial markers (ViSP model-based
tracker). Here each body carries square ArUco-style markers (dictionary ``DICT_4X4_50``) at known poses,
and the pose of a body is estimated by PnP from the pixel corners of all its markers seen in one frame.

Two halves, joined by one interface, ``corners_by_id: dict[int, (4, 2) array]`` (pixel corners per marker,
in the ArUco order below):

- *corner sources*: :class:`ProjectedCornerVision` projects the visible markers' corners of the true poses
  and adds Gaussian pixel noise (this module); :class:`telecosim.models.marker_detection.RenderedMarkerVision`
  renders an image and detects the same dict in it with ``cv2.aruco``;
- *estimation*: :class:`MarkerPoseEstimator` (one per body) turns the dict into a :class:`PoseMeasurement`.

Conventions
-----------
- Camera (:mod:`telecosim.models.camera`): Z_C optical axis, X_C image-right, Y_C image-down; pinhole
  ``u = px X/Z + u0``, ``v = py Y/Z + v0``, no distortion; integer pixel coordinates are pixel centres.
- Markers and layouts (:mod:`telecosim.models.markers`): marker frame x right, y up, z outward normal; corners in
  the ArUco order TL, TR, BR, BL; gripper ids 0-3 on the four sides of its housing, object ids 10-14 on
  the five upper faces of its cube, all 4.5 cm.
- Poses (:mod:`telecosim.models.poses`) are 4x4 homogeneous ``T_a_b`` (frame b in frame a: ``p_a = T_a_b p_b``).

Visibility of a marker (all must hold, :func:`marker_visibility`): every corner at depth Z > ``near``;
the marker faces the camera, ``n . r < -cos(max_view_angle)`` with n the outward normal and r the unit ray
from the optical centre to the marker centre (80 deg by default); every corner inside the image by
``margin_px``. :class:`ProjectedCornerVision` optionally also drops a marker whose corners or centre are
hidden behind the *other* body's box (gripper in front of the object and vice versa); self-occlusion of a
convex body is already covered by the facing test. The arms themselves are not occluders here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from telecosim.models import markers
from telecosim.models.camera import CameraIntrinsics, project
from telecosim.models.lazy import lazy_module
from telecosim.models.markers import (ARUCO_DICTIONARY, GRIPPER_BODY_CENTER_IN_TCP, GRIPPER_BODY_SIZE,
                                      GRIPPER_MARKER_IDS, MARKER_SIZE, OBJECT_CUBE_SIZE, OBJECT_MARKER_IDS, Box,
                                      Marker, MarkerLayout, face_marker_pose, gripper_layout, marker_corners,
                                      object_layout)
from telecosim.models.poses import homogeneous, inverse, pose_error, rotation_angle, transform_points

cv2 = lazy_module("cv2")   # imported on first use (models/lazy.py)

# Re-exported from telecosim.models.camera, telecosim.models.markers and telecosim.models.poses, where they are defined (``V.project``,
# ``V.gripper_layout``, ... keep working).
__all__ = [
    "ARUCO_DICTIONARY", "MARKER_SIZE", "GRIPPER_BODY_SIZE", "GRIPPER_BODY_CENTER_IN_TCP", "GRIPPER_MARKER_IDS",
    "OBJECT_CUBE_SIZE", "OBJECT_MARKER_IDS", "VISION_RATE_HZ", "CameraIntrinsics", "project", "transform_points",
    "rotation_angle", "pose_error", "Marker", "Box", "MarkerLayout", "marker_corners", "face_marker_pose",
    "gripper_layout", "object_layout", "VISIBLE", "BEHIND", "FACING_AWAY", "OUTSIDE", "marker_visibility",
    "ray_hits_box", "PoseMeasurement", "EstimatorConfig", "MarkerPoseEstimator", "ProjectedCornerVision",
]

VISION_RATE_HZ = 30.0


def _rvec_tvec_to_T(rvec, tvec) -> np.ndarray:
    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3, 1))
    return homogeneous(R, np.asarray(tvec, dtype=float).reshape(3))


def _T_to_rvec_tvec(T) -> tuple[np.ndarray, np.ndarray]:
    rvec, _ = cv2.Rodrigues(np.ascontiguousarray(T[:3, :3]))
    return rvec.reshape(3, 1), np.asarray(T[:3, 3], dtype=float).reshape(3, 1).copy()


def gauss_newton_steps(obj, img, K, dist, rvec, tvec, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """``steps`` Gauss-Newton steps on the reprojection error of the (N, 3) points ``obj`` against the (N, 2)
    pixels ``img`` from the pose (rvec, tvec): each solves ``J d = -r`` (least squares; ``cv2.projectPoints``
    gives r and its Jacobian J) and moves the pose by d. A fixed count, so that no stopping test (whose
    outcome a last-bit difference could flip) decides where the estimate ends."""
    pose = np.concatenate([np.ravel(rvec), np.ravel(tvec)]).astype(float)
    for _ in range(steps):
        uv, J = cv2.projectPoints(obj, pose[:3].copy(), pose[3:].copy(), K, dist)
        residual = (uv.reshape(-1, 2) - img).ravel()
        pose = pose + np.linalg.lstsq(J[:, :6], -residual, rcond=None)[0]
    return pose[:3].reshape(3, 1), pose[3:].reshape(3, 1)


# ------------------------------------------------------------------------------------------ visibility

VISIBLE, BEHIND, FACING_AWAY, OUTSIDE = "visible", "behind", "facing_away", "outside"


def marker_visibility(
    intrinsics: CameraIntrinsics,
    T_cam_marker,
    size: float,
    near: float = markers.NEAR,
    margin_px: float = markers.VISIBLE_MARGIN_PX,
    max_view_angle_deg: float = markers.MAX_VIEW_ANGLE_DEG,
) -> str:
    """Why a marker is or is not seen: ``"visible"``, ``"behind"`` (a corner at Z <= near),
    ``"facing_away"`` (normal . ray >= -cos(max_view_angle)), ``"outside"`` (a corner outside the image
    by less than margin_px)."""
    T_cam_marker = np.asarray(T_cam_marker, dtype=float)
    uv, Z = project(intrinsics.K, T_cam_marker, marker_corners(size))
    if np.any(Z <= near):
        return BEHIND
    centre = T_cam_marker[:3, 3]
    ray = centre / np.linalg.norm(centre)
    if T_cam_marker[:3, 2] @ ray >= -math.cos(math.radians(max_view_angle_deg)):
        return FACING_AWAY
    if not np.all(intrinsics.in_image(uv, margin_px)):
        return OUTSIDE
    return VISIBLE


def ray_hits_box(points_cam, T_cam_box, half_extents, eps: float = 1e-6) -> np.ndarray:
    """Per point P (camera frame): does the segment from the optical centre to P cross the box? The last
    ``eps`` of the segment is excluded, so a point on the box's own surface does not hide itself."""
    T_box_cam = inverse(np.asarray(T_cam_box, dtype=float))
    P = transform_points(T_box_cam, points_cam)  # points in the box frame
    o = T_box_cam[:3, 3]  # optical centre in the box frame
    h = np.asarray(half_extents, dtype=float)
    enter = np.zeros(len(P))
    leave = np.full(len(P), 1.0 - eps)
    hit = np.ones(len(P), dtype=bool)
    for k in range(3):  # slab test, segment o + s (P - o), s in [0, 1 - eps]
        d = P[:, k] - o[k]
        parallel = np.abs(d) < 1e-15
        if abs(o[k]) > h[k]:
            hit &= ~parallel
        safe = np.where(parallel, 1.0, d)
        t1, t2 = (-h[k] - o[k]) / safe, (h[k] - o[k]) / safe
        enter = np.where(parallel, enter, np.maximum(enter, np.minimum(t1, t2)))
        leave = np.where(parallel, leave, np.minimum(leave, np.maximum(t1, t2)))
    return hit & (enter <= leave)


# ------------------------------------------------------------------------------------------ estimation


@dataclass(frozen=True, eq=False)
class PoseMeasurement:
    """One frame's pose measurement of a body in the camera frame.

    - ``valid``: a new estimate was accepted this frame;
    - ``T_cam_body``: 4x4; this frame's estimate when valid, else the held last valid one (None if there
      has never been one);
    - ``age`` [s]: time since the last valid estimate (0 when valid; inf if none yet);
    - ``n_markers``: markers of this body used this frame (seen this frame, if not valid);
    - ``reprojection_error_px``: RMS corner reprojection error of this frame's solution (also reported for
      a gated solution), nan when there is none;
    - ``status``: ``"ok"``, ``"no_markers"``, ``"ambiguous"`` (one marker, no previous estimate, two
      solutions of similar error), ``"reprojection"`` (error above the limit), ``"gated"`` (implausible
      jump vs the previous estimate), ``"pnp_failed"``.
    """

    valid: bool
    T_cam_body: np.ndarray | None
    age: float
    n_markers: int
    reprojection_error_px: float
    t: float
    status: str
    marker_ids: tuple[int, ...] = ()


@dataclass(frozen=True)
class EstimatorConfig:
    """Parameters of :class:`MarkerPoseEstimator`.

    Gating: a new solution is rejected when it moved more than ``gate_translation`` [m] or turned more than
    ``gate_rotation_deg`` from the last valid estimate, per ``gate_period`` [s] elapsed since it (the bound
    scales with ``max(1, dt / gate_period)``, i.e. a 6 m/s and 900 deg/s speed limit by default, so a body
    lost for a while can be reacquired). ``gate=False`` disables it.

    Re-acquisition: the last valid estimate picks the single-marker solution (the one of the two closest
    to it) while it is at most ``prior_max_age`` [s] old; once older (the body was lost), only if that
    solution is within one frame's gate (``gate_translation``, ``gate_rotation_deg``) of it, i.e. the body
    reappeared about where it was lost. Otherwise the single marker is judged as if the body had never
    been seen (decisive or ``"ambiguous"``). A stale estimate of a body that turned while hidden used to
    pick the wrong solution, and that wrong estimate, renewed every frame, then gated out the right
    multi-marker solution for good. ``math.inf`` = the old rule (the last estimate always picks).
    """

    gate: bool = True
    gate_translation: float = 0.2
    gate_rotation_deg: float = 30.0
    gate_period: float = 1.0 / VISION_RATE_HZ
    max_reprojection_error_px: float = 3.0
    # single marker, no previous estimate: accept the better IPPE solution only if the other one's RMS error
    # exceeds both ambiguity_ratio * err(best) and ambiguity_min_error_px (~3 sigma of the corner noise)
    ambiguity_ratio: float = 2.0
    ambiguity_min_error_px: float = 1.0
    refine: bool = True  # cv2.solvePnPRefineLM after SQPnP / IPPE
    # Gauss-Newton steps after the LM (refine): OpenCV's LM stops up to ~3e-7 short of the least-squares
    # minimum, at a point that its BLAS kernel's rounding moves (so a CPU changed every later frame); the
    # minimum itself is well conditioned (cond ~300 for one marker) and GN converges to it linearly (x300
    # per step), so 4 steps reach it within ~1e-14 on any kernel. 0 = the LM's result (the results before).
    polish_steps: int = 4
    prior_max_age: float = 0.2  # [s] older, the last estimate picks a single-marker solution only near it


class MarkerPoseEstimator:
    """Pose of one body from the pixel corners of its markers, frame by frame, with memory.

    ``estimate(corners_by_id, t)``: corners of ids not in the layout are ignored.

    - >= 2 markers: one PnP over all their corners (``SOLVEPNP_SQPNP``, a global solver), then
      ``solvePnPRefineLM``.
    - 1 marker: ``SOLVEPNP_IPPE_SQUARE`` returns the two planar-ambiguity solutions; the one whose rotation
      is closer to the previous estimate wins (if recent or near, ``prior_max_age``); without one the lower-error one is
      accepted only if the other's error is decisively larger (``ambiguity_ratio`` times and above
      ``ambiguity_min_error_px``), otherwise ``"ambiguous"`` (not valid).
    - the solution is rejected if its RMS reprojection error exceeds ``max_reprojection_error_px`` or if it
      jumps implausibly from the previous estimate (see :class:`EstimatorConfig`); rejected or no markers
      -> ``valid=False`` and the last valid estimate is held.
    """

    def __init__(self, intrinsics: CameraIntrinsics | None = None, layout: MarkerLayout | None = None,
                 config: EstimatorConfig | None = None, **config_overrides):
        self.intrinsics = intrinsics or CameraIntrinsics()
        if layout is None:
            raise ValueError("a MarkerLayout is required")
        self.layout = layout
        base = config or EstimatorConfig()
        self.config = EstimatorConfig(**{**base.__dict__, **config_overrides}) if config_overrides else base
        self._K = self.intrinsics.K
        self._dist = self.intrinsics.dist_coeffs
        self._objects: dict[tuple, np.ndarray] = {}  # ids -> stacked body-frame corners
        self.reset()

    def reset(self) -> None:
        self._T_last: np.ndarray | None = None
        self._t_last = -math.inf

    def set_estimate(self, T_cam_body, t: float) -> None:
        """Prime the memory with a known pose at time t (e.g. the initial pose of a scenario): it then serves
        as the previous estimate for the single-marker choice and the gating, as if estimated at t."""
        self._T_last = np.array(T_cam_body, dtype=float)
        self._t_last = float(t)

    @property
    def last_estimate(self) -> np.ndarray | None:
        return None if self._T_last is None else self._T_last.copy()

    # -- helpers

    def _reprojection_rms(self, T_cam_body, obj_body, img) -> float:
        uv, _ = project(self._K, T_cam_body, obj_body)
        return float(np.sqrt(np.mean(np.sum((uv - img) ** 2, axis=1))))

    def _refine(self, T, obj, img) -> np.ndarray:
        if not self.config.refine:
            return T
        rvec, tvec = _T_to_rvec_tvec(T)
        rvec, tvec = cv2.solvePnPRefineLM(obj, img, self._K, self._dist, rvec, tvec)
        rvec, tvec = gauss_newton_steps(obj, img, self._K, self._dist, rvec, tvec, self.config.polish_steps)
        return _rvec_tvec_to_T(rvec, tvec)

    def _solve_multi(self, obj, img) -> np.ndarray | None:
        ok, rvec, tvec = cv2.solvePnP(obj, img, self._K, self._dist, flags=cv2.SOLVEPNP_SQPNP)
        if not ok:
            return None
        return self._refine(_rvec_tvec_to_T(rvec, tvec), obj, img)

    def _solve_single(self, marker: Marker, img, t) -> tuple[np.ndarray | None, str]:
        obj_m = marker._corners_marker
        n, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj_m, img, self._K, self._dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if not n:
            return None, "pnp_failed"
        T_marker_body = marker._T_marker_body
        obj_b = marker._corners_body
        candidates = []
        for rvec, tvec in zip(rvecs, tvecs):
            T = _rvec_tvec_to_T(rvec, tvec) @ T_marker_body
            candidates.append((self._reprojection_rms(T, obj_b, img), T))
        candidates.sort(key=lambda c: c[0])
        T = self._closest_to_prior(candidates, t)
        if T is None:
            best = candidates[0][0]
            second = candidates[1][0] if len(candidates) > 1 else math.inf
            if second <= max(self.config.ambiguity_ratio * best, self.config.ambiguity_min_error_px):
                return candidates[0][1], "ambiguous"
            T = candidates[0][1]
        return self._refine(T, obj_b, img), "ok"

    def _closest_to_prior(self, candidates, t) -> np.ndarray | None:
        """The single-marker solution whose rotation is closest to the last estimate's; None when there is no
        last estimate, or it is older than ``prior_max_age`` and that solution is not within one frame's
        gate of it (the body reappeared elsewhere: the old pose says nothing about which solution is right)."""
        if self._T_last is None:
            return None
        R_prev = self._T_last[:3, :3]
        T = min(candidates, key=lambda c: rotation_angle(R_prev, c[1][:3, :3]))[1]
        if t - self._t_last <= self.config.prior_max_age:
            return T
        dp, dr = pose_error(T, self._T_last)
        near = dp <= self.config.gate_translation and dr <= math.radians(self.config.gate_rotation_deg)
        return T if near else None

    def _gate_ok(self, T, t) -> bool:
        c = self.config
        if not c.gate or self._T_last is None:
            return True
        scale = max(1.0, (t - self._t_last) / c.gate_period)
        dp, dr = pose_error(T, self._T_last)
        return dp <= c.gate_translation * scale and dr <= math.radians(c.gate_rotation_deg) * scale

    def _held(self, t, n, ids, status, err=math.nan) -> PoseMeasurement:
        age = t - self._t_last if self._T_last is not None else math.inf
        return PoseMeasurement(False, self.last_estimate, age, n, err, t, status, ids)

    # -- main entry

    def estimate(self, corners_by_id: dict, t: float) -> PoseMeasurement:
        """One frame: ``corners_by_id`` maps marker id -> (4, 2) pixel corners (ArUco order), ``t`` [s]."""
        t = float(t)
        ids = tuple(sorted(i for i in corners_by_id if i in self.layout))
        n = len(ids)
        if n == 0:
            return self._held(t, 0, ids, "no_markers")
        img = np.ascontiguousarray(
            np.concatenate([np.asarray(corners_by_id[i], dtype=float).reshape(4, 2) for i in ids]), dtype=float
        )
        obj = self._objects.get(ids)
        if obj is None:  # the layout's corners of these ids, stacked (constant: cached per id tuple)
            obj = np.ascontiguousarray(np.concatenate([self.layout.marker(i)._corners_body for i in ids]))
            obj.setflags(write=False)
            self._objects[ids] = obj
        if n == 1:
            T, status = self._solve_single(self.layout.marker(ids[0]), img, t)
            if T is None:
                return self._held(t, n, ids, status)
        else:
            T, status = self._solve_multi(obj, img), "ok"
            if T is None:
                return self._held(t, n, ids, "pnp_failed")
        err = self._reprojection_rms(T, obj, img)
        if status != "ok":
            return self._held(t, n, ids, status, err)
        if not err <= self.config.max_reprojection_error_px:
            return self._held(t, n, ids, "reprojection", err)
        if not self._gate_ok(T, t):
            return self._held(t, n, ids, "gated", err)
        self._T_last, self._t_last = T, t
        return PoseMeasurement(True, T.copy(), 0.0, n, err, t, "ok", ids)


# ------------------------------------------------------------------------------------------ projected mode


class ProjectedCornerVision:
    """Simulated vision without images: visible markers' corners of the true poses + Gaussian pixel noise
    (std ``noise_px`` per coordinate, seeded ``numpy.random.Generator``), then one estimator per body.

    ``measure(T_cam_gripper_true, T_cam_object_true, t) -> (gripper PoseMeasurement, object PoseMeasurement)``.
    Deterministic for a given seed and call sequence: noise is drawn for the visible markers in the order
    gripper then object, ids ascending. ``occlusion=True`` also hides markers behind the other body's hull.
    """

    def __init__(
        self,
        intrinsics: CameraIntrinsics | None = None,
        gripper_layout: MarkerLayout | None = None,
        object_layout: MarkerLayout | None = None,
        noise_px: float = 0.3,
        seed: int | None = 0,
        near: float = markers.NEAR,
        margin_px: float = markers.VISIBLE_MARGIN_PX,
        max_view_angle_deg: float = markers.MAX_VIEW_ANGLE_DEG,
        occlusion: bool = True,
        estimator_config: EstimatorConfig | None = None,
    ):
        self.intrinsics = intrinsics or CameraIntrinsics()
        self.gripper_layout = gripper_layout if gripper_layout is not None else markers.gripper_layout()
        self.object_layout = object_layout if object_layout is not None else markers.object_layout()
        self.noise_px = float(noise_px)
        self.near, self.margin_px, self.max_view_angle_deg = near, margin_px, max_view_angle_deg
        self.occlusion = occlusion
        self.gripper_estimator = MarkerPoseEstimator(self.intrinsics, self.gripper_layout, estimator_config)
        self.object_estimator = MarkerPoseEstimator(self.intrinsics, self.object_layout, estimator_config)
        self._seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        """Forget both estimates and restart the noise stream (from ``seed``, or the constructor's)."""
        self.rng = np.random.default_rng(self._seed if seed is None else seed)
        self.gripper_estimator.reset()
        self.object_estimator.reset()

    def visible_corners(self, layout: MarkerLayout, T_cam_body, occluder: tuple | None = None) -> dict:
        """Noise-free pixel corners of the visible markers of a body: {id: (4, 2)}; ``occluder`` =
        (T_cam_box, half_extents) of another body's hull, or None."""
        T_cam_body = np.asarray(T_cam_body, dtype=float)
        K = self.intrinsics.K
        out = {}
        for m in layout.markers:
            T_cam_marker = T_cam_body @ m.T_body_marker
            vis = marker_visibility(self.intrinsics, T_cam_marker, m.size, self.near, self.margin_px,
                                    self.max_view_angle_deg)
            if vis != VISIBLE:
                continue
            if occluder is not None:
                pts = transform_points(T_cam_marker, np.vstack([m.corners_marker, np.zeros(3)]))
                if np.any(ray_hits_box(pts, *occluder)):
                    continue
            out[m.id] = project(K, T_cam_marker, m.corners_marker)[0]
        return out

    def _hull_in_cam(self, layout: MarkerLayout, T_cam_body) -> tuple | None:
        if not self.occlusion or layout.hull is None:
            return None
        return np.asarray(T_cam_body, dtype=float) @ layout.hull.T_body_box, layout.hull.half_extents

    def corners(self, T_cam_gripper, T_cam_object) -> tuple[dict, dict]:
        """Noisy pixel corners {id: (4, 2)} of the visible markers of (gripper, object)."""
        g = self.visible_corners(self.gripper_layout, T_cam_gripper, self._hull_in_cam(self.object_layout, T_cam_object))
        o = self.visible_corners(self.object_layout, T_cam_object, self._hull_in_cam(self.gripper_layout, T_cam_gripper))
        if self.noise_px > 0:
            for d in (g, o):
                for i in sorted(d):
                    d[i] = d[i] + self.rng.normal(0.0, self.noise_px, size=(4, 2))
        return g, o

    def measure(self, T_cam_gripper_true, T_cam_object_true, t: float) -> tuple[PoseMeasurement, PoseMeasurement]:
        g, o = self.corners(T_cam_gripper_true, T_cam_object_true)
        return self.gripper_estimator.estimate(g, t), self.object_estimator.estimate(o, t)
