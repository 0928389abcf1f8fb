"""``TrumansFrames``: the rendered TRUMANS dataset (written by ``trumans-vision render``) as a map-style
PyTorch dataset emitting the shared sample schema (:mod:`trumans_vision.sample`).

Expected folder tree (ARCHITECTURE.md, "Rendered dataset on disk"), format version 2::

    <root>/manifest.json                      views, modalities, contact threshold, complete segments
    <root>/<seg>/arrays/*.npy, meta.json      per-frame arrays, one .npy each (trumans_vision.rendered_format.ROWS):
                                              contact labels bit-packed, signed distances float16 m,
                                              world-frame SMPL-X parameters, world_to_cam per view and
                                              the per-view annotation rows ann.<view>.*
    <root>/<seg>/<view>/instances.json        id -> {"name", "class"}
    <root>/<seg>/<view>/rgb/<frame:06d>.jpg   depth/<frame:06d>.exr   seg/<frame:06d>.png   normal/...

Format version 1 (``contact.npz``, ``body.npz``, ``<view>/cameras.npz``) is still read, at its cost: a
segment's archives load whole. ``root`` may also be a folder of tar shards written by
``trumans-vision pack`` (it holds ``shards.json``): the samples are identical.

One item = one (segment, view, frame). A sample reads its rows and decodes the files of the asked
modalities (and its image); it computes nothing per frame: the job stored, per view, the body
parameters in the view's camera (the rest-pelvis formula ``global_orient -> R global_orient``,
``transl -> R (J0 + transl) + t - J0``, J0 = the rest pelvis stored with the segment, so posing them with
the same body model in camera coordinates reproduces the rendered body), the keypoints, both boxes and
the visible fraction (:mod:`trumans_vision.view_labels`; :meth:`TrumansFrames.annotations`). On a render
made before those rows a :class:`StaleRenderWarning` says to run ``trumans-vision migrate`` and they are
computed per sample, as before.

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
hidden in the rendered depth map (when depth was rendered); ``keypoints=False`` leaves them out.

``image``: the rendered rgb, or for a render without rgb the follow view's frame of the source release's
video (:meth:`TrumansFrames.image`; other views, or no release at hand, are a one-line error at
construction saying how to render the images).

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

import warnings
import zlib
from collections import OrderedDict
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from trumans_vision._checks import DataError, UsageError, check_choice
from trumans_vision.rendered_format import ANNOTATIONS_VERSION, MODALITIES, SMPLX_BLOCKS

from .trumans_store import FileSource, FrameIndex, Row, open_source, slim_manifest

__all__ = ["TrumansFrames", "StaleRenderWarning"]


class StaleRenderWarning(UserWarning):
    """A rendered folder made before a row the loader reads was stored: it is computed per sample, slower;
    ``trumans-vision migrate`` adds it."""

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
        modalities: subset of the rendered modalities; only their files are decoded. ``image`` is always
            given: the rendered rgb, or for a render without rgb (``--modalities depth,seg``) the follow
            view's frame of the source release's video (see :meth:`image`).
        segments: optional list of segment names to keep.
        contact_threshold: re-threshold the stored signed distances (m, below the stored clamp);
            None uses the stored labels.
        bbox: ``"auto"`` / ``"segmentation"``: box of the visible human pixels when segmentation was
            rendered (no box, ``has_bbox`` False, when the person is not visible, e.g. in most ego
            frames), else of the projected vertices; ``"vertices"``: always the projected posed vertices.
        keypoints: give ``keypoints2d`` (read from the stored rows).
        transfer_contact: allow contact labels rendered on the mannequin to be moved onto the body
            model of ``model_path`` (else a different model is refused).
        release: the source TRUMANS release (default: the manifest's ``source_release``); only read for
            the image of a render without rgb.
    """

    def __init__(self, root: str | Path, split: str | None = "all", *, transform: Callable | None = None,
                 body_model: str = "smplx", model_path: str | Path | None = None,
                 views: Sequence[str] = ("follow",), modalities: Sequence[str] = ("rgb", "depth", "seg"),
                 segments: Sequence[str] | None = None, contact_threshold: float | None = None,
                 bbox: str = "auto", keypoints: bool = True, transfer_contact: bool = False,
                 release: str | Path | None = None):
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
            if m != "rgb":
                check_choice("modalities", m, man["modalities"])
        self.modalities = mods
        self._video_root = None if "rgb" in man["modalities"] else self._video_source(man, release)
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
        self.stored_labels = man.get("annotations") == ANNOTATIONS_VERSION
        if not self.stored_labels and len(self._index):
            warnings.warn(f"{self.root}: rendered before the per-view annotation rows, so keypoints and boxes are "
                          f"computed per sample (a body posed each time); {self._migrate_hint()}",
                          StaleRenderWarning, stacklevel=2)

    def __len__(self) -> int:
        return len(self._index)

    def _migrate_hint(self) -> str:
        if isinstance(self._source, FileSource):
            return f"run: trumans-vision migrate {self.root}"
        return ("pack them again from the migrated rendered folder: trumans-vision migrate RENDERED, then "
                f"trumans-vision pack RENDERED {self.root}_new")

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

    def posed_vertices(self, i: int) -> np.ndarray:
        """(V, 3) float64 metres: sample ``i``'s SMPL-X vertices in its camera frame, posed as rendered."""
        seg, view, t, _ = self._index.locate(int(i) % len(self))
        row = self._source.row(seg, view, t, signed=False)
        from trumans_vision.view_labels import pose_in_camera

        return pose_in_camera(self._body_model_x(), self._body(row, row.world_to_cam))[0]

    def path(self, seg: str, view: str, modality: str, frame_id: int) -> str:
        """Path (str) of one rendered file (rendered folders only)."""
        if not isinstance(self._source, FileSource):
            raise UsageError(f"{self.root}: a shard folder has no per-frame files")
        return self._source.path(seg, view, modality, frame_id)

    # ---- one sample ---------------------------------------------------------------------------------
    @staticmethod
    def _body(row: Row, T_wc: np.ndarray, smpl: bool = False) -> dict:
        """World-frame parameters of the row in the camera ``T_wc``: the stored ``ann.<view>`` camera-frame
        ``global_orient`` / ``transl`` when the render has them, else
        :func:`trumans_vision.view_labels.camera_params` (what the job stored them from). ``smpl``: the
        row's fitted SMPL body, moved the same way about SMPL's rest pelvis."""
        from trumans_vision.view_labels import camera_params

        if smpl:
            params = camera_params(row.smpl_body, T_wc, row.smpl_pelvis_rest)
        elif row.ann is not None:
            params = {k: np.asarray(row.body[k], np.float32) for k in SMPLX_BLOCKS if k in row.body}
            params["global_orient"], params["transl"] = row.ann["global_orient"], row.ann["transl"]
        else:
            params = camera_params(row.body, T_wc, row.pelvis_rest)
        params["gender"] = row.gender if row.gender in ("neutral", "male", "female") else "neutral"
        return params

    def _decode(self, seg: str, view: str, t: int, fid: int, modality: str):
        """A frame file decoded (:data:`trumans_vision.rendered_format.MODALITIES`): from its path (rendered
        folder) or its bytes (tar shard)."""
        src = self._source.read(seg, view, t, fid, modality)
        if isinstance(src, str):
            return MODALITIES[modality].read(src)
        name, data = src
        return MODALITIES[modality].decode(data, name)

    def _video_source(self, man: dict, release) -> Path:
        """The release whose videos give the follow view's image of a render without rgb (checked now:
        other views, or no release at hand, are a one-line error saying how to get the images)."""
        src = Path(release) if release is not None else Path(man.get("source_release", ""))
        rendered = ",".join(["rgb"] + [m for m in man["modalities"] if m != "rgb"])
        how = (f"render them: trumans-vision render {src if str(src) else 'RELEASE'} NEW_OUT --views "
               f"{','.join(man['views'])} --modalities {rendered}")
        others = [v for v in self.views if v != "follow"]
        if others:
            raise DataError(f"{self.root / 'manifest.json'}: no rgb rendered, and the {others[0]} view has no video "
                            f"to take its image from; {how}")
        if self.views and not (src / "video_render").is_dir():
            raise FileNotFoundError(f"{src / 'video_render'}: no rgb rendered in {self.root}, and the source "
                                    f"release's videos (the follow view's image) are not at hand; pass release=, "
                                    f"or {how}")
        return src

    def image(self, seg: str, view: str, t: int, fid: int) -> torch.Tensor:
        """The sample's (3, H, W) uint8 image: the rendered rgb, or (render without rgb) the release video's
        frame ``fid`` resized to the view's size with ``cv2.INTER_AREA``, as the job writes it before JPEG
        encoding. Video readers stay open per process, one per segment (the last four), and the decoded
        frames of the last 32 samples are kept, so reading a segment in order decodes forward."""
        if self._video_root is None:
            return self._decode(seg, view, t, fid, "rgb")
        frames = self._cache.setdefault("video_frames", OrderedDict())
        key = (seg, int(fid))
        if key not in frames:
            readers = self._cache.setdefault("videos", OrderedDict())
            if seg not in readers:
                from trumans_vision.release import TrumansRelease

                readers[seg] = TrumansRelease(self._video_root).video(seg)
                while len(readers) > 4:
                    readers.popitem(last=False)[1].close()
            readers.move_to_end(seg)
            rgb = readers[seg].read(int(fid))
            h, w = (int(x) for x in self.manifest["image_size"][view])
            if rgb.shape[:2] != (h, w):
                import cv2

                rgb = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
            frames[key] = rgb
            while len(frames) > 32:
                frames.popitem(last=False)
        frames.move_to_end(key)
        return torch.from_numpy(frames[key]).permute(2, 0, 1)

    def _labels(self, row: Row, params: dict, where, hw, depth, seg_np) -> tuple:
        """(keypoints2d or None, box or None) of the sample: the stored rows, or (a render made before them)
        computed here the way the job computes them (:mod:`trumans_vision.view_labels`)."""
        use_seg = "seg" in self.manifest["modalities"] and self.bbox_mode in ("auto", "segmentation")
        if row.ann is not None:
            box = row.ann["box_seg"] if use_seg else row.ann["box_vertices"]
            box = None if np.isnan(box).any() else box
            return (row.ann["keypoints2d"] if self.keypoints else None), box
        from trumans_vision.view_labels import frame_labels, human_ids, pose_in_camera, seg_box

        if use_seg and seg_np is None:
            seg_np = self._decode(*where, "seg")
        posed = None
        if self.keypoints or not use_seg:
            posed = pose_in_camera(self._body_model_x(), params)
        kp = None
        if self.keypoints:
            if depth is None and "depth" in self.manifest["modalities"]:
                depth = self._decode(*where, "depth")[:, :, 0]
            kp = frame_labels(params, posed[0], posed[1], row.K, hw, depth=depth)["keypoints2d"]
        if use_seg:
            box = seg_box(seg_np, human_ids(row.instances))
        else:
            from trumans_vision.view_labels import vertex_box

            box = vertex_box(posed[0], row.K, hw)
        return kp, box

    def __getitem__(self, i: int) -> dict:
        from trumans_vision.sample import make_sample

        if not -len(self) <= i < len(self):
            raise IndexError(f"index {i} out of range for {len(self)} samples")
        seg, view, t, fid = self._index.locate(int(i) % len(self))
        fitted = self.body_model == "smpl" and self.smpl_fitted
        row = self._source.row(seg, view, t, signed=self.contact_threshold is not None, smpl=fitted)
        K, T = row.K, row.world_to_cam
        image = self.image(seg, view, t, fid)
        depth_np = seg_np = depth = seg_img = None
        if "depth" in self.modalities:
            depth_np = self._decode(seg, view, t, fid, "depth")[:, :, 0]
            depth = torch.from_numpy(depth_np).unsqueeze(0)
        if "seg" in self.modalities:
            seg_np = self._decode(seg, view, t, fid, "seg")
            seg_img = torch.from_numpy(seg_np.astype(np.int32))
        params = self._body(row, T)
        contact = None
        if self.has_contact:
            if self.contact_threshold is None:
                contact = np.unpackbits(row.labels, count=int(row.num_vertices)).astype(np.float32)
            else:
                contact = (np.asarray(row.signed, np.float32) < self.contact_threshold).astype(np.float32)
            if self._contact_source is not None:
                contact = self._contact_transfer().labels(torch.from_numpy(contact)).numpy().astype(np.float32)
        kp, box = self._labels(row, params, (seg, view, t, fid), tuple(image.shape[-2:]), depth_np, seg_np)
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
                contact = self._smpl_transfer().labels(contact)  # scipy CSR @ vector: ~50 us, torch sparse ~2 ms
            params = convert_body(params, "smplx", "smpl", gender=params["gender"], model_path=self.model_path)
        sample = make_sample(image=image, K=K, world_to_cam=T, body=params, bbox=box, dataset="trumans",
                             sequence=seg, frame=fid, view=view, body_model=self.body_model, depth=depth,
                             segmentation=seg_img, instances=row.instances, contact=contact, keypoints2d=kp)
        if "normal" in self.modalities:
            n = self._decode(seg, view, t, fid, "normal")
            sample["normal"] = torch.from_numpy(np.ascontiguousarray(n.transpose(2, 0, 1)))
        return self.transform(sample) if self.transform is not None else sample

    def annotations(self, i: int) -> dict:
        """Sample ``i``'s stored per-view rows (:data:`trumans_vision.view_labels.LABEL_FIELDS` -> arrays:
        camera-frame ``global_orient`` / ``transl``, ``keypoints2d``, ``box_seg`` / ``box_vertices`` (NaN:
        none) and ``visible_fraction`` (NaN: unknown)); DataError for a render made before them."""
        seg, view, t, _ = self._index.locate(int(i) % len(self))
        row = self._source.row(seg, view, t)
        if row.ann is None:
            raise DataError(f"{self.root}: no annotation rows (rendered before them); {self._migrate_hint()}")
        return dict(row.ann)
