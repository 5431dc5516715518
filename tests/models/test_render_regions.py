"""telecosim.models.render: the whole frame's noise and rounding in one pass, and rendering only the searched regions
(``render_regions`` of RenderedMarkerVision): the pixels, the detections, the noise stream, re-acquisition; and
the cheaper tracked frames of ``lean_tracking`` (fewer ArUco thresholds; optionally the bodies drawn at frame
resolution) and what stays as it was (frames searched whole, the noise stream)."""

import math

import cv2
import numpy as np
import pytest

from telecosim.models import vision as V
from telecosim.models.cell import CellConfig, initial_state
from telecosim.models.marker_detection import (LeanTracking, MarkerDetector, RenderedMarkerVision,
                                              default_detector_parameters, marker_roi, random_facing_pose)
from telecosim.models.poses import inverse
from telecosim.models.render import MarkerSceneRenderer, RenderConfig, aligned_regions

INTR = V.CameraIntrinsics()
GRIPPER, OBJECT = V.gripper_layout(), V.object_layout()
DT = 1 / 30


def cell_poses():
    """ᶜT_G, ᶜT_O of the cell's start scene."""
    cfg = CellConfig()
    st = initial_state(cfg)
    T_cw = inverse(st.T_world_C)
    return T_cw @ st.T_world_G, T_cw @ cfg.T_world_object()


def slid(T, k):
    """T moved 1.5 mm per frame along camera x and turned 0.4 deg per frame about camera z."""
    a = math.radians(0.4 * k)
    R = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
    out = T.copy()
    out[:3, :3] = R @ T[:3, :3]
    out[0, 3] += 0.0015 * k
    return out


def random_scenes(n, seed=4):
    rng = np.random.default_rng(seed)
    return [(random_facing_pose(rng, GRIPPER, INTR), random_facing_pose(rng, OBJECT, INTR)) for _ in range(n)]


def test_the_whole_frame_is_noise_plus_blur_of_the_drawing_rounded_and_clipped():
    """render_bodies (noise and rounding in one cv2.add to uint8) = the blur of draw()'s frame plus the same
    noise, clipped at 0, rounded half to even and saturated (the formula of before, max + convertScaleAbs)."""
    r = MarkerSceneRenderer(INTR, seed=0)
    for Tg, To in random_scenes(6):
        state = r.rng.bit_generator.state
        frame = r.render(Tg, To)
        r.rng.bit_generator.state = state  # the same noise again
        cv2.setRNGSeed(int(r.rng.integers(0, 2**31 - 1)))
        noise = np.empty((INTR.height, INTR.width), np.float32)
        cv2.randn(noise, 0.0, 2.0)
        expected = cv2.GaussianBlur(r.draw([Tg, To]), (0, 0), 0.8) + noise
        expected = cv2.convertScaleAbs(np.maximum(expected, 0.0))
        np.testing.assert_array_equal(frame, expected)


def test_aligned_regions_cover_the_rectangles_with_whole_column_groups_and_do_not_overlap():
    rects = aligned_regions([(5, 7, 30, 20), (30, 20, 40, 40), (600, 470, 100, 100), (200, 100, 10, 10)], 640, 480)
    for x0, y0, x1, y1 in rects:
        assert x0 % 16 == 0 and (x1 % 16 == 0 or x1 == 640) and 0 <= y0 < y1 <= 480
    assert rects == [(0, 7, 80, 60), (192, 100, 224, 110), (592, 470, 640, 480)]


@pytest.mark.parametrize("blur", [0.8, 1.7, 0.0])
def test_without_noise_the_regions_are_the_whole_frame_bit_for_bit(blur):
    """Inside the (aligned) regions the pixels equal the whole frame's; outside, the rounded blurred
    background. Regions cut across the bodies, at the image borders, and overlapping."""
    r = MarkerSceneRenderer(INTR, seed=0, noise_std=0.0, blur_px=blur)
    background = r.render(None, None)
    for k, (Tg, To) in enumerate(random_scenes(12)):
        rois = [marker_roi(INTR, GRIPPER, Tg, 20.0), marker_roi(INTR, OBJECT, To, 20.0)]
        rois = [roi for roi in rois if roi is not None] + [(0, 0, 37, 23), (630 - 3 * k, 450, 64, 64)]
        whole = r.render(Tg, To)
        part = r.render(Tg, To, regions=rois)
        inside = np.zeros(whole.shape, bool)
        for x0, y0, x1, y1 in aligned_regions(rois, INTR.width, INTR.height):
            inside[y0:y1, x0:x1] = True
        np.testing.assert_array_equal(part[inside], whole[inside])
        np.testing.assert_array_equal(part[~inside], background[~inside])
        assert (whole[inside] != background[inside]).sum() > 100  # the regions hold bodies


