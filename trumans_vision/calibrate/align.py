"""How well one frame's geometric edges, drawn with given intrinsics, lie on its video frame's edges.

:func:`frame_alignment` maps the frame's geometric edge points (normalised coordinates, see
:mod:`.edges`) with ``K`` and measures the *agreement*: the fraction of those inside the image that lie
within ``tol`` pixels of a video edge running along them (oriented chamfer matching when the video edges
carry per-orientation distance transforms, ``video_edges(..., oriented=True)``; one-sided, as in the
calibration: texture edges in the video do not count against anything). It then searches the focal scale
``s`` (about the principal point) and pixel shift ``(du, dv)`` that align best (least mean truncated
distance): ``u' = s (u - cx) + cx + du``. The score is the agreement under ``K`` relative to the best
agreement: 1 when ``K`` is as good as any nearby camera, small when a rescaled or shifted camera explains
the video much better. Blurry or sparse video edges lower both agreements alike, so the ratio judges the
intrinsics, not the video's sharpness.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .edges import GeometryEdges, VideoEdges, orientation_bin
from .fit import _inside

__all__ = ["Alignment", "frame_alignment", "MIN_POINTS", "MIN_BEST_AGREEMENT"]

MIN_POINTS = 50
"""Fewer geometric edge points inside the image than this: no score (nothing to judge by)."""
MIN_BEST_AGREEMENT = 0.25
"""When even the best camera puts fewer than this fraction of the points on video edges the video does not
show the geometry well enough to judge: no score."""


@dataclass
class Alignment:
    """One frame's edge agreement. ``score`` in [0, 1] or None (too few points / no usable video edges);
    ``agreement`` under K and ``best_agreement`` under the best ``scale`` and ``shift`` (du, dv) pixels;
    ``points`` / ``best_points`` (N, 2) pixel positions of the inside geometric edge points under K and
    under the best camera; ``count``: how many points were inside."""

    score: float | None
    agreement: float
    best_agreement: float
    scale: float
    shift: tuple[float, float]
    points: np.ndarray
    best_points: np.ndarray
    count: int


def _warp(uv: np.ndarray, s: float, du: float, dv: float, c: np.ndarray) -> np.ndarray:
    return (uv - c) * s + c + np.array([du, dv])


def _lookup_binned(dts: np.ndarray, b: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear look-up of the (B, H, W) distance transforms at continuous pixels uv (N, 2), point i in
    transform b[i]."""
    _, H, W = dts.shape
    x = np.clip(uv[:, 0] - 0.5, 0, W - 1.000001)
    y = np.clip(uv[:, 1] - 0.5, 0, H - 1.000001)
    x0, y0 = x.astype(np.int64), y.astype(np.int64)
    ax, ay = x - x0, y - y0
    x1, y1 = np.minimum(x0 + 1, W - 1), np.minimum(y0 + 1, H - 1)
    return ((dts[b, y0, x0] * (1 - ax) + dts[b, y0, x1] * ax) * (1 - ay)
            + (dts[b, y1, x0] * (1 - ax) + dts[b, y1, x1] * ax) * ay)


