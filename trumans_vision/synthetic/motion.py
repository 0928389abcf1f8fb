"""Procedural SMPL-X motion for the synthetic release: walk, turn, sit; walk, stop, reach and touch.

Poses are built from a few named angles (hip/knee flexion, spine lean, shoulder/elbow), the root is
placed so the lowest sole vertex is on the floor (y = 0) in every frame, and during sitting the feet stay
where they were planted. The furniture is then fitted to the final pose (seat under the buttocks and
thighs, table top under the hand), so contact is exact whatever body model (mannequin or licensed
SMPL-X) is used. World: y-up metres; the body's canonical frame faces +z (heading yaw 0), +x = its left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Motion", "body_pose_from_angles", "pose_frames", "walk_and_sit", "walk_and_touch", "smoothstep",
           "yaw_forward"]

POSE_KEYS = ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose", "expression",
             "transl")


def smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def yaw_forward(yaw: float) -> np.ndarray:
    """Forward direction (3,) of a body with heading ``yaw`` (rotation about +y; yaw 0 faces +z)."""
    return np.array([math.sin(yaw), 0.0, math.cos(yaw)])


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _rotvec(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()


ANGLES = ("hip_l", "hip_r", "knee_l", "knee_r", "spine", "arm_down", "flex_l", "flex_r", "elbow_l", "elbow_r")


def body_pose_from_angles(a: dict) -> np.ndarray:
    """(63,) float64 SMPL-X body_pose from named angles (radians; missing = 0).

    hip_*: thigh forward (flexion); knee_*: shin backward; spine: forward lean split over 3 spine joints;
    arm_down: arms lowered from the T-pose; flex_*: arm raised forward; elbow_*: forearm bent forward.
    """
    g = lambda k: float(a.get(k, 0.0))  # noqa: E731
    rot = {
        1: _rx(-g("hip_l")), 2: _rx(-g("hip_r")),
        4: _rx(g("knee_l")), 5: _rx(g("knee_r")),
        3: _rx(g("spine") / 3), 6: _rx(g("spine") / 3), 9: _rx(g("spine") / 3),
        16: _rx(-g("flex_l")) @ _rz(-g("arm_down")), 17: _rx(-g("flex_r")) @ _rz(g("arm_down")),
        18: _ry(-g("elbow_l")), 19: _ry(g("elbow_r")),
    }
    pose = np.zeros((21, 3))
    for j, R in rot.items():
        pose[j - 1] = _rotvec(R)
    return pose.reshape(63)


@dataclass
class Motion:
    """A posed sequence: ``params`` smplx names -> (T, n) float32 (world frame), ``vertices`` (T, V, 3)
    float32, ``joints`` (T, J, 3) float32, ``phases`` name -> (start, stop) local frames, and extra facts
    (``fit``) used to build the furniture."""

    params: dict[str, np.ndarray]
    vertices: np.ndarray
    joints: np.ndarray
    phases: dict[str, tuple[int, int]]
    fit: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return len(self.vertices)


def pose_frames(bm, orient: np.ndarray, body_pose: np.ndarray, transl: np.ndarray | None = None,
                chunk: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Pose the body model: orient (T,3), body_pose (T,63) [, transl (T,3)] -> vertices (T,V,3), joints
    (T,J,3) float32 numpy."""
    import torch

    T = len(orient)
    vs, js = [], []
    for a in range(0, T, chunk):
        b = min(T, a + chunk)
        p = {"global_orient": torch.as_tensor(orient[a:b], dtype=torch.float32),
             "body_pose": torch.as_tensor(body_pose[a:b], dtype=torch.float32)}
        if transl is not None:
            p["transl"] = torch.as_tensor(transl[a:b], dtype=torch.float32)
        with torch.no_grad():
            out = bm(p)
        vs.append(out.vertices.cpu().numpy())
        js.append(out.joints.cpu().numpy())
    return np.concatenate(vs).astype(np.float32), np.concatenate(js).astype(np.float32)


