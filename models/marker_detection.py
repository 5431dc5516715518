"""Image-based marker vision: render -> ``cv2.aruco`` detection -> edge-fit corner refinement -> the same
:class:`telecosim.models.vision.MarkerPoseEstimator` as the projected-corner mode (interface ``corners_by_id``).

:class:`RenderedMarkerVision` is a drop-in alternative to :class:`telecosim.models.vision.ProjectedCornerVision`:
``measure(T_cam_gripper_true, T_cam_object_true, t) -> (gripper PoseMeasurement, object PoseMeasurement)``;
it renders the frame with :class:`telecosim.models.render.MarkerSceneRenderer` (``last_frame``), detects the markers
(``last_detections``: a :class:`Detections`), gives each body the corners of its layout's ids and estimates
its pose (multi-marker SQPnP + LM, single-marker IPPE with the previous estimate, gating, hold).

Corner bias and its correction
------------------------------
The corners ``cv2.aruco`` returns lie INSIDE the true black square: the contour of the thresholded blob
runs along the centres of its boundary pixels (about half a pixel inside the edge), and
``CORNER_REFINE_SUBPIX`` (``cornerSubPix``, a saddle-point model) only partly undoes it at an L-shaped
corner. Measured on rendered markers against the exactly projected corners, along the outward corner
bisector, mean over ~730 corners of markers with cells >= 3 px (``benchmarks/vision_frame.py --bias``):
``NONE`` -0.53 / -0.62 px, ``SUBPIX`` -0.20 / -0.36 px, ``CONTOUR`` -0.68 / -0.76 px (noise-free /
blur 0.8 px + noise 2 grey levels). A 39 px marker at 1 m shrinks by ~0.5 px per side with ``SUBPIX``:
depth +0.7 to +1.3 cm. :func:`refine_corners` removes it: for each of the four edges it samples 24 intensity
profiles across the edge (bilinear, 13 samples over +-w px, w = half a marker cell, clipped to 1-3 px, away
from the corners), takes each profile's step position from its area (``d0 = w - integral of
(I - I_in) / (I_out - I_in)``, exact for any symmetric blur once the window is centred on the edge), fits a
line to the edge points (least squares, one 3-sigma MAD rejection) and intersects adjacent lines; passes
are repeated, re-centred on the previous lines, until the corners move < 0.03 px (at most 4). After it:
mean +0.008 / +0.007 px, median |error| 0.008 / 0.026 px, p95 0.044 / 0.11 px. The fit needs the black
border resolved: markers whose cells are < 3 px across an edge (foreshortened beyond ~65-70 deg) keep
errors of 0.2-0.7 px, and a failed fit (``Detections.refined`` False) is not used by default
(``drop_unrefined``) while the body has another marker.

Tracking (``roi_tracking=True``; off by default here, on in the Vision unit): while both bodies are tracked
(the last frame gave each a valid estimate, at most ``roi_max_age`` old), the detector runs only on the
bounding rectangles of each body's marker corners projected with its last estimate (+ ``roi_margin_px``
and 25 % of the size), merged when they overlap; corners found in a crop are offset back to image
coordinates and refined on the whole frame. The whole image is searched when a body is lost (its last
frame was not valid) and every ``full_search_every``-th frame (0 = only on loss), so that a body that
reappears away from where it was last seen is found at once, and at the latest N frames later.

Rendering only what is searched (``render_regions=True``, with tracking; off by default here, on in the
Vision unit): on a frame searched only in the regions, the renderer blurs, adds noise to and rounds only
those regions grown by ``render_margin_px`` (the edge fit samples up to ~4 px outside a marker found in a
region); the rest of the frame is the noise-free background. Without noise these pixels are those of the
whole frame bit for bit, so the detections are too; with noise, the noise of the regions is a different
draw (OpenCV's RNG seeded once per frame as before, so the whole frames, searched everywhere, get the same
noise as without the switch). ``measure(..., whole_frame=True)`` renders the whole frame anyway (a frame to
be saved).

Lean tracked frames (``lean_tracking``: a :class:`LeanTracking`, or True for its defaults; off by default,
and in the Vision unit): a frame searched only in the regions is thresholded by ArUco with fewer windows
(and, optionally, its bodies drawn at frame resolution, without cornerSubPix, with fewer edge-fit passes);
frames searched whole are computed in full, bit for bit as without it. Cheaper frames, other results,
within the accuracy bounds (docs/vision.md).
"""

from __future__ import annotations

import math
import time
import weakref
from dataclasses import dataclass, field

import numpy as np

