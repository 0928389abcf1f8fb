"""Mannequins: deterministic stand-ins for the licensed SMPL-X and SMPL files, in their official layouts.

Length (~620 lines, over the ~500 guide): the SMPL-X and SMPL generators share every step
(skeleton, skinning, shape space, file layout) and the cache key hashes this file's source, so it
stays one module.

``generate(model_type, gender)`` builds the arrays; :func:`write_mannequins` writes the six files as
``smplx.create`` expects them (``<dir>/smplx/SMPLX_{NEUTRAL,MALE,FEMALE}.npz`` and
``<dir>/smpl/SMPL_{NEUTRAL,MALE,FEMALE}.pkl``, a plain pickle of numpy arrays since smplx reads SMPL
only from ``.pkl``); :func:`mannequin_dir` returns a cached copy (generated on first use).

Geometry: SMPL T-pose convention (metres, y up, facing +z, the body's left at +x, pelvis joint at
the origin, soles at y = -0.93, 1.70 m tall). The body is one closed genus-0 surface, meshed from an
implicit body (:mod:`._sdf`) with finer hands, exactly mirror-symmetric. Counts:

* SMPL: 6890 vertices, 13776 faces (F = 2V - 4: one closed genus-0 surface), 24 joints.
* SMPL-X: 10475 vertices, 20908 faces, 55 joints: the body (9368 vertices, 18732 faces) plus two
  closed eyeballs (546 vertices, 1088 faces each); F = 2V - 42 leaves no closed surface using all
  vertices, so the last 15 vertices (10460-10474) are referenced by no face and sit inside the head,
  skinned to the head joint.

Both share the skeleton (joints 0-21), the shape space (analytic fields, :mod:`._shape`) and the rest
surface (SMPL-X is finer), so copying the 22 shared joints' pose between them gives nearly the same
body. Vertices at the indices of ``smplx.vertex_ids`` (nose, eyes, ears, toes, heels, fingertips) sit
at those body places. Pose blend shapes (posedirs) are zero; shapedirs hold 10 shape components (and
10 expression components for SMPL-X).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import os
import pickle
import shutil
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np
import scipy.optimize
from scipy.spatial import cKDTree

from . import _mesh, _sdf, _shape
from . import skeleton as sk

__all__ = ["generate", "write_mannequins", "mannequin_dir", "MANNEQUIN_VERSION", "COUNTS", "GENDERS",
           "model_filename", "cache_root"]

MANNEQUIN_VERSION = 1
GENDERS = ("neutral", "male", "female")
COUNTS = {"smplx": (10475, 20908, 55), "smpl": (6890, 13776, 24)}
_BODY_VERTS = {"smplx": 9368, "smpl": 6890}
_H0 = {"smplx": 0.0196, "smpl": 0.0228}  # voxel sizes that give genus 0 just under the target count
_EYE_RINGS, _EYE_SEGS, _EYE_RADIUS = 17, 32, 0.0125
_NUM_LEFTOVER = 15
_ROOT_PARENT = 2 ** 32 - 1
_log = logging.getLogger(__name__)


def model_filename(model_type: str, gender: str) -> str:
    """``SMPLX_NEUTRAL.npz`` / ``SMPL_MALE.pkl`` ... (the names ``smplx.create`` looks for)."""
    return f"SMPLX_{gender.upper()}.npz" if model_type == "smplx" else f"SMPL_{gender.upper()}.pkl"


# ---------------------------------------------------------------- surface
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


def _body_surface(model_type: str):
    """Closed genus-0 body mesh with exactly the target vertex count: (V, 3) float64, faces, mirror."""
    target = _BODY_VERTS[model_type]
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


def _uv_sphere(center: np.ndarray, radius: float):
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


def _closest_face_bary(points, verts, faces):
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


def _on_surface(points: np.ndarray) -> np.ndarray:
    return _project(np.asarray(points, dtype=np.float64), 4)


def _special_targets(model_type: str):
    """(vertex_ids index, body point) for the left/midline entries of smplx.vertex_ids; right = mirror."""
    from smplx.vertex_ids import vertex_ids

    ids = vertex_ids["smplx" if model_type == "smplx" else "smplh"]
    tips = {}
    for finger in sk.FINGERS:
        pts, radii, d = sk.finger_chain(finger)
        tips[finger] = pts[3] + d * radii[3]
    left = {
        "lear": (0.091, 0.665, 0.0), "LBigToe": (0.085, -0.915, 0.160), "LSmallToe": (0.150, -0.918, 0.118),
        "LHeel": (0.110, -0.925, -0.092),
        "lthumb": tips["thumb"], "lindex": tips["index"], "lmiddle": tips["middle"], "lring": tips["ring"],
        "lpinky": tips["pinky"],
    }
    right_of = {"lear": "rear", "LBigToe": "RBigToe", "LSmallToe": "RSmallToe", "LHeel": "RHeel"}
    right_of.update({f"l{f}": f"r{f}" for f in sk.FINGERS})
    pairs = [(ids[k], ids[right_of[k]], np.asarray(p, dtype=np.float64)) for k, p in left.items()]
    return ids, pairs


# ---------------------------------------------------------------- skinning and regressors
def _owner_index(names: list[str], model_type: str) -> np.ndarray:
    jn = sk.joint_names(model_type)
    out = []
    for n in names:
        if model_type == "smpl":
            if n == "jaw" or n.endswith("_eye_smplhf"):
                n = "head"
            elif any(f in n for f in sk.FINGERS):
                n = n.split("_")[0] + "_hand"
        out.append(jn.index(n))
    return np.array(out, dtype=np.int64)


def _skin_weights(owners: np.ndarray, faces_body: np.ndarray, nv: int, nj: int, step: float) -> np.ndarray:
    w = np.zeros((nv, nj))
    w[np.arange(nv), owners] = 1.0
    w = _mesh.smooth_vertex_values(w, faces_body, iters=16, step=step)
    w[w < 1e-7] = 0.0
    return w / w.sum(1, keepdims=True)


def _regressor_row(verts: np.ndarray, cand: np.ndarray, target: np.ndarray) -> np.ndarray:
    k = len(cand)
    big = 1e3
    a = np.vstack([big * verts[cand].T, big * np.ones((1, k)), 0.05 * np.eye(k)])
    b = np.concatenate([big * target, [big], 0.05 * np.full(k, 1.0 / k)])
    w, _ = scipy.optimize.nnls(a, b, maxiter=50 * k)
    w /= w.sum()
    return w


def _joint_regressor(verts, body_mask, mirror, joints, model_type, eye_slices):
    names = sk.joint_names(model_type)
    nv = len(verts)
    reg = np.zeros((len(names), nv))
    idx = np.nonzero(body_mask)[0]
    tree = cKDTree(verts[idx])
    for j, name in enumerate(names):
        if name.startswith("right_"):
            continue
        if name == "left_eye_smplhf":
            reg[j, eye_slices[0]] = 1.0 / (eye_slices[0].stop - eye_slices[0].start)
            continue
        k = 24 if any(f in name for f in sk.FINGERS) else 64
        for _ in range(4):
            _, nn = tree.query(joints[j], k=k)
            cand = idx[np.sort(nn)]
            w = _regressor_row(verts, cand, joints[j])
            if np.linalg.norm(w @ verts[cand] - joints[j]) < 2e-3:
                break
            k *= 2
        reg[j, cand] = w
        if not name.startswith("left_"):  # midline joint: make the row mirror-symmetric
            reg[j] = 0.5 * (reg[j] + reg[j, mirror])
    for j, name in enumerate(names):
        if name.startswith("right_"):
            reg[j] = reg[names.index(sk.mirror_name(name)), mirror]
    return reg


def _hand_pca() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Orthonormal 45x45 hand bases (row 0: curl all fingers) and relaxed means, left and right."""
    def basis(sign):
        curl = np.tile([0.0, 0.0, -sign], 15)
        curl /= np.linalg.norm(curl)
        rng = np.random.default_rng(20240 + (sign > 0))
        m = np.vstack([curl, rng.standard_normal((44, 45))])
        q = np.linalg.qr(m.T)[0].T
        if q[0] @ curl < 0:
            q[0] = -q[0]
        return q
    bl, br = basis(1.0), basis(-1.0)
    return bl, br, 0.3 * bl[0], 0.3 * br[0]


