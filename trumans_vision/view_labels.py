"""What a rendered view says about the person, one frame at a time: the body's parameters in the view's
camera, COCO-18 keypoints with visibility, the person's box from the segmentation and from the
vertices, and the visible fraction. One implementation for the three places that need it: the
regeneration job (``renderers/labels.py``, while it renders), ``trumans-vision migrate`` (from an older
render's arrays and frame files) and TrumansFrames on a render made before the rows existed.

All of it is a per-frame constant: the job stores it as the ``ann.<view>.*`` rows of the segment's
``arrays/`` (:data:`trumans_vision.rendered_format.ROWS`) and a sample reads them.

Definitions (pixels: continuous, centres at integer + 0.5; camera: OpenCV axes):

* camera-frame parameters: :func:`camera_params`, ``global_orient -> R global_orient`` and
  ``transl -> R (J0 + transl) + t - J0`` (J0 = the rest pelvis stored with the segment);
* posed body: the SMPL-X model posed once (batch of one, the body model's dtype and device) with the
  camera-frame parameters (:func:`pose_in_camera`);
* keypoints2d (18, 3): :func:`trumans_vision.keypoints.project_keypoints` of the COCO-18 points of that
  body; confidence 0 behind the camera, outside the image, or hidden in the rendered depth map when the
  depth modality was rendered (a surface more than ``OCCLUSION_MARGIN`` nearer);
* box_seg (4,): xyxy of the human pixels (``class == "human"``) of the rendered segmentation,
  ``[x0, y0, x1 + 1, y1 + 1]``; NaN when no pixel (or no segmentation rendered);
* box_vertices (4,): xyxy of the posed vertices in front of the camera (z > 1 mm), projected, clipped to
  the image; NaN when none is in front;
* visible_fraction (): human pixels of the segmentation / pixels the body covers when rasterized alone
  in the view (the caller rasterizes: the core cannot; not when the vertex box is empty); NaN when no
  segmentation was rendered or the body covers no pixel.

Example::

    cam = camera_params(world_body, T_wc, pelvis_rest)
    verts, joints = pose_in_camera(body_model, cam)
    rows = frame_labels(cam, verts, joints, K, (484, 648), depth=depth, seg=seg, human_ids=[3])
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch

from .rendered_format import SMPLX_BLOCKS

__all__ = ["camera_params", "pose_in_camera", "seg_box", "vertex_box", "frame_labels", "empty_labels",
           "human_ids", "LABEL_FIELDS"]

LABEL_FIELDS = ("global_orient", "transl", "keypoints2d", "box_seg", "box_vertices", "visible_fraction")
_NAN4 = np.full(4, np.nan, np.float32)


def human_ids(instances: Mapping) -> list[int]:
    """Instance ids of class ``human`` in an instance table (id (str) -> {"name", "class"})."""
    return sorted(int(k) for k, v in instances.items() if v.get("class") == "human")


def camera_params(body: Mapping[str, np.ndarray], world_to_cam, pelvis_rest) -> dict[str, np.ndarray]:
    """World-frame SMPL-X blocks (n,) -> the same blocks (float32) in the camera ``world_to_cam`` (4, 4) by
    :func:`trumans_vision.geometry.move_body_to_camera` in float64 about ``pelvis_rest`` (3,) m."""
    from .geometry import move_body_to_camera

    params = {k: np.asarray(body[k], np.float32) for k in SMPLX_BLOCKS if k in body}
    f64 = lambda x: torch.from_numpy(np.asarray(x, np.float64))  # noqa: E731
    go, tr = move_body_to_camera(f64(params["global_orient"]), f64(params["transl"]), f64(world_to_cam),
                                 f64(pelvis_rest))
    params["global_orient"], params["transl"] = go.numpy().astype(np.float32), tr.numpy().astype(np.float32)
    return params


def pose_in_camera(body_model, params: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3), joints (J, 3)) float64 m of ``params`` posed as one batch of one."""
    dev = body_model.device
    with torch.no_grad():
        out = body_model({k: torch.from_numpy(np.asarray(v, np.float32))[None].to(dev) for k, v in params.items()
                          if k != "gender"})
    return out.vertices[0].cpu().numpy().astype(np.float64), out.joints[0].cpu().numpy().astype(np.float64)


