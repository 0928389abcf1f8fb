"""Decode image files held in memory (tar shard members) exactly as the path readers decode files.

``decode_rgb`` / ``decode_png16`` use the same OpenCV calls as :func:`~trumans_vision.io.read_rgb` /
:func:`~trumans_vision.io.read_png16`; ``decode_exr`` hands the bytes to OpenImageIO through an
in-memory file (``memfd`` on Linux, a temporary file elsewhere), so the pixels are the same as
:func:`~trumans_vision.io.read_exr` of the original file, bit for bit.
"""

from __future__ import annotations

import os
import tempfile

import cv2
import numpy as np
import torch

from .._checks import DataError

__all__ = ["decode_rgb", "decode_png16", "decode_exr"]


def _imdecode(data: bytes, flags: int, what: str, name: str) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(data, np.uint8), flags) if len(data) else None
    if img is None:
        raise DataError(f"{name}: not a readable {what}")
    return img


def decode_rgb(data: bytes, name: str = "<bytes>") -> torch.Tensor:
    """JPEG/PNG bytes -> (3, H, W) uint8 RGB, a view of the decoded (H, W, 3) array (as ``read_rgb``)."""
    img = _imdecode(data, cv2.IMREAD_COLOR, "image", name)
    return torch.from_numpy(cv2.cvtColor(img, cv2.COLOR_BGR2RGB)).permute(2, 0, 1)


def decode_png16(data: bytes, name: str = "<bytes>") -> np.ndarray:
    """Single-channel PNG bytes -> (H, W) uint16."""
    img = _imdecode(data, cv2.IMREAD_UNCHANGED, "PNG file", name)
    if img.ndim != 2:
        raise DataError(f"{name}: expected a single-channel PNG, got {img.shape[2]} channels")
    return img.astype(np.uint16, copy=False)


def decode_exr(data: bytes, name: str = "<bytes>") -> np.ndarray:
    """EXR bytes -> (H, W, C) float32, through OpenImageIO (as :func:`trumans_vision.io.read_exr`)."""
    from .images import read_exr

    if hasattr(os, "memfd_create"):
        fd = os.memfd_create("exr", 0)
        try:
            os.write(fd, data)
            try:
                return read_exr(f"/proc/self/fd/{fd}")
            except DataError:
                raise DataError(f"{name}: truncated or corrupt EXR") from None
        finally:
            os.close(fd)
    with tempfile.NamedTemporaryFile(suffix=".exr") as f:  # pragma: no cover (non-Linux)
        f.write(data)
        f.flush()
        try:
            return read_exr(f.name)
        except DataError:
            raise DataError(f"{name}: truncated or corrupt EXR") from None
