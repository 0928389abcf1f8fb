"""The signed-distance and winding-number arithmetic of the contact labels, written once for numpy arrays
(the CPU job) and torch tensors (any device).

Every function here takes a :class:`~trumans_vision.contact.tree.PieceTree` (host arrays or device
tensors, see :meth:`~trumans_vision.contact.tree.PieceTree.to`) and query points of the same kind, and
runs the same float64 arithmetic on either; the handful of operations whose spelling differs between
the two libraries (scatter-min, bincount, nonzero, unique-first, gathers) go through
:func:`~trumans_vision.contact.array_ops.ops`.

* distance: a breadth-first walk down the tree keeps, per point, an upper bound (``clamp``, then a
  caller's start bound when given, else the distance to one surface point of every visited node) and
  drops nodes whose box is farther; exact point-triangle distances are computed only in the surviving
  leaves. Points farther than ``clamp`` from every surface get exactly ``clamp``.
* winding number: exact van Oosterom-Strackee solid angles in leaves near the point, the dipole
  (first-order) far-field term of a node when the point is more than ``beta`` node radii away
  (Barill et al. 2018, "Fast winding numbers"); 0 outside the piece's box. The winding number is
  constant on any ball free of the surface, so one representative per grid cell whose free ball (known
  distance, or a coarse cell set: at least 2 / 4 / 8 x ``cell_clamp`` away) covers the cell gives the
  value of every point in that cell: exact reuse, not an approximation.
* small pieces (points x triangles up to :data:`BRUTE_PAIRS`) skip the tree: all triangles at once.

On CUDA the scatter sums use atomic adds, so winding numbers may differ in the last bits run to run
(the inside decision only where the winding number is 0.5 to rounding, i.e. on the surface).

Example (the same call on host arrays and on a tree moved to a torch device)::

    >>> import numpy as np, torch
    >>> from trumans_vision.contact.meshes import box_mesh
    >>> from trumans_vision.contact.tree import PieceTree
    >>> v, f = box_mesh([0, 0, 0], [1, 1, 1])
    >>> tree = PieceTree.build(v[f])
    >>> p = np.array([[0.5, 0.5, 1.05], [0.5, 0.5, 0.97]])
    >>> distance(tree, p, 0.1).round(6), winding(tree, p).round(6)
    (array([0.05, 0.03]), array([0., 1.]))
    >>> signed(torch.as_tensor(p), [tree.to("cpu")], [None], 0.1).numpy().round(6)
    array([ 0.05, -0.03])
"""

from __future__ import annotations

import math

import numpy as np

from .array_ops import ops

__all__ = ["BRUTE_PAIRS", "KEY_OFFSET", "TRI_FIELDS", "triangle_fields", "cell_keys", "tri_dist2", "tri_solid",
           "near", "distance", "winding", "signed"]

BRUTE_PAIRS = 60_000  # point-triangle pairs up to which a piece is evaluated without its tree
KEY_OFFSET = 1 << 20  # cell coordinates are shifted by this to stay non-negative in 21 bits
_FOUR_PI = 4.0 * math.pi

TRI_FIELDS = ("x00", "x01", "x02", "x10", "x11", "x12", "x20", "x21", "x22", "e00", "e01", "e02", "e10", "e11",
              "e12", "a", "b", "c", "ff", "inv_a", "inv_c", "inv_ff", "inv_det", "ok")
"""Per-triangle fields of :attr:`~trumans_vision.contact.tree.PieceTree.tris`: corner ``k`` coordinate
``j`` (``xkj``), edges ``e0 = v1 - v0``, ``e1 = v2 - v0`` (``e0j``, ``e1j``), ``a = e0.e0``, ``b = e0.e1``,
``c = e1.e1``, ``ff = a - 2b + c`` (the third edge squared), their clamped reciprocals, ``inv_det = 1 /
(ac - b^2)`` (0 for a degenerate triangle) and ``ok`` (bool: not degenerate)."""