def test_a_blurred_crop_is_the_whole_frames_blur_bit_for_bit_in_float():
    """Before rounding (where last-bit differences would mostly vanish): a crop whose columns were not whole
    groups of OpenCV's vector loops differs from the whole frame's blur in the last bits."""
    r = MarkerSceneRenderer(INTR, seed=0)
    rng = np.random.default_rng(2)
    for Tg, To in random_scenes(6):
        band = r._draw_band([Tg, To])
        base, a0, a1, rows = r._blurred_rows(band, 0.8)
        whole = base.copy()
        whole[a0:a1] = rows
        for _ in range(20):
            x, y = int(rng.integers(0, 600)), int(rng.integers(0, 440))
            w, h = int(rng.integers(10, 200)), int(rng.integers(10, 150))
            for rect in aligned_regions([(x, y, w, h)], INTR.width, INTR.height):
                x0, y0, x1, y1 = rect
                np.testing.assert_array_equal(r._blurred_crop(band, 0.8, rect), whole[y0:y1, x0:x1])


def moving_run(vision, frames=40, hide=()):
    """The cell scene moving; the gripper hidden in the frames of ``hide``; [(frame, regions, detections, meas)]."""
    Tg0, To0 = cell_poses()
    vision.prime(Tg0, To0, 0.0)
    out = []
    for k in range(frames):
        Tg = None if k in hide else slid(Tg0, k)
        m = vision.measure(Tg, slid(To0, -k), (k + 1) * DT)
        out.append((vision.last_frame, vision.last_rendered_regions, vision.last_detections, m))
    return out


def test_without_noise_the_detections_and_poses_are_those_of_the_whole_frame():
    runs = [moving_run(RenderedMarkerVision(seed=0, noise_std=0.0, roi_tracking=True, render_regions=on))
            for on in (False, True)]
    partial = 0
    for k, (whole, part) in enumerate(zip(*runs)):
        assert whole[1] is None
        partial += part[1] is not None
        assert whole[2].corners.keys() == part[2].corners.keys() and whole[2].rois == part[2].rois, k
        for i in whole[2].corners:
            np.testing.assert_array_equal(part[2].corners[i], whole[2].corners[i])
        for a, b in zip(whole[3], part[3]):
            assert a.valid == b.valid and a.valid
            np.testing.assert_array_equal(a.T_cam_body, b.T_cam_body)
    assert partial == 36  # every frame but the full searches (every 10th)


def test_with_noise_the_whole_frames_get_the_noise_they_had_and_the_regions_another():
    """The noise stream advances as for whole frames: the frames searched whole are identical with and
    without the switch (the same poses), and the partial frames differ (another draw) inside their regions."""
    runs = [moving_run(RenderedMarkerVision(seed=3, roi_tracking=True, render_regions=on)) for on in (False, True)]
    whole_frames = 0
    for (frame_a, _, _, _), (frame_b, regions, _, m) in zip(*runs):
        if regions is None:
            whole_frames += 1
            np.testing.assert_array_equal(frame_b, frame_a)
        else:
            assert (frame_a != frame_b).mean() > 0.05
        assert m[0].valid and m[1].valid
    assert whole_frames == 4


