"""Conventions of the TRUMANS release: array names and shapes, segment names, the chair-matrix readings
and the occupancy grid (``docs/FORMATS.md``). Metres, 30 fps, y-up world."""

from __future__ import annotations

import numpy as np

from trumans_vision._checks import check_choice

__all__ = [
    "FRAME_ARRAYS", "OTHER_ARRAYS", "OPTIONAL_ARRAYS", "NUM_OBJECT_SLOTS", "NUM_CHAIR_NAMES", "ACTION_CHANNELS",
    "HUMAN_JOINT_IDS", "PICKLE_KEYS", "PICKLE_PARAM_WIDTHS", "ROTATION_CONVENTIONS",
    "GRID_SHAPE", "GRID_ORIGIN", "GRID_VOXEL",
    "base_name", "chair_matrix_to_column", "apply_chair_matrix", "points_to_voxels",
]

# name -> trailing shape after N (None = any); all are indexed by the global frame index
FRAME_ARRAYS: dict[str, tuple] = {
    "human_pose": (63,),
    "human_orient": (3,),
    "human_transl": (3,),
    "left_hand_pose": (45,),
    "right_hand_pose": (45,),
    "human_joints": (24, 3),
    "seg_name": (),
    "frame_id": (),
    "scene_flag": (),
    "object_flag": (35,),
    "object_mat": (5, 4, 4),
    "action_label": (10,),
}
OTHER_ARRAYS = ("scene_list", "object_list", "bad_frames", "idx_start", "norm")
OPTIONAL_ARRAYS = ("betas",)
NUM_OBJECT_SLOTS = 5
NUM_CHAIR_NAMES = 35
ACTION_CHANNELS = ("lie_down", "squat", "mouse", "keyboard", "laptop", "phone", "book", "bottle", "pen", "vase")
# human_joints columns: SMPL-X joints 0..21, 25 (left_index1), 40 (right_index1)
HUMAN_JOINT_IDS = tuple(range(22)) + (25, 40)
PICKLE_KEYS = ("betas", "global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose",
               "expression", "transl", "start_losses", "final_losses", "final_steps", "gender")
PICKLE_PARAM_WIDTHS = {"global_orient": 3, "body_pose": 63, "left_hand_pose": 45, "right_hand_pose": 45,
                       "jaw_pose": 3, "expression": 10, "transl": 3}

ROTATION_CONVENTIONS = ("official", "column")
"""``official``: world = points @ M[:3,:3] + M[:3,3] (row vectors, the official loader);
``column``: world = M[:3,:3] @ p + M[:3,3] (a third party's reading)."""

GRID_SHAPE = (300, 100, 400)
GRID_ORIGIN = np.array([-3.0, 0.0, -4.0])
GRID_VOXEL = 0.02


def base_name(seg_name: str) -> str:
    """Original segment of a (possibly augmented) segment name: ``name.split('_augment')[0]``."""
    return str(seg_name).split("_augment")[0]


def chair_matrix_to_column(M, rotation: str = "official") -> np.ndarray:
    """Chair transform(s) (..., 4, 4) as stored in object_mat -> standard column form ``p' = R p + t``.

    ``official`` reads the stored 3x3 block as R transposed (the official loader's
    ``points @ M[:3,:3] + M[:3,3]``); ``column`` reads it as R. Translation is ``M[:3,3]`` in both.
    """
    check_choice("rotation", rotation, ROTATION_CONVENTIONS)
    M = np.asarray(M, dtype=np.float64)
    out = np.zeros(M.shape, dtype=np.float64)
    R = M[..., :3, :3]
    out[..., :3, :3] = np.swapaxes(R, -1, -2) if rotation == "official" else R
    out[..., :3, 3] = M[..., :3, 3]
    out[..., 3, 3] = 1.0
    return out


def apply_chair_matrix(points, M, rotation: str = "official") -> np.ndarray:
    """Object-frame points (P, 3) -> world (P, 3) with one stored object_mat entry M (4, 4)."""
    check_choice("rotation", rotation, ROTATION_CONVENTIONS)
    p = np.asarray(points, dtype=np.float64)
    M = np.asarray(M, dtype=np.float64)
    if rotation == "official":
        return p @ M[:3, :3] + M[:3, 3]
    return p @ M[:3, :3].T + M[:3, 3]


def points_to_voxels(points) -> tuple[np.ndarray, np.ndarray]:
    """World points (..., 3) m -> occupancy-grid indices (..., 3) int64 and an in-bounds mask (...,).

    Voxel = floor((p - [-3, 0, -4]) / 0.02) in x-y-z order over the grid (300, 100, 400).
    """
    p = np.asarray(points, dtype=np.float64)
    idx = np.floor((p - GRID_ORIGIN) / GRID_VOXEL).astype(np.int64)
    inb = np.all((idx >= 0) & (idx < np.array(GRID_SHAPE)), axis=-1)
    return idx, inb
