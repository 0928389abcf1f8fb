"""Signed distances from body vertices to scene pieces, and the per-vertex contact labels built on them.

Length (~590 lines, over the ~500 guide): the BVH build, the distance query, the winding-number
query and the label packing share one private node layout; splitting them would export it.

One definition everywhere (ARCHITECTURE.md, "Contact labels"): ``distance`` = unsigned distance to
the nearest surface over all pieces; a point is *inside* when the generalized winding number of ONE
piece exceeds 0.5 there (each piece alone, never the merged soup, never ray parity: an inward-facing
room shell has winding -1 in the room, which is free space). Signed distance = ``-distance`` inside,
``+distance`` outside; label = signed < threshold (default 0.02 m; the paper never published its
threshold). Stored values are clamped to [-clamp, clamp] (default 0.1 m) so any threshold below the
clamp can be re-applied later.

A *piece* is one closed mesh: one posed object, or one connected component of the scene mesh
(:func:`split_components`). Each :class:`MeshPiece` holds a bounding-volume hierarchy in its own
(object) frame; a posed object is queried by moving the points into that frame with the inverse of
its rigid pose, so the tree is built once per mesh, not once per frame.

Acceleration (exact where it matters):

* distance: a vectorized breadth-first walk down the tree keeps, per point, an upper bound (distance
  to a vertex of a visited node, capped at ``clamp``) and drops nodes whose box is farther; exact
  point-triangle distances are computed only in the surviving leaves. Points farther than ``clamp``
  from every surface get exactly ``clamp`` (they need no exact value).
* winding number: exact van Oosterom-Strackee solid angles in leaves near the point, the dipole
  (first-order) far-field term of a node when the point is more than ``beta`` node radii away
  (Barill et al. 2018, "Fast winding numbers"); points outside a piece's bounding box have winding 0.
  The winding number is constant on any ball free of the surface, so one representative per grid
  cell whose free ball (known distance, or a coarse cell set: at least 0.2 / 0.4 / 0.8 m away) covers
  the cell gives the value of every point in that cell: exact reuse, not an approximation.
* small pieces (points x triangles below ``_BRUTE_PAIRS``) skip the tree: all triangles at once.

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
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .._checks import UsageError, check_shape

__all__ = [
    "DEFAULT_THRESHOLD", "DEFAULT_CLAMP", "MeshPiece", "split_components", "scene_pieces",
    "signed_distances", "contact_labels", "pack_labels", "unpack_labels", "box_mesh", "sphere_mesh",
]

DEFAULT_THRESHOLD = 0.02  # metres
DEFAULT_CLAMP = 0.1  # metres
_BRUTE_PAIRS = 60_000  # point-triangle pairs below which a piece is evaluated without its tree
_FOUR_PI = 4.0 * np.pi


@dataclass
class MeshPiece:
    """One closed triangle mesh with its bounding-volume hierarchy, in its own frame.

    ``vertices`` (V, 3) float64 metres, ``faces`` (F, 3) int64. Build with :meth:`build`.
    ``nodes``: per-node arrays (children stored after their parent): ``lo``/``hi`` (M, 3) boxes,
    ``center`` (M, 3) area-weighted centroids, ``radius`` (M,) bounding radius about ``center``,
    ``area_vec`` (M, 3) summed vector areas (dipole moments), ``left``/``right`` (M,) children (-1 at
    leaves), ``leaf`` (M,) leaf row or -1. ``leaf_tris`` (L, S) triangle rows per leaf, padded with the
    far degenerate row F of ``tris`` (per-triangle component arrays). ``vertex_tris`` (V, 8) some
    triangles around each vertex; ``kd`` a KD-tree over the vertices; ``near_keys`` the sorted keys of
    the grid cells (size ``1.5 * cell_clamp``) within one cell of the surface; ``far_keys`` the same
    for the radii ``cell_clamp * 2, 4, 8`` (a point outside such a set is at least that far away).
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    nodes: dict = field(repr=False, default_factory=dict)
    tris: dict = field(repr=False, default_factory=dict)
    leaf_tris: np.ndarray = field(repr=False, default=None)
    vertex_tris: np.ndarray = field(repr=False, default=None)
    kd: cKDTree | None = field(repr=False, default=None)
    near_keys: np.ndarray = field(repr=False, default=None)
    cell_clamp: float = DEFAULT_CLAMP
    far_keys: list = field(repr=False, default_factory=list)

    @classmethod
    def build(cls, vertices, faces, name: str = "", *, leaf_size: int = 8, max_leaf_extent: float = 0.25,
              cell_clamp: float = DEFAULT_CLAMP) -> MeshPiece:
        """Build the acceleration structures for a mesh (``vertices`` (V, 3) m, ``faces`` (F, 3), F >= 1).

        Nodes split at the centroid median of their longest axis until they hold at most
        ``leaf_size`` triangles and (unless single) span at most ``max_leaf_extent`` metres, so a few
        big room triangles still get tight leaf boxes. ``cell_clamp`` is the largest clamp for which
        the near-surface cell filter is used.
        """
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
        tri = v[f]
        nodes, leaf_tris = _build_tree(tri, leaf_size, max_leaf_extent)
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
        return cls(name, v, f, nodes, _tri_arrays(tri), leaf_tris, vertex_tris, cKDTree(v),
                   _near_cells(tri, 1.5 * cell_clamp), float(cell_clamp),
                   [(cell_clamp * m, _near_cells(tri, 1.5 * cell_clamp * m)) for m in (2, 4, 8)])

    @property
    def num_triangles(self) -> int:
        return len(self.faces)

    def _near(self, p: np.ndarray, clamp: float) -> np.ndarray:
        """Indices of the points that may lie within ``clamp`` of the surface (a superset)."""
        lo, hi = self.nodes["lo"][0], self.nodes["hi"][0]
        gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        idx = np.nonzero(np.einsum("ij,ij->i", gap, gap) <= clamp * clamp)[0]
        if clamp <= self.cell_clamp and len(idx):
            keys = _cell_keys(p[idx], 1.5 * self.cell_clamp)
            pos = np.minimum(np.searchsorted(self.near_keys, keys), len(self.near_keys) - 1)
            idx = idx[self.near_keys[pos] == keys]
        return idx

    def distance(self, points: np.ndarray, clamp: float = DEFAULT_CLAMP) -> np.ndarray:
        """Unsigned distance (N,) float64 from ``points`` (N, 3) (this piece's frame) to the surface,
        exact below ``clamp`` and equal to ``clamp`` for points farther than that."""
        p = np.asarray(points, dtype=np.float64)
        ub = np.full(len(p), float(clamp))
        pi = self._near(p, clamp)
        if not len(pi):
            return ub
        # a tight upper bound: exact distance to the triangles around the nearest vertex
        if len(pi) * self.num_triangles <= _BRUTE_PAIRS:  # small piece: all triangles at once, no tree walk
            ub[pi] = np.minimum(ub[pi], np.sqrt(_tri_dist2(self.tris, p[pi], None).min(1)))
            return ub
        dv, vi = self.kd.query(p[pi], distance_upper_bound=2.0 * clamp)
        has = dv < np.inf
        d0 = np.sqrt(_tri_dist2(self.tris, p[pi[has]], self.vertex_tris[vi[has]]).min(1))
        ub[pi[has]] = np.minimum(ub[pi[has]], d0)
        nd = self.nodes
        lo, hi, kids, leaf = nd["lo"], nd["hi"], nd["kids"], nd["leaf"]
        ni = np.zeros(len(pi), dtype=np.int64)
        leaf_p, leaf_l = [], []
        while len(pi):
            q = p[pi]
            gap = np.maximum(np.maximum(lo[ni] - q, q - hi[ni]), 0.0)
            keep = np.einsum("ij,ij->i", gap, gap) < ub[pi] ** 2
            pi, ni = pi[keep], ni[keep]
            lf = leaf[ni]
            at_leaf = lf >= 0
            leaf_p.append(pi[at_leaf])
            leaf_l.append(lf[at_leaf])
            inner = ~at_leaf
            pi, ni = _expand(pi[inner], ni[inner], kids)
        lp, ll = np.concatenate(leaf_p + [pi]), np.concatenate(leaf_l + [pi])
        if len(lp):
            dist = np.sqrt(_tri_dist2(self.tris, p[lp], self.leaf_tris[ll]).min(1))
            np.minimum.at(ub, lp, dist)
        return ub

    def winding(self, points: np.ndarray, beta: float = 2.0, free_radius: np.ndarray | None = None,
                clamp: float = DEFAULT_CLAMP) -> np.ndarray:
        """Generalized winding numbers (N,) float64 of ``points`` (N, 3) in this piece's frame: exact
        solid angles near the surface, dipole far field beyond ``beta`` node radii, 0 outside the box.

        ``free_radius`` (N,), optional: a lower bound on each point's distance to this piece (e.g.
        :meth:`distance` with ``clamp``). The winding number is constant on any ball free of the
        surface, so points sharing a grid cell with a point whose free ball covers the cell reuse its
        value (exact, not an approximation); only the remaining points are evaluated.
        """
        p = np.asarray(points, dtype=np.float64)
        lo, hi = self.nodes["lo"][0], self.nodes["hi"][0]
        w = np.zeros(len(p))
        eps = 1e-9
        todo = np.nonzero(np.all((p >= lo - eps) & (p <= hi + eps), axis=1))[0]
        if free_radius is None or not len(todo):
            w[todo] = self._winding_eval(p[todo], beta)
            return w
        r = np.asarray(free_radius, dtype=np.float64).copy()
        if clamp <= self.cell_clamp:  # raise the lower bound of far points with the coarse cell sets
            q = p[todo]
            for radius, keys in self.far_keys:
                ck = _cell_keys(q, 1.5 * radius)
                pos = np.minimum(np.searchsorted(keys, ck), len(keys) - 1)
                far = keys[pos] != ck
                r[todo[far]] = np.maximum(r[todo[far]], radius)
                if not far.any():
                    break
        radii = [m * self.cell_clamp for m in (8, 4, 2)] if clamp <= self.cell_clamp else []
        for rad in radii + [clamp, clamp / 2, clamp / 4]:
            if len(todo) < 64:
                break
            s = rad / np.sqrt(3.0)  # a cell's diagonal = the free radius asked of its representative
            keys = _cell_keys(p[todo], s)
            cand = r[todo] >= rad
            if not cand.any():
                continue
            rk, first = np.unique(keys[cand], return_index=True)
            reps = todo[np.nonzero(cand)[0][first]]
            w[reps] = self._winding_eval(p[reps], beta)
            pos = np.minimum(np.searchsorted(rk, keys), len(rk) - 1)
            hit = rk[pos] == keys
            w[todo[hit]] = w[reps[pos[hit]]]
            todo = todo[~hit]
        w[todo] = self._winding_eval(p[todo], beta)
        return w

    def _winding_eval(self, p: np.ndarray, beta: float) -> np.ndarray:
        nd = self.nodes
        w = np.zeros(len(p))
        if not len(p):
            return w
        if len(p) * self.num_triangles <= _BRUTE_PAIRS:  # small piece: exact over all triangles
            return _tri_solid(self.tris, p, None).sum(1) / _FOUR_PI
        center, radius, avec = nd["center"], nd["radius"], nd["area_vec"]
        kids, leaf = nd["kids"], nd["leaf"]
        pi = np.arange(len(p))
        ni = np.zeros(len(p), dtype=np.int64)
        leaf_p, leaf_l = [], []
        while len(pi):
            d = center[ni] - p[pi]
            r2 = np.einsum("ij,ij->i", d, d)
            far = r2 > (beta * radius[ni]) ** 2
            if far.any():
                fr2 = r2[far]
                w += np.bincount(pi[far], np.einsum("ij,ij->i", avec[ni[far]], d[far]) / (fr2 * np.sqrt(fr2)),
                                 minlength=len(p))
            lf = leaf[ni]
            at_leaf = (~far) & (lf >= 0)
            leaf_p.append(pi[at_leaf])
            leaf_l.append(lf[at_leaf])
            inner = (~far) & (lf < 0)
            pi, ni = _expand(pi[inner], ni[inner], kids)
        lp, ll = np.concatenate(leaf_p), np.concatenate(leaf_l)
        if len(lp):
            w += np.bincount(lp, _tri_solid(self.tris, p[lp], self.leaf_tris[ll]).sum(1), minlength=len(p))
        return w / _FOUR_PI


