"""Frames and cameras: each conversion round-trips, matches a hand-computed case and rejects the wrong reading."""

import math

import numpy as np
import pytest
import torch

from trumans_vision import geometry as g


def test_zup_yup_round_trip_and_hand_case():
    p = torch.randn(10, 3)
    assert torch.allclose(g.yup_to_zup(g.zup_to_yup(p)), p)
    # Blender z-up "up" (0,0,1) is TRUMANS y-up (0,1,0); Blender +y (forward) is TRUMANS -z
    assert g.zup_to_yup(torch.tensor([0.0, 0.0, 1.0])).tolist() == [0.0, 1.0, 0.0]
    assert g.zup_to_yup(torch.tensor([0.0, 1.0, 0.0])).tolist() == [0.0, 0.0, -1.0]
    assert g.zup_to_yup(torch.tensor([1.0, 2.0, 3.0])).tolist() == [1.0, 3.0, -2.0]  # (x, z, -y)


def test_opengl_to_opencv_flips_camera_axes():
    # A Blender/OpenGL camera at (0, 0, 5) looking down -z with y up
    c2w_gl = torch.eye(4)
    c2w_gl[2, 3] = 5.0
    c2w_cv = g.opengl_to_opencv(c2w_gl)
    w2c = g.invert_rigid(c2w_cv)
    origin_cam = g.transform_points(w2c, torch.tensor([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    # the world origin lies in front (z = +5 in OpenCV), world up projects upwards (negative y)
    assert origin_cam[0].tolist() == pytest.approx([0.0, 0.0, 5.0])
    assert origin_cam[1, 1] < 0
    # the wrong reading (no flip) would put the origin behind the camera
    assert g.transform_points(g.invert_rigid(c2w_gl), torch.zeros(1, 3))[0, 2] < 0
    assert torch.allclose(g.opencv_to_opengl(c2w_cv), c2w_gl)


def test_rigid_inverse_and_transform():
    R = g.axis_angle_to_matrix(torch.tensor([0.0, math.pi / 2, 0.0]))
    T = g.rigid(R, torch.tensor([1.0, 2.0, 3.0]))
    # rotating +x by 90 deg about y gives -z, then translate
    moved = g.transform_points(T, torch.tensor([[1.0, 0.0, 0.0]]))[0]
    assert moved.tolist() == pytest.approx([1.0, 2.0, 2.0], abs=1e-6)
    assert torch.allclose(T @ g.invert_rigid(T), torch.eye(4), atol=1e-6)


def test_project_unproject_round_trip_and_pixel_centres():
    K = torch.tensor([[100.0, 0, 32.0], [0, 100.0, 24.0], [0, 0, 1]])
    p = torch.tensor([[0.0, 0.0, 2.0], [0.2, -0.1, 4.0]])
    uv = g.project(p, K)
    assert uv[0].tolist() == [32.0, 24.0]  # the principal point
    assert uv[1].tolist() == pytest.approx([32.0 + 100 * 0.05, 24.0 - 100 * 0.025])
    assert torch.allclose(g.unproject(uv, p[:, 2], K), p, atol=1e-6)
    with pytest.raises(ValueError, match=r"K: expected shape .*3, 3\)"):
        g.project(p, torch.eye(4))


def test_axis_angle_round_trip():
    # axis-angle is unique only for angles below pi: random axes, angles in [0, 3.0] rad, seeded
    g_ = torch.Generator().manual_seed(0)
    axes = torch.nn.functional.normalize(torch.randn(64, 3, generator=g_), dim=1)
    aa = axes * torch.rand(64, 1, generator=g_) * 3.0
    assert torch.allclose(g.matrix_to_axis_angle(g.axis_angle_to_matrix(aa)), aa, atol=1e-5)


def test_euler_xyz_matches_scipy_extrinsic_xyz():
    from scipy.spatial.transform import Rotation

    e = np.array([[0.3, -0.7, 1.1], [0.0, 0.5, 0.0]])
    R = g.euler_xyz_to_matrix(torch.tensor(e, dtype=torch.float64)).numpy()
    assert np.allclose(R, Rotation.from_euler("xyz", e).as_matrix(), atol=1e-12)
    # and not the intrinsic reading
    assert not np.allclose(R[0], Rotation.from_euler("XYZ", e[0]).as_matrix(), atol=1e-3)


def test_move_body_to_camera_rotates_about_pelvis():
    # a body whose rest pelvis sits at J0; rotating the world must keep the posed pelvis at R (J0 + t) + t_c
    j0 = torch.tensor([0.0, 0.3, 0.02])
    go = torch.tensor([0.1, 0.2, -0.3])
    tr = torch.tensor([1.0, 0.0, 2.0])
    R = g.axis_angle_to_matrix(torch.tensor([0.0, 1.0, 0.0]))
    T = g.rigid(R, torch.tensor([0.5, -0.2, 3.0]))
    orient_c, transl_c = g.move_body_to_camera(go, tr, T, j0)
    pelvis_world = j0 + tr  # the root rotation acts about J0, so the pelvis is J0 + transl
    pelvis_cam = g.transform_points(T, pelvis_world[None])[0]
    assert torch.allclose(j0 + transl_c, pelvis_cam, atol=1e-6)
    assert torch.allclose(g.axis_angle_to_matrix(orient_c), R @ g.axis_angle_to_matrix(go), atol=1e-6)