# ---------------------------------------------------------------- the generator
_CACHE: dict[str, dict] = {}


def _geometry(model_type: str) -> dict:
    """Gender-independent geometry of one model type (cached in-process)."""
    if model_type in _CACHE:
        return _CACHE[model_type]
    body, bfaces, bmirror = _body_surface(model_type)
    nb = len(body)
    parts = [body]
    faces = [bfaces]
    mirror = [bmirror]
    eye_slices = []
    if model_type == "smplx":
        eyec = sk.rest_joints("smplx")[sk.SMPLX_JOINT_NAMES.index("left_eye_smplhf")]
        ev, ef = _uv_sphere(eyec, _EYE_RADIUS)
        n0 = nb
        er = ev * np.array([-1.0, 1.0, 1.0])
        erf = ef[:, ::-1]
        parts += [ev, er]
        faces += [ef + n0, erf + n0 + len(ev)]
        mirror += [np.arange(len(ev)) + n0 + len(ev), np.arange(len(ev)) + n0]
        eye_slices = [slice(n0, n0 + len(ev)), slice(n0 + len(ev), n0 + 2 * len(ev))]
        nl = n0 + 2 * len(ev)
        left = [(0.0, 0.665, -0.02)] + [(0.02, 0.63 + 0.012 * i, -0.02) for i in range(7)]
        lv = [left[0]]
        lm = [nl]
        for i, p in enumerate(left[1:]):
            lv += [p, (-p[0], p[1], p[2])]
            lm += [nl + 2 + 2 * i, nl + 1 + 2 * i]
        parts.append(np.array(lv))
        mirror.append(np.array(lm))
    verts = np.concatenate(parts)
    faces = np.concatenate(faces)
    mirror = np.concatenate(mirror)
    nv = len(verts)

    # owners (skinning seeds) from the implicit body; eyes and leftovers hard-assigned
    names = _sdf.owner_names(verts[:nb])
    if model_type == "smplx":
        names += ["left_eye_smplhf"] * 546 + ["right_eye_smplhf"] * 546 + ["head"] * _NUM_LEFTOVER
    owners = _owner_index(names, model_type)

    # vertex order: body grouped by owner joint then height; eyes; leftovers; then the smplx special ids
    key_y = -np.round(verts[:nb, 1], 6)
    order = list(np.lexsort((np.round(verts[:nb, 2], 6), np.round(verts[:nb, 0], 6), key_y, owners[:nb])))
    order += list(range(nb, nv))
    ids, pairs = _special_targets(model_type)
    pos_of = {v: i for i, v in enumerate(order)}
    btree = cKDTree(verts[:nb])

    def place(target_index, v):
        p = pos_of[v]
        u = order[target_index]
        order[target_index], order[p] = v, u
        pos_of[v], pos_of[u] = target_index, p

    used = set()
    nose_pt = _on_surface(np.array([[0.0, 0.652, 0.125]]))[0]
    on_plane = np.nonzero(bmirror == np.arange(nb))[0]
    nose = int(on_plane[np.argmin(np.linalg.norm(verts[on_plane] - nose_pt, axis=1))])
    place(ids["nose"], nose)
    used.add(nose)
    if model_type == "smplx":
        place(ids["leye"], eye_slices[0].start)
        place(ids["reye"], eye_slices[1].start)
    else:
        ep = _on_surface(np.array([[0.032, 0.683, 0.11]]))[0]
        _, le = btree.query(ep)
        place(ids["leye"], int(le))
        place(ids["reye"], int(bmirror[le]))
        used.update({int(le), int(bmirror[le])})
    for li, ri, p in pairs:
        _, cand = btree.query(_on_surface(p[None])[0], k=8)
        v = next(int(c) for c in cand if int(c) not in used and bmirror[c] != c)
        place(li, v)
        place(ri, int(bmirror[v]))
        used.update({v, int(bmirror[v])})
    order = np.array(order, dtype=np.int64)
    inv = np.empty_like(order)
    inv[order] = np.arange(nv)
    verts = verts[order]
    faces = inv[faces]
    mirror = inv[mirror[order]]
    owners = owners[order]
    body_mask = np.zeros(nv, bool)
    body_mask[inv[:nb]] = True
    nbf = len(bfaces)
    eye_slices_new = []
    if model_type == "smplx":
        eye_slices_new = [np.sort(inv[np.arange(s.start, s.stop)]) for s in eye_slices]
        assert all(e[-1] - e[0] + 1 == len(e) for e in eye_slices_new)  # each eyeball stays one block
    assert (mirror[mirror] == np.arange(nv)).all()

    # smooth rest-surface quantities shared by the shape space
    normals = _sdf.sdf_gradient(verts)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    radius = _sdf.local_radius(verts)
    # blend widths follow the limb thickness (wide at the hips, narrow at the finger joints) and are
    # the same in metres for both resolutions (diffusion length ~ edge length * sqrt(steps))
    res = 1.0 if model_type == "smplx" else _BODY_VERTS["smpl"] / _BODY_VERTS["smplx"]
    step = 0.5 * res * np.clip(radius / 0.07, 0.12, 1.0)
    nj = sk.num_joints(model_type)
    weights = _skin_weights(owners, faces[:nbf], nv, nj, step)
    # mirror-symmetrize the weights: w[mirror[i], flip(j)] == w[i, j]
    jflip = np.array([sk.joint_names(model_type).index(sk.mirror_name(n)) for n in sk.joint_names(model_type)])
    weights = 0.5 * (weights + weights[mirror][:, jflip])
    sd = _shape.shape_fields(verts, normals, radius)
    sd = 0.5 * (sd + sd[mirror] * np.array([-1.0, 1.0, 1.0])[None, :, None])
    geo = dict(verts=verts, faces=faces, mirror=mirror, weights=weights, shapedirs=sd, normals=normals,
               body_mask=body_mask, num_body_faces=nbf, eye_sets=eye_slices_new, ids=ids)
    if model_type == "smplx":
        ex = _shape.expression_fields(verts, normals)
        ex[~body_mask] = 0.0
        geo["exprdirs"] = 0.5 * (ex + ex[mirror] * np.array([-1.0, 1.0, 1.0])[None, :, None])
        geo.update(_landmarks(verts, faces[:nbf]))
    geo["J_regressor"] = _joint_regressor(verts, body_mask, mirror, sk.rest_joints(model_type), model_type,
                                          [slice(int(e[0]), int(e[-1]) + 1) for e in eye_slices_new])
    _CACHE[model_type] = geo
    return geo


