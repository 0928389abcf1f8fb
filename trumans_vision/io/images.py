"""EXR (through OpenImageIO), 16-bit PNG and 8-bit RGB / mask images (through OpenCV).

Every read is verified (:mod:`trumans_vision.io.decode`): a truncated or corrupt file is a
:class:`~trumans_vision._checks.DataError` naming the file and the decoder's reason.

Depth maps are EXR float32 (or float16) with lossless compression; segmentation ids are 16-bit PNG.
Writes go through :func:`~trumans_vision.io.atomic.atomic_write`.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from .._checks import UsageError
from .atomic import atomic_write
from .decode import decode_mask, decode_png16, decode_rgb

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
    """Read an EXR into (H, W, C) float32 (float16 files are widened exactly); a truncated or corrupt
    file is a DataError naming it with OpenImageIO's reason."""
    from .decode import read_exr_file

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: EXR file not found")
    return read_exr_file(str(path), str(path))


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


def _read_bytes(path, what: str) -> bytes:
    """The file's bytes (one read); FileNotFoundError naming it when absent."""
    try:
        with open(path, "rb") as f:
            return f.read()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise IsADirectoryError(f"{path}: is a folder, expected a {what}") from None


def read_png16(path: str | Path) -> np.ndarray:
    """Read a 16-bit (or 8-bit) single-channel PNG into (H, W) uint16 (verified: see :mod:`.decode`)."""
    return decode_png16(_read_bytes(path, "PNG file"), str(path))


def read_rgb(path: str | Path) -> torch.Tensor:
    """Read an image file (JPG/PNG/BMP) as (3, H, W) uint8 RGB (verified: a truncated or corrupt file is a
    DataError naming it and the reason, see :mod:`.decode`)."""
    return decode_rgb(_read_bytes(path, "image"), str(path))


def read_mask(path: str | Path) -> np.ndarray:
    """Read a mask image as (H, W) uint8 (grayscale; verified)."""
    return decode_mask(_read_bytes(path, "mask image"), str(path))
