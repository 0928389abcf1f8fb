"""DAMON (contact estimation, DECO) in the shared sample schema."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from trumans_vision._checks import DataError, check_choice
from trumans_vision.io import read_mask, read_rgb
from trumans_vision.sample import make_sample

from ._peer_common import (
    array,
    bbox_from_points,
    confine,
    contact_on,
    convert_body,
    dataset_K,
    pose_body,
    project_np,
)
from ._repr import dataset_repr

__all__ = ["DAMON"]

FILES = {"train": "hot_dca_trainval.npz", "val": "hot_dca_val.npz", "test": "hot_dca_test.npz"}
REQUIRED = {"imgname": None, "pose": (72,), "transl": (3,), "shape": (10,), "cam_k": (3, 3),
            "contact_label": (6890,)}
OPTIONAL = {"contact_label_smplx": (10475,), "contact_label_objectwise": None,
            "contact_label_smplx_objectwise": None, "polygon_2d_contact": None, "scene_seg": None,
            "part_seg": None}
_PATH_KEYS = ("imgname", "polygon_2d_contact", "scene_seg", "part_seg")
_PREFIX = "datasets/"


class DAMON(Dataset):
    """DAMON: one sample per annotated image, SMPL body (pseudo ground truth) in the camera frame.

    Expected tree::

        root/
          hot_dca_trainval.npz | hot_dca_test.npz     (train | test); object arrays
          hot_dca_val.npz                             (val: not in the release, see below)
          <imgname>, <polygon_2d_contact>, ...        paths from the npz, relative to root (a leading
                                                      "datasets/" is tried with and without)

    The npz is read without ``allow_pickle``: its object arrays go through the restricted unpickler
    (str, dict, ndarray only). Every path from the file must stay inside ``root`` (``..`` escapes and
    absolute paths are refused when the dataset is opened).

    The release has no validation file (DECO's code validates on the test file); ``split="val"``
    reads ``hot_dca_val.npz`` (a set you split off trainval yourself, in the same layout) and refuses,
    naming the file, when there is none: it never hands out the test set as "val".

    Per sample: ``image``; ``K`` = ``cam_k`` (+ 0.5 px pixel-centre shift); ``world_to_cam`` = identity
    (the body is already in the camera frame); ``body`` = SMPL ``pose``/``shape``/``transl``
    (estimates, not ground truth); ``contact`` on ``body_model``: ``contact_label`` (SMPL) or
    ``contact_label_smplx`` binarised at 0.5 (SMPL-X; transferred from SMPL when absent; the body is an
    APPROXIMATE conversion); ``bbox`` from the projected vertices. With ``extras=True`` the sample also
    gets ``extra`` = {``polygon_mask`` (H, W) uint8 (the 2D contact polygon, 0 when absent; crops and
    flips move it like the image), ``has_polygon`` (bool),
    ``objectwise`` (JSON: object name -> vertex ids on ``body_model``; "supporting" is its own name),
    ``scene_seg``, ``part_seg`` (absolute paths or "")}; leave it off to batch with other datasets.
    """

    def __init__(self, root, split: str = "train", *, transform=None, body_model: str = "smpl", model_path=None,
                 extras: bool = False, npz=None):
        check_choice("split", split, tuple(FILES))
        check_choice("body_model", body_model, ("smpl", "smplx"))
        from trumans_vision.io import safe_load_npz

        self.root = Path(root)
        self.split, self.transform, self.body_model, self.extras = split, transform, body_model, extras
        self.model_path = None if model_path is None else str(model_path)
        self.npz = Path(npz) if npz is not None else self.root / FILES[split]
        if not self.npz.is_file() and split == "val" and npz is None:
            raise FileNotFoundError(f"{self.npz}: DAMON has no validation split (the release ships "
                                    f"{FILES['train']} and {FILES['test']}; DECO validates on test): split one "
                                    f"off {FILES['train']} into this file, or use split='test' / npz=...")
        if not self.npz.is_file():
            raise FileNotFoundError(f"{self.npz}: DAMON annotation file not found")
        raw = safe_load_npz(self.npz, encoding="latin1")
        w = str(self.npz)
        missing = [k for k in REQUIRED if k not in raw]
        if missing:
            raise DataError(f"{w}: missing key {missing[0]!r}")
        n = len(raw["imgname"])
        data: dict[str, np.ndarray] = {}
        for key, shape in {**REQUIRED, **OPTIONAL}.items():
            if key not in raw:
                continue
            v = raw[key]
            if len(v) != n:
                raise DataError(f"{w}: key {key!r}: expected {n} entries (as imgname), got {len(v)}")
            if shape is not None and v.dtype == object:  # object array of per-image arrays
                try:
                    v = np.stack([np.asarray(x, dtype=np.float64).reshape(shape) for x in v])
                except (TypeError, ValueError):
                    raise DataError(f"{w}: key {key!r}: expected {n} arrays of shape {shape}") from None
            data[key] = array(v, w, key, (n, *shape)) if shape is not None else v
        self._data = data
        self._paths: dict[str, list] = {}
        for key in _PATH_KEYS:
            if key in data:
                self._paths[key] = [self._resolve(p, f"{w}: key {key!r} [{i}]") for i, p in enumerate(data[key])]

    def _resolve(self, rel, where: str) -> Path | None:
        if rel is None or (isinstance(rel, str) and rel == ""):
            return None
        rel = rel.decode() if isinstance(rel, bytes) else rel
        if not isinstance(rel, str):
            rel = str(rel)
        p = confine(self.root, rel, where)
        if not p.exists() and rel.startswith(_PREFIX):
            alt = confine(self.root, rel[len(_PREFIX):], where)
            if alt.exists():
                return alt
        return p

    def __len__(self) -> int:
        return len(self._data["imgname"])

    def image_path(self, index: int) -> Path:
        return self._paths["imgname"][index]

    def objectwise_contact(self, index: int) -> dict[str, np.ndarray]:
        """Object name -> int64 vertex ids in contact with it, on ``body_model`` (empty if not annotated)."""
        key = "contact_label_smplx_objectwise" if self.body_model == "smplx" else "contact_label_objectwise"
        src = self._data.get(key)
        if src is not None:
            return _vertex_dict(src[index], f"{self.npz}: key {key!r} [{index}]")
        other = self._data.get("contact_label_objectwise")
        if other is None:
            return {}
        out = {}
        for name, ids in _vertex_dict(other[index], f"{self.npz}: key 'contact_label_objectwise' [{index}]").items():
            lab = np.zeros(6890, dtype=np.float32)
            lab[ids] = 1.0
            out[name] = np.nonzero(contact_on(lab, "smpl", self.body_model, self.model_path))[0]
        return out

    def __getitem__(self, index: int) -> dict:
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} samples")
        index = index % len(self)
        d = self._data
        image = read_rgb(self.image_path(index))
        hw = tuple(image.shape[1:])
        K = dataset_K(d["cam_k"][index])
        pose = d["pose"][index]
        body = {"global_orient": pose[:3], "body_pose": pose[3:], "betas": d["shape"][index],
                "transl": d["transl"][index]}
        verts, _ = pose_body("smpl", "neutral", body, self.model_path)
        bbox = bbox_from_points(project_np(verts, K), hw)
        if self.body_model == "smplx" and "contact_label_smplx" in d:
            contact = (d["contact_label_smplx"][index] >= 0.5).astype(np.float32)
        else:
            contact = contact_on(d["contact_label"][index], "smpl", self.body_model, self.model_path)
        if self.body_model != "smpl":
            body = convert_body(body, "smpl", self.body_model, "neutral", self.model_path)
        body["gender"] = "neutral"
        rel = str(d["imgname"][index])
        sample = make_sample(image=image, K=K, world_to_cam=np.eye(4), body=body, bbox=bbox, dataset="damon",
                             sequence=str(Path(rel).parent), frame=index, view=Path(rel).name,
                             body_model=self.body_model, contact=contact)
        if self.extras:
            sample["extra"] = self._extras(index, hw)
        return self.transform(sample) if self.transform is not None else sample

    def _extras(self, index: int, hw) -> dict:
        mask = torch.zeros(hw, dtype=torch.uint8)
        poly = self._paths.get("polygon_2d_contact", [None] * len(self))[index]
        has = poly is not None and poly.is_file()
        if has:
            m = read_mask(poly)
            if m.shape != tuple(hw):
                raise DataError(f"{poly}: contact mask is {m.shape[1]}x{m.shape[0]}, image is {hw[1]}x{hw[0]}")
            mask = torch.from_numpy((m > 127).astype(np.uint8))
        obj = {k: v.tolist() for k, v in self.objectwise_contact(index).items()}
        paths = {k: self._paths.get(k, [None] * len(self))[index] for k in ("scene_seg", "part_seg")}
        return {"polygon_mask": mask, "has_polygon": torch.tensor(has),
                "objectwise": json.dumps(obj, sort_keys=True),
                **{k: "" if v is None else str(v) for k, v in paths.items()}}

    def __repr__(self) -> str:
        return dataset_repr(self, file=self.npz.name, body_model=self.body_model, extras=self.extras)


def _vertex_dict(value, where: str) -> dict[str, np.ndarray]:
    if isinstance(value, np.ndarray) and value.dtype == object and value.ndim == 0:
        value = value.item()
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise DataError(f"{where}: expected a dict object name -> vertex ids, got {type(value).__name__}")
    out = {}
    for k, v in value.items():
        ids = np.asarray(v, dtype=np.int64).reshape(-1)
        out[str(k)] = ids
    return out
