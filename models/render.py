"""A small CPU renderer of the marker-carrying bodies (OpenCV + numpy, no GPU), for image-based vision.

:class:`MarkerSceneRenderer` draws a grayscale ``uint8`` frame at the camera intrinsics from the camera-frame
poses of the bodies (``T_cam_gripper``, ``T_cam_object``, 4x4): a fixed textured background, the shaded faces
of each body's hull box (``MarkerLayout.hull`` of :mod:`telecosim.models.markers`) and the printed ArUco markers
(``DICT_4X4_50``) on them, then optical blur and sensor noise.

Conventions (those of :mod:`telecosim.models.camera` and :mod:`telecosim.models.markers`)
---------------------------------------------------------------------
- Pinhole ``u = px X/Z + u0``, ``v = py Y/Z + v0``, no distortion; camera Z forward, X right, Y down.
- Pixel centres at integer coordinates: frame pixel ``img[v, u]`` is the value *at* the point (u, v) (it
  covers [u - 0.5, u + 0.5] x [v - 0.5, v + 0.5]); the frame spans [-0.5, W - 0.5] x [-0.5, H - 0.5]. This is
  also the convention of ``cv2.warpPerspective`` (``dst(x, y) = src(H^-1 (x, y))`` with integer x, y at pixel
  centres, for both images), of ``cv2.projectPoints`` and of the ``cv2.aruco`` corners, so a point projected
  by :func:`telecosim.models.camera.project` lands exactly where it is drawn (tests: a face edge through a pixel centre
  covers half of that pixel; re-detected marker corners are within 0.05 px of the projected ones).
- A face texture of ``n x m`` texels covers the face exactly: texel (a, b) (column, row; integer = texel
  centre) is the face point at ``(a + 0.5, b + 0.5)`` texel sizes from the texture's first corner, so the
  texture edge (a = -0.5 or n - 0.5) is the face edge. The face is drawn by ONE ``warpPerspective`` of its
  texture with the exact plane homography ``H = K [e1 e2 c] A`` (``e1, e2`` the face axes and ``c`` its
  centre in the camera frame, ``A`` texel -> face coordinates), into the face's bounding rectangle only.

Textures carry premultiplied alpha (channel 0 = albedo x 255 x coverage, channel 1 = coverage; 4 channels)
and are warped with ``BORDER_CONSTANT`` 0 and bilinear interpolation, so the coverage falls from 1 to 0
across one texel at the face edge and is exactly 1/2 on it: edges are anti-aliased and unbiased. Each
texture has a pyramid of resolutions (powers of two texels per marker cell, so every cell edge is a texel
edge); a face uses the finest level whose texels are still >= ``texel_subpx`` (1) buffer pixels at its
nearest corner. Anti-aliasing: the bodies are drawn into a buffer ``supersample`` (2) times finer than the
frame over their bounding rectangle and box-averaged into the frame (``INTER_AREA``), i.e. each pixel
integrates its area (2 x 2 samples of a texture whose edge ramps are >= 1 sample wide, which makes the
sampled edge area exact). Point-sampling a texture finer than the pixels instead (no supersampling)
aliases the marker edges by up to +-0.3 px and was the dominant corner error.

A marker sticker is the ``cv2.aruco.generateImageMarker`` image (6 x 6 cells for 4x4 ids: one black border
cell, 4 data cells) inside a white quiet zone of ``quiet_zone_cells`` cells (default 1 cell = 7.5 mm for the
4.5 cm markers, which is exactly the white border the default layouts leave on every face: the cube's faces
are covered by their stickers, the gripper's 8 x 6 cm side faces show the housing left and right of theirs).
Stickers are drawn on top of their face (same plane) and are not clipped to it.

Shading: Lambertian, ``level = 255 albedo (ambient + diffuse max(0, n . l))`` with a fixed light direction
``l`` in the camera frame (a lamp above-left of the camera by default), n the face's outward normal;
paper white albedo 0.9, ink 0.05, gripper housing 0.25, cube 0.6 (its bottom face, the only one without a
sticker). Background: mid-grey (~128) with a horizontal/vertical gradient and a smooth low-frequency texture
(fixed, seeded), i.e. a defocused table/wall.

Visibility: per body, back-face culling (a face is drawn when ``n . c < 0``: it faces the optical centre);
the visible faces of a convex box do not overlap, so no order is needed within a body. Between bodies,
painter's algorithm with an exact order for disjoint convex hulls: a separating axis of the two boxes (the
15 SAT axes) gives a separating plane, and the body on the camera's side of it is drawn last (it cannot be
hidden by the other). So the object hides the gripper and vice versa, wherever they are; interpenetrating
hulls (no separating plane) fall back to the farther centre first. The arms, the table and the fingers
are not drawn.

Clipping: a face (or sticker) with a corner closer than ``near`` (1 cm) is clipped to the plane Z = near
(Sutherland-Hodgman) before projecting, and its warped texture is masked by the projected clipped polygon
(pixels outside it would map to the part of the plane behind the camera); a face entirely behind is skipped.
Faces partly outside the image are warped into their bounding rectangle clipped to the image, so only the
visible part is drawn.

Camera: after compositing (float32), Gaussian blur of ``blur_px`` (sigma, px; optics + pixel integration),
additive Gaussian noise of std ``noise_std`` grey levels, rounding and clipping to uint8. The noise is drawn
from the renderer's seeded ``numpy.random.Generator``: by default (``fast_noise=True``) one 31-bit seed per
frame is drawn from it and seeds OpenCV's RNG for ``cv2.randn`` (0.7 ms for 640 x 480 instead of 3.8 ms for
``Generator.standard_normal``; it resets OpenCV's thread-local default RNG, which nothing else here uses);
``fast_noise=False`` draws the noise with the Generator itself. Both are deterministic for a seed.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from telecosim.models.camera import CameraIntrinsics, normalized
from telecosim.models.lazy import lazy_module
from telecosim.models.markers import MARKER_BITS, MARKER_CELLS  # noqa: F401  (MARKER_BITS: re-exported, defined there)
from telecosim.models.markers import ARUCO_DICTIONARY, MarkerLayout, gripper_layout, object_layout
from telecosim.models.poses import transform_points

cv2 = lazy_module("cv2")   # imported on first use (models/lazy.py)


def aruco_dictionary():
    """The ``cv2.aruco`` dictionary of the markers (``telecosim.models.markers.ARUCO_DICTIONARY``)."""
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, ARUCO_DICTIONARY))


# ------------------------------------------------------------------------------------------ config


@dataclass(frozen=True)
class RenderConfig:
    """Appearance and camera-effect parameters of :class:`MarkerSceneRenderer` (levels in grey levels)."""

    blur_px: float = 0.8
    """Gaussian blur sigma [px] of the optics (0: none)."""
    noise_std: float = 2.0
    """Additive Gaussian sensor noise std [grey levels] (0: none)."""
    fast_noise: bool = True
    """Noise by ``cv2.randn`` seeded from the Generator once per frame (fast), else by the Generator."""
    light_dir_cam: tuple = (-0.35, -0.55, -1.0)
    """Direction from the scene towards the light, camera frame (normalised): above-left, behind the camera."""
    ambient: float = 0.35
    diffuse: float = 0.65
    paper_albedo: float = 0.9
    ink_albedo: float = 0.05
    gripper_albedo: float = 0.25
    object_albedo: float = 0.6
    quiet_zone_cells: int = 1
    """White border around each marker's black square, in marker cells (1 cell = side / 6)."""
    background_level: float = 128.0
    background_gradient: tuple = (30.0, -20.0)
    """Grey-level change across the image, left -> right and top -> bottom."""
    background_texture_std: float = 6.0
    background_texture_scale_px: float = 12.0
    background_seed: int = 12345
    near: float = 0.01
    """Near clipping plane [m]."""
    supersample: int = 2
    """Bodies are drawn s x s times finer than the frame, then box-averaged (pixel-area integration)."""
    texel_subpx: float = 1.0
    """Smallest texel size [buffer pixels] at a face's nearest corner when choosing a texture resolution."""
    max_texture_level: int = 6
    """Finest texture: 2**level texels per marker cell (per face side for a plain face: 2**(level + 3))."""