def _finish(bm, orient, pose, pelvis_xz, plant_feet_from: int | None, parts, phases, fit) -> Motion:
    """Place the root: lowest sole on y = 0, pelvis at ``pelvis_xz`` (or feet fixed from a frame on)."""
    T = len(orient)
    v0, j0 = pose_frames(bm, orient, pose)  # transl = 0: pelvis at its rest position J0
    rest = j0[:, 0]
    soles = np.concatenate([parts["left_foot_sole"], parts["right_foot_sole"]])
    lift = -v0[:, soles, 1].min(axis=1)
    pelvis_xz = np.array(pelvis_xz, dtype=np.float64)
    if plant_feet_from is not None:
        f = plant_feet_from
        feet_rel = 0.5 * (j0[:, 7, [0, 2]] + j0[:, 8, [0, 2]]) - rest[:, [0, 2]]
        feet_world = pelvis_xz[f] + feet_rel[f]
        pelvis_xz[f:] = feet_world - feet_rel[f:]
    transl = np.zeros((T, 3))
    transl[:, 0] = pelvis_xz[:, 0] - rest[:, 0]
    transl[:, 2] = pelvis_xz[:, 1] - rest[:, 2]
    transl[:, 1] = lift
    verts = v0 + transl[:, None].astype(np.float32)
    joints = j0 + transl[:, None].astype(np.float32)
    params = {
        "global_orient": orient.astype(np.float32), "body_pose": pose.astype(np.float32),
        "left_hand_pose": np.zeros((T, 45), np.float32), "right_hand_pose": np.zeros((T, 45), np.float32),
        "jaw_pose": np.zeros((T, 3), np.float32), "expression": np.zeros((T, 10), np.float32),
        "transl": transl.astype(np.float32),
    }
    return Motion(params, verts, joints, phases, fit)


def _gait(T_walk: int, dist: float, stride: float = 1.3):
    """Per-frame gait angles and progress along the path (0..1) for a walk of ``dist`` m."""
    u = np.arange(T_walk) / max(T_walk - 1, 1)
    s = u - np.sin(2 * np.pi * u) / (2 * np.pi)  # ease in/out, monotone
    phase = 2 * np.pi * s * dist / stride
    amp = np.sin(np.pi * u) ** 0.5
    angles = []
    for ph, a in zip(phase, amp):
        angles.append({
            "hip_l": 0.4 * a * math.sin(ph), "hip_r": -0.4 * a * math.sin(ph),
            "knee_l": 0.05 + 0.6 * a * max(0.0, math.cos(ph)) ** 2,
            "knee_r": 0.05 + 0.6 * a * max(0.0, -math.cos(ph)) ** 2,
            "flex_l": -0.3 * a * math.sin(ph), "flex_r": 0.3 * a * math.sin(ph),
            "arm_down": 1.25, "elbow_l": 0.2, "elbow_r": 0.2,
        })
    return angles, s


def _walk(start_xz, walk_yaw: float, walk_dist: float, n_walk: int) -> tuple[list, list]:
    """Pelvis positions (x, z) and gait angles for ``n_walk`` frames walking ``walk_dist`` m along ``walk_yaw``."""
    gait, s = _gait(n_walk, walk_dist)
    fwd = yaw_forward(walk_yaw)[[0, 2]]
    start = np.asarray(start_xz, np.float64)
    return [start + fwd * walk_dist * si for si in s], list(gait)


def _lerp_angles(a: dict, b: dict, w: float) -> dict:
    keys = set(a) | set(b)
    return {k: (1 - w) * a.get(k, 0.0) + w * b.get(k, 0.0) for k in keys}


STAND = {"arm_down": 1.25, "elbow_l": 0.2, "elbow_r": 0.2, "knee_l": 0.05, "knee_r": 0.05}
SIT = {"hip_l": 1.55, "hip_r": 1.55, "knee_l": 1.55, "knee_r": 1.55, "spine": 0.08, "arm_down": 1.25,
       "flex_l": 0.45, "flex_r": 0.45, "elbow_l": 0.9, "elbow_r": 0.9}
REACH_MID = dict(STAND, flex_r=1.5, elbow_r=1.7, spine=0.1)
REACH_END = dict(STAND, flex_r=0.95, elbow_r=0.15, spine=0.25)


