"""The one ``.npy`` header reader (format versions 1.0, 2.0 and 3.0), for every module that needs an
array's shape, dtype or data offset without loading it.

Layout (numpy's ``NEP 1``, ``numpy.lib.format``): the 6-byte magic ``\\x93NUMPY``, the major and minor
version bytes, the header length (little-endian uint16 in 1.0, uint32 in 2.0 and 3.0), then the
header: a Python dict literal ``{'descr': ..., 'fortran_order': ..., 'shape': (...)}`` in latin-1
(1.0, 2.0) or UTF-8 (3.0, numpy writes it for field names outside latin-1), padded with spaces and a
newline. The data follows at ``data_offset``. numpy's public readers cover only 1.0 and 2.0; this
module reads all three, never evaluates more than a literal, and raises a one-line
:class:`~trumans_vision._checks.DataError` naming the file for anything else (a truncated header
included).

Example::

    h = read_npy_header_file("contact.signed.npy")
    h.shape, h.dtype, h.fortran_order, h.data_offset, h.data_bytes   # (2660, 10475), float16, False, 128, ...
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

from .._checks import DataError

__all__ = ["NPY_MAGIC", "NpyHeader", "is_npy", "read_npy_header", "read_npy_header_file"]

NPY_MAGIC = b"\x93NUMPY"
_VERSIONS = {(1, 0): (2, "latin1"), (2, 0): (4, "latin1"), (3, 0): (4, "utf8")}
_MAX_HEADER_BYTES = 10000  # numpy's default limit before it refuses to literal-eval a header
_PY2_LONG = re.compile(r"(\d+)L\b")  # Python 2 wrote shapes as (3L, 4L)


@dataclass(frozen=True)
class NpyHeader:
    """One ``.npy`` header: ``version`` (major, minor), ``shape`` (tuple of int), ``fortran_order``,
    ``dtype`` and ``data_offset`` (bytes from the start of the file to the first data byte)."""

    version: tuple[int, int]
    shape: tuple[int, ...]
    fortran_order: bool
    dtype: np.dtype
    data_offset: int

    @property
    def count(self) -> int:
        """Number of elements (1 for a 0-d array)."""
        return int(np.prod(self.shape, dtype=np.int64))

    @property
    def data_bytes(self) -> int:
        """Bytes of data the header announces (meaningless for object arrays, which hold a pickle)."""
        return self.count * self.dtype.itemsize


def is_npy(prefix: bytes) -> bool:
    """Whether ``prefix`` (the first bytes of a file) starts with the ``.npy`` magic."""
    return bytes(prefix[: len(NPY_MAGIC)]) == NPY_MAGIC


def _read(f: BinaryIO, n: int, source: str, what: str) -> bytes:
    b = f.read(n)
    if len(b) < n:
        raise DataError(f"{source}: truncated .npy header ({what}: {len(b)} of {n} bytes)")
    return b


def read_npy_header(f: BinaryIO, source: str) -> NpyHeader:
    """Parse the header of the ``.npy`` stream ``f`` (binary, positioned at the magic) and leave ``f``
    at the first data byte. ``source`` names the file in errors (one-line DataError)."""
    start = f.tell()
    lead = f.read(len(NPY_MAGIC))
    if not is_npy(lead):
        if len(lead) < len(NPY_MAGIC) and NPY_MAGIC.startswith(lead):
            raise DataError(f"{source}: truncated .npy header (magic: {len(lead)} of {len(NPY_MAGIC)} bytes)")
        raise DataError(f"{source}: not a .npy file (no \\x93NUMPY magic)")
    major, minor = _read(f, 2, source, "version")
    if (major, minor) not in _VERSIONS:
        raise DataError(f"{source}: unsupported .npy format version {major}.{minor} (reads 1.0, 2.0, 3.0)")
    width, encoding = _VERSIONS[(major, minor)]
    n = int.from_bytes(_read(f, width, source, "header length"), "little")
    if n > _MAX_HEADER_BYTES:
        raise DataError(f"{source}: .npy header of {n} bytes (over {_MAX_HEADER_BYTES}: not read)")
    raw = _read(f, n, source, "header")
    try:
        text = raw.decode(encoding)
    except UnicodeDecodeError:
        raise DataError(f"{source}: .npy header is not {encoding} text") from None
    d = _literal(text, major, source)
    if not isinstance(d, dict) or set(d) != {"descr", "fortran_order", "shape"}:
        keys = sorted(d) if isinstance(d, dict) else type(d).__name__
        raise DataError(f"{source}: .npy header must hold exactly descr, fortran_order, shape (got {keys})")
    shape, fortran = d["shape"], d["fortran_order"]
    if not (isinstance(shape, tuple) and all(isinstance(x, int) and x >= 0 for x in shape)):
        raise DataError(f"{source}: .npy header shape is not a tuple of non-negative ints: {shape!r}")
    if not isinstance(fortran, bool):
        raise DataError(f"{source}: .npy header fortran_order is not a bool: {fortran!r}")
    try:
        dtype = np.lib.format.descr_to_dtype(d["descr"])
    except Exception as e:  # noqa: BLE001 - any malformed descr is bad file content
        raise DataError(f"{source}: .npy header descr {d['descr']!r} is not a dtype ({e})") from None
    return NpyHeader((major, minor), tuple(int(x) for x in shape), fortran, dtype, f.tell() - start)


def _literal(text: str, major: int, source: str):
    try:
        return ast.literal_eval(text)
    except (SyntaxError, ValueError, RecursionError):
        pass
    if major < 3:  # numpy reads Python 2 headers the same way
        try:
            return ast.literal_eval(_PY2_LONG.sub(r"\1", text))
        except (SyntaxError, ValueError, RecursionError):
            pass
    raise DataError(f"{source}: .npy header is not a Python literal: {text.strip()[:80]!r}")


def read_npy_header_file(path: str | Path) -> NpyHeader:
    """The header of the ``.npy`` file ``path`` (FileNotFoundError if missing, DataError if not .npy)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: .npy file not found")
    with open(path, "rb") as f:
        return read_npy_header(f, str(path))
