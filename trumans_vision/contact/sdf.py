"""Signed distances from body vertices to scene pieces on the host (numpy), and the per-vertex contact
labels built on them.

One definition everywhere (ARCHITECTURE.md, "Contact labels"): ``distance`` = unsigned distance to
the nearest surface over all pieces; a point is *inside* when the generalized winding number of ONE
piece exceeds 0.5 there (each piece alone, never the merged soup, never ray parity: an inward-facing
room shell has winding -1 in the room, which is free space). Signed distance = ``-distance`` inside,
``+distance`` outside; label = signed < threshold (default 0.02 m; the paper never published its
threshold). Stored values are clamped to [-clamp, clamp] (default 0.1 m) so any threshold below the
clamp can be re-applied later.

A *piece* is one closed mesh: one posed object, or one connected component of the scene mesh
(:func:`~trumans_vision.contact.meshes.split_components`). Each :class:`MeshPiece` holds a
:class:`~trumans_vision.contact.tree.PieceTree` in its own (object) frame; a posed object is queried by
moving the points into that frame with the inverse of its rigid pose, so the tree is built once per
mesh, not once per frame. The arithmetic is :mod:`trumans_vision.contact.kernels` (the same code the
device path :mod:`~trumans_vision.contact.torch_sdf` runs); the host adds one thing, a KD-tree over the
vertices whose nearest vertex gives each point a tight start bound for the distance walk.

Example::

    >>> import numpy as np
    >>> from trumans_vision.contact.sdf import MeshPiece, signed_distances, box_mesh
    >>> v, f = box_mesh([0, 0, 0], [1, 1, 1])
    >>> cube = MeshPiece.build(v, f, name="cube")
    >>> signed_distances(np.array([[0.5, 0.5, 0.99], [0.5, 0.5, 1.05]]), [cube]).round(4)
    array([-0.01,  0.05], dtype=float32)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .._checks import UsageError, check_shape
from . import kernels
from .meshes import box_mesh, sphere_mesh, split_components
from .tree import PieceTree

__all__ = [
    "DEFAULT_THRESHOLD", "DEFAULT_CLAMP", "MeshPiece", "split_components", "scene_pieces", "rigid_pose", "check_poses",
    "signed_distances", "contact_labels", "pack_labels", "unpack_labels", "box_mesh", "sphere_mesh",
]

DEFAULT_THRESHOLD = 0.02  # metres
DEFAULT_CLAMP = 0.1  # metres


@dataclass
class MeshPiece:
    """One closed triangle mesh with its tree, in its own frame (host arrays).

    ``vertices`` (V, 3) float64 metres, ``faces`` (F, 3) int64, ``tree`` its
    :class:`~trumans_vision.contact.tree.PieceTree` (numpy), ``vertex_tris`` (V, 8) some triangles
    around each vertex (padded with row F), ``kd`` a KD-tree over the vertices. Build with :meth:`build`.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    tree: PieceTree = field(repr=False, default=None)
    vertex_tris: np.ndarray = field(repr=False, default=None)
    kd: cKDTree | None = field(repr=False, default=None)

    @classmethod
    def build(cls, vertices, faces, name: str = "", *, leaf_size: int = 8, max_leaf_extent: float = 0.25,
              cell_clamp: float = DEFAULT_CLAMP) -> MeshPiece:
        """Build the acceleration structures for a mesh (``vertices`` (V, 3) m, ``faces`` (F, 3), F >= 1);
        ``leaf_size``, ``max_leaf_extent``, ``cell_clamp``: see :meth:`PieceTree.build`."""
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        check_shape("vertices", v, (None, 3))
        check_shape("faces", f, (None, 3))
        if len(f) == 0:
            raise UsageError(f"faces: piece {name!r} has no triangles")
        if f.min() < 0 or f.max() >= len(v):
            raise UsageError(f"faces: index out of range for {len(v)} vertices in piece {name!r}")
        if not np.isfinite(v).all():
            raise UsageError(f"vertices: piece {name!r} has non-finite coordinates")
        tree = PieceTree.build(v[f], leaf_size=leaf_size, max_leaf_extent=max_leaf_extent, cell_clamp=cell_clamp)
        # per-vertex incident triangles (up to 8) for tight distance upper bounds
        nf = len(f)
        vid = f.reshape(-1)
        fid = np.repeat(np.arange(nf), 3)
        o = np.argsort(vid, kind="stable")
        vid, fid = vid[o], fid[o]
        first = np.searchsorted(vid, np.arange(len(v)))
        rank = np.arange(len(vid)) - first[vid]
        vertex_tris = np.full((len(v), 8), nf)
        sel = rank < 8
        vertex_tris[vid[sel], rank[sel]] = fid[sel]
        return cls(name, v, f, tree, vertex_tris, cKDTree(v))

    @property
    def num_triangles(self) -> int:
        return len(self.faces)

    def distance(self, points, clamp: float = DEFAULT_CLAMP) -> np.ndarray:
        """Unsigned distance (N,) float64 from ``points`` (N, 3) (this piece's frame) to the surface,
        exact below ``clamp`` and equal to ``clamp`` for points farther than that."""
        p = np.asarray(points, dtype=np.float64)

        def start(pi):  # exact distance to the triangles around the nearest vertex: a tight upper bound
            dv, vi = self.kd.query(p[pi], distance_upper_bound=2.0 * clamp)
            has = dv < np.inf
            d2 = kernels.tri_dist2(self.tree.tris, p[pi[has]], self.vertex_tris[vi[has]])
            return pi[has], np.sqrt(d2.min(1))

        return kernels.distance(self.tree, p, clamp, start)

    def winding(self, points, beta: float = 2.0, free_radius=None, clamp: float = DEFAULT_CLAMP) -> np.ndarray:
        """Generalized winding numbers (N,) float64 of ``points`` (N, 3) in this piece's frame
        (:func:`~trumans_vision.contact.kernels.winding`; ``free_radius`` (N,) optional lower bounds on
        the distances, e.g. :meth:`distance` with ``clamp``, let points of a free grid cell share one
        evaluation)."""
        fr = None if free_radius is None else np.asarray(free_radius, dtype=np.float64)
        return kernels.winding(self.tree, np.asarray(points, dtype=np.float64), beta, fr, clamp)


