"""``TrumansFrames``: the rendered TRUMANS dataset (written by ``trumans-vision render``) as a map-style
PyTorch dataset emitting the shared sample schema (:mod:`trumans_vision.sample`).

Expected folder tree (ARCHITECTURE.md, "Rendered dataset on disk")::

    <root>/manifest.json                      views, modalities, contact threshold, complete segments
    <root>/<seg>/contact.npz                  labels (T, 1310) bit-packed, signed (T, 10475) float16 m
    <root>/<seg>/body.npz                     world-frame SMPL-X parameters (T, n), pelvis_rest (3,)
    <root>/<seg>/<view>/cameras.npz           K (3, 3), world_to_cam (T, 4, 4), frame_ids (T,)
    <root>/<seg>/<view>/instances.json        id -> {"name", "class"}
    <root>/<seg>/<view>/rgb/<frame:06d>.jpg   depth/<frame:06d>.exr   seg/<frame:06d>.png   normal/...

One item = one (segment, view, frame). Body parameters are moved from the TRUMANS world into the
view's camera with the rest-pelvis formula (``global_orient -> R global_orient``,
``transl -> R (J0 + transl) + t - J0``, J0 = the rest pelvis stored in body.npz), so posing them with
the same body model in camera coordinates reproduces the rendered body.

``body_model="smpl"`` is an approximation (documented, use with care): contact labels move to SMPL
through :class:`~trumans_vision.contact.transfer.VertexTransfer` (SMPL-X -> SMPL) and the parameters
through :func:`trumans_vision.body.convert_body` (``global_orient`` and the 21 shared body joints kept,
SMPL's hand joints 22, 23 set to 0, betas copied (zero in TRUMANS), ``transl`` shifted so SMPL's rest
pelvis lands where SMPL-X's was). Shapes of the two models differ, so vertices agree only roughly.

``__init__`` reads the manifest and the small ``cameras.npz`` files only; images, depth, contact and
body files open lazily in the worker that needs them (safe with ``num_workers > 0``).

Example::

    ds = TrumansFrames("rendered", views=("follow", "ego"), modalities=("rgb", "depth", "seg"))
    loader = torch.utils.data.DataLoader(ds, batch_size=8, num_workers=2)
    batch = next(iter(loader))          # batch["image"] (8, 3, 484, 648) uint8, batch["contact"] (8, 10475)
"""

from __future__ import annotations

import json
import zlib
from collections import OrderedDict
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from trumans_vision._checks import DataError, check_choice

__all__ = ["TrumansFrames"]

SPLITS = ("all", "train", "val")
_SEGMENT_CACHE = 8  # per-process cache of segment files (body.npz, contact.npz)
_EXT = {"rgb": "jpg", "depth": "exr", "seg": "png", "normal": "exr"}
_SMPLX_BLOCKS = ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose", "expression",
                 "betas", "transl")


def _split_of(segment: str) -> str:
    """Deterministic segment-level split: 1 in 10 base segments (by CRC32 of the base name) is ``val``;
    augmented copies follow their base."""
    base = segment.split("_augment")[0]
    return "val" if zlib.crc32(base.encode()) % 10 == 0 else "train"


