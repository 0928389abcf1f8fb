"""The mannequin's implicit body: a smooth union of ellipsoids, round cones and rounded boxes.

``body_sdf(points)`` is an approximate signed distance (metres, negative inside) in the rest frame of
:mod:`trumans_vision.body.skeleton`; it is exactly mirror-symmetric (evaluated at ``|x|``).
``owner_names(points)`` names, for each point, the joint whose bone the nearest primitive belongs to
(the seed of the skinning weights). ``hand_warp`` is the grid-to-body map that gives the hands a
finer mesh.
"""

from __future__ import annotations

import numpy as np

from . import skeleton as sk

__all__ = ["body_sdf", "sdf_gradient", "sdf_and_gradient", "owner_names", "hand_warp", "HAND_CENTER", "local_radius"]

_J = {name: p for name, p in zip(sk.SMPLX_JOINT_NAMES, sk.rest_joints("smplx"))}
HAND_CENTER = np.array([0.775, 0.435, 0.005])
_WARP_K, _WARP_R0, _WARP_R1 = 2.5, 0.25, 0.70


# ---------------------------------------------------------------- primitives (points (N, 3) float64)
def _ellipsoid(p, c, r):
    q = (p - c) / r
    k0 = np.linalg.norm(q, axis=1)
    k1 = np.linalg.norm(q / r, axis=1)
    return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)


def _cone(p, a, b, ra, rb):
    ba = b - a
    t = np.clip(((p - a) @ ba) / (ba @ ba), 0.0, 1.0)
    d = np.linalg.norm(p - (a + t[:, None] * ba), axis=1)
    return d - (ra + t * (rb - ra))


def _rbox(p, c, half, r):
    q = np.abs(p - c) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return outside + inside - r


def _smin(values: list[np.ndarray], k: float) -> np.ndarray:
    """Log-sum-exp smooth minimum (commutative, associative up to rounding, C-infinity)."""
    v = np.stack(values)
    m = v.min(axis=0)
    return m - k * np.log(np.exp(-(v - m) / k).sum(axis=0))


def _mirror(v):
    v = np.array(v, dtype=np.float64)
    v[0] = -v[0]
    return v


# ---------------------------------------------------------------- the body, as (group, kind, params, owner)
def _primitives():
    J = _J
    prims = []

    def add(group, kind, params, owner, radius):
        prims.append((group, kind, params, owner, radius))

    # torso (midline); owner "torso" is split by height, "upper_chest" by |x|
    add("core", "ell", ((0.0, -0.030, -0.005), (0.165, 0.120, 0.110)), "torso", 0.13)
    add("core", "ell", ((0.0, 0.100, 0.005), (0.150, 0.120, 0.105)), "torso", 0.12)
    add("core", "ell", ((0.0, 0.300, 0.005), (0.165, 0.150, 0.110)), "torso", 0.13)
    add("core", "cone", ((-0.165, 0.425, -0.015), (0.165, 0.425, -0.015), 0.055, 0.055), "upper_chest", 0.06)
    add("core", "cone", ((0.0, 0.430, -0.015), (0.0, 0.600, 0.0), 0.056, 0.050), "neck", 0.05)
    for s in (1.0, -1.0):
        side = "left" if s > 0 else "right"

        def m(v, s=s):
            v = np.array(v, dtype=np.float64)
            v[0] *= s
            return v

        add("core", "ell", (m((0.075, -0.080, -0.055)), (0.085, 0.090, 0.070)), "pelvis", 0.08)
        # leg
        add("core", "cone", (J[f"{side}_hip"], J[f"{side}_knee"], 0.080, 0.052), f"{side}_leg", 0.07)
        add("core", "ell", (m((0.090, -0.200, 0.010)), (0.075, 0.150, 0.080)), f"{side}_leg", 0.07)
        add("core", "cone", (J[f"{side}_knee"], J[f"{side}_ankle"], 0.048, 0.032), f"{side}_leg", 0.045)
        add("core", "ell", (m((0.100, -0.600, -0.025)), (0.048, 0.110, 0.050)), f"{side}_leg", 0.045)
        # arm
        add("core", "ell", (m((0.185, 0.435, -0.015)), (0.070, 0.060, 0.060)), f"{side}_arm", 0.06)
        add("core", "cone", (J[f"{side}_shoulder"], J[f"{side}_elbow"], 0.047, 0.038), f"{side}_arm", 0.045)
        add("core", "cone", (J[f"{side}_elbow"], J[f"{side}_wrist"], 0.040, 0.027), f"{side}_arm", 0.035)
        add("core", "ell", (m((0.520, 0.440, -0.025)), (0.100, 0.042, 0.043)), f"{side}_arm", 0.04)
        # foot
        add(f"foot_{side}", "ell", (m((0.115, -0.905, 0.045)), (0.046, 0.040, 0.125)), f"{side}_footpart", 0.04)
        add(f"foot_{side}", "ell", (m((0.110, -0.895, -0.045)), (0.037, 0.040, 0.045)), f"{side}_footpart", 0.04)
        add(f"foot_{side}", "cone", (J[f"{side}_ankle"], m((0.112, -0.900, -0.030)), 0.034, 0.036),
            f"{side}_footpart", 0.04)
        # hand
        wrist = J[f"{side}_wrist"]
        add(f"hand_{side}", "rbox", (wrist + m((0.043, 0.0, 0.0)), np.array((0.038, 0.007, 0.040)), 0.0085),
            f"{side}_wrist", 0.03)
        for finger in sk.FINGERS:
            pts, radii, _ = sk.finger_chain(finger)
            if s < 0:
                pts = pts * np.array([-1.0, 1.0, 1.0])
            for k in range(3):
                add(f"hand_{side}", "cone", (pts[k], pts[k + 1], radii[k], radii[k + 1]),
                    f"{side}_{finger}{k + 1}", 0.008)
        # face features
        add("face", "ell", (m((0.077, 0.665, 0.0)), (0.014, 0.028, 0.018)), "head", 0.02)
    add("face", "ell", ((0.0, 0.670, 0.015), (0.078, 0.100, 0.095)), "head", 0.09)
    add("face", "ell", ((0.0, 0.605, 0.045), (0.055, 0.045, 0.060)), "jaw", 0.05)
    add("face", "ell", ((0.0, 0.652, 0.103), (0.013, 0.022, 0.017)), "head", 0.015)
    return prims


