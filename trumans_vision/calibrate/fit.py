"""Fit intrinsics ``theta = (fx, fy, cx, cy)`` (pixels) to edge points: geometric edge points in normalised
image coordinates ``g = (x, y)`` map to pixels as ``u = fx x + cx, v = fy y + cy``; a good ``theta`` puts
them on the video's edges.

Two steps, the second from the first's result:

1. :func:`coarse_search`: a grid over the search box (log-spaced focal lengths 2 % apart, principal points
   on a 9 x 9 grid), scoring each candidate by the mean *truncated, one-sided* distance from the mapped
   geometric edge points to the nearest video edge (the video's distance transform, truncated at ``tau``).
   One-sided: only geometric edges are scored, so texture edges in the video (a checker floor, posters)
   can only give a wrong candidate a few lucky points, never pull the estimate.
2. :func:`icp`: point-to-line least squares. Each mapped geometric point is paired with the nearest
   sub-pixel video edge point within a radius (shrinking to ``radii[-1]``) whose gradient is parallel to
   the geometric edge's normal (within 30 degrees); the residual is the distance along the geometric
   edge's normal ``n . (u(theta) - e)``, linear in theta, solved with Huber weights; pairs are remade
   until theta stops moving.

Square pixels (``fx = fy``) unless ``fixed_aspect=False``. Costs and residuals are in video pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["FitFrames", "FitStats", "map_points", "coarse_search", "icp", "fit_stats"]

MIN_INSIDE = 20
"""A frame whose mapped points fall inside the image fewer times than this costs ``tau`` (no evidence)."""
BORDER = 2.0
"""Mapped points closer than this (pixels) to the image border are not scored."""


@dataclass
class FitFrames:
    """The sampled frames' edges, concatenated for vectorised evaluation.

    points (N, 2) / normals (N, 2): geometric edge points and unit line normals, normalised coordinates;
    frame (N,) int: which frame each point belongs to; dts: per frame the video's distance transform
    (H, W) float32; video_points / video_normals: per frame the sub-pixel video edge points (M, 2) and
    their unit gradients; size (H, W) of the video.
    """

    points: np.ndarray
    normals: np.ndarray
    frame: np.ndarray
    dts: list
    video_points: list
    video_normals: list
    size: tuple[int, int]
    _trees: dict = field(default_factory=dict, repr=False)

    @classmethod
    def from_edges(cls, frames) -> FitFrames:
        """From :class:`~trumans_vision.calibrate.frames.FrameEdges` (all of one video size)."""
        pts = [f.geometry.points for f in frames]
        return cls(np.concatenate(pts) if pts else np.zeros((0, 2)),
                   np.concatenate([f.geometry.normals for f in frames]) if pts else np.zeros((0, 2)),
                   np.concatenate([np.full(len(p), i, np.int64) for i, p in enumerate(pts)]) if pts
                   else np.zeros(0, np.int64),
                   [f.video.dt for f in frames], [f.video.points for f in frames],
                   [f.video.normals for f in frames], frames[0].video.size if frames else (0, 0))

    @property
    def num_frames(self) -> int:
        return len(self.dts)

    def slices(self, idx: np.ndarray | None = None) -> list[slice]:
        """Per frame the slice of ``idx`` (sorted point indices; default all points) holding its points."""
        fr = self.frame if idx is None else self.frame[idx]
        bounds = np.searchsorted(fr, np.arange(self.num_frames + 1))
        return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]

    def subset(self, frames) -> FitFrames:
        """The frames with indices ``frames`` (renumbered 0..k-1)."""
        frames = list(frames)
        sel = np.isin(self.frame, frames)
        remap = np.full(self.num_frames, -1, np.int64)
        remap[frames] = np.arange(len(frames))
        return FitFrames(self.points[sel], self.normals[sel], remap[self.frame[sel]], [self.dts[i] for i in frames],
                         [self.video_points[i] for i in frames], [self.video_normals[i] for i in frames], self.size)

    def tree(self, i: int):
        from scipy.spatial import cKDTree

        if i not in self._trees:
            self._trees[i] = cKDTree(self.video_points[i]) if len(self.video_points[i]) else None
        return self._trees[i]


@dataclass
class FitStats:
    """How well theta explains the edges: per frame the inlier count, the points inside the image and the
    RMS point-to-line residual (px) of the inliers; over all frames the same; ``normal_matrix`` the least
    squares' J^T J at theta (its conditioning says whether the edges pin every parameter down)."""

    inliers: np.ndarray
    inside: np.ndarray
    rms: np.ndarray
    total_inliers: int
    total_inside: int
    residual_px: float
    median_abs_px: float
    normal_matrix: np.ndarray | None = None

    @property
    def inlier_fraction(self) -> float:
        return self.total_inliers / max(1, self.total_inside)