def _landmarks(verts, body_faces):
    """51 static face landmarks and the (79, 17) dynamic contour table, as (face id, barycentric)."""
    pts = []
    for i in range(5):  # brows, right then left
        pts.append((-0.055 + 0.01 * i, 0.712 + 0.004 * min(i, 4 - i)))
    for i in range(5):
        pts.append((0.015 + 0.01 * i, 0.712 + 0.004 * min(i, 4 - i)))
    for i in range(4):  # nose bridge
        pts.append((0.0, 0.690 - 0.012 * i))
    for i in range(5):  # nostrils
        pts.append((-0.014 + 0.007 * i, 0.638))
    for s in (-1, 1):  # eyes
        for a in np.linspace(0, 2 * np.pi, 6, endpoint=False):
            pts.append((s * 0.032 + 0.012 * np.cos(a + np.pi), 0.683 + 0.005 * np.sin(a)))
    for a in np.linspace(0, 2 * np.pi, 12, endpoint=False):  # outer lips
        pts.append((0.025 * np.cos(a + np.pi), 0.612 + 0.009 * np.sin(a)))
    for a in np.linspace(0, 2 * np.pi, 8, endpoint=False):  # inner lips
        pts.append((0.016 * np.cos(a + np.pi), 0.612 + 0.003 * np.sin(a)))
    p = np.array([[x, y, 0.13] for x, y in pts])
    p = _on_surface(p)
    lf, lb = _closest_face_bary(p, verts, body_faces)
    contour = []
    for b in range(79):
        yaw = np.deg2rad(b - 39 if b < 40 else b - 40) * (1 if b < 40 else -1)
        for t in np.linspace(-1.0, 1.0, 17):
            ang = t * np.pi / 2 * 0.95 + 0.3 * yaw
            contour.append((0.075 * np.sin(ang), 0.625 - 0.045 * np.cos(ang), 0.015 + 0.09 * np.cos(ang)))
    c = _on_surface(np.array(contour))
    df, db = _closest_face_bary(c, verts, body_faces)
    return dict(lmk_faces_idx=lf, lmk_bary_coords=lb, dynamic_lmk_faces_idx=df.reshape(79, 17),
                dynamic_lmk_bary_coords=db.reshape(79, 17, 3))


