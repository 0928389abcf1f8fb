"""Triangle-mesh helpers for the mannequin generator: voxel boundary surfaces, mirror-paired edge
splits, Laplacian relaxation and closedness checks. Everything is numpy, deterministic and x-mirror
aware (``mirror`` is the vertex permutation that maps (x, y, z) to (-x, y, z)).
"""

from __future__ import annotations

import numpy as np
import scipy.ndimage as ndi
import scipy.sparse as sp

__all__ = ["make_well_composed", "voxel_surface", "unique_edges", "adjacency", "vertex_normals",
           "split_edges_to", "check_closed", "smooth_vertex_values"]


def _sym(inside: np.ndarray) -> np.ndarray:
    return inside | inside[::-1]


def make_well_composed(inside: np.ndarray, max_iter: int = 50) -> np.ndarray:
    """Keep the largest 6-connected solid, fill cavities and add voxels until no critical edge or
    vertex configuration is left (so the boundary is a 2-manifold). Keeps x-mirror symmetry."""
    inside = inside.copy()
    for _ in range(max_iter):
        lab, n = ndi.label(inside)
        if n > 1:
            sizes = ndi.sum(np.ones_like(lab), lab, index=np.arange(1, n + 1))
            inside = lab == (1 + int(np.argmax(sizes)))
            inside = _sym(inside)
        out_lab, _ = ndi.label(~inside)
        border = np.unique(np.concatenate([out_lab[[0, -1]].ravel(), out_lab[:, [0, -1]].ravel(),
                                           out_lab[:, :, [0, -1]].ravel()]))
        inside = ~np.isin(out_lab, border[border > 0])
        add = np.zeros_like(inside)
        v = inside
        # critical edges: along z (i, j plane), along x (j, k plane), along y (i, k plane)
        A, B, C, D = v[:-1, :-1, :], v[1:, :-1, :], v[:-1, 1:, :], v[1:, 1:, :]
        add[:-1, 1:, :] |= A & D & ~B & ~C
        add[1:, 1:, :] |= B & C & ~A & ~D
        A, B, C, D = v[:, :-1, :-1], v[:, 1:, :-1], v[:, :-1, 1:], v[:, 1:, 1:]
        add[:, 1:, :-1] |= A & D & ~B & ~C
        add[:, :-1, :-1] |= B & C & ~A & ~D
        A, B, C, D = v[:-1, :, :-1], v[1:, :, :-1], v[:-1, :, 1:], v[1:, :, 1:]
        add[:-1, :, 1:] |= A & D & ~B & ~C
        add[1:, :, 1:] |= B & C & ~A & ~D
        # critical vertices: 2 opposite corners in (others out), or 2 opposite corners out (others in)
        c = {(a, b, d): v[a:v.shape[0] - 1 + a, b:v.shape[1] - 1 + b, d:v.shape[2] - 1 + d]
             for a in (0, 1) for b in (0, 1) for d in (0, 1)}
        count = sum(x.astype(np.int8) for x in c.values())
        for p, q in (((0, 0, 0), (1, 1, 1)), ((1, 0, 0), (0, 1, 1)), ((0, 1, 0), (1, 0, 1)), ((0, 0, 1), (1, 1, 0))):
            two = (count == 2) & c[p] & c[q]
            six = (count == 6) & ~c[p] & ~c[q]
            lift = (p[0], q[1], p[2])  # p moved to q's y
            sl = tuple(slice(o, s - 1 + o) for o, s in zip(lift, v.shape))
            add[sl] |= two
            hi = p if p[1] == 1 else q  # the out corner with the larger y
            sl = tuple(slice(o, s - 1 + o) for o, s in zip(hi, v.shape))
            add[sl] |= six
        add &= ~inside
        if not add.any():
            return inside
        inside = _sym(inside | add)
    raise RuntimeError("voxel set did not become well-composed")