def test_a_body_hidden_and_shown_elsewhere_is_reacquired_with_regions_rendered():
    """Hidden for 15 frames (lost: the whole image searched and rendered), shown 3 cm away and turned 8 deg:
    right again (< 3 mm, 1 deg; one marker, whose tilt is weakly observable) within 3 frames and from then
    on, tracked and rendered in regions again."""
    vision = RenderedMarkerVision(seed=1, roi_tracking=True, render_regions=True)
    Tg0, To0 = cell_poses()
    vision.prime(Tg0, To0, 0.0)
    for k in range(5):
        vision.measure(Tg0, To0, (k + 1) * DT)
    assert vision.last_rendered_regions is not None
    for k in range(5, 20):
        vision.measure(None, To0, (k + 1) * DT)
    assert vision.last_rendered_regions is None  # lost: searched and rendered whole
    T = slid(Tg0, 20)
    errors = []
    for k in range(20, 30):
        g, _ = vision.measure(T, To0, (k + 1) * DT)
        errors.append(V.pose_error(g.T_cam_body, T) if g.valid else (math.inf, math.inf))
    right = [dp < 3e-3 and dr < math.radians(1.0) for dp, dr in errors]
    assert any(right[:3]) and all(right[right.index(True):]), errors
    assert vision.last_rendered_regions is not None  # tracked again


def test_whole_frame_renders_all_of_a_tracked_frame():
    vision = RenderedMarkerVision(seed=0, roi_tracking=True, render_regions=True)
    Tg0, To0 = cell_poses()
    vision.prime(Tg0, To0, 0.0)
    vision.measure(Tg0, To0, DT)
    assert vision.last_rendered_regions is not None
    vision.measure(Tg0, To0, 2 * DT, whole_frame=True)
    assert vision.last_rendered_regions is None
    background = vision.renderer.render(None, None, noise_std=0.0)
    assert np.abs(vision.last_frame.astype(int) - background).mean() > 1.0  # noise everywhere


def test_a_negative_render_margin_is_refused():
    with pytest.raises(ValueError, match="render_margin_px"):
        RenderedMarkerVision(render_margin_px=-1)


def test_the_frames_and_poses_do_not_depend_on_opencvs_thread_count():
    """The Vision unit's cv_threads (1 by default) changes only the speed: tracked runs (with and without
    render_regions) and whole-image detections on random scenes are the same bit for bit with 1 and 2 threads."""
    def runs():
        out = [moving_run(RenderedMarkerVision(seed=0, roi_tracking=True, render_regions=on), frames=25)
               for on in (False, True)]
        vision = RenderedMarkerVision(seed=0)
        for Tg, To in random_scenes(10):
            m = vision.measure(Tg, To, 0.0)
            out.append([(vision.last_frame, None, vision.last_detections, m)])
        return out
    before = cv2.getNumThreads()
    try:
        cv2.setNumThreads(1)
        one = runs()
        cv2.setNumThreads(2)
        two = runs()
    finally:
        cv2.setNumThreads(before)
    for run_1, run_2 in zip(one, two):
        for (f1, _, d1, m1), (f2, _, d2, m2) in zip(run_1, run_2):
            np.testing.assert_array_equal(f1, f2)
            assert d1.corners.keys() == d2.corners.keys()
            for i in d1.corners:
                np.testing.assert_array_equal(d1.corners[i], d2.corners[i])
            for a, b in zip(m1, m2):
                np.testing.assert_array_equal(a.T_cam_body, b.T_cam_body)


# ------------------------------------------------------------------------------------------ lean_tracking

def test_a_frame_drawn_with_supersample_1_is_that_of_a_renderer_configured_so():
    """The per-frame override is the config's value everywhere it matters (texture levels, buffer mapping);
    the noise stream advances by frames, whatever their drawing."""
    lean = MarkerSceneRenderer(INTR, seed=0)
    plain = MarkerSceneRenderer(INTR, seed=0, config=RenderConfig(supersample=1))
    for Tg, To in random_scenes(5, seed=9):
        once = lean.render(Tg, To, supersample=1)
        np.testing.assert_array_equal(once, plain.render(Tg, To))
        assert (lean.render(Tg, To) != plain.render(Tg, To, supersample=2)).sum() == 0
        fine, coarse = (lean.render(Tg, To, noise_std=0.0, supersample=s) for s in (2, 1))
        assert (fine != coarse).sum() > 50                       # another drawing than the default's


