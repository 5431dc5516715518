"""telecosim.models.vision: projection, visibility, marker layouts, multi/single-marker PnP, hold, gating, noise."""

import math
import time

import cv2
import numpy as np
import pytest

from telecosim.models import vision as V
from telecosim.models.poses import homogeneous as pose  # (a pose from R and p)
from telecosim.models.poses import matrix_from_quat

INTR = V.CameraIntrinsics()
LAYOUTS = {"gripper": V.gripper_layout(), "object": V.object_layout()}


def random_rotation(rng) -> np.ndarray:
    """Uniform on SO(3) (unit quaternion from a 4-D Gaussian)."""
    return matrix_from_quat(rng.normal(size=4))


def shifted(T, dp):
    """T translated by dp in the camera frame."""
    T = T.copy()
    T[:3, 3] += dp
    return T


def rot_x(a):
    return cv2.Rodrigues(np.array([[a], [0.0], [0.0]]))[0]


def random_body_pose(rng, layout, depth=(0.5, 1.5), min_visible=2, pixel_box=(60, 580, 60, 420)):
    """Random orientation, hull centre at a random pixel and depth, resampled until >= min_visible markers
    are visible (i.e. the body faces the camera with at least two faces)."""
    vis = V.ProjectedCornerVision(INTR, noise_px=0.0, occlusion=False)
    c = layout.hull.T_body_box[:3, 3]
    while True:
        Z = rng.uniform(*depth)
        u, v = rng.uniform(pixel_box[0], pixel_box[1]), rng.uniform(pixel_box[2], pixel_box[3])
        centre = INTR.back_project(u, v, Z)
        R = random_rotation(rng)
        T = pose(R, centre - R @ c)
        if len(vis.visible_corners(layout, T)) >= min_visible:
            return T


# ------------------------------------------------------------------------------------------ camera


def test_intrinsics_defaults():
    np.testing.assert_array_equal(INTR.K, [[868.0, 0.0, 315.0], [0.0, 869.0, 254.0], [0.0, 0.0, 1.0]])
    assert (INTR.width, INTR.height) == (640, 480)
    # pixel-centre convention: the image spans [-0.5, W - 0.5] x [-0.5, H - 0.5]
    assert INTR.in_image([[-0.5, -0.5], [639.5, 479.5]]).all()
    assert not INTR.in_image([[-0.51, 10.0]]).any() and not INTR.in_image([[10.0, 479.51]]).any()
    assert not INTR.in_image([[2.0, 10.0]], margin_px=4.0).any()


def test_project_matches_K_R_t_and_opencv():
    rng = np.random.default_rng(0)
    for _ in range(20):
        T = pose(random_rotation(rng), rng.uniform([-0.3, -0.3, 0.8], [0.3, 0.3, 1.5]))
        P = rng.uniform(-0.2, 0.2, size=(50, 3))
        uv, Z = V.project(INTR.K, T, P)
        h = (INTR.K @ T[:3, :]) @ np.vstack([P.T, np.ones(len(P))])
        np.testing.assert_allclose(uv, (h[:2] / h[2]).T, rtol=0, atol=1e-9)
        np.testing.assert_allclose(Z, h[2], atol=1e-12)
        rvec, _ = cv2.Rodrigues(T[:3, :3])
        uv_cv, _ = cv2.projectPoints(P, rvec, T[:3, 3], INTR.K, None)
        np.testing.assert_allclose(uv, uv_cv.reshape(-1, 2), atol=1e-7)
    # the principal point is where the optical axis lands
    np.testing.assert_allclose(V.project(INTR.K, np.eye(4), [[0.0, 0.0, 2.0]])[0], [[315.0, 254.0]])


# ------------------------------------------------------------------------------------------ visibility