def walk_and_sit(bm, parts, T: int, start_xz, walk_yaw: float, walk_dist: float = 1.3) -> Motion:
    """Walk ``walk_dist`` m along heading ``walk_yaw`` from ``start_xz``, turn 180 deg, sit down, stay.

    Phases (fractions of T): walk 0.45, turn 0.15, sit 0.25, sitting 0.15. ``fit`` holds the seat
    (centre_xz, height, depth, width, back edge) fitted to the final pose and the sitting heading.
    """
    n_walk, n_turn, n_sit = int(0.45 * T), int(0.15 * T), int(0.25 * T)
    n_hold = T - n_walk - n_turn - n_sit
    xz, angles = _walk(start_xz, walk_yaw, walk_dist, n_walk)
    yaws = [walk_yaw] * n_walk
    end = xz[-1]
    sit_yaw = walk_yaw + math.pi
    for i in range(n_turn):
        w = smoothstep((i + 1) / n_turn)
        yaws.append(walk_yaw + w * math.pi)
        angles.append(STAND)
        xz.append(end)
    for i in range(n_sit):
        w = smoothstep((i + 1) / n_sit)
        yaws.append(sit_yaw)
        angles.append(_lerp_angles(STAND, SIT, w))
        xz.append(end)
    for _ in range(n_hold):
        yaws.append(sit_yaw)
        angles.append(SIT)
        xz.append(end)
    orient = np.stack([[0.0, y, 0.0] for y in yaws])
    pose = np.stack([body_pose_from_angles(a) for a in angles])
    phases = {"walk": (0, n_walk), "turn": (n_walk, n_walk + n_turn),
              "sit_down": (n_walk + n_turn, n_walk + n_turn + n_sit), "sitting": (T - n_hold, T)}
    m = _finish(bm, orient, pose, np.stack(xz), n_walk + n_turn, parts, phases, {})
    # fit the seat to the last frame
    v, j = m.vertices[-1].astype(np.float64), m.joints[-1].astype(np.float64)
    f = yaw_forward(sit_yaw)
    lat = np.array([f[2], 0.0, -f[0]])
    seat_ids = np.concatenate([parts["buttocks"], parts["left_thigh"], parts["right_thigh"]])
    sv = v[seat_ids]
    height = float(sv[:, 1].min())
    # everything above the seat within the seat's width must stay in front of the backrest
    centre_l = float(j[0] @ lat)
    above = (v[:, 1] > height - 0.01) & (np.abs(v @ lat - centre_l) < 0.3)
    back_most = float((v[above] @ f).min())
    knee = float((0.5 * (j[4] + j[5])) @ f)
    back_thick = 0.04
    back_edge = back_most - 0.02 - back_thick
    front_edge = knee - 0.20  # clear of the calves while turning in front of the chair
    centre_f = 0.5 * (back_edge + front_edge)
    centre = centre_f * f + centre_l * lat
    m.fit = {"seat_centre_xz": centre[[0, 2]], "seat_height": height, "seat_depth": front_edge - back_edge,
             "back_thickness": back_thick, "yaw": sit_yaw, "pelvis_final": j[0]}
    return m


def walk_and_touch(bm, parts, T: int, start_xz, walk_yaw: float, walk_dist: float = 1.2) -> Motion:
    """Walk ``walk_dist`` m along ``walk_yaw``, stop, raise the right hand and put it on a table top.

    Phases: walk 0.5, stand 0.1, reach 0.25, touching 0.15. ``fit`` holds the table top height (the lowest
    right-hand vertex in the last frame), the near-edge distance along the heading (beyond every body
    vertex lower than the top in any frame) and the hand centre.
    """
    n_walk, n_stand, n_reach = int(0.5 * T), int(0.1 * T), int(0.25 * T)
    n_hold = T - n_walk - n_stand - n_reach
    xz, angles = _walk(start_xz, walk_yaw, walk_dist, n_walk)
    end = xz[-1]
    for _ in range(n_stand):
        angles.append(STAND)
        xz.append(end)
    for i in range(n_reach):
        u = (i + 1) / n_reach
        a = (_lerp_angles(STAND, REACH_MID, smoothstep(2 * u)) if u <= 0.5
             else _lerp_angles(REACH_MID, REACH_END, smoothstep(2 * u - 1)))
        angles.append(a)
        xz.append(end)
    for _ in range(n_hold):
        angles.append(REACH_END)
        xz.append(end)
    orient = np.tile([0.0, walk_yaw, 0.0], (T, 1))
    pose = np.stack([body_pose_from_angles(a) for a in angles])
    touch = T - n_hold
    phases = {"walk": (0, n_walk), "stand": (n_walk, n_walk + n_stand), "reach": (n_walk + n_stand, touch),
              "touching": (touch, T)}
    m = _finish(bm, orient, pose, np.stack(xz), None, parts, phases, {})
    f = yaw_forward(walk_yaw)
    hand = m.vertices[-1][parts["right_hand"]].astype(np.float64)
    top = float(hand[:, 1].min())
    below = m.vertices[:, :, 1] < top - 0.01  # (T, V): strictly below the table surface
    fproj = m.vertices.astype(np.float64) @ f
    edge = float(fproj[below].max()) + 0.01
    hand_f = float((hand @ f).mean())
    if edge > hand_f - 0.02:  # the hand would not be over the table: keep it 2 cm inside the edge
        edge = hand_f - 0.02
    m.fit = {"table_top": top, "edge_along_heading": edge, "hand_centre": hand.mean(0), "yaw": walk_yaw}
    return m
