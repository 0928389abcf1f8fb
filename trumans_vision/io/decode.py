"""Decode image files held in memory, verified: every image the toolkit reads goes through here.

``decode_rgb`` / ``decode_png16`` / ``decode_mask`` decode JPEG/PNG/BMP bytes with OpenCV,
``decode_exr`` EXR bytes with OpenImageIO (through an in-memory file, ``memfd`` on Linux); the path
readers of :mod:`trumans_vision.io.images` read a file's bytes and call these, so a file and the same
bytes in a tar shard decode to the same pixels, bit for bit.

Verification, before and during the decode (a :class:`~trumans_vision._checks.DataError` naming the
file and the reason; never a silently grey or partial image):

- the structure of the bytes (:func:`trumans_vision.io.integrity.image_problem`: JPEG end-of-image
  marker, PNG ``IEND`` chunk, EXR chunk table), microseconds;
- what the C decoders say: libjpeg and libpng print their warnings and errors to the process's C
  stderr (fd 2), where Python cannot catch them. While OpenCV decodes, fd 2 is pointed at a
  per-process in-memory file (a few system calls, ~20 us); libjpeg's data-damage warnings
  ("Corrupt JPEG data: ...", "Premature end of JPEG file") become the error's reason, and whatever
  else was written there (libpng's benign profile warnings, another thread's output) is passed on to
  the real stderr unchanged. When another thread is decoding at the same moment, this decode runs
  without the capture (the structural checks still apply).
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
import threading

import cv2
import numpy as np
import torch

from .._checks import DataError
from .integrity import image_kind, image_problem

__all__ = ["decode_rgb", "decode_png16", "decode_mask", "decode_exr", "read_exr_file"]

# libjpeg warnings that mean damaged data (jerror.h: JWRN_HIT_MARKER, JWRN_JPEG_EOF, JWRN_EXTRANEOUS_DATA, ...)
_DAMAGE = re.compile(r"Corrupt JPEG data|Premature end of JPEG file|Invalid SOS parameters|"
                     r"Inconsistent progression sequence|libpng error")
_capture_lock = threading.Lock()
_capture_file: dict[int, int] = {}  # pid -> fd of this process's capture file (never shared across a fork)


def _capture_fd() -> int:
    pid = os.getpid()
    if pid not in _capture_file:
        if hasattr(os, "memfd_create"):
            _capture_file[pid] = os.memfd_create("trumans_vision_decoder_stderr", 0)
        else:  # pragma: no cover (non-Linux)
            f = tempfile.TemporaryFile()
            _capture_file[pid] = os.dup(f.fileno())
            f.close()
    return _capture_file[pid]


def _with_decoder_stderr(fn, *args):
    """``(fn(*args), text the call wrote to fd 2)``; text is "" when another thread holds the capture."""
    if not _capture_lock.acquire(blocking=False):
        return fn(*args), ""
    try:
        fd = _capture_fd()
        try:
            sys.stderr.flush()
        except (AttributeError, ValueError, OSError):  # no or a closed Python stderr
            pass
        try:
            saved = os.dup(2)
        except OSError:  # no fd 2 in this process: nothing to capture
            return fn(*args), ""
        os.dup2(fd, 2)
        try:
            out = fn(*args)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        n = os.lseek(fd, 0, os.SEEK_CUR)
        if not n:
            return out, ""
        text = os.pread(fd, n, 0).decode("utf-8", "replace")
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        return out, text
    finally:
        _capture_lock.release()


def _first_bytes(data: bytes) -> str:
    return " ".join(f"{b:02x}" for b in bytes(data[:4]))


def _imdecode(data: bytes, flags: int, what: str, name: str) -> np.ndarray:
    """cv2.imdecode of verified bytes; DataError naming ``name`` and the reason otherwise."""
    reason = image_problem(data)
    if reason:
        raise DataError(f"{name}: {reason}")
    img, said = _with_decoder_stderr(cv2.imdecode, np.frombuffer(data, np.uint8), flags)
    damage = [ln.strip() for ln in said.splitlines() if _DAMAGE.search(ln)]
    rest = "".join(ln + "\n" for ln in said.splitlines() if ln.strip() and not _DAMAGE.search(ln))
    if rest:
        os.write(2, rest.encode())
    if img is None:
        why = damage[0] if damage else (
            f"{image_kind(data).upper()} data OpenCV could not decode" if image_kind(data) in ("jpeg", "png")
            else f"not a JPEG, PNG or BMP file: first bytes {_first_bytes(data)}")
        raise DataError(f"{name}: not a readable {what} ({why})")
    if damage:
        raise DataError(f"{name}: corrupt {(image_kind(data) or 'image').upper()} ({damage[0]})")
    return img


def decode_rgb(data: bytes, name: str = "<bytes>") -> torch.Tensor:
    """JPEG/PNG/BMP bytes -> (3, H, W) uint8 RGB (converted from OpenCV's BGR once, here): a CHW view of the
    (H, W, 3) RGB array, not a second copy (``.permute(1, 2, 0).numpy()`` gives the HWC array back for
    OpenCV, e.g. the per-sample crop; call ``.contiguous()`` where CHW memory is needed). The conversion
    is not done in place on purpose: freeing the decoder's buffer at once keeps the allocator reusing its
    pages (in place, every 1080 x 1920 sample page-faulted its image anew: 2x the decode time)."""
    img = _imdecode(data, cv2.IMREAD_COLOR, "image", name)
    return torch.from_numpy(cv2.cvtColor(img, cv2.COLOR_BGR2RGB)).permute(2, 0, 1)


def decode_png16(data: bytes, name: str = "<bytes>") -> np.ndarray:
    """Single-channel (16- or 8-bit) PNG bytes -> (H, W) uint16."""
    img = _imdecode(data, cv2.IMREAD_UNCHANGED, "PNG file", name)
    if img.ndim != 2:
        raise DataError(f"{name}: expected a single-channel PNG, got {img.shape[2]} channels")
    return img.astype(np.uint16, copy=False)


def decode_mask(data: bytes, name: str = "<bytes>") -> np.ndarray:
    """Mask image bytes -> (H, W) uint8 (grayscale)."""
    return _imdecode(data, cv2.IMREAD_GRAYSCALE, "mask image", name)


def read_exr_file(path: str, name: str) -> np.ndarray:
    """OpenImageIO read of the EXR at ``path`` into (H, W, C) float32; errors name ``name`` and give
    OpenImageIO's reason (or what OpenEXR printed to the C stderr while failing)."""
    import OpenImageIO as oiio

    inp, said = _with_decoder_stderr(oiio.ImageInput.open, path)
    if inp is None:
        why = _exr_said(oiio.geterror()) or _exr_said(said) or "OpenImageIO cannot open it"
        raise DataError(f"{name}: not a readable EXR ({why})")
    try:
        if inp.format_name() != "openexr":
            raise DataError(f"{name}: not an EXR file (OpenImageIO reads it as {inp.format_name()})")
        data, more = _with_decoder_stderr(inp.read_image, oiio.FLOAT)
        said += more
        err = inp.geterror() if data is None else ""
    finally:
        inp.close()
    if data is None:
        why = _exr_said(err) or _exr_said(said) or "OpenImageIO gave no reason"
        raise DataError(f"{name}: truncated or corrupt EXR ({why})")
    if said.strip():
        os.write(2, said.encode())
    data = np.asarray(data, dtype=np.float32)
    if data.ndim == 2:
        data = data[:, :, None]
    return data


def _exr_said(text: str) -> str:
    """The first line of an OpenImageIO / OpenEXR error text, without OpenEXR's ``EXR Error (<path>): ``."""
    for ln in text.splitlines():
        if ln.strip():
            return re.sub(r"^EXR Error \([^)]*\):\s*", "", ln.strip())
    return ""


def decode_exr(data: bytes, name: str = "<bytes>") -> np.ndarray:
    """EXR bytes -> (H, W, C) float32, through OpenImageIO (the pixels of :func:`trumans_vision.io.read_exr`
    of the same file)."""
    reason = image_problem(data)
    if reason:
        raise DataError(f"{name}: {reason}")
    if hasattr(os, "memfd_create"):
        fd = os.memfd_create("exr", 0)
        try:
            os.write(fd, data)
            return read_exr_file(f"/proc/self/fd/{fd}", name)
        finally:
            os.close(fd)
    with tempfile.NamedTemporaryFile(suffix=".exr") as f:  # pragma: no cover (non-Linux)
        f.write(data)
        f.flush()
        return read_exr_file(f.name, name)