# ------------------------------------------------------------------------------------------ geometry helpers


def clip_polygon_near(P: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a planar polygon (N, 3) (camera frame) to the half-space Z >= near."""
    out = []
    n = len(P)
    for i in range(n):
        a, b = P[i], P[(i + 1) % n]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            s = (near - a[2]) / (b[2] - a[2])
            out.append(a + s * (b - a))
    return np.array(out).reshape(-1, 3)


def clip_polygon_rect(p: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a 2-D polygon (N, 2) to the rectangle [x0, x1] x [y0, y1]."""
    for axis, bound, keep_below in ((0, x0, False), (0, x1, True), (1, y0, False), (1, y1, True)):
        if len(p) == 0:
            break
        out = []
        n = len(p)
        for i in range(n):
            a, b = p[i], p[(i + 1) % n]
            ina = a[axis] <= bound if keep_below else a[axis] >= bound
            inb = b[axis] <= bound if keep_below else b[axis] >= bound
            if ina:
                out.append(a)
            if ina != inb:
                s = (bound - a[axis]) / (b[axis] - a[axis])
                out.append(a + s * (b - a))
        p = np.array(out).reshape(-1, 2)
    return p


def _box_axes_in_cam(T_cam_box):
    T = np.asarray(T_cam_box, dtype=float)
    return T[:3, 3], T[:3, :3]


def occlusion_order(T_cam_a, half_a, T_cam_b, half_b) -> int:
    """Painter's order of two boxes (centre poses in the camera frame, half extents): +1 if box a cannot be
    hidden by box b (draw b first), -1 if b cannot be hidden by a, 0 if they intersect (no separating
    axis). Exact for disjoint boxes: the camera's side of a separating plane (SAT, 15 axes)."""
    ca, Ra = _box_axes_in_cam(T_cam_a)
    cb, Rb = _box_axes_in_cam(T_cam_b)
    ha, hb = np.asarray(half_a, dtype=float), np.asarray(half_b, dtype=float)
    A, B = Ra.T, Rb.T  # rows: box axes
    cross = np.empty((3, 3, 3))  # [i, j] = a_i x b_j
    a, b = A[:, None, :], B[None, :, :]
    cross[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    cross[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    cross[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    cross = cross.reshape(9, 3)
    norms = np.linalg.norm(cross, axis=1)
    axes = np.vstack([A, B, cross[norms > 1e-9] / norms[norms > 1e-9, None]])
    pa, pb = axes @ ca, axes @ cb
    ra = np.abs(axes @ Ra) @ ha
    rb = np.abs(axes @ Rb) @ hb
    sep = np.flatnonzero(np.abs(pa - pb) > ra + rb)
    if len(sep) == 0:
        return 0
    k = sep[0]
    if pa[k] < pb[k]:
        split = 0.5 * ((pa[k] + ra[k]) + (pb[k] - rb[k]))
        return 1 if 0.0 < split else -1  # camera (projection 0) on a's side of the separating plane
    split = 0.5 * ((pa[k] - ra[k]) + (pb[k] + rb[k]))
    return 1 if 0.0 > split else -1


_COLUMN_ALIGN = 16
"""Region columns start and end at multiples of this (whole vectors of OpenCV's loops, see _render_regions)."""


def _blur_radius(blur: float) -> int:
    """Rows (or columns) of input beyond which a pixel of OpenCV's float Gaussian blur does not depend."""
    return int(math.ceil(4.0 * blur)) + 1


def _align_down(x: int) -> int:
    return x // _COLUMN_ALIGN * _COLUMN_ALIGN


def _align_up(x: int) -> int:
    return -(-x // _COLUMN_ALIGN) * _COLUMN_ALIGN


def aligned_regions(regions, width: int, height: int) -> list[tuple[int, int, int, int]]:
    """Rectangles (x, y, w, h) -> (x0, y0, x1, y1) clipped to the image, their columns widened to multiples of
    ``_COLUMN_ALIGN`` and merged (bounding rectangle) until none overlap; sorted by (y0, x0)."""
    rects = []
    for x, y, w, h in regions:
        x0, x1 = max(0, _align_down(int(x))), min(width, _align_up(int(x) + int(w)))
        y0, y1 = max(0, int(y)), min(height, int(y) + int(h))
        if x1 > x0 and y1 > y0:
            rects.append((x0, y0, x1, y1))
    merged = True
    while merged:
        merged = False
        for i in range(len(rects)):
            for j in range(i + 1, len(rects)):
                a, b = rects[i], rects[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    rects[i] = (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))
                    del rects[j]
                    merged = True
                    break
            if merged:
                break
    return sorted(rects, key=lambda r: (r[1], r[0]))


# ------------------------------------------------------------------------------------------ textures


def _premultiplied(albedo_map: np.ndarray) -> np.ndarray:
    """(h, w) albedo -> (h, w, 4) float32 texture (albedo x 255, coverage 1, 0, 0). Four channels because
    ``cv2.warpPerspective`` is about 20 times faster on 1- or 4-channel float images than on 2-channel ones."""
    tex = np.zeros(albedo_map.shape + (4,), np.float32)
    tex[..., 0] = 255.0 * albedo_map
    tex[..., 1] = 1.0
    return tex


class _Pyramid:
    """Lazily built textures of one face at resolutions ``level`` = 0 .. max_level."""

    def __init__(self, make, max_level: int):
        self._make = make
        self._levels: dict[int, np.ndarray] = {}
        self.max_level = max_level

    def get(self, level: int) -> np.ndarray:
        level = int(min(max(level, 0), self.max_level))
        tex = self._levels.get(level)
        if tex is None:
            tex = self._levels[level] = self._make(level)
        return tex


@dataclass(eq=False)
class _Quad:
    """A textured planar rectangle on a body: centre ``c``, axes ``e1`` (texture columns), ``e2`` (texture
    rows), half sizes ``h1, h2`` (body frame); texture level ``L`` has ``n1(L) x n2(L)`` texels."""

    c: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    h1: float
    h2: float
    normal: np.ndarray
    pyramid: _Pyramid
    texel_m: callable  # level -> texel size [m] (largest of the two axes)
    marker_id: int | None = None
    stickers: list = field(default_factory=list)
    covered: bool = False  # a sticker hides the whole face: the face itself need not be drawn

    @functools.cached_property
    def corners(self) -> np.ndarray:
        """(4, 3) corners (body frame; read-only, computed once)."""
        c, a, b = self.c, self.h1 * self.e1, self.h2 * self.e2
        out = np.array([c - a - b, c + a - b, c + a + b, c - a + b])
        out.setflags(write=False)
        return out


def _plain_face(c, e1, e2, h1, h2, albedo, max_level) -> _Quad:
    def make(level):
        n = 2 ** (level + 3)
        n1 = max(1, int(round(n * h1 / max(h1, h2))))
        n2 = max(1, int(round(n * h2 / max(h1, h2))))
        return _premultiplied(np.full((n2, n1), albedo, np.float32))

    normal = np.cross(e1, e2)
    return _Quad(np.asarray(c, float), np.asarray(e1, float), np.asarray(e2, float), h1, h2, normal,
                 _Pyramid(make, max_level + 1), lambda level: 2.0 * max(h1, h2) / 2 ** (level + 3))


def _sticker(marker, quiet_cells: int, paper: float, ink: float, max_level: int) -> _Quad:
    """The printed marker + quiet zone. Texture columns run along marker x (left -> right), rows along
    -marker y (top -> bottom), as in the generated marker image (row 0 = the marker's top)."""
    dictionary = aruco_dictionary()
    n_cells = MARKER_CELLS + 2 * quiet_cells
    cell = marker.size / MARKER_CELLS

    def make(level):
        c = 2**level
        img = cv2.aruco.generateImageMarker(dictionary, marker.id, MARKER_CELLS * c, borderBits=1)
        img = cv2.copyMakeBorder(img, quiet_cells * c, quiet_cells * c, quiet_cells * c, quiet_cells * c,
                                 cv2.BORDER_CONSTANT, value=255)
        albedo = np.where(img > 127, paper, ink).astype(np.float32)
        return _premultiplied(albedo)

    T = marker.T_body_marker
    half = 0.5 * n_cells * cell
    x, y, z = T[:3, 0], T[:3, 1], T[:3, 2]
    return _Quad(T[:3, 3].copy(), x.copy(), -y, half, half, z.copy(), _Pyramid(make, max_level),
                 lambda level: cell / 2**level, marker_id=marker.id)


@dataclass(eq=False)
class RenderBody:
    """One rigid body to draw: the hull box faces (with their stickers) and stickers on no hull face."""

    name: str
    layout: MarkerLayout
    faces: list
    loose_stickers: list
    hull_half: np.ndarray | None

    @classmethod
    def from_layout(cls, layout: MarkerLayout, albedo: float, cfg: RenderConfig) -> "RenderBody":
        stickers = [_sticker(m, cfg.quiet_zone_cells, cfg.paper_albedo, cfg.ink_albedo, cfg.max_texture_level)
                    for m in layout.markers]
        faces, hull_half = [], None
        if layout.hull is not None:
            T, h = np.asarray(layout.hull.T_body_box, float), np.asarray(layout.hull.half_extents, float)
            hull_half = h
            R, p = T[:3, :3], T[:3, 3]
            for k in range(3):
                i, j = (k + 1) % 3, (k + 2) % 3
                for sgn in (1.0, -1.0):
                    n = sgn * R[:, k]
                    e1, e2 = R[:, i], sgn * R[:, j]  # e1 x e2 = n
                    faces.append(_plain_face(p + sgn * h[k] * R[:, k], e1, e2, h[i], h[j], albedo,
                                             cfg.max_texture_level))
        loose = []
        for s in stickers:
            for f in faces:
                if f.normal @ s.normal > 1 - 1e-9 and abs((s.c - f.c) @ f.normal) < 1e-6:
                    f.stickers.append(s)
                    rel = f.corners - s.c  # face corners in the sticker's axes
                    inside = np.all(np.abs(rel @ s.e1) <= s.h1 + 1e-9) and np.all(np.abs(rel @ s.e2) <= s.h2 + 1e-9)
                    f.covered |= bool(inside)
                    break
            else:
                loose.append(s)
        return cls(layout.name, layout, faces, loose, hull_half)


# ------------------------------------------------------------------------------------------ renderer


class MarkerSceneRenderer:
    """Draws the gripper and the object (any :class:`~telecosim.models.markers.MarkerLayout` s) seen by the camera.

    ``render(T_cam_gripper, T_cam_object)`` -> (H, W) uint8 frame (a pose of None leaves that body out);
    :meth:`render_bodies` takes one pose per body in ``bodies`` order. ``blur_px`` / ``noise_std`` override
    the config's for one call; ``last_timing`` holds the cost [s] of the last frame's phases.
    """

    def __init__(self, intrinsics: CameraIntrinsics | None = None, gripper_layout_: MarkerLayout | None = None,
                 object_layout_: MarkerLayout | None = None, config: RenderConfig | None = None,
                 seed: int | None = 0, **config_overrides):
        self.intrinsics = intrinsics or CameraIntrinsics()
        base = config or RenderConfig()
        self.config = RenderConfig(**{**base.__dict__, **config_overrides}) if config_overrides else base
        cfg = self.config
        g = gripper_layout_ if gripper_layout_ is not None else gripper_layout()
        o = object_layout_ if object_layout_ is not None else object_layout()
        self.bodies = [RenderBody.from_layout(g, cfg.gripper_albedo, cfg),
                       RenderBody.from_layout(o, cfg.object_albedo, cfg)]
        self._K = self.intrinsics.K
        self._W, self._H = self.intrinsics.width, self.intrinsics.height
        l = np.asarray(cfg.light_dir_cam, float)
        self._light = l / np.linalg.norm(l)
        self.background = self._make_background()
        self._noise_buf = np.empty_like(self.background)
        self._blurred_bg: dict = {}  # blur sigma -> blurred background; ("uint8", sigma) -> it rounded
        self._texel_px: dict = {}    # (id(quad), supersample) -> texel size [buffer px at 1 m] per level
        self._seed = seed
        self.rng = np.random.default_rng(seed)
        self.last_timing: dict[str, float] = {}
        self.last_drawn: dict[str, list[int]] = {}

    def reset(self, seed: int | None = None) -> None:
        """Restart the noise stream (from ``seed``, or the constructor's)."""
        self.rng = np.random.default_rng(self._seed if seed is None else seed)

    # -- background

    def _make_background(self) -> np.ndarray:
        cfg = self.config
        W, H = self._W, self._H
        u = np.linspace(-0.5, 0.5, W, dtype=np.float32)
        v = np.linspace(-0.5, 0.5, H, dtype=np.float32)
        bg = cfg.background_level + cfg.background_gradient[0] * u[None, :] + cfg.background_gradient[1] * v[:, None]
        if cfg.background_texture_std > 0:
            rng = np.random.default_rng(cfg.background_seed)
            s = cfg.background_texture_scale_px
            small = rng.standard_normal((max(2, int(H / s) + 2), max(2, int(W / s) + 2))).astype(np.float32)
            tex = cv2.resize(small, (W, H), interpolation=cv2.INTER_CUBIC)
            tex = cv2.GaussianBlur(tex, (0, 0), 0.5 * s)
            tex *= cfg.background_texture_std / max(float(tex.std()), 1e-9)
            bg = bg + tex
        return np.ascontiguousarray(bg, dtype=np.float32)

    # -- drawing

    def _level(self, quad: _Quad, Z_min: float, s: int) -> int:
        """Finest texture level whose texels are >= ``texel_subpx`` buffer pixels at depth Z_min (``s``: the
        buffer's supersampling)."""
        sizes = self._texel_px.get((id(quad), s))
        if sizes is None:  # f * texel_m(k), per level: the same products as computed per call before
            f = min(self.intrinsics.px, self.intrinsics.py) * s
            sizes = self._texel_px[(id(quad), s)] = [f * quad.texel_m(k) for k in range(quad.pyramid.max_level + 1)]
        level, smallest = 0, self.config.texel_subpx
        for k, size in enumerate(sizes):
            if size / Z_min >= smallest:
                level = k
            else:
                break
        return level

    def _face_ops(self, body: RenderBody, T: np.ndarray) -> list:
        """Back-face-culled quads of one body, near-clipped and projected: [(quad, R, t, shade, uv, clipped)]."""
        R, t = T[:3, :3], T[:3, 3]
        near = self.config.near
        ops = []

        def add(quad, shade):
            P = transform_points(T, quad.corners)
            clipped = bool(np.any(P[:, 2] < near))
            if clipped:
                P = clip_polygon_near(P, near)
                if len(P) < 3:
                    return
            uv = self.intrinsics.pixels_from_normalized(normalized(P))
            ops.append((quad, R, t, shade, uv, clipped, float(P[:, 2].min())))

        for face in body.faces:
            n_cam = R @ face.normal
            if n_cam @ (R @ face.c + t) >= 0.0:  # faces away from (or edge-on to) the optical centre
                continue
            shade = self._shade(n_cam)
            if not face.covered:
                add(face, shade)
            for s in face.stickers:
                add(s, shade)
        for s in sorted(body.loose_stickers, key=lambda s: -float(np.linalg.norm(R @ s.c + t))):
            n_cam = R @ s.normal
            if n_cam @ (R @ s.c + t) < 0.0:
                add(s, self._shade(n_cam))
        return ops

    def _draw_quad(self, buf: np.ndarray, S: np.ndarray, op, s: int) -> bool:
        """Warp one textured rectangle into the buffer ``buf`` (float32, in place) supersampled ``s`` times;
        ``S`` maps frame pixels to buffer pixels. False if nothing was drawn."""
        quad, R, t, shade, uv, clipped, Z_min = op
        Hb, Wb = buf.shape
        xy = uv * S[0, 0] + S[:2, 2]
        (xmin, ymin), (xmax, ymax) = xy.min(axis=0).tolist(), xy.max(axis=0).tolist()
        x0 = max(0, int(math.floor(xmin)) - 1)
        y0 = max(0, int(math.floor(ymin)) - 1)
        x1 = min(Wb - 1, int(math.ceil(xmax)) + 1)
        y1 = min(Hb - 1, int(math.ceil(ymax)) + 1)
        if x1 < x0 or y1 < y0:
            return False
        tex = quad.pyramid.get(self._level(quad, Z_min, s))
        n2, n1 = tex.shape[:2]
        t1, t2 = 2.0 * quad.h1 / n1, 2.0 * quad.h2 / n2
        # texel (a, b) -> quad coordinates (x, y) -> camera point c + x e1 + y e2 -> frame pixel -> buffer
        A = np.array([[t1, 0.0, -quad.h1 + 0.5 * t1], [0.0, t2, -quad.h2 + 0.5 * t2], [0.0, 0.0, 1.0]])
        M = np.empty((3, 3))  # columns R e1, R e2, R c + t (as np.column_stack, without its overhead)
        M[:, 0] = R @ quad.e1
        M[:, 1] = R @ quad.e2
        M[:, 2] = R @ quad.c + t
        Hm = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]]) @ S @ self._K @ M @ A
        w, h = x1 - x0 + 1, y1 - y0 + 1
        warped = cv2.warpPerspective(tex, Hm, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                     borderValue=(0.0, 0.0, 0.0, 0.0))
        if clipped:  # keep only the pixels whose ray meets the front (Z >= near) part of the plane
            poly = clip_polygon_rect(xy - [x0, y0], -1.0, -1.0, w, h)
            mask = np.zeros((h, w), np.float32)
            if len(poly) >= 3:
                cv2.fillConvexPoly(mask, np.round(poly * 16).astype(np.int32), 1.0, cv2.LINE_8, 4)
            warped *= mask[..., None]
        roi = buf[y0:y1 + 1, x0:x1 + 1]
        roi *= 1.0 - warped[..., 1]
        roi += shade * warped[..., 0]
        return True

    def _shade(self, n_cam: np.ndarray) -> float:
        return self.config.ambient + self.config.diffuse * max(0.0, float(n_cam @ self._light))

    def _order(self, items: list[tuple[RenderBody, np.ndarray]]) -> list[int]:
        """Painter's order (indices, back to front): pairwise separating-plane order, else centre depth."""
        n = len(items)

        def centre(k):
            body, T = items[k]
            if body.layout.hull is not None:
                return (T @ body.layout.hull.T_body_box)[:3, 3]
            return T[:3, 3]

        dist = [float(np.linalg.norm(centre(k))) for k in range(n)]
        before = {k: set() for k in range(n)}  # before[k]: items to draw before k
        for a in range(n):
            for b in range(a + 1, n):
                (ba, Ta), (bb, Tb) = items[a], items[b]
                rel = 0
                if ba.hull_half is not None and bb.hull_half is not None:
                    rel = occlusion_order(Ta @ ba.layout.hull.T_body_box, ba.hull_half,
                                          Tb @ bb.layout.hull.T_body_box, bb.hull_half)
                if rel == 0:
                    rel = 1 if dist[a] < dist[b] else -1
                (before[a] if rel > 0 else before[b]).add(b if rel > 0 else a)
        order, left = [], set(range(n))
        while left:  # Kahn; a cycle (impossible for 2 bodies) is broken by depth
            ready = [k for k in left if not (before[k] & left)] or [max(left, key=lambda k: dist[k])]
            k = max(ready, key=lambda k: dist[k])
            order.append(k)
            left.remove(k)
        return order

    def draw(self, poses) -> np.ndarray:
        """Noise- and blur-free float32 frame with ``bodies[k]`` at ``poses[k]`` (None: not drawn).

        The bodies are drawn into a buffer ``supersample`` times finer than the frame over their bounding
        rectangle (one buffer for bodies whose rectangles overlap; initialised with the bilinearly upsampled
        background), which is then box-averaged (``INTER_AREA``) into the frame: each frame pixel is the
        mean of s x s point samples of the bilinearly filtered textures (pixel-area integration)."""
        frame = self.background.copy()
        band = self._draw_band(poses)
        if band is not None:
            frame[band[0]:band[0] + len(band[1])] = band[1]
        return frame

    def _draw_band(self, poses, supersample: int | None = None):
        """The rows of :meth:`draw`'s frame in which it differs from the background: ``(r0, rows)`` with
        ``rows`` = frame[r0:r1] (float32, full width), or None if no body is drawn. Full-width rows, so
        that every OpenCV call sees its data with the frame's layout (row stride) as before.
        ``supersample``: the buffer's (None: the config's)."""
        items = [(b, np.asarray(T, float)) for b, T in zip(self.bodies, poses, strict=True) if T is not None]
        self.last_drawn = {b.name: [] for b in self.bodies}
        ops = []
        for k in self._order(items):
            body, T = items[k]
            ops.extend((body.name, op) for op in self._face_ops(body, T))
        if not ops:
            return None
        W, H = self._W, self._H
        groups = []  # [rect (u0, v0, u1, v1), ops]: bodies whose rectangles overlap share one buffer
        for name in dict.fromkeys(n for n, _ in ops):
            uv = np.vstack([op[4] for n, op in ops if n == name])
            rect = [max(0, int(math.floor(uv[:, 0].min())) - 2), max(0, int(math.floor(uv[:, 1].min())) - 2),
                    min(W, int(math.ceil(uv[:, 0].max())) + 3), min(H, int(math.ceil(uv[:, 1].max())) + 3)]
            if rect[2] <= rect[0] or rect[3] <= rect[1]:
                continue
            names = {name}
            for g in list(groups):
                r = g[0]
                if rect[0] < r[2] and r[0] < rect[2] and rect[1] < r[3] and r[1] < rect[3]:
                    rect = [min(rect[0], r[0]), min(rect[1], r[1]), max(rect[2], r[2]), max(rect[3], r[3])]
                    names |= g[1]
                    groups.remove(g)
            groups.append((rect, names))
        if not groups:
            return None
        r0, r1 = min(g[0][1] for g in groups), max(g[0][3] for g in groups)
        frame = self.background[r0:r1].copy()  # frame rows r0 .. r1 - 1
        s = int(self.config.supersample if supersample is None else supersample)
        for (u0, v0, u1, v1), names in groups:
            w, h = u1 - u0, v1 - v0
            # frame pixel (u, v) -> buffer pixel (s (u - u0) + (s - 1) / 2, ...): pixel centres to sub-pixel centres
            S = np.array([[s, 0.0, -s * u0 + 0.5 * (s - 1)], [0.0, s, -s * v0 + 0.5 * (s - 1)], [0.0, 0.0, 1.0]])
            bg = frame[v0 - r0:v1 - r0, u0:u1]
            buf = cv2.resize(bg, (w * s, h * s), interpolation=cv2.INTER_LINEAR) if s > 1 else bg.copy()
            for name, op in ops:  # painter's order
                if name in names and self._draw_quad(buf, S, op, s) and op[0].marker_id is not None:
                    self.last_drawn[name].append(op[0].marker_id)
            frame[v0 - r0:v1 - r0, u0:u1] = cv2.resize(buf, (w, h), interpolation=cv2.INTER_AREA) if s > 1 else buf
        return r0, frame

    def _blurred_background(self, blur: float) -> np.ndarray:
        out = self._blurred_bg.get(blur)
        if out is None:
            out = self._blurred_bg[blur] = cv2.GaussianBlur(self.background, (0, 0), blur)
        return out

    def render_bodies(self, poses, blur_px: float | None = None, noise_std: float | None = None,
                      rng: np.random.Generator | None = None, regions=None,
                      supersample: int | None = None) -> np.ndarray:
        """uint8 frame with ``bodies[k]`` at ``poses[k]`` (4x4 T_cam_body, or None: not drawn).

        Computed as the blur of :meth:`draw`'s frame plus noise, but only the rows near the drawn bodies
        are blurred: elsewhere the blurred frame is the (cached) blurred background, exactly -- a blurred
        row depends only on the input rows within the kernel radius (<= 4 sigma + 1, OpenCV's kernel for
        float images has 2 round(4 sigma) + 1 taps), and the blur of a band of full-width rows equals the
        blur of the whole frame on the band's rows that are farther than that radius from its cut ends.

        ``regions`` [(x, y, w, h)]: blur, add noise to and round only these rectangles (see
        :meth:`_render_regions`); every other pixel is the noise-free blurred background. None: the whole
        frame. ``supersample``: the config's replaced for this frame (1: the bodies drawn at frame
        resolution, without the anti-aliasing buffer)."""
        t0 = time.perf_counter()
        cfg = self.config
        blur = float(cfg.blur_px if blur_px is None else blur_px)
        noise = float(cfg.noise_std if noise_std is None else noise_std)
        rng = self.rng if rng is None else rng
        band = self._draw_band(poses, supersample)
        t1 = time.perf_counter()
        if regions is not None:
            out, t2 = self._render_regions(band, blur, noise, rng, regions)
        else:
            base, a0, a1, rows = self._blurred_rows(band, blur)
            t2 = time.perf_counter()
            out = self._noisy_frame(base, a0, a1, rows, noise, rng)
        t3 = time.perf_counter()
        self.last_timing = {"draw": t1 - t0, "blur": t2 - t1, "noise": t3 - t2, "total": t3 - t0}
        return out

    def _blurred_rows(self, band, blur: float):
        """The blurred frame as ``(base, a0, a1, rows)``: rows [a0, a1) are ``rows``, the others ``base``'s."""
        H = self._H
        base = self._blurred_background(blur) if blur > 0 else self.background
        if band is None:
            return base, 0, 0, None
        r0, rows = band
        r1 = r0 + len(rows)
        if blur <= 0:
            return base, r0, r1, rows
        m = _blur_radius(blur)
        lo, hi = max(0, r0 - 2 * m), min(H, r1 + 2 * m)  # input rows blurred ...
        a0, a1 = max(0, r0 - m), min(H, r1 + m)  # ... output rows kept (= whole-frame blur)
        src = self.background[lo:hi].copy()
        src[r0 - lo:r1 - lo] = rows
        return base, a0, a1, cv2.GaussianBlur(src, (0, 0), blur)[a0 - lo:a1 - lo]

    def _noisy_frame(self, base, a0, a1, rows, noise: float, rng) -> np.ndarray:
        """Noise + the blurred frame, rounded to nearest (half to even) and saturated to uint8."""
        H = self._H
        parts = ((0, a0, base[:a0]), (a0, a1, rows if a1 > a0 else None), (a1, H, base[a1:]))
        if noise <= 0:
            frame = self._noise_buf
            frame[:] = base
            if a1 > a0:
                frame[a0:a1] = rows
            cv2.max(frame, 0.0, dst=frame)
            return cv2.convertScaleAbs(frame)
        noise_img = self._noise_image(self._noise_buf, noise, rng, seed=True)
        out = np.empty((H, self._W), np.uint8)
        for lo, hi, img in parts:
            if hi > lo:  # the float sum saturated to uint8 in one pass (= max(., 0), then convertScaleAbs)
                cv2.add(noise_img[lo:hi], img, dst=out[lo:hi], dtype=cv2.CV_8U)
        return out

    def _noise_image(self, buf: np.ndarray, noise: float, rng, seed: bool) -> np.ndarray:
        """Gaussian noise of std ``noise`` in ``buf``'s shape: ``cv2.randn`` into ``buf`` (after seeding
        OpenCV's RNG from ``rng`` when ``seed``) with ``fast_noise``, else drawn by ``rng``."""
        if not self.config.fast_noise:
            return rng.standard_normal(buf.shape, dtype=np.float32) * np.float32(noise)
        if seed:
            cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
        cv2.randn(buf, 0.0, noise)
        return buf

    def _render_regions(self, band, blur: float, noise: float, rng, regions):
        """The frame of :meth:`render_bodies` blurred, noised and rounded only in ``regions``.

        The rectangles are widened to whole groups of ``_COLUMN_ALIGN`` columns and merged where they
        overlap (:func:`aligned_regions`); each is blurred from its own crop of the drawn frame, grown by
        twice the kernel radius and aligned the same way, so that OpenCV's vector loops cover its columns
        as in the whole frame: without noise, the pixels of the rectangles are those of the whole frame
        bit for bit (tested). The noise differs: with ``fast_noise`` OpenCV's RNG is seeded once per frame
        from ``rng`` as for a whole frame and then draws the rectangles in order (so ``rng`` advances as
        for a whole frame); without, ``rng`` draws them. Every other pixel is the noise-free blurred
        background, rounded: the bodies are not drawn there. Returns (frame, time the blur ended)."""
        W, H = self._W, self._H
        out = self._background_uint8(blur).copy()
        rects = aligned_regions(regions, W, H)
        crops = [self._blurred_crop(band, blur, rect) for rect in rects]
        t_blur = time.perf_counter()
        if noise > 0 and self.config.fast_noise:
            cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
        for (x0, y0, x1, y1), img in zip(rects, crops):
            if noise > 0:
                noise_img = self._noise_image(np.empty(img.shape, np.float32), noise, rng, seed=False)
                out[y0:y1, x0:x1] = cv2.add(noise_img, img, dtype=cv2.CV_8U)
            else:
                out[y0:y1, x0:x1] = cv2.convertScaleAbs(cv2.max(img, 0.0))
        return out, t_blur

    def _blurred_crop(self, band, blur: float, rect) -> np.ndarray:
        """The blurred frame (float32) on ``rect`` = (x0, y0, x1, y1), columns aligned: the blur of a crop of
        :meth:`_draw_band`'s frame grown by twice the kernel radius (columns aligned too), which equals the
        whole frame's blur there bit for bit (tested)."""
        W, H = self._W, self._H
        x0, y0, x1, y1 = rect
        m = _blur_radius(blur) if blur > 0 else 0
        ly, hy = max(0, y0 - 2 * m), min(H, y1 + 2 * m)
        lx, hx = _align_down(max(0, x0 - 2 * m)), min(W, _align_up(x1 + 2 * m))
        src = self.background[ly:hy, lx:hx].copy()
        if band is not None:
            r0, rows = band
            o0, o1 = max(ly, r0), min(hy, r0 + len(rows))
            if o1 > o0:
                src[o0 - ly:o1 - ly] = rows[o0 - r0:o1 - r0, lx:hx]
        if blur > 0:
            src = cv2.GaussianBlur(src, (0, 0), blur)
        return src[y0 - ly:y1 - ly, x0 - lx:x1 - lx]

    def _background_uint8(self, blur: float) -> np.ndarray:
        key = ("uint8", blur if blur > 0 else 0.0)
        out = self._blurred_bg.get(key)
        if out is None:
            base = self._blurred_background(blur) if blur > 0 else self.background
            out = self._blurred_bg[key] = cv2.convertScaleAbs(cv2.max(base, 0.0))
        return out

    def render(self, T_cam_gripper=None, T_cam_object=None, **kw) -> np.ndarray:
        """Frame of the gripper at ``T_cam_gripper`` and the object at ``T_cam_object`` (None: absent)."""
        return self.render_bodies([T_cam_gripper, T_cam_object], **kw)
