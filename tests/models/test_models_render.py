"""telecosim.models.render + telecosim.models.marker_detection: pixel convention, corner bias and its correction, clipping,
occlusion, determinism, accuracy on a seeded set, and the estimator's hold/valid behaviour."""

import math

import cv2
import numpy as np
import pytest

from telecosim.models import vision as V
from telecosim.models.marker_detection import (MarkerDetector, RenderedMarkerVision, draw_detections, marker_cell_px,
                                               random_facing_pose, refine_corners)
from telecosim.models.render import MarkerSceneRenderer, RenderConfig, clip_polygon_near, occlusion_order

INTR = V.CameraIntrinsics()
GRIPPER, OBJECT = V.gripper_layout(), V.object_layout()
PROJ = V.ProjectedCornerVision(INTR, noise_px=0.0, occlusion=False)


from telecosim.models.poses import homogeneous as pose  # noqa: E402  (a pose from R and p)


def rot(rvec) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3, 1))[0]


# the cube with its -Y face (marker 13) facing the camera: R maps cube -Y to camera -Z
R_FACE13 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@pytest.fixture(scope="module")
def renderer():
    return MarkerSceneRenderer(INTR, seed=0)


# ------------------------------------------------------------------------------------------ conventions


def test_face_edge_through_a_pixel_centre_covers_half_of_that_pixel(renderer):
    """Pixel centres at integers: a face edge projected exactly onto u = 300 (a pixel centre) gives pixel 300
    half coverage; pixels 299 / 301 are background / face."""
    Z = 1.0
    h = 0.5 * V.OBJECT_CUBE_SIZE
    # cube -Y face frontal; its left edge (cube x = -h) at camera X with u = 300 exactly
    X_edge = (300.0 - INTR.u0) / INTR.px * Z
    T = pose(R_FACE13, (X_edge + h, 0.0, Z + h))
    frame = renderer.draw([None, T])
    bg = renderer.background
    v = int(INTR.v0) + 3  # a row through the quiet zone (white paper) of the -Y sticker
    inside = frame[v, 302]
    assert abs(frame[v, 299] - bg[v, 299]) < 0.5  # (the background only passes through the 2x buffer)
    assert abs(inside - bg[v, 302]) > 50
    half = 0.5 * (bg[v, 300] + inside)
    assert frame[v, 300] == pytest.approx(half, abs=0.02 * float(abs(inside - bg[v, 300])))


def test_rendered_marker_corners_match_projection_after_correction_and_raw_bias_is_inward(renderer):
    """No blur, no noise: edge-fit corners coincide with the projected true corners within 0.05 px (max)
    for well-resolved markers; the uncorrected cv2.aruco SUBPIX corners are inward by > 0.1 px on average."""
    rng = np.random.default_rng(11)
    det = MarkerDetector()
    errs, outward, n = [], [], 0
    while n < 8:
        # marker 13 facing the camera within 35 deg, 0.6 - 1.0 m
        R = rot(rng.uniform(-0.6, 0.6, 3) * [1, 1, 0.5] + [0, 0, rng.uniform(-math.pi, math.pi)]) @ R_FACE13
        p = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.08, 0.08), rng.uniform(0.6, 1.0)])
        T = pose(R, p)
        true = PROJ.visible_corners(OBJECT, T)
        if 13 not in true:
            continue
        Tm = T @ OBJECT.marker(13).T_body_marker
        if -Tm[:3, 2] @ (Tm[:3, 3] / np.linalg.norm(Tm[:3, 3])) < math.cos(math.radians(35)):
            continue
        frame = renderer.render(None, T, blur_px=0.0, noise_std=0.0)
        d = det.detect(frame)
        assert 13 in d.corners and d.refined[13]
        tc = true[13]
        errs.append(np.linalg.norm(d.corners[13] - tc, axis=1))
        b = tc - tc.mean(axis=0)
        b /= np.linalg.norm(b, axis=1, keepdims=True)
        outward.append(np.sum((d.raw_corners[13] - tc) * b, axis=1))
        n += 1
    errs, outward = np.concatenate(errs), np.concatenate(outward)
    assert errs.max() < 0.05, errs.max()
    assert outward.mean() < -0.1, outward.mean()  # raw ArUco corners sit inside the true square
    assert np.mean(outward < 0) > 0.7


