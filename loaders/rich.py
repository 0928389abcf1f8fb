"""RICH (contact estimation, BSTRO) in the shared sample schema."""

from __future__ import annotations

import functools
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from trumans_vision._checks import DataError, check_choice
from trumans_vision.body import rest_pelvis
from trumans_vision.io import read_rgb
from trumans_vision.sample import NUM_VERTICES, make_sample

from ._peer_common import (
    GENDER_NAMES,
    array,
    body_to_camera,
    clip_box,
    contact_on,
    convert_body,
    dataset_K,
    project_np,
    require,
)
from ._repr import dataset_repr
from .annotation_index import unpack_blocks

__all__ = ["RICH", "read_calibration"]

SPLITS = ("train", "val", "test")
# image extension of the raw release per capture; downsampled copies are usually .jpg / .jpeg
IMAGE_EXT = {"Gym": "bmp", "BBQ": "bmp", "ParkingLot1": "bmp", "ParkingLot2": "bmp", "Pavallion": "png",
             "LectureHall": "png"}
_FALLBACK_EXT = ("jpg", "jpeg", "png", "bmp")
NATIVE_SIZE = (4112, 3008)  # (W, H) of the raw frames; rotated cameras are (3008, 4112)


def read_calibration(path: str | Path) -> dict:
    """One RICH camera XML: ``world_to_cam`` (4, 4) reference -> camera, ``K`` (3, 3) as stored (OpenCV
    pixel convention, raw resolution), ``dist`` (k1, k2). Errors name the file and the element."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: RICH calibration XML not found")
    try:
        tree = ET.parse(path)
    except ET.ParseError as e:
        raise DataError(f"{path}: not valid XML ({e})") from None

    def values(tag: str, n: int) -> np.ndarray:
        node = tree.find(f"./{tag}/data")
        if node is None or node.text is None:
            raise DataError(f"{path}: missing element {tag}/data")
        try:
            v = np.array([float(x) for x in node.text.split()], dtype=np.float64)
        except ValueError:
            raise DataError(f"{path}: element {tag}/data: not numbers") from None
        if v.size < n:
            raise DataError(f"{path}: element {tag}/data: expected {n} values, got {v.size}")
        return v[:n]

    T = np.eye(4)
    T[:3, :4] = values("CameraMatrix", 12).reshape(3, 4)
    return {"world_to_cam": T, "K": values("Intrinsics", 9).reshape(3, 3), "dist": values("Distortion", 2)}


def green_vertices(path: str | Path) -> np.ndarray:
    """(V,) float32 0/1: vertices of an OBJ coloured pure green (0, 255, 0) (or (0, 1, 0) in 0..1 files).

    Reads only the ``v x y z r g b`` lines (vectorised; faces are not needed for the labels).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: contact OBJ not found")
    st = path.stat()
    return _green_cached(str(path), st.st_size, st.st_mtime_ns).copy()


@functools.lru_cache(maxsize=32)
def _green_cached(path: str, size: int, mtime: int) -> np.ndarray:
    with open(path, "rb") as f:
        lines = [ln[2:] for ln in f.read().splitlines() if ln.startswith(b"v ")]
    try:
        vals = np.array(b" ".join(lines).split(), dtype=np.float64)
        vals = vals.reshape(len(lines), -1)
    except ValueError:
        raise DataError(f"{path}: vertex lines are not all 'v x y z r g b'") from None
    if vals.shape[1] < 6:
        raise DataError(f"{path}: OBJ has no vertex colours (expected contact vertices in green)")
    c = vals[:, 3:6]
    if c.max(initial=0.0) > 1.0:
        c = c / 255.0
    return ((c[:, 1] > 0.99) & (c[:, 0] < 0.01) & (c[:, 2] < 0.01)).astype(np.float32)


@functools.lru_cache(maxsize=8)
def _hand_pca(gender: str, n: int, model_path: str | None):
    """(left components (n, 45), right components (n, 45), left mean (45,), right mean (45,)) float64."""
    import contextlib
    import io

    import smplx

    from ._peer_common import body_model

    path = Path(body_model("smplx", gender, model_path).model_file)
    with contextlib.redirect_stdout(io.StringIO()):  # smplx prints notes about the file
        m = smplx.SMPLX(str(path), ext="npz" if path.suffix == ".npz" else "pkl", gender=gender, use_pca=True,
                        num_pca_comps=n, flat_hand_mean=False)
    return (m.left_hand_components.double().numpy(), m.right_hand_components.double().numpy(),
            m.left_hand_mean.double().numpy(), m.right_hand_mean.double().numpy())