from telecosim.models import markers
from telecosim.models.camera import CameraIntrinsics, project
from telecosim.models.lazy import lazy_module
from telecosim.models.markers import MarkerLayout
from telecosim.models.poses import matrix_from_quat
from telecosim.models.render import MarkerSceneRenderer, RenderConfig, aruco_dictionary
from telecosim.models.vision import EstimatorConfig, MarkerPoseEstimator, PoseMeasurement, ProjectedCornerVision

cv2 = lazy_module("cv2")   # imported on first use (models/lazy.py)

# ------------------------------------------------------------------------------------------ detector


def default_detector_parameters() -> "cv2.aruco.DetectorParameters":
    """``DetectorParameters`` used here: sub-pixel (saddle) corner refinement as the start of the edge fit,
    and a lower minimum marker perimeter (markers are 26-80 px wide at 0.5-1.5 m)."""
    p = cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    p.cornerRefinementWinSize = 3
    p.cornerRefinementMaxIterations = 30
    p.cornerRefinementMinAccuracy = 0.01
    p.minMarkerPerimeterRate = 0.02  # x max(W, H): >= 12.8 px at 640 px wide
    p.adaptiveThreshWinSizeMin = 5
    p.adaptiveThreshWinSizeMax = 25
    p.adaptiveThreshWinSizeStep = 10
    return p


# ------------------------------------------------------------------------------------------ corner refinement


def _bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear samples of a 2-D image at float (x, y) (pixel centres at integers); (values, inside)."""
    vals, inside = _bilinear_xy(img, np.stack([np.asarray(x, float), np.asarray(y, float)]))
    return vals, inside.all(axis=0)


_BILINEAR_CONSTANTS: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray]] = {}  # (H, W, ndim) -> ...


def _bilinear_constants(H: int, W: int, ndim: int) -> tuple[np.ndarray, np.ndarray]:
    """For points ``P`` (2, ...) with ``ndim`` axes in an (H, W) image: the upper clip bounds (2, 1, ..., 1)
    (W - 1.001, H - 1.001) and the int32 flat offsets (4, 1, ..., 1) 0, 1, W, W + 1 of the four neighbours."""
    key = (H, W, ndim)
    const = _BILINEAR_CONSTANTS.get(key)
    if const is None:
        tail = (1,) * (ndim - 1)
        const = _BILINEAR_CONSTANTS[key] = (np.array((W - 1.001, H - 1.001)).reshape((2,) + tail),
                                            np.array([0, 1, W, W + 1], np.int32).reshape((4,) + tail))
    return const


def _bilinear_xy(img: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_bilinear` at points ``P`` = (x, y) stacked on the first axis; (values, inside per coordinate)."""
    H, W = img.shape
    upper, offsets = _bilinear_constants(H, W, P.ndim)
    Pc = np.maximum(P, 0)  # np.clip(P, 0, (W - 1.001, H - 1.001)) per coordinate
    np.minimum(Pc, upper, out=Pc)
    inside = Pc == P  # in [0, W - 1.001] x [0, H - 1.001] (and not nan)
    P0 = Pc.astype(np.int32)
    f = (Pc - P0).astype(np.float32)
    fx, fy = f[0], f[1]
    i = P0[1] * W
    i += P0[0]
    # the four neighbours (a b / c d) in one gather: flat[i], flat[i + 1], flat[i + W], flat[i + W + 1]
    a, b, c, d = img.reshape(-1).take(i + offsets).astype(np.float32)
    b -= a  # top = a + fx (b - a), bot = c + fx (d - c), top + fy (bot - top), as float32
    b *= fx
    a += b
    d -= c
    d *= fx
    c += d
    c -= a
    c *= fy
    a += c
    return a, inside