def test_corner_correction_with_blur_and_noise_is_unbiased():
    """Default blur 0.8 px and noise 2 grey levels: corrected corners of markers with cells >= 4 px are
    unbiased (|mean along the bisector| < 0.02 px) and tight (median error < 0.06 px), raw ones are not."""
    r = MarkerSceneRenderer(INTR, seed=3)
    det = MarkerDetector()
    rng = np.random.default_rng(5)
    out_ref, out_raw, err = [], [], []
    for _ in range(15):
        T = random_facing_pose(rng, OBJECT, INTR, depth=(0.5, 1.0))
        true = PROJ.visible_corners(OBJECT, T)
        d = det.detect(r.render(None, T))
        for i, c in d.corners.items():
            if i not in true or marker_cell_px(true[i]) < 4.0 or not d.refined[i]:
                continue
            tc = true[i]
            b = tc - tc.mean(axis=0)
            b /= np.linalg.norm(b, axis=1, keepdims=True)
            out_ref.extend(np.sum((c - tc) * b, axis=1))
            out_raw.extend(np.sum((d.raw_corners[i] - tc) * b, axis=1))
            err.extend(np.linalg.norm(c - tc, axis=1))
    assert len(err) >= 40
    assert abs(np.mean(out_ref)) < 0.02
    assert np.median(err) < 0.06
    assert np.mean(out_raw) < -0.15


def test_refine_corners_rejects_a_blank_image():
    img = np.full((100, 100), 128, np.uint8)
    c = np.array([[30.0, 30.0], [70.0, 30.0], [70.0, 70.0], [30.0, 70.0]])
    out, ok = refine_corners(img, c)
    assert not ok and np.array_equal(out, c)


# ------------------------------------------------------------------------------------------ clipping


def test_clip_polygon_near():
    P = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])
    Q = clip_polygon_near(P, 0.01)
    assert np.all(Q[:, 2] >= 0.01 - 1e-12) and len(Q) == 4
    assert len(clip_polygon_near(P - [0, 0, 5], 0.01)) == 0


