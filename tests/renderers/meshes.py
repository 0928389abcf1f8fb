"""Small meshes and an independent numpy ray caster for the rasterizer tests."""

from __future__ import annotations

import math

import numpy as np
import torch


def uv_sphere(n: int = 24, radius: float = 1.0, center=(0.0, 0.0, 0.0)):
    """Closed UV sphere with outward counter-clockwise faces: (V, 3) float32, (F, 3) int64."""
    m = 2 * n
    verts = [[0.0, 0.0, radius]]
    for i in range(1, n):
        t = math.pi * i / n
        for j in range(m):
            p = 2 * math.pi * j / m
            verts.append([radius * math.sin(t) * math.cos(p), radius * math.sin(t) * math.sin(p), radius * math.cos(t)])
    verts.append([0.0, 0.0, -radius])
    faces = [[0, 1 + j, 1 + (j + 1) % m] for j in range(m)]
    for i in range(n - 2):
        for j in range(m):
            a, b = 1 + i * m + j, 1 + i * m + (j + 1) % m
            faces += [[a, a + m, b], [b, a + m, b + m]]
    last, base = len(verts) - 1, 1 + (n - 2) * m
    faces += [[base + j, last, base + (j + 1) % m] for j in range(m)]
    v = torch.tensor(verts, dtype=torch.float32) + torch.tensor(center, dtype=torch.float32)
    f = torch.tensor(faces, dtype=torch.int64)
    # orient outward: flip if the first face normal points inward
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    nrm = torch.linalg.cross(b - a, c - a)
    ctr = (a + b + c) / 3 - torch.tensor(center)
    if float((nrm * ctr).sum()) < 0:
        f = f[:, [0, 2, 1]]
    return v, f


def grid_plane(nx: int, ny: int, x0, x1, y0, y1, z: float):
    """Planar grid at constant camera depth z facing the camera (-z normal), quads split by diagonals."""
    xs, ys = torch.linspace(x0, x1, nx + 1), torch.linspace(y0, y1, ny + 1)
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    v = torch.stack([gx, gy, torch.full_like(gx, z)], -1).reshape(-1, 3)
    faces = []
    for j in range(ny):
        for i in range(nx):
            a = j * (nx + 1) + i
            b, c, d = a + 1, a + nx + 1, a + nx + 2
            faces += [[a, c, b], [b, c, d]]
    return v, torch.tensor(faces, dtype=torch.int64)


def box(center, size):
    """Axis-aligned box (8, 3), (12, 3) with outward faces."""
    c, s = np.asarray(center, float), np.asarray(size, float) / 2
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * s + c
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = []
    for a, b, cc, d in quads:
        faces += [[a, b, cc], [a, cc, d]]
    v, f = torch.tensor(corners, dtype=torch.float32), torch.tensor(faces, dtype=torch.int64)
    a, b, cc = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    nrm = torch.linalg.cross(b - a, cc - a)
    out = (a + b + cc) / 3 - torch.tensor(c, dtype=torch.float32)
    flip = (nrm * out).sum(-1) < 0
    f[flip] = f[flip][:, [0, 2, 1]]
    return v, f


def ray_cast(verts, faces, K, height, width, near=0.01):
    """Brute-force float64 ray caster through pixel centres (Moller-Trumbore, all pairs).

    Returns depth (H, W) (0 = miss), face (H, W) (-1 = miss) and the screen-space distance in pixels from
    each pixel centre to the nearest projected edge of its hit triangle's visible part (inf on misses).
    """
    v = np.asarray(verts, np.float64)
    f = np.asarray(faces, np.int64)
    Kinv = np.linalg.inv(np.asarray(K, np.float64))
    uu, vv = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    d = np.stack([uu, vv, np.ones_like(uu)], -1) @ Kinv.T                # (H, W, 3), d_z = 1
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    e1, e2 = b - a, c - a
    p = np.cross(d[:, :, None, :], e2[None, None])                      # (H, W, F, 3)
    det = (p * e1).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = -a[None, None]                                               # ray origin at 0
        bu = (s * p).sum(-1) * inv
        q = np.cross(s, e1[None, None])
        bv = (d[:, :, None, :] * q).sum(-1) * inv
        t = (e2[None, None] * q).sum(-1) * inv
    ok = (np.abs(det) > 1e-15) & (bu >= 0) & (bv >= 0) & (bu + bv <= 1) & (t >= near)
    t = np.where(ok, t, np.inf)
    face = np.argmin(t, -1)
    depth = np.take_along_axis(t, face[..., None], -1)[..., 0]
    hit = np.isfinite(depth)
    return np.where(hit, depth, 0.0), np.where(hit, face, -1)


def inside_margin(verts, faces, K, height, width):
    """Distance in pixels from each pixel centre to the nearest projected edge of any triangle (all
    vertices in front of the camera), (H, W); used to excuse coverage differences right on an edge."""
    v = np.asarray(verts, np.float64)
    f = np.asarray(faces, np.int64)
    K = np.asarray(K, np.float64)
    uv = (v @ K.T)[:, :2] / v[:, 2:3]
    uu, vv = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    pts = np.stack([uu, vv], -1)[:, :, None, :]
    best = np.full((height, width), np.inf)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        p0, p1 = uv[f[:, i]], uv[f[:, j]]
        seg = p1 - p0
        ln2 = np.maximum((seg ** 2).sum(-1), 1e-30)
        tt = np.clip(((pts - p0) * seg).sum(-1) / ln2, 0, 1)
        dist = np.linalg.norm(pts - (p0 + tt[..., None] * seg), axis=-1)
        best = np.minimum(best, dist.min(-1))
    return best
