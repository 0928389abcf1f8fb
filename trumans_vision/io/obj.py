"""Wavefront OBJ meshes (triangles, optional per-vertex colours), read and written without extra dependencies.

Polygons are fan-triangulated; ``f`` entries may use ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn`` forms and
negative (relative) indices. Texture coordinates, normals, materials and groups are ignored.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._checks import DataError, UsageError
from .atomic import atomic_write

__all__ = ["Mesh", "read_obj", "read_mesh", "write_obj"]


@dataclass
class Mesh:
    """A triangle mesh: ``vertices`` (V, 3) float32, ``faces`` (F, 3) int64 (0-based), ``colors`` (V, 3)
    float32 in [0, 1] or None."""

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray | None = None


def read_obj(path: str | Path) -> Mesh:
    """Read an OBJ file into a :class:`Mesh`; errors name the file and line."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: OBJ file not found")
    verts: list[list[float]] = []
    cols: list[list[float]] = []
    faces: list[list[int]] = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            if line.startswith("v "):
                parts = line.split()
                try:
                    vals = [float(x) for x in parts[1:]]
                except ValueError:
                    raise DataError(f"{path}:{lineno}: bad vertex line") from None
                if len(vals) < 3:
                    raise DataError(f"{path}:{lineno}: vertex with fewer than 3 coordinates")
                verts.append(vals[:3])
                if len(vals) >= 6:
                    cols.append(vals[3:6])
            elif line.startswith("f "):
                try:
                    idx = [int(tok.split("/")[0]) for tok in line.split()[1:]]
                except ValueError:
                    raise DataError(f"{path}:{lineno}: bad face line") from None
                if len(idx) < 3:
                    raise DataError(f"{path}:{lineno}: face with fewer than 3 vertices")
                n = len(verts)
                idx = [i - 1 if i > 0 else n + i for i in idx]
                for k in range(1, len(idx) - 1):
                    faces.append([idx[0], idx[k], idx[k + 1]])
    v = np.asarray(verts, dtype=np.float32).reshape(-1, 3)
    fa = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if fa.size and (fa.min() < 0 or fa.max() >= len(v)):
        raise DataError(f"{path}: face index out of range (mesh has {len(v)} vertices)")
    colors = None
    if cols and len(cols) == len(verts):
        colors = np.asarray(cols, dtype=np.float32)
        if colors.max() > 1.0:  # some writers store 0..255
            colors = colors / 255.0
    return Mesh(v, fa, colors)


def read_mesh(path: str | Path, what: str = "mesh") -> Mesh:
    """:func:`read_obj` for geometry that is rendered or queried: a missing file, no faces or a non-finite
    vertex is a one-line error naming the file and ``what`` it is (e.g. ``"scene mesh"``)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: {what} not found")
    m = read_obj(path)
    if len(m.faces) == 0:
        raise DataError(f"{path}: {what} has no faces")
    if not np.isfinite(m.vertices).all():
        raise DataError(f"{path}: {what} has non-finite vertices")
    return m


def write_obj(path: str | Path, vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray | None = None) -> Path:
    """Write a triangle mesh (vertices (V, 3) m, faces (F, 3) 0-based, optional colours (V, 3) in [0, 1])."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise UsageError(f"vertices: expected shape (V, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise UsageError(f"faces: expected shape (F, 3), got {f.shape}")
    if colors is not None:
        c = np.asarray(colors, dtype=np.float64)
        if c.shape != v.shape:
            raise UsageError(f"colors: expected shape {v.shape}, got {c.shape}")
        vlines = [f"v {a:.6f} {b:.6f} {z:.6f} {r:.4f} {g:.4f} {bl:.4f}" for (a, b, z), (r, g, bl) in zip(v, c)]
    else:
        vlines = [f"v {a:.6f} {b:.6f} {z:.6f}" for a, b, z in v]
    flines = [f"f {a} {b} {c_}" for a, b, c_ in (f + 1)]
    path = Path(path)
    with atomic_write(path) as tmp:
        tmp.write_text("\n".join(vlines + flines) + "\n")
    return path
