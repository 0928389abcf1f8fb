"""Is an image file complete? Structural checks on bytes already read, before (or instead of) decoding.

A truncated JPEG still decodes (libjpeg fills the missing rows with grey and prints "Premature end of
JPEG file" to the C stderr); a truncated PNG or EXR fails deep in its decoder. These checks find the
damage from the file's own structure, in microseconds against the milliseconds of a decode:

- JPEG: the marker segments are walked from the start-of-image marker to the first start-of-scan
  (``FF DA``); an end-of-image marker (``FF D9``) must follow it (after the scan, ``FF`` bytes are
  stuffed, so ``FF D9`` is only ever a marker). Bytes after the end marker are allowed.
- PNG: the signature, and the 12-byte ``IEND`` chunk (length, type, CRC) at the end or before
  trailing bytes.
- EXR (single-part scanline files; tiled, deep and multi-part files are left to the decoder): the
  header attributes are walked to ``dataWindow`` and ``compression``; every chunk named by the
  offset table must lie inside the file.

:func:`image_problem` returns ``None`` for complete bytes, else a short reason that callers put after
the file's name (``f"{path}: {reason}"``).
"""

from __future__ import annotations

import struct

__all__ = ["image_kind", "image_problem", "jpeg_problem", "png_problem", "exr_problem"]

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_IEND = b"\x00\x00\x00\x00IEND\xaeB`\x82"
_EXR_MAGIC = b"\x76\x2f\x31\x01"
# scanlines per chunk by EXR compression code (none, rle, zips, zip, piz, pxr24, b44, b44a, dwaa, dwab)
_EXR_LINES = {0: 1, 1: 1, 2: 1, 3: 16, 4: 32, 5: 16, 6: 32, 7: 32, 8: 32, 9: 256}
_EXR_NOT_SCANLINE = 0x200 | 0x800 | 0x1000  # version flags: tiled, deep ("non-image"), multi-part


def image_kind(data: bytes) -> str | None:
    """``"jpeg"``, ``"png"``, ``"exr"`` from the first bytes, else None."""
    if data[:2] == b"\xff\xd8":
        return "jpeg"
    if data[:8] == _PNG_SIGNATURE:
        return "png"
    if data[:4] == _EXR_MAGIC:
        return "exr"
    return None


def image_problem(data: bytes) -> str | None:
    """None when ``data`` (a whole JPEG, PNG or EXR file) is structurally complete, else the reason.
    Empty data is a problem; other formats (BMP, ...) are not checked here (None)."""
    if not len(data):
        return "empty file (0 bytes)"
    kind = image_kind(data)
    if kind is None:
        return None
    return {"jpeg": jpeg_problem, "png": png_problem, "exr": exr_problem}[kind](data)


def jpeg_problem(data: bytes) -> str | None:
    """None when the JPEG has an end-of-image marker after its first scan, else the reason."""
    n = len(data)
    if data[:2] != b"\xff\xd8":
        return "not a JPEG file (no start-of-image marker)"
    i = 2
    while True:
        while i + 1 < n and data[i] == 0xFF and data[i + 1] == 0xFF:  # fill bytes
            i += 1
        if i + 4 > n:
            return f"truncated JPEG: the file ends inside its header ({n} bytes)"
        if data[i] != 0xFF:
            return f"corrupt JPEG: no marker at byte {i} of the header"
        m = data[i + 1]
        if m == 0xDA:  # start of scan: the image data follows
            break
        if m == 0xD9:
            return "corrupt JPEG: end-of-image marker before any image data"
        if m == 0x01 or 0xD0 <= m <= 0xD7:  # markers without a length
            i += 2
            continue
        i += 2 + int.from_bytes(data[i + 2:i + 4], "big")
    if data.rfind(b"\xff\xd9", i) < 0:
        return f"truncated JPEG: no end-of-image marker after the image data (file ends at {n} bytes)"
    return None


def png_problem(data: bytes) -> str | None:
    """None when the PNG holds its ``IEND`` chunk, else the reason."""
    if data[:8] != _PNG_SIGNATURE:
        return "not a PNG file (no PNG signature)"
    if data.endswith(_IEND) or data.rfind(_IEND, 8) >= 0:
        return None
    return f"truncated PNG: no IEND chunk (file ends at {len(data)} bytes)"


def exr_problem(data: bytes) -> str | None:
    """None when every chunk of a single-part scanline EXR lies inside the file (or the file is of
    another EXR kind, left to the decoder), else the reason."""
    n = len(data)
    if data[:4] != _EXR_MAGIC:
        return "not an EXR file (no EXR magic number)"
    if n < 8:
        return f"truncated EXR: the file ends inside its header ({n} bytes)"
    if int.from_bytes(data[4:8], "little") & _EXR_NOT_SCANLINE:
        return None
    i, attrs = 8, {}
    while True:
        if i >= n:
            return f"truncated EXR: the file ends inside its header ({n} bytes)"
        if data[i] == 0:
            i += 1
            break
        j = data.find(b"\0", i)
        k = data.find(b"\0", j + 1) if j >= 0 else -1
        if k < 0 or k + 5 > n:
            return f"truncated EXR: the file ends inside its header ({n} bytes)"
        size = int.from_bytes(data[k + 1:k + 5], "little")
        if k + 5 + size > n:
            return f"truncated EXR: the file ends inside its header ({n} bytes)"
        attrs[bytes(data[i:j])] = data[k + 5:k + 5 + size]
        i = k + 5 + size
    if b"dataWindow" not in attrs or len(attrs[b"dataWindow"]) != 16 or len(attrs.get(b"compression", b"")) != 1:
        return "corrupt EXR: the header has no dataWindow or compression"
    lines = _EXR_LINES.get(attrs[b"compression"][0])
    if lines is None:
        return None  # a compression this check does not know: left to the decoder
    ymin, ymax = struct.unpack_from("<4i", attrs[b"dataWindow"])[1::2]
    chunks = -(-(ymax - ymin + 1) // lines)
    table_end = i + 8 * chunks
    if chunks <= 0 or table_end > n:
        return f"truncated EXR: the chunk offset table ends past the end of the file ({n} bytes)"
    for c, off in enumerate(struct.unpack_from(f"<{chunks}Q", data, i)):
        # each chunk: int32 first scanline, int32 byte count, the bytes
        if off < table_end or off + 8 > n or off + 8 + struct.unpack_from("<I", data, off + 4)[0] > n:
            return f"truncated EXR: scanline chunk {c + 1} of {chunks} lies past the end of the file ({n} bytes)"
    return None