def expand_hands(body: dict, gender: str, model_path: str | None = None) -> dict:
    """PCA hand coefficients (n < 45, ``flat_hand_mean=False``) -> full 45-value axis-angle per hand
    (absolute, i.e. for ``flat_hand_mean=True``): ``coeffs @ components[:n] + hand_mean``. A 45-value
    pose gets the mean added (the same convention without PCA)."""
    out = dict(body)
    for side, i_comp, i_mean in (("left", 0, 2), ("right", 1, 3)):
        key = f"{side}_hand_pose"
        v = np.asarray(body.get(key, np.zeros(12)), dtype=np.float64).reshape(-1)
        pca = _hand_pca(gender, 45, model_path)
        if v.size < 45:
            out[key] = v @ pca[i_comp][: v.size] + pca[i_mean]
        else:
            out[key] = v[:45] + pca[i_mean]
    return out


class RICH(Dataset):
    """RICH: one sample per (sequence, frame, subject, camera), SMPL-X body in that camera's frame.

    Expected tree (the official release)::

        root/
          data/bodies/{split}/<Capture>_<SubjectID>[_<ID2>]_<action>/<FRAME:05d>/<SUBJ>.pkl
          data/human_scene_contact/{split}/<SEQ>/<FRAME:05d>/<SUBJ>.pkl   'contact' (6890,) SMPL
          data/human_scene_contact/{split}/<SEQ>/<FRAME:05d>/<SUBJ>.obj   SMPL-X, contact in green
          data/images/{split}/<SEQ>/cam_<CAM:02d>/<FRAME:05d>_<CAM:02d>.<bmp|png|jpg>
          data/scan_calibration/<Capture>/calibration/<CAM:03d>.xml
          resource/gender.json                  optional: subject id -> "male"/"female"

    Body fits live in the reference frame (camera 0, R = I, t = 0 by convention); each sample moves
    the body into its camera with ``T_cam @ inv(T_cam0)`` about the rest pelvis; ``world_to_cam`` is
    the XML's ``CameraMatrix`` (reference -> camera). PCA hands are expanded to 45-value axis-angle
    with the model's hand components (``flat_hand_mean=False``). ``K`` comes from ``Intrinsics``, moved
    to the project's pixel-centre convention and scaled by image_width / raw width when the images on
    disk are downsampled (e.g. 4x JPEGs); with ``undistort=True`` images with ``k1, k2 != 0`` are
    undistorted to that pinhole ``K`` (the maps are built once per camera and image size in each worker).
    Contact: ``body_model="smplx"`` reads the OBJ's green vertices
    (falling back to transferring the SMPL labels), ``body_model="smpl"`` the pickle's ``contact``
    (falling back to transferring the OBJ); an SMPL sample's body is an APPROXIMATE conversion.
    ``meta.view`` is ``"cam_<CAM:02d>/<SUBJ>"``. ``cameras`` restricts the camera ids.

    The labels are computed once (camera-frame parameters in ``body_model``, boxes at the raw resolution,
    contact bits, intrinsics, distortion) into an
    :class:`~trumans_vision.loaders.annotation_index.AnnotationIndex` in the cache folder, keyed by the
    body and contact files', calibrations' and body-model files' size + mtime; a sample decodes its image
    and reads its rows. A damaged body or contact file is reported when the dataset is opened.
    """

    def __init__(self, root, split: str = "train", *, transform=None, body_model: str = "smplx", model_path=None,
                 cameras=None, undistort: bool = True):
        check_choice("split", split, SPLITS)
        check_choice("body_model", body_model, ("smplx", "smpl"))
        self.root = Path(root)
        self.split, self.transform, self.body_model = split, transform, body_model
        self.undistort = undistort
        self.model_path = None if model_path is None else str(model_path)
        bodies = self.root / "data" / "bodies" / split
        if not bodies.is_dir():
            raise FileNotFoundError(f"{bodies}: RICH bodies folder not found")
        gender_file = self._gender_file()
        self._genders = self._read_genders(gender_file)
        calib_files: list[Path] = []
        listing, sources = [], []  # (seq, frame, subj, cams), all files the labels are read from
        for seq_dir in sorted(p for p in bodies.iterdir() if p.is_dir()):
            seq = seq_dir.name
            capture = seq.split("_")[0]
            cams, files = self._camera_files(capture)
            calib_files += files
            img_seq = self.root / "data" / "images" / split / seq
            cams = [c for c in cams if (img_seq / f"cam_{c:02d}").is_dir()]
            for frame_dir in sorted(p for p in seq_dir.iterdir() if p.is_dir() and p.name.isdigit()):
                for pkl in sorted(frame_dir.glob("*.pkl")):
                    listing.append((seq, int(frame_dir.name), pkl.stem, cams))
                    sources.append(pkl)
                    base = self._contact_base(seq, int(frame_dir.name), pkl.stem)
                    sources += [q for q in (base.with_suffix(".pkl"), base.with_suffix(".obj")) if q.is_file()]
        from ._peer_common import model_files
        from .annotation_index import AnnotationIndex

        kinds = ("smplx", "smpl")  # posing (SMPL-X) and the contact transfer / conversion (both)
        models = model_files(kinds, ("neutral", "male", "female"), self.model_path)
        sources += sorted(set(calib_files)) + models + ([gender_file] if gender_file else [])
        self._ann = AnnotationIndex.open(
            "rich", self.root, {"split": split, "body_model": body_model, "models": [str(m) for m in models]},
            sources, lambda: self._build(listing))
        m = self._ann.meta
        self._seq_names, self._subj_names, self._blocks = m["sequences"], m["subjects"], m["body_blocks"]
        table = self._ann.read("sample")  # (N, 5) int64: sequence, frame, subject, camera, contact row
        keep = np.ones(len(table), bool)
        if cameras is not None:
            keep &= np.isin(table[:, 3], np.asarray([int(x) for x in cameras], np.int64))
        self._rows = np.flatnonzero(keep).astype(np.int64)
        self._index = table[self._rows]
        self._cache: dict = {}

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_cache"] = {}
        return d

    # -- indexing helpers --------------------------------------------------------------------------
    def _gender_file(self) -> Path | None:
        for p in (self.root / "resource" / "gender.json", self.root / "resource" / "meta" / "gender.json"):
            if p.is_file():
                return p
        return None

    @staticmethod
    def _read_genders(p: Path | None) -> dict:
        if p is None:
            return {}
        try:
            return {str(k): GENDER_NAMES.get(str(v).lower(), "neutral") for k, v in json.loads(p.read_text()).items()}
        except (json.JSONDecodeError, AttributeError):
            raise DataError(f"{p}: expected a JSON object subject id -> gender") from None

    def _camera_files(self, capture: str) -> tuple[list[int], list[Path]]:
        folder = self.root / "data" / "scan_calibration" / capture / "calibration"
        if not folder.is_dir():
            raise FileNotFoundError(f"{folder}: RICH calibration folder not found")
        files = [p for p in sorted(folder.glob("*.xml")) if p.stem.isdigit()]
        cams = sorted(int(p.stem) for p in files)
        if 0 not in cams:
            raise FileNotFoundError(f"{folder / '000.xml'}: calibration of the reference camera not found")
        return cams, files

    def _calibrations(self, capture: str) -> dict[int, dict]:
        _, files = self._camera_files(capture)
        return {int(p.stem): read_calibration(p) for p in files}

    def _contact_base(self, seq: str, frame: int, subj: str) -> Path:
        return self.root / "data" / "human_scene_contact" / self.split / seq / f"{frame:05d}" / subj

    def __len__(self) -> int:
        return len(self._index)

    def image_path(self, index: int) -> Path:
        s, frame, _, cam, _ = (int(x) for x in self._index[index])
        seq = self._seq_names[s]
        folder = self.root / "data" / "images" / self.split / seq / f"cam_{cam:02d}"
        stem = f"{frame:05d}_{cam:02d}"
        exts = [IMAGE_EXT.get(seq.split("_")[0], "png")] + list(_FALLBACK_EXT)
        for ext in exts:
            p = folder / f"{stem}.{ext}"
            if p.is_file():
                return p
        raise FileNotFoundError(f"{folder / stem}.{exts[0]}: RICH image not found (also tried "
                                f"{', '.join(_FALLBACK_EXT)})")

    # -- the index (built once) --------------------------------------------------------------------
    def _body(self, seq: str, frame: int, subj: str) -> tuple[dict, str]:
        from trumans_vision.io import safe_load_pickle

        path = self.root / "data" / "bodies" / self.split / seq / f"{frame:05d}" / f"{subj}.pkl"
        raw = safe_load_pickle(path, encoding="latin1")
        w = str(path)
        body = {"global_orient": array(require(raw, "global_orient", w), w, "global_orient", (3,)),
                "body_pose": array(require(raw, "body_pose", w), w, "body_pose", (63,)),
                "betas": array(np.asarray(require(raw, "betas", w)).reshape(-1), w, "betas", (None,)),
                "transl": array(require(raw, "transl", w), w, "transl", (3,))}
        if body["betas"].size < 10:
            raise DataError(f"{w}: key 'betas': expected at least 10 values, got {body['betas'].size}")
        body["betas"] = body["betas"][:10]
        for k, n in (("jaw_pose", 3), ("expression", 10)):
            if k in raw:
                v = np.asarray(raw[k], dtype=np.float64).reshape(-1)
                body[k] = np.pad(v[:n], (0, max(0, n - v.size)))
        for k in ("left_hand_pose", "right_hand_pose"):
            if k in raw:
                v = np.asarray(raw[k], dtype=np.float64).reshape(-1)
                if v.size not in range(1, 46):
                    raise DataError(f"{w}: key {k!r}: expected 1..45 values (PCA or axis-angle), got {v.size}")
                body[k] = v
        g = raw.get("gender", self._genders.get(subj, "neutral"))
        g = g.decode() if isinstance(g, bytes) else str(g)
        gender = GENDER_NAMES.get(g.lower(), "neutral")
        return expand_hands(body, gender, self.model_path), gender

    def _contact(self, seq: str, frame: int, subj: str):
        from trumans_vision.io import safe_load_pickle

        base = self._contact_base(seq, frame, subj)
        pkl, obj = base.with_suffix(".pkl"), base.with_suffix(".obj")
        want_obj = self.body_model == "smplx"
        order = [(obj, "smplx"), (pkl, "smpl")] if want_obj else [(pkl, "smpl"), (obj, "smplx")]
        for path, topo in order:
            if not path.is_file():
                continue
            if topo == "smpl":
                raw = safe_load_pickle(path, encoding="latin1")
                labels = array(require(raw, "contact", str(path)), str(path), "contact", (6890,))
            else:
                labels = green_vertices(path)
                if labels.size != 10475:
                    raise DataError(f"{path}: expected 10475 SMPL-X vertices, got {labels.size}")
            return contact_on(labels, topo, self.body_model, self.model_path)
        return None

    def _build(self, listing) -> tuple[dict, dict]:
        """Rows of every (sequence, frame, subject, camera) of ``listing``; the body posed per camera (in
        batches) for the box at the raw resolution."""
        from trumans_vision.sample import BODY_SHAPES

        from ._peer_common import pose_bodies, raw_box
        from .annotation_index import pack_blocks

        seqs = sorted({x[0] for x in listing})
        subjs = sorted({x[2] for x in listing})
        calibs = {c: self._calibrations(c) for c in sorted({s.split("_")[0] for s in seqs})}
        rows, bodies, genders, contact, has_contact = [], [], [], [], []
        cam_bodies: dict[tuple, list] = {}  # (gender) -> [(row index, camera-frame SMPL-X body)]
        nv = NUM_VERTICES[self.body_model]
        for seq, frame, subj, cams in listing:
            calib = calibs[seq.split("_")[0]]
            body, gender = self._body(seq, frame, subj)
            c = self._contact(seq, frame, subj)
            has_contact.append(c is not None)
            contact.append(np.packbits(np.asarray(c if c is not None else np.zeros(nv)) >= 0.5))
            j0 = rest_pelvis("smplx", gender, body["betas"], self.model_path)
            for cam in cams:
                ref_to_cam = calib[cam]["world_to_cam"] @ np.linalg.inv(calib[0]["world_to_cam"])
                bc = body_to_camera(body, ref_to_cam, j0)
                cam_bodies.setdefault(gender, []).append((len(rows), bc))
                out = bc if self.body_model == "smplx" else convert_body(bc, "smplx", self.body_model, gender,
                                                                         self.model_path)
                rows.append((seqs.index(seq), frame, subjs.index(subj), cam, len(contact) - 1))
                bodies.append(out)
                genders.append(gender)
        n = len(rows)
        K, dist, T, boxes = np.zeros((n, 3, 3)), np.zeros((n, 2)), np.zeros((n, 4, 4)), np.full((n, 4), np.nan)
        for i, (s, _, _, cam, _) in enumerate(rows):
            cal = calibs[seqs[s].split("_")[0]][cam]
            K[i], dist[i], T[i] = dataset_K(cal["K"]), cal["dist"], cal["world_to_cam"]
        for gender, items in cam_bodies.items():
            verts = pose_bodies("smplx", gender, [b for _, b in items], self.model_path)
            for (i, _), v in zip(items, verts):
                boxes[i] = raw_box(project_np(v, K[i]))
        packed, spans = pack_blocks(bodies, tuple(BODY_SHAPES[self.body_model]))
        arrays = {"sample": np.asarray(rows, np.int64).reshape(-1, 5), "body": packed,
                  "gender": np.asarray([GENDERS.index(g) for g in genders], np.int8), "K_raw": K, "dist": dist,
                  "world_to_cam": T.astype(np.float32), "box_raw": boxes}
        # contact rows are per (sequence, frame, subject), shared by its cameras (column 4 of "sample")
        arrays["contact"] = np.stack(contact) if contact else np.zeros((0, -(-nv // 8)), np.uint8)
        arrays["has_contact"] = np.asarray(has_contact, bool)
        return arrays, {"sequences": seqs, "subjects": subjs, "body_blocks": spans, "genders": list(GENDERS),
                        "num_vertices": nv}

    # -- loading -----------------------------------------------------------------------------------
    def _undistort(self, image: torch.Tensor, K: np.ndarray, dist: np.ndarray, key) -> torch.Tensor:
        """``cv2.undistort`` of the (3, H, W) image to the pinhole ``K``, through maps built once per camera
        and size (``cv2.initUndistortRectifyMap`` + ``cv2.remap``, what ``cv2.undistort`` does inside)."""
        h, w = image.shape[1:]
        maps = self._cache.get(("undistort", key, h, w))
        if maps is None:
            K_cv = K.copy()
            K_cv[:2, 2] -= 0.5  # OpenCV convention
            d = np.array([dist[0], dist[1], 0.0, 0.0])
            maps = cv2.initUndistortRectifyMap(K_cv, d, None, K_cv, (w, h), cv2.CV_16SC2)
            self._cache[("undistort", key, h, w)] = maps
        img = cv2.remap(np.ascontiguousarray(image.permute(1, 2, 0).numpy()), maps[0], maps[1], cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_CONSTANT)
        return torch.from_numpy(img).permute(2, 0, 1)

    def __getitem__(self, index: int) -> dict:
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} samples")
        s, frame, subj, cam, c_row = (int(x) for x in self._index[index])
        r = int(self._rows[index])
        seq = self._seq_names[s]
        path = self.image_path(index)
        image = read_rgb(path)
        h, w = image.shape[1:]
        native = NATIVE_SIZE if w >= h else NATIVE_SIZE[::-1]
        scale = w / native[0]
        if abs(h - scale * native[1]) > 1.0:
            raise DataError(f"{path}: image size {w}x{h} is not a scaled copy of the raw {native[0]}x{native[1]}")
        ann = self._ann
        K = ann.row("K_raw", r)
        K[:2] *= scale
        dist = ann.row("dist", r)
        if self.undistort and np.any(dist != 0):
            image = self._undistort(image, K, dist, (seq.split("_")[0], cam))
        body = unpack_blocks(ann.row("body", r), self._blocks)
        body["gender"] = GENDERS[int(ann.row("gender", r))]
        contact = None
        if bool(ann.row("has_contact", c_row)):
            nv = int(ann.meta["num_vertices"])
            contact = np.unpackbits(ann.row("contact", c_row), count=nv).astype(np.float32)
        sample = make_sample(image=image, K=K, world_to_cam=ann.row("world_to_cam", r), body=body,
                             bbox=clip_box(ann.row("box_raw", r) * scale, (h, w)), dataset="rich", sequence=seq,
                             frame=frame, view=f"cam_{cam:02d}/{self._subj_names[subj]}",
                             body_model=self.body_model, contact=contact)
        return self.transform(sample) if self.transform is not None else sample

    def __repr__(self) -> str:
        seqs = len({int(x) for x in self._index[:, 0]})
        return dataset_repr(self, sequences=seqs, body_model=self.body_model, undistort=self.undistort)


GENDERS = ("neutral", "male", "female")