def generate(model_type: str = "smplx", gender: str = "neutral") -> dict[str, np.ndarray]:
    """Arrays of one mannequin file in the official layout (float32 / int64), keys as smplx reads them."""
    from .._checks import check_choice

    check_choice("model_type", model_type, ("smplx", "smpl"))
    check_choice("gender", gender, GENDERS)
    geo = _geometry(model_type)
    nv, _, nj = COUNTS[model_type]
    verts = geo["verts"] + geo["shapedirs"] @ _shape.GENDER_BETAS[gender]
    shapedirs = geo["shapedirs"]
    if model_type == "smplx":
        shapedirs = np.concatenate([shapedirs, geo["exprdirs"]], axis=2)
    reg = geo["J_regressor"]
    par = sk.parents(model_type)
    kin = np.stack([np.where(par < 0, _ROOT_PARENT, par), np.arange(nj)]).astype(np.int64)
    npose = (nj - 1) * 9
    out = {
        "v_template": verts.astype(np.float32),
        "f": geo["faces"].astype(np.int32 if model_type == "smplx" else np.uint32),
        "shapedirs": shapedirs.astype(np.float32),
        "posedirs": np.zeros((nv, 3, npose), dtype=np.float32),
        "J_regressor": reg.astype(np.float32),
        "kintree_table": kin,
        "weights": geo["weights"].astype(np.float32),
    }
    if model_type == "smplx":
        bl, br, ml, mr = _hand_pca()
        out.update(hands_componentsl=bl.astype(np.float32), hands_componentsr=br.astype(np.float32),
                   hands_meanl=ml.astype(np.float32), hands_meanr=mr.astype(np.float32),
                   lmk_faces_idx=geo["lmk_faces_idx"], lmk_bary_coords=geo["lmk_bary_coords"],
                   dynamic_lmk_faces_idx=geo["dynamic_lmk_faces_idx"],
                   dynamic_lmk_bary_coords=geo["dynamic_lmk_bary_coords"])
    else:
        out.update(J=(reg @ verts).astype(np.float32), vert_sym_idxs=geo["mirror"].astype(np.int64),
                   bs_style="lbs", bs_type="lrotmin")
    out["mannequin_version"] = np.array(MANNEQUIN_VERSION, dtype=np.int64)
    out["flip_map"] = geo["mirror"].astype(np.int64)
    return out


