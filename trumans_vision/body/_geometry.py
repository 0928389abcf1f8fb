"""The gender-independent geometry of one mannequin model type: the rest surface and eyeballs put in
the final vertex order (grouped by owner joint, with the ``smplx.vertex_ids`` landmarks at their body
places), skinning weights, shape and expression fields, face landmarks and the joint regressor."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from . import _rig, _sdf, _shape, _surface
from . import skeleton as sk

__all__ = ["geometry"]

_EYE_RADIUS = 0.0125
_NUM_LEFTOVER = 15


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


_CACHE: dict[str, dict] = {}


def geometry(model_type: str) -> dict:
    """Gender-independent geometry of one model type (cached in-process)."""
    if model_type in _CACHE:
        return _CACHE[model_type]
    body, bfaces, bmirror = _surface.body_surface(model_type)
    nb = len(body)
    parts = [body]
    faces = [bfaces]
    mirror = [bmirror]
    eye_slices = []
    if model_type == "smplx":
        eyec = sk.rest_joints("smplx")[sk.SMPLX_JOINT_NAMES.index("left_eye_smplhf")]
        ev, ef = _surface.uv_sphere(eyec, _EYE_RADIUS)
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
    owners = _rig.owner_index(names, model_type)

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
    nose_pt = _surface.on_surface(np.array([[0.0, 0.652, 0.125]]))[0]
    on_plane = np.nonzero(bmirror == np.arange(nb))[0]
    nose = int(on_plane[np.argmin(np.linalg.norm(verts[on_plane] - nose_pt, axis=1))])
    place(ids["nose"], nose)
    used.add(nose)
    if model_type == "smplx":
        place(ids["leye"], eye_slices[0].start)
        place(ids["reye"], eye_slices[1].start)
    else:
        ep = _surface.on_surface(np.array([[0.032, 0.683, 0.11]]))[0]
        _, le = btree.query(ep)
        place(ids["leye"], int(le))
        place(ids["reye"], int(bmirror[le]))
        used.update({int(le), int(bmirror[le])})
    for li, ri, p in pairs:
        _, cand = btree.query(_surface.on_surface(p[None])[0], k=8)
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
    res = 1.0 if model_type == "smplx" else _surface.BODY_VERTS["smpl"] / _surface.BODY_VERTS["smplx"]
    step = 0.5 * res * np.clip(radius / 0.07, 0.12, 1.0)
    nj = sk.num_joints(model_type)
    weights = _rig.skin_weights(owners, faces[:nbf], nv, nj, step)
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
    geo["J_regressor"] = _rig.joint_regressor(verts, body_mask, mirror, sk.rest_joints(model_type), model_type,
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
    p = _surface.on_surface(p)
    lf, lb = _surface.closest_face_bary(p, verts, body_faces)
    contour = []
    for b in range(79):
        yaw = np.deg2rad(b - 39 if b < 40 else b - 40) * (1 if b < 40 else -1)
        for t in np.linspace(-1.0, 1.0, 17):
            ang = t * np.pi / 2 * 0.95 + 0.3 * yaw
            contour.append((0.075 * np.sin(ang), 0.625 - 0.045 * np.cos(ang), 0.015 + 0.09 * np.cos(ang)))
    c = _surface.on_surface(np.array(contour))
    df, db = _surface.closest_face_bary(c, verts, body_faces)
    return dict(lmk_faces_idx=lf, lmk_bary_coords=lb, dynamic_lmk_faces_idx=df.reshape(79, 17),
                dynamic_lmk_bary_coords=db.reshape(79, 17, 3))
