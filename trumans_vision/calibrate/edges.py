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

__all__ = ["GeometryEdges", "VideoEdges", "geometry_edges", "video_edges", "orientation_bin", "CREASE", "OCCLUSION",
           "ORIENTATION_BINS"]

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


def _dilate(mask: np.ndarray, r: int) -> np.ndarray:
    import cv2

    if r <= 0 or not mask.any():
        return mask
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return cv2.dilate(mask.astype(np.uint8), k).astype(bool)


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def geometry_edges(face_id: np.ndarray, vertices_cam: np.ndarray, faces: np.ndarray, K: np.ndarray, *,
                   counts: np.ndarray, masked: np.ndarray | None = None, mask_margin: float = 0.05,
                   crease_deg: float = 30.0) -> GeometryEdges:
    """Exact edge points (see the module docstring) of one rasterized frame.

    Args:
        face_id: (H, W) int face per pixel, -1 = none, as rasterized with ``K`` (3, 3).
        vertices_cam: (V, 3) camera-frame vertices (m) the frame was rasterized from; faces (F, 3) int.
        counts: (F,) bool, the faces whose edges count (scene and objects).
        masked: (F,) bool, faces whose pixels, dilated by ``mask_margin`` (normalised units, i.e. times fx
            pixels), remove every edge near them (the body); None: nothing masked.
        crease_deg: smallest angle between two face planes that makes a crease.
    """
    fid = np.asarray(face_id, np.int64)
    H, W = fid.shape
    K = np.asarray(K, np.float64)
    v = np.asarray(vertices_cam, np.float64)
    f = np.asarray(faces, np.int64)
    counts = np.asarray(counts, bool)
    keep = np.ones((H, W), bool)
    if masked is not None:
        m = np.zeros((H, W), bool)
        hit = fid >= 0
        m[hit] = np.asarray(masked, bool)[fid[hit]]
        keep = ~_dilate(m, int(np.ceil(mask_margin * K[0, 0])))
    cnt_face = np.concatenate([counts, [True]])                          # index -1: no face, allowed
    pa, pb = [], []
    for di, dj in ((0, 1), (1, 0)):                                     # right and lower neighbours
        a, b = fid[:H - di, :W - dj], fid[di:, dj:]
        ok = (a != b) & keep[:H - di, :W - dj] & keep[di:, dj:] & cnt_face[a] & cnt_face[b]
        ii, jj = np.nonzero(ok)
        pa.append(np.stack([ii, jj], 1))
        pb.append(np.stack([ii + di, jj + dj], 1))
    pa, pb = np.concatenate(pa), np.concatenate(pb)
    if not len(pa):
        return GeometryEdges.empty()
    fa, fb = fid[pa[:, 0], pa[:, 1]], fid[pb[:, 0], pb[:, 1]]

    def norm_xy(p):  # pixel index (row, col) -> normalised (x, y) of its centre
        return np.stack([(p[:, 1] + 0.5 - K[0, 2]) / K[0, 0], (p[:, 0] + 0.5 - K[1, 2]) / K[1, 1]], 1)

    P, Q = norm_xy(pa), norm_xy(pb)
    tri = v[f]                                                         # (F, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    d = (n * tri[:, 0]).sum(1)
    front = (tri[:, :, 2] > 1e-6).all(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        proj = tri[:, :, :2] / tri[:, :, 2:3]                          # (F, 3, 2) normalised corners
    Ph = np.concatenate([P, np.ones((len(P), 1))], 1)
    Qh = np.concatenate([Q, np.ones((len(Q), 1))], 1)
    M = 0.5 * (Ph + Qh)

    def plane_depth(face, ray):  # z of face's plane along ray (x, y, 1); inf when parallel
        with np.errstate(divide="ignore", invalid="ignore"):
            return d[face] / (n[face] * ray).sum(1)

    def edge_crossing(face):
        """Where the projected triangle ``face`` has an edge crossing segment P->Q: (point (N, 2), normal
        (N, 2), count of crossing edges (N,))."""
        pt = np.zeros((len(face), 2))
        nr = np.zeros((len(face), 2))
        cnt = np.zeros(len(face), np.int64)
        c = proj[face]                                                 # (N, 3, 2)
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
    both = (fa >= 0) & (fb >= 0)
    fa0, fb0 = np.maximum(fa, 0), np.maximum(fb, 0)
    cos = np.abs((n[fa0] * n[fb0]).sum(1))
    za, zb = plane_depth(fa0, M), plane_depth(fb0, M)
    same = both & (cos > np.cos(np.radians(1.0))) & (np.abs(za - zb) <= 1e-4 * np.minimum(np.abs(za), np.abs(zb)))
    # creases: the planes' intersection line crosses P->Q at an angle above crease_deg
    cr = both & ~same & (cos < np.cos(np.radians(crease_deg)))
    mline = d[fb0, None] * n[fa0] - d[fa0, None] * n[fb0]              # (N, 3): image line m . (x, y, 1) = 0
    sp, sq = (mline * Ph).sum(1), (mline * Qh).sum(1)
    cr &= (sp * sq <= 0) & (np.abs(sp - sq) > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = sp / (sp - sq)
    X = P + np.clip(s, 0, 1)[:, None] * (Q - P)
    crease = cr.copy()
    if crease.any():  # the crossing lies on both (projected) triangles, within a hundredth of a pixel's size
        tol = 0.02 / K[0, 0]
        for face in (fa0, fb0):
            crease &= _inside(proj[face], X, tol) & front[face]
    gn = np.linalg.norm(mline[:, :2], axis=1, keepdims=True)
    out_p.append(X[crease])
    out_n.append(mline[crease, :2] / np.maximum(gn[crease], 1e-300))
    out_k.append(np.full(int(crease.sum()), CREASE, np.int8))
    # occlusions: exactly one of the two faces ends between the centres, nearer than the other
    occ = ~same & ~cr
    pa_, na_, ca = edge_crossing(fa0)
    pb_, nb_, cb = edge_crossing(fb0)
    a_ends = occ & (fa >= 0) & (ca >= 1) & front[fa0]
    b_ends = occ & (fb >= 0) & (cb >= 1) & front[fb0]
    ray_a = np.concatenate([pa_, np.ones((len(pa_), 1))], 1)
    ray_b = np.concatenate([pb_, np.ones((len(pb_), 1))], 1)
    a_ends &= (fb < 0) | (plane_depth(fa0, ray_a) < plane_depth(fb0, ray_a) * (1 - 1e-3))
    b_ends &= (fa < 0) | (plane_depth(fb0, ray_b) < plane_depth(fa0, ray_b) * (1 - 1e-3))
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
