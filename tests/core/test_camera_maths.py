"""Camera maths of trumans_vision.cameras: look_at, the orbit ring, the ego camera, intrinsics from a field
of view (moved from tests/renderers/test_views.py; renderers.views' torch copies are gone)."""

import math

import numpy as np
import pytest

from trumans_vision.cameras import ego_from_heads, intrinsics_from_fov, look_at, orbit_eyes


def _apply(T, p):
    return T[:3, :3] @ np.asarray(p, dtype=np.float64) + T[:3, 3]


def test_look_at_puts_target_on_optical_axis_at_image_centre():
    eye, target = (1.0, 1.7, 3.0), (-0.5, 0.9, 0.2)
    T = look_at(eye, target)
    assert T.shape == (4, 4) and T.dtype == np.float64
    pc = _apply(T, target)
    dist = math.dist(eye, target)
    np.testing.assert_allclose(pc, [0.0, 0.0, dist], atol=1e-12)
    K = intrinsics_from_fov(60.0, 648, 484)
    uv = (K @ pc)[:2] / pc[2]
    np.testing.assert_allclose(uv, [324.0, 242.0], atol=1e-9)
    np.testing.assert_allclose(_apply(T, eye), np.zeros(3), atol=1e-12)
    R = T[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(R) - 1) < 1e-12


def test_look_at_is_opencv_y_down_and_world_to_camera():
    T = look_at((0.0, 0.0, 5.0), (0.0, 0.0, 0.0))
    # a point above the target (world +y is up) must have negative camera y (OpenCV y points down)
    assert _apply(T, (0.0, 1.0, 0.0))[1] < 0
    # camera x points right: looking along -z world with y up, world +x is on the right
    assert _apply(T, (1.0, 0.0, 0.0))[0] > 0
    # world_to_cam, not cam_to_world: the eye maps to the origin, the target to +z
    assert _apply(T, (0.0, 0.0, 0.0))[2] == pytest.approx(5.0)
    np.testing.assert_allclose(_apply(look_at([0.0, 1.0, 3.0], [0.0, 1.0, 0.0]), [1.0, 2.0, 0.0]),
                               [1.0, -1.0, 3.0], atol=1e-12)
    with pytest.raises(ValueError, match="parallel"):
        look_at((0.0, 5.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="coincide"):
        look_at((1.0, 1.0, 1.0), (1.0, 1.0, 1.0))


def test_orbit_radius_height_and_aim():
    """Height is the ABSOLUTE world height of the eyes (the rendered orbit rig's semantics; the removed
    renderers.views.orbit_cameras took a height above the centre)."""
    center = np.array([0.5, 1.0, -0.2])
    eyes = orbit_eyes(center, 8, radius=3.0, height=1.6)
    assert eyes.shape == (8, 3)
    for eye in eyes:
        T = look_at(eye, center)
        assert math.hypot(eye[0] - 0.5, eye[2] + 0.2) == pytest.approx(3.0, abs=1e-12)
        assert eye[1] == pytest.approx(1.6, abs=1e-12)
        pc = _apply(T, center)
        assert abs(pc[0]) < 1e-12 and abs(pc[1]) < 1e-12 and pc[2] > 0
    assert eyes[0, 2] == pytest.approx(-0.2 + 3.0, abs=1e-12)        # camera 0 on the +z side
    assert eyes[2, 0] == pytest.approx(0.5 + 3.0, abs=1e-12)         # camera 2 of 8 (90 deg) on the +x side
    with pytest.raises(ValueError, match="N >= 1"):
        orbit_eyes(center, 0)


def test_ego_camera_looks_along_head_forward():
    # head at (1, 1.6, 0) turned 90 degrees about y: its +z (forward) points along world +x
    c, s = 0.0, 1.0
    head = np.array([[c, 0, s, 1.0], [0, 1, 0, 1.6], [-s, 0, c, 0.0], [0, 0, 0, 1]])
    (T,) = ego_from_heads(head[None], offset=(0.0, 0.0, 0.0))
    np.testing.assert_allclose(_apply(T, (3.0, 1.6, 0.0)), [0.0, 0.0, 2.0], atol=1e-12)  # 2 m ahead
    assert _apply(T, (1.0, 2.6, 0.0))[1] < -0.9                                        # world up = -y
    (T2,) = ego_from_heads(head[None], offset=(0.0, 0.1, 0.1))
    np.testing.assert_allclose(_apply(T2, (1.1, 1.7, 0.0)), np.zeros(3), atol=1e-12)


def test_intrinsics_from_fov():
    K = intrinsics_from_fov(90.0, 640, 480)
    assert K[0, 0] == pytest.approx(320.0) and K[1, 1] == pytest.approx(320.0)
    assert K[0, 2] == 320.0 and K[1, 2] == 240.0
    K = intrinsics_from_fov(60.0, 648, 484)
    assert K[0, 0] == pytest.approx(324.0 / math.tan(math.radians(30.0)), rel=1e-12)
    # a point at the edge of the field of view lands exactly on the image border
    x = math.tan(math.radians(30.0))
    assert K[0, 0] * x + K[0, 2] == pytest.approx(648.0, rel=1e-12)
    with pytest.raises(ValueError, match="fov"):
        intrinsics_from_fov(180.0, 10, 10)
