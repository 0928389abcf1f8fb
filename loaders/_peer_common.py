"""Helpers shared by the 3DPW, RICH and DAMON loaders (private).

Pixel convention: the peer datasets' intrinsics and OpenPose keypoints use OpenCV's convention (the
centre of pixel (0, 0) is at (0, 0)); the project puts pixel centres at integer + 0.5. The loaders add
:data:`PIXEL_OFFSET` to ``cx``, ``cy`` and to keypoint coordinates so a projected point and the pixel it
was annotated on agree in the project's continuous pixel coordinates.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from trumans_vision._checks import DataError

PIXEL_OFFSET = 0.5
GENDER_NAMES = {"m": "male", "f": "female", "male": "male", "female": "female", "neutral": "neutral",
                "n": "neutral"}


# ---------------------------------------------------------------------------------------------------
# files and values
# ---------------------------------------------------------------------------------------------------
def require(data: Mapping, key: str, where: str):
    """``data[key]`` or a DataError naming the file and the key."""
    if not isinstance(data, Mapping):
        raise DataError(f"{where}: expected a dict, got {type(data).__name__}")
    if key not in data:
        raise DataError(f"{where}: missing key {key!r}")
    return data[key]


def array(value, where: str, key: str, shape: tuple, dtype=np.float64) -> np.ndarray:
    """``value`` as an array of ``shape`` (None = any size, -1 flattens first); errors name file and key."""
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError):
        raise DataError(f"{where}: key {key!r}: expected numbers, got {type(value).__name__}") from None
    if len(shape) == 1 and shape[0] is not None:  # accept (1, n) and (n,) alike
        if arr.size == shape[0]:
            arr = arr.reshape(shape)
    ok = arr.ndim == len(shape) and all(s is None or s == g for s, g in zip(shape, arr.shape))
    if not ok:
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise DataError(f"{where}: key {key!r}: expected shape {want}, got {tuple(arr.shape)}")
    if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
        raise DataError(f"{where}: key {key!r}: holds NaN or inf")
    return arr


def confine(root: Path, rel: str, where: str) -> Path:
    """``root / rel`` if it stays inside ``root`` (lexically: no ``..`` escape, no absolute path)."""
    if not isinstance(rel, str):
        raise DataError(f"{where}: expected a relative path string, got {type(rel).__name__}")
    root_n = os.path.normpath(os.path.abspath(root))
    joined = os.path.normpath(os.path.join(root_n, rel))
    if os.path.isabs(rel) or os.path.commonpath([root_n, joined]) != root_n:
        raise DataError(f"{where}: path {rel!r} leaves the dataset root {root_n}; refused")
    return Path(joined)


def dataset_K(K_file, scale: float = 1.0) -> np.ndarray:
    """Dataset intrinsics (OpenCV pixel convention, for the original resolution) -> project K.

    ``scale`` is image_size_on_disk / calibrated_size (e.g. 0.25 for 4x downsampled images).
    """
    K = np.array(K_file, dtype=np.float64).reshape(3, 3)
    K[0, 2] += PIXEL_OFFSET
    K[1, 2] += PIXEL_OFFSET
    K[:2] *= scale
    return K


# ---------------------------------------------------------------------------------------------------
# boxes
# ---------------------------------------------------------------------------------------------------
def raw_box(uv, *, pad: float = 0.0) -> np.ndarray:
    """(4,) float64 xyxy around the finite pixel points (N, 2), grown by ``pad`` x its size on each side,
    not clipped; NaN when there are no points (see :func:`clip_box`)."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    uv = uv[np.all(np.isfinite(uv), axis=1)]
    if len(uv) == 0:
        return np.full(4, np.nan)
    lo, hi = uv.min(0), uv.max(0)
    size = hi - lo
    return np.concatenate([lo - pad * size, hi + pad * size])


def clip_box(box, image_hw) -> np.ndarray:
    """A :func:`raw_box` clipped to the image (float32 xyxy); the full image when it is NaN or entirely
    outside the image."""
    h, w = image_hw
    b = np.asarray(box, np.float64)
    if not np.all(np.isfinite(b)):
        return np.array([0.0, 0.0, w, h], dtype=np.float32)
    out = np.array([max(b[0], 0.0), max(b[1], 0.0), min(b[2], w), min(b[3], h)])
    if out[2] <= out[0] or out[3] <= out[1]:  # entirely outside the image
        return np.array([0.0, 0.0, w, h], dtype=np.float32)
    return out.astype(np.float32)


