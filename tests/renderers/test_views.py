"""View rigs: look_at, orbit ring, ego camera, intrinsics from a field of view."""

import math

import pytest
import torch

from trumans_vision.renderers.views import ego_camera, intrinsics_from_fov, look_at, orbit_cameras


def _apply(T, p):
    return T[:3, :3] @ torch.as_tensor(p, dtype=torch.float32) + T[:3, 3]


def test_look_at_puts_target_on_optical_axis_at_image_centre():
    eye, target = (1.0, 1.7, 3.0), (-0.5, 0.9, 0.2)
    T = look_at(eye, target)
    assert T.shape == (4, 4) and T.dtype == torch.float32
    pc = _apply(T, target)
    dist = math.dist(eye, target)
    assert torch.allclose(pc, torch.tensor([0.0, 0.0, dist]), atol=1e-5)
    K = intrinsics_from_fov(60.0, 648, 484)
    uv = (K @ pc)[:2] / pc[2]
    assert torch.allclose(uv, torch.tensor([324.0, 242.0]), atol=1e-3)
    assert torch.allclose(_apply(T, eye), torch.zeros(3), atol=1e-6)
    R = T[:3, :3]
    assert torch.allclose(R @ R.T, torch.eye(3), atol=1e-6) and abs(torch.det(R).item() - 1) < 1e-6


def test_look_at_is_opencv_y_down_and_world_to_camera():
    T = look_at((0.0, 0.0, 5.0), (0.0, 0.0, 0.0))
    # a point above the target (world +y is up) must have negative camera y (OpenCV y points down)
    assert _apply(T, (0.0, 1.0, 0.0))[1].item() < 0
    # camera x points right: looking along -z world with y up, world +x is on the right
    assert _apply(T, (1.0, 0.0, 0.0))[0].item() > 0
    # world_to_cam, not cam_to_world: the eye maps to the origin, the target to +z
    assert _apply(T, (0.0, 0.0, 0.0))[2].item() == pytest.approx(5.0)
    with pytest.raises(ValueError, match="parallel"):
        look_at((0.0, 5.0, 0.0), (0.0, 0.0, 0.0))


def test_orbit_radius_height_and_aim():
    center = torch.tensor([0.5, 1.0, -0.2])
    Ts = orbit_cameras(center, radius=3.0, height=0.6, n=8)
    assert Ts.shape == (8, 4, 4)
    for T in Ts:
        R, t = T[:3, :3], T[:3, 3]
        eye = -R.T @ t
        horiz = math.hypot(eye[0] - 0.5, eye[2] + 0.2)
        assert horiz == pytest.approx(3.0, abs=1e-5)
        assert eye[1].item() == pytest.approx(1.6, abs=1e-5)
        pc = _apply(T, center)
        assert abs(pc[0].item()) < 1e-5 and abs(pc[1].item()) < 1e-5 and pc[2].item() > 0
    eye0 = -Ts[0, :3, :3].T @ Ts[0, :3, 3]
    assert eye0[2].item() == pytest.approx(-0.2 + 3.0, abs=1e-5)        # camera 0 on the +z side
    with pytest.raises(ValueError, match="n"):
        orbit_cameras(center, 3.0, 0.5, 0)


def test_ego_camera_looks_along_head_forward():
    # head at (1, 1.6, 0) turned 90 degrees about y: its +z (forward) points along world +x
    c, s = 0.0, 1.0
    head = torch.tensor([[c, 0, s, 1.0], [0, 1, 0, 1.6], [-s, 0, c, 0.0], [0, 0, 0, 1]])
    T = ego_camera(head)
    ahead = _apply(T, (3.0, 1.6, 0.0))                                   # 2 m in front of the head
    assert torch.allclose(ahead, torch.tensor([0.0, 0.0, 2.0]), atol=1e-5)
    above = _apply(T, (1.0, 2.6, 0.0))
    assert above[1].item() < -0.9                                        # up in the world = -y in OpenCV
    T2 = ego_camera(head, offset=(0.0, 0.1, 0.1))
    assert torch.allclose(_apply(T2, (1.1, 1.7, 0.0)), torch.zeros(3), atol=1e-5)
    T3 = ego_camera(torch.eye(4), forward="-z")
    assert _apply(T3, (0.0, 0.0, -1.0))[2].item() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="forward"):
        ego_camera(head, forward="z")


def test_intrinsics_from_fov():
    K = intrinsics_from_fov(90.0, 640, 480)
    assert K[0, 0].item() == pytest.approx(320.0) and K[1, 1].item() == pytest.approx(320.0)
    assert K[0, 2].item() == 320.0 and K[1, 2].item() == 240.0
    K = intrinsics_from_fov(60.0, 648, 484)
    assert K[0, 0].item() == pytest.approx(324.0 / math.tan(math.radians(30.0)), rel=1e-6)
    # a point at the edge of the field of view lands exactly on the image border
    x = math.tan(math.radians(30.0))
    assert (K[0, 0] * x + K[0, 2]).item() == pytest.approx(648.0, rel=1e-6)
    with pytest.raises(ValueError, match="fov"):
        intrinsics_from_fov(180.0, 10, 10)
