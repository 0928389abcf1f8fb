"""The synthetic release's top-level frame arrays (``human_pose.npy`` ... ``norm.npy``), official names,
shapes and dtypes (``docs/FORMATS.md``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .layout import AUG_CHAIR, HUMAN_JOINT_IDS, NUM_CHAIRS, STOOL, USED_CHAIR

__all__ = ["save_npy", "save_obj_dict", "write_frame_arrays"]


def save_npy(path: Path, arr) -> None:
    from trumans_vision.io import atomic_write

    with atomic_write(path) as tmp, open(tmp, "wb") as f:
        np.save(f, arr, allow_pickle=isinstance(arr, np.ndarray) and arr.dtype.hasobject)


def save_obj_dict(path: Path, d: dict) -> None:
    """np.save of a dict (a 0-d object array, pickled inside), as the release's norm.npy / Object_pose."""
    from trumans_vision.io import atomic_write

    arr = np.empty((), dtype=object)
    arr[()] = d
    with atomic_write(path) as tmp, open(tmp, "wb") as f:
        np.save(f, arr, allow_pickle=True)


def write_frame_arrays(out: Path, segs: list, T: int, scene_list: list[str], object_list: list[str],
                       chair_T: np.ndarray, stool_T: np.ndarray, reach_start: int) -> dict[str, np.ndarray]:
    """Write every frame array for ``segs`` [(name, Motion, scene_flag)] of ``T`` frames each (A, B,
    A_augment1); chairs (stool + chair, world transforms ``stool_T``/``chair_T``) in every segment but B;
    the bottle action channel from ``reach_start``. Returns the arrays as written."""
    seg_a, seg_b, seg_aug = (n for n, _, _ in segs)
    N = 3 * T
    cat = lambda key: np.concatenate([m.params[key] for _, m, _ in segs])  # noqa: E731
    joints = np.concatenate([m.joints[:, HUMAN_JOINT_IDS] for _, m, _ in segs]).astype(np.float32)
    seg_name = np.array(sum([[n] * T for n, _, _ in segs], []))
    frame_id = np.tile(np.arange(T, dtype=np.int64), 3)
    scene_flag = np.repeat(np.array([f for _, _, f in segs], dtype=np.int64), T)
    object_flag = np.full((N, NUM_CHAIRS), -1, dtype=np.int64)
    object_mat = np.full((N, 5, 4, 4), np.nan, dtype=np.float32)

    def stored(Tc: np.ndarray) -> np.ndarray:  # official row-vector form: points @ M[:3,:3] + M[:3,3]
        M = np.eye(4)
        M[:3, :3] = Tc[:3, :3].T
        M[:3, 3] = Tc[:3, 3]
        return M.astype(np.float32)

    for k, (name, _, _) in enumerate(segs):
        if name == seg_b:
            continue
        sl = slice(k * T, (k + 1) * T)
        object_flag[sl, STOOL] = 0
        object_flag[sl, AUG_CHAIR if name == seg_aug else USED_CHAIR] = 1
        object_mat[sl, 0] = stored(stool_T)
        object_mat[sl, 1] = stored(chair_T)
    action_label = np.zeros((N, 10), dtype=np.float32)
    r0, r1 = reach_start, T
    action_label[T + r0:T + r1, 7] = 1.0 + np.linspace(0.0, 1.0, r1 - r0, dtype=np.float32)
    bad_frames = np.array([T + 5, 2 * T + 10], dtype=np.int64)
    arrays = {
        "human_pose": cat("body_pose"), "human_orient": cat("global_orient"), "human_transl": cat("transl"),
        "left_hand_pose": cat("left_hand_pose"), "right_hand_pose": cat("right_hand_pose"),
        "human_joints": joints, "seg_name": seg_name, "frame_id": frame_id,
        "scene_list": np.array(scene_list), "scene_flag": scene_flag, "object_list": np.array(object_list),
        "object_flag": object_flag, "object_mat": object_mat, "bad_frames": bad_frames,
        "action_label": action_label, "idx_start": np.array([0, T, 2 * T], dtype=np.int64),
        "betas": np.zeros((N, 10), dtype=np.float32),
    }
    for name, arr in arrays.items():
        save_npy(out / f"{name}.npy", arr)
    flat = joints.reshape(N, -1)
    save_obj_dict(out / "norm.npy", {"mean": flat.mean(0).astype(np.float32),
                                      "std": (flat.std(0) + 1e-6).astype(np.float32)})
    return arrays
