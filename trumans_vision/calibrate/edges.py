"""The two sides of the edge comparison: geometric edges of a rendered frame, image edges of a video frame.

Geometric edges (:func:`geometry_edges`) come from one rasterization of the scene, the objects and the body
(the body only hides what is behind it and is then masked out with a margin: its clothed silhouette in a
real video is not the SMPL-X one). For each pair of neighbouring pixels that see different faces, the
edge between them is computed exactly from the two faces, not taken as the pixel boundary:

* a *crease* (the faces' planes meet between the two pixel centres at an angle above ``crease_deg``, as at
  a room corner, a table edge or where a leg stands on the floor): the image of the planes' intersection
  line, ``m . (x, y, 1) = 0`` with ``m = d_b n_a - d_a n_b`` for planes ``n . X = d``;
* an *occlusion* (the nearer face ends between the two pixel centres, in front of a farther face or of
  nothing): the image of the nearer triangle's edge that crosses the segment between the two centres.

Pairs of one flat surface (coplanar triangles) give no edge; nor do ambiguous pairs. Each edge point is
returned in normalised image coordinates ``(x / z, y / z)`` with the unit normal of its image line there,
so the same points serve every candidate ``K`` of the same camera pose: for ``K`` the point is at
``u = fx x + cx, v = fy y + cy`` (continuous pixels, centres at +0.5).

Image edges (:func:`video_edges`): Canny on the blurred grey frame; the truncated distance transform of
the edge map (for the coarse search and the alignment score) and sub-pixel edge points with their gradient
directions (a parabola through the gradient magnitude across the edge; for the least-squares refinement).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GeometryEdges", "VideoEdges", "geometry_edges", "video_edges", "orientation_bin", "dilate", "CREASE",
           "OCCLUSION", "ORIENTATION_BINS"]

CREASE, OCCLUSION = 1, 2


@dataclass
class GeometryEdges:
    """Exact geometric edge points of one frame: ``points`` (N, 2) float64 normalised image coordinates,
    ``normals`` (N, 2) float64 unit normals of their image lines (normalised coordinates), ``kind`` (N,)
    int8 :data:`CREASE` or :data:`OCCLUSION`."""

    points: np.ndarray
    normals: np.ndarray
    kind: np.ndarray

    def __len__(self) -> int:
        return len(self.points)

    @classmethod
    def empty(cls) -> GeometryEdges:
        return cls(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, np.int8))


ORIENTATION_BINS = 8
"""Edge orientations (gradient direction modulo 180 degrees) are binned this finely for the oriented
distance transforms; an edge counts in its bin and both neighbours (so within about 34 degrees)."""


@dataclass
class VideoEdges:
    """Image edges of one video frame: ``dt`` (H, W) float32 distance in pixels from each pixel centre to
    the nearest edge pixel centre; ``points`` (M, 2) float64 sub-pixel edge points (continuous pixels,
    centres at +0.5); ``normals`` (M, 2) float64 unit image gradient directions; ``edges`` (H, W) bool;
    ``oriented`` (:data:`ORIENTATION_BINS`, H, W) float32 or None: per orientation bin the distance to the
    nearest edge of about that orientation (:func:`orientation_bin`)."""

    dt: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    edges: np.ndarray
    oriented: np.ndarray | None = None

    @property
    def size(self) -> tuple[int, int]:
        return tuple(self.dt.shape)


def dilate(mask: np.ndarray, r: int) -> np.ndarray:
    """(H, W) bool ``mask`` grown by a disc of radius ``r`` px (OpenCV's elliptical kernel)."""
    import cv2

    if r <= 0 or not mask.any():
        return mask
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return cv2.dilate(mask.astype(np.uint8), k).astype(bool)


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


# columns of the per-face table each edge pixel takes (through renderers.interpolate, the one gather)
_ID, _N, _D, _PROJ, _FRONT, _COUNTS = 0, slice(1, 4), 4, slice(5, 11), 11, 12
_COLUMNS = 13


def _face_table(vertices_cam: np.ndarray, faces: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """(F, 13) float64 per face: its id + 1, unit normal (3), plane offset d (n . X = d), projected corners
    (x0, y0, x1, y1, x2, y2) normalised, all corners in front (0/1), counts (0/1)."""
    v = np.asarray(vertices_cam, np.float64)
    tri = v[np.asarray(faces, np.int64)]                                # (F, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    front = (tri[:, :, 2] > 1e-6).all(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        proj = np.where(front[:, None, None], tri[:, :, :2] / tri[:, :, 2:3], 0.0)
    t = np.zeros((len(tri), _COLUMNS))
    t[:, _ID] = np.arange(1, len(tri) + 1)
    t[:, _N] = n
    t[:, _D] = (n * tri[:, 0]).sum(1)
    t[:, _PROJ] = proj.reshape(-1, 6)
    t[:, _FRONT] = front
    t[:, _COUNTS] = np.asarray(counts, bool)
    return t


def geometry_edges(fragments, vertices_cam: np.ndarray, faces: np.ndarray, K: np.ndarray, *,
                   counts: np.ndarray, masked_pixels: np.ndarray | None = None, mask_margin: float = 0.05,
                   crease_deg: float = 30.0) -> GeometryEdges:
    """Exact edge points (see the module docstring) of one rasterized frame.

    Args:
        fragments: the :class:`~trumans_vision.renderers.Fragments` of ``vertices_cam`` (V, 3) camera-frame
            m / ``faces`` (F, 3) rasterized (unbatched) with ``K`` (3, 3).
        counts: (F,) bool, the faces whose edges count (scene and objects).
        masked_pixels: (H, W) bool pixels (the body's) that, dilated by ``mask_margin`` (normalised units,
            i.e. times fx pixels), remove every edge near them; None: nothing masked.
        crease_deg: smallest angle between two face planes that makes a crease.
    """
    import torch

    from trumans_vision.renderers import interpolate

    K = np.asarray(K, np.float64)
    table = torch.from_numpy(_face_table(vertices_cam, faces, counts))
    ids = interpolate(table[:, :1], None, fragments, per="face")[..., 0].numpy()    # face + 1, 0 = none
    H, W = ids.shape
    keep = np.ones((H, W), bool)
    if masked_pixels is not None:
        keep = ~dilate(np.asarray(masked_pixels, bool), int(np.ceil(mask_margin * K[0, 0])))
    allowed = keep & ((ids == 0) | (interpolate(table[:, _COUNTS:], None, fragments, per="face")[..., 0].numpy() > 0))
    pa, pb = [], []
    for di, dj in ((0, 1), (1, 0)):                                     # right and lower neighbours
        ok = (ids[:H - di, :W - dj] != ids[di:, dj:]) & allowed[:H - di, :W - dj] & allowed[di:, dj:]
        ii, jj = np.nonzero(ok)
        pa.append(np.stack([ii, jj], 1))
        pb.append(np.stack([ii + di, jj + dj], 1))
    pa, pb = np.concatenate(pa), np.concatenate(pb)
    if not len(pa):
        return GeometryEdges.empty()
    ta = interpolate(table, None, fragments, per="face", pixels=torch.from_numpy(pa[:, 0] * W + pa[:, 1])).numpy()
    tb = interpolate(table, None, fragments, per="face", pixels=torch.from_numpy(pb[:, 0] * W + pb[:, 1])).numpy()
    return _pair_edges(pa, pb, ta, tb, K, crease_deg)


def _pair_edges(pa: np.ndarray, pb: np.ndarray, ta: np.ndarray, tb: np.ndarray, K: np.ndarray,
                crease_deg: float) -> GeometryEdges:
    """Edge points between neighbouring pixels ``pa`` / ``pb`` (N, 2) (row, col) that see different faces,
    from the face data ``ta`` / ``tb`` (N, 13) of each pixel (a zero row: no face)."""

    def norm_xy(p):  # pixel index (row, col) -> normalised (x, y) of its centre
        return np.stack([(p[:, 1] + 0.5 - K[0, 2]) / K[0, 0], (p[:, 0] + 0.5 - K[1, 2]) / K[1, 1]], 1)

    P, Q = norm_xy(pa), norm_xy(pb)
    ha, hb = ta[:, _ID] > 0, tb[:, _ID] > 0
    na, nb, da, db = ta[:, _N], tb[:, _N], ta[:, _D], tb[:, _D]
    ca, cb = ta[:, _PROJ].reshape(-1, 3, 2), tb[:, _PROJ].reshape(-1, 3, 2)
    fa, fb = ta[:, _FRONT] > 0, tb[:, _FRONT] > 0
    Ph = np.concatenate([P, np.ones((len(P), 1))], 1)
    Qh = np.concatenate([Q, np.ones((len(Q), 1))], 1)
    M = 0.5 * (Ph + Qh)

    def plane_depth(n, d, ray):  # z of the plane n . X = d along ray (x, y, 1); inf when parallel
        with np.errstate(divide="ignore", invalid="ignore"):
            return d / (n * ray).sum(1)

    def edge_crossing(c):
        """Where the projected triangle ``c`` (N, 3, 2) has an edge crossing segment P->Q: (point (N, 2),
        normal (N, 2), count of crossing edges (N,))."""
        pt = np.zeros((len(c), 2))
        nr = np.zeros((len(c), 2))
        cnt = np.zeros(len(c), np.int64)
        seg = Q - P
        for i, j in ((0, 1), (1, 2), (2, 0)):
            e0, e = c[:, i], c[:, j] - c[:, i]
            den = _cross2(seg, e)
            with np.errstate(divide="ignore", invalid="ignore"):
                s = _cross2(e0 - P, e) / den                            # along P->Q
                t = _cross2(e0 - P, seg) / den                          # along the triangle edge
            hit = np.isfinite(s) & (s >= 0) & (s <= 1) & (t >= -1e-9) & (t <= 1 + 1e-9)
            new = hit & (cnt == 0)
            pt[new] = P[new] + s[new, None] * seg[new]
            el = np.linalg.norm(e[new], axis=1, keepdims=True)
            nr[new] = np.stack([-e[new, 1], e[new, 0]], 1) / np.maximum(el, 1e-300)
            cnt += hit
        return pt, nr, cnt

    out_p, out_n, out_k = [], [], []
    both = ha & hb
    cos = np.abs((na * nb).sum(1))
    za, zb = plane_depth(na, da, M), plane_depth(nb, db, M)
    same = both & (cos > np.cos(np.radians(1.0))) & (np.abs(za - zb) <= 1e-4 * np.minimum(np.abs(za), np.abs(zb)))
    # creases: the planes' intersection line crosses P->Q at an angle above crease_deg
    cr = both & ~same & (cos < np.cos(np.radians(crease_deg)))
    mline = db[:, None] * na - da[:, None] * nb                        # (N, 3): image line m . (x, y, 1) = 0
    sp, sq = (mline * Ph).sum(1), (mline * Qh).sum(1)
    cr &= (sp * sq <= 0) & (np.abs(sp - sq) > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = sp / (sp - sq)
    X = P + np.clip(np.nan_to_num(s), 0, 1)[:, None] * (Q - P)
    crease = cr & fa & fb
    if crease.any():  # the crossing lies on both (projected) triangles, within a hundredth of a pixel's size
        tol = 0.02 / K[0, 0]
        crease &= _inside(ca, X, tol) & _inside(cb, X, tol)
    gn = np.linalg.norm(mline[:, :2], axis=1, keepdims=True)
    out_p.append(X[crease])
    out_n.append(mline[crease, :2] / np.maximum(gn[crease], 1e-300))
    out_k.append(np.full(int(crease.sum()), CREASE, np.int8))
    # occlusions: exactly one of the two faces ends between the centres, nearer than the other
    occ = ~same & ~cr
    pa_, na_, cnt_a = edge_crossing(ca)
    pb_, nb_, cnt_b = edge_crossing(cb)
    a_ends = occ & ha & (cnt_a >= 1) & fa
    b_ends = occ & hb & (cnt_b >= 1) & fb
    ray_a = np.concatenate([pa_, np.ones((len(pa_), 1))], 1)
    ray_b = np.concatenate([pb_, np.ones((len(pb_), 1))], 1)
    a_ends &= ~hb | (plane_depth(na, da, ray_a) < plane_depth(nb, db, ray_a) * (1 - 1e-3))
    b_ends &= ~ha | (plane_depth(nb, db, ray_b) < plane_depth(na, da, ray_b) * (1 - 1e-3))
    one_a, one_b = a_ends & ~b_ends, b_ends & ~a_ends
    for sel, pt, nr in ((one_a, pa_, na_), (one_b, pb_, nb_)):
        out_p.append(pt[sel])
        out_n.append(nr[sel])
        out_k.append(np.full(int(sel.sum()), OCCLUSION, np.int8))
    pts, nrm, kind = np.concatenate(out_p), np.concatenate(out_n), np.concatenate(out_k)
    good = np.isfinite(pts).all(1) & np.isfinite(nrm).all(1)
    return GeometryEdges(pts[good], nrm[good], kind[good])


def _inside(c: np.ndarray, X: np.ndarray, tol: float) -> np.ndarray:
    """(N,) bool: point X (N, 2) lies in triangle c (N, 3, 2) or within ``tol`` of it."""
    inside = np.ones(len(X), bool)
    area = _cross2(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    sgn = np.where(area >= 0, 1.0, -1.0)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        e = c[:, j] - c[:, i]
        el = np.maximum(np.linalg.norm(e, axis=1), 1e-300)
        inside &= sgn * _cross2(e, X - c[:, i]) / el >= -tol
    return inside


def orientation_bin(normals: np.ndarray) -> np.ndarray:
    """(N,) int bin of unit normals / gradient directions (N, 2) (pixel axes), modulo 180 degrees."""
    a = np.mod(np.arctan2(normals[:, 1], normals[:, 0]), np.pi)
    return np.minimum((a / np.pi * ORIENTATION_BINS).astype(np.int64), ORIENTATION_BINS - 1)


def video_edges(rgb: np.ndarray, *, low: float = 20.0, high: float = 60.0, sigma: float = 1.0,
                oriented: bool = False) -> VideoEdges:
    """Image edges of a video frame ``rgb`` (H, W, 3) uint8 (see the module docstring).

    Canny hysteresis thresholds ``low`` / ``high`` on the L2 gradient of the frame's grey levels (0-255)
    after a Gaussian blur of ``sigma`` pixels. ``oriented``: also the per-orientation distance transforms
    (oriented chamfer matching: a geometric edge is only near video edges that run along it, so dense
    texture at other angles attracts it less).
    """
    import cv2

    g = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY).astype(np.float32)
    if sigma > 0:
        g = cv2.GaussianBlur(g, (0, 0), sigma)
    edges = cv2.Canny(np.clip(g + 0.5, 0, 255).astype(np.uint8), low, high, L2gradient=True) > 0
    dt = cv2.distanceTransform(np.where(edges, 0, 255).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    mag = np.hypot(gx, gy)
    ii, jj = np.nonzero(edges)
    H, W = g.shape
    inner = (ii > 0) & (ii < H - 1) & (jj > 0) & (jj < W - 1)
    ii, jj = ii[inner], jj[inner]
    ax, ay = gx[ii, jj].astype(np.float64), gy[ii, jj].astype(np.float64)
    along_x = np.abs(ax) >= np.abs(ay)
    m0 = mag[ii, jj].astype(np.float64)
    mm = np.where(along_x, mag[ii, jj - 1], mag[ii - 1, jj]).astype(np.float64)
    mp = np.where(along_x, mag[ii, jj + 1], mag[ii + 1, jj]).astype(np.float64)
    den = mm - 2 * m0 + mp
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(den < 0, 0.5 * (mm - mp) / den, 0.0)
    off = np.clip(off, -0.5, 0.5)
    pts = np.stack([jj + 0.5 + np.where(along_x, off, 0.0), ii + 0.5 + np.where(along_x, 0.0, off)], 1)
    gl = np.maximum(np.hypot(ax, ay), 1e-12)
    nrm = np.stack([ax / gl, ay / gl], 1)
    odt = None
    if oriented:
        b = np.full(edges.shape, -1, np.int64)
        b[ii, jj] = orientation_bin(nrm)
        odt = np.empty((ORIENTATION_BINS, H, W), np.float32)
        for k in range(ORIENTATION_BINS):
            near = (b == k) | (b == (k - 1) % ORIENTATION_BINS) | (b == (k + 1) % ORIENTATION_BINS)
            odt[k] = cv2.distanceTransform(np.where(near, 0, 255).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return VideoEdges(dt.astype(np.float32), pts, nrm, edges, odt)
