"""The mannequin's rest surface: the implicit body (:mod:`._sdf`) meshed into one closed genus-0,
exactly mirror-symmetric surface with the target vertex count, the eyeballs, and points projected onto
the surface (metres, SMPL T-pose frame: y up, facing +z, the body's left at +x)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from . import _mesh, _sdf

__all__ = ["BODY_VERTS", "body_surface", "uv_sphere", "closest_face_bary", "on_surface"]

BODY_VERTS = {"smplx": 9368, "smpl": 6890}
_H0 = {"smplx": 0.0196, "smpl": 0.0228}  # voxel sizes that give genus 0 just under the target count
_EYE_RINGS, _EYE_SEGS = 17, 32


def _inside_grid(h: float):
    X, Y0, Y1, Z0, Z1 = 1.04, -0.96, 0.80, -0.27, 0.33
    nx = 2 * int(np.ceil(X / h)) + 2
    ny = int(np.ceil((Y1 - Y0) / h)) + 2
    nz = int(np.ceil((Z1 - Z0) / h)) + 2
    origin = np.array([-nx / 2 * h, Y0 - h, Z0 - h])
    ii, jj, kk = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    u = origin + (np.stack([ii, jj, kk], -1).reshape(-1, 3) + 0.5) * h
    inside = (_sdf.body_sdf(_sdf.hand_warp(u)) < 0).reshape(nx, ny, nz)
    inside[[0, -1]] = False
    inside[:, [0, -1]] = False
    inside[:, :, [0, -1]] = False
    return inside, origin


def _symmetrize(x: np.ndarray, mirror: np.ndarray) -> np.ndarray:
    out = np.empty_like(x)
    out[:, 0] = 0.5 * (x[:, 0] - x[mirror, 0])
    out[:, 1:] = 0.5 * (x[:, 1:] + x[mirror, 1:])
    return out


def _project(x: np.ndarray, steps: int = 3) -> np.ndarray:
    for _ in range(steps):
        f, g = _sdf.sdf_and_gradient(x)
        x = x - (f / np.maximum((g * g).sum(1), 1e-12))[:, None] * g
    return x


def _relax(x, faces, mirror, iters, step=0.5):
    a = _mesh.adjacency(faces, len(x))
    deg = np.asarray(a.sum(axis=1)).ravel()[:, None]
    for _ in range(iters):
        lap = a @ x / deg - x
        n = _mesh.vertex_normals(x, faces)
        x = x + step * (lap - (lap * n).sum(1, keepdims=True) * n)
        x = _symmetrize(_project(x, 1), mirror)
    return x


def body_surface(model_type: str):
    """Closed genus-0 body mesh with exactly the target vertex count: (V, 3) float64, faces, mirror."""
    target = BODY_VERTS[model_type]
    # voxel sizes tried in a fixed order around the tuned one: the first whose boundary is one closed
    # genus-0 surface with 85-100 % of the target vertex count wins (edge splits add the rest)
    steps = [0] + [s * k for k in range(1, 13) for s in (1, -1)]
    for k in steps:
        h = _H0[model_type] * (1.0 + 0.004 * k)
        inside, origin = _inside_grid(h)
        inside = _mesh.make_well_composed(inside)
        corners, faces, mirror = _mesh.voxel_surface(inside)
        ok, chi = _mesh.check_closed(faces)
        if ok and chi == 2 and 0.85 * target <= len(corners) <= target:
            break
    else:  # pragma: no cover - the parameters above are tuned
        raise RuntimeError(f"could not mesh the {model_type} mannequin body")
    x = _sdf.hand_warp(origin + corners * h)
    a = _mesh.adjacency(faces, len(x))
    deg = np.asarray(a.sum(axis=1)).ravel()[:, None]
    for _ in range(4):  # remove the voxel staircase
        x = _symmetrize(x + 0.6 * (a @ x / deg - x), mirror)
    x = _symmetrize(_project(x), mirror)
    x = _relax(x, faces, mirror, 4)
    x, faces, mirror = _mesh.split_edges_to(x, faces, mirror, target)
    x = _relax(x, faces, mirror, 6)
    x = _symmetrize(_project(x, 2), mirror)
    ok, chi = _mesh.check_closed(faces)
    if not (ok and chi == 2 and len(x) == target):  # pragma: no cover
        raise RuntimeError("mannequin body is not a closed genus-0 surface")
    return x, faces, mirror


def uv_sphere(center: np.ndarray, radius: float):
    """UV sphere with the pole at +z (vertex 0: the pupil), 546 vertices, 1088 outward faces."""
    rings, segs = _EYE_RINGS, _EYE_SEGS
    th = np.pi * np.arange(1, rings + 1) / (rings + 1)
    ph = 2 * np.pi * np.arange(segs) / segs
    pts = [np.array([0.0, 0.0, 1.0])]
    for t in th:
        pts += [np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)]) for p in ph]
    pts.append(np.array([0.0, 0.0, -1.0]))
    pts = np.array(pts)
    faces = []
    ring = lambda r, s: 1 + r * segs + (s % segs)  # noqa: E731
    for s in range(segs):
        faces.append((0, ring(0, s), ring(0, s + 1)))
        faces.append((len(pts) - 1, ring(rings - 1, s + 1), ring(rings - 1, s)))
        for r in range(rings - 1):
            faces.append((ring(r, s), ring(r + 1, s), ring(r + 1, s + 1)))
            faces.append((ring(r, s), ring(r + 1, s + 1), ring(r, s + 1)))
    faces = np.array(faces, dtype=np.int64)
    v = pts * radius + center
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    out = ((v[faces].mean(1) - center) * fn).sum(1) > 0
    faces[~out] = faces[~out][:, ::-1]
    return v, faces


def closest_face_bary(points, verts, faces):
    """For each point (P, 3): the closest face among those around its nearest vertex, and the
    barycentric coordinates (P, 3) float32 of the point's projection clamped into that face."""
    used = np.unique(faces)
    _, nn = cKDTree(verts[used]).query(points)
    nn = used[nn]
    # faces around each vertex, padded with -1
    order = np.argsort(faces.ravel(), kind="stable")
    vert_of = faces.ravel()[order]
    face_of = order // 3
    start = np.searchsorted(vert_of, nn, "left")
    count = np.searchsorted(vert_of, nn, "right") - start
    k = int(count.max())
    slot = start[:, None] + np.arange(k)[None]
    valid = np.arange(k)[None] < count[:, None]
    cand = np.where(valid, face_of[np.minimum(slot, len(face_of) - 1)], 0)
    a, b, c = (verts[faces[cand][..., i]] for i in range(3))
    e0, e1, d = b - a, c - a, points[:, None] - a
    d00, d01, d11 = (e0 * e0).sum(-1), (e0 * e1).sum(-1), (e1 * e1).sum(-1)
    d20, d21 = (d * e0).sum(-1), (d * e1).sum(-1)
    den = np.maximum(d00 * d11 - d01 * d01, 1e-30)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    bary = np.clip(np.stack([1 - v - w, v, w], -1), 0.0, None)
    bary /= bary.sum(-1, keepdims=True)
    proj = bary[..., :1] * a + bary[..., 1:2] * b + bary[..., 2:] * c
    dist = np.where(valid, np.linalg.norm(proj - points[:, None], axis=-1), np.inf)
    best = dist.argmin(1)
    rows = np.arange(len(points))
    return cand[rows, best].astype(np.int64), bary[rows, best].astype(np.float32)


def on_surface(points: np.ndarray) -> np.ndarray:
    return _project(np.asarray(points, dtype=np.float64), 4)