def triangle_fields(tri: np.ndarray) -> dict:
    """The :data:`TRI_FIELDS` arrays (F + 1,) float64 (``ok`` bool) of the triangles ``tri`` (F, 3, 3) float64
    metres (numpy), with a far degenerate padding row F."""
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
    return {k: out[k] for k in TRI_FIELDS}


def cell_keys(p, size: float):
    """One int64 key (N,) per point of ``p`` (N, 3) for the grid cell of edge ``size`` metres holding it."""
    c = ops(p).floor_int(p / size) + KEY_OFFSET
    return (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]


def _fields(tris: dict, idx):
    """Getter of the per-triangle fields at ``idx`` (P, S), or of all real triangles as (1, F) when None."""
    if idx is None:
        return lambda k: tris[k][None, :-1]
    take = ops(idx).take
    return lambda k: take(tris[k], idx)


def tri_dist2(tris: dict, p, idx):
    """Squared exact distances (P, S) from points ``p`` (P, 3) to the triangles ``idx`` (P, S) of ``tris``
    (``idx=None``: every triangle, (P, F)); ``tris`` holds the fields of :data:`TRI_FIELDS`.

    From the scalar products of ``w = p - v0`` with ``e0 = v1 - v0``, ``e1 = v2 - v0``: the plane
    projection when it falls inside the triangle, else the nearest of the three edges."""
    o, g = ops(p), _fields(tris, idx)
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
    t0 = o.clip(d * g("inv_a"), 0.0, 1.0)
    best = ww - t0 * (2 * d - t0 * a)
    t1 = o.clip(e * g("inv_c"), 0.0, 1.0)
    best = o.minimum(best, ww - t1 * (2 * e - t1 * c))
    ff = g("ff")
    dot = e - d - b + a
    t2 = o.clip(dot * g("inv_ff"), 0.0, 1.0)
    best = o.minimum(best, ww - 2 * d + a - t2 * (2 * dot - t2 * ff))
    return o.clip(o.where(inside, plane, best), 0.0, None)


def tri_solid(tris: dict, p, idx):
    """Signed solid angles (P, S) of the triangles ``idx`` (P, S) of ``tris`` (``None``: all, (P, F)) seen
    from points ``p`` (P, 3), van Oosterom-Strackee: ``tan(O / 2) = det[a b c] / (|a||b||c| + (a.b)|c| +
    (b.c)|a| + (c.a)|b|)`` with the corners ``a, b, c`` relative to the point."""
    o, g = ops(p), _fields(tris, idx)
    px, py, pz = p[:, 0, None], p[:, 1, None], p[:, 2, None]
    ax, ay, az = g("x00") - px, g("x01") - py, g("x02") - pz
    bx, by, bz = g("x10") - px, g("x11") - py, g("x12") - pz
    cx, cy, cz = g("x20") - px, g("x21") - py, g("x22") - pz
    la = o.sqrt(ax * ax + ay * ay + az * az)
    lb = o.sqrt(bx * bx + by * by + bz * bz)
    lc = o.sqrt(cx * cx + cy * cy + cz * cz)
    det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
    den = (la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (bx * cx + by * cy + bz * cz) * la
           + (cx * ax + cy * ay + cz * az) * lb)
    return 2.0 * o.atan2(det, den)


