"""3DPW (mesh estimation) in the shared sample schema."""

from __future__ import annotations

import collections
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from trumans_vision._checks import DataError, check_choice
from trumans_vision.body import rest_pelvis
from trumans_vision.io import read_rgb
from trumans_vision.sample import make_sample

from ._peer_common import (
    GENDER_NAMES,
    PIXEL_OFFSET,
    array,
    body_to_camera,
    clip_box,
    convert_body,
    dataset_K,
    model_files,
    pose_bodies,
    project_np,
    raw_box,
    require,
)
from ._repr import dataset_repr
from .annotation_index import pack_blocks, unpack_blocks

__all__ = ["PW3D", "load_sequence"]

SPLITS = {"train": "train", "val": "validation", "validation": "validation", "test": "test"}
KEYS = ("sequence", "betas", "poses", "trans", "poses_60Hz", "trans_60Hz", "betas_clothed",
        "v_template_clothed", "genders", "texture_maps", "poses2d", "jointPositions", "img_frame_ids",
        "cam_poses", "campose_valid", "cam_intrinsics")
_NEEDED = ("betas", "poses", "trans", "genders", "poses2d", "cam_poses", "campose_valid", "cam_intrinsics")


def load_sequence(path: str | Path) -> dict:
    """Read one 3DPW sequence pickle (Python 2, latin1) with the restricted unpickler and check it.

    Returns numpy arrays per actor p: ``poses`` (N, 72), ``trans`` (N, 3), ``betas`` (10,), ``gender``
    ("male"/"female"), ``poses2d`` (N, 3, 18), ``campose_valid`` (N,) bool; shared ``cam_poses``
    (N, 4, 4) world-to-camera and ``cam_intrinsics`` (3, 3). Errors name the file and the key.
    """
    from trumans_vision.io import safe_load_pickle

    path = Path(path)
    where = str(path)
    raw = safe_load_pickle(path, encoding="latin1")
    for key in _NEEDED:
        require(raw, key, where)
    poses = raw["poses"]
    if not isinstance(poses, (list, tuple)) or not poses:
        raise DataError(f"{where}: key 'poses': expected a list with one (N, 72) array per actor")
    n_act = len(poses)
    cam_poses = array(raw["cam_poses"], where, "cam_poses", (None, 4, 4))
    n = cam_poses.shape[0]
    out = {"cam_poses": cam_poses, "cam_intrinsics": array(raw["cam_intrinsics"], where, "cam_intrinsics", (3, 3)),
           "actors": []}
    for key in ("trans", "betas", "genders", "poses2d", "campose_valid"):
        v = raw[key]
        if not isinstance(v, (list, tuple, np.ndarray)) or len(v) != n_act:
            raise DataError(f"{where}: key {key!r}: expected one entry per actor ({n_act}), got "
                            f"{len(v) if hasattr(v, '__len__') else type(v).__name__}")
    for p in range(n_act):
        g = raw["genders"][p]
        g = g.decode("latin1") if isinstance(g, bytes) else str(g)
        if g not in GENDER_NAMES:
            raise DataError(f"{where}: key 'genders' actor {p}: expected 'm' or 'f', got {g!r}")
        betas = np.asarray(raw["betas"][p], dtype=np.float64).reshape(-1)
        if betas.size < 10:
            raise DataError(f"{where}: key 'betas' actor {p}: expected at least 10 values, got {betas.size}")
        out["actors"].append({
            "poses": array(poses[p], where, f"poses[{p}]", (n, 72)),
            "trans": array(raw["trans"][p], where, f"trans[{p}]", (n, 3)),
            "betas": betas[:10],
            "gender": GENDER_NAMES[g],
            "poses2d": array(raw["poses2d"][p], where, f"poses2d[{p}]", (n, 3, 18)),
            "campose_valid": array(raw["campose_valid"][p], where, f"campose_valid[{p}]", (n,)).astype(bool),
        })
    return out


