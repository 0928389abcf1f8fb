"""Geodesic distances on body meshes: a distance-matrix file (DECO / BSTRO layout) or the mesh graph.

The on-the-fly path measures shortest paths along mesh edges (edge length = Euclidean length of the
rest-pose edge, metres) with scipy's multi-source Dijkstra, so any topology works (SMPL-X included)
without the dense 6890 x 6890 matrix (about 190 MB) the peers ship. Edge paths over-estimate the true
surface geodesic slightly (by at most the detour inside a triangle fan).

Example::

    >>> import numpy as np
    >>> faces = np.array([[0, 1, 2], [0, 2, 3]])
    >>> verts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    >>> nearest_source_distance(mesh_graph(faces, verts), np.array([True, False, False, False])).round(3)
    array([0.   , 1.   , 1.414, 1.   ])
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from trumans_vision._checks import check_file, check_shape

__all__ = ["mesh_graph", "nearest_source_distance", "all_pairs_geodesic", "load_distance_matrix"]


def _np(x) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def mesh_graph(faces, vertices) -> sp.csr_matrix:
    """Symmetric sparse (V, V) graph of mesh edges weighted by length (metres).

    faces: (F, 3) integer vertex ids; vertices: (V, 3) float, rest pose, metres. Vertices used by no
    face are isolated (infinite distance to everything else).
    """
    check_shape("faces", faces, (None, 3))
    check_shape("vertices", vertices, (None, 3))
    f = _np(faces).astype(np.int64)
    v = _np(vertices).astype(np.float64)
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError(f"faces: expected vertex ids in [0, {len(v)}), got [{f.min()}, {f.max()}]")
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    e = e[e[:, 0] != e[:, 1]]
    w = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    w = np.maximum(w, 1e-12)  # a zero weight would read as "no edge" in a sparse graph
    n = len(v)
    g = sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([e[:, 0], e[:, 1]]),
                                                np.concatenate([e[:, 1], e[:, 0]]))), shape=(n, n))
    return g.tocsr()


def nearest_source_distance(graph: sp.csr_matrix, sources) -> np.ndarray:
    """(V,) float64 metres: for every vertex the shortest-path distance to the nearest source vertex.

    sources: (V,) bool mask or an integer array of vertex ids (at least one).
    """
    src = _np(sources)
    ids = np.flatnonzero(src) if src.dtype == bool else src.astype(np.int64).reshape(-1)
    if ids.size == 0:
        raise ValueError("sources: expected at least one source vertex, got none")
    return csgraph.dijkstra(graph, directed=False, indices=ids, min_only=True)


def all_pairs_geodesic(faces, vertices) -> np.ndarray:
    """Dense (V, V) float64 matrix of edge-graph geodesics (metres); for small meshes or to write a file."""
    return csgraph.dijkstra(mesh_graph(faces, vertices), directed=False)


def load_distance_matrix(path: str | Path) -> np.ndarray:
    """A (V, V) geodesic distance matrix from ``.npy`` (memory-mapped, DECO / BSTRO layout) or ``.npz``."""
    p = check_file(path, "geodesic distance matrix")
    if p.suffix == ".npz":
        with np.load(p, allow_pickle=False) as z:
            key = "matrix" if "matrix" in z.files else z.files[0]
            d = z[key]
    else:
        d = np.load(p, mmap_mode="r", allow_pickle=False)
    if d.ndim != 2 or d.shape[0] != d.shape[1]:
        raise ValueError(f"{p}: expected a square (V, V) distance matrix, got shape {d.shape}")
    return d