def frame_alignment(geometry: GeometryEdges, video: VideoEdges, K, *, tol: float = 1.5, tau: float = 10.0,
                    scale_range: tuple[float, float] = (0.67, 1.5), max_shift: float = 16.0,
                    max_points: int = 800) -> Alignment:
    """The :class:`Alignment` of ``geometry`` (normalised edge points) drawn with ``K`` (3, 3) on ``video``.

    Search: focal scales log-spaced 2 % apart over ``scale_range`` (no shift), then shifts 4 px apart up to
    ``max_shift`` pixels at that scale, then three joint grids around the best (+-2 steps of 1, 0.5,
    0.25 % in scale, +-1 step of 2, 1, 0.5 px in each shift); each candidate
    costs the mean distance (truncated at ``tau`` px) of up to ``max_points`` of the points inside under ``K``
    to the video edges along them; a point the candidate moves out of the image costs ``tau / 2`` (about
    what an unmatched point costs: a zoom that merely drops the points it cannot explain gains nothing,
    while a real zoom-in, which loses the image border, still wins).

    The agreements weight each point by how far it moves off its own edge line when the focal length
    changes, ``min(1, |n . (u - c)| / (W / 4))`` (an edge through the principal point slides along itself
    and cannot tell focal lengths apart); they count the points inside under the camera judged.
    """
    K = np.asarray(K, np.float64)
    size = video.size
    uv = np.stack([geometry.points[:, 0] * K[0, 0] + K[0, 2], geometry.points[:, 1] * K[1, 1] + K[1, 2]], 1)
    c = K[:2, 2]
    ins = _inside(uv, size)
    pts = uv[ins]
    n = len(pts)
    nrm = geometry.normals[ins] / np.array([K[0, 0], K[1, 1]])          # pixel-space normals (scale-free)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    if video.oriented is not None:  # oriented chamfer: each point looks only at edges running along it
        dts, bins = video.oriented, orientation_bin(nrm)
    else:
        dts, bins = video.dt[None], np.zeros(n, np.int64)
    empty = Alignment(None, float("nan"), float("nan"), float("nan"), (float("nan"), float("nan")), pts, pts, n)
    if n < MIN_POINTS:
        return empty
    step = max(1, n // max_points)
    sub, sub_bins = pts[::step], bins[::step]

    def dist(q, b):
        """Distance to the nearest video edge running along each point's edge (bilinear), per point."""
        return _lookup_binned(dts, b, q)

    def cost(s, du, dv):
        """Mean truncated distance of the points; one moved out of the image costs tau."""
        q = _warp(sub, s, du, dv, c)
        ok = _inside(q, size)
        if ok.sum() < MIN_POINTS:
            return np.inf
        d = np.full(len(q), 0.5 * tau)
        d[ok] = np.minimum(dist(q[ok], sub_bins[ok]), tau)
        return float(d.mean())

    # a point's weight: how far it moves off its own edge line when the focal length changes (edges through
    # the principal point slide along themselves and cannot tell focal lengths apart)
    weight = np.minimum(1.0, np.abs((nrm * (pts - c)).sum(1)) / (0.25 * size[1]))

    def agreement(q):
        """Weighted fraction of the points inside under K that lie within tol of a video edge under this
        camera."""
        ok = _inside(q, size)
        hit = dist(q[ok], bins[ok]) <= tol
        return float((weight[ok] * hit).sum() / max(weight[ok].sum(), 1e-12))

    scales = np.exp(np.arange(np.log(scale_range[0]), np.log(scale_range[1]) + 1e-9, 0.02))
    s = float(min(scales, key=lambda x: cost(x, 0.0, 0.0)))
    shifts = np.arange(-max_shift, max_shift + 0.5, 4.0)
    best = min(((cost(s, du, dv), s, du, dv) for du in shifts for dv in shifts), key=lambda t: t[0])
    for ds_step, d_step in ((0.01, 2.0), (0.005, 1.0), (0.0025, 0.5)):  # local grids, finer each time
        _, s0, du0, dv0 = best
        for ds in (-2 * ds_step, -ds_step, 0.0, ds_step, 2 * ds_step):
            for du in (-d_step, 0.0, d_step):
                for dv in (-d_step, 0.0, d_step):
                    cst = cost(s0 * np.exp(ds), du0 + du, dv0 + dv)
                    if cst < best[0]:
                        best = (cst, s0 * np.exp(ds), du0 + du, dv0 + dv)
    _, s, du, dv = best
    at_k = agreement(pts)
    best_uv = _warp(pts, s, du, dv, c)
    at_best = max(agreement(best_uv), at_k)
    bp = best_uv[_inside(best_uv, size)]
    if at_best < MIN_BEST_AGREEMENT:
        return Alignment(None, at_k, at_best, float(s), (float(du), float(dv)), pts, bp, n)
    return Alignment(float(min(1.0, at_k / at_best)), at_k, at_best, float(s), (float(du), float(dv)), pts, bp, n)