def scene_pieces(vertices, faces, name: str = "scene", *, leaf_size: int = 8) -> list[MeshPiece]:
    """Split a scene mesh into connected components and build one :class:`MeshPiece` per component,
    named ``f"{name}/{i}"``."""
    return [MeshPiece.build(cv, cf, name=f"{name}/{i}", leaf_size=leaf_size)
            for i, (cv, cf) in enumerate(split_components(vertices, faces))]


def rigid_pose(pose) -> np.ndarray:
    """Check a (4, 4) piece-to-world transform (array or tensor): finite, rotation without scale or
    mirror. Returns it as a float64 array; raises UsageError otherwise."""
    if hasattr(pose, "detach"):
        pose = pose.detach().cpu().numpy()
    T = np.asarray(pose, dtype=np.float64)
    check_shape("pose", T, (4, 4))
    if not np.isfinite(T).all():
        raise UsageError("pose: non-finite rigid transform")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise UsageError("pose: expected a rigid transform (rotation without scale or mirror)")
    return T


def check_poses(poses, n: int) -> list:
    """``poses`` (None or one (4, 4) transform or None per piece) as a list of checked float64 arrays /
    None, length ``n``."""
    if poses is not None and len(poses) != n:
        raise UsageError(f"poses: expected {n} transforms (one per piece), got {len(poses)}")
    return [None] * n if poses is None else [None if T is None else rigid_pose(T) for T in poses]


def signed_distances(points, pieces: Sequence[MeshPiece], poses: Sequence | None = None, *,
                     clamp: float = DEFAULT_CLAMP, beta: float = 2.0, threads: int | None = None) -> np.ndarray:
    """Clamped signed distances (N,) float32 metres from ``points`` (N, 3) (world frame) to ``pieces``.

    ``poses`` optionally gives one (4, 4) piece-to-world rigid transform (or None = identity) per
    piece. Negative = inside some piece (its winding number > 0.5), values in [-clamp, clamp].
    ``threads``: worker threads over fixed chunks of the points (default 1).
    """
    p = np.asarray(points, dtype=np.float64)
    check_shape("points", p, (None, 3))
    poses = check_poses(poses, len(pieces))
    workers = _WORKERS if threads is None else max(1, int(threads))
    if workers > 1 and len(p) >= 2048:
        # fixed split of the points (same input, same split, same result); numpy releases the GIL
        parts = np.array_split(np.arange(len(p)), workers)
        out = list(_pool(workers).map(lambda idx: kernels.signed(p[idx], pieces, poses, clamp, beta), parts))
        return np.concatenate(out).astype(np.float32)
    return kernels.signed(p, pieces, poses, clamp, beta).astype(np.float32)


_WORKERS = 1  # measured: 2 threads over point chunks gave no speed-up on the 2-core machine (GIL, busy cores)
_POOLS: dict = {}


def _pool(n: int):
    from concurrent.futures import ThreadPoolExecutor

    if n not in _POOLS:
        _POOLS[n] = ThreadPoolExecutor(max_workers=n, thread_name_prefix="contact")
    return _POOLS[n]


def contact_labels(signed, threshold: float = DEFAULT_THRESHOLD) -> np.ndarray:
    """Per-vertex contact labels (...,) float32 0/1 from signed distances: ``signed < threshold``."""
    return (np.asarray(signed) < threshold).astype(np.float32)


def pack_labels(labels) -> np.ndarray:
    """Bit-pack 0/1 labels (T, V) -> (T, ceil(V / 8)) uint8 (numpy ``packbits``, big-endian bits)."""
    return np.packbits(np.asarray(labels) > 0.5, axis=-1)


def unpack_labels(bits, num_vertices: int) -> np.ndarray:
    """Inverse of :func:`pack_labels`: (T, ceil(V / 8)) uint8 -> (T, V) float32 0/1."""
    return np.unpackbits(np.asarray(bits, dtype=np.uint8), axis=-1, count=num_vertices).astype(np.float32)
