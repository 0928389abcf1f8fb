"""Meshes for contact pieces: the split of a scene mesh into its connected components (one piece each,
ARCHITECTURE.md "Contact labels"), and two closed test shapes (box, icosphere).

Example::

    >>> from trumans_vision.contact.meshes import box_mesh, split_components
    >>> import numpy as np
    >>> (av, af), (bv, bf) = box_mesh([0, 0, 0], [1, 1, 1]), box_mesh([2, 0, 0], [3, 1, 1])
    >>> [len(f) for _, f in split_components(np.vstack([av, bv]), np.vstack([af, bf + 8]))]
    [12, 12]
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .._checks import check_shape

__all__ = ["split_components", "box_mesh", "sphere_mesh"]


def split_components(vertices, faces, *, weld: float = 1e-6) -> list[tuple[np.ndarray, np.ndarray]]:
    """Split a mesh into connected components (pieces) after welding vertices closer than ``weld`` m
    (OBJ exporters duplicate vertices along seams). Returns [(vertices (Vi, 3), faces (Fi, 3))], each
    re-indexed, largest first; component order is deterministic."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    check_shape("vertices", v, (None, 3))
    check_shape("faces", f, (None, 3))
    if len(f) == 0:
        return []
    key = np.round(v / weld).astype(np.int64)
    _, first, weld_id = np.unique(key, axis=0, return_index=True, return_inverse=True)
    weld_id = weld_id.reshape(-1)
    v = v[first]  # one vertex per welded group
    fw = weld_id[f]
    nw = int(weld_id.max()) + 1
    rows = np.concatenate([fw[:, 0], fw[:, 1], fw[:, 2]])
    cols = np.concatenate([fw[:, 1], fw[:, 2], fw[:, 0]])
    graph = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(nw, nw))
    _, label = connected_components(graph, directed=False)
    face_label = label[fw[:, 0]]
    comps = []
    for lab in np.unique(face_label):
        sel = fw[face_label == lab]
        used, inv = np.unique(sel, return_inverse=True)
        comps.append((v[used], inv.reshape(-1, 3)))
    comps.sort(key=lambda c: (-len(c[1]), tuple(np.round(c[0].min(0), 6))))
    return comps


def box_mesh(lo, hi, *, inward: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A closed axis-aligned box (8 vertices, 12 triangles) from corner ``lo`` to ``hi`` (metres);
    outward-facing, or inward-facing (a room shell) with ``inward=True``."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    v = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    # vertex index = 4 * ix + 2 * iy + iz
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],  # x = lo, x = hi
                  [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],  # y = lo, y = hi
                  [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])  # z = lo, z = hi
    return v, (f[:, ::-1].copy() if inward else f)


def sphere_mesh(center=(0.0, 0.0, 0.0), radius: float = 1.0, subdivisions: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """An outward icosphere (vertices on the sphere, metres) with ``subdivisions`` midpoint splits."""
    t = (1.0 + 5**0.5) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t],
                  [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=np.float64)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                  [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
                  [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(subdivisions):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mids = v[uniq].mean(1)
        mids /= np.linalg.norm(mids, axis=1, keepdims=True)
        m = inv.reshape(3, -1).T + len(v)
        v = np.vstack([v, mids])
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        f = np.concatenate([np.stack([a, m[:, 0], m[:, 2]], 1), np.stack([b, m[:, 1], m[:, 0]], 1),
                            np.stack([c, m[:, 2], m[:, 1]], 1), np.stack([m[:, 0], m[:, 1], m[:, 2]], 1)])
    return v * radius + np.asarray(center, dtype=np.float64), f
