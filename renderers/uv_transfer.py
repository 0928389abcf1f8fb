"""UV transfer: move a textured twin's texture coordinates and materials onto a release mesh, face by face.

A textured twin of a release mesh (``Scene_mesh/<scene>.obj``, ``Object_*/Object_mesh/<name>.obj``) lies at
the same relative path under a folder with the suffix ``.glb``, ``.gltf`` or ``.obj`` (+ ``.mtl``)
(:func:`find_textured_twin`); :func:`transfer_uvs` gives each release face the corner UVs of the twin face
with the same three corner positions, else the affine UV map of a coplanar twin face holding its centroid.
Numpy on the CPU, once per mesh and job (the job caches the result).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["SUFFIXES", "find_textured_twin", "transfer_uvs"]

SUFFIXES = (".glb", ".gltf", ".obj")


def find_textured_twin(folder: Path, rel_path: str) -> Path | None:
    """``folder/<rel_path with .glb | .gltf | .obj>`` if one exists (first in that order)."""
    stem = Path(rel_path).with_suffix("")
    for s in SUFFIXES:
        p = Path(folder) / stem.with_suffix(s)
        if p.is_file():
            return p
    return None


def transfer_uvs(vertices: np.ndarray, faces: np.ndarray, textured, *, tol: float = 1e-4, plane_tol: float = 1e-3):
    """Move a textured mesh's UVs and materials onto faces of an untextured mesh with the same triangles.

    A face matches when a textured face has the same three corner positions (each within ``tol`` m,
    in any order); its corners take that face's UVs. A face without such a twin (e.g. the other diagonal
    of a quad) takes the UV map of a textured face it lies on: coplanar within ``plane_tol`` m with its
    centroid inside that face, corners mapped by the face's affine UV map (exact where the surface's UVs
    are affine across both triangulations, as for planar projections). Returns ``corner_uv (F, 3, 2)``
    float32 (NaN where unmatched), ``material (F,)`` int32 (-1 unmatched) and the matched fraction.
    """
    from scipy.spatial import cKDTree

    tv = np.asarray(textured.vertices, np.float32)
    _, cls = np.unique(tv, axis=0, return_inverse=True)                   # seam copies share a class
    cls = cls.reshape(-1).astype(np.int64)
    dist, near = cKDTree(tv.astype(np.float64)).query(np.asarray(vertices, np.float64), distance_upper_bound=tol)
    ok_v = np.isfinite(dist)
    vcls = np.where(ok_v, cls[np.minimum(near, len(tv) - 1)], -1)
    cg = cls[textured.faces]                                              # (G, 3)
    cf = vcls[np.asarray(faces, np.int64)]                                # (F, 3)
    n = int(cls.max()) + 2
    sg, sf = np.sort(cg, 1), np.sort(cf, 1)
    if n ** 3 < 2 ** 62:
        kg = (sg[:, 0] * n + sg[:, 1]) * n + sg[:, 2]
        kf = (sf[:, 0] * n + sf[:, 1]) * n + sf[:, 2]
        order = np.argsort(kg, kind="stable")
        pos = np.searchsorted(kg[order], kf).clip(max=len(kg) - 1)
        g = order[pos]
        hit = (kg[g] == kf) & (cf >= 0).all(1)
    else:  # huge meshes: a dictionary
        first: dict = {}
        for i, key in enumerate(map(tuple, sg)):
            first.setdefault(key, i)
        g = np.array([first.get(tuple(k), -1) for k in sf], np.int64)
        hit = (g >= 0) & (cf >= 0).all(1)
        g = g.clip(min=0)
    corner = np.full((len(faces), 3, 2), np.nan, np.float32)
    mat = np.full(len(faces), -1, np.int32)
    if hit.any():
        fi, gi = np.flatnonzero(hit), g[hit]
        j = (cf[fi][:, :, None] == cg[gi][:, None, :]).argmax(2)          # corner k of f = corner j of g
        corner[fi] = textured.corner_uv[gi[:, None], j]
        mat[fi] = textured.face_material[gi]
    if not hit.all():
        v64, f64, rest = np.asarray(vertices, np.float64), np.asarray(faces, np.int64), np.flatnonzero(~hit)
        for c in range(0, len(rest), 1 << 16):                             # bounded memory on big scenes
            todo = np.zeros(len(faces), bool)
            todo[rest[c:c + (1 << 16)]] = True
            _cover(v64, f64, textured, todo, corner, mat, plane_tol)
    frac = float((mat >= 0).mean()) if len(faces) else 1.0
    return corner, mat, frac


def _cover(v: np.ndarray, f: np.ndarray, textured, todo: np.ndarray, corner, mat, plane_tol: float, k: int = 8):
    """Fill ``corner`` / ``mat`` of faces ``todo`` from a coplanar textured face holding their centroid."""
    from scipy.spatial import cKDTree

    tv = np.asarray(textured.vertices, np.float64)
    tri = tv[textured.faces]                                             # (G, 3, 3)
    fi = np.flatnonzero(todo)
    pts = v[f[fi]]                                                       # (M, 3, 3)
    cen = pts.mean(1)
    _, cand = cKDTree(tri.mean(1)).query(cen, k=min(k, len(tri)))
    cand = cand.reshape(len(fi), -1)
    a, e1, e2 = tri[cand, 0], tri[cand, 1] - tri[cand, 0], tri[cand, 2] - tri[cand, 0]   # (M, k, 3)
    n = np.cross(e1, e2)
    nn = np.linalg.norm(n, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        un = n / nn[..., None]
        off = np.abs(((pts[:, None, :, :] - a[:, :, None, :]) * un[:, :, None, :]).sum(-1)).max(-1)  # (M, k)
        # barycentrics of the centroid and of the corners in each candidate (least squares on the plane)
        g = np.stack([e1, e2], -1)                                        # (M, k, 3, 2)
        gtg_inv = np.linalg.pinv(g)                                       # (M, k, 2, 3)
        bc = np.einsum("mkij,mkj->mki", gtg_inv, cen[:, None] - a)
        bp = np.einsum("mkij,mkcj->mkci", gtg_inv, pts[:, None] - a[:, :, None])   # (M, k, 3 corners, 2)
    inside = (bc >= -1e-6).all(-1) & (bc.sum(-1) <= 1 + 1e-6) & (off <= plane_tol) & (nn > 1e-12)
    ok = inside.any(1)
    if not ok.any():
        return
    best = inside.argmax(1)
    rows = np.flatnonzero(ok)
    gsel = cand[rows, best[rows]]
    b = bp[rows, best[rows]]                                              # (R, 3, 2)
    uvt = np.nan_to_num(textured.corner_uv[gsel].astype(np.float64))      # (R, 3, 2)
    du1, du2 = uvt[:, 1] - uvt[:, 0], uvt[:, 2] - uvt[:, 0]
    uv = uvt[:, None, 0] + b[..., :1] * du1[:, None] + b[..., 1:] * du2[:, None]
    has_uv = ~np.isnan(textured.corner_uv[gsel]).any((1, 2))
    dst = fi[rows]
    corner[dst] = np.where(has_uv[:, None, None], uv, np.nan).astype(np.float32)
    mat[dst] = textured.face_material[gsel]
