"""Signed distances and generalized winding numbers in torch, on any device (the GPU path of the job's contact).

The same definition and the same trees as :mod:`trumans_vision.contact.sdf` (a :class:`MeshPiece` is
moved to a device once with :func:`device_piece`), evaluated with torch ops in float64:

* distance: the breadth-first walk down the piece's tree, its upper bound per point tightened by the
  distance to one surface point of every visited node (the numpy path uses a KD-tree for that start
  bound; torch has none), exact point-triangle distances in the surviving leaves; farther than ``clamp``
  -> exactly ``clamp``. The exact minimum is the same triangle distance, so values agree with the numpy
  path to rounding (1e-12 m; bit-identical on the CPU in practice).
* winding number: exact van Oosterom-Strackee solid angles near the point, the dipole far field beyond
  ``beta`` node radii (Barill et al. 2018), 0 outside the piece's box; evaluated for every point that is
  not already inside an earlier piece (the numpy path reuses one representative per free grid cell
  instead, which gives the same inside/outside decision).

Tolerance against :func:`~trumans_vision.contact.sdf.signed_distances`: equal to 1e-6 m wherever the sign
agrees; the sign can only differ where the winding number is 0.5 to rounding, i.e. on the surface (|d| <
1e-6 m). On CUDA the leaf sums use atomic adds, so winding numbers may differ in the last bits run to run.

Example::

    >>> import numpy as np, torch
    >>> from trumans_vision.contact.sdf import MeshPiece, box_mesh
    >>> cube = MeshPiece.build(*box_mesh([0, 0, 0], [1, 1, 1]))
    >>> p = torch.tensor([[0.5, 0.5, 0.99], [0.5, 0.5, 1.05]], dtype=torch.float64)
    >>> signed_distances_torch(p, [device_piece(cube, "cpu")]).numpy().round(4)
    array([-0.01,  0.05], dtype=float32)
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from .._checks import UsageError, check_shape
from .sdf import _BRUTE_PAIRS, _KEY_OFFSET, DEFAULT_CLAMP, MeshPiece

__all__ = ["TorchPiece", "device_piece", "signed_distances_torch"]

_FIELDS = ("x00", "x01", "x02", "x10", "x11", "x12", "x20", "x21", "x22", "e00", "e01", "e02", "e10", "e11",
           "e12", "a", "b", "c", "ff", "inv_a", "inv_c", "inv_ff", "inv_det", "ok")
_COL = {k: i for i, k in enumerate(_FIELDS)}


@dataclass
class TorchPiece:
    """A :class:`MeshPiece`'s tree and triangles as float64 / int64 tensors on one device.

    ``tris`` (F + 1, 24): the per-triangle fields of ``_FIELDS`` (row F: the far padding triangle);
    ``lo``/``hi``/``center`` (M, 3), ``radius`` (M,), ``area_vec`` (M, 3), ``kids`` (M, 4), ``leaf`` (M,),
    ``rep`` (M, 3) one surface point (a triangle corner) per node, ``leaf_tris`` (L, S), ``near_keys``
    sorted cell keys, ``cell_clamp`` as in the numpy piece.
    """

    name: str
    num_triangles: int
    tris: torch.Tensor
    lo: torch.Tensor
    hi: torch.Tensor
    center: torch.Tensor
    radius: torch.Tensor
    area_vec: torch.Tensor
    kids: torch.Tensor
    leaf: torch.Tensor
    rep: torch.Tensor
    leaf_tris: torch.Tensor
    near_keys: torch.Tensor
    cell_clamp: float

    @property
    def corners(self) -> torch.Tensor:
        """(F + 1, 9) the corner coordinates alone (the columns the solid angles read), contiguous."""
        if getattr(self, "_corners", None) is None:
            self._corners = self.tris[:, :9].contiguous()
        return self._corners

    @classmethod
    def from_piece(cls, piece: MeshPiece, device) -> TorchPiece:
        nd = piece.nodes
        leaf = nd["leaf"]
        tris = np.stack([np.asarray(piece.tris[k], np.float64) for k in _FIELDS], 1)
        # one surface point per node: a corner of the first triangle of its leftmost leaf
        rep_tri = np.zeros(len(leaf), np.int64)
        is_leaf = leaf >= 0
        rep_tri[is_leaf] = piece.leaf_tris[leaf[is_leaf], 0]
        for node in range(len(leaf) - 1, -1, -1):      # children are stored after their parent
            if not is_leaf[node]:
                rep_tri[node] = rep_tri[nd["left"][node]]
        rep = tris[rep_tri][:, 0:3]
        t = lambda a, dt=torch.float64: torch.as_tensor(np.ascontiguousarray(a), dtype=dt, device=device)  # noqa: E731
        return cls(piece.name, piece.num_triangles, t(tris), t(nd["lo"]), t(nd["hi"]), t(nd["center"]),
                   t(nd["radius"]), t(nd["area_vec"]), t(nd["kids"], torch.int64), t(leaf, torch.int64), t(rep),
                   t(piece.leaf_tris, torch.int64), t(piece.near_keys, torch.int64), float(piece.cell_clamp))

    # ------------------------------------------------------------------------------------- distance
    def _near(self, p: torch.Tensor, clamp: float) -> torch.Tensor:
        gap = torch.clamp(torch.maximum(self.lo[0] - p, p - self.hi[0]), min=0.0)
        idx = torch.nonzero((gap * gap).sum(1) <= clamp * clamp).view(-1)
        if clamp <= self.cell_clamp and idx.numel():
            keys = _cell_keys(p.index_select(0, idx), 1.5 * self.cell_clamp)
            pos = torch.searchsorted(self.near_keys, keys).clamp(max=self.near_keys.numel() - 1)
            idx = idx[self.near_keys[pos] == keys]
        return idx

    def distance(self, p: torch.Tensor, clamp: float = DEFAULT_CLAMP) -> torch.Tensor:
        """Unsigned distance (N,) float64 from ``p`` (N, 3) float64 (this piece's frame), exact below
        ``clamp`` and equal to ``clamp`` beyond."""
        ub = torch.full((p.shape[0],), float(clamp), dtype=torch.float64, device=p.device)
        pi = self._near(p, clamp)
        if not pi.numel():
            return ub
        if pi.numel() * self.num_triangles <= _BRUTE_PAIRS:
            d2 = _tri_dist2(self.tris[:-1], p.index_select(0, pi), None)
            ub[pi] = torch.minimum(ub[pi], torch.sqrt(d2.min(1).values))
            return ub
        ni = torch.zeros_like(pi)
        leaf_p, leaf_l = [], []
        while pi.numel():
            q = p.index_select(0, pi)
            dr = q - self.rep.index_select(0, ni)                 # a surface point: an upper bound
            ub.scatter_reduce_(0, pi, torch.sqrt((dr * dr).sum(1)), "amin")
            gap = torch.clamp(torch.maximum(self.lo.index_select(0, ni) - q, q - self.hi.index_select(0, ni)),
                              min=0.0)
            bound = ub.index_select(0, pi)
            keep = (gap * gap).sum(1) < bound * bound
            pi, ni = pi[keep], ni[keep]
            lf = self.leaf.index_select(0, ni)
            at_leaf = lf >= 0
            leaf_p.append(pi[at_leaf])
            leaf_l.append(lf[at_leaf])
            pi, ni = _expand(pi[~at_leaf], ni[~at_leaf], self.kids)
        lp, ll = torch.cat(leaf_p), torch.cat(leaf_l)
        if lp.numel():
            d2 = _tri_dist2(self.tris, p.index_select(0, lp), self.leaf_tris.index_select(0, ll))
            ub.scatter_reduce_(0, lp, torch.sqrt(d2.min(1).values), "amin")
        return ub

    # -------------------------------------------------------------------------------------- winding
    def winding(self, p: torch.Tensor, beta: float = 2.0) -> torch.Tensor:
        """Generalized winding numbers (N,) float64 of ``p`` (N, 3) float64 in this piece's frame."""
        w = torch.zeros(p.shape[0], dtype=torch.float64, device=p.device)
        eps = 1e-9
        inb = ((p >= self.lo[0] - eps) & (p <= self.hi[0] + eps)).all(1)
        todo = torch.nonzero(inb).view(-1)
        if todo.numel():
            w[todo] = self._winding_eval(p.index_select(0, todo), beta)
        return w

    def _winding_eval(self, p: torch.Tensor, beta: float) -> torch.Tensor:
        n = p.shape[0]
        if n * self.num_triangles <= _BRUTE_PAIRS:
            return _tri_solid(self.tris[:-1, :9], p, None).sum(1) / (4.0 * math.pi)
        w = torch.zeros(n, dtype=torch.float64, device=p.device)
        pi = torch.arange(n, device=p.device)
        ni = torch.zeros_like(pi)
        while pi.numel():
            d = self.center.index_select(0, ni) - p.index_select(0, pi)
            r2 = (d * d).sum(1)
            rad = self.radius.index_select(0, ni)
            far = r2 > (beta * rad) ** 2
            if bool(far.any()):
                fr2 = r2[far]
                dip = (self.area_vec.index_select(0, ni[far]) * d[far]).sum(1)
                w.index_add_(0, pi[far], dip / (fr2 * torch.sqrt(fr2)))
            lf = self.leaf.index_select(0, ni)
            at_leaf = (~far) & (lf >= 0)
            if bool(at_leaf.any()):
                lp = pi[at_leaf]
                s = _tri_solid(self.corners, p.index_select(0, lp), self.leaf_tris.index_select(0, lf[at_leaf]))
                w.index_add_(0, lp, s.sum(1))
            inner = (~far) & (lf < 0)
            pi, ni = _expand(pi[inner], ni[inner], self.kids)
        return w / (4.0 * math.pi)


_DEVICE_PIECES: dict = {}


def device_piece(piece: MeshPiece, device) -> TorchPiece:
    """``piece`` on ``device`` (cached per piece object and device, so a job moves each mesh once)."""
    key = (id(piece), str(torch.device(device)))
    hit = _DEVICE_PIECES.get(key)
    if hit is not None and hit[0]() is piece:
        return hit[1]
    tp = TorchPiece.from_piece(piece, device)
    if len(_DEVICE_PIECES) >= 256:
        _DEVICE_PIECES.pop(next(iter(_DEVICE_PIECES)))
    _DEVICE_PIECES[key] = (weakref.ref(piece), tp)
    return tp


def signed_distances_torch(points: torch.Tensor, pieces: Sequence[TorchPiece], poses: Sequence | None = None, *,
                           clamp: float = DEFAULT_CLAMP, beta: float = 2.0) -> torch.Tensor:
    """Clamped signed distances (N,) float32 metres of ``points`` (N, 3) (world frame, any float dtype, on
    the pieces' device) to ``pieces``; ``poses``: one (4, 4) piece-to-world rigid transform (tensor or
    array; None = identity) per piece. Negative = inside some piece (winding number > 0.5)."""
    check_shape("points", points, (None, 3))
    if poses is not None and len(poses) != len(pieces):
        raise UsageError(f"poses: expected {len(pieces)} transforms (one per piece), got {len(poses)}")
    p = points.to(torch.float64)
    dist = torch.full((p.shape[0],), float(clamp), dtype=torch.float64, device=p.device)
    inside = torch.zeros(p.shape[0], dtype=torch.bool, device=p.device)
    for i, piece in enumerate(pieces):
        T = None if poses is None else poses[i]
        if T is None:
            q = p
        else:
            T = torch.as_tensor(T, dtype=torch.float64, device=p.device)
            q = (p - T[:3, 3]) @ T[:3, :3]                                # R^T (p - t) for row vectors
        dist = torch.minimum(dist, piece.distance(q, clamp))
        out = torch.nonzero(~inside).view(-1)
        if out.numel():
            inside[out] |= piece.winding(q.index_select(0, out), beta) > 0.5
    return torch.where(inside, -dist, dist).to(torch.float32)


# ------------------------------------------------------------------------------------------ kernels
def _cell_keys(p: torch.Tensor, size: float) -> torch.Tensor:
    c = torch.floor(p / size).to(torch.int64) + _KEY_OFFSET
    return (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]


def _expand(pi: torch.Tensor, ni: torch.Tensor, kids: torch.Tensor):
    k = kids.index_select(0, ni)
    ok = k >= 0
    return pi[:, None].expand_as(k)[ok], k[ok]


def _gather(tris: torch.Tensor, idx: torch.Tensor | None):
    """Column getter of the triangle fields at ``idx`` (P, S), or of all rows as (1, F) when None."""
    if idx is None:
        return lambda k: tris[:, _COL[k]][None]
    g = tris.index_select(0, idx.reshape(-1)).view(idx.shape + (tris.shape[1],))
    return lambda k: g[..., _COL[k]]


def _tri_dist2(tris: torch.Tensor, p: torch.Tensor, idx: torch.Tensor | None) -> torch.Tensor:
    """Squared exact point-triangle distances (P, S); the arithmetic of ``sdf._tri_dist2``."""
    g = _gather(tris, idx)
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
    inside = (g("ok") != 0) & (s >= 0) & (u >= 0) & (s + u <= 1)
    plane = ww - 2 * s * d - 2 * u * e + s * s * a + 2 * s * u * b + u * u * c
    t0 = torch.clamp(d * g("inv_a"), 0.0, 1.0)
    best = ww - t0 * (2 * d - t0 * a)
    t1 = torch.clamp(e * g("inv_c"), 0.0, 1.0)
    best = torch.minimum(best, ww - t1 * (2 * e - t1 * c))
    ff = g("ff")
    dot = e - d - b + a
    t2 = torch.clamp(dot * g("inv_ff"), 0.0, 1.0)
    best = torch.minimum(best, ww - 2 * d + a - t2 * (2 * dot - t2 * ff))
    return torch.clamp(torch.where(inside, plane, best), min=0.0)


def _tri_solid(tris: torch.Tensor, p: torch.Tensor, idx: torch.Tensor | None) -> torch.Tensor:
    """Signed solid angles (P, S) (van Oosterom-Strackee); the arithmetic of ``sdf._tri_solid``."""
    px, py, pz = p[:, 0, None], p[:, 1, None], p[:, 2, None]
    g = _gather(tris, idx)
    ax, ay, az = g("x00") - px, g("x01") - py, g("x02") - pz
    bx, by, bz = g("x10") - px, g("x11") - py, g("x12") - pz
    cx, cy, cz = g("x20") - px, g("x21") - py, g("x22") - pz
    la = torch.sqrt(ax * ax + ay * ay + az * az)
    lb = torch.sqrt(bx * bx + by * by + bz * bz)
    lc = torch.sqrt(cx * cx + cy * cy + cz * cz)
    det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
    den = (la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (bx * cx + by * cy + bz * cz) * la
           + (cx * ax + cy * ay + cz * az) * lb)
    return 2.0 * torch.atan2(det, den)
