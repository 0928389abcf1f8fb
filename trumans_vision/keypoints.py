"""2D keypoints from posed bodies: OpenPose COCO-18 (the order of 3DPW's ``poses2d``), with visibility.

COCO-18: 0 nose, 1 neck, 2 right shoulder, 3 right elbow, 4 right wrist, 5 left shoulder, 6 left elbow,
7 left wrist, 8 right hip, 9 right knee, 10 right ankle, 11 left hip, 12 left knee, 13 left ankle,
14 right eye, 15 left eye, 16 right ear, 17 left ear.

The 3D points are the body model's kinematic joints for neck, limbs and hips and, for nose, eyes and
ears, the surface vertices ``smplx`` itself uses for those landmarks (``smplx.vertex_ids``): the
mapping of SMPLify-X's ``smpl_to_openpose`` ("coco19") without its mid-hip. Model joints are not
OpenPose detections (OpenPose hips sit a few cm off the SMPL hip joints), so compare with detected
3DPW keypoints with that in mind.

Example::

    pts = coco18_points(out.vertices, out.joints, "smplx")           # (B, 18, 3) camera frame
    kp = project_keypoints(pts[0], K, (H, W), depth=depth_map)        # (18, 3): u, v, confidence
"""

from __future__ import annotations

import numpy as np
import torch

from ._checks import check_choice, check_shape

__all__ = ["COCO18_JOINTS", "COCO18_VERTICES", "coco18_vertex_ids", "coco18_points", "coco18_from_parts",
           "project_keypoints", "OCCLUSION_MARGIN"]

# COCO-18 slot -> kinematic joint id (SMPL and SMPL-X share ids 0-21), -1 = a surface vertex below
COCO18_JOINTS = (-1, 12, 17, 19, 21, 16, 18, 20, 2, 5, 8, 1, 4, 7, -1, -1, -1, -1)
# nose, right eye, left eye, right ear, left ear: smplx.vertex_ids["smplx"] / ["smplh"] (SMPL topology)
COCO18_VERTICES = {"smplx": {0: 9120, 14: 9929, 15: 9448, 16: 616, 17: 6},
                   "smpl": {0: 332, 14: 6260, 15: 2800, 16: 4071, 17: 583}}
# joints lie inside the body, up to about this far (m) under the skin seen from any side (the hip
# joints from behind or from the side); a depth-map surface nearer than that hides the joint
OCCLUSION_MARGIN = 0.15


def coco18_vertex_ids(model_type: str) -> list[int]:
    """The surface vertices of the COCO-18 slots that are not joints, in slot order (nose, eyes, ears)."""
    check_choice("model_type", model_type, tuple(COCO18_VERTICES))
    return [COCO18_VERTICES[model_type][slot] for slot, j in enumerate(COCO18_JOINTS) if j < 0]


def coco18_from_parts(joints, face_vertices):
    """COCO-18 (B, 18, 3) from kinematic ``joints`` (B, J, 3) and the (B, 5, 3) vertices of
    :func:`coco18_vertex_ids` (e.g. from ``BodyModel.joints_and_vertices``). Same kind as the input."""
    check_shape("joints", joints, ("B", None, 3))
    check_shape("face_vertices", face_vertices, (joints.shape[0], 5, 3))
    lib = torch if isinstance(joints, torch.Tensor) else np
    cols, k = [], 0
    for j in COCO18_JOINTS:
        if j >= 0:
            cols.append(joints[:, j])
        else:
            cols.append(face_vertices[:, k])
            k += 1
    return lib.stack(cols, 1)


def coco18_points(vertices, joints, model_type: str):
    """COCO-18 3D points (B, 18, 3) from posed ``vertices`` (B, V, 3) and kinematic ``joints`` (B, J, 3).

    Same kind (tensor / array) and frame as the input; metres.
    """
    check_choice("model_type", model_type, tuple(COCO18_VERTICES))
    check_shape("vertices", vertices, ("B", None, 3))
    check_shape("joints", joints, (vertices.shape[0], None, 3))
    lib = torch if isinstance(vertices, torch.Tensor) else np
    cols = []
    for slot, j in enumerate(COCO18_JOINTS):
        cols.append(joints[:, j] if j >= 0 else vertices[:, COCO18_VERTICES[model_type][slot]])
    return lib.stack(cols, 1)


def project_keypoints(points_cam, K, image_hw, *, depth=None, margin: float = OCCLUSION_MARGIN,
                      near: float = 1e-3) -> np.ndarray:
    """(18, 3) float32 (u, v, confidence) pixels of camera-frame points (18, 3) metres, OpenCV axes.

    ``u = fx x / z + cx`` (pixel centres at integer + 0.5). Confidence is 1, or 0 (and u = v = 0) for a
    point behind the camera (``z <= near``), outside the image (u not in [0, W) or v not in [0, H)), or,
    when ``depth`` (H, W) metres (0 = no surface) is given, hidden: the depth map holds a surface at
    the point's pixel more than ``margin`` metres nearer than the point.
    """
    p = np.asarray(points_cam.detach().cpu() if isinstance(points_cam, torch.Tensor) else points_cam, np.float64)
    check_shape("points_cam", p, (None, 3))
    K = np.asarray(K.detach().cpu() if isinstance(K, torch.Tensor) else K, np.float64)
    check_shape("K", K, (3, 3))
    h, w = int(image_hw[0]), int(image_hw[1])
    z = p[:, 2]
    front = z > near
    uvw = p @ K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = uvw[:, :2] / np.where(front, uvw[:, 2], 1.0)[:, None]
    ok = front & np.isfinite(uv).all(1) & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    if depth is not None:
        d = np.asarray(depth.detach().cpu() if isinstance(depth, torch.Tensor) else depth, np.float64)
        d = d.reshape(d.shape[-2:]) if d.ndim == 3 else d
        check_shape("depth", d, (h, w))
        idx = np.flatnonzero(ok)
        px = np.floor(uv[idx]).astype(np.int64)
        surf = d[px[:, 1], px[:, 0]]
        hidden = (surf > 0) & (surf < z[idx] - margin)
        ok[idx[hidden]] = False
    out = np.zeros((len(p), 3), np.float32)
    out[ok, :2] = uv[ok]
    out[ok, 2] = 1.0
    return out
