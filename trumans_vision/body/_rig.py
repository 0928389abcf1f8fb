"""The mannequin's rig: skinning weights grown from each vertex's owner joint, the joint regressor
(non-negative weights of nearby vertices that reproduce each rest joint) and the hand PCA bases."""

from __future__ import annotations

import numpy as np
import scipy.optimize
from scipy.spatial import cKDTree

from . import _mesh
from . import skeleton as sk

__all__ = ["owner_index", "skin_weights", "joint_regressor", "hand_pca"]


def owner_index(names: list[str], model_type: str) -> np.ndarray:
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


def skin_weights(owners: np.ndarray, faces_body: np.ndarray, nv: int, nj: int, step: float) -> np.ndarray:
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


def joint_regressor(verts, body_mask, mirror, joints, model_type, eye_slices):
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


def hand_pca() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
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
