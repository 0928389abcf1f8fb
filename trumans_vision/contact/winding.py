"""Exact generalized winding numbers and point-triangle distances (vectorized numpy, float64).

The winding number of a closed, outward-oriented mesh is 1 inside and 0 outside; an inward-facing
shell (a room seen from inside) gives -1 in the room, i.e. free space. Each triangle contributes its
signed solid angle / (4 pi), computed with the van Oosterom-Strackee formula::

    tan(Omega / 2) = det[a b c] / (|a||b||c| + (a.b)|c| + (b.c)|a| + (c.a)|b|)

with ``a, b, c`` the triangle's corners relative to the query point. These are the exact building
blocks; :mod:`trumans_vision.contact.sdf` accelerates them with a bounding-volume hierarchy.

Example::

    >>> import numpy as np
    >>> v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    >>> f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> winding_number(np.array([[0.1, 0.1, 0.1], [2.0, 2.0, 2.0]]), v, f).round(6)
    array([1., 0.])
"""

from __future__ import annotations

import numpy as np

from .._checks import check_shape

__all__ = ["triangle_solid_angles", "winding_number", "point_triangle_distance"]

_FOUR_PI = 4.0 * np.pi


def triangle_solid_angles(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Signed solid angles (...,) of triangles whose corners relative to the query point are ``a, b, c``
    (each (..., 3), metres). Positive when the query point sees the triangle's back (the side its
    counter-clockwise normal points away from), so a closed outward mesh sums to 4 pi inside."""
    la = np.sqrt(np.einsum("...i,...i->...", a, a))
    lb = np.sqrt(np.einsum("...i,...i->...", b, b))
    lc = np.sqrt(np.einsum("...i,...i->...", c, c))
    det = np.einsum("...i,...i->...", a, np.cross(b, c))
    den = (la * lb * lc + np.einsum("...i,...i->...", a, b) * lc
           + np.einsum("...i,...i->...", b, c) * la + np.einsum("...i,...i->...", c, a) * lb)
    return 2.0 * np.arctan2(det, den)


def winding_number(points, vertices, faces, *, chunk: int = 2_000_000) -> np.ndarray:
    """Exact generalized winding numbers (N,) float64 of ``points`` (N, 3) w.r.t. the triangle mesh
    (``vertices`` (V, 3), ``faces`` (F, 3) int), brute force over all point-triangle pairs in chunks
    of about ``chunk`` pairs. Reference implementation; use :class:`~trumans_vision.contact.sdf.MeshPiece`
    for speed."""
    p = np.asarray(points, dtype=np.float64)
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    check_shape("points", p, (None, 3))
    check_shape("vertices", v, (None, 3))
    check_shape("faces", f, (None, 3))
    tri = v[f]  # (F, 3, 3)
    out = np.zeros(len(p))
    step = max(1, chunk // max(1, len(f)))
    for s in range(0, len(p), step):
        q = p[s:s + step, None, None, :]  # (n, 1, 1, 3)
        rel = tri[None] - q  # (n, F, 3, 3)
        out[s:s + step] = triangle_solid_angles(rel[..., 0, :], rel[..., 1, :], rel[..., 2, :]).sum(1)
    return out / _FOUR_PI


def _segment_dist2(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    ap = p - a
    den = np.einsum("...i,...i->...", ab, ab)
    t = np.clip(np.einsum("...i,...i->...", ap, ab) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    d = ap - t[..., None] * ab
    return np.einsum("...i,...i->...", d, d)


def point_triangle_distance(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance (...,) from points (..., 3) to triangles (..., 3, 3) (broadcasting).

    The projection onto the triangle's plane is used when it falls inside the triangle; otherwise the
    distance to the nearest of the three edges. Degenerate triangles reduce to their edges.
    """
    p = np.asarray(points, dtype=np.float64)
    v0, v1, v2 = tri[..., 0, :], tri[..., 1, :], tri[..., 2, :]
    e0, e1, e2 = v1 - v0, v2 - v1, v0 - v2
    n = np.cross(e0, -e2)
    nn = np.einsum("...i,...i->...", n, n)
    s0 = np.einsum("...i,...i->...", np.cross(e0, p - v0), n)
    s1 = np.einsum("...i,...i->...", np.cross(e1, p - v1), n)
    s2 = np.einsum("...i,...i->...", np.cross(e2, p - v2), n)
    inside = (s0 >= 0) & (s1 >= 0) & (s2 >= 0) & (nn > 1e-30)
    plane = np.einsum("...i,...i->...", p - v0, n) ** 2 / np.where(nn > 1e-30, nn, 1.0)
    edge = np.minimum(np.minimum(_segment_dist2(p, v0, v1), _segment_dist2(p, v1, v2)), _segment_dist2(p, v2, v0))
    return np.sqrt(np.where(inside, plane, edge))