_PRIMS = _primitives()
_GROUP_K = {"core": 0.022, "face": 0.008, "hand_left": 0.0035, "hand_right": 0.0035,
            "foot_left": 0.012, "foot_right": 0.012}
_JOIN_K = 0.010


def _eval_prim(kind, params, p):
    if kind == "ell":
        return _ellipsoid(p, np.asarray(params[0]), np.asarray(params[1]))
    if kind == "cone":
        return _cone(p, np.asarray(params[0], dtype=np.float64), np.asarray(params[1], dtype=np.float64),
                     params[2], params[3])
    return _rbox(p, np.asarray(params[0]), np.asarray(params[1]), params[2])


def _prim_box(kind, params):
    if kind == "ell":
        c, r = np.asarray(params[0], dtype=np.float64), np.asarray(params[1], dtype=np.float64)
        return c - r, c + r
    if kind == "cone":
        a, b = np.asarray(params[0], dtype=np.float64), np.asarray(params[1], dtype=np.float64)
        r = max(params[2], params[3])
        return np.minimum(a, b) - r, np.maximum(a, b) + r
    c, half = np.asarray(params[0], dtype=np.float64), np.asarray(params[1], dtype=np.float64)
    return c - half - params[2], c + half + params[2]


_GROUPS = list(dict.fromkeys(g for g, *_rest in _PRIMS))
# primitives farther than 8 k (their group's blend width) from a point are left out of its smooth
# minimum: their weight there is below exp(-8)
_BOXES = [tuple(b + s * 8.0 * _GROUP_K[g] for b, s in zip(_prim_box(kind, params), (-1.0, 1.0)))
          for g, kind, params, _o, _r in _PRIMS]


def _prim_values(points: np.ndarray, cull: bool = False) -> np.ndarray:
    """(P, N) primitive values; with ``cull`` the ones outside a primitive's box are +inf."""
    out = np.full((len(_PRIMS), len(points)), np.inf)
    for i, (_g, kind, params, _o, _r) in enumerate(_PRIMS):
        if cull:
            lo, hi = _BOXES[i]
            sel = np.nonzero(((points >= lo) & (points <= hi)).all(axis=1))[0]
            out[i, sel] = _eval_prim(kind, params, points[sel])
        else:
            out[i] = _eval_prim(kind, params, points)
    return out


def _smin_rows(v: np.ndarray, k: float) -> np.ndarray:
    m = v.min(axis=0)
    finite = np.isfinite(m)
    out = np.full(v.shape[1], np.inf)
    d = v[:, finite] - m[finite]
    out[finite] = m[finite] - k * np.log(np.exp(-d / k).sum(axis=0))
    return out