def _build_tree(tri: np.ndarray, leaf_size: int, max_leaf_extent: float) -> tuple[dict, np.ndarray]:
    cent = tri.mean(1)
    tmin_all, tmax_all = tri.min(1), tri.max(1)
    order = np.arange(len(tri))
    starts, ends, lefts, rights = [0], [len(tri)], [-1], [-1]
    stack = [0]
    while stack:
        node = stack.pop()
        s, e = starts[node], ends[node]
        idx = order[s:e]
        if e - s == 1:
            continue
        if e - s <= leaf_size and (tmax_all[idx].max(0) - tmin_all[idx].min(0)).max() <= max_leaf_extent:
            continue
        c = cent[idx]
        axis = int(np.argmax(c.max(0) - c.min(0)))
        mid = (e - s) // 2
        order[s:e] = idx[np.argpartition(c[:, axis], mid)]
        for a, b in ((s, s + mid), (s + mid, e)):
            starts.append(a)
            ends.append(b)
            lefts.append(-1)
            rights.append(-1)
            stack.append(len(starts) - 1)
        lefts[node], rights[node] = len(starts) - 2, len(starts) - 1
    st, en = np.array(starts), np.array(ends)
    left, right = np.array(lefts), np.array(rights)
    tri_o = tri[order]
    avec = 0.5 * np.cross(tri_o[:, 1] - tri_o[:, 0], tri_o[:, 2] - tri_o[:, 0])
    area = np.linalg.norm(avec, axis=1)
    tc = tri_o.mean(1)
    cs_avec = np.vstack([np.zeros(3), np.cumsum(avec, 0)])
    cs_area = np.concatenate([[0.0], np.cumsum(area)])
    cs_ac = np.vstack([np.zeros(3), np.cumsum(area[:, None] * tc, 0)])
    cs_c = np.vstack([np.zeros(3), np.cumsum(tc, 0)])
    a_sum = cs_area[en] - cs_area[st]
    plain = (cs_c[en] - cs_c[st]) / (en - st)[:, None]
    center = np.where(a_sum[:, None] > 1e-20, (cs_ac[en] - cs_ac[st]) / np.maximum(a_sum, 1e-20)[:, None], plain)
    m = len(st)
    lo = np.empty((m, 3))
    hi = np.empty((m, 3))
    tmin, tmax = tri_o.min(1), tri_o.max(1)
    is_leaf = left < 0
    for node in range(m - 1, -1, -1):
        if is_leaf[node]:
            lo[node] = tmin[st[node]:en[node]].min(0)
            hi[node] = tmax[st[node]:en[node]].max(0)
        else:
            lo[node] = np.minimum(lo[left[node]], lo[right[node]])
            hi[node] = np.maximum(hi[left[node]], hi[right[node]])
    radius = np.linalg.norm(np.maximum(np.abs(hi - center), np.abs(lo - center)), axis=1)
    leaf_nodes = np.nonzero(is_leaf)[0]
    leaf = np.full(m, -1)
    leaf[leaf_nodes] = np.arange(len(leaf_nodes))
    size = int((en - st)[leaf_nodes].max())
    slot = st[leaf_nodes, None] + np.arange(size)[None]
    leaf_tris = np.where(slot < en[leaf_nodes, None], order[np.minimum(slot, len(tri) - 1)], len(tri))
    nodes = {"lo": lo, "hi": hi, "center": center, "radius": radius, "area_vec": cs_avec[en] - cs_avec[st],
             "left": left, "right": right, "leaf": leaf, "kids": _grandchildren(left, right)}
    return nodes, leaf_tris