class PW3D(Dataset):
    """3DPW: one sample per (sequence, actor, frame), SMPL body in the camera frame.

    Expected tree (the official release)::

        root/
          sequenceFiles/{train,validation,test}/<seq>.pkl     Python-2 pickles (read with latin1,
                                                              restricted unpickler: arrays only)
          imageFiles/<seq>/image_{frame:05d}.jpg

    Per sample: ``image``; ``K`` (the sequence's ``cam_intrinsics``, cx/cy + 0.5 into the project's
    pixel-centre convention); ``world_to_cam`` = ``cam_poses[frame]``; ``body`` = SMPL with the actor's
    10 betas and gender, ``global_orient`` and ``transl`` moved into the camera frame about the rest
    pelvis (``transl_cam = R (J0 + transl) + t - J0``); ``keypoints2d`` = ``poses2d`` (OpenPose COCO-18,
    + 0.5 px); ``has_body`` = ``campose_valid``; ``has_keypoints2d`` = the 2D pose is not all zeros;
    ``bbox`` = projected vertices (or padded keypoints without a valid camera pose); no contact.
    ``meta.view`` is ``"actor<p>"`` (3DPW has one camera per sequence).

    ``body_model="smplx"`` converts the SMPL parameters APPROXIMATELY (shared joints copied, pelvis
    kept; see ``_peer_common.convert_body``) so the samples batch with SMPL-X datasets.
    ``valid_only=True`` keeps frames with a valid camera pose and a detected 2D pose (the
    ``3dpw-official`` protocol). ``transform`` is applied to each sample dict.

    The labels are computed once (camera-frame parameters in ``body_model``, unclipped boxes, keypoints,
    valid flags) into an :class:`~trumans_vision.loaders.annotation_index.AnnotationIndex` in the cache
    folder, keyed by the sequence pickles' and body-model files' size + mtime; a sample decodes its image
    and reads its rows (the box is clipped to the decoded image).

    Example::

        ds = PW3D("/data/3DPW", "test", valid_only=True)
        s = ds[0]; s["body"]["body_pose"].shape   # (69,)
    """

    def __init__(self, root, split: str = "train", *, transform=None, body_model: str = "smpl", model_path=None,
                 valid_only: bool = False):
        check_choice("split", split, tuple(SPLITS))
        check_choice("body_model", body_model, ("smpl", "smplx"))
        self.root = Path(root)
        self.split = split
        self.transform = transform
        self.valid_only = bool(valid_only)
        self.body_model = body_model
        self.model_path = None if model_path is None else str(model_path)
        folder = self.root / "sequenceFiles" / SPLITS[split]
        if not folder.is_dir():
            raise FileNotFoundError(f"{folder}: 3DPW sequence folder not found")
        self.files = sorted(folder.glob("*.pkl"))
        if not self.files:
            raise FileNotFoundError(f"{folder}: no 3DPW sequence pickles (*.pkl)")
        from .annotation_index import AnnotationIndex

        models = model_files(("smpl",) + ((body_model,) if body_model != "smpl" else ()), GENDERS_3DPW,
                             self.model_path)
        self._ann = AnnotationIndex.open(
            "3dpw", self.root, {"split": SPLITS[split], "body_model": body_model, "models": [str(m) for m in models]},
            self.files + models, lambda: _build_index(self.files, body_model, self.model_path))
        m = self._ann.meta
        self._seq_names = list(m["sequences"])
        self._blocks = m["body_blocks"]
        self._genders = list(m["genders"])
        table = self._ann.read("sample")  # (N, 3) int64: sequence, actor, frame
        flags = self._ann.read("flags")  # (N, 2) bool: campose_valid, has_keypoints2d
        keep = np.flatnonzero(flags.all(1)) if valid_only else np.arange(len(table))
        self._rows = keep.astype(np.int64)
        self._index = table[keep]
        self._acts = collections.Counter(int(x) for x in m["actors_per_sequence"])

    def __len__(self) -> int:
        return len(self._index)

    def image_path(self, index: int) -> Path:
        s, _, i = self._index[index]
        return self.root / "imageFiles" / self._seq_names[int(s)] / f"image_{int(i):05d}.jpg"

    def __getitem__(self, index: int) -> dict:
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} samples")
        s, p, i = (int(x) for x in self._index[index])
        r = int(self._rows[index])
        image = read_rgb(self.image_path(index))
        hw = tuple(image.shape[1:])
        ann = self._ann
        body = unpack_blocks(ann.row("body", r), self._blocks)
        body["gender"] = self._genders[int(ann.row("gender", r))]
        valid_cam, has_kp = (bool(x) for x in ann.row("flags", r))
        kp = ann.row("keypoints2d", r)
        sample = make_sample(image=image, K=ann.row("K", r), world_to_cam=ann.row("world_to_cam", r), body=body,
                             bbox=clip_box(ann.row("box", r), hw), dataset="3dpw", sequence=self._seq_names[s],
                             frame=i, view=f"actor{p}", body_model=self.body_model,
                             keypoints2d=kp if has_kp else None)
        if not valid_cam:
            sample["has_body"] = torch.tensor(False)
        return self.transform(sample) if self.transform is not None else sample

    def __repr__(self) -> str:
        return dataset_repr(self, sequences=len(self.files), actors_per_sequence=dict(self._acts),
                            body_model=self.body_model, valid_only=self.valid_only)