def voxel_surface(inside: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boundary of a voxel set as triangles. ``inside`` (nx, ny, nz) bool with nx even and a False border.

    Returns corner indices (V, 3) int64 (grid corners, corner i at x index i), faces (F, 3) int64
    (counter-clockwise seen from outside) and the mirror map (V,) int64 (corner i -> nx - i).
    Quad diagonals are chosen mirror-consistently, so the face set is mirror-symmetric.
    """
    nx, ny, nz = inside.shape
    cn = np.array([nx + 1, ny + 1, nz + 1])
    i0 = nx // 2
    quads = []
    v = inside
    # x faces
    d = v[:-1, :, :] != v[1:, :, :]
    i, j, k = np.nonzero(d)
    pos = v[i, j, k]  # inside at i -> normal +x
    i = i + 1
    q = np.stack([np.stack([i, j, k], 1), np.stack([i, j + 1, k], 1), np.stack([i, j + 1, k + 1], 1),
                  np.stack([i, j, k + 1], 1)], 1)
    quads.append((q, pos, np.zeros(len(i), bool)))
    # y faces: corners in (z, x) order
    d = v[:, :-1, :] != v[:, 1:, :]
    i, j, k = np.nonzero(d)
    pos = v[i, j, k]
    j = j + 1
    q = np.stack([np.stack([i, j, k], 1), np.stack([i, j, k + 1], 1), np.stack([i + 1, j, k + 1], 1),
                  np.stack([i + 1, j, k], 1)], 1)
    quads.append((q, pos, i < i0))  # on the -x side use the other diagonal
    # z faces: corners in (x, y) order
    d = v[:, :, :-1] != v[:, :, 1:]
    i, j, k = np.nonzero(d)
    pos = v[i, j, k]
    k = k + 1
    q = np.stack([np.stack([i, j, k], 1), np.stack([i + 1, j, k], 1), np.stack([i + 1, j + 1, k], 1),
                  np.stack([i, j + 1, k], 1)], 1)
    quads.append((q, pos, i < i0))
    tris = []
    for q, pos, other in quads:
        # triangulate in the outward order of a +normal quad with the mirror-consistent diagonal,
        # then reverse the triangles of quads whose normal points the other way
        ta = np.concatenate([q[~other][:, [0, 1, 2]], q[~other][:, [0, 2, 3]]])
        tb = np.concatenate([q[other][:, [0, 1, 3]], q[other][:, [1, 2, 3]]])
        pa = np.concatenate([pos[~other], pos[~other]])
        pb = np.concatenate([pos[other], pos[other]])
        t = np.concatenate([ta, tb])
        p = np.concatenate([pa, pb])
        t = np.where(p[:, None, None], t, t[:, ::-1])
        tris.append(t)
    tris = np.concatenate(tris)  # (F, 3, 3) corner triplets
    lin = (tris[..., 0] * cn[1] + tris[..., 1]) * cn[2] + tris[..., 2]
    uniq, inv = np.unique(lin.ravel(), return_inverse=True)
    faces = inv.reshape(-1, 3).astype(np.int64)
    corners = np.stack([uniq // (cn[1] * cn[2]), (uniq // cn[2]) % cn[1], uniq % cn[2]], 1)
    mirror_lin = ((nx - corners[:, 0]) * cn[1] + corners[:, 1]) * cn[2] + corners[:, 2]
    mirror = np.searchsorted(uniq, mirror_lin)
    if not np.array_equal(uniq[mirror], mirror_lin):
        raise RuntimeError("voxel surface is not mirror-symmetric")
    return corners.astype(np.int64), faces, mirror.astype(np.int64)


def unique_edges(faces: np.ndarray) -> np.ndarray:
    """Sorted unique undirected edges (E, 2) int64."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.sort(e, axis=1)
    return np.unique(e, axis=0)


def adjacency(faces: np.ndarray, n: int) -> sp.csr_matrix:
    """Symmetric 0/1 vertex adjacency (n, n) CSR float64."""
    e = unique_edges(faces)
    a = sp.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n))
    return a.tocsr()