@pytest.mark.parametrize("p", [(0.2, 0.0, 0.0), (0.0, 0.05, 0.01), (0.03, -0.02, 0.02), (0.0, 0.0, -0.5)])
def test_bodies_across_the_near_plane_draw_only_what_is_in_front(renderer, p):
    """A cube straddling (or behind) the camera plane: no exception, and every pixel that changed is one whose
    ray meets the cube in front of the camera (no wrapped-around geometry)."""
    T = pose(rot([0.3, 0.5, 0.2]), p)
    frame = renderer.draw([None, T])
    changed = np.abs(frame - renderer.background) > 1.0
    vv, uu = np.mgrid[0:INTR.height, 0:INTR.width]
    rays = np.column_stack([(uu.ravel() - INTR.u0) / INTR.px, (vv.ravel() - INTR.v0) / INTR.py, np.ones(uu.size)])
    hit = V.ray_hits_box(rays * 20.0, T @ OBJECT.hull.T_body_box, OBJECT.hull.half_extents).reshape(frame.shape)
    hit = cv2.dilate(hit.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert not np.any(changed & ~hit)
    if p[2] < 0:
        assert not changed.any()
    out = renderer.render(None, T)
    assert out.dtype == np.uint8 and out.shape == (INTR.height, INTR.width)


def test_body_partly_outside_the_image(renderer):
    # object centre just beyond the left border: only its right part is drawn, no exception
    Z = 1.0
    T = pose(R_FACE13, ((-0.5 - 10 - INTR.u0) / INTR.px * Z, 0.0, Z))
    frame = renderer.draw([None, T])
    changed = np.abs(frame - renderer.background) > 1.0
    assert changed[:, :40].any() and not changed[:, 60:].any()
    # fully outside: nothing
    T2 = pose(R_FACE13, (2.0, 0.0, 1.0))
    assert np.array_equal(renderer.draw([None, T2]), renderer.background)


# ------------------------------------------------------------------------------------------ occlusion


def test_occlusion_order_of_two_boxes():
    h = (0.03, 0.03, 0.03)
    near, far = pose(p=(0.0, 0.0, 0.7)), pose(p=(0.0, 0.0, 1.2))
    assert occlusion_order(near, h, far, h) == 1 and occlusion_order(far, h, near, h) == -1
    assert occlusion_order(near, h, pose(p=(0.0, 0.01, 0.71)), h) == 0  # intersecting
    # side by side at the same depth: either order is right, but it must be decided
    assert occlusion_order(pose(p=(-0.2, 0, 1)), h, pose(p=(0.2, 0, 1)), h) in (1, -1)


def _gripper_facing(p):
    """Gripper with its +Y face (marker 1) frontal, housing centre at p."""
    R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # gripper +Y -> camera -Z
    T = pose(R)
    T[:3, 3] = np.asarray(p) - R @ np.asarray(V.GRIPPER_BODY_CENTER_IN_TCP)
    return T


def test_object_in_front_hides_the_gripper_markers_and_vice_versa():
    vis = RenderedMarkerVision(INTR, seed=0)
    Tg = _gripper_facing((0.0, 0.0, 1.2))
    To_aside = pose(R_FACE13, (0.25, 0.0, 1.0))
    vis.prime(Tg, To_aside, 0.0)  # (a lone frontal marker is ambiguous without a previous estimate)
    g, o = vis.measure(Tg, To_aside, 0.0)
    assert 1 in vis.last_detections.corners and g.valid and o.valid
    # the cube between the camera and the gripper housing, on the line of sight
    To_front = pose(R_FACE13, (0.0, 0.0, 0.7))
    g, o = vis.measure(Tg, To_front, 0.2)  # (within prior_max_age: the last estimate still resolves marker 13)
    assert 1 not in vis.last_detections.corners
    assert not g.valid and g.status == "no_markers" and o.valid
    # the gripper in front of the cube: the cube's markers are hidden
    vis.reset()
    Tg_front = _gripper_facing((0.0, 0.0, 0.6))
    To_back = pose(R_FACE13, (0.0, 0.0, 1.2))
    vis.prime(Tg_front, To_back, 0.0)
    g, o = vis.measure(Tg_front, To_back, 0.0)
    assert g.valid and not o.valid and not (set(vis.last_detections.corners) & set(OBJECT.ids))


# ------------------------------------------------------------------------------------------ determinism


@pytest.mark.determinism
def test_same_seed_same_frames_and_measurements():
    rng = np.random.default_rng(2)
    poses = [(random_facing_pose(rng, GRIPPER, INTR), random_facing_pose(rng, OBJECT, INTR)) for _ in range(3)]
    runs = []
    for seed in (4, 4, 5):
        vis = RenderedMarkerVision(INTR, seed=seed)
        frames, Ts = [], []
        for k, (Tg, To) in enumerate(poses):
            g, o = vis.measure(Tg, To, k / 30.0)
            frames.append(vis.last_frame.copy())
            Ts.append([None if m.T_cam_body is None else m.T_cam_body.copy() for m in (g, o)])
        runs.append((frames, Ts))
    for fa, fb in zip(runs[0][0], runs[1][0]):
        assert np.array_equal(fa, fb)
    for ta, tb in zip(runs[0][1], runs[1][1]):
        for a, b in zip(ta, tb):
            assert (a is None and b is None) or np.array_equal(a, b)
    assert not np.array_equal(runs[0][0][0], runs[2][0][0])
    # the exact-Generator noise path is deterministic too
    cfg = RenderConfig(fast_noise=False)
    a = MarkerSceneRenderer(INTR, config=cfg, seed=9).render(*poses[0])
    b = MarkerSceneRenderer(INTR, config=cfg, seed=9).render(*poses[0])
    assert np.array_equal(a, b)


def test_noise_and_blur_statistics(renderer):
    clean = renderer.draw([None, None])
    noisy = renderer.render(None, None, blur_px=0.0, noise_std=2.0).astype(float)
    diff = noisy - clean
    assert abs(diff.mean()) < 0.05 and 1.9 < diff.std() < 2.15  # (includes 1/12 of rounding)


# ------------------------------------------------------------------------------------------ accuracy


def test_accuracy_on_a_seeded_set():
    """40 random poses per body at 0.5-1.5 m with >= 2 markers visible, default blur 0.8 px / noise 2 levels,
    fresh estimators: the median error of the solutions that used >= 2 markers is far below 2 mm / 0.5 deg
    (full 300-pose numbers in docs/vision.md)."""
    vis = RenderedMarkerVision(INTR, seed=1)
    for which, layout in (("gripper", GRIPPER), ("object", OBJECT)):
        rng = np.random.default_rng(21)
        E = []
        n_valid = 0
        for _ in range(40):
            T = random_facing_pose(rng, layout, INTR)
            vis.reset()
            m = vis.measure(*((T, None) if which == "gripper" else (None, T)), t=0.0)[which == "object"]
            n_valid += m.valid
            if m.valid and m.n_markers >= 2:
                E.append(V.pose_error(m.T_cam_body, T))
        E = np.array(E)
        assert len(E) >= 20, (which, len(E))
        assert n_valid >= 24
        assert np.median(E[:, 0]) < 1.0e-3, (which, np.median(E[:, 0]))
        assert np.degrees(np.median(E[:, 1])) < 0.25, (which, np.degrees(np.median(E[:, 1])))


# ------------------------------------------------------------------------------------------ estimator plumbing


def test_hold_and_valid_when_a_body_leaves_the_image():
    vis = RenderedMarkerVision(INTR, seed=0)
    Tg = _gripper_facing((0.05, 0.0, 1.0))
    To = pose(R_FACE13 @ rot([0.0, 0.5, 0.0]), (-0.15, 0.05, 1.1))
    vis.prime(Tg, To, 0.0)
    g, o = vis.measure(Tg, To, 1 / 30)
    assert g.valid and o.valid and g.status == "ok"
    T_last = g.T_cam_body.copy()
    gone = Tg.copy()
    gone[:3, 3] += [1.5, 0.0, 0.0]  # far right of the image
    for k in range(2, 5):
        g, o = vis.measure(gone, To, k / 30)
        assert not g.valid and g.status == "no_markers" and o.valid
        assert np.array_equal(g.T_cam_body, T_last)
        assert g.age == pytest.approx((k - 1) / 30)
    g, o = vis.measure(Tg, To, 5 / 30)
    assert g.valid and g.age == 0.0
    t_err, r_err = V.pose_error(g.T_cam_body, Tg)  # one frontal marker: the tilt is weakly observable
    assert t_err < 3e-3 and r_err < math.radians(3.0)


def test_roi_tracking_finds_the_same_markers():
    rng = np.random.default_rng(8)
    Tg, To = _gripper_facing((0.1, -0.05, 1.1)), pose(R_FACE13 @ rot([0.2, 0.6, 0.1]), (-0.15, 0.08, 1.2))
    full = RenderedMarkerVision(INTR, seed=0)
    roi = RenderedMarkerVision(INTR, seed=0, roi_tracking=True)
    full.prime(Tg, To, -1 / 30)
    roi.prime(Tg, To, -1 / 30)
    for k in range(4):
        dp = rng.normal(0, 0.002, 3)
        a, b = Tg.copy(), To.copy()
        a[:3, 3] += dp
        b[:3, 3] -= dp
        mf = full.measure(a, b, k / 30)
        mr = roi.measure(a, b, k / 30)
        assert set(full.last_detections.corners) == set(roi.last_detections.corners)
        for x, y in zip(mf, mr):
            assert x.valid == y.valid
    assert len(roi.last_detections.rois) >= 1 and roi.last_detections.rois[0] != (0, 0, INTR.width, INTR.height)


def test_draw_detections():
    vis = RenderedMarkerVision(INTR, seed=0)
    Tg, To = _gripper_facing((0.1, -0.05, 1.0)), pose(R_FACE13, (-0.15, 0.08, 1.1))
    g, o = vis.measure(Tg, To, 0.0)
    img = draw_detections(vis.last_frame, vis.last_detections, (g, o, None), INTR)
    assert img.shape == (INTR.height, INTR.width, 3) and img.dtype == np.uint8
    grey = cv2.cvtColor(vis.last_frame, cv2.COLOR_GRAY2BGR)
    colourful = np.abs(img.astype(int) - grey).sum(axis=2) > 60
    assert colourful.sum() > 200
