"""EXR (through OpenImageIO), 16-bit PNG and 8-bit RGB / mask images (through OpenCV).

Depth maps are EXR float32 (or float16) with lossless compression; segmentation ids are 16-bit PNG.
Writes go through :func:`~trumans_vision.io.atomic.atomic_write`.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from .._checks import DataError, UsageError
from .atomic import atomic_write

__all__ = ["read_exr", "write_exr", "read_png16", "write_png16", "read_rgb", "read_mask"]

_EXR_COMPRESSION = "zip"  # lossless for half and float


def write_exr(path: str | Path, array: np.ndarray, *, half: bool = False,
              channel_names: list[str] | None = None) -> Path:
    """Write ``array`` (H, W) or (H, W, C) with C in 1..4 as an EXR, losslessly compressed.

    ``half=True`` stores float16. Values are written bit-exactly (float32 stays float32).
    """
    import OpenImageIO as oiio

    array = np.asarray(array)
    if array.ndim == 2:
        array = array[:, :, None]
    if array.ndim != 3 or not 1 <= array.shape[2] <= 4:
        raise UsageError(f"array: expected shape (H, W) or (H, W, C) with C in 1..4, got {array.shape}")
    dtype = np.float16 if half else np.float32
    array = np.ascontiguousarray(array.astype(dtype, copy=False))
    h, w, c = array.shape
    spec = oiio.ImageSpec(w, h, c, oiio.HALF if half else oiio.FLOAT)
    names = channel_names or (["Y"] if c == 1 else ["R", "G", "B", "A"][:c])
    spec.channelnames = tuple(names)
    spec.attribute("compression", _EXR_COMPRESSION)
    spec.attribute("DateTime", "1980:01:01 00:00:00")  # fixed stamp: the same pixels give the same bytes
    path = Path(path)
    with atomic_write(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise OSError(f"{path}: cannot write EXR ({oiio.geterror()})")
        ok = out.write_image(array)
        out.close()
        if not ok:
            raise OSError(f"{path}: cannot write EXR ({oiio.geterror()})")
    return path


def read_exr(path: str | Path) -> np.ndarray:
    """Read an EXR into (H, W, C) float32 (float16 files are widened exactly)."""
    import OpenImageIO as oiio

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: EXR file not found")
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise DataError(f"{path}: not a readable EXR ({oiio.geterror()})")
    try:
        data = inp.read_image(oiio.FLOAT)
    finally:
        inp.close()
    if data is None:
        raise DataError(f"{path}: truncated or corrupt EXR ({oiio.geterror()})")
    data = np.asarray(data, dtype=np.float32)
    if data.ndim == 2:
        data = data[:, :, None]
    return data


def write_png16(path: str | Path, array: np.ndarray) -> Path:
    """Write a (H, W) integer array with values in [0, 65535] as a 16-bit single-channel PNG."""
    array = np.asarray(array)
    if array.ndim != 2:
        raise UsageError(f"array: expected shape (H, W), got {array.shape}")
    if array.size and (array.min() < 0 or array.max() > 65535):
        raise UsageError(f"array: values must lie in [0, 65535], got [{array.min()}, {array.max()}]")
    path = Path(path)
    with atomic_write(path) as tmp:
        if not cv2.imwrite(str(tmp), array.astype(np.uint16)):
            raise OSError(f"{path}: cannot write PNG")
    return path


def _imread(path, flags: int, what: str) -> np.ndarray:
    """cv2.imread that names the file: FileNotFoundError when absent, DataError when undecodable.

    The existence check runs only after a failed read, so the hot path of a loader costs no extra stat.
    """
    img = cv2.imread(str(path), flags)
    if img is None:
        if not Path(path).is_file():
            raise FileNotFoundError(f"{path}: {what} not found")
        raise DataError(f"{path}: not a readable {what}")
    return img


def read_png16(path: str | Path) -> np.ndarray:
    """Read a 16-bit (or 8-bit) single-channel PNG into (H, W) uint16."""
    img = _imread(path, cv2.IMREAD_UNCHANGED, "PNG file")
    if img.ndim != 2:
        raise DataError(f"{path}: expected a single-channel PNG, got {img.shape[2]} channels")
    return img.astype(np.uint16, copy=False)


def read_rgb(path: str | Path) -> torch.Tensor:
    """Read an image file (JPG/PNG/BMP) as (3, H, W) uint8 RGB (converted from OpenCV's BGR once, here): a
    CHW view of the (H, W, 3) RGB array, not a second copy (``.permute(1, 2, 0).numpy()`` gives the HWC
    array back for OpenCV; call ``.contiguous()`` where CHW memory is needed). The conversion is not done
    in place on purpose: freeing the decoder's buffer at once keeps the allocator reusing its pages (in
    place, every sample page-faulted its image anew: 2x the decode time at 1080 x 1920)."""
    img = _imread(path, cv2.IMREAD_COLOR, "image")
    return torch.from_numpy(cv2.cvtColor(img, cv2.COLOR_BGR2RGB)).permute(2, 0, 1)


def read_mask(path: str | Path) -> np.ndarray:
    """Read a mask image as (H, W) uint8 (grayscale)."""
    return _imread(path, cv2.IMREAD_GRAYSCALE, "mask image")
