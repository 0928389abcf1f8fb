"""Independent numpy references for the texture tests: a ray caster that returns 3D barycentrics, a
bilinear repeat-addressed texture lookup, checkerboards and a UV-mapped cube."""

from __future__ import annotations

import numpy as np


def ray_cast_bary(verts, faces, K, height, width):
    """Float64 brute-force ray caster through pixel centres: face (H, W) (-1 = miss) and the 3D barycentrics
    (H, W, 3) of the hit point on that face (Moller-Trumbore), plus the 2D screen-space barycentrics of the
    pixel centre in the projected triangle (the WRONG reading for perspective images)."""
    v = np.asarray(verts, np.float64)
    f = np.asarray(faces, np.int64)
    K = np.asarray(K, np.float64)
    uu, vv = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    d = np.stack([uu, vv, np.ones_like(uu)], -1) @ np.linalg.inv(K).T
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    e1, e2 = b - a, c - a
    p = np.cross(d[:, :, None, :], e2[None, None])
    det = (p * e1).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = -a[None, None]
        bu = (s * p).sum(-1) * inv
        q = np.cross(s, e1[None, None])
        bv = (d[:, :, None, :] * q).sum(-1) * inv
        t = (e2[None, None] * q).sum(-1) * inv
    ok = (np.abs(det) > 1e-15) & (bu >= 0) & (bv >= 0) & (bu + bv <= 1) & (t > 1e-3)
    t = np.where(ok, t, np.inf)
    face = np.argmin(t, -1)
    hit = np.isfinite(np.take_along_axis(t, face[..., None], -1)[..., 0])
    b1 = np.take_along_axis(bu, face[..., None], -1)[..., 0]
    b2 = np.take_along_axis(bv, face[..., None], -1)[..., 0]
    bary = np.stack([1 - b1 - b2, b1, b2], -1)
    # screen-space barycentrics of the projected triangle
    pr = (v @ K.T)[:, :2] / v[:, 2:3]
    A, B, C = pr[f[face, 0]], pr[f[face, 1]], pr[f[face, 2]]
    P = np.stack([uu, vv], -1)
    den = (B[..., 0] - A[..., 0]) * (C[..., 1] - A[..., 1]) - (B[..., 1] - A[..., 1]) * (C[..., 0] - A[..., 0])
    s1 = ((P[..., 0] - A[..., 0]) * (C[..., 1] - A[..., 1]) - (P[..., 1] - A[..., 1]) * (C[..., 0] - A[..., 0])) / den
    s2 = ((B[..., 0] - A[..., 0]) * (P[..., 1] - A[..., 1]) - (B[..., 1] - A[..., 1]) * (P[..., 0] - A[..., 0])) / den
    screen = np.stack([1 - s1 - s2, s1, s2], -1)
    face = np.where(hit, face, -1)
    return face, np.where(hit[..., None], bary, 0.0), np.where(hit[..., None], screen, 0.0)


def bilinear_repeat(tex, uv):
    """Reference lookup: tex (h, w, 3) uint8, uv (..., 2) with v up -> (..., 3) float64 in [0, 1]."""
    tex = np.asarray(tex, np.float64) / 255.0
    h, w = tex.shape[:2]
    col = np.asarray(uv[..., 0], np.float64) * w - 0.5          # continuous texel column (centres at ints)
    row = (1.0 - np.asarray(uv[..., 1], np.float64)) * h - 0.5  # row 0 = top of the image = v 1
    c0, r0 = np.floor(col).astype(np.int64), np.floor(row).astype(np.int64)
    wc, wr = col - c0, row - r0
    out = 0.0
    for dr, wy in ((0, 1 - wr), (1, wr)):
        for dc, wx in ((0, 1 - wc), (1, wc)):
            out = out + tex[(r0 + dr) % h, (c0 + dc) % w] * (wy * wx)[..., None]
    return out


def checker(cells: int, texels_per_cell: int, a=(255, 255, 255), b=(0, 0, 0), corner=None) -> np.ndarray:
    """(n, n, 3) uint8 checkerboard of ``cells`` x ``cells`` cells; ``corner`` recolours the top-left cell."""
    n = cells * texels_per_cell
    i = np.arange(n) // texels_per_cell
    mask = (i[:, None] + i[None, :]) % 2 == 0
    img = np.where(mask[..., None], np.asarray(a, np.uint8), np.asarray(b, np.uint8)).astype(np.uint8)
    if corner is not None:
        img[:texels_per_cell, :texels_per_cell] = corner
    return img


def uv_cube(center, size, repeat_face: int = 0):
    """Cube with 4 vertices per side (24, 3) float32, faces (12, 3) int64 counter-clockwise seen from outside,
    and per-corner UVs (12, 3, 2): each side maps [0, 1]^2 (side ``repeat_face`` maps [0, 2]^2)."""
    c, h = np.asarray(center, np.float64), float(size) / 2
    sides = [((1, 0, 0), (0, 0, -1), (0, -1, 0)), ((-1, 0, 0), (0, 0, 1), (0, -1, 0)),
             ((0, 1, 0), (1, 0, 0), (0, 0, 1)), ((0, -1, 0), (1, 0, 0), (0, 0, -1)),
             ((0, 0, 1), (-1, 0, 0), (0, -1, 0)), ((0, 0, -1), (1, 0, 0), (0, -1, 0))]
    verts, faces, uvs = [], [], []
    for k, (n, r, up) in enumerate(sides):
        n, r, up = (np.asarray(x, np.float64) for x in (n, r, up))
        quad = [c + h * (n - r - up), c + h * (n + r - up), c + h * (n + r + up), c + h * (n - r + up)]
        s = 2.0 if k == repeat_face else 1.0
        quv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float64) * s
        base = len(verts)
        verts += quad
        for tri in ((0, 1, 2), (0, 2, 3)):
            faces.append([base + t for t in tri])
            uvs.append(quv[list(tri)])
    v = np.asarray(verts, np.float32)
    f = np.asarray(faces, np.int64)
    nrm = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    out = v[f].mean(1) - c
    flip = (nrm * out).sum(-1) < 0
    f[flip] = f[flip][:, [0, 2, 1]]
    uv = np.asarray(uvs, np.float32)
    uv[flip] = uv[flip][:, [0, 2, 1]]
    return v, f, uv