def test_frames_searched_whole_are_computed_in_full_and_the_tracked_ones_leanly():
    """Whole-image frames (the prime's, every full_search_every-th) get the same pixels and ArUco corners as
    without the switch (the noise stream advances as before); the tracked frames are other drawings."""
    runs = [moving_run(RenderedMarkerVision(seed=2, roi_tracking=True, render_regions=True, full_search_every=5,
                                            lean_tracking=lean), frames=16)
            for lean in (None, LeanTracking(supersample=1))]
    whole = tracked = 0
    for (f0, reg0, d0, _), (f1, reg1, d1, _) in zip(*runs):
        assert (reg0 is None) == (reg1 is None)
        if reg0 is None:
            whole += 1
            np.testing.assert_array_equal(f0, f1)
            assert list(d0.raw_corners) == list(d1.raw_corners)
            for i in d0.raw_corners:
                np.testing.assert_array_equal(d0.raw_corners[i], d1.raw_corners[i])
        else:
            tracked += 1
            assert not np.array_equal(f0, f1)
    assert whole >= 3 and tracked >= 10


def test_lean_tracked_frames_stay_accurate():
    """Over the moving cell scene (bodies seen through 1-2 markers) every frame is valid, the median errors
    are within docs/vision.md's bounds with a wide margin and at most 1.5 times those without the switch."""
    medians = {}
    for lean in (None, True, LeanTracking(supersample=1)):
        Tg0, To0 = cell_poses()
        vision = RenderedMarkerVision(seed=0, roi_tracking=True, render_regions=True, lean_tracking=lean)
        vision.prime(Tg0, To0, 0.0)
        errors, lean_frames = [], 0
        for k in range(30):
            truth = slid(Tg0, k), slid(To0, -k)
            for m, T in zip(vision.measure(*truth, (k + 1) / 30), truth):
                assert m.valid, (k, m.status)
                errors.append(V.pose_error(m.T_cam_body, T))
            lean_frames += vision.last_rendered_regions is not None
        assert lean_frames >= 25
        E = np.array(errors)
        assert E[:, 0].max() < 5e-3 and math.degrees(E[:, 1].max()) < 1.0, E.max(axis=0)
        medians[lean] = np.median(E, axis=0)
    for lean in (True, LeanTracking(supersample=1)):
        assert medians[lean][0] < 1e-3 and math.degrees(medians[lean][1]) < 0.3, medians
        assert np.all(medians[lean] <= 1.5 * medians[None]), medians


def test_the_lean_detector_thresholds_and_steps_as_configured():
    """The ArUco parameters of a tracked frame: the windows and corner step of LeanTracking, the rest as set."""
    base = default_detector_parameters()
    assert (LeanTracking().supersample, LeanTracking().max_passes) == (2, 4)   # the defaults: only the thresholds
    for lean, windows, method in ((LeanTracking(), (5, 15, 10), cv2.aruco.CORNER_REFINE_SUBPIX),
                                  (LeanTracking(threshold_windows=(7,), subpix=False), (7, 7, 1),
                                   cv2.aruco.CORNER_REFINE_NONE)):
        p, _ = MarkerDetector(base)._lean_detector(lean)
        assert (p.adaptiveThreshWinSizeMin, p.adaptiveThreshWinSizeMax, p.adaptiveThreshWinSizeStep) == windows
        assert p.cornerRefinementMethod == method
        assert p.minMarkerPerimeterRate == base.minMarkerPerimeterRate
        assert p.cornerRefinementWinSize == base.cornerRefinementWinSize
    assert base.adaptiveThreshWinSizeMax == 25 and base.cornerRefinementMethod == cv2.aruco.CORNER_REFINE_SUBPIX


@pytest.mark.parametrize("fields, message", [(dict(threshold_windows=(4, 15)), "threshold_windows"),
                                             (dict(threshold_windows=(5, 15, 35)), "threshold_windows"),
                                             (dict(threshold_windows=()), "threshold_windows"),
                                             (dict(supersample=0), "supersample"),
                                             (dict(max_passes=0), "max_passes")])
def test_bad_lean_settings_are_refused_naming_the_field(fields, message):
    with pytest.raises(ValueError, match=message):
        LeanTracking(**fields)