def _grandchildren(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(M, 4) descendants two levels down (a leaf child stands for itself), -1 padded: the walks
    expand two levels per step, halving their number of numpy passes."""
    kids = np.full((len(left), 4), -1, dtype=np.int64)
    inner = left >= 0
    for j, c in enumerate((left, right)):
        cc = np.where(inner, c, 0)
        c_leaf = left[cc] < 0
        kids[:, 2 * j] = np.where(inner, np.where(c_leaf, cc, left[cc]), -1)
        kids[:, 2 * j + 1] = np.where(inner & ~c_leaf, right[cc], -1)
    return kids


def _expand(pi: np.ndarray, ni: np.ndarray, kids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(point, node) pairs -> (point, grandchild) pairs."""
    k = kids[ni]
    ok = k >= 0
    return np.broadcast_to(pi[:, None], k.shape)[ok], k[ok]


def _tri_arrays(tri: np.ndarray) -> dict:
    """Per-triangle component arrays (F + 1,) with a far degenerate padding row F."""
    padded = np.concatenate([tri, np.full((1, 3, 3), 1e6)], 0)
    v0 = padded[:, 0]
    e0 = padded[:, 1] - v0
    e1 = padded[:, 2] - v0
    a = (e0 * e0).sum(-1)
    b = (e0 * e1).sum(-1)
    c = (e1 * e1).sum(-1)
    det = a * c - b * b
    ok = det > 1e-30 * np.maximum(a * c, 1e-300)
    out = {f"x{k}{j}": np.ascontiguousarray(padded[:, k, j]) for k in range(3) for j in range(3)}
    out.update({f"e0{j}": np.ascontiguousarray(e0[:, j]) for j in range(3)})
    out.update({f"e1{j}": np.ascontiguousarray(e1[:, j]) for j in range(3)})
    ff = a - 2 * b + c
    inv = lambda x: 1.0 / np.maximum(x, 1e-30)  # noqa: E731
    out.update(a=a, b=b, c=c, ff=ff, inv_a=inv(a), inv_c=inv(c), inv_ff=inv(ff),
               inv_det=np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0), ok=ok)
    return out


