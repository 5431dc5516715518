"""telecosim.models.camera: the one pinhole model (known points, projection <-> back-projection, the forms agree) and
telecosim.models.markers: the one marker layout, as every user sees it."""

import numpy as np
import pytest

from telecosim.models import camera, markers, render, vision
from telecosim.models.cell import CellConfig
from telecosim.models.poses import homogeneous, matrix_from_quat

INTR = camera.CameraIntrinsics()


def test_known_points():
    # the optical axis lands on the principal point, at any depth
    for Z in (0.1, 1.0, 7.0):
        np.testing.assert_array_equal(INTR.pixel([0.0, 0.0, Z]), [315.0, 254.0])
        assert camera.project_point([0.0, 0.0, Z]) == (pytest.approx([0.0, 0.0]), Z)
    # 10 cm right and 5 cm up at 1 m: u = 868 * 0.1 + 315, v = 869 * -0.05 + 254 (Y_C points down)
    P = [0.1, -0.05, 1.0]
    np.testing.assert_allclose(INTR.pixel(P), [401.8, 210.55], rtol=0, atol=1e-12)
    (x, y), Z = camera.project_point([0.2, -0.1, 2.0])
    assert (x, y, Z) == (pytest.approx(0.1), pytest.approx(-0.05), 2.0)
    np.testing.assert_allclose(camera.project(INTR.K, np.eye(4), [P])[0], [[401.8, 210.55]], atol=1e-12)


def test_projection_then_back_projection_is_the_identity():
    rng = np.random.default_rng(3)
    P = np.column_stack([rng.uniform(-0.5, 0.5, 200), rng.uniform(-0.4, 0.4, 200), rng.uniform(0.2, 3.0, 200)])
    for X in P:
        u, v = INTR.pixel(X)
        np.testing.assert_allclose(INTR.back_project(u, v, X[2]), X, rtol=0, atol=1e-14)
    # and pixels -> rays -> pixels
    uv = rng.uniform([-0.5, -0.5], [639.5, 479.5], size=(200, 2))
    for (u, v), Z in zip(uv, rng.uniform(0.2, 3.0, 200)):
        np.testing.assert_allclose(INTR.pixel(INTR.back_project(u, v, Z)), [u, v], rtol=0, atol=1e-9)


def test_the_projection_forms_agree():
    """K [R | t] X / Z (vision), f X/Z + c (renderer), px X / Z + u0 (cell), X/Z (controllers): one model,
    equal to rounding."""
    rng = np.random.default_rng(4)
    T = homogeneous(matrix_from_quat(rng.normal(size=4)), [0.05, -0.02, 1.2])
    pts = rng.uniform(-0.2, 0.2, size=(100, 3))
    uv, Z = camera.project(INTR.K, T, pts)
    P_cam = pts @ T[:3, :3].T + T[:3, 3]
    np.testing.assert_array_equal(Z, P_cam[:, 2])
    np.testing.assert_allclose(INTR.pixels_from_normalized(camera.normalized(P_cam)), uv, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array([INTR.pixel(X) for X in P_cam]), uv, rtol=0, atol=1e-9)
    xy = np.array([camera.project_point(X)[0] for X in P_cam])
    np.testing.assert_array_equal(xy, camera.normalized(P_cam))   # the same divisions
    assert INTR.in_image(uv).all()


def test_every_user_has_the_one_camera_and_the_one_layout():
    assert vision.CameraIntrinsics is camera.CameraIntrinsics and vision.project is camera.project
    assert isinstance(CellConfig().camera, camera.CameraIntrinsics) and CellConfig().camera == INTR
    assert render.MarkerSceneRenderer().intrinsics == INTR
    assert vision.gripper_layout is markers.gripper_layout and vision.object_layout is markers.object_layout
    assert render.MARKER_CELLS == markers.MARKER_CELLS == 6
    assert CellConfig().object_size == markers.OBJECT_CUBE_SIZE
    g, o = markers.gripper_layout(), markers.object_layout()
    assert g.ids == markers.GRIPPER_MARKER_IDS == (0, 1, 2, 3)
    assert o.ids == markers.OBJECT_MARKER_IDS == (10, 11, 12, 13, 14)
    assert {m.size for m in g.markers + o.markers} == {markers.MARKER_SIZE}
    assert max(g.ids + o.ids) < 50   # DICT_4X4_50
    # each marker sits on its body's hull, centred on a face, facing out
    for layout in (g, o):
        c, h = layout.hull.T_body_box[:3, 3], np.asarray(layout.hull.half_extents)
        for m in layout.markers:
            rel, n = m.T_body_marker[:3, 3] - c, m.normal_body
            assert np.isclose(np.abs(rel) @ np.abs(n), h @ np.abs(n)) and rel @ n > 0