def test_marker_visibility_cases():
    L = 0.045
    facing = rot_x(np.pi)  # marker z (normal) = -Z_C: it faces the camera squarely
    assert V.marker_visibility(INTR, pose(facing, (0.0, 0.0, 1.0)), L) == V.VISIBLE
    # behind the camera, and straddling the near plane
    assert V.marker_visibility(INTR, pose(facing, (0.0, 0.0, -1.0)), L) == V.BEHIND
    assert V.marker_visibility(INTR, pose(rot_x(np.pi / 2 + 0.3), (0.0, 0.0, 0.06)), L, near=0.05) == V.BEHIND
    # facing away (normal along the ray) and seen edge-on beyond 80 deg
    assert V.marker_visibility(INTR, pose(np.eye(3), (0.0, 0.0, 1.0)), L) == V.FACING_AWAY
    assert V.marker_visibility(INTR, pose(rot_x(np.pi - np.radians(79.0)), (0.0, 0.0, 1.0)), L) == V.VISIBLE
    assert V.marker_visibility(INTR, pose(rot_x(np.pi - np.radians(81.0)), (0.0, 0.0, 1.0)), L) == V.FACING_AWAY
    # the criterion is about the ray to the marker, not the optical axis: a marker parallel to the image
    # plane far off-axis is seen at an angle
    X = 1.0 * math.tan(math.radians(85.0))
    assert V.marker_visibility(INTR, pose(facing, (X, 0.0, 1.0)), L) == V.FACING_AWAY
    # outside the image (and inside the margin)
    assert V.marker_visibility(INTR, pose(facing, (0.5, 0.0, 1.0)), L) == V.OUTSIDE
    u_edge = INTR.width - 0.5 - 2.0  # right-hand corners 2 px from the border
    x = (u_edge - INTR.u0) / INTR.px * 1.0 - L / 2
    assert V.marker_visibility(INTR, pose(facing, (x, 0.0, 1.0)), L, margin_px=4.0) == V.OUTSIDE
    assert V.marker_visibility(INTR, pose(facing, (x, 0.0, 1.0)), L, margin_px=1.0) == V.VISIBLE


def test_body_visibility_behind_outside_facing_away():
    vis = V.ProjectedCornerVision(INTR, noise_px=0.0)
    lay = LAYOUTS["object"]
    T_top = pose(rot_x(np.pi - np.radians(30.0)), (0.0, 0.0, 1.0))  # top face (+Z_O) turned to the camera
    assert set(vis.visible_corners(lay, T_top)) == {13, 14}  # top and -Y face; the others face away
    assert vis.visible_corners(lay, shifted(T_top, (0.0, 0.0, -2.0))) == {}  # behind the camera
    assert vis.visible_corners(lay, pose(T_top[:3, :3], (1.0, 0.0, 1.0))) == {}  # off to the right


def test_occlusion_by_the_other_body():
    T_o = pose(rot_x(np.pi - np.radians(30.0)), (0.0, 0.0, 1.0))
    # gripper housing centred on the line of sight to the object, 25 cm in front of it
    T_g = pose(np.eye(3), np.array([0.0, 0.0, 0.75]) - np.array(V.GRIPPER_BODY_CENTER_IN_TCP))
    _, o = V.ProjectedCornerVision(INTR, noise_px=0.0, occlusion=True).corners(T_g, T_o)
    assert o == {}  # hidden behind the gripper housing
    _, o = V.ProjectedCornerVision(INTR, noise_px=0.0, occlusion=False).corners(T_g, T_o)
    assert set(o) == {13, 14}
    # moved aside, it no longer hides the object
    T_g[:3, 3] += [0.2, 0.0, 0.0]
    _, o = V.ProjectedCornerVision(INTR, noise_px=0.0, occlusion=True).corners(T_g, T_o)
    assert set(o) == {13, 14}
    # ray/box primitive: a point behind a unit box is hidden, one in front or on its surface is not
    hb = V.ray_hits_box(np.array([[0.0, 0.0, 3.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.5], [2.0, 0.0, 3.0]]),
                        pose(p=(0.0, 0.0, 2.0)), (0.5, 0.5, 0.5))
    assert hb.tolist() == [True, False, False, False]


