"""The bounding-volume hierarchy of one contact piece: its public array layout, built once per mesh on the
host (numpy) and moved to a torch device as the same fields (:meth:`PieceTree.to`).

The queries on it (:mod:`trumans_vision.contact.kernels`) read exactly these fields, on either library.
Nodes split at the centroid median of their longest axis; children are stored after their parent, so a
reverse sweep over the rows is a bottom-up pass.

Example::

    >>> from trumans_vision.contact.meshes import box_mesh
    >>> v, f = box_mesh([0, 0, 0], [1, 1, 1])
    >>> tree = PieceTree.build(v[f])
    >>> tree.num_triangles, tree.lo[0].tolist(), tree.hi[0].tolist(), tree.leaf_tris.shape
    (12, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0], (12, 1))
    >>> tree.to("cpu").kids.dtype
    torch.int64
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from . import kernels
from .kernels import cell_keys, triangle_fields

__all__ = ["PieceTree"]


@dataclass
class PieceTree:
    """One closed mesh's tree, in the piece's own frame (float64 metres, int64 indices; numpy arrays on
    the host, or torch tensors on one device after :meth:`to`).

    Nodes (M rows, root 0): ``lo``/``hi`` (M, 3) boxes, ``center`` (M, 3) area-weighted centroids,
    ``radius`` (M,) bounding radius about ``center``, ``area_vec`` (M, 3) summed vector areas (dipole
    moments), ``left``/``right`` (M,) children (-1 at leaves), ``kids`` (M, 4) the descendants two levels
    down (a leaf child stands for itself; -1 padded), ``leaf`` (M,) leaf row or -1, ``rep`` (M, 3) one
    surface point of each node (corner 0 of the first triangle of its leftmost leaf).
    Leaves: ``leaf_tris`` (L, S) triangle rows per leaf, padded with row F. Triangles: ``tris``, a dict of
    the :data:`~trumans_vision.contact.kernels.TRI_FIELDS` arrays (F + 1,), row F a far degenerate padding
    triangle.
    Cells: ``near_keys`` the sorted keys (:func:`~trumans_vision.contact.kernels.cell_keys`) of the grid
    cells of edge ``1.5 * cell_clamp`` within one cell of the surface; ``far_keys`` [(radius, keys)] the
    same for the radii ``cell_clamp * 2, 4, 8`` (a point outside such a set is at least that far away).
    """

    num_triangles: int
    lo: object
    hi: object
    center: object
    radius: object
    area_vec: object
    left: object
    right: object
    kids: object
    leaf: object
    rep: object
    leaf_tris: object
    tris: dict
    near_keys: object
    far_keys: list
    cell_clamp: float

    @classmethod
    def build(cls, tri: np.ndarray, *, leaf_size: int = 8, max_leaf_extent: float = 0.25,
              cell_clamp: float = 0.1) -> PieceTree:
        """The tree of the triangles ``tri`` (F, 3, 3) float64 metres, F >= 1 (numpy arrays).

        Nodes split until they hold at most ``leaf_size`` triangles and (unless single) span at most
        ``max_leaf_extent`` metres, so a few big room triangles still get tight leaf boxes.
        ``cell_clamp`` is the largest clamp for which the near-surface cell filter is used."""
        nodes, leaf_tris = _build_nodes(tri, leaf_size, max_leaf_extent)
        tris = triangle_fields(tri)
        rep_tri = np.zeros(len(nodes["leaf"]), np.int64)
        is_leaf = nodes["leaf"] >= 0
        rep_tri[is_leaf] = leaf_tris[nodes["leaf"][is_leaf], 0]
        for node in range(len(rep_tri) - 1, -1, -1):  # children are stored after their parent
            if not is_leaf[node]:
                rep_tri[node] = rep_tri[nodes["left"][node]]
        rep = np.stack([tris["x00"], tris["x01"], tris["x02"]], 1)[rep_tri]
        far = [(cell_clamp * m, _near_cells(tri, 1.5 * cell_clamp * m)) for m in (2, 4, 8)]
        return cls(len(tri), rep=rep, leaf_tris=leaf_tris, tris=tris, near_keys=_near_cells(tri, 1.5 * cell_clamp),
                   far_keys=far, cell_clamp=float(cell_clamp), **nodes)

    def to(self, device) -> PieceTree:
        """The same fields as torch tensors on ``device`` (float64 / int64 / bool)."""
        import torch

        def t(a):
            return torch.as_tensor(np.ascontiguousarray(a), device=device)

        out = {f.name: getattr(self, f.name) for f in fields(self)}
        for k, v in out.items():
            if isinstance(v, np.ndarray):
                out[k] = t(v)
        out["tris"] = {k: t(v) for k, v in self.tris.items()}
        out["far_keys"] = [(r, t(keys)) for r, keys in self.far_keys]
        return PieceTree(**out)

    def distance(self, points, clamp: float = 0.1, bound=None):
        """:func:`~trumans_vision.contact.kernels.distance` of ``points`` (N, 3) float64 (numpy or torch,
        like the tree) in this tree's frame: (N,) float64, exact below ``clamp``, ``clamp`` beyond."""
        return kernels.distance(self, points, clamp, bound)

    def winding(self, points, beta: float = 2.0, free_radius=None, clamp: float | None = None):
        """:func:`~trumans_vision.contact.kernels.winding` numbers (N,) float64 of ``points`` (N, 3)."""
        return kernels.winding(self, points, beta, free_radius, clamp)


def _build_nodes(tri: np.ndarray, leaf_size: int, max_leaf_extent: float) -> tuple[dict, np.ndarray]:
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
    expand two levels per step, halving their number of passes."""
    kids = np.full((len(left), 4), -1, dtype=np.int64)
    inner = left >= 0
    for j, c in enumerate((left, right)):
        cc = np.where(inner, c, 0)
        c_leaf = left[cc] < 0
        kids[:, 2 * j] = np.where(inner, np.where(c_leaf, cc, left[cc]), -1)
        kids[:, 2 * j + 1] = np.where(inner & ~c_leaf, right[cc], -1)
    return kids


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
    keys = np.unique(cell_keys(np.concatenate(samples), size))
    offs = np.array([(dx << 42) + (dy << 21) + dz for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)])
    return np.unique((keys[:, None] + offs[None]).reshape(-1))