def _take(t: dict, idx: np.ndarray | None):
    """Gather per-triangle arrays at ``idx`` (P, S), or all real triangles as (1, F) views when None."""
    if idx is None:
        return lambda k: t[k][None, :-1]
    return lambda k: t[k][idx]


def _tri_dist2(t: dict, p: np.ndarray, idx: np.ndarray | None) -> np.ndarray:
    """Squared exact distances (P, S) from points ``p`` (P, 3) to triangles ``idx`` (P, S) of ``t``
    (``idx=None``: every triangle, (P, F)).

    From the scalar products of ``w = p - v0`` with ``e0 = v1 - v0``, ``e1 = v2 - v0``: the plane
    projection when it falls inside the triangle, else the nearest of the three edges."""
    g = _take(t, idx)
    wx = p[:, 0, None] - g("x00")
    wy = p[:, 1, None] - g("x01")
    wz = p[:, 2, None] - g("x02")
    d = wx * g("e00") + wy * g("e01") + wz * g("e02")
    e = wx * g("e10") + wy * g("e11") + wz * g("e12")
    ww = wx * wx + wy * wy + wz * wz
    a, b, c = g("a"), g("b"), g("c")
    inv_det = g("inv_det")
    s = (c * d - b * e) * inv_det
    u = (a * e - b * d) * inv_det
    inside = g("ok") & (s >= 0) & (u >= 0) & (s + u <= 1)
    plane = ww - 2 * s * d - 2 * u * e + s * s * a + 2 * s * u * b + u * u * c
    t0 = np.minimum(np.maximum(d * g("inv_a"), 0.0), 1.0)
    best = ww - t0 * (2 * d - t0 * a)
    t1 = np.minimum(np.maximum(e * g("inv_c"), 0.0), 1.0)
    best = np.minimum(best, ww - t1 * (2 * e - t1 * c))
    ff = g("ff")
    dot = e - d - b + a
    t2 = np.minimum(np.maximum(dot * g("inv_ff"), 0.0), 1.0)
    best = np.minimum(best, ww - 2 * d + a - t2 * (2 * dot - t2 * ff))
    return np.maximum(np.where(inside, plane, best), 0.0)