class TrumansFrames(Dataset):
    """Rendered TRUMANS frames (see the module docstring for the folder tree).

    Args:
        root: output folder of ``trumans-vision render``.
        split: ``"all"`` (default), ``"train"`` or ``"val"`` (segment-level, deterministic).
        transform: callable applied to each sample dict.
        body_model: ``"smplx"`` (native) or ``"smpl"`` (approximate, see the module docstring).
        model_path: folder of licensed body-model files (default: the mannequins).
        views: view names to serve (``follow``, ``ego``, ``orbit_0`` ...); all must be rendered.
        modalities: subset of the rendered modalities; ``rgb`` is always read (it is the image).
        segments: optional list of segment names to keep.
        contact_threshold: re-threshold the stored signed distances (m, below the stored clamp);
            None uses the stored labels.
        bbox: ``"auto"`` / ``"segmentation"``: box of the visible human pixels when segmentation was
            rendered (zeros when the person is not visible, e.g. in most ego frames), else of the
            projected vertices; ``"vertices"``: always the projected posed vertices (poses the body
            model per sample, slower).
    """

    def __init__(self, root: str | Path, split: str | None = "all", *, transform: Callable | None = None,
                 body_model: str = "smplx", model_path: str | Path | None = None,
                 views: Sequence[str] = ("follow",), modalities: Sequence[str] = ("rgb", "depth", "seg"),
                 segments: Sequence[str] | None = None, contact_threshold: float | None = None,
                 bbox: str = "auto"):
        self.root = Path(root)
        self.model_path = None if model_path is None else str(model_path)
        self._root_str = str(self.root)
        man_path = self.root / "manifest.json"
        if not man_path.is_file():
            raise FileNotFoundError(f"{man_path}: rendered dataset manifest not found (run trumans-vision render)")
        try:
            man = json.loads(man_path.read_text())
        except json.JSONDecodeError:
            raise DataError(f"{man_path}: not a valid manifest (JSON)") from None
        if man.get("format") != "trumans-vision-rendered":
            raise DataError(f"{man_path}: not a trumans-vision rendered dataset (format {man.get('format')!r})")
        if int(man.get("format_version", 0)) != 1:
            raise DataError(f"{man_path}: format version {man.get('format_version')} not supported (expected 1)")
        self.manifest = man
        check_choice("body_model", body_model, ("smplx", "smpl"))
        check_choice("split", split or "all", SPLITS)
        check_choice("bbox", bbox, ("auto", "segmentation", "vertices"))
        self.body_model = body_model
        self.transform = transform
        self.split = split or "all"
        self.views = tuple(views)
        for v in self.views:
            check_choice("views", v, man["views"])
        mods = tuple(dict.fromkeys(("rgb",) + tuple(modalities)))
        for m in mods:
            check_choice("modalities", m, man["modalities"])
        self.modalities = mods
        self.has_contact = bool(man.get("contact"))
        if contact_threshold is not None:
            clamp = float(man.get("contact_clamp", 0.1))
            if not -clamp < contact_threshold < clamp:
                raise ValueError(f"contact_threshold: expected a value inside (-{clamp}, {clamp}) m, got "
                                 f"{contact_threshold}")
        self.contact_threshold = contact_threshold
        self.bbox_mode = bbox
        segs = sorted(man.get("segments", {}))
        if segments is not None:
            for s in segments:
                check_choice("segments", s, segs)
            segs = [s for s in segs if s in set(segments)]
        if self.split != "all":
            segs = [s for s in segs if _split_of(s) == self.split]
        self.segments = segs
        self._cams: dict[tuple[str, str], dict] = {}
        index = []
        from trumans_vision.io import safe_load_npz

        for s in segs:
            for v in self.views:
                c = safe_load_npz(self.root / s / v / "cameras.npz")
                self._cams[(s, v)] = {"K": np.asarray(c["K"], np.float32),
                                      "world_to_cam": np.asarray(c["world_to_cam"], np.float32),
                                      "frame_ids": np.asarray(c["frame_ids"], np.int64)}
                index.extend((s, v, t) for t in range(len(c["frame_ids"])))
        self._index = index
        self._cache: dict = {}  # per process, filled lazily

    def __len__(self) -> int:
        return len(self._index)

    def __repr__(self) -> str:
        from ._repr import dataset_repr

        return dataset_repr(self, views=list(self.views), modalities=list(self.modalities), segments=len(self.segments),
                            body_model=self.body_model)

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_cache"] = {}
        return d

    # ---- lazily loaded per-segment files ---------------------------------------------------------
    def _seg_file(self, seg: str, name: str) -> dict:
        """body.npz / contact.npz of a segment, kept for the last few segments used by this process."""
        lru = self._cache.setdefault("segment_files", OrderedDict())
        key = (seg, name)
        if key in lru:
            lru.move_to_end(key)
            return lru[key]
        from trumans_vision.io import safe_load_npz

        lru[key] = safe_load_npz(self.root / seg / f"{name}.npz")
        while len(lru) > _SEGMENT_CACHE:
            lru.popitem(last=False)
        return lru[key]

    def _instances(self, seg: str, view: str) -> dict:
        key = (seg, view, "instances")
        if key not in self._cache:
            p = self.root / seg / view / "instances.json"
            if not p.is_file():
                raise FileNotFoundError(f"{p}: instance table not found")
            self._cache[key] = json.loads(p.read_text())
        return self._cache[key]

    def _smpl_transfer(self):
        if "smpl_transfer" not in self._cache:
            from trumans_vision.contact.transfer import VertexTransfer

            self._cache["smpl_transfer"] = VertexTransfer.between("smplx", "smpl")
        return self._cache["smpl_transfer"]

    def _body_model_x(self):
        if "smplx_model" not in self._cache:
            from trumans_vision.body import BodyModel

            self._cache["smplx_model"] = BodyModel("smplx", gender=self.manifest.get("gender", "male"),
                                                   model_path=self.model_path)
        return self._cache["smplx_model"]

    def path(self, seg: str, view: str, modality: str, frame_id: int) -> str:
        """Path (str) of one rendered file."""
        return f"{self._root_str}/{seg}/{view}/{modality}/{int(frame_id):06d}.{_EXT[modality]}"

    # ---- one sample ---------------------------------------------------------------------------------
    def _body(self, seg: str, t: int, T_wc: np.ndarray) -> tuple[dict, np.ndarray]:
        """World-frame parameters of row ``t`` moved into the camera ``T_wc`` by
        :func:`trumans_vision.geometry.move_body_to_camera` (float64)."""
        from trumans_vision.geometry import move_body_to_camera

        b = self._seg_file(seg, "body")
        j0 = np.asarray(b["pelvis_rest"], np.float64)
        params = {k: np.asarray(b[k][t], np.float32) for k in _SMPLX_BLOCKS if k in b}
        f64 = lambda x: torch.from_numpy(np.asarray(x, np.float64))  # noqa: E731
        go, tr = move_body_to_camera(f64(params["global_orient"]), f64(params["transl"]), f64(T_wc), f64(j0))
        params["global_orient"], params["transl"] = go.numpy().astype(np.float32), tr.numpy().astype(np.float32)
        params["gender"] = str(b.get("gender", np.array("male")))
        if params["gender"] not in ("neutral", "male", "female"):
            params["gender"] = "neutral"
        return params, j0

    def __getitem__(self, i: int) -> dict:

        from trumans_vision.io import read_exr, read_png16, read_rgb
        from trumans_vision.sample import make_sample

        if not -len(self) <= i < len(self):
            raise IndexError(f"index {i} out of range for {len(self)} samples")
        seg, view, t = self._index[i]
        cam = self._cams[(seg, view)]
        fid = int(cam["frame_ids"][t])
        K, T = cam["K"], cam["world_to_cam"][t]
        p = self.path(seg, view, "rgb", fid)
        image = read_rgb(p)
        depth = seg_img = None
        if "depth" in self.modalities:
            depth = torch.from_numpy(read_exr(self.path(seg, view, "depth", fid))[:, :, 0]).unsqueeze(0)
        use_seg = "seg" in self.manifest["modalities"] and self.bbox_mode in ("auto", "segmentation")
        if "seg" in self.modalities or use_seg:
            seg_np = read_png16(self.path(seg, view, "seg", fid)).astype(np.int32)
            if "seg" in self.modalities:
                seg_img = torch.from_numpy(seg_np)
        instances = self._instances(seg, view)
        params, j0 = self._body(seg, t, T)
        contact = None
        if self.has_contact:
            c = self._seg_file(seg, "contact")
            if self.contact_threshold is None:
                bits = np.asarray(c["labels"][t], np.uint8)
                contact = np.unpackbits(bits, count=int(c["num_vertices"])).astype(np.float32)
            else:
                contact = (np.asarray(c["signed"][t], np.float32) < self.contact_threshold).astype(np.float32)
        # person box
        box = None
        if use_seg:
            human = [int(k) for k, v in instances.items() if v.get("class") == "human"]
            mask = seg_np == human[0] if len(human) == 1 else np.isin(seg_np, human)
            rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
            ys, xs = (rows, cols) if len(rows) else (np.zeros(0, int), np.zeros(0, int))
            if len(xs):
                box = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], np.float32)
            else:  # the person is not visible in this view (e.g. ego): no box
                box = np.zeros(4, np.float32)
        if box is None:
            box = self._vertex_box(params, K, image.shape[-2:])
        if self.body_model == "smpl":
            from trumans_vision.body import convert_body

            if contact is not None:
                contact = self._smpl_transfer().labels(torch.from_numpy(contact)).numpy().astype(np.float32)
            params = convert_body(params, "smplx", "smpl", gender=params["gender"], model_path=self.model_path)
        sample = make_sample(image=image, K=K, world_to_cam=T, body=params, bbox=box, dataset="trumans",
                             sequence=seg, frame=fid, view=view, body_model=self.body_model, depth=depth,
                             segmentation=seg_img, instances=instances, contact=contact)
        if "normal" in self.modalities:
            n = read_exr(self.path(seg, view, "normal", fid))
            sample["normal"] = torch.from_numpy(np.ascontiguousarray(n.transpose(2, 0, 1)))
        return self.transform(sample) if self.transform is not None else sample

    def _vertex_box(self, params: dict, K: np.ndarray, hw) -> np.ndarray:
        """xyxy box of the posed SMPL-X vertices projected with K (camera-frame parameters), clipped."""
        bm = self._body_model_x()
        with torch.no_grad():
            out = bm({k: torch.from_numpy(np.asarray(v, np.float32))[None] for k, v in params.items()
                      if k != "gender"})
        v = out.vertices[0].numpy().astype(np.float64)
        v = v[v[:, 2] > 1e-3]
        if not len(v):
            return np.zeros(4, np.float32)
        uv = v @ np.asarray(K, np.float64).T
        uv = uv[:, :2] / uv[:, 2:3]
        h, w = int(hw[0]), int(hw[1])
        x0, y0 = np.clip(uv.min(0), 0, [w, h])
        x1, y1 = np.clip(uv.max(0), 0, [w, h])
        return np.array([x0, y0, x1, y1], np.float32)
