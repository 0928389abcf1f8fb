"""DAMON (contact estimation, DECO) in the shared sample schema."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from trumans_vision._checks import DataError, check_choice
from trumans_vision.io import read_mask, read_rgb
from trumans_vision.sample import NUM_VERTICES, make_sample

from ._peer_common import (
    array,
    clip_box,
    confine,
    contact_on,
    convert_body,
    dataset_K,
    project_np,
)
from ._repr import dataset_repr
from .annotation_index import unpack_blocks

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
        from ._peer_common import model_files
        from .annotation_index import AnnotationIndex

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
        models = model_files(("smpl", "smplx"), ("neutral",), self.model_path)
        self._ann = AnnotationIndex.open(
            "damon", self.root, {"npz": str(self.npz.resolve()), "body_model": body_model,
                                 "models": [str(m) for m in models]},
            [self.npz] + models, self._build)
        self._blocks = self._ann.meta["body_blocks"]
        self._images = self._ann.read("image")  # (N,) str: paths relative to root (checked when built)
        self._names = self._ann.read("imgname")  # (N,) str: as in the file
        self._data = self._raw() if extras else None

    def _raw(self) -> dict:
        """The checked arrays of the npz (object arrays through the restricted unpickler)."""
        from trumans_vision.io import safe_load_npz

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
        self._paths = {key: [self._resolve(p, f"{w}: key {key!r} [{i}]") for i, p in enumerate(data[key])]
                       for key in _PATH_KEYS if key in data}
        return data

    def _build(self) -> tuple[dict, dict]:
        """Per image: camera-frame body in ``body_model``, the unclipped box of the posed SMPL vertices,
        K, contact bits on ``body_model``, the image path relative to root."""
        from trumans_vision.sample import BODY_SHAPES

        from ._peer_common import pose_bodies, raw_box
        from .annotation_index import pack_blocks

        d = self._raw()
        n = len(d["imgname"])
        smpl = [{"global_orient": d["pose"][i, :3], "body_pose": d["pose"][i, 3:], "betas": d["shape"][i],
                 "transl": d["transl"][i]} for i in range(n)]
        verts = pose_bodies("smpl", "neutral", smpl, self.model_path)
        K = np.stack([dataset_K(d["cam_k"][i]) for i in range(n)]) if n else np.zeros((0, 3, 3))
        boxes = np.stack([raw_box(project_np(verts[i], K[i])) for i in range(n)]) if n else np.zeros((0, 4))
        contact = []
        for i in range(n):
            if self.body_model == "smplx" and "contact_label_smplx" in d:
                c = (d["contact_label_smplx"][i] >= 0.5).astype(np.float32)
            else:
                c = contact_on(d["contact_label"][i], "smpl", self.body_model, self.model_path)
            contact.append(np.packbits(c >= 0.5))
        bodies = smpl if self.body_model == "smpl" else [
            convert_body(b, "smpl", self.body_model, "neutral", self.model_path) for b in smpl]
        packed, spans = pack_blocks(bodies, tuple(BODY_SHAPES[self.body_model]))
        root = os.path.normpath(os.path.abspath(self.root))
        empty = [i for i, p in enumerate(self._paths["imgname"]) if p is None]
        if empty:
            raise DataError(f"{self.npz}: key 'imgname' [{empty[0]}]: empty image path")
        rel = [os.path.relpath(p, root) for p in self._paths["imgname"]]
        names = [str(x.decode() if isinstance(x, bytes) else x) for x in d["imgname"]]
        nv = NUM_VERTICES[self.body_model]
        return ({"body": packed, "K": K.astype(np.float32), "box": boxes,
                 "contact": np.stack(contact) if contact else np.zeros((0, -(-nv // 8)), np.uint8),
                 "image": np.asarray(rel, dtype=str), "imgname": np.asarray(names, dtype=str)},
                {"body_blocks": spans, "num_vertices": nv})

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
        return len(self._images)

    def image_path(self, index: int) -> Path:
        return self.root / str(self._images[index])

    def objectwise_contact(self, index: int) -> dict[str, np.ndarray]:
        """Object name -> int64 vertex ids in contact with it, on ``body_model`` (empty if not annotated)."""
        if self._data is None:
            self._data = self._raw()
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
        ann = self._ann
        image = read_rgb(self.image_path(index))
        hw = tuple(image.shape[1:])
        body = unpack_blocks(ann.row("body", index), self._blocks)
        body["gender"] = "neutral"
        contact = np.unpackbits(ann.row("contact", index), count=int(ann.meta["num_vertices"])).astype(np.float32)
        rel = str(self._names[index])
        sample = make_sample(image=image, K=ann.row("K", index), world_to_cam=np.eye(4),
                             body=body, bbox=clip_box(ann.row("box", index), hw), dataset="damon",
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
