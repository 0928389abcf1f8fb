"""Left-right symmetry maps of the body topologies.

``flip_map(model_type)[i]`` is the vertex at the mirror image (x -> -x in the rest frame) of vertex
``i``; ``joint_flip_map(model_type)[j]`` swaps ``left_*`` and ``right_*`` joints by their official
names. Both are involutions. To mirror a posed body, permute vertices with ``flip_map`` and negate
their x coordinate (in the body's rest frame).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from .._checks import check_choice
from . import skeleton as sk

__all__ = ["flip_map", "joint_flip_map"]


@functools.lru_cache(maxsize=8)
def _flip_map_cached(model_type: str, path: str) -> np.ndarray:
    p = Path(path)
    if p.suffix == ".npz":
        with np.load(p) as z:
            if "flip_map" in z.files:
                return z["flip_map"].astype(np.int64)
    from .model import _template

    v = _template(p, model_type)
    mirrored = v * np.array([-1.0, 1.0, 1.0])
    _, idx = cKDTree(v).query(mirrored)
    return idx.astype(np.int64)


def flip_map(model_type: str = "smplx", model_path: str | Path | None = None) -> np.ndarray:
    """(V,) int64 left-right vertex permutation of the model resolved as in ``BodyModel``.

    Mannequins store the exact map; for licensed files it is the nearest vertex to each mirrored
    template vertex (the official templates are nearly symmetric).
    """
    from .model import resolve_model_file

    check_choice("model_type", model_type, ("smplx", "smpl"))
    path, _ = resolve_model_file(model_type, "neutral", model_path)
    return _flip_map_cached(model_type, str(path)).copy()


def joint_flip_map(model_type: str = "smplx") -> np.ndarray:
    """(J,) int64: index of each joint's mirror joint (left_* <-> right_*, midline joints fixed)."""
    check_choice("model_type", model_type, ("smplx", "smpl"))
    names = sk.joint_names(model_type)
    return np.array([names.index(sk.mirror_name(n)) for n in names], dtype=np.int64)