def map_points(points: np.ndarray, theta) -> np.ndarray:
    """(N, 2) normalised points -> (N, 2) pixels under theta = (fx, fy, cx, cy)."""
    fx, fy, cx, cy = theta
    return np.stack([points[:, 0] * fx + cx, points[:, 1] * fy + cy], 1)


def _inside(uv: np.ndarray, size) -> np.ndarray:
    H, W = size
    return (uv[..., 0] >= BORDER) & (uv[..., 0] <= W - BORDER) & (uv[..., 1] >= BORDER) & (uv[..., 1] <= H - BORDER)


def _lookup(dt: np.ndarray, uv: np.ndarray, bilinear: bool) -> np.ndarray:
    """Distance transform at continuous pixel positions (N, 2) (inside the image)."""
    if not bilinear:
        return dt[uv[:, 1].astype(np.int64), uv[:, 0].astype(np.int64)]
    H, W = dt.shape
    x = np.clip(uv[:, 0] - 0.5, 0, W - 1.000001)
    y = np.clip(uv[:, 1] - 0.5, 0, H - 1.000001)
    x0, y0 = x.astype(np.int64), y.astype(np.int64)
    ax, ay = x - x0, y - y0
    x1, y1 = np.minimum(x0 + 1, W - 1), np.minimum(y0 + 1, H - 1)
    return ((dt[y0, x0] * (1 - ax) + dt[y0, x1] * ax) * (1 - ay) + (dt[y1, x0] * (1 - ax) + dt[y1, x1] * ax) * ay)