# ---------------------------------------------------------------- files and cache
def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """A compressed .npz with fixed zip timestamps, so the bytes are the same on every run."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for k, v in arrays.items():
            info = zipfile.ZipInfo(k + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            b = io.BytesIO()
            np.lib.format.write_array(b, np.asarray(v), allow_pickle=False)
            zf.writestr(info, b.getvalue(), compresslevel=6)
    return buf.getvalue()


def _pkl_bytes(arrays: dict) -> bytes:
    return pickle.dumps(dict(arrays), protocol=2)


def write_mannequins(out_dir: str | Path, *, use_cache: bool = True) -> dict[str, Path]:
    """Write the six mannequin files under ``out_dir`` in the layout ``smplx.create(out_dir, ...)`` reads.

    Returns ``{"smplx/neutral": Path(".../smplx/SMPLX_NEUTRAL.npz"), ..., "smpl/female": ...}``.
    Every file is written to a temporary name and renamed; the bytes are identical on every run, so
    with ``use_cache`` the files are copied from a complete cache of this generator version when
    there is one (see :func:`mannequin_dir`) instead of being generated again.
    """
    from ..io import atomic_write_bytes

    out_dir = Path(out_dir)
    cached = _cache_folder()
    from_cache = use_cache and _complete(cached) and cached.resolve() != out_dir.resolve()
    paths = {}
    for model_type in ("smplx", "smpl"):
        for gender in GENDERS:
            rel = Path(model_type) / model_filename(model_type, gender)
            if from_cache:
                data = (cached / rel).read_bytes()
            else:
                arrays = generate(model_type, gender)
                data = _npz_bytes(arrays) if model_type == "smplx" else _pkl_bytes(arrays)
            atomic_write_bytes(out_dir / rel, data)
            paths[f"{model_type}/{gender}"] = out_dir / rel
    return paths


def generator_digest() -> str:
    """Short hash of the generator's source files: a cache made by other code is never reused."""
    h = hashlib.sha256(str(MANNEQUIN_VERSION).encode())
    here = Path(__file__).resolve().parent
    for name in ("mannequin.py", "_sdf.py", "_mesh.py", "_shape.py", "skeleton.py"):
        h.update((here / name).read_bytes())
    return h.hexdigest()[:10]