def _tri_solid(t: dict, p: np.ndarray, idx: np.ndarray | None) -> np.ndarray:
    """Signed solid angles (P, S) of triangles ``idx`` (P, S) seen from points ``p`` (P, 3)
    (van Oosterom-Strackee)."""
    px, py, pz = p[:, 0, None], p[:, 1, None], p[:, 2, None]
    g = _take(t, idx)
    ax, ay, az = g("x00") - px, g("x01") - py, g("x02") - pz
    bx, by, bz = g("x10") - px, g("x11") - py, g("x12") - pz
    cx, cy, cz = g("x20") - px, g("x21") - py, g("x22") - pz
    la = np.sqrt(ax * ax + ay * ay + az * az)
    lb = np.sqrt(bx * bx + by * by + bz * bz)
    lc = np.sqrt(cx * cx + cy * cy + cz * cz)
    det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
    den = (la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (bx * cx + by * cy + bz * cz) * la
           + (cx * ax + cy * ay + cz * az) * lb)
    return 2.0 * np.arctan2(det, den)


_KEY_OFFSET = 1 << 20


def _cell_keys(p: np.ndarray, size: float) -> np.ndarray:
    """One int64 key per point for the grid cell of edge ``size`` metres that contains it."""
    c = np.floor(p / size).astype(np.int64) + _KEY_OFFSET
    return (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]


