"""The synthetic release's pickles: per-segment SMPL-X fits (``smplx_result[_in_cam]/<seg>_smplx_results.pkl``,
the real key set and dtypes; the in-camera root from the follow camera), ``Actions/<seg>.txt`` and the
``Object_all/Object_pose/<seg>.npy`` tracks."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from .arrays import save_obj_dict
from .layout import FOLLOW_DISTANCE

__all__ = ["follow_camera_path", "write_smplx_pickles", "write_actions", "write_object_tracks"]


def _write_pickle(path: Path, d: dict) -> None:
    from trumans_vision.io import atomic_write_bytes

    atomic_write_bytes(path, pickle.dumps(d, protocol=4))


def _fake_losses(rng, T: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    start = (6e-5 + 2e-5 * rng.random(T)).astype(np.float32)
    final = (start * (0.2 + 0.1 * rng.random(T))).astype(np.float32)
    steps = rng.integers(20, 90, size=T).astype(np.float32)
    return start, final, steps


def follow_camera_path(pelvis: np.ndarray, side: np.ndarray, *, distance: float = FOLLOW_DISTANCE,
                       above: float = 0.5, smooth: float = 0.15) -> np.ndarray:
    """Follow-camera world_to_cam (T, 4, 4) float64 (float32-rounded): an exponentially smoothed pelvis
    target, the eye ``distance`` m away along the horizontal unit ``side`` and ``above`` m higher (OpenCV
    axes)."""
    from trumans_vision.cameras import look_at

    s = np.array(pelvis, dtype=np.float64)
    for t in range(1, len(s)):
        s[t] = s[t - 1] + smooth * (pelvis[t] - s[t - 1])
    eye = s + distance * np.asarray(side, np.float64) + np.array([0.0, above, 0.0])
    return look_at(eye, s).astype(np.float32).astype(np.float64)


def write_smplx_pickles(out: Path, rng: np.random.Generator, segments: list, pelvis_rest: np.ndarray,
                        T: int) -> dict[str, np.ndarray]:
    """Both pickles of each original segment in ``segments`` [(name, Motion, side (3,))]; the follow camera
    rides beside the pelvis along ``side``. Returns name -> world_to_cam (T, 4, 4)."""
    import torch

    from trumans_vision.geometry import move_body_to_camera

    cameras = {}
    for name, m, side in segments:
        p = m.params
        W = follow_camera_path(m.joints[:, 0].astype(np.float64), side)
        cameras[name] = W
        oc, tc = (x.numpy() for x in move_body_to_camera(
            torch.as_tensor(p["global_orient"], dtype=torch.float64), torch.as_tensor(p["transl"], dtype=torch.float64),
            torch.as_tensor(W), torch.as_tensor(pelvis_rest)))
        for in_cam in (False, True):
            d = {"betas": np.zeros((0,), np.float32)}
            for key in ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose",
                        "expression", "transl"):
                d[key] = p[key].astype(np.float32).copy()
            if in_cam:
                d["global_orient"], d["transl"] = oc.astype(np.float32), tc.astype(np.float32)
            d["start_losses"], d["final_losses"], d["final_steps"] = _fake_losses(rng, T)
            d["gender"] = ""
            folder = "smplx_result_in_cam" if in_cam else "smplx_result"
            _write_pickle(out / folder / f"{name}_smplx_results.pkl", d)
    return cameras


def write_actions(out: Path, seg_a: str, phases_a: dict, seg_b: str, phases_b: dict, T: int) -> None:
    """``Actions/<seg>.txt`` of the two original segments (frames local to the segment)."""
    from trumans_vision.io import atomic_write_text

    atomic_write_text(out / "Actions" / f"{seg_a}.txt",
                      f"{phases_a['walk'][0]}\t{phases_a['walk'][1] - 1}\twalk towards the chair\n"
                      f"{phases_a['sit_down'][0]}\t{T - 1}\tsit down on the chair\n")
    atomic_write_text(out / "Actions" / f"{seg_b}.txt",
                      f"{phases_b['reach'][0]}\t{T - 1}\tput the right hand on the table next to the bottle\n")


def write_object_tracks(out: Path, objects: dict[str, dict], T: int) -> None:
    """``Object_all/Object_pose/<seg>.npy`` for ``objects`` name -> {segment, location (3,), rotation (3,)}."""
    for obj, o in objects.items():
        save_obj_dict(out / "Object_all" / "Object_pose" / f"{o['segment']}.npy",
                      {obj: {"location": np.tile(o["location"], (T, 1)).astype(np.float32),
                             "rotation": np.tile(o["rotation"], (T, 1)).astype(np.float32)}})
