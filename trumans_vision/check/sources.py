"""Samples for the checker from each dataset on disk (used by ``trumans-vision check``).

``trumans`` (rendered frames; with the SMPL fit each sample also carries ``smpl_fit_mm``, its fit
residual), ``3dpw``, ``rich`` and ``damon`` come from their loaders;
``trumans-release`` builds samples from the public release itself: the video frame, the in-camera
pickle's body, the recovered video camera, the users' guessed intrinsics, and (for the
in-camera-vs-world score) the world body from the frame arrays plus the ``bad_frames`` flag.
Follow-view frames of a rendered dataset whose source release (named in its manifest) is on disk, and
every frame of ``trumans-release``, carry ``video_release`` (the release folder) for the
``video_alignment`` score.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError, UsageError, check_choice

__all__ = ["DATASETS", "open_samples", "release_samples", "damaged_sample"]

DATASETS = ("trumans", "trumans-release", "3dpw", "rich", "damon")
_LOADERS = {"trumans": "TrumansFrames", "3dpw": "PW3D", "rich": "RICH", "damon": "DAMON"}


def _indices(n: int, every: int, limit: int | None) -> list[int]:
    if every < 1:
        raise UsageError(f"every: expected >= 1, got {every}")
    if limit is not None and limit < 1:
        raise UsageError(f"limit: expected >= 1, got {limit}")
    idx = list(range(0, n, every))
    return idx[:limit] if limit is not None else idx


def open_samples(dataset: str, root: str | Path, *, split: str | None = None, every: int = 1,
                 limit: int | None = None, model_path=None, views=None,
                 keypoints=None) -> tuple[Iterator[dict], int]:
    """(iterator of samples, their count) for ``dataset`` under ``root``; every ``every``-th, at most ``limit``.

    ``views`` (rendered TRUMANS only): view names to check; default every view in the manifest.
    ``keypoints`` (rendered TRUMANS only): a COCO export (``trumans-vision export-coco``) whose person
    keypoints become the samples' ``keypoints2d`` (drawn and scored against the body).
    A frame whose files do not read is yielded as a :func:`damaged_sample` (flagged, not skipped).
    """
    check_choice("dataset", dataset, DATASETS)
    root = Path(root)
    if not root.exists():
        raise FileNotFoundError(f"{root}: dataset folder not found")
    if dataset == "trumans-release":
        from trumans_vision.release import TrumansRelease

        rel = TrumansRelease(root)
        idx = _indices(len(rel), every, limit)
        return release_samples(rel, idx, model_path=model_path), len(idx)
    import trumans_vision.loaders as L

    cls = getattr(L, _LOADERS[dataset])
    kwargs = {} if split is None else {"split": split}
    if dataset == "trumans":  # every rendered view and label modality unless told otherwise
        from trumans_vision.loaders.trumans_store import open_source

        man, _ = open_source(root)  # a rendered folder or its tar shards
        if keypoints is not None:
            from trumans_vision.loaders.trumans_coco import CocoKeypoints

            kwargs["transform"] = CocoKeypoints(keypoints)
        kwargs["views"] = tuple(views) if views else tuple(man.get("views", ("follow",)))
        kwargs["modalities"] = tuple(m for m in man.get("modalities", ("rgb",)) if m in ("rgb", "depth", "seg"))
    if model_path is not None:
        kwargs["model_path"] = model_path
    ds = cls(root, **kwargs)
    idx = _indices(len(ds), every, limit)
    src = man.get("source_release") if dataset == "trumans" else None
    video = src if src and Path(src).is_dir() else None  # follow frames show the release's video
    return _read_each(ds, idx, dataset, video), len(idx)


def damaged_sample(dataset: str, sequence: str, frame: int, view: str, reason: str) -> dict:
    """What the checker gets for a frame whose files did not read: its place and the reason (scored
    ``integrity`` 0 by :func:`trumans_vision.check.run.check_sample`, nothing else)."""
    return {"meta": {"dataset": dataset, "sequence": sequence, "frame": int(frame), "view": view},
            "damaged": reason}


def _read_each(ds, idx: list[int], dataset: str, video_release: str | None = None) -> Iterator[dict]:
    """``ds[i]`` for each ``i``; a frame whose file is damaged or missing (DataError, FileNotFoundError:
    the verified reads of :mod:`trumans_vision.io`) becomes a :func:`damaged_sample` and the check goes on.
    With ``video_release`` follow-view samples carry it (checked against their video)."""
    fitted = dataset == "trumans" and getattr(ds, "smpl_fitted", False)  # the SMPL fit's residual is scored
    for i in idx:
        try:
            sample = dict(ds[i], smpl_fit_mm=ds.smpl_fit_residual(i)) if fitted else ds[i]
            yield _with_video(sample, video_release)
        except (DataError, FileNotFoundError) as e:
            index = getattr(ds, "_index", None)  # TrumansFrames: segment, view and frame id of sample i
            seq, frame, view = ("", i, "")
            if index is not None:
                seq, view, _, frame = index.locate(i)
            yield damaged_sample(dataset, seq, frame, view, str(e))


def _with_video(sample: dict, release: str | None) -> dict:
    if release is not None and (sample.get("meta") or {}).get("view") == "follow":
        sample["video_release"] = release
    return sample


def release_samples(rel, frames: list[int], *, model_path=None) -> Iterator[dict]:
    """Samples from the public release at global ``frames``: video image, in-camera body, recovered camera.

    The sample's ``body`` is the in-camera pickle's row (MALE SMPL-X, zero betas, as the official code
    poses it), ``world_to_cam`` the recovered video camera, ``K`` the guessed 76 degree intrinsics;
    it also carries ``world_body`` (the frame arrays' world parameters) and ``bad_frame``.
    """
    import torch

    from trumans_vision.body import rest_pelvis
    from trumans_vision.cameras import DEFAULT_K, follow_cameras
    from trumans_vision.sample import make_sample, zero_body

    j0 = None if model_path is None else rest_pelvis("smplx", "male", model_path=model_path)
    frame_id = rel.array("frame_id")
    bad = rel.is_bad(np.asarray(frames, np.int64))
    cache: dict = {}
    for f, is_bad in zip(frames, bad):
        seg = rel.segment_of(int(f))
        if cache.get("name") != seg.name:
            if "video" in cache:
                cache["video"].close()
            cams = follow_cameras(rel, seg, pelvis_rest=j0)
            cache = {"name": seg.name, "cams": cams, "cam_body": rel.smplx_result(seg.name, in_cam=True),
                     "video": rel.video(seg.name)}
        fid = int(frame_id[f])
        rgb = cache["video"].read(fid)
        c = cache["cam_body"]
        body = {k: np.asarray(c[k][fid], np.float32) for k in
                ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose", "expression",
                 "transl") if k in c}
        body["gender"] = "male"
        world = {k: v[0] for k, v in rel.body_params([int(f)]).items()}
        h, w = rgb.shape[:2]
        s = make_sample(image=np.ascontiguousarray(np.transpose(rgb, (2, 0, 1))), K=DEFAULT_K,
                        world_to_cam=cache["cams"].world_to_cam[int(f) - seg.start], body=body,
                        bbox=[0.0, 0.0, float(w), float(h)], dataset="trumans-release", sequence=seg.name,
                        frame=fid, view="video")
        wb = zero_body("smplx", "male")
        for k, v in world.items():
            wb[k] = torch.as_tensor(np.asarray(v, np.float32).reshape(wb[k].shape))
        s["world_body"] = wb
        s["bad_frame"] = bool(is_bad)
        s["video_release"] = str(rel.root)
        yield s
    if "video" in cache:
        cache["video"].close()
