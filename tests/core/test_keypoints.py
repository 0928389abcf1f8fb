"""COCO-18 keypoints from posed bodies: order, projection by hand, and the three reasons for confidence 0."""

import numpy as np
import pytest
import torch

from trumans_vision.body import BodyModel
from trumans_vision.keypoints import COCO18_JOINTS, coco18_points, project_keypoints

K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def posed():
    bm = BodyModel("smplx")
    with torch.no_grad():
        out = bm({})
    return out.vertices[0].numpy().astype(np.float64), out.joints[0].numpy().astype(np.float64)


def test_coco18_order_on_the_rest_body(posed):
    verts, joints = posed
    pts = coco18_points(verts[None], joints[None], "smplx")[0]
    assert pts.shape == (18, 3)
    np.testing.assert_array_equal(pts[1], joints[12])  # neck
    np.testing.assert_array_equal(pts[0], verts[9120])  # nose: smplx's vertex
    # SMPL-X body frame: +x is the body's left. Right-side slots (2-4, 8-10, 14, 16) have x < 0.
    right, left = [2, 3, 4, 8, 9, 10, 14, 16], [5, 6, 7, 11, 12, 13, 15, 17]
    assert (pts[right, 0] < 0).all() and (pts[left, 0] > 0).all()
    np.testing.assert_allclose(pts[right, 0], -pts[left, 0], atol=1e-6)  # the rest body is symmetric
    assert pts[0, 1] > pts[1, 1] > pts[8, 1] > pts[9, 1] > pts[10, 1]  # nose above neck above hip, knee, ankle
    assert pts[0, 2] > 0.05  # the nose points forward (+z)
    assert sum(j >= 0 for j in COCO18_JOINTS) == 13


def test_projection_by_hand_and_confidences(posed):
    verts, joints = posed
    pts = coco18_points(verts[None], joints[None], "smplx")[0]
    cam = pts * np.array([1.0, -1.0, -1.0]) + np.array([0.0, 0.0, 3.0])  # body facing the camera, 3 m away
    kp = project_keypoints(cam, K, (480, 640))
    u = 500 * cam[:, 0] / cam[:, 2] + 320
    v = 500 * cam[:, 1] / cam[:, 2] + 240
    np.testing.assert_allclose(kp[:, 0], u, rtol=1e-6)
    np.testing.assert_allclose(kp[:, 1], v, rtol=1e-6)
    assert (kp[:, 2] == 1).all() and kp.dtype == np.float32
    # behind the camera, outside the image
    moved = cam.copy()
    moved[4, 2] = -0.5  # right wrist behind
    moved[7, 0] = 5.0  # left wrist far to the right: u = 500 * 5 / 3 + 320 > 640
    kp2 = project_keypoints(moved, K, (480, 640))
    assert kp2[4].tolist() == [0, 0, 0] and kp2[7].tolist() == [0, 0, 0]
    assert (kp2[np.r_[0:4, 5:7, 8:18], 2] == 1).all()


def test_hidden_by_a_nearer_surface_in_the_depth_map():
    pts = np.array([[0.0, 0.0, 3.0], [0.2, 0.0, 3.0], [-0.2, 0.0, 3.0], [0.0, 0.2, 3.0]] + [[0.0, -0.2, 3.0]] * 14)
    depth = np.zeros((480, 640), np.float32)
    u0, v0 = 320, 240  # pixel of point 0
    depth[v0, u0] = 1.0  # a wall 2 m in front of it: hidden
    u1 = int(500 * 0.2 / 3 + 320)
    depth[240, u1] = 2.9  # the skin 0.1 m in front of point 1: within the margin, still visible
    u2 = int(-500 * 0.2 / 3 + 320)
    depth[240, u2] = 3.5  # a surface behind point 2: visible
    kp = project_keypoints(pts, K, (480, 640), depth=torch.from_numpy(depth)[None])
    assert kp[0, 2] == 0 and kp[1, 2] == 1 and kp[2, 2] == 1 and kp[3, 2] == 1
    tight = project_keypoints(pts, K, (480, 640), depth=depth, margin=0.05)
    assert tight[1, 2] == 0 and tight[2, 2] == 1


@pytest.mark.parametrize("kind", ["smplx", "smpl"])
def test_joints_and_vertices_equal_the_full_pose(kind):
    """BodyModel.joints_and_vertices (skinning only the asked vertices) == forward's joints / vertices."""
    from trumans_vision.keypoints import coco18_from_parts, coco18_vertex_ids

    g = torch.Generator().manual_seed(0)
    bm = BodyModel(kind, flat_hand_mean=False) if kind == "smplx" else BodyModel(kind)
    widths = {"global_orient": 3, "body_pose": 63 if kind == "smplx" else 69, "betas": 10, "transl": 3}
    if kind == "smplx":
        widths.update(left_hand_pose=45, right_hand_pose=45, jaw_pose=3, expression=10)
    params = {k: torch.randn(2, n, generator=g) * (0.3 if k != "transl" else 1.0) for k, n in widths.items()}
    # mannequins have no pose correctives; give this instance some so that path is compared too
    bm.smplx.posedirs.copy_(torch.randn(bm.smplx.posedirs.shape, generator=g) * 1e-3)
    ids = coco18_vertex_ids(kind) + [0, 100, bm.num_vertices - 1]
    with torch.no_grad():
        full = bm(params)
        j, v = bm.joints_and_vertices(params, ids)
    torch.testing.assert_close(j, full.joints, atol=1e-5, rtol=0)
    torch.testing.assert_close(v, full.vertices[:, ids], atol=1e-5, rtol=0)
    pts = coco18_from_parts(j, v[:, :5])
    torch.testing.assert_close(pts, coco18_points(full.vertices, full.joints, kind), atol=1e-5, rtol=0)
