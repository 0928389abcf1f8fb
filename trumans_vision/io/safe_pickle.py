"""Loading pickles without executing code from the file.

Datasets ship pickles (3DPW sequence files, TRUMANS SMPL-X fits, object-array ``.npy``/``.npz``). A
plain ``pickle.load`` runs whatever the file asks for; :func:`safe_load_pickle` allows only the
globals needed to rebuild numpy arrays, dtypes and scalars plus plain containers, and refuses anything
else with an error naming the file and the refused global.
"""

from __future__ import annotations

import io
import pickle
import zipfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from .._checks import DataError
from .npy_header import read_npy_header

__all__ = ["UnsafePickleError", "safe_load_pickle", "safe_loads", "safe_load_npy", "safe_load_npz"]

_NUMPY_GLOBALS = {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy.core.numeric", "_frombuffer"),
    ("numpy._core.numeric", "_frombuffer"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("collections", "OrderedDict"),
    ("builtins", "set"),
    ("builtins", "frozenset"),
    ("builtins", "complex"),
    ("__builtin__", "set"),
    ("__builtin__", "frozenset"),
    ("codecs", "encode"),  # numpy >= 1.x pickles bytes under protocol 2 through codecs.encode(str, 'latin1')
    ("_codecs", "encode"),
}
# numpy dtype classes pickled by newer numpy (numpy.dtypes.Float32DType, ...)
_NUMPY_DTYPE_MODULES = ("numpy.dtypes",)


class UnsafePickleError(DataError):
    """The pickle asked for a global outside the allowed set."""


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file, *, source: str, encoding: str, extra: frozenset):
        super().__init__(file, encoding=encoding)
        self._source = source
        self._extra = extra

    def find_class(self, module: str, name: str):
        key = (module, name)
        if key in _NUMPY_GLOBALS or key in self._extra or module in _NUMPY_DTYPE_MODULES:
            if name == "encode":
                import codecs

                def _encode(obj, encoding="latin1"):
                    if not isinstance(obj, str) or encoding not in ("latin1", "latin-1"):
                        raise UnsafePickleError(f"{self._source}: refused codecs.encode({type(obj).__name__})")
                    return codecs.encode(obj, encoding)

                return _encode
            return super().find_class(module, name)
        raise UnsafePickleError(
            f"{self._source}: refused to load global {module}.{name} (not a numpy array or plain container)")


def safe_loads(data: bytes, *, source: str = "<bytes>", encoding: str = "ASCII",
               extra_globals: Iterable[tuple[str, str]] = ()) -> object:
    """Unpickle ``data`` with the restricted unpickler (see :func:`safe_load_pickle`)."""
    try:
        return _RestrictedUnpickler(io.BytesIO(data), source=source, encoding=encoding,
                                    extra=frozenset(extra_globals)).load()
    except UnsafePickleError:
        raise
    except Exception as e:  # truncated or corrupt files
        raise DataError(f"{source}: not a readable pickle ({type(e).__name__}: {e})") from None


def safe_load_pickle(path: str | Path, *, encoding: str = "ASCII",
                     extra_globals: Iterable[tuple[str, str]] = ()) -> object:
    """Load a pickle that may hold only numpy arrays, dtypes, scalars, str/bytes and list/tuple/dict.

    ``encoding='latin1'`` reads Python-2 pickles (3DPW). ``extra_globals`` adds ``(module, name)``
    pairs for callers that knowingly accept more (e.g. scipy sparse matrices). Anything else raises
    :class:`UnsafePickleError` naming the file and the refused global; nothing from the file runs.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: pickle file not found")
    return safe_loads(path.read_bytes(), source=str(path), encoding=encoding, extra_globals=extra_globals)


def _read_npy(f, source: str, encoding: str) -> np.ndarray:
    h = read_npy_header(f, source)
    shape, fortran, dtype = h.shape, h.fortran_order, h.dtype
    if dtype.hasobject:
        arr = safe_loads(f.read(), source=source, encoding=encoding)
        if not isinstance(arr, np.ndarray):
            raise DataError(f"{source}: object .npy did not hold an array")
        return arr
    data = f.read()
    count = int(np.prod(shape)) if shape else 1
    if len(data) < count * dtype.itemsize:
        raise DataError(f"{source}: truncated .npy ({len(data)} of {count * dtype.itemsize} data bytes)")
    arr = np.frombuffer(data, dtype=dtype, count=count)
    return arr.reshape(shape, order="F" if fortran else "C").copy()


def safe_load_npy(path: str | Path, *, encoding: str = "ASCII") -> np.ndarray:
    """Load a ``.npy`` file; object arrays (pickled inside) go through the restricted unpickler.

    A 0-d object array holding a dict (``np.save`` of a dict) is returned as the array; use ``.item()``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: .npy file not found")
    with open(path, "rb") as f:
        return _read_npy(f, str(path), encoding)


def safe_load_npz(path: str | Path, *, encoding: str = "ASCII") -> dict[str, np.ndarray]:
    """Load every array of a ``.npz`` (object arrays through the restricted unpickler) into a dict."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: .npz file not found")
    out: dict[str, np.ndarray] = {}
    try:
        zf = zipfile.ZipFile(path)
    except zipfile.BadZipFile as e:
        raise DataError(f"{path}: not a .npz archive ({e})") from None
    with zf:
        for name in zf.namelist():
            key = name[:-4] if name.endswith(".npy") else name
            with zf.open(name) as f:
                out[key] = _read_npy(io.BytesIO(f.read()), f"{path}:{name}", encoding)
    return out