def _near_cells(tri: np.ndarray, size: float) -> np.ndarray:
    """Sorted keys of the cells (edge ``size``) within one cell of a surface sample; samples lie at most
    ``size / 3`` from any surface point, so every point within ``size / 1.5`` of the surface is in one."""
    longest = np.sqrt(np.max([((tri[:, i] - tri[:, (i + 1) % 3]) ** 2).sum(1) for i in range(3)], axis=0))
    k = np.clip(np.ceil(longest / (size / 3.0)).astype(np.int64), 1, 512)
    samples = [tri.mean(1)]
    for kk in np.unique(k):
        sel = tri[k == kk]
        i, j = np.meshgrid(np.arange(kk + 1), np.arange(kk + 1), indexing="ij")
        m = (i + j) <= kk
        bary = np.stack([i[m], j[m]], 1) / kk  # weights of corners 1 and 2
        w0 = 1.0 - bary.sum(1)
        pts = (w0[None, :, None] * sel[:, None, 0] + bary[None, :, 0, None] * sel[:, None, 1]
               + bary[None, :, 1, None] * sel[:, None, 2])
        samples.append(pts.reshape(-1, 3))
    keys = np.unique(_cell_keys(np.concatenate(samples), size))
    offs = np.array([(dx << 42) + (dy << 21) + dz for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)])
    return np.unique((keys[:, None] + offs[None]).reshape(-1))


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


def scene_pieces(vertices, faces, name: str = "scene", *, leaf_size: int = 8) -> list[MeshPiece]:
    """Split a scene mesh into connected components and build one :class:`MeshPiece` per component,
    named ``f"{name}/{i}"``."""
    return [MeshPiece.build(cv, cf, name=f"{name}/{i}", leaf_size=leaf_size)
            for i, (cv, cf) in enumerate(split_components(vertices, faces))]


def _rigid_pose(pose) -> np.ndarray:
    """Check a (4, 4) piece-to-world transform: finite, rotation without scale or mirror."""
    T = np.asarray(pose, dtype=np.float64)
    check_shape("pose", T, (4, 4))
    if not np.isfinite(T).all():
        raise UsageError("pose: non-finite rigid transform")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise UsageError("pose: expected a rigid transform (rotation without scale or mirror)")
    return T


def signed_distances(points, pieces: Sequence[MeshPiece], poses: Sequence | None = None, *,
                     clamp: float = DEFAULT_CLAMP, beta: float = 2.0, threads: int | None = None) -> np.ndarray:
    """Clamped signed distances (N,) float32 metres from ``points`` (N, 3) (world frame) to ``pieces``.

    ``poses`` optionally gives one (4, 4) piece-to-world rigid transform (or None = identity) per
    piece. Negative = inside some piece (its winding number > 0.5), values in [-clamp, clamp].
    ``threads``: worker threads over fixed chunks of the points (default 1).
    """
    p = np.asarray(points, dtype=np.float64)
    check_shape("points", p, (None, 3))
    if poses is not None and len(poses) != len(pieces):
        raise UsageError(f"poses: expected {len(pieces)} transforms (one per piece), got {len(poses)}")
    poses = [None] * len(pieces) if poses is None else [None if T is None else _rigid_pose(T) for T in poses]
    workers = _WORKERS if threads is None else max(1, int(threads))
    if workers > 1 and len(p) >= 2048:
        # fixed split of the points (same input, same split, same result); numpy releases the GIL
        parts = np.array_split(np.arange(len(p)), workers)
        out = list(_pool(workers).map(lambda idx: _signed(p[idx], pieces, poses, clamp, beta), parts))
        return np.concatenate(out)
    return _signed(p, pieces, poses, clamp, beta)


def _signed(p, pieces, poses, clamp, beta) -> np.ndarray:
    dist = np.full(len(p), float(clamp))
    inside = np.zeros(len(p), dtype=bool)
    for piece, T in zip(pieces, poses):
        q = p if T is None else (p - T[:3, 3]) @ T[:3, :3]  # R^T (p - t) for row vectors
        dk = piece.distance(q, clamp)
        dist = np.minimum(dist, dk)
        inside |= piece.winding(q, beta, free_radius=dk, clamp=clamp) > 0.5
    return np.where(inside, -dist, dist).astype(np.float32)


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