def _cache_folder() -> Path:
    return cache_root() / f"mannequins-v{MANNEQUIN_VERSION}-{generator_digest()}"


def cache_root() -> Path:
    """$TRUMANS_VISION_CACHE, else $XDG_CACHE_HOME/trumans_vision, else ~/.cache/trumans_vision."""
    if os.environ.get("TRUMANS_VISION_CACHE"):
        return Path(os.environ["TRUMANS_VISION_CACHE"]).expanduser()
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]).expanduser() / "trumans_vision"
    return Path.home() / ".cache" / "trumans_vision"


def _complete(d: Path) -> bool:
    return all((d / m / model_filename(m, g)).is_file() for m in ("smplx", "smpl") for g in GENDERS)


def mannequin_dir() -> Path:
    """The cached mannequin folder (``<cache>/mannequins-v<N>-<source hash>``), generated on first use.

    Usable as ``smplx.create(mannequin_dir(), model_type="smplx", ...)``. Generation writes into a
    temporary folder that is renamed into place under a file lock, so concurrent first uses (data
    loader workers, parallel test runs) generate once and never see a partial folder.
    """
    final = _cache_folder()
    if _complete(final):
        return final
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        if not os.access(final.parent, os.W_OK):
            raise PermissionError(f"{final.parent} is not writable")
    except OSError as e:  # read-only home: fall back to a per-user temporary folder
        fallback = Path(tempfile.gettempdir()) / f"trumans_vision-{os.getuid() if hasattr(os, 'getuid') else 0}"
        _log.warning("cannot use the cache folder (%s); using %s", e, fallback)
        final = fallback / final.name
        if _complete(final):
            return final
        final.parent.mkdir(parents=True, exist_ok=True)
    with _lock(final.parent / ".mannequins.lock"):  # one process generates, the others wait for it
        if _complete(final):
            return final
        _log.info("generating the mannequin body models in %s (once, about ten seconds)", final)
        tmp = Path(tempfile.mkdtemp(prefix=".mannequins-", dir=final.parent))
        try:
            t0 = time.perf_counter()
            write_mannequins(tmp, use_cache=False)
            (tmp / "README.txt").write_text(
                "trumans-vision mannequin body models (generated, NOT the licensed SMPL/SMPL-X models).\n"
                f"version {MANNEQUIN_VERSION}, generated in {time.perf_counter() - t0:.1f} s\n")
            if final.exists():  # an incomplete leftover
                shutil.rmtree(final, ignore_errors=True)
            os.rename(tmp, final)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
    return final


@contextlib.contextmanager
def _lock(path: Path):
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: rely on the atomic rename alone
        yield
        return
    with open(path, "a+") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def file_digest(path: str | Path) -> str:
    """sha256 of a file (used to check that generation is byte-for-byte deterministic)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
