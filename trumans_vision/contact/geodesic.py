"""Geodesic distances on body meshes, three ways (the ``method`` names used everywhere):

``"edges"``
    shortest paths along mesh edges (edge length = Euclidean length of the rest-pose edge, metres)
    with scipy's multi-source Dijkstra. Any topology, no matrix, fast; but edge paths zig-zag: on
    icospheres they are 1.06-1.07x the true geodesic at every resolution (it does not shrink with
    finer meshes).
``"exact"``
    exact polyhedral geodesics (Mitchell-Mount-Papadimitriou, via the ``pygeodesic`` package),
    computed per needed source set (a (V,) distance field to the nearest source; no V x V matrix).
    Within 1% of great-circle distances on a 162-vertex icosphere, 0.2% at 642 vertices.
``"matrix"``
    a precomputed (V, V) matrix file: the SMPL geodesic matrix that came with RICH and that DECO /
    BSTRO read (``smpl_neutral_geodesic_dist.npy``, 6890 x 6890, how it was computed is not
    stated). Comparing with those papers' numbers needs this matrix; SMPL-X users get ``"exact"``.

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

from trumans_vision._checks import DataError, UsageError, check_file, check_shape

__all__ = ["METHODS", "MATRIX_FILE", "mesh_graph", "body_surface", "nearest_source_distance", "all_pairs_geodesic",
           "load_distance_matrix", "find_distance_matrix", "ExactGeodesic", "exact_geodesic"]

METHODS = ("edges", "exact", "matrix")
MATRIX_FILE = "smpl_neutral_geodesic_dist.npy"  # the SMPL matrix of RICH that DECO and BSTRO read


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
        raise UsageError(f"faces: expected vertex ids in [0, {len(v)}), got [{f.min()}, {f.max()}]")
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    e = e[e[:, 0] != e[:, 1]]
    w = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    w = np.maximum(w, 1e-12)  # a zero weight would read as "no edge" in a sparse graph
    n = len(v)
    g = sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([e[:, 0], e[:, 1]]),
                                                np.concatenate([e[:, 1], e[:, 0]]))), shape=(n, n))
    return g.tocsr()


def body_surface(faces, num_vertices: int) -> np.ndarray:
    """(V,) bool: the vertices of the largest connected piece of the mesh (the body surface).

    SMPL-X's eyeballs are separate closed pieces and some of its vertices lie on no face (in the
    mannequin, 15 inside the head): no path on the surface reaches them from the body, so geodesic
    errors on a graph or surface method count only this piece. faces: (F, 3) integer vertex ids.
    Ties between equally large pieces go to the one with the smallest vertex id.
    """
    check_shape("faces", faces, (None, 3))
    f = _np(faces).astype(np.int64)
    n = int(num_vertices)
    if f.size and (f.min() < 0 or f.max() >= n):
        raise UsageError(f"faces: expected vertex ids in [0, {n}), got [{f.min()}, {f.max()}]")
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    g = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, label = csgraph.connected_components(g, directed=False)
    used = np.zeros(n, bool)
    used[f.reshape(-1)] = True
    if not used.any():
        return used
    sizes = np.bincount(label[used], minlength=label.max() + 1)
    return used & (label == int(np.argmax(sizes)))


def nearest_source_distance(graph: sp.csr_matrix, sources) -> np.ndarray:
    """(V,) float64 metres: for every vertex the shortest-path distance to the nearest source vertex.

    sources: (V,) bool mask or an integer array of vertex ids (at least one).
    """
    src = _np(sources)
    ids = np.flatnonzero(src) if src.dtype == bool else src.astype(np.int64).reshape(-1)
    if ids.size == 0:
        raise UsageError("sources: expected at least one source vertex, got none")
    return csgraph.dijkstra(graph, directed=False, indices=ids, min_only=True)


def all_pairs_geodesic(faces, vertices) -> np.ndarray:
    """Dense (V, V) float64 matrix of edge-graph geodesics (metres); for small meshes or to write a file."""
    return csgraph.dijkstra(mesh_graph(faces, vertices), directed=False)


def find_distance_matrix(model_path: str | Path | None = None) -> Path | None:
    """The SMPL geodesic matrix file (:data:`MATRIX_FILE`) in the body-model folder, or None.

    Looked for in ``model_path`` (a folder, or the folder of a model file) and then
    ``$TRUMANS_VISION_BODY_MODELS``, each in the folder itself and its ``smpl/`` subfolder (where DECO
    keeps it, ``data/smpl/``)."""
    import os

    roots = []
    for value in (model_path, os.environ.get("TRUMANS_VISION_BODY_MODELS") or None):
        if value is None:
            continue
        p = Path(value).expanduser()
        roots += [p.parent, p.parent.parent] if p.is_file() else [p]
    for root in roots:
        for folder in (root, root / "smpl"):
            if (folder / MATRIX_FILE).is_file():
                return folder / MATRIX_FILE
    return None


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
        raise DataError(f"{p}: expected a square (V, V) distance matrix, got shape {d.shape}")
    return d


class ExactGeodesic:
    """Exact polyhedral geodesics on one mesh: nearest-source distance fields, cached per source set.

    faces: (F, 3) integer vertex ids; vertices: (V, 3) float, rest pose, metres. Vertices used by no
    face, and vertices on another connected component than every source, are at ``inf`` (as with
    ``"edges"``). Each connected component gets its own solver (pygeodesic reports garbage for
    vertices a source cannot reach). ``cache`` source sets are kept (least recently used dropped first).
    """

    def __init__(self, faces, vertices, cache: int = 64):
        graph = mesh_graph(faces, vertices)  # checks shapes and ids
        f = _np(faces).astype(np.int64)
        self._v = _np(vertices).astype(np.float64)
        self.num_vertices = len(self._v)
        _, label = csgraph.connected_components(graph, directed=False)
        used = np.zeros(self.num_vertices, bool)
        used[f.reshape(-1)] = True
        self._label = np.where(used, label, -1)  # -1: on no face
        self._faces_of = {int(c): f[self._label[f[:, 0]] == c] for c in np.unique(self._label[f[:, 0]])}
        self._solvers: dict[int, tuple[np.ndarray, object]] = {}
        self._cache: dict[bytes, np.ndarray] = {}
        self._cache_size = int(cache)

    def _solver(self, comp: int):
        if comp not in self._solvers:
            try:
                from pygeodesic.geodesic import PyGeodesicAlgorithmExact
            except ImportError:  # pragma: no cover - a declared dependency
                raise ImportError("geodesic method 'exact' needs the pygeodesic package") from None
            ids = np.flatnonzero(self._label == comp)
            local = np.full(self.num_vertices, -1, np.int64)
            local[ids] = np.arange(len(ids))
            alg = PyGeodesicAlgorithmExact(np.ascontiguousarray(self._v[ids]),
                                           np.ascontiguousarray(local[self._faces_of[comp]], dtype=np.int32))
            self._solvers[comp] = (ids, local, alg)
        return self._solvers[comp]

    def nearest_source_distance(self, sources) -> np.ndarray:
        """(V,) float64 metres, read-only: exact surface distance of every vertex to the nearest source.

        sources: (V,) bool mask or an integer array of vertex ids (at least one).
        """
        src = _np(sources)
        ids = np.flatnonzero(src) if src.dtype == bool else np.unique(src.astype(np.int64).reshape(-1))
        if ids.size == 0:
            raise UsageError("sources: expected at least one source vertex, got none")
        if ids.min() < 0 or ids.max() >= self.num_vertices:
            raise UsageError(f"sources: expected vertex ids in [0, {self.num_vertices}), got "
                             f"[{ids.min()}, {ids.max()}]")
        key = ids.tobytes()
        if key in self._cache:
            self._cache[key] = self._cache.pop(key)  # most recently used last
            return self._cache[key]
        out = np.full(self.num_vertices, np.inf)
        out[ids] = 0.0
        for comp in np.unique(self._label[ids]):
            if comp < 0:
                continue
            verts, local, alg = self._solver(int(comp))
            cs = local[ids[self._label[ids] == comp]].astype(np.int32)
            d, _ = alg.geodesicDistances(cs, None)
            out[verts] = np.asarray(d, np.float64)
        if len(self._cache) >= self._cache_size:
            self._cache.pop(next(iter(self._cache)))
        out.setflags(write=False)
        self._cache[key] = out
        return out


_EXACT: dict[bytes, ExactGeodesic] = {}


def exact_geodesic(faces, vertices) -> ExactGeodesic:
    """A process-wide :class:`ExactGeodesic` per mesh (keyed by the bytes of faces and vertices)."""
    f = np.ascontiguousarray(_np(faces), dtype=np.int64)
    v = np.ascontiguousarray(_np(vertices), dtype=np.float64)
    import hashlib

    key = hashlib.sha1(f.tobytes() + v.tobytes() + str((f.shape, v.shape)).encode()).digest()
    if key not in _EXACT:
        if len(_EXACT) >= 4:
            _EXACT.pop(next(iter(_EXACT)))
        _EXACT[key] = ExactGeodesic(f, v)
    return _EXACT[key]
