"""Named body-part vertex sets, derived from the model's skinning weights and rest geometry.

Each vertex belongs to the joint with its largest skinning weight; parts are unions of those joint
regions, and the contact regions (soles, buttocks) are further cut by the rest-pose normal and height.
Vertices referenced by no face (the mannequin SMPL-X's 15 filler vertices) belong to no part.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from .._checks import check_choice
from . import skeleton as sk

__all__ = ["body_part_vertices", "PART_NAMES"]

PART_NAMES = ("head", "neck", "torso", "buttocks", "left_arm", "right_arm", "left_hand", "right_hand",
              "left_thigh", "right_thigh", "left_leg", "right_leg", "left_foot", "right_foot",
              "left_foot_sole", "right_foot_sole")


def _normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for c in range(3):
        np.add.at(n, f[:, c], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


@functools.lru_cache(maxsize=8)
def _parts_cached(model_type: str, path: str) -> dict[str, np.ndarray]:
    from .shared import shared_body_model

    bm = shared_body_model(model_type, model_path=path)
    m = bm.smplx
    v = m.v_template.cpu().numpy().astype(np.float64)
    f = m.faces_tensor.cpu().numpy()
    w = m.lbs_weights.cpu().numpy()
    names = sk.joint_names(model_type)
    jidx = {n: i for i, n in enumerate(names)}
    dom = w.argmax(1)
    # a midline vertex with equal left/right weights counts for both sides (keeps the sets mirror images)
    from .symmetry import _flip_map_cached, joint_flip_map

    fm = _flip_map_cached(model_type, path)
    dom2 = joint_flip_map(model_type)[w[fm].argmax(1)]
    used = np.zeros(len(v), bool)
    used[np.unique(f)] = True
    n = _normals(v, f)
    joints = (m.J_regressor.cpu().numpy() @ v)[: len(names)]

    def region(*joint_names):
        ids = [jidx[j] for j in joint_names if j in jidx]
        return (np.isin(dom, ids) | np.isin(dom2, ids)) & used

    def side(s):
        fingers = [f"{s}_{fi}{k}" for fi in sk.FINGERS for k in (1, 2, 3)]
        return {
            f"{s}_arm": region(f"{s}_shoulder", f"{s}_elbow"),
            f"{s}_hand": region(f"{s}_wrist", f"{s}_hand", *fingers),
            f"{s}_thigh": region(f"{s}_hip"),
            f"{s}_leg": region(f"{s}_knee"),
            f"{s}_foot": region(f"{s}_ankle", f"{s}_foot"),
        }

    parts = {"head": region("head", "jaw", "left_eye_smplhf", "right_eye_smplhf"), "neck": region("neck"),
             "torso": region("pelvis", "spine1", "spine2", "spine3", "left_collar", "right_collar")}
    parts.update(side("left"))
    parts.update(side("right"))
    floor = v[used, 1].min()
    for s in ("left", "right"):
        foot = parts[f"{s}_foot"]
        parts[f"{s}_foot_sole"] = foot & (n[:, 1] < -0.5) & (v[:, 1] < floor + 0.025)
    pelvis = joints[jidx["pelvis"]]
    hips_y = joints[[jidx["left_hip"], jidx["right_hip"]], 1].mean()
    knee_y = joints[[jidx["left_knee"], jidx["right_knee"]], 1].mean()
    seat = region("pelvis", "left_hip", "right_hip", "spine1")
    parts["buttocks"] = (seat & (n[:, 2] < -0.2) & (v[:, 2] < pelvis[2])
                         & (v[:, 1] < pelvis[1] + 0.03) & (v[:, 1] > hips_y + 0.5 * (knee_y - hips_y)))
    return {k: np.nonzero(parts[k])[0].astype(np.int64) for k in PART_NAMES}


def body_part_vertices(model_type: str = "smplx", model_path: str | Path | None = None) -> dict[str, np.ndarray]:
    """Dict part name -> sorted int64 vertex ids for :data:`PART_NAMES` (head, neck, torso, buttocks,
    left/right arm, hand, thigh, leg, foot, foot_sole) of the model resolved as in ``BodyModel``.

    ``buttocks`` are the back-facing seat vertices between the pelvis and mid-thigh height (they
    overlap ``torso`` and the thighs); ``*_foot_sole`` the downward-facing foot vertices within
    2.5 cm of the lowest vertex.
    """
    from .model import resolve_model_file

    check_choice("model_type", model_type, ("smplx", "smpl"))
    path, _ = resolve_model_file(model_type, "neutral", model_path)
    return {k: v.copy() for k, v in _parts_cached(model_type, str(path)).items()}
