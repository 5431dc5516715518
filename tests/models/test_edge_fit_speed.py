"""The edge-fit corner refinement (``telecosim.models.marker_detection.refine_corners``) after its rewrite with fewer numpy
calls: the same floating-point operations on the same values, so the same corners to the bit.

Checked here: the one-gather bilinear sampling against the four-neighbour formula per point, the corner
displacement against ``np.linalg.norm``, markers refined in a batch against each alone, and the corners of a
synthetic frame against those recorded with the code before the rewrite (commit a13115c).
"""
from __future__ import annotations

import hashlib
import math

import numpy as np

from telecosim.models.marker_detection import _bilinear_xy, _longest_move, refine_corners

# (centre x, centre y, half side, angle [rad]) of the black squares of the synthetic frame
SQUARES = [(60.0, 50.0, 22.0, 0.12), (150.0, 62.0, 15.5, -0.4), (108.0, 125.0, 28.0, 0.75)]


def _square_corners(cx, cy, h, ang):
    c, s = math.cos(ang), math.sin(ang)
    local = [(-h, -h), (h, -h), (h, h), (-h, h)]
    return np.array([(cx + c * u - s * v, cy + s * u + c * v) for u, v in local])


def synthetic_frame(H: int = 170, W: int = 201) -> np.ndarray:
    """Grey frame (uint8) with the black SQUARES on a light background, anti-aliased by 4x4 supersampling,
    plus a fixed integer ripple (no random generator, so the bytes are the same everywhere)."""
    k = 4
    yy, xx = np.mgrid[0:H * k, 0:W * k]
    x, y = (xx + 0.5) / k - 0.5, (yy + 0.5) / k - 0.5
    dark = np.zeros((H * k, W * k), bool)
    for cx, cy, h, ang in SQUARES:
        c, s = math.cos(ang), math.sin(ang)
        u, v = c * (x - cx) + s * (y - cy), -s * (x - cx) + c * (y - cy)
        dark |= (np.abs(u) <= h) & (np.abs(v) <= h)
    cover = dark.reshape(H, k, W, k).mean(axis=(1, 3))
    ripple = (np.arange(H * W).reshape(H, W) * 7919 % 13) - 6
    return np.clip(np.rint(205.0 - 170.0 * cover) + ripple, 0, 255).astype(np.uint8)


def initial_corners() -> np.ndarray:
    """The true corners moved by up to ~0.8 px (a fixed pattern), as ArUco would give them, (3, 4, 2)."""
    true = np.array([_square_corners(*q) for q in SQUARES])
    shift = 0.8 * np.sin(np.arange(true.size).reshape(true.shape) * 1.7)
    return true + shift


def test_bilinear_is_the_four_neighbour_formula_at_every_point():
    rng = np.random.default_rng(4)
    img = rng.integers(0, 256, (37, 53), dtype=np.uint8)  # not square: H and W swapped would fail
    P = np.stack([rng.uniform(-2.0, 55.0, (3, 4, 5, 6)), rng.uniform(-2.0, 39.0, (3, 4, 5, 6))])
    vals, inside = _bilinear_xy(img, P)
    H, W = img.shape
    for idx in np.ndindex(P.shape[1:]):
        x, y = P[(0,) + idx], P[(1,) + idx]
        xc, yc = min(max(x, 0.0), W - 1.001), min(max(y, 0.0), H - 1.001)
        assert inside[(0,) + idx] == (xc == x) and inside[(1,) + idx] == (yc == y)
        x0, y0 = int(xc), int(yc)
        fx, fy = np.float32(xc - x0), np.float32(yc - y0)
        a, b = np.float32(img[y0, x0]), np.float32(img[y0, x0 + 1])
        c, d = np.float32(img[y0 + 1, x0]), np.float32(img[y0 + 1, x0 + 1])
        top, bot = a + fx * (b - a), c + fx * (d - c)
        expected = top + fy * (bot - top)
        assert vals[idx].dtype == np.float32 and vals[idx].tobytes() == expected.tobytes(), idx


def test_longest_move_is_numpys_norm_bit_for_bit():
    rng = np.random.default_rng(5)
    new = rng.normal(0.0, 1.0, (7, 4, 2)) * np.logspace(-8, 3, 7)[:, None, None]
    old = np.zeros_like(new)
    old[::2] = rng.normal(0.0, 1.0, (4, 4, 2))
    expected = np.max(np.linalg.norm(new - old, axis=-1), axis=-1)
    assert _longest_move(new, old).tobytes() == expected.tobytes()


def test_markers_refined_together_equal_each_refined_alone():
    img, c0 = synthetic_frame(), initial_corners()
    together, ok = refine_corners(img, c0)
    assert ok.all()
    for m in range(len(c0)):
        alone, ok_m = refine_corners(img, c0[m])
        assert ok_m and alone.tobytes() == together[m].tobytes()


def test_corners_of_the_synthetic_frame_are_those_before_the_rewrite():
    img, c0 = synthetic_frame(), initial_corners()
    out, ok = refine_corners(img, c0)
    true = np.array([_square_corners(*q) for q in SQUARES])
    assert ok.all() and np.abs(out - true).max() < 0.15  # a real fit: from 0.8 px off to ~0.1 px
    digest = hashlib.sha256(out.tobytes()).hexdigest()
    assert digest == RECORDED_A13115C, digest


RECORDED_A13115C = "c45c8dfbea25a4aa2c4579b9e7ae2485640cee991828f1a51441e7c790f889f6"  # sha256 of the (3, 4, 2) float64 corners