def body_sdf(points: np.ndarray) -> np.ndarray:
    """Approximate signed distance to the mannequin surface, (N,) float64 metres (< 0 inside)."""
    p = np.array(points, dtype=np.float64).reshape(-1, 3)
    p[:, 0] = np.abs(p[:, 0])
    order = np.argsort(p[:, 0], kind="stable")
    ps = p[order]
    xs = ps[:, 0]
    n = len(ps)
    gmin = {g: np.full(n, np.inf) for g in _GROUPS}
    gsum = {g: np.zeros(n) for g in _GROUPS}
    hits = []
    for (g, kind, params, _o, _r), (lo, hi) in zip(_PRIMS, _BOXES):
        a, b = np.searchsorted(xs, lo[0], "left"), np.searchsorted(xs, hi[0], "right")
        sub = ps[a:b]
        sel = a + np.nonzero((sub[:, 1] >= lo[1]) & (sub[:, 1] <= hi[1]) & (sub[:, 2] >= lo[2])
                             & (sub[:, 2] <= hi[2]))[0]
        v = _eval_prim(kind, params, ps[sel])
        gmin[g][sel] = np.minimum(gmin[g][sel], v)
        hits.append((g, sel, v))
    for g, sel, v in hits:
        gsum[g][sel] += np.exp(-(v - gmin[g][sel]) / _GROUP_K[g])
    gvals = []
    for g in _GROUPS:
        m = gmin[g]
        fin = np.isfinite(m)
        val = np.full(n, np.inf)
        val[fin] = m[fin] - _GROUP_K[g] * np.log(gsum[g][fin])
        gvals.append(val)
    f = _smin_rows(np.stack(gvals), _JOIN_K)
    f = np.where(np.isfinite(f), f, 1.0)  # far from every primitive
    # flat soles: smooth intersection with the half-space y > FLOOR_Y
    f = -_smin([-f, ps[:, 1] - sk.FLOOR_Y], 0.004)
    out = np.empty(n)
    out[order] = f
    return out


def sdf_and_gradient(points: np.ndarray, eps: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """:func:`body_sdf` (N,) and its central-difference gradient (N, 3), from one batched evaluation."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(p)
    offs = np.concatenate([np.zeros((1, 3)), eps * np.eye(3), -eps * np.eye(3)])
    f = body_sdf((p[None] + offs[:, None]).reshape(-1, 3)).reshape(7, n)
    g = (f[1:4] - f[4:7]).T / (2 * eps)
    return f[0], g


def sdf_gradient(points: np.ndarray, eps: float = 1e-4) -> np.ndarray:
    """Central-difference gradient of :func:`body_sdf`, (N, 3) float64."""
    return sdf_and_gradient(points, eps)[1]


def local_radius(points: np.ndarray, tau: float = 0.01) -> np.ndarray:
    """A smooth local thickness (metres): primitive radii blended by closeness, (N,) float64."""
    p = np.array(points, dtype=np.float64).reshape(-1, 3)
    p[:, 0] = np.abs(p[:, 0])
    vals = _prim_values(p)
    radii = np.array([r for *_rest, r in _PRIMS])[:, None]
    w = np.exp(-(vals - vals.min(axis=0)) / tau)
    return (w * radii).sum(axis=0) / w.sum(axis=0)


def owner_names(points: np.ndarray) -> list[str]:
    """SMPL-X joint name owning each point (the bone of the closest primitive), list of N names."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    q = p.copy()
    q[:, 0] = np.abs(q[:, 0])
    vals = _prim_values(q)
    best = vals.argmin(axis=0)
    out = []
    J = _J
    for i, b in enumerate(best):
        owner = _PRIMS[b][3]
        x, y, z = p[i]
        side = "left" if x >= 0 else "right"
        if owner == "torso":
            name = ("pelvis" if y < J["spine1"][1] else "spine1" if y < J["spine2"][1]
                    else "spine2" if y < J["spine3"][1] else "spine3")
        elif owner == "upper_chest":
            name = "spine3" if abs(x) < 0.06 else f"{side}_collar"
        elif owner.endswith("_leg"):
            name = f"{side}_hip" if y > J["left_knee"][1] else f"{side}_knee"
        elif owner.endswith("_arm"):
            ax = abs(x)
            name = f"{side}_shoulder" if ax < J["left_elbow"][0] else f"{side}_elbow"
        elif owner.endswith("_footpart"):
            name = f"{side}_ankle" if z < J["left_foot"][2] else f"{side}_foot"
        elif owner.startswith(("left_", "right_")):
            name = f"{side}_{owner.split('_', 1)[1]}"
        else:
            name = owner
        out.append(name)
    return out


# ---------------------------------------------------------------- grid -> body map (finer hands)
def _rho(s):
    a = 1.0 - 1.0 / _WARP_K
    t = np.clip((s - _WARP_R0) / (_WARP_R1 - _WARP_R0), 0.0, 1.0)
    S = t * t * (3.0 - 2.0 * t)
    return s - a * s * (1.0 - S)


def hand_warp(u: np.ndarray) -> np.ndarray:
    """Map grid-space points (N, 3) to body space: a radial contraction (x 1/2) around each hand."""
    u = np.asarray(u, dtype=np.float64)
    x = u.copy()
    for s in (1.0, -1.0):
        c = HAND_CENTER * np.array([s, 1.0, 1.0])
        d = u - c
        r = np.linalg.norm(d, axis=1)
        sel = r < _WARP_R1
        rs = r[sel]
        scale = np.where(rs > 1e-12, _rho(rs) / np.maximum(rs, 1e-12), 1.0 / _WARP_K)
        x[sel] = c + d[sel] * scale[:, None]
    return x