def vertex_normals(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (V, 3) float64 (zero for unreferenced vertices)."""
    v = np.asarray(verts, dtype=np.float64)
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    n = np.zeros_like(v)
    for c in range(3):
        np.add.at(n, faces[:, c], fn)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.where(norm > 0, n / np.maximum(norm, 1e-30), 0.0)


def smooth_vertex_values(values: np.ndarray, faces: np.ndarray, iters: int, step) -> np.ndarray:
    """Uniform-Laplacian diffusion of per-vertex values (V, C) over the mesh graph.

    ``step`` is a scalar or a per-vertex (V,) array in [0, 1]; each iteration replaces a value by
    ``(1 - step) * value + step * mean(neighbours)`` (so rows summing to 1 keep summing to 1).
    """
    n = values.shape[0]
    a = adjacency(faces, n)
    deg = np.asarray(a.sum(axis=1)).ravel()
    has = deg > 0
    step = np.broadcast_to(np.asarray(step, dtype=np.float64), (n,))[has, None]
    out = values.astype(np.float64).copy()
    for _ in range(iters):
        avg = a @ out
        avg[has] /= deg[has, None]
        out[has] = (1.0 - step) * out[has] + step * avg[has]
    return out


def check_closed(faces: np.ndarray) -> tuple[bool, int]:
    """(every undirected edge is used by exactly two faces with opposite directions, Euler characteristic)."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    und = np.sort(e, axis=1)
    uniq, counts = np.unique(und, axis=0, return_counts=True)
    directed = np.unique(e, axis=0)
    ok = bool((counts == 2).all()) and len(directed) == len(e)
    nv = len(np.unique(faces))
    return ok, int(nv - len(uniq) + len(faces))


def split_edges_to(verts: np.ndarray, faces: np.ndarray, mirror: np.ndarray, target: int):
    """Split the longest edges (in mirror pairs) until there are exactly ``target`` vertices.

    Each split keeps the surface closed and its genus (+1 vertex, +2 faces). Returns (verts, faces, mirror).
    """
    verts = [tuple(p) for p in np.asarray(verts, dtype=np.float64)]
    faces = [list(f) for f in faces]
    mirror = list(mirror)
    emap: dict[tuple[int, int], list[int]] = {}
    for fi, f in enumerate(faces):
        for a in range(3):
            u, w = f[a], f[(a + 1) % 3]
            emap.setdefault((min(u, w), max(u, w)), []).append(fi)

    def split(u, w):
        fs = emap.pop((min(u, w), max(u, w)))
        pu, pw = np.array(verts[u]), np.array(verts[w])
        n = len(verts)
        verts.append(tuple((pu + pw) / 2.0))
        mirror.append(n)
        for fi in fs:
            f = faces[fi]
            a = f.index(u)
            if f[(a + 1) % 3] == w:
                x, y, c = u, w, f[(a + 2) % 3]
            else:
                x, y, c = w, u, f[(f.index(w) + 2) % 3]
            # f = (x, y, c) -> (x, n, c), (n, y, c)
            faces[fi] = [x, n, c]
            nf = len(faces)
            faces.append([n, y, c])
            emap.setdefault((min(x, n), max(x, n)), []).append(fi)
            lst = emap[(min(y, c), max(y, c))]
            lst[lst.index(fi)] = nf
            emap.setdefault((min(n, y), max(n, y)), []).append(nf)
            emap.setdefault((min(n, c), max(n, c)), []).append(fi)
            emap[(min(n, c), max(n, c))].append(nf)
        return n

    while len(verts) < target:
        need = target - len(verts)
        v = np.array(verts)
        keys = np.array(list(emap.keys()), dtype=np.int64)
        length = np.linalg.norm(v[keys[:, 0]] - v[keys[:, 1]], axis=1)
        order = np.lexsort((keys[:, 1], keys[:, 0], -length))
        touched: set[int] = set()
        mir = np.array(mirror)
        done_any = False
        for idx in order:
            if need <= 0:
                break
            u, w = int(keys[idx, 0]), int(keys[idx, 1])
            mu, mw = int(mir[u]), int(mir[w])
            e1 = (min(u, w), max(u, w))
            e2 = (min(mu, mw), max(mu, mw))
            if e1 not in emap or e2 not in emap:
                continue
            self_mirror = e1 == e2
            if (1 if self_mirror else 2) > need:
                continue
            fs = set(emap[e1]) | set(emap[e2])
            if fs & touched:
                continue
            if not self_mirror and set(emap[e1]) & set(emap[e2]):
                continue
            n1 = split(u, w)
            if self_mirror:
                need -= 1
            else:
                n2 = split(mu, mw)
                mirror[n1], mirror[n2] = n2, n1
                need -= 2
            done_any = True
            for fi in fs:
                touched.add(fi)
            touched.update(range(len(faces) - (2 if self_mirror else 4), len(faces)))
        if not done_any:
            raise RuntimeError("could not split edges to reach the vertex count")
    return np.array(verts), np.array(faces, dtype=np.int64), np.array(mirror, dtype=np.int64)