GENDERS_3DPW = ("male", "female")


def _build_index(files, body_model: str, model_path: str | None) -> tuple[dict, dict]:
    """Every (sequence, actor, frame) of ``files``: camera-frame body in ``body_model`` (posed in batches for
    the unclipped vertex box), keypoints (+ 0.5 px), K, world_to_cam, flags."""
    seqs, table, flags, bodies, genders, Ks, Ts, kps, boxes, acts = [], [], [], [], [], [], [], [], [], []
    for s, f in enumerate(files):
        seq = load_sequence(f)
        seqs.append(Path(f).stem)
        acts.append(len(seq["actors"]))
        K = dataset_K(seq["cam_intrinsics"])
        for p, act in enumerate(seq["actors"]):
            gender = act["gender"]
            n = len(act["campose_valid"])
            j0 = rest_pelvis("smpl", gender, act["betas"], model_path)
            cam = [body_to_camera({"global_orient": act["poses"][i, :3], "body_pose": act["poses"][i, 3:],
                                   "betas": act["betas"], "transl": act["trans"][i]}, seq["cam_poses"][i], j0)
                   for i in range(n)]
            verts = pose_bodies("smpl", gender, cam, model_path)
            for i in range(n):
                kp = act["poses2d"][i].T.copy()  # (18, 3)
                has_kp = bool(np.any(kp != 0))
                kp[:, :2] = np.where(kp[:, 2:3] > 0, kp[:, :2] + PIXEL_OFFSET, kp[:, :2])
                valid_cam = bool(act["campose_valid"][i])
                if valid_cam:
                    box = raw_box(project_np(verts[i], K))
                else:
                    box = raw_box(kp[kp[:, 2] > 0, :2], pad=0.15) if has_kp else np.full(4, np.nan)
                body = cam[i]
                if body_model != "smpl":
                    body = convert_body(body, "smpl", body_model, gender, model_path)
                table.append((s, p, i))
                flags.append((valid_cam, has_kp))
                bodies.append(body)
                genders.append(GENDERS_3DPW.index(gender))
                Ks.append(K)
                Ts.append(seq["cam_poses"][i])
                kps.append(kp)
                boxes.append(box)
    from trumans_vision.sample import BODY_SHAPES

    body, spans = pack_blocks(bodies, tuple(BODY_SHAPES[body_model]))
    arrays = {"sample": np.asarray(table, np.int64).reshape(-1, 3), "flags": np.asarray(flags, bool).reshape(-1, 2),
              "body": body, "gender": np.asarray(genders, np.int8), "K": np.asarray(Ks, np.float32).reshape(-1, 3, 3),
              "world_to_cam": np.asarray(Ts, np.float32).reshape(-1, 4, 4),
              "keypoints2d": np.asarray(kps, np.float32).reshape(-1, 18, 3),
              "box": np.asarray(boxes, np.float64).reshape(-1, 4)}
    return arrays, {"sequences": seqs, "body_blocks": spans, "genders": list(GENDERS_3DPW),
                    "actors_per_sequence": acts}