def seg_box(seg: np.ndarray, ids: Sequence[int]) -> np.ndarray | None:
    """(4,) float32 xyxy of the pixels of ``seg`` (H, W) holding one of ``ids``; None when there is none."""
    ids = list(ids)
    if not ids:
        return None
    mask = seg == ids[0] if len(ids) == 1 else np.isin(seg, ids)
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    if not len(cols):
        return None
    return np.array([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1], np.float32)


def vertex_box(verts: np.ndarray, K, hw) -> np.ndarray | None:
    """xyxy box of camera-frame vertices (V, 3) in front of the camera projected with K, clipped to the
    image (H, W); None when no vertex is in front."""
    v = verts[verts[:, 2] > 1e-3]
    if not len(v):
        return None
    uv = v @ np.asarray(K, np.float64).T
    uv = uv[:, :2] / uv[:, 2:3]
    h, w = int(hw[0]), int(hw[1])
    x0, y0 = np.clip(uv.min(0), 0, [w, h])
    x1, y1 = np.clip(uv.max(0), 0, [w, h])
    return np.array([x0, y0, x1, y1], np.float32)


def frame_labels(params: Mapping[str, np.ndarray], verts: np.ndarray, joints: np.ndarray | None, K, hw, *,
                 depth: np.ndarray | None = None, seg: np.ndarray | None = None, human: Sequence[int] = (),
                 points: np.ndarray | None = None, body_pixels=None) -> dict[str, np.ndarray]:
    """The labels of one (frame, view) (see the module docstring): ``params`` camera-frame blocks,
    ``verts`` / ``joints`` the posed body (camera frame; ``points`` (18, 3) the COCO-18 points instead of
    ``joints``), ``depth`` (H, W) m and ``seg`` (H, W) instance ids when rendered, ``human`` the person's
    instance ids, ``body_pixels`` the body's pixel count alone (an int, or a callable asked only when the
    vertex box is not empty). Returns :data:`LABEL_FIELDS` -> float32 arrays."""
    from .keypoints import coco18_points, project_keypoints

    pts = points if points is not None else coco18_points(verts[None], joints[None], "smplx")[0]
    kp = project_keypoints(pts, K, hw, depth=depth)
    bs = None if seg is None else seg_box(seg, human)
    bv = vertex_box(verts, K, hw)
    vis = np.float32(np.nan)
    if seg is not None and body_pixels is not None:
        n = int(np.isin(seg, list(human)).sum()) if human else 0
        in_view = bv is not None and bv[2] > bv[0] and bv[3] > bv[1]  # else no pixel to rasterize
        px = (body_pixels() if callable(body_pixels) else int(body_pixels)) if in_view else 0
        vis = np.float32(min(n / float(px), 1.0)) if px else np.float32(np.nan)
    return {"global_orient": np.asarray(params["global_orient"], np.float32),
            "transl": np.asarray(params["transl"], np.float32), "keypoints2d": kp.astype(np.float32),
            "box_seg": _NAN4 if bs is None else bs, "box_vertices": _NAN4 if bv is None else bv,
            "visible_fraction": vis}


def empty_labels(T: int) -> dict[str, np.ndarray]:
    """:data:`LABEL_FIELDS` -> (T, ...) float32 arrays to fill (NaN boxes and fractions, zero keypoints)."""
    return {"global_orient": np.zeros((T, 3), np.float32), "transl": np.zeros((T, 3), np.float32),
            "keypoints2d": np.zeros((T, 18, 3), np.float32), "box_seg": np.full((T, 4), np.nan, np.float32),
            "box_vertices": np.full((T, 4), np.nan, np.float32),
            "visible_fraction": np.full((T,), np.nan, np.float32)}