def bbox_from_points(uv, image_hw, *, pad: float = 0.0) -> np.ndarray:
    """xyxy box around pixel points (N, 2), grown by ``pad`` x its size on each side, clipped to the image.

    Falls back to the full image when there are no points.
    """
    return clip_box(raw_box(uv, pad=pad), image_hw)


# ---------------------------------------------------------------------------------------------------
# body models (created lazily, once per process / DataLoader worker)
# ---------------------------------------------------------------------------------------------------
def body_model(kind: str, gender: str = "neutral", model_path: str | None = None):
    """The process's shared, read-only CPU body model (:func:`trumans_vision.body.shared_body_model`)."""
    from trumans_vision.body import shared_body_model

    return shared_body_model(kind, gender, model_path)


def pose_bodies(kind: str, gender: str, bodies, model_path: str | None = None, chunk: int = 256) -> np.ndarray:
    """Posed vertices (N, V, 3) float64 of N body dicts (smplx argument names), in batches of ``chunk``."""
    bm = body_model(kind, gender, model_path)
    keys = [k for k in (bodies[0] if len(bodies) else {}) if k not in ("body_model", "gender")]
    out = []
    for a in range(0, len(bodies), chunk):
        part = bodies[a:a + chunk]
        batch = {k: torch.as_tensor(np.stack([np.asarray(b[k], np.float64).reshape(-1) for b in part]),
                                    dtype=torch.float32) for k in keys}
        with torch.no_grad():
            out.append(bm(batch).vertices.double().numpy())
    return np.concatenate(out) if out else np.zeros((0, 0, 3))


def model_files(kinds, genders, model_path: str | None = None) -> list[Path]:
    """The body-model files a loader poses with (their size + mtime key its annotation index)."""
    from trumans_vision.body import resolve_model_file

    return sorted({resolve_model_file(k, g, model_path)[0] for k in kinds for g in genders})


def body_to_camera(body: dict, T, pelvis_rest) -> dict:
    """Move a body dict into a camera frame ``X_cam = T[:3, :3] X + T[:3, 3]`` (about the rest pelvis)."""
    from trumans_vision.geometry import move_body_to_camera

    go, tr = move_body_to_camera(torch.as_tensor(body["global_orient"], dtype=torch.float64).reshape(3),
                                 torch.as_tensor(body["transl"], dtype=torch.float64).reshape(3),
                                 torch.as_tensor(np.asarray(T), dtype=torch.float64),
                                 torch.as_tensor(np.asarray(pelvis_rest), dtype=torch.float64))
    out = dict(body)
    out["global_orient"] = go.numpy()
    out["transl"] = tr.numpy()
    return out


def convert_body(body: dict, source: str, target: str, gender: str, model_path: str | None = None) -> dict:
    """APPROXIMATE SMPL <-> SMPL-X parameters: :func:`trumans_vision.body.convert_body` (numpy out)."""
    from trumans_vision.body import convert_body as _convert

    return _convert(body, source, target, gender=gender, model_path=model_path)


def contact_on(labels, source: str, target: str, model_path: str | None = None) -> np.ndarray:
    """Per-vertex 0/1 labels on ``source`` -> float32 0/1 on ``target`` (binarised at 0.5)."""
    labels = (np.asarray(labels, dtype=np.float64).reshape(-1) >= 0.5).astype(np.float32)
    if source == target:
        return labels
    from trumans_vision.contact.transfer import VertexTransfer

    return VertexTransfer.between(source, target, model_path).labels(labels)


def project_np(points_cam, K) -> np.ndarray:
    """Camera-frame points (N, 3) -> continuous pixels (N, 2) (points behind the camera -> NaN)."""
    p = np.asarray(points_cam, dtype=np.float64)
    z = p[:, 2:3]
    uvw = p @ np.asarray(K, dtype=np.float64).T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = uvw[:, :2] / uvw[:, 2:3]
    uv[(z[:, 0] <= 1e-6)] = np.nan
    return uv