# ------------------------------------------------------------------------------------------ layouts


@pytest.mark.parametrize("name", ["gripper", "object"])
def test_layout_geometry(name):
    lay = LAYOUTS[name]
    hull = lay.hull
    half = np.asarray(hull.half_extents)
    assert len(set(lay.ids)) == len(lay.ids) and all(0 <= i < 50 for i in lay.ids)  # DICT_4X4_50 ids
    for m in lay.markers:
        assert 0.04 <= m.size <= 0.05
        R = m.T_body_marker[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        # corners: on one face of the hull, inside it, normal outward, order TL, TR, BR, BL (x right, y up)
        c_box = V.transform_points(np.linalg.inv(hull.T_body_box), m.corners_body)
        n_box = hull.T_body_box[:3, :3].T @ m.normal_body
        k = int(np.argmax(np.abs(n_box)))
        np.testing.assert_allclose(c_box[:, k], np.sign(n_box[k]) * half[k], atol=1e-12)
        assert np.all(np.abs(c_box) <= half + 1e-12)
        c = m.corners_body
        np.testing.assert_allclose(c[1] - c[0], m.size * R[:, 0], atol=1e-12)  # TL -> TR along +x
        np.testing.assert_allclose(c[0] - c[3], m.size * R[:, 1], atol=1e-12)  # BL -> TL along +y
    normals = np.array([m.normal_body for m in lay.markers])
    assert len({tuple(np.round(n, 9)) for n in normals}) == len(lay.markers)  # one marker per face


def test_layout_specifics():
    g, o = LAYOUTS["gripper"], LAYOUTS["object"]
    assert g.ids == (0, 1, 2, 3) and o.ids == (10, 11, 12, 13, 14)
    # gripper: markers on the housing's four side faces, all behind the TCP (towards the flange)
    assert all(m.T_body_marker[2, 3] == pytest.approx(-0.09) for m in g.markers)
    assert all(abs(m.normal_body[2]) < 1e-12 for m in g.markers)
    # object: no marker on the bottom face
    assert all(m.normal_body[2] > -0.5 for m in o.markers)
    assert 14 in o and 15 not in o and o.marker(14).normal_body[2] == pytest.approx(1.0)


def test_corner_order_matches_the_aruco_detector():
    """Warp real DICT_4X4_50 markers onto our projected corners, detect them with cv2.aruco: same ids, same
    corner order (the interface a rendered-image mode will feed the estimator through)."""
    lay = LAYOUTS["object"]
    T = pose(cv2.Rodrigues(np.array([[2.5], [0.3], [0.2]]))[0], (0.02, -0.01, 0.5))
    corners = V.ProjectedCornerVision(INTR, noise_px=0.0).visible_corners(lay, T)
    assert len(corners) >= 2
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    img = np.full((INTR.height, INTR.width), 255, np.uint8)
    S = 600
    src = np.array([[-0.5, -0.5], [S - 0.5, -0.5], [S - 0.5, S - 0.5], [-0.5, S - 0.5]], np.float32)
    for i, uv in corners.items():
        marker = cv2.aruco.generateImageMarker(dictionary, i, S, borderBits=1)
        H = cv2.getPerspectiveTransform(src, uv.astype(np.float32))
        warped = cv2.warpPerspective(marker, H, img.shape[::-1], flags=cv2.INTER_AREA, borderValue=255)
        mask = cv2.warpPerspective(np.full_like(marker, 255), H, img.shape[::-1], flags=cv2.INTER_NEAREST)
        img[mask > 0] = warped[mask > 0]
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    found, ids, _ = cv2.aruco.ArucoDetector(dictionary, params).detectMarkers(img)
    assert ids is not None and sorted(ids.ravel().tolist()) == sorted(corners)
    for c, i in zip(found, ids.ravel()):
        assert np.abs(c.reshape(4, 2) - corners[int(i)]).max() < 1.5


# ------------------------------------------------------------------------------------------ estimation


@pytest.mark.parametrize("name", ["gripper", "object"])
def test_noise_free_estimation_recovers_the_pose(name):
    rng = np.random.default_rng(11)
    lay = LAYOUTS[name]
    vis = V.ProjectedCornerVision(INTR, noise_px=0.0, occlusion=False)
    for k in range(50):
        T = random_body_pose(rng, lay, min_visible=2 if k % 2 else 1)
        corners = vis.visible_corners(lay, T)
        est = V.MarkerPoseEstimator(INTR, lay)
        if len(corners) == 1:  # one marker: needs a previous estimate (or a decisive view); give a nearby one
            est.set_estimate(T @ pose(rot_x(0.05)), 0.0)
        m = est.estimate(corners, 1.0 / 30.0)
        assert m.valid and m.status == "ok" and m.n_markers == len(corners) and m.age == 0.0
        dp, dr = V.pose_error(m.T_cam_body, T)
        assert dp < 1e-6 and dr < 1e-6, (k, dp, dr)
        assert m.reprojection_error_px < 1e-6


def test_accuracy_at_0p3_px_noise(capsys):
    """300 seeded random poses of both bodies, 0.5-1.5 m, >= 2 markers each; compared with the Cramer-Rao
    bound of the corner measurements (the estimator is efficient, so the numbers are set by the geometry:
    a 4.5 cm marker is about 39 px wide at 1 m)."""
    rng = np.random.default_rng(2024)
    vis = V.ProjectedCornerVision(INTR, noise_px=0.3, occlusion=False)
    errors = {name: [] for name in LAYOUTS}
    crb = {name: [] for name in LAYOUTS}
    times = []
    for k in range(300):
        T_g = random_body_pose(rng, LAYOUTS["gripper"])
        T_o = random_body_pose(rng, LAYOUTS["object"])
        vis.reset(seed=k)  # independent frames: no previous estimate, no gating
        g_corners, o_corners = vis.corners(T_g, T_o)
        for name, T, corners, est in (("gripper", T_g, g_corners, vis.gripper_estimator),
                                      ("object", T_o, o_corners, vis.object_estimator)):
            t0 = time.perf_counter()
            m = est.estimate(corners, 0.0)
            times.append(time.perf_counter() - t0)
            assert m.valid and m.n_markers >= 2
            errors[name].append(V.pose_error(m.T_cam_body, T))
            crb[name].append(_crb_trace(LAYOUTS[name], T, sorted(corners), 0.3))
    lines = []
    for name in LAYOUTS:
        e = np.array(errors[name])
        et, er = e[:, 0] * 1e3, np.degrees(e[:, 1])
        c = np.array(crb[name])
        eff_t = np.sqrt(np.mean(e[:, 0] ** 2) / np.mean(c[:, 0]))
        eff_r = np.sqrt(np.mean(e[:, 1] ** 2) / np.mean(c[:, 1]))
        lines.append(
            f"{name}: translation median {np.median(et):.2f} mm, p95 {np.percentile(et, 95):.2f} mm; "
            f"rotation median {np.median(er):.3f} deg, p95 {np.percentile(er, 95):.3f} deg; "
            f"RMS / CRB {eff_t:.2f} (t), {eff_r:.2f} (R)"
        )
        assert np.median(et) < 3.5 and np.percentile(et, 95) < 15.0
        assert np.median(er) < 0.7 and np.percentile(er, 95) < 1.8
        assert 0.7 < eff_t < 1.3 and 0.7 < eff_r < 1.3
    lines.append(f"estimate(): median {np.median(times) * 1e6:.0f} us per body and frame")
    with capsys.disabled():
        print("\n" + "\n".join(lines))


def _crb_trace(layout, T, ids, sigma):
    """(tr cov_t, tr cov_R) of the Cramer-Rao bound for i.i.d. Gaussian corner noise sigma [px];
    perturbation p + dp, exp(dtheta) R, both in the camera frame."""
    obj = np.concatenate([layout.marker(i).corners_body for i in ids])

    def uv(x):
        Tp = T.copy()
        Tp[:3, :3] = cv2.Rodrigues(x[3:].reshape(3, 1))[0] @ T[:3, :3]
        Tp[:3, 3] = T[:3, 3] + x[:3]
        return V.project(INTR.K, Tp, obj)[0].ravel()

    h = 1e-7
    J = np.column_stack([(uv(e) - uv(-e)) / (2 * h) for e in np.eye(6) * h])
    C = sigma**2 * np.linalg.inv(J.T @ J)
    return np.trace(C[:3, :3]), np.trace(C[3:, 3:])


def test_hold_when_the_body_leaves_the_image():
    vis = V.ProjectedCornerVision(INTR, noise_px=0.3, seed=3)
    R = rot_x(np.pi - np.radians(30.0))
    T_g = pose(R, (-0.3, 0.0, 1.0))
    dt = 1.0 / 30.0
    held = None
    for k in range(40):
        t = k * dt
        T_o = pose(R, (0.1 + 0.02 * k, 0.0, 1.0))  # slides right, out of the image at about k = 13
        _, m = vis.measure(T_g, T_o, t)
        if m.valid:
            held, t_valid = m.T_cam_body, t
            assert m.age == 0.0 and V.pose_error(m.T_cam_body, T_o)[0] < 0.01
        else:
            assert held is not None and m.status == "no_markers" and m.n_markers == 0
            np.testing.assert_array_equal(m.T_cam_body, held)
            assert m.age == pytest.approx(t - t_valid)
    assert not m.valid and m.age > 0.5
    # back in view (still within the gate's growing tolerance): valid again
    _, m = vis.measure(T_g, pose(R, (0.1, 0.0, 1.0)), 40 * dt)
    assert m.valid and m.age == 0.0


def test_no_estimate_before_the_first_valid_one():
    est = V.MarkerPoseEstimator(INTR, LAYOUTS["object"])
    m = est.estimate({}, 0.0)
    assert not m.valid and m.T_cam_body is None and m.age == math.inf and m.status == "no_markers"
    m = est.estimate({42: np.zeros((4, 2))}, 0.1)  # an id that is not ours is ignored
    assert not m.valid and m.n_markers == 0


def test_single_marker_ambiguity_resolved_with_the_previous_estimate():
    """Top marker only, seen at 20 deg from 1.5 m: with 0.3 px noise IPPE's lower-error solution is often the
    mirrored one. Without a previous estimate those frames are refused ("ambiguous"); with one (from a
    two-marker frame) the right solution is picked."""
    lay = LAYOUTS["object"]
    T = pose(rot_x(np.pi - np.radians(20.0)), (0.05, 0.02, 1.5))
    exact = V.ProjectedCornerVision(INTR, noise_px=0.0).visible_corners(lay, T)
    assert set(exact) == {13, 14}
    marker = lay.marker(14)
    rng = np.random.default_rng(0)
    flipped_cases = 0
    for _ in range(100):
        c14 = exact[14] + rng.normal(0.0, 0.3, (4, 2))
        _, rvecs, tvecs, _ = cv2.solvePnPGeneric(marker.corners_marker, c14, INTR.K, None,
                                                 flags=cv2.SOLVEPNP_IPPE_SQUARE)
        best = V._rvec_tvec_to_T(rvecs[0], tvecs[0]) @ np.linalg.inv(marker.T_body_marker)
        if V.pose_error(best, T)[1] < np.radians(15.0):
            continue  # only the frames where the lowest-error solution is the wrong one
        flipped_cases += 1
        m = V.MarkerPoseEstimator(INTR, lay).estimate({14: c14}, 0.0)
        assert not m.valid and m.status == "ambiguous"
        est = V.MarkerPoseEstimator(INTR, lay)
        assert est.estimate(exact, 0.0).valid  # two markers: unique
        m = est.estimate({14: c14}, 1.0 / 30.0)
        assert m.valid and m.n_markers == 1
        assert V.pose_error(m.T_cam_body, T)[1] < np.radians(10.0)
    assert flipped_cases >= 10


def test_gating_rejects_implausible_jumps():
    lay = LAYOUTS["object"]
    vis = V.ProjectedCornerVision(INTR, noise_px=0.0)
    T0 = pose(rot_x(np.pi - np.radians(30.0)), (0.0, 0.0, 1.0))
    dt = 1.0 / 30.0
    est = V.MarkerPoseEstimator(INTR, lay)
    assert est.estimate(vis.visible_corners(lay, T0), 0.0).valid
    # 0.3 m in one frame: rejected, previous pose held
    T_jump = shifted(T0, (0.0, 0.0, 0.3))
    m = est.estimate(vis.visible_corners(lay, T_jump), dt)
    assert not m.valid and m.status == "gated" and m.n_markers == 2
    np.testing.assert_allclose(m.T_cam_body, T0, atol=1e-9)
    assert m.age == pytest.approx(dt) and m.reprojection_error_px < 1e-6
    # 40 deg in one frame: rejected too (the held pose is still T0, now 2 frames old: 60 deg would pass)
    T_turn = T0 @ pose(cv2.Rodrigues(np.array([[0.0], [0.0], [np.radians(40.0)]]))[0])
    est_r = V.MarkerPoseEstimator(INTR, lay)
    est_r.estimate(vis.visible_corners(lay, T0), 0.0)
    m = est_r.estimate(vis.visible_corners(lay, T_turn), dt)
    assert not m.valid and m.status == "gated"
    assert est_r.estimate(vis.visible_corners(lay, T_turn), 2 * dt).valid
    # plausible motion is accepted
    est2 = V.MarkerPoseEstimator(INTR, lay)
    est2.estimate(vis.visible_corners(lay, T0), 0.0)
    m = est2.estimate(vis.visible_corners(lay, shifted(T0, (0.05, 0.0, 0.1))), dt)
    assert m.valid
    # the tolerance grows with the time since the last valid estimate: a body lost for 0.5 s is reacquired
    m = est2.estimate(vis.visible_corners(lay, T_jump), dt + 0.5)
    assert m.valid
    # parameterised / disabled
    strict = V.MarkerPoseEstimator(INTR, lay, gate_translation=0.05)
    strict.estimate(vis.visible_corners(lay, T0), 0.0)
    assert strict.estimate(vis.visible_corners(lay, shifted(T0, (0.1, 0.0, 0.0))), dt).status == "gated"
    free = V.MarkerPoseEstimator(INTR, lay, gate=False)
    free.estimate(vis.visible_corners(lay, T0), 0.0)
    assert free.estimate(vis.visible_corners(lay, T_jump), dt).valid


def test_bad_corners_are_rejected_by_the_reprojection_check():
    lay = LAYOUTS["object"]
    vis = V.ProjectedCornerVision(INTR, noise_px=0.0)
    T0 = pose(rot_x(np.pi - np.radians(30.0)), (0.0, 0.0, 1.0))
    corners = vis.visible_corners(lay, T0)
    est = V.MarkerPoseEstimator(INTR, lay)
    assert est.estimate(corners, 0.0).valid
    bad = dict(corners)
    bad[13] = corners[13] + [[15.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, -15.0]]  # a mis-detected marker
    m = est.estimate(bad, 1.0 / 30.0)
    assert not m.valid and m.status == "reprojection" and m.reprojection_error_px > 3.0
    np.testing.assert_allclose(m.T_cam_body, T0, atol=1e-9)


@pytest.mark.determinism
def test_determinism_with_the_seed():
    rng = np.random.default_rng(5)
    traj = [(random_body_pose(rng, LAYOUTS["gripper"]), random_body_pose(rng, LAYOUTS["object"]))
            for _ in range(10)]

    def run(seed):
        vis = V.ProjectedCornerVision(INTR, noise_px=0.3, seed=seed, estimator_config=V.EstimatorConfig(gate=False))
        out = []
        for k, (T_g, T_o) in enumerate(traj):
            g, o = vis.measure(T_g, T_o, k / 30.0)
            out.append((g.valid, g.T_cam_body, o.valid, o.T_cam_body))
        return out

    a, b, c = run(7), run(7), run(8)
    for (va, Ta, wa, Sa), (vb, Tb, wb, Sb) in zip(a, b):
        assert va == vb and wa == wb
        np.testing.assert_array_equal(Ta, Tb)
        np.testing.assert_array_equal(Sa, Sb)
    assert any(not np.array_equal(x[1], y[1]) for x, y in zip(a, c))
    # reset() replays the noise stream
    vis = V.ProjectedCornerVision(INTR, noise_px=0.3, seed=7)
    first = vis.corners(*traj[0])
    vis.reset()
    again = vis.corners(*traj[0])
    for d1, d2 in zip(first, again):
        assert d1.keys() == d2.keys() and all(np.array_equal(d1[i], d2[i]) for i in d1)


def _gradient_of_reprojection(obj, img, T):
    """J^T r of the reprojection error at the pose T, relative to |J| |r|: 0 at the least-squares minimum."""
    rvec, tvec = V._T_to_rvec_tvec(T)
    uv, J = cv2.projectPoints(obj, rvec, tvec, INTR.K, INTR.dist_coeffs)
    r = (uv.reshape(-1, 2) - img).ravel()
    J = J[:, :6]
    return np.linalg.norm(J.T @ r) / (np.linalg.norm(J) * np.linalg.norm(r))


@pytest.mark.determinism
def test_polish_steps_reach_the_least_squares_minimum_from_any_start():
    """OpenCV's LM stops short of the minimum (at a point a BLAS kernel's rounding moves: experiment 1 then
    differed by 1e-4..5e-2 between kernels); the Gauss-Newton steps end at the minimum: the gradient of the
    reprojection error vanishes there, and two starts 1e-7 apart (what two kernels gave) end within 1e-12."""
    rng = np.random.default_rng(21)
    layout = LAYOUTS["gripper"]
    vis = V.ProjectedCornerVision(INTR, noise_px=0.0, occlusion=False)
    lm_gradients, polished_gradients = [], []
    for k in range(20):
        T = random_body_pose(rng, layout, min_visible=1 + k % 2)
        corners = {i: c + rng.normal(scale=0.3, size=c.shape) for i, c in vis.visible_corners(layout, T).items()}
        ids = sorted(corners)
        img = np.concatenate([corners[i] for i in ids])
        obj = np.ascontiguousarray(np.concatenate([layout.marker(i)._corners_body for i in ids]))
        results = {}
        for steps in (0, 4):
            est = V.MarkerPoseEstimator(INTR, layout, V.EstimatorConfig(polish_steps=steps, gate=False))
            results[steps] = [est._refine(start, obj, img) for start in (T, shifted(T, [1e-7, -1e-7, 1e-7]))]
        lm_gradients.append(_gradient_of_reprojection(obj, img, results[0][0]))
        polished_gradients.append(_gradient_of_reprojection(obj, img, results[4][0]))
        assert np.abs(results[4][0] - results[4][1]).max() < 1e-12, k
        assert polished_gradients[-1] < 1e-9, (k, polished_gradients[-1])
    assert max(polished_gradients) < 1e-3 * max(lm_gradients)   # the LM alone is not at the minimum
