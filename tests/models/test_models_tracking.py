"""Tracking with rendered vision: re-acquisition of a lost body (models/vision.py, prior_max_age) and
detection in regions of interest predicted from the last estimates (models/marker_detection.py)."""
import math
import sys
from pathlib import Path

import cv2
import numpy as np

from telecosim.models.marker_detection import RenderedMarkerVision
from telecosim.models.poses import pose_error
from telecosim.models.vision import EstimatorConfig

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from vision_frame import cell_scene  # noqa: E402

DT = 1 / 30


def pose_from(rvec, tvec) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))[0]
    T[:3, 3] = tvec
    return T


# The gripper where it reappears, turned 150 deg from where it was lost: one of its markers decodes in
# every frame, a second in every other one (a random_facing_pose draw).
REVEALED = pose_from([0.62795467, -1.6590839, 2.52579466], [0.06051781, -0.16407423, 0.59900334])


def hide_and_reveal(vision, hidden_frames=30, shown_frames=10):
    """Gripper seen at its start pose, hidden (left out of the image) for ``hidden_frames``, then shown at
    REVEALED: the gripper's measurements of the frames after the reveal."""
    Tg0, To0 = cell_scene()
    vision.prime(Tg0, To0, 0.0)
    assert vision.measure(Tg0, To0, 0.0)[0].valid
    for k in range(1, hidden_frames + 1):
        g, o = vision.measure(None, To0, k * DT)
        assert not g.valid and o.valid
    return [vision.measure(REVEALED, To0, (hidden_frames + 1 + k) * DT)[0] for k in range(shown_frames)]


def test_a_lost_body_is_reacquired_where_it_reappears():
    after = hide_and_reveal(RenderedMarkerVision(seed=24))
    first = next(k for k, m in enumerate(after) if m.valid)
    assert first <= 2, [m.status for m in after]
    for m in after[first:]:
        assert m.valid, [m.status for m in after]
        dp, dr = pose_error(m.T_cam_body, REVEALED)
        assert dp < 2e-3 and dr < math.radians(0.5), (dp, math.degrees(dr))


def test_a_prior_that_never_expires_locks_onto_the_wrong_pose():
    """The old behaviour (prior_max_age = inf): the held pose picks the wrong single-marker solution, which is
    then renewed every frame and gates out the right two-marker one: valid, but 10 cm and 76 deg off, for good."""
    after = hide_and_reveal(RenderedMarkerVision(seed=24, estimator_config=EstimatorConfig(prior_max_age=math.inf)))
    assert {m.status for m in after} == {"ok", "gated"}
    assert all(m.n_markers == 2 for m in after if m.status == "gated")
    assert all(pose_error(m.T_cam_body, REVEALED)[0] > 0.05 for m in after)


def moving_scene(k: int, rng):
    from vision_frame import perturbed
    Tg0, To0 = cell_scene()
    return perturbed(Tg0, k, rng, 0.0), perturbed(To0, k, rng, 1.0)


def test_tracking_searches_the_predicted_regions_and_finds_what_the_whole_image_shows():
    """Same frames to a full-frame and a tracking vision: the tracker searches only regions (of the image's
    pixels, far fewer) except every 5th frame, finds the same markers, and their corners, found in crops and
    offset back, agree within 0.01 px where the marker is resolved (cells >= 3 px)."""
    from telecosim.models.marker_detection import marker_cell_px
    full = RenderedMarkerVision(seed=0)
    tracked = RenderedMarkerVision(seed=0, roi_tracking=True, full_search_every=5)
    Tg0, To0 = cell_scene()
    for v in (full, tracked):
        v.prime(Tg0, To0, 0.0)
    rng = np.random.default_rng(1)
    whole = (0, 0, full.intrinsics.width, full.intrinsics.height)
    for k in range(12):
        Tg, To = moving_scene(k, rng)
        for a, b in zip(full.measure(Tg, To, k * DT), tracked.measure(Tg, To, k * DT)):
            assert a.valid and b.valid
        rois = tracked.last_detections.rois
        if (k + 1) % 5 == 0:
            assert rois == [whole]
        else:
            assert whole not in rois and sum(w * h for _, _, w, h in rois) < 0.25 * whole[2] * whole[3]
        seen, got = full.last_detections.corners, tracked.last_detections.corners
        assert set(seen) == set(got) and len(seen) >= 2
        for i, c in seen.items():
            if marker_cell_px(c) >= 3.0:
                np.testing.assert_allclose(got[i], c, rtol=0, atol=0.01, err_msg=f"marker {i}, frame {k}")


def test_a_lost_body_is_searched_for_in_the_whole_image():
    """The gripper hidden, then shown 25 cm from where it was lost (outside the region its last estimate
    predicts): the frame after the loss searches the whole image and finds it at once."""
    vision = RenderedMarkerVision(seed=0, roi_tracking=True, full_search_every=0)
    Tg0, To0 = cell_scene()
    vision.prime(Tg0, To0, 0.0)
    vision.measure(Tg0, To0, 0.0)
    assert vision.last_detections.rois[0] != (0, 0, 640, 480)
    g, _ = vision.measure(None, To0, DT)
    assert not g.valid
    moved = Tg0.copy()
    moved[:3, 3] += np.array([-0.25, 0.1, 0.0])
    g, o = vision.measure(moved, To0, 2 * DT)
    assert vision.last_detections.rois == [(0, 0, 640, 480)]
    assert g.valid and o.valid and pose_error(g.T_cam_body, moved)[0] < 2e-3


def test_tracking_reacquires_the_lost_body_too():
    after = hide_and_reveal(RenderedMarkerVision(seed=24, roi_tracking=True))
    first = next(k for k, m in enumerate(after) if m.valid)
    assert first <= 2 and all(m.valid for m in after[first:])
    assert max(pose_error(m.T_cam_body, REVEALED)[0] for m in after[first:]) < 2e-3
