"""The pinhole camera, once: intrinsics, projection of points to pixels and to normalized image coordinates,
and back-projection of a pixel at a known depth (numpy only).

Conventions (those of the whole project)
----------------------------------------
- Camera frame: Z_C optical axis, X_C image-right, Y_C image-down.
- Pinhole without distortion: normalized coordinates ``(x, y) = (X/Z, Y/Z)``, pixels ``u = px x + u0``,
  ``v = py y + v0``, i.e. ``(u, v, 1) Z = K (X, Y, Z)`` with ``K = [[px, 0, u0], [0, py, v0], [0, 0, 1]]``.
- Pixels (OpenCV convention): integer (u, v) are pixel *centres*; pixel (0, 0) covers [-0.5, 0.5]^2, so the
  image spans u in [-0.5, W - 0.5], v in [-0.5, H - 0.5].

The functions differ in what they take (a pose and a point cloud, camera-frame points, one point) and keep
the rounding order of the code that uses them, so that moving that code here changed no result bit for
bit: :func:`project` forms ``K [R | t] X`` and divides by Z; :meth:`CameraIntrinsics.pixels_from_normalized`
scales and shifts ``X/Z``; :meth:`CameraIntrinsics.pixel` evaluates ``px X / Z + u0`` for one point. They
agree to the last bit or two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from telecosim.models.poses import transform_points


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics, no distortion; defaults are the paper's setup (docs/design.md §4).

    Pixel (u, v) with integer values at pixel centres (OpenCV convention); the image covers
    u in [-0.5, width - 0.5], v in [-0.5, height - 0.5].
    """

    width: int = 640
    height: int = 480
    px: float = 868.0
    py: float = 869.0
    u0: float = 315.0
    v0: float = 254.0

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.px, 0.0, self.u0], [0.0, self.py, self.v0], [0.0, 0.0, 1.0]])

    @property
    def dist_coeffs(self) -> np.ndarray:
        return np.zeros(5)

    def in_image(self, uv, margin_px: float = 0.0) -> np.ndarray:
        """Per point: is (u, v) inside the image, at least ``margin_px`` from its border."""
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        lo = -0.5 + margin_px
        return (
            (uv[:, 0] >= lo)
            & (uv[:, 0] <= self.width - 0.5 - margin_px)
            & (uv[:, 1] >= lo)
            & (uv[:, 1] <= self.height - 0.5 - margin_px)
        )

    def pixels_from_normalized(self, xy) -> np.ndarray:
        """(N, 2) pixels ``(px x + u0, py y + v0)`` of (N, 2) normalized coordinates (x, y)."""
        return xy * np.array([self.px, self.py]) + np.array([self.u0, self.v0])

    def pixel(self, P_cam) -> np.ndarray:
        """Pixel (u, v) = ``(px X / Z + u0, py Y / Z + v0)`` of one camera-frame point (X, Y, Z, ...)."""
        return np.array([self.px * P_cam[0] / P_cam[2] + self.u0, self.py * P_cam[1] / P_cam[2] + self.v0])

    def back_project(self, u, v, Z) -> np.ndarray:
        """The camera-frame point at depth Z on the ray through pixel (u, v): ``((u - u0) / px Z,
        (v - v0) / py Z, Z)`` (the inverse of :meth:`pixel`)."""
        return np.array([(u - self.u0) / self.px * Z, (v - self.v0) / self.py * Z, Z])


def project(K, T_cam_frame, points_frame) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole projection ``(u, v, 1) Z = K [R | t] (X, Y, Z, 1)`` of (N, 3) points given in a frame at pose
    ``T_cam_frame`` (pass ``np.eye(4)`` for points already in the camera frame).

    Returns ``(uv (N, 2), Z (N,))``; uv is meaningless where Z <= 0 (the caller checks Z).
    """
    P = transform_points(T_cam_frame, points_frame)
    Z = P[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uvw = P @ np.asarray(K, dtype=float).T
        uv = uvw[:, :2] / Z[:, None]
    return uv, Z


def normalized(P_cam) -> np.ndarray:
    """(N, 2) normalized image coordinates ``(X/Z, Y/Z)`` of (N, 3) camera-frame points."""
    return P_cam[:, :2] / P_cam[:, 2:3]


def project_point(P_cam) -> tuple[np.ndarray, float]:
    """Normalized image coordinates (x, y) = (X/Z, Y/Z) and depth Z of one point given in the camera frame
    (Python-float arithmetic: it runs every control step)."""
    X, Y, Z = np.asarray(P_cam, dtype=float).tolist()
    return np.array([X / Z, Y / Z]), Z
