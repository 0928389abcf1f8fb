"""``TrumansFrames``: the rendered TRUMANS dataset (written by ``trumans-vision render``) as a map-style
PyTorch dataset emitting the shared sample schema (:mod:`trumans_vision.sample`).

Expected folder tree (ARCHITECTURE.md, "Rendered dataset on disk"), format version 2::

    <root>/manifest.json                      views, modalities, contact threshold, complete segments
    <root>/<seg>/arrays/*.npy, meta.json      per-frame arrays, one .npy each (trumans_vision.io.segment_arrays):
                                              contact labels bit-packed, signed distances float16 m,
                                              world-frame SMPL-X parameters, world_to_cam per view
    <root>/<seg>/<view>/instances.json        id -> {"name", "class"}
    <root>/<seg>/<view>/rgb/<frame:06d>.jpg   depth/<frame:06d>.exr   seg/<frame:06d>.png   normal/...

Format version 1 (``contact.npz``, ``body.npz``, ``<view>/cameras.npz``) is still read, at its cost: a
segment's archives load whole. ``root`` may also be a folder of tar shards written by
``trumans-vision pack`` (it holds ``shards.json``): the samples are identical.

One item = one (segment, view, frame). Body parameters are moved from the TRUMANS world into the
view's camera with the rest-pelvis formula (``global_orient -> R global_orient``,
``transl -> R (J0 + transl) + t - J0``, J0 = the rest pelvis stored with the segment), so posing them with
the same body model in camera coordinates reproduces the rendered body.

``body_model="smpl"``: on a render made with ``--smpl-fit`` (manifest ``smpl_fit``) the samples carry the
SMPL bodies the job fitted to each frame's SMPL-X mesh (:mod:`trumans_vision.body.fit`; moved into the
camera about SMPL's own rest pelvis) and the SMPL contact the job computed from the fitted mesh (same
rule and threshold; re-thresholded from its own signed distances with ``contact_threshold``). The SMPL
model file must be the one the job fitted (manifest ``smpl_fit.body_model_sha256``; it is looked for
beside the SMPL-X file, ``<dir>/smpl/``). Without the fit (older renders: ``trumans-vision migrate
--smpl-fit`` adds it) it falls back to an approximation, with a warning: contact labels move to SMPL
through :class:`~trumans_vision.contact.transfer.VertexTransfer` (SMPL-X -> SMPL) and the parameters
through :func:`trumans_vision.body.convert_body` (pose of the 21 shared body joints copied, betas
copied between two different shape spaces, ``transl`` shifted to SMPL's rest pelvis). Keypoints and
boxes come from the SMPL-X body either way. :meth:`TrumansFrames.smpl_fit_residual` gives a sample's fit
residual (mean, max mm).

Body model: the dataset is posed with the hand convention it was rendered with (manifest
``flat_hand_mean``, True for manifests written before it was recorded). Contact labels are vertex ids
of the body model the job used (manifest ``body_model_sha256``; mannequin vertex ``i`` is not licensed
SMPL-X vertex ``i``): when ``model_path`` resolves to another file, the dataset refuses (one line)
unless ``transfer_contact=True``, which moves the labels from the recorded mannequin onto this model
through the nearest-surface correspondence of the two rest templates (aligned at the rest pelvis)
(:meth:`~trumans_vision.contact.transfer.VertexTransfer.from_templates`, approximate).

``keypoints2d``: the 18 OpenPose COCO-18 points (:mod:`trumans_vision.keypoints`) of the posed
SMPL-X body projected into the view, confidence 0 for points behind the camera, outside the image or
hidden in the rendered depth map (read when depth was rendered); ``keypoints=False`` skips the posing.

``__init__`` reads the manifest only and keeps the sample index in numpy arrays
(:class:`~trumans_vision.loaders.trumans_store.FrameIndex`, ~4 bytes per frame); every file opens
lazily in the worker that needs it, and a sample reads only its own rows (safe with ``num_workers > 0``;
per-sample cost independent of segment length and count).

Example::

    ds = TrumansFrames("rendered", views=("follow", "ego"), modalities=("rgb", "depth", "seg"))
    loader = torch.utils.data.DataLoader(ds, batch_size=8, num_workers=2)
    batch = next(iter(loader))          # batch["image"] (8, 3, 484, 648) uint8, batch["contact"] (8, 10475)
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from trumans_vision._checks import DataError, UsageError, check_choice

from .trumans_store import SMPLX_BLOCKS, FileSource, FrameIndex, Row, open_source, slim_manifest

__all__ = ["TrumansFrames"]

SPLITS = ("all", "train", "val")


def _split_of(segment: str) -> str:
    """Deterministic segment-level split: 1 in 10 base segments (by CRC32 of the base name) is ``val``;
    augmented copies follow their base."""
    base = segment.split("_augment")[0]
    return "val" if zlib.crc32(base.encode()) % 10 == 0 else "train"


class TrumansFrames(Dataset):
    """Rendered TRUMANS frames (see the module docstring for the folder tree).

    Args:
        root: output folder of ``trumans-vision render``, or of ``trumans-vision pack`` (tar shards).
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
            rendered (no box, ``has_bbox`` False, when the person is not visible, e.g. in most ego
            frames), else of the projected vertices; ``"vertices"``: always the projected posed vertices.
        keypoints: give ``keypoints2d`` (poses the body model per sample).
        transfer_contact: allow contact labels rendered on the mannequin to be moved onto the body
            model of ``model_path`` (else a different model is refused).
    """

    def __init__(self, root: str | Path, split: str | None = "all", *, transform: Callable | None = None,
                 body_model: str = "smplx", model_path: str | Path | None = None,
                 views: Sequence[str] = ("follow",), modalities: Sequence[str] = ("rgb", "depth", "seg"),
                 segments: Sequence[str] | None = None, contact_threshold: float | None = None,
                 bbox: str = "auto", keypoints: bool = True, transfer_contact: bool = False):
        self.root = Path(root)
        self.model_path = None if model_path is None else str(model_path)
        man, self._source = open_source(self.root)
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
                raise UsageError(f"contact_threshold: expected a value inside (-{clamp}, {clamp}) m, got "
                                 f"{contact_threshold}")
        self.contact_threshold = contact_threshold
        self.bbox_mode = bbox
        self.keypoints = bool(keypoints)
        self.flat_hand_mean = bool(man.get("flat_hand_mean", True))
        self._contact_source = self._check_model(self.root / "manifest.json", transfer_contact)
        self.smpl_fitted = bool(man.get("smpl_fit"))
        if body_model == "smpl":
            self._check_smpl_model(self.root / "manifest.json")
        segs = sorted(man.get("segments", {}))
        if segments is not None:
            for s in segments:
                check_choice("segments", s, segs)
            keep = set(segments)
            segs = [s for s in segs if s in keep]
        if self.split != "all":
            segs = [s for s in segs if _split_of(s) == self.split]
        self.segments = segs
        self._index = FrameIndex.from_manifest(man, segs, self.views)
        self.manifest = slim_manifest(man)  # frame ids live in the numpy index only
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

    def locate(self, i: int) -> tuple[str, str, int]:
        """(segment, view, row) of sample ``i``."""
        seg, view, t, _ = self._index.locate(int(i))
        return seg, view, t

    def _check_model(self, man_path: Path, transfer: bool) -> str | None:
        """None when the contact labels belong to this loader's SMPL-X file; the recorded mannequin file
        to transfer them from when ``transfer``; else DataError (one line)."""
        from trumans_vision.body import resolve_model_file
        from trumans_vision.body.provenance import describe_model, file_sha256

        man = self.manifest
        recorded = man.get("body_model_sha256")
        if not self.has_contact or recorded is None:
            return None
        gender = man.get("gender", "male")
        path, source = resolve_model_file("smplx", gender, self.model_path)
        if file_sha256(path) == recorded:
            return None
        here = f"{'mannequin' if source == 'mannequin' else 'the model file'} {path}"
        if not transfer:
            raise DataError(f"{man_path}: contact labels are vertex ids of the {describe_model(man)} body model, "
                            f"not of {here}; pass the same model_path, or transfer_contact=True to move them")
        from trumans_vision.body.mannequin import mannequin_dir, model_filename

        src = mannequin_dir() / "smplx" / model_filename("smplx", gender)
        if not man.get("mannequin") or not src.is_file() or file_sha256(src) != recorded:
            raise DataError(f"{man_path}: transfer_contact needs the model the labels were computed on "
                            f"({describe_model(man)}); only labels rendered on this version's mannequin can be moved")
        return str(src)

    def _check_smpl_model(self, man_path: Path) -> None:
        """With fitted SMPL bodies: DataError (one line) when this loader's SMPL file is not the fitted one.
        Without: a warning that the SMPL samples are approximate."""
        import warnings

        from trumans_vision.body import resolve_model_file
        from trumans_vision.body.fit import smpl_folder_beside
        from trumans_vision.body.provenance import describe_model, file_sha256

        rec = self.manifest.get("smpl_fit")
        if not rec:
            warnings.warn(f"{man_path}: no fitted SMPL bodies (rendered without --smpl-fit): body_model='smpl' "
                          "samples copy the SMPL-X pose and betas and transfer the contact labels (approximate); "
                          "trumans-vision migrate --smpl-fit adds the fits", UserWarning, stacklevel=3)
            return
        gender = self.manifest.get("gender", "male")
        x_file, _ = resolve_model_file("smplx", gender, self.model_path)
        path, _ = resolve_model_file("smpl", gender, smpl_folder_beside(x_file))
        if file_sha256(path) != rec.get("body_model_sha256"):
            raise DataError(f"{man_path}: the SMPL bodies were fitted for the {describe_model(rec)} model, not for "
                            f"{path}; pass the model_path the render used")

    def smpl_fit_residual(self, i: int) -> np.ndarray | None:
        """(2,) float32 mm: mean and max distance of sample ``i``'s fitted SMPL mesh to the SMPL-X mesh carried
        over by the correspondence (None without the SMPL fit)."""
        if not self.smpl_fitted:
            return None
        seg, view, t, _ = self._index.locate(int(i) % len(self))
        row = self._source.row(seg, view, t, smpl=True)
        return None if row.smpl_fit_mm is None else np.asarray(row.smpl_fit_mm, np.float32)

    def _contact_transfer(self):
        """VertexTransfer from the recorded mannequin onto this loader's SMPL-X (``transfer_contact``)."""
        if "contact_transfer" not in self._cache:
            from trumans_vision.body import BodyModel
            from trumans_vision.contact.transfer import VertexTransfer

            src = BodyModel("smplx", gender=self.manifest.get("gender", "male"), model_path=self._contact_source)
            dst = self._body_model_x()
            sv, dv = (m.smplx.v_template.cpu().numpy() - m.rest_joints()[0, :1].cpu().numpy() for m in (src, dst))
            self._cache["contact_transfer"] = VertexTransfer.from_templates(  # templates aligned at the pelvis
                sv, src.faces.cpu().numpy(), dv, source="recorded smplx", target="smplx")
        return self._cache["contact_transfer"]

    def _smpl_transfer(self):
        if "smpl_transfer" not in self._cache:
            from trumans_vision.contact.transfer import VertexTransfer

            self._cache["smpl_transfer"] = VertexTransfer.between("smplx", "smpl", model_path=self.model_path)
        return self._cache["smpl_transfer"]

    def _body_model_x(self):
        """The SMPL-X posing model, shared by the process (DataLoader workers load it on first use)."""
        from trumans_vision.body import shared_body_model

        return shared_body_model("smplx", self.manifest.get("gender", "male"), self.model_path,
                                 flat_hand_mean=self.flat_hand_mean)

    def _pose(self, params: dict):
        """Posed SMPL-X (vertices (V, 3), joints (J, 3), float64, camera frame) of camera-frame ``params``."""
        bm = self._body_model_x()
        with torch.no_grad():
            out = bm({k: torch.from_numpy(np.asarray(v, np.float32))[None] for k, v in params.items()
                      if k != "gender"})
        return out.vertices[0].numpy().astype(np.float64), out.joints[0].numpy().astype(np.float64)

    def _keypoints(self, params: dict, posed, K, hw, depth, where) -> np.ndarray:
        """(18, 3) COCO-18 of the posed body in this view (see the module docstring)."""
        from trumans_vision.keypoints import coco18_from_parts, coco18_points, coco18_vertex_ids, project_keypoints

        if posed is not None:
            pts = coco18_points(posed[0][None], posed[1][None], "smplx")[0]
        else:  # joints and 5 face vertices only: a fraction of a full pose
            with torch.no_grad():
                j, v = self._body_model_x().joints_and_vertices(
                    {k: torch.from_numpy(np.asarray(x, np.float32))[None] for k, x in params.items() if k != "gender"},
                    coco18_vertex_ids("smplx"))
            pts = coco18_from_parts(j.double().numpy(), v.double().numpy())[0]
        d = depth
        if d is None and "depth" in self.manifest["modalities"]:
            d = self._decode(*where, "depth")[:, :, 0]
        return project_keypoints(pts, K, hw, depth=d)

    def posed_vertices(self, i: int) -> np.ndarray:
        """(V, 3) float64 metres: sample ``i``'s SMPL-X vertices in its camera frame, posed as rendered."""
        seg, view, t, _ = self._index.locate(int(i) % len(self))
        row = self._source.row(seg, view, t, signed=False)
        return self._pose(self._body(row, row.world_to_cam))[0]

    def path(self, seg: str, view: str, modality: str, frame_id: int) -> str:
        """Path (str) of one rendered file (rendered folders only)."""
        if not isinstance(self._source, FileSource):
            raise UsageError(f"{self.root}: a shard folder has no per-frame files")
        return self._source.path(seg, view, modality, frame_id)

    # ---- one sample ---------------------------------------------------------------------------------
    @staticmethod
    def _body(row: Row, T_wc: np.ndarray, smpl: bool = False) -> dict:
        """World-frame parameters of the row (``smpl``: its fitted SMPL body) moved into the camera ``T_wc``
        by :func:`trumans_vision.geometry.move_body_to_camera` about the model's rest pelvis (float64)."""
        from trumans_vision.geometry import move_body_to_camera

        body = row.smpl_body if smpl else row.body
        j0 = np.asarray(row.smpl_pelvis_rest if smpl else row.pelvis_rest, np.float64)
        params = {k: np.asarray(body[k], np.float32) for k in SMPLX_BLOCKS if k in body}
        f64 = lambda x: torch.from_numpy(np.asarray(x, np.float64))  # noqa: E731
        go, tr = move_body_to_camera(f64(params["global_orient"]), f64(params["transl"]), f64(T_wc), f64(j0))
        params["global_orient"], params["transl"] = go.numpy().astype(np.float32), tr.numpy().astype(np.float32)
        params["gender"] = row.gender if row.gender in ("neutral", "male", "female") else "neutral"
        return params

    def _decode(self, seg: str, view: str, t: int, fid: int, modality: str):
        """A frame file decoded: from its path (rendered folder) or its bytes (tar shard)."""
        from trumans_vision.io import read_exr, read_png16, read_rgb
        from trumans_vision.io.decode import decode_exr, decode_png16, decode_rgb

        src = self._source.read(seg, view, t, fid, modality)
        if isinstance(src, str):
            return {"rgb": read_rgb, "seg": read_png16, "depth": read_exr, "normal": read_exr}[modality](src)
        name, data = src
        return {"rgb": decode_rgb, "seg": decode_png16, "depth": decode_exr, "normal": decode_exr}[modality](
            data, name)

    def __getitem__(self, i: int) -> dict:
        from trumans_vision.sample import make_sample

        if not -len(self) <= i < len(self):
            raise IndexError(f"index {i} out of range for {len(self)} samples")
        seg, view, t, fid = self._index.locate(int(i) % len(self))
        fitted = self.body_model == "smpl" and self.smpl_fitted
        row = self._source.row(seg, view, t, signed=self.contact_threshold is not None, smpl=fitted)
        K, T = row.K, row.world_to_cam
        image = self._decode(seg, view, t, fid, "rgb")
        depth = seg_img = None
        if "depth" in self.modalities:
            depth = torch.from_numpy(self._decode(seg, view, t, fid, "depth")[:, :, 0]).unsqueeze(0)
        use_seg = "seg" in self.manifest["modalities"] and self.bbox_mode in ("auto", "segmentation")
        if "seg" in self.modalities or use_seg:
            seg_np = self._decode(seg, view, t, fid, "seg").astype(np.int32)
            if "seg" in self.modalities:
                seg_img = torch.from_numpy(seg_np)
        instances = row.instances
        params = self._body(row, T)
        contact = None
        if self.has_contact:
            if self.contact_threshold is None:
                contact = np.unpackbits(row.labels, count=int(row.num_vertices)).astype(np.float32)
            else:
                contact = (np.asarray(row.signed, np.float32) < self.contact_threshold).astype(np.float32)
            if self._contact_source is not None:
                contact = self._contact_transfer().labels(torch.from_numpy(contact)).numpy().astype(np.float32)
        posed = self._pose(params) if (self.bbox_mode == "vertices" or not use_seg) else None
        kp = None
        if self.keypoints:
            kp = self._keypoints(params, posed, K, image.shape[-2:], depth, (seg, view, t, fid))
        # person box
        box = None
        if use_seg:
            human = [int(k) for k, v in instances.items() if v.get("class") == "human"]
            mask = seg_np == human[0] if len(human) == 1 else np.isin(seg_np, human)
            rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
            ys, xs = (rows, cols) if len(rows) else (np.zeros(0, int), np.zeros(0, int))
            if len(xs):
                box = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], np.float32)
        else:
            box = self._vertex_box(posed[0], K, image.shape[-2:])
        if fitted:
            if row.smpl_body is None:
                raise DataError(f"{self.root / seg / 'arrays'}: no fitted SMPL rows although the manifest says "
                                "smpl_fit (incomplete migrate?)")
            params = self._body(row, T, smpl=True)
            if contact is not None and row.smpl_labels is None:
                raise DataError(f"{self.root / seg / 'arrays'}: no SMPL contact rows although the render has contact")
            if contact is not None and self.contact_threshold is None:
                contact = np.unpackbits(row.smpl_labels, count=6890).astype(np.float32)
            elif contact is not None:
                contact = (np.asarray(row.smpl_signed, np.float32) < self.contact_threshold).astype(np.float32)
        elif self.body_model == "smpl":
            from trumans_vision.body import convert_body

            if contact is not None:
                contact = self._smpl_transfer().labels(torch.from_numpy(contact)).numpy().astype(np.float32)
            params = convert_body(params, "smplx", "smpl", gender=params["gender"], model_path=self.model_path)
        sample = make_sample(image=image, K=K, world_to_cam=T, body=params, bbox=box, dataset="trumans",
                             sequence=seg, frame=fid, view=view, body_model=self.body_model, depth=depth,
                             segmentation=seg_img, instances=instances, contact=contact, keypoints2d=kp)
        if "normal" in self.modalities:
            n = self._decode(seg, view, t, fid, "normal")
            sample["normal"] = torch.from_numpy(np.ascontiguousarray(n.transpose(2, 0, 1)))
        return self.transform(sample) if self.transform is not None else sample

    def _vertex_box(self, verts: np.ndarray, K: np.ndarray, hw) -> np.ndarray | None:
        """xyxy box of posed camera-frame vertices (V, 3) projected with K, clipped (None: none in front)."""
        v = verts[verts[:, 2] > 1e-3]
        if not len(v):
            return None
        uv = v @ np.asarray(K, np.float64).T
        uv = uv[:, :2] / uv[:, 2:3]
        h, w = int(hw[0]), int(hw[1])
        x0, y0 = np.clip(uv.min(0), 0, [w, h])
        x1, y1 = np.clip(uv.max(0), 0, [w, h])
        return np.array([x0, y0, x1, y1], np.float32)