def _cross2(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


_NEXT = np.array([1, 2, 3, 0])  # edge k runs from corner k to corner k + 1 ...
_PREV = np.array([3, 0, 1, 2])  # ... and corner k is the intersection of edges k - 1 and k
_N_PROFILE = 13  # samples per profile across an edge: w / 6 <= 0.5 px apart
_PROFILE = np.linspace(-1.0, 1.0, _N_PROFILE)
_ALONG: dict[int, np.ndarray] = {}  # ns -> np.linspace(0, 1, ns)


def _edge_pass(img, corners, half_width_cells: float, min_contrast: float, ns: int = 24):
    """One refinement pass over the four edges of M markers at once (edge k: corner k -> k + 1).

    ``corners`` (M, 4, 2) -> (new corners (M, 4, 2): intersections of the fitted edge lines, ok (M,))."""
    along = _ALONG.get(ns)
    if along is None:
        along = _ALONG[ns] = np.linspace(0.0, 1.0, ns)
    p0 = corners
    p1 = corners[:, _NEXT]
    d = p1 - p0
    L = np.hypot(d[..., 0], d[..., 1])  # (M, 4)
    good = L.min(axis=1) >= 6.0
    np.maximum(L, 1e-9, out=L)
    tdir = d / L[..., None]
    tx, ty = tdir[..., 0], tdir[..., 1]
    tT = tdir.transpose(2, 0, 1)  # (2, M, 4) views: (x, y) on the first axis
    centre = np.add.reduce(corners, axis=1, keepdims=True) / 4  # = corners.mean(axis=1, keepdims=True)
    mid = 0.5 * (p0 + p1) - centre
    # outward normals n = +-(-ty, tx): the sign of the side of the edge's middle (np.sum over 2 = a + b)
    flip = (mid[..., 0] * -ty + mid[..., 1] * tx) < 0
    nx = np.where(flip, ty, -ty)  # -ty * -1.0, exactly
    ny = np.where(flip, -tx, tx)
    rel = p0 - centre
    cell = np.abs(rel[..., 0] * nx + rel[..., 1] * ny) / 3.0  # the black square is 6 cells wide
    w = np.minimum(np.maximum(half_width_cells * cell, 1.0), 3.0)  # np.clip(., 1, 3), (M, 4)
    offs = _PROFILE * w[..., None]  # (M, 4, nd)
    margin = np.minimum(w + 2.0, 0.3 * L)
    s = margin[..., None] + (L - 2 * margin)[..., None] * along  # (M, 4, ns)
    nT = np.stack([nx, ny])
    # sample points p0 + s tdir + offs n, (2, M, 4, ns, nd) (the same operations as on (x, y) pairs)
    P = (p0.transpose(2, 0, 1)[..., None] + s * tT[..., None])[..., None] + (offs * nT[..., None])[:, :, :, None, :]
    vals, inside = _bilinear_xy(img, P)
    lo = (vals[..., 0] + vals[..., 1]) / 2  # = vals[..., :2].mean(axis=-1), in float32
    hi = (vals[..., -2] + vals[..., -1]) / 2
    contrast = hi - lo
    ok = (inside[0] & inside[1]).all(-1) & (contrast > min_contrast)
    q = vals
    q -= lo[..., None]
    q /= np.where(ok, contrast, 1.0)[..., None]
    step = (offs[..., 1] - offs[..., 0])[..., None]
    area = step * (q.sum(axis=-1) - 0.5 * (q[..., 0] + q[..., -1]))  # trapezoid over [-w, w]
    d0 = w[..., None] - area  # step position along n, per profile (M, 4, ns)
    keep = ok & (np.abs(d0) < w[..., None])
    basis = np.stack([np.ones_like(s), s, s * s, d0, s * d0])  # kw * (1, s, s s, d0, s d0): kw s s = (kw s) s
    a = b = None
    for it in range(2):  # weighted least squares d0 = a + b s per edge, then again without the outliers
        S0, S1, S2, T0, T1 = (basis * keep).sum(-1)
        det = S0 * S2 - S1 * S1
        big = np.abs(det) > 1e-9
        good &= ((S0 >= 4) & big).all(axis=1)  # S0: a count of profiles (never nan)
        det = np.where(big, det, 1.0)
        a = (S2 * T0 - S1 * T1) / det
        b = (S0 * T1 - S1 * T0) / det
        if it == 1:
            break  # the outliers of the final fit are not needed
        res = np.abs(d0 - (a[..., None] + b[..., None] * s))
        srt = np.sort(np.where(keep, res, np.inf), axis=-1).reshape(-1, ns)  # median of the kept residuals
        cnt = keep.sum(-1).reshape(-1)
        rows = np.arange(len(cnt))
        mad = 0.5 * (srt[rows, np.maximum(cnt - 1, 0) // 2] + srt[rows, np.minimum(cnt // 2, ns - 1)])
        keep &= res <= np.maximum(4.4478 * mad.reshape(det.shape), 0.1)[..., None]  # 3 sigma (1.4826 MAD)
    n = nT.transpose(1, 2, 0)
    q0 = p0 + a[..., None] * n  # a point of each fitted line (at s = 0) ...
    u = tdir + b[..., None] * n  # ... and its direction
    # corner k = intersection of line k - 1 and line k
    qp, up = q0[:, _PREV], u[:, _PREV]
    den = _cross2(up, u)
    good &= np.abs(den).min(axis=1) > 1e-6
    den = np.where(np.abs(den) > 1e-6, den, 1.0)
    tt = _cross2(q0 - qp, u) / den
    new = qp + tt[..., None] * up
    good &= np.isfinite(new).reshape(len(new), 8).all(axis=1)  # all 4 corners, x and y
    return np.where(good[:, None, None], new, corners), good


def _longest_move(new, old):
    """Largest corner displacement per marker, (M, 4, 2) -> (M,): np.linalg.norm(new - old, axis=-1).max(-1)
    as numpy computes the norm (the square root of np.add.reduce of the squares)."""
    d = new - old
    d *= d
    return np.sqrt(np.add.reduce(d, axis=-1)).max(axis=-1)


def refine_corners(img: np.ndarray, corners, max_passes: int = 4, tol_px: float = 0.03,
                   half_width_cells: float = 0.5, min_contrast: float = 15.0,
                   max_shift_px: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel corners of markers from straight-line fits to their four black/white edges.

    ``img``: the (H, W) grey frame; ``corners``: (4, 2) or (M, 4, 2) initial corners (ArUco order, within
    ~1 px). Passes are repeated, each centred on the previous one's lines, until no corner moves by more
    than ``tol_px`` (at most ``max_passes``; the first pass uses a window of 0.6 cells, the others
    ``half_width_cells``). Returns ``(corners, ok)`` of the same leading shape; a marker for which a pass
    fails (an edge without enough contrast or profiles, e.g. occluded or too small) or a corner moves more
    than ``max_shift_px`` in all keeps its input corners and gets ok = False.
    """
    c0 = np.asarray(corners, dtype=float)
    single = c0.ndim == 2
    c0 = c0.reshape(-1, 4, 2)
    if len(c0) == 0:
        return c0, np.zeros(0, bool)
    c = c0.copy()
    ok = np.ones(len(c0), bool)
    active = np.ones(len(c0), bool)
    for k in range(max_passes):
        idx = np.flatnonzero(active & ok)
        if len(idx) == 0:
            break
        new, good = _edge_pass(img, c[idx], 0.6 if k == 0 else half_width_cells, min_contrast)
        moved = _longest_move(new, c[idx])
        c[idx] = new
        ok[idx] &= good
        active[idx] = moved > tol_px
    ok &= _longest_move(c, c0) <= max_shift_px
    c = np.where(ok[:, None, None], c, c0)
    return (c[0], bool(ok[0])) if single else (c, ok)


def marker_cell_px(corners) -> float:
    """Smallest width [px] of a marker cell across an edge (distance of the centre from each edge / 3):
    how well the marker's black border is resolved (foreshortening shrinks it across two edges)."""
    c = np.asarray(corners, dtype=float).reshape(4, 2)
    d = np.roll(c, -1, axis=0) - c
    m = c.mean(axis=0)
    dist = np.abs(_cross2(d, m - c)) / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)
    return float(dist.min() / 3.0)


# ------------------------------------------------------------------------------------------ detections


@dataclass
class Detections:
    """One frame's markers: ``corners`` {id: (4, 2)} as given to the estimators (refined when refinement is
    on and succeeded), ``raw_corners`` as returned by ``cv2.aruco`` (ArUco order), ``refined`` {id: bool},
    ``rois`` the (x, y, w, h) rectangles searched, ``n_rejected`` candidate quads that did not decode."""

    corners: dict = field(default_factory=dict)
    raw_corners: dict = field(default_factory=dict)
    refined: dict = field(default_factory=dict)
    rois: list = field(default_factory=list)
    n_rejected: int = 0


@dataclass(frozen=True)
class LeanTracking:
    """What a tracked frame (searched only in the regions predicted from the last estimates) is spared with
    ``RenderedMarkerVision(lean_tracking=...)``; frames searched whole are computed in full. Each field's
    default is the lean one (only ``threshold_windows`` differs from a full frame); the full frame's value
    is in brackets."""

    supersample: int = 2
    """The bodies' anti-aliasing buffer (2, ``RenderConfig.supersample``). 1 draws them at frame resolution:
    about 0.4 ms cheaper, but the gripper's orientation is noisier (experiment 2's task angle p95 0.125 deg,
    above its claim's bound of 0.085)."""
    threshold_windows: tuple[int, ...] = (5, 15)
    """ArUco's adaptive-threshold windows [px] ((5, 15, 25)): one thresholding and contour pass each."""
    subpix: bool = True
    """ArUco's ``cornerSubPix`` step (True). False starts the edge fit from the contour corners (0.6 px inside):
    cheaper, but a marker whose fit then fails keeps those, and a lone one can give a pose centimetres off
    (a 39 mm, 7 deg gripper frame in 5100 of experiment 1's)."""
    max_passes: int = 4
    """Edge-fit passes at most (4)."""

    def __post_init__(self):
        w = tuple(int(x) for x in self.threshold_windows)
        object.__setattr__(self, "threshold_windows", w)   # a tuple of ints (hashable: a key of the detectors)
        if not w or any(x < 3 or x % 2 == 0 for x in w) or len(set(np.diff(w))) > 1 or (len(w) > 1 and w[1] <= w[0]):
            raise ValueError(f"threshold_windows must be odd sizes >= 3 px, ascending in equal steps, got "
                             f"{self.threshold_windows!r}")
        if int(self.supersample) < 1 or int(self.max_passes) < 1:
            raise ValueError(f"supersample and max_passes must be >= 1, got {self.supersample}, {self.max_passes}")

    def detector_parameters(self, base) -> "cv2.aruco.DetectorParameters":
        """``base`` (DetectorParameters) with this thresholding and corner step."""
        p = _copy_parameters(base)
        w = [int(x) for x in self.threshold_windows]
        p.adaptiveThreshWinSizeMin, p.adaptiveThreshWinSizeMax = w[0], w[-1]
        p.adaptiveThreshWinSizeStep = w[1] - w[0] if len(w) > 1 else 1
        if not self.subpix:
            p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
        return p


def _copy_parameters(p) -> "cv2.aruco.DetectorParameters":
    out = cv2.aruco.DetectorParameters()
    for name in dir(p):
        if not name.startswith("_") and not callable(getattr(p, name)):
            setattr(out, name, getattr(p, name))
    return out


class MarkerDetector:
    """``cv2.aruco.ArucoDetector`` (DICT_4X4_50) + :func:`refine_corners`, optionally inside ROIs."""

    def __init__(self, parameters=None, refine: bool = True, refine_options: dict | None = None):
        self.parameters = parameters if parameters is not None else default_detector_parameters()
        self.refine = refine
        self.refine_options = dict(refine_options or {})
        self._detector = cv2.aruco.ArucoDetector(aruco_dictionary(), self.parameters)
        self._lean: dict = {}   # LeanTracking -> (its parameters, its ArucoDetector)

    def detect(self, frame: np.ndarray, rois=None, lean: LeanTracking | None = None) -> Detections:
        """Markers in ``frame`` (uint8), in the whole frame or in ``rois`` [(x, y, w, h)]; ``lean``: detected
        and refined as it says (with ``rois`` only: the whole frame is searched in full)."""
        H, W = frame.shape[:2]
        lean = lean if rois else None
        rois = [(0, 0, W, H)] if not rois else list(rois)
        params, detector = (self.parameters, self._detector) if lean is None else self._lean_detector(lean)
        out = Detections(rois=rois)
        for x, y, w, h in rois:
            sub = frame if (w, h) == (W, H) else frame[y:y + h, x:x + w]
            if (w, h) != (W, H):  # keep the minimum marker perimeter in pixels of the full frame
                p = params
                rate = p.minMarkerPerimeterRate
                p.minMarkerPerimeterRate = min(1.0, rate * max(W, H) / max(w, h))
                detector.setDetectorParameters(p)
                corners, ids, rejected = detector.detectMarkers(sub)
                p.minMarkerPerimeterRate = rate
                detector.setDetectorParameters(p)
            else:
                corners, ids, rejected = detector.detectMarkers(sub)
            out.n_rejected += len(rejected)
            if ids is None:
                continue
            for c, i in zip(corners, ids.ravel()):
                i = int(i)
                c = c.reshape(4, 2).astype(float) + [x, y]
                if i in out.raw_corners:  # seen twice (overlapping ROIs, or a duplicate id): keep the first
                    continue
                out.raw_corners[i] = c
        ids = list(out.raw_corners)
        if self.refine and ids:
            options = self.refine_options if lean is None else {**self.refine_options, "max_passes": lean.max_passes}
            rc, ok = refine_corners(frame, np.array([out.raw_corners[i] for i in ids]), **options)
            for k, i in enumerate(ids):
                out.corners[i], out.refined[i] = rc[k], bool(ok[k])
        else:
            for i in ids:
                out.corners[i], out.refined[i] = out.raw_corners[i], False
        return out

    def _lean_detector(self, lean: LeanTracking):
        found = self._lean.get(lean)
        if found is None:
            p = lean.detector_parameters(self.parameters)
            found = self._lean[lean] = (p, cv2.aruco.ArucoDetector(aruco_dictionary(), p))
        return found


# ------------------------------------------------------------------------------------------ vision


def marker_roi(intrinsics: CameraIntrinsics, layout: MarkerLayout, T_cam_body, margin_px: float):
    """(x, y, w, h) bounding rectangle of the body's marker corners projected with T_cam_body, grown by
    margin_px + 25 % of its size and clipped to the image; None if a corner is not in front or the
    rectangle is (nearly) outside the image."""
    uv, Z = project(intrinsics.K, T_cam_body, _layout_corners(layout))
    if np.any(Z <= 0.02):
        return None
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    grow = margin_px + 0.25 * (hi - lo)
    x0, y0 = np.floor(lo - grow).astype(int)
    x1, y1 = np.ceil(hi + grow).astype(int)
    x0, y0 = max(0, x0), max(0, y0)
    x1, y1 = min(intrinsics.width, x1), min(intrinsics.height, y1)
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    return int(x0), int(y0), int(x1 - x0), int(y1 - y0)


_LAYOUT_CORNERS: "weakref.WeakKeyDictionary[MarkerLayout, np.ndarray]" = weakref.WeakKeyDictionary()


def _layout_corners(layout: MarkerLayout) -> np.ndarray:
    """All the layout's marker corners (body frame), stacked (read-only, once per layout)."""
    pts = _LAYOUT_CORNERS.get(layout)
    if pts is None:
        pts = _LAYOUT_CORNERS[layout] = np.vstack([m.corners_body for m in layout.markers])
        pts.setflags(write=False)
    return pts


def _merge_rois(rois):
    rois = [r for r in rois if r is not None]
    merged = True
    while merged and len(rois) > 1:
        merged = False
        for i in range(len(rois)):
            for j in range(i + 1, len(rois)):
                a, b = rois[i], rois[j]
                if a[0] <= b[0] + b[2] and b[0] <= a[0] + a[2] and a[1] <= b[1] + b[3] and b[1] <= a[1] + a[3]:
                    x0, y0 = min(a[0], b[0]), min(a[1], b[1])
                    x1, y1 = max(a[0] + a[2], b[0] + b[2]), max(a[1] + a[3], b[1] + b[3])
                    rois = [r for k, r in enumerate(rois) if k not in (i, j)] + [(x0, y0, x1 - x0, y1 - y0)]
                    merged = True
                    break
            if merged:
                break
    return rois


class RenderedMarkerVision:
    """Simulated camera + marker detection: render the true poses, detect, estimate each body's pose.

    ``measure(T_cam_gripper_true, T_cam_object_true, t) -> (gripper, object)`` :class:`PoseMeasurement`;
    a pose of None leaves that body out of the image. After a call: ``last_frame`` (uint8), ``last_detections``
    (:class:`Detections`), ``last_timing`` {"render", "detect", "estimate", "total"} [s].
    Deterministic for a given seed and call sequence (the noise is the renderer's seeded Generator).

    Parameters beyond the brief's: ``render_config`` (:class:`~telecosim.models.render.RenderConfig`; its blur/noise
    are replaced by ``blur_px`` / ``noise_std``), ``detector_parameters`` (default
    :func:`default_detector_parameters`), ``refine_corners`` (the edge fit, on), ``roi_tracking``,
    ``roi_margin_px``, ``roi_max_age`` and ``full_search_every`` (tracking, see the module doc), ``render_regions`` and
    ``render_margin_px`` (render only the searched regions, see the module doc), ``lean_tracking`` (a
    :class:`LeanTracking`, or True for its defaults: the cheaper frames searched in regions, see the module
    doc), ``estimator_config``, ``min_cell_px`` (drop markers whose cells are smaller, while the body
    keeps another; 0 = off) and ``drop_unrefined`` (drop markers whose edge fit failed, likewise; on).
    Use :meth:`prime` with the initial poses, as a scenario does with ``set_estimate``, so that a body
    seen through one marker is not ``"ambiguous"``.
    """

    def __init__(
        self,
        intrinsics: CameraIntrinsics | None = None,
        gripper_layout: MarkerLayout | None = None,
        object_layout: MarkerLayout | None = None,
        blur_px: float = 0.8,
        noise_std: float = 2.0,
        seed: int | None = 0,
        render_config: RenderConfig | None = None,
        detector_parameters=None,
        refine_corners: bool = True,
        roi_tracking: bool = False,
        roi_margin_px: float = 20.0,
        roi_max_age: float = 0.2,
        full_search_every: int = 10,
        estimator_config: EstimatorConfig | None = None,
        min_cell_px: float = 0.0,
        drop_unrefined: bool = True,
        render_regions: bool = False,
        render_margin_px: int = 6,
        lean_tracking: LeanTracking | bool | None = None,
    ):
        self.min_cell_px, self.drop_unrefined = float(min_cell_px), bool(drop_unrefined)
        self.intrinsics = intrinsics or CameraIntrinsics()
        self.gripper_layout = gripper_layout if gripper_layout is not None else markers.gripper_layout()
        self.object_layout = object_layout if object_layout is not None else markers.object_layout()
        rc = render_config or RenderConfig()
        rc = RenderConfig(**{**rc.__dict__, "blur_px": float(blur_px), "noise_std": float(noise_std)})
        self.renderer = MarkerSceneRenderer(self.intrinsics, self.gripper_layout, self.object_layout, rc, seed=seed)
        self.detector = MarkerDetector(detector_parameters, refine=refine_corners)
        self.roi_tracking, self.roi_margin_px, self.roi_max_age = roi_tracking, roi_margin_px, roi_max_age
        self.gripper_estimator = MarkerPoseEstimator(self.intrinsics, self.gripper_layout, estimator_config)
        self.object_estimator = MarkerPoseEstimator(self.intrinsics, self.object_layout, estimator_config)
        self.last_frame: np.ndarray | None = None
        self.last_detections: Detections | None = None
        self.last_measurements: tuple[PoseMeasurement, PoseMeasurement] | None = None
        self.last_timing: dict[str, float] = {}
        self._t_valid = [-math.inf, -math.inf]  # time of each body's last valid estimate
        self._tracked = [False, False]          # each body's last frame gave a valid estimate
        self.render_regions, self.render_margin_px = bool(render_regions), int(render_margin_px)
        if self.render_margin_px < 0:
            raise ValueError(f"render_margin_px must be >= 0 px, got {render_margin_px}")
        self.last_rendered_regions: list | None = None  # the regions of the last frame (None: the whole frame)
        self.full_search_every = int(full_search_every)
        if self.full_search_every < 0:
            raise ValueError(f"full_search_every must be >= 0 frames (0 = only on loss), got {full_search_every}")
        self._frames_since_full = 0
        self.lean_tracking = LeanTracking() if lean_tracking is True else (lean_tracking or None)

    def reset(self, seed: int | None = None) -> None:
        """Forget both estimates and restart the noise stream (from ``seed``, or the constructor's)."""
        self.renderer.reset(seed)
        self.gripper_estimator.reset()
        self.object_estimator.reset()
        self._t_valid = [-math.inf, -math.inf]
        self._tracked = [False, False]
        self._frames_since_full = 0

    def prime(self, T_cam_gripper=None, T_cam_object=None, t: float = 0.0) -> None:
        """Give the estimators a known previous pose (e.g. a scenario's initial poses), see
        :meth:`MarkerPoseEstimator.set_estimate`."""
        if T_cam_gripper is not None:
            self.gripper_estimator.set_estimate(T_cam_gripper, t)
            self._t_valid[0], self._tracked[0] = float(t), True
        if T_cam_object is not None:
            self.object_estimator.set_estimate(T_cam_object, t)
            self._t_valid[1], self._tracked[1] = float(t), True

    def _rois(self, t: float):
        """Where to search this frame: None = the whole image (tracking off, a body lost, or the periodic
        full search), else the merged regions predicted from the last estimates."""
        if not self.roi_tracking:
            return None
        self._frames_since_full += 1
        if self.full_search_every and self._frames_since_full >= self.full_search_every:
            return None
        rois = []
        for k, (est, layout) in enumerate(((self.gripper_estimator, self.gripper_layout),
                                           (self.object_estimator, self.object_layout))):
            T = est.last_estimate
            if T is None or not self._tracked[k] or t - self._t_valid[k] > self.roi_max_age:
                return None   # lost: search everywhere
            rois.append(marker_roi(self.intrinsics, layout, T, self.roi_margin_px))
        return _merge_rois(rois) or None

    def detect(self, frame: np.ndarray, t: float = math.inf) -> Detections:
        rois = self._search_regions(t)
        return self.detector.detect(frame, rois, self._lean(rois))

    def _lean(self, rois) -> LeanTracking | None:
        """What this frame is spared: ``lean_tracking`` on a frame searched in regions, else nothing."""
        return None if rois is None else self.lean_tracking

    def _search_regions(self, t: float):
        """:meth:`_rois`, restarting the count to the next full search when it is the whole image (None)."""
        rois = self._rois(t)
        if rois is None:
            self._frames_since_full = 0
        return rois

    def _render_regions(self, rois, whole_frame: bool):
        """The regions to render (the searched ones grown by ``render_margin_px``), None = the whole frame."""
        if rois is None or whole_frame or not self.render_regions:
            return None
        m = self.render_margin_px
        return [(x - m, y - m, w + 2 * m, h + 2 * m) for x, y, w, h in rois]


    def split(self, detections: Detections) -> tuple[dict, dict]:
        """Corners of the gripper's and of the object's ids (others dropped). Per body, markers whose
        smallest cell is under ``min_cell_px`` (or whose refinement failed, with ``drop_unrefined``) are
        dropped while at least one other marker of the body is kept."""
        out = []
        for layout in (self.gripper_layout, self.object_layout):
            d = {i: c for i, c in detections.corners.items() if i in layout}
            good = {i: c for i, c in d.items()   # (the cells of finite corners are >= 0 px: no test at min 0)
                    if (detections.refined[i] or not self.drop_unrefined)
                    and (self.min_cell_px <= 0 or marker_cell_px(c) >= self.min_cell_px)}
            out.append(good if good else d)
        return out[0], out[1]

    def measure(self, T_cam_gripper_true, T_cam_object_true, t: float,
                whole_frame: bool = False) -> tuple[PoseMeasurement, PoseMeasurement]:
        """One frame at time t; ``whole_frame``: render all of it even when only regions are searched."""
        t0 = time.perf_counter()
        rois = self._search_regions(t)  # from the last estimates only: the same before or after rendering
        regions = self._render_regions(rois, whole_frame)
        lean = self._lean(rois)
        frame = self.renderer.render(T_cam_gripper_true, T_cam_object_true, regions=regions,
                                     supersample=None if lean is None else lean.supersample)
        self.last_rendered_regions = regions
        t1 = time.perf_counter()
        det = self.detector.detect(frame, rois, lean)
        t2 = time.perf_counter()
        g, o = self.split(det)
        result = self.gripper_estimator.estimate(g, t), self.object_estimator.estimate(o, t)
        for k, m in enumerate(result):
            if m.valid:
                self._t_valid[k] = float(t)
            self._tracked[k] = m.valid
        t3 = time.perf_counter()
        self.last_frame, self.last_detections, self.last_measurements = frame, det, result
        self.last_timing = {"render": t1 - t0, "detect": t2 - t1, "estimate": t3 - t2, "total": t3 - t0}
        return result


def random_facing_pose(rng: np.random.Generator, layout: MarkerLayout, intrinsics: CameraIntrinsics | None = None,
                       depth=(0.5, 1.5), min_visible: int = 2, pixel_box=(60, 580, 60, 420),
                       max_view_angle_deg: float = 80.0) -> np.ndarray:
    """A random test pose of a body: uniformly random orientation, hull centre at a uniformly random pixel
    of ``pixel_box`` (u0, u1, v0, v1) and depth, resampled until at least ``min_visible`` of its markers
    are visible (:func:`telecosim.models.vision.marker_visibility`: in front, facing the camera within
    ``max_view_angle_deg``, inside the image by 4 px)."""
    intr = intrinsics or CameraIntrinsics()
    vis = ProjectedCornerVision(intr, noise_px=0.0, occlusion=False, max_view_angle_deg=max_view_angle_deg)
    c = layout.hull.T_body_box[:3, 3] if layout.hull is not None else np.zeros(3)
    while True:
        Z = rng.uniform(*depth)
        u, v = rng.uniform(pixel_box[0], pixel_box[1]), rng.uniform(pixel_box[2], pixel_box[3])
        centre = intr.back_project(u, v, Z)
        R = matrix_from_quat(rng.normal(size=4))  # a uniformly random rotation
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, centre - R @ c
        if len(vis.visible_corners(layout, T)) >= min_visible:
            return T


# ------------------------------------------------------------------------------------------ drawing


def draw_detections(frame: np.ndarray, detections: Detections | None, poses, intrinsics: CameraIntrinsics,
                    axis_length: float = 0.04, draw_raw: bool = False) -> np.ndarray:
    """BGR picture of a frame: detected markers (``cv2.aruco.drawDetectedMarkers``, ids) and the axes of the
    estimated bodies (``cv2.drawFrameAxes``: X red, Y green, Z blue). ``poses``: an iterable of
    :class:`PoseMeasurement` or 4x4 ``T_cam_body`` (None skipped); held (not valid) estimates are drawn thin."""
    img = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) if frame.ndim == 2 else frame.copy()
    if detections is not None and detections.corners:
        ids = sorted(detections.corners)
        src = detections.raw_corners if draw_raw else detections.corners
        corners = [np.asarray(src[i], np.float32).reshape(1, 4, 2) for i in ids]
        cv2.aruco.drawDetectedMarkers(img, corners, np.array(ids, np.int32).reshape(-1, 1))
    K, dist = intrinsics.K, intrinsics.dist_coeffs
    for p in poses or ():
        if p is None:
            continue
        if isinstance(p, PoseMeasurement):
            T, thick = p.T_cam_body, 2 if p.valid else 1
        else:
            T, thick = np.asarray(p, float), 2
        if T is None or T[2, 3] <= 0:
            continue
        rvec, _ = cv2.Rodrigues(np.ascontiguousarray(T[:3, :3]))
        cv2.drawFrameAxes(img, K, dist, rvec, T[:3, 3].reshape(3, 1).copy(), axis_length, thick)
    return img
