"""Reading the release's files: numeric ``.npy`` arrays memory-mapped (object/str arrays through the
restricted unpickler), the per-segment SMPL-X pickles and the Object_pose track pickles. Every error is
one line naming the file."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError
from trumans_vision.io.npy_header import is_npy, read_npy_header_file

from .conventions import PICKLE_PARAM_WIDTHS

__all__ = ["load_npy", "check_frame_rows", "str_list", "load_smplx_result", "load_object_pose"]


def load_smplx_result(path: str | Path) -> dict[str, np.ndarray]:
    """Load one ``<seg>_smplx_results.pkl`` through the restricted unpickler and check it.

    Returns the dict as stored (float32 arrays of T rows: global_orient (T,3), body_pose (T,63), hand poses
    (T,45), jaw_pose (T,3), expression (T,10), transl (T,3), diagnostics; ``betas`` (0,), ``gender`` '').
    A missing key or a wrong width raises a one-line DataError naming the file.
    """
    from trumans_vision.io import safe_load_pickle

    path = Path(path)
    d = safe_load_pickle(path)
    if not isinstance(d, dict):
        raise DataError(f"{path}: expected a dict, got {type(d).__name__}")
    T = None
    for k, w in PICKLE_PARAM_WIDTHS.items():
        if k not in d:
            raise DataError(f"{path}: missing key {k!r}")
        a = np.asarray(d[k])
        if a.ndim != 2 or a.shape[1] != w:
            raise DataError(f"{path}: {k} expected shape (T, {w}), got {a.shape}")
        if T is None:
            T = a.shape[0]
        elif a.shape[0] != T:
            raise DataError(f"{path}: {k} has {a.shape[0]} rows, global_orient has {T}")
    return d


def check_frame_rows(x: np.ndarray, path: Path, trailing: tuple) -> None:
    """One-line DataError naming ``path`` unless ``x`` is (N, *trailing)."""
    if x.ndim < 1 or tuple(x.shape[1:]) != tuple(trailing):
        raise DataError(f"{path}: expected shape (N, {', '.join(map(str, trailing))}), got {x.shape}"
                        if trailing else f"{path}: expected shape (N,), got {x.shape}")


def load_npy(path: Path, *, mmap: bool) -> np.ndarray:
    """Numeric .npy memory-mapped (or loaded); object arrays through the restricted unpickler."""
    from trumans_vision.io import safe_load_npy

    if not path.is_file():
        raise FileNotFoundError(f"{path}: file not found")
    h = read_npy_header_file(path)
    if h.dtype.hasobject or h.dtype.kind in "US" or not mmap:
        return safe_load_npy(path)
    need = h.data_offset + h.data_bytes
    if path.stat().st_size < need:
        raise DataError(f"{path}: truncated .npy ({path.stat().st_size} of {need} bytes)")
    return np.load(path, mmap_mode="r", allow_pickle=False)


def str_list(x: np.ndarray) -> list[str]:
    """A str/object array (or a 0-d object array holding one) -> list of str."""
    x = np.asarray(x)
    if x.dtype.hasobject and x.ndim == 0:
        x = np.asarray(x.item())
    return [str(s) for s in x.reshape(-1)]


def load_object_pose(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Object_all/Object_pose/<seg>.npy (a pickled dict, as .npy or plain pickle) -> name -> (location (T, 3),
    rotation (T, 3) xyz Euler radians) float64."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: object pose file not found")
    raw = path.read_bytes()
    if is_npy(raw):
        x = load_npy(path, mmap=False)
        d = x.item() if isinstance(x, np.ndarray) and x.ndim == 0 else x
    else:
        from trumans_vision.io import safe_loads

        d = safe_loads(raw, source=str(path))
    if not isinstance(d, dict):
        raise DataError(f"{path}: expected a pickled dict of object tracks, got {type(d).__name__}")
    out = {}
    for name, tr in d.items():
        if not isinstance(tr, dict) or "location" not in tr or "rotation" not in tr:
            raise DataError(f"{path}: object {name!r} lacks 'location'/'rotation'")
        loc = np.asarray(tr["location"], dtype=np.float64).reshape(-1, 3)
        rot = np.asarray(tr["rotation"], dtype=np.float64).reshape(-1, 3)
        if len(loc) != len(rot):
            raise DataError(f"{path}: object {name!r} has {len(loc)} locations and {len(rot)} rotations")
        out[str(name)] = (loc, rot)
    return out
