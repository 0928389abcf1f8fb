"""Kinematic trees, joint names and the mannequins' rest skeleton (SMPL T-pose convention).

Frame: metres, y up, the body faces +z, its LEFT side is at +x, the pelvis joint at the origin,
soles at y = -0.93, top of the head at y = 0.77 (1.70 m). SMPL and SMPL-X mannequins share joints
0-21; SMPL's joints 22/23 (``left_hand``/``right_hand``) sit at the finger knuckles.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SMPLX_JOINT_NAMES", "SMPL_JOINT_NAMES", "SMPLX_PARENTS", "SMPL_PARENTS", "joint_names",
           "parents", "num_joints", "rest_joints", "FLOOR_Y", "HEAD_TOP_Y", "FINGERS", "mirror_name"]

SMPLX_JOINT_NAMES = [
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
    "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "jaw",
    "left_eye_smplhf", "right_eye_smplhf",
] + [f"{side}_{finger}{k}" for side in ("left", "right")
     for finger in ("index", "middle", "pinky", "ring", "thumb") for k in (1, 2, 3)]
SMPL_JOINT_NAMES = SMPLX_JOINT_NAMES[:22] + ["left_hand", "right_hand"]

SMPLX_PARENTS = np.array([
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
    15, 15, 15, 20, 25, 26, 20, 28, 29, 20, 31, 32, 20, 34, 35, 20, 37, 38,
    21, 40, 41, 21, 43, 44, 21, 46, 47, 21, 49, 50, 21, 52, 53], dtype=np.int64)
SMPL_PARENTS = np.array([-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21],
                        dtype=np.int64)

FLOOR_Y = -0.93
HEAD_TOP_Y = 0.77
FINGERS = ("index", "middle", "pinky", "ring", "thumb")

# left side (+x) and midline joints; right joints are mirrored
_BODY = {
    "pelvis": (0.0, 0.0, 0.0),
    "left_hip": (0.085, -0.085, -0.005),
    "spine1": (0.0, 0.105, -0.015),
    "left_knee": (0.100, -0.480, 0.005),
    "spine2": (0.0, 0.235, -0.005),
    "left_ankle": (0.110, -0.860, -0.035),
    "spine3": (0.0, 0.295, 0.0),
    "left_foot": (0.120, -0.905, 0.085),
    "neck": (0.0, 0.500, -0.020),
    "left_collar": (0.070, 0.420, -0.010),
    "head": (0.0, 0.585, 0.000),
    "left_shoulder": (0.180, 0.440, -0.015),
    "left_elbow": (0.440, 0.440, -0.025),
    "left_wrist": (0.700, 0.440, -0.020),
    "jaw": (0.0, 0.620, 0.030),
    "left_eye_smplhf": (0.032, 0.683, 0.088),
}

# finger geometry in the left hand (wrist-relative base, direction angle in the xz plane (deg, + toward +z),
# three phalanx lengths, base and tip radius); the thumb has its own direction vector
_FINGER_SPEC = {
    "index": ((0.083, 0.0, 0.0405), 3.0, (0.037, 0.024, 0.022), 0.0085, 0.0072),
    "middle": ((0.087, 0.0, 0.0135), 1.0, (0.041, 0.027, 0.023), 0.0087, 0.0073),
    "ring": ((0.084, 0.0, -0.0135), -1.0, (0.038, 0.026, 0.022), 0.0083, 0.0070),
    "pinky": ((0.078, 0.0, -0.0405), -3.0, (0.030, 0.020, 0.020), 0.0078, 0.0066),
    "thumb": ((0.020, -0.008, 0.033), None, (0.035, 0.030, 0.028), 0.0105, 0.0085),
}
_THUMB_DIR = np.array([0.60, -0.15, 0.78])


def mirror_name(name: str) -> str:
    """``left_x`` <-> ``right_x``; other names unchanged."""
    if name.startswith("left_"):
        return "right_" + name[5:]
    if name.startswith("right_"):
        return "left_" + name[6:]
    return name


def finger_chain(finger: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Left-hand finger points: (4, 3) base, joint 2, joint 3, tip (metres); radii (4,); direction (3,)."""
    base, angle, lengths, r0, r1 = _FINGER_SPEC[finger]
    wrist = np.array(_BODY["left_wrist"])
    if angle is None:
        d = _THUMB_DIR / np.linalg.norm(_THUMB_DIR)
    else:
        a = np.deg2rad(angle)
        d = np.array([np.cos(a), 0.0, np.sin(a)])
    pts = [wrist + np.array(base)]
    for length in lengths:
        pts.append(pts[-1] + d * length)
    radii = np.linspace(r0, r1, 4)
    return np.array(pts), radii, d


def _left_positions() -> dict[str, np.ndarray]:
    pos = {k: np.array(v, dtype=np.float64) for k, v in _BODY.items()}
    for finger in FINGERS:
        pts, _, _ = finger_chain(finger)
        for k in range(3):
            pos[f"left_{finger}{k + 1}"] = pts[k]
    bases = [finger_chain(f)[0][0] for f in ("index", "middle", "ring", "pinky")]
    pos["left_hand"] = np.mean(bases, axis=0)
    return pos


def joint_names(model_type: str) -> list[str]:
    return list(SMPLX_JOINT_NAMES if model_type == "smplx" else SMPL_JOINT_NAMES)


def parents(model_type: str) -> np.ndarray:
    return (SMPLX_PARENTS if model_type == "smplx" else SMPL_PARENTS).copy()


def num_joints(model_type: str) -> int:
    return 55 if model_type == "smplx" else 24


def rest_joints(model_type: str) -> np.ndarray:
    """The designed rest joints of the neutral mannequin, (J, 3) float64 metres."""
    left = _left_positions()
    out = []
    for name in joint_names(model_type):
        if name in left:
            out.append(left[name])
        else:
            p = left[mirror_name(name)].copy()
            p[0] = -p[0]
            out.append(p)
    return np.array(out)