def _dot3(a, b):
    """Row-wise dot products (N,) of (N, 3) arrays, summed left to right (the same bits on either library)."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def _expand(o, pi, ni, kids):
    """(point, node) pairs -> (point, grandchild) pairs (``kids`` (M, 4), -1 padded)."""
    k = o.take(kids, ni)
    ok = k >= 0
    return o.repeat_rows(pi, k.shape)[ok], k[ok]


def _in_cells(o, keys, sorted_keys):
    """(N,) bool: which ``keys`` occur in the sorted ``sorted_keys``."""
    pos = o.clip_max(o.searchsorted(sorted_keys, keys), len(sorted_keys) - 1)
    return sorted_keys[pos] == keys


def near(tree, p, clamp: float):
    """Indices of the points of ``p`` (N, 3) that may lie within ``clamp`` of the surface (a superset)."""
    o = ops(p)
    gap = o.clip(o.maximum(tree.lo[0] - p, p - tree.hi[0]), 0.0, None)
    idx = o.nonzero(_dot3(gap, gap) <= clamp * clamp)
    if clamp <= tree.cell_clamp and len(idx):
        idx = idx[_in_cells(o, cell_keys(p[idx], 1.5 * tree.cell_clamp), tree.near_keys)]
    return idx


def distance(tree, p, clamp: float, bound=None):
    """Unsigned distances (N,) float64 from ``p`` (N, 3) float64 (the tree's frame) to the surface, exact
    below ``clamp`` and equal to ``clamp`` for points farther than that.

    ``bound``, optional: ``f(pi) -> (rows, values)`` upper bounds for some of the near points ``pi``
    (e.g. the triangles around the nearest vertex, from a host KD-tree); it only speeds the walk up."""
    o = ops(p)
    ub = o.full(len(p), clamp, p)
    pi = near(tree, p, clamp)
    if not len(pi):
        return ub
    if len(pi) * tree.num_triangles <= BRUTE_PAIRS:  # small piece: all triangles at once, no tree walk
        ub[pi] = o.minimum(ub[pi], o.sqrt(o.amin(tri_dist2(tree.tris, p[pi], None), 1)))
        return ub
    if bound is not None:
        rows, values = bound(pi)
        ub[rows] = o.minimum(ub[rows], values)
    lo, hi, kids, leaf, rep = tree.lo, tree.hi, tree.kids, tree.leaf, tree.rep
    ni = pi * 0
    leaf_p, leaf_l = [], []
    while len(pi):
        q = o.take(p, pi)
        if bound is None:  # a surface point of the node bounds the distance from above
            dr = q - o.take(rep, ni)
            o.scatter_min_(ub, pi, o.sqrt(_dot3(dr, dr)))
        gap = o.clip(o.maximum(o.take(lo, ni) - q, q - o.take(hi, ni)), 0.0, None)
        bnd = o.take(ub, pi)
        keep = _dot3(gap, gap) < bnd * bnd
        pi, ni = pi[keep], ni[keep]
        lf = o.take(leaf, ni)
        at_leaf = lf >= 0
        leaf_p.append(pi[at_leaf])
        leaf_l.append(lf[at_leaf])
        pi, ni = _expand(o, pi[~at_leaf], ni[~at_leaf], kids)
    lp, ll = o.cat(leaf_p), o.cat(leaf_l)
    if len(lp):
        o.scatter_min_(ub, lp, o.sqrt(o.amin(tri_dist2(tree.tris, o.take(p, lp), o.take(tree.leaf_tris, ll)), 1)))
    return ub


def winding(tree, p, beta: float = 2.0, free_radius=None, clamp: float | None = None):
    """Generalized winding numbers (N,) float64 of ``p`` (N, 3) float64 in the tree's frame: exact solid
    angles near the surface, dipole far field beyond ``beta`` node radii, 0 outside the box.

    ``free_radius`` (N,), optional: a lower bound on each point's distance to the surface (e.g.
    :func:`distance` with ``clamp``). Points sharing a grid cell with a point whose free ball covers the
    cell reuse its value (exact: the winding number is constant on a ball free of the surface); only the
    remaining points are evaluated. ``clamp`` (default ``tree.cell_clamp``) is the clamp ``free_radius``
    was computed with; the coarse cell sets are used only when it is at most ``tree.cell_clamp``."""
    o = ops(p)
    clamp = tree.cell_clamp if clamp is None else float(clamp)
    w = o.full(len(p), 0.0, p)
    eps = 1e-9
    todo = o.nonzero(((p >= tree.lo[0] - eps) & (p <= tree.hi[0] + eps)).all(1))
    if free_radius is None or not len(todo):
        w[todo] = _winding_eval(o, tree, o.take(p, todo), beta)
        return w
    r = o.copy(free_radius)
    coarse = clamp <= tree.cell_clamp
    if coarse:  # raise the lower bound of far points with the coarse cell sets
        q = o.take(p, todo)
        for radius, keys in tree.far_keys:
            far = ~_in_cells(o, cell_keys(q, 1.5 * radius), keys)
            r[todo[far]] = o.clip(r[todo[far]], radius, None)
            if not bool(far.any()):
                break
    radii = [m * tree.cell_clamp for m in (8, 4, 2)] if coarse else []
    for rad in radii + [clamp, clamp / 2, clamp / 4]:
        if len(todo) < 64:
            break
        keys = cell_keys(o.take(p, todo), rad / math.sqrt(3.0))  # a cell's diagonal = the radius asked
        cand = o.take(r, todo) >= rad
        if not bool(cand.any()):
            continue
        rk, first = o.unique_first(keys[cand])
        reps = todo[o.nonzero(cand)[first]]
        w[reps] = _winding_eval(o, tree, o.take(p, reps), beta)
        pos = o.clip_max(o.searchsorted(rk, keys), len(rk) - 1)
        hit = rk[pos] == keys
        w[todo[hit]] = w[reps[pos[hit]]]
        todo = todo[~hit]
    w[todo] = _winding_eval(o, tree, o.take(p, todo), beta)
    return w


def _winding_eval(o, tree, p, beta: float):
    """Winding numbers (P,) of every point of ``p`` (P, 3) by the tree walk (no reuse)."""
    n = len(p)
    if not n:
        return o.full(0, 0.0, p)
    if n * tree.num_triangles <= BRUTE_PAIRS:  # small piece: exact over all triangles
        return tri_solid(tree.tris, p, None).sum(1) / _FOUR_PI
    w = o.full(n, 0.0, p)
    pi = o.arange(n, p)
    ni = pi * 0
    leaf_p, leaf_l = [], []
    while len(pi):
        d = o.take(tree.center, ni) - o.take(p, pi)
        r2 = _dot3(d, d)
        far = r2 > (beta * o.take(tree.radius, ni)) ** 2
        if bool(far.any()):
            fr2 = r2[far]
            w = w + o.scatter_sum(pi[far], _dot3(o.take(tree.area_vec, ni[far]), d[far]) / (fr2 * o.sqrt(fr2)), n)
        lf = o.take(tree.leaf, ni)
        at_leaf = (~far) & (lf >= 0)
        leaf_p.append(pi[at_leaf])
        leaf_l.append(lf[at_leaf])
        inner = (~far) & (lf < 0)
        pi, ni = _expand(o, pi[inner], ni[inner], tree.kids)
    lp, ll = o.cat(leaf_p), o.cat(leaf_l)
    if len(lp):
        w = w + o.scatter_sum(lp, tri_solid(tree.tris, o.take(p, lp), o.take(tree.leaf_tris, ll)).sum(1), n)
    return w / _FOUR_PI


def signed(p, pieces, poses, clamp: float, beta: float = 2.0):
    """Signed distances (N,) float64 in [-clamp, clamp] metres of ``p`` (N, 3) float64 (world frame) to
    ``pieces``: objects with the methods ``distance(q, clamp)`` and ``winding(q, beta, free_radius,
    clamp)`` over this module (host :class:`~trumans_vision.contact.sdf.MeshPiece`, or
    :class:`~trumans_vision.contact.tree.PieceTree` of ``p``'s library). ``poses``: one checked (4, 4)
    piece-to-world rigid transform of ``p``'s library, or None, per piece. The contact definition
    (ARCHITECTURE.md, "Contact labels"): distance to the nearest surface of all pieces, negative where
    the winding number of one piece exceeds 0.5."""
    o = ops(p)
    dist = o.full(len(p), clamp, p)
    inside = dist < 0  # all False
    for piece, T in zip(pieces, poses):
        q = p if T is None else (p - T[:3, 3]) @ T[:3, :3]  # R^T (p - t) for row vectors
        dk = piece.distance(q, clamp)
        dist = o.minimum(dist, dk)
        inside |= piece.winding(q, beta, dk, clamp) > 0.5  # cheap where q is outside the piece's box
    return o.where(inside, -dist, dist)