def _subsample(data: FitFrames, per_frame: int) -> np.ndarray:
    out = []
    for i in range(data.num_frames):
        idx = np.flatnonzero(data.frame == i)
        step = max(1, len(idx) // per_frame)
        out.append(idx[::step][:per_frame])
    return np.concatenate(out) if out else np.zeros(0, np.int64)


def _grid_costs(data: FitFrames, idx: np.ndarray, fs: np.ndarray, cx: float, cy: float, tau: float,
                bilinear: bool) -> np.ndarray:
    """Mean over frames of the per-frame truncated cost, for each focal length ``fs`` (square pixels) at
    principal point (cx, cy); points ``idx`` only."""
    H, W = data.size
    g = data.points[idx]
    cost = np.zeros(len(fs))
    for i, sl in enumerate(data.slices(idx)):
        u = fs[:, None] * g[None, sl, 0] + cx                               # (n_f, n_i)
        v = fs[:, None] * g[None, sl, 1] + cy
        ins = (u >= BORDER) & (u <= W - BORDER) & (v >= BORDER) & (v <= H - BORDER)
        d = np.zeros(u.shape)
        d[ins] = np.minimum(_lookup(data.dts[i], np.stack([u[ins], v[ins]], 1), bilinear), tau)
        n_in = ins.sum(1)
        cost += np.where(n_in >= MIN_INSIDE, d.sum(1) / np.maximum(n_in, 1), tau)
    return cost / max(1, data.num_frames)


def coarse_search(data: FitFrames, focal_range: tuple[float, float], pp_frac: float, *, tau: float = 20.0,
                  per_frame: int = 400, focal_step: float = 0.02, pp_steps: int = 11) -> np.ndarray:
    """The best grid candidate theta (4,) (square pixels) by the mean over frames of the per-frame
    truncated distance (nearest-pixel look-ups; a frame with fewer than :data:`MIN_INSIDE` points inside costs
    ``tau``), ``per_frame`` points of each frame,
    over log-spaced focal lengths ``focal_step`` apart and a ``pp_steps`` x ``pp_steps`` grid of principal
    points within ``pp_frac`` of the image size from the centre. (A finer grid does not help: near the
    optimum the cost is a narrow valley along which focal length and principal point trade; :func:`icp`
    takes it from here.)"""
    H, W = data.size
    f_lo, f_hi = focal_range
    fs = np.exp(np.arange(np.log(f_lo), np.log(f_hi) + focal_step, focal_step))
    step_x = 2 * pp_frac * W / max(1, pp_steps - 1)
    step_y = 2 * pp_frac * H / max(1, pp_steps - 1)
    idx = _subsample(data, per_frame)
    best = (np.inf, None)
    for cx in W / 2.0 + step_x * (np.arange(pp_steps) - (pp_steps - 1) / 2):
        for cy in H / 2.0 + step_y * (np.arange(pp_steps) - (pp_steps - 1) / 2):
            c = _grid_costs(data, idx, fs, cx, cy, tau, False)
            k = int(np.argmin(c))
            if c[k] < best[0]:
                best = (c[k], (fs[k], cx, cy))
    f, cx, cy = best[1]
    return np.array([f, f, cx, cy])


def _pairs(data: FitFrames, theta, radius: float, frames=None, max_angle_deg: float = 30.0):
    """Point pairs under theta: (point index (P,), video point (P, 2), pixel-space unit normal (P, 2),
    inside mask over all points (N,))."""
    uv = map_points(data.points, theta)
    ins = _inside(uv, data.size)
    nrm = data.normals / np.array([theta[0], theta[1]])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    cos_min = np.cos(np.radians(max_angle_deg))
    idx_all, e_all = [], []
    sls = data.slices()
    for i in range(data.num_frames) if frames is None else frames:
        sel = np.flatnonzero(ins[sls[i]]) + sls[i].start
        tree = data.tree(i)
        if tree is None or not len(sel):
            continue
        dist, j = tree.query(uv[sel], k=4, distance_upper_bound=radius)
        ok_any = np.zeros(len(sel), bool)
        pick = np.zeros(len(sel), np.int64)
        for c in range(j.shape[1]):  # the nearest of the four whose gradient is parallel to the edge normal
            jj = j[:, c]
            good = np.isfinite(dist[:, c]) & ~ok_any
            vn = data.video_normals[i][np.minimum(jj, len(data.video_points[i]) - 1)]
            good &= np.abs((vn * nrm[sel]).sum(1)) >= cos_min
            pick[good] = jj[good]
            ok_any |= good
        idx_all.append(sel[ok_any])
        e_all.append(data.video_points[i][pick[ok_any]])
    if not idx_all:
        return np.zeros(0, np.int64), np.zeros((0, 2)), nrm, ins
    return np.concatenate(idx_all), np.concatenate(e_all), nrm, ins


def icp(data: FitFrames, theta, *, radii=(10.0, 6.0, 4.0, 2.5, 1.5), fixed_aspect: bool = True, frames=None,
        huber: float = 0.5, max_iter: int = 12, tol: float = 1e-4) -> tuple[np.ndarray, FitStats]:
    """Point-to-line least squares from ``theta`` (see the module docstring); ``frames``: the frame indices
    to use (default all). Returns (theta (4,), :class:`FitStats` at the last radius)."""
    theta = np.asarray(theta, np.float64).copy()
    for r in radii:
        for _ in range(max_iter):
            idx, e, nrm, ins = _pairs(data, theta, r, frames)
            if len(idx) < 8:
                break
            g, n = data.points[idx], nrm[idx]
            if fixed_aspect:
                J = np.stack([n[:, 0] * g[:, 0] + n[:, 1] * g[:, 1], n[:, 0], n[:, 1]], 1)
            else:
                J = np.stack([n[:, 0] * g[:, 0], n[:, 1] * g[:, 1], n[:, 0], n[:, 1]], 1)
            b = (n * e).sum(1)
            p = _params(theta, fixed_aspect)
            res = J @ p - b
            w = np.minimum(1.0, huber / np.maximum(np.abs(res), 1e-12))
            A = J.T @ (J * w[:, None])
            if np.linalg.cond(A) > 1e12:
                break
            p_new = np.linalg.solve(A, J.T @ (w * b))
            new = _theta(p_new, fixed_aspect)
            step = np.abs(new - theta).max()
            theta = new
            if step < tol:
                break
    return theta, fit_stats(data, theta, radii[-1], frames, fixed_aspect=fixed_aspect)


def _params(theta, fixed_aspect):
    return np.array([theta[0], theta[2], theta[3]]) if fixed_aspect else np.asarray(theta, np.float64).copy()


def _theta(p, fixed_aspect):
    return np.array([p[0], p[0], p[1], p[2]]) if fixed_aspect else np.asarray(p, np.float64).copy()


def fit_stats(data: FitFrames, theta, radius: float, frames=None, *, fixed_aspect: bool = True) -> FitStats:
    """Inliers (pairs within ``radius``), inside counts and residuals under theta, per frame and in all."""
    idx, e, nrm, ins = _pairs(data, theta, radius, frames)
    uv = map_points(data.points[idx], theta)
    res = (nrm[idx] * (uv - e)).sum(1)
    nf = data.num_frames
    fr = data.frame[idx]
    inl = np.bincount(fr, minlength=nf)
    inside = np.bincount(data.frame[ins], minlength=nf)
    if frames is not None:
        keep = np.zeros(nf, bool)
        keep[list(frames)] = True
        inside = np.where(keep, inside, 0)
    rms = np.sqrt(np.bincount(fr, weights=res ** 2, minlength=nf) / np.maximum(inl, 1))
    g, n = data.points[idx], nrm[idx]
    J = (np.stack([n[:, 0] * g[:, 0] + n[:, 1] * g[:, 1], n[:, 0], n[:, 1]], 1) if fixed_aspect
         else np.stack([n[:, 0] * g[:, 0], n[:, 1] * g[:, 1], n[:, 0], n[:, 1]], 1))
    return FitStats(inl, inside, rms, int(len(idx)), int(inside.sum()),
                    float(np.sqrt(np.mean(res ** 2))) if len(res) else float("nan"),
                    float(np.median(np.abs(res))) if len(res) else float("nan"), J.T @ J if len(idx) else None)
