"""References for the calibration tests: an independent float64 numpy ray caster (Moller-Trumbore) through
pixel centres, sharing no code with the package's rasterizer, the true intrinsics of a synthetic release,
and writable copies of a release."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np


def truth(release) -> np.ndarray:
    """(fx, fy, cx, cy) the release's videos were rendered with."""
    K = release.video_K
    return np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])


def copy_release(root: Path, dst: Path) -> Path:
    """A writable copy of a release (the big occupancy grids linked, not copied)."""
    shutil.copytree(root, dst, ignore=shutil.ignore_patterns("Scene"))
    (dst / "Scene").symlink_to(Path(root) / "Scene", target_is_directory=True)
    return dst


def scene_and_body(release_root, segment: str, frame: int):
    """World-frame soup of global ``frame``: vertices (V, 3) float64, faces (F, 3), and a (F,) bool mask of
    the body's faces; built from the release's files with the package's reader and body model."""
    import torch

    from trumans_vision.io import read_obj
    from trumans_vision.release import TrumansRelease

    rel = TrumansRelease(release_root)
    seg = rel.segment(segment)
    vs, fs = [], []
    m = read_obj(rel.path("Scene_mesh", f"{seg.scene}.obj"))
    vs.append(np.asarray(m.vertices, np.float64))
    fs.append(np.asarray(m.faces, np.int64))
    for o in rel.posed_objects(frame):
        fs.append(np.asarray(o.faces, np.int64) + sum(len(v) for v in vs))
        vs.append(np.asarray(o.vertices, np.float64))
    bm = rel.body_model()
    with torch.no_grad():
        bv = bm({k: torch.from_numpy(v) for k, v in rel.body_params([frame]).items()}).vertices[0].numpy()
    n_static = sum(len(f) for f in fs)
    fs.append(bm.faces.numpy().astype(np.int64) + sum(len(v) for v in vs))
    vs.append(bv.astype(np.float64))
    faces = np.concatenate(fs)
    body = np.zeros(len(faces), bool)
    body[n_static:] = True
    return np.concatenate(vs), faces, body


def ray_cast(verts_cam: np.ndarray, faces: np.ndarray, K: np.ndarray, h: int, w: int, tile: int = 16):
    """Depth (H, W) float64 along camera z (0 = miss) and hit face (H, W) int64 (-1 = miss) of the mesh
    ``verts_cam`` (V, 3) camera frame m / ``faces`` (F, 3) seen through ``K`` (3, 3) at (h, w) pixels.

    Every ray through a pixel centre is tested against every face whose projected bounding box touches the
    pixel's ``tile`` x ``tile`` block, and against every face reaching behind the camera (no box: a floor
    or wall passing under or beside it); hits nearer than 1 cm are ignored.
    """
    v = np.asarray(verts_cam, np.float64)
    f = np.asarray(faces, np.int64)
    K = np.asarray(K, np.float64)
    ahead = (v[f][:, :, 2] > 0.01).all(1)
    ids, behind = np.flatnonzero(ahead), np.flatnonzero(~ahead)
    uv = (v @ K.T)[:, :2] / np.maximum(v[:, 2:3], 1e-9)
    lo, hi = uv[f[ids]].min(1), uv[f[ids]].max(1)
    Kinv = np.linalg.inv(K)
    depth = np.zeros((h, w))
    face = np.full((h, w), -1, np.int64)
    for i0 in range(0, h, tile):
        for j0 in range(0, w, tile):
            i1, j1 = min(h, i0 + tile), min(w, j0 + tile)
            sel = np.concatenate([ids[(hi[:, 0] >= j0) & (lo[:, 0] <= j1) & (hi[:, 1] >= i0) & (lo[:, 1] <= i1)],
                                  behind])
            if not len(sel):
                continue
            ff = f[sel]
            a, b, c = v[ff[:, 0]], v[ff[:, 1]], v[ff[:, 2]]
            e1, e2 = b - a, c - a
            q = np.cross(-a, e1)
            uu, vv = np.meshgrid(np.arange(j0, j1) + 0.5, np.arange(i0, i1) + 0.5)
            d = (np.stack([uu, vv, np.ones_like(uu)], -1).reshape(-1, 3) @ Kinv.T)[:, None, :]  # z = 1
            p = np.cross(d, e2[None])
            det = (p * e1[None]).sum(-1)
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = 1.0 / det
                bu = (-a[None] * p).sum(-1) * inv
                bv = (d * q[None]).sum(-1) * inv
                t = (e2[None] * q[None]).sum(-1) * inv
            ok = (np.abs(det) > 1e-15) & (bu >= 0) & (bv >= 0) & (bu + bv <= 1) & (t > 0.01)
            t = np.where(ok, t, np.inf)
            j = t.argmin(1)
            tt = t[np.arange(len(j)), j]
            hit = np.isfinite(tt)
            dd = np.where(hit, tt, 0.0).reshape(i1 - i0, j1 - j0)
            fc = np.where(hit, sel[j], -1).reshape(i1 - i0, j1 - j0)
            depth[i0:i1, j0:j1], face[i0:i1, j0:j1] = dd, fc
    return depth, face
