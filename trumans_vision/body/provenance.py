"""Which body model produced a dataset: a small record kept in manifests and compared on resume / load.

A record is a plain JSON-able dict::

    {"body_model": "smplx", "gender": "male", "num_vertices": 10475, "mannequin": True,
     "body_model_file": "SMPLX_MALE.npz", "body_model_sha256": "3f2a...", "flat_hand_mean": True}

Vertex ids (contact labels) only mean something on the model they were computed on: mannequin vertex
``i`` is not licensed SMPL-X vertex ``i``'s body location. :func:`model_mismatch` names the first
field that differs between two records (the file name is informational and not compared).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

__all__ = ["MODEL_KEYS", "file_sha256", "model_record", "model_mismatch", "describe_model"]

# the keys compared between records, in the order reported
MODEL_KEYS = ("body_model", "gender", "num_vertices", "mannequin", "body_model_sha256", "flat_hand_mean")
_HASHES: dict[tuple[str, int, int], str] = {}


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file (cached per path, size and modification time)."""
    p = Path(path)
    st = p.stat()
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _HASHES:
        h = hashlib.sha256()
        with open(p, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        _HASHES[key] = h.hexdigest()
    return _HASHES[key]


def model_record(body_model, flat_hand_mean: bool | None = None) -> dict:
    """The record of a :class:`~trumans_vision.body.BodyModel` (``flat_hand_mean`` as it was built)."""
    fhm = getattr(body_model, "flat_hand_mean", True) if flat_hand_mean is None else flat_hand_mean
    path = Path(body_model.model_file)
    return {
        "body_model": body_model.model_type,
        "gender": body_model.gender,
        "num_vertices": int(body_model.num_vertices),
        "mannequin": bool(body_model.is_mannequin),
        "body_model_file": path.name,
        "body_model_sha256": file_sha256(path),
        "flat_hand_mean": bool(fhm),
    }


def describe_model(rec: dict) -> str:
    """One phrase for messages, e.g. ``"mannequin smplx male (10475 vertices, sha256 3f2a9c1d)"``."""
    kind = "mannequin" if rec.get("mannequin") else "licensed"
    sha = str(rec.get("body_model_sha256") or "?")[:8]
    return (f"{kind} {rec.get('body_model')} {rec.get('gender')} ({rec.get('num_vertices')} vertices, "
            f"{rec.get('body_model_file') or 'file ?'} sha256 {sha})")


def model_mismatch(recorded: dict, current: dict, keys=MODEL_KEYS) -> str | None:
    """The first of ``keys`` whose value differs, as ``"key: A there, B here"``; None when all agree.

    A key missing from ``recorded`` (a manifest written before it was recorded) is not compared.
    """
    for k in keys:
        if k in recorded and recorded[k] != current.get(k):
            return f"{k}: {recorded[k]!r} there, {current.get(k)!r} here"
    return None
