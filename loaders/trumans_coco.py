"""COCO instance + keypoint annotations of a rendered dataset (``trumans-vision export-coco``).

One COCO image per rendered frame and view (``file_name`` = ``<seg>/<view>/rgb/<frame:06d>.jpg``,
relative to ``info.image_root``: the dataset root, or for a render without rgb the folder
``<json stem>_images/`` beside the JSON, into which the follow view's frames of the source release's video
are written; ``segment``, ``view``, ``frame`` added). One annotation per instance
visible in the frame's instance PNG: ``segmentation`` = COCO RLE of ``seg == id`` (pycocotools,
compressed counts as str), ``bbox`` (x, y, w, h) and ``area`` from the RLE, ``iscrowd`` 0,
``category_id``: 1 ``person`` (class ``human``), 2 ``scene``, then the object classes of the
instance tables, sorted by name (3, 4, ...). The person's annotation carries the 17 COCO keypoints
(COCO order, x y v) projected with the view's K from the posed SMPL-X body in the camera frame:
body joints for shoulders .. ankles, the smplx package's landmark vertices for nose, eyes and ears
(the extra joints ``smplx`` appends: vertices 9120, 9448, 9929, 6, 616). Visibility: 0 (and x = y = 0)
behind the camera or outside the image; 1 where the depth map shows a surface that is not the person
more than ``tol`` (0.1 m) nearer than the keypoint; 2 otherwise. Pixel centres at integer + 0.5,
which is COCO's continuous convention too.

Example::

    export_coco("rendered", "rendered/coco.json", views=("follow",))
    from pycocotools.coco import COCO
    coco = COCO("rendered/coco.json")
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from trumans_vision._checks import UsageError
from trumans_vision.keypoints import coco18_points

__all__ = ["export_coco", "CocoKeypoints", "COCO_KEYPOINTS", "COCO_SKELETON", "COCO17_FROM_OPENPOSE18",
           "project_keypoints", "coco17_to_openpose18"]

COCO_KEYPOINTS = ("nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
                  "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee",
                  "right_knee", "left_ankle", "right_ankle")
COCO_SKELETON = [[16, 14], [14, 12], [17, 15], [15, 13], [12, 13], [6, 12], [7, 13], [6, 7], [6, 8], [7, 9],
                 [8, 10], [9, 11], [2, 3], [1, 2], [1, 3], [2, 4], [3, 5], [4, 6], [5, 7]]
# COCO-17 from OpenPose COCO-18 (the points of trumans_vision.keypoints): index into COCO-18 per COCO keypoint
COCO17_FROM_OPENPOSE18 = (0, 15, 14, 17, 16, 5, 2, 6, 3, 7, 4, 11, 8, 12, 9, 13, 10)
# OpenPose COCO-18 (the sample schema's keypoints2d) from COCO-17: index into COCO-17, -1 = neck
_OPENPOSE18_FROM_COCO17 = (0, -1, 6, 8, 10, 5, 7, 9, 12, 14, 16, 11, 13, 15, 2, 1, 4, 3)


def coco17_to_openpose18(kps: np.ndarray) -> np.ndarray:
    """(17, 3) COCO keypoints (x, y, v) -> (18, 3) OpenPose COCO-18 (x, y, confidence) of the sample schema.

    Confidence 1 where v > 0; the neck is the shoulders' midpoint (confidence 1 when both are labelled).
    """
    k = np.asarray(kps, np.float64).reshape(17, 3)
    out = np.zeros((18, 3), np.float32)
    for i, j in enumerate(_OPENPOSE18_FROM_COCO17):
        if j >= 0:
            out[i] = (k[j, 0], k[j, 1], float(k[j, 2] > 0))
    if k[5, 2] > 0 and k[6, 2] > 0:
        out[1] = ((k[5, 0] + k[6, 0]) / 2, (k[5, 1] + k[6, 1]) / 2, 1.0)
    return out


def project_keypoints(points_cam: np.ndarray, K: np.ndarray, hw: tuple[int, int], depth: np.ndarray | None,
                      person: np.ndarray | None, tol: float = 0.1) -> np.ndarray:
    """COCO (17, 3) keypoints from (17, 3) camera-frame points (m, OpenCV) and K; visibility as in the module
    docstring (``depth`` (H, W) m, 0 = none; ``person`` (H, W) bool mask of the person's pixels)."""
    p = np.asarray(points_cam, np.float64)
    h, w = int(hw[0]), int(hw[1])
    out = np.zeros((len(p), 3), np.float64)
    z = p[:, 2]
    front = z > 1e-6
    uv = np.zeros((len(p), 2))
    uv[front] = (p[front] @ np.asarray(K, np.float64).T)[:, :2] / z[front, None]
    inside = front & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    for i in np.flatnonzero(inside):
        c, r = int(uv[i, 0]), int(uv[i, 1])
        hidden = False
        if depth is not None:
            d = float(depth[r, c])
            hidden = 0 < d < z[i] - tol and not (person is not None and person[r, c])
        out[i] = (uv[i, 0], uv[i, 1], 1 if hidden else 2)
    return out


def _categories(instance_tables) -> list[dict]:
    classes = sorted({v["class"] for tab in instance_tables for v in tab.values()} - {"human", "scene"})
    cats = [{"id": 1, "name": "person", "supercategory": "person", "keypoints": list(COCO_KEYPOINTS),
             "skeleton": COCO_SKELETON},
            {"id": 2, "name": "scene", "supercategory": "scene"}]
    cats += [{"id": 3 + i, "name": c, "supercategory": "object"} for i, c in enumerate(classes)]
    return cats


def export_coco(root: str | Path, out: str | Path, *, views: Sequence[str] | None = None,
                progress: bool = True) -> dict:
    """Write COCO JSON for every frame of ``views`` (default all) of the rendered dataset ``root``.

    Needs the ``seg`` modality (instance masks). Returns {"images", "annotations", "categories"} counts.
    """
    import pycocotools.mask as mask_utils
    from tqdm import tqdm

    from trumans_vision.body import BodyModel
    from trumans_vision.io import atomic_write_text

    from .trumans_frames import TrumansFrames

    root = Path(root)
    probe = TrumansFrames(root, views=(), modalities=())
    man = probe.manifest
    if "seg" not in man["modalities"]:
        raise UsageError(f"{root / 'manifest.json'}: no seg modality rendered; COCO export needs instance masks")
    views = tuple(views) if views else tuple(man["views"])
    mods = ("seg",) + (("depth",) if "depth" in man["modalities"] else ())
    ds = TrumansFrames(root, views=views, modalities=mods, keypoints=False)  # posed below, COCO-17
    # a render without rgb: the images are the source video's frames, written beside the JSON
    image_dir = None if ds._video_root is None else Path(out).with_name(Path(out).stem + "_images")
    src = ds._source
    tables = [src.instances(s, v) for s in ds.segments for v in views]
    cats = _categories(tables)
    cat_of = {c["name"]: c["id"] for c in cats}
    bm = BodyModel("smplx", gender=man.get("gender", "male"))
    images, anns = [], []
    for i in tqdm(range(len(ds)), desc="export-coco", unit="image", disable=not progress):
        s = ds[i]
        m = s["meta"]
        seg = s["segmentation"].numpy()
        h, w = seg.shape
        img_id = i + 1
        name = f"{m['sequence']}/{m['view']}/rgb/{int(m['frame']):06d}.jpg"
        if image_dir is not None:
            from trumans_vision.rendered_format import write_jpeg

            write_jpeg(image_dir / name, s["image"].permute(1, 2, 0).numpy())
        images.append({"id": img_id, "file_name": name,
                       "width": int(w), "height": int(h), "segment": m["sequence"], "view": m["view"],
                       "frame": int(m["frame"])})
        inst = json.loads(m["instances"])
        ids = [int(x) for x in np.unique(seg) if x != 0]
        for k in ids:
            info = inst.get(str(k), {"class": "unknown", "name": str(k)})
            cls = info["class"]
            cat = 1 if cls == "human" else (2 if cls == "scene" else cat_of.get(cls))
            if cat is None:
                continue
            mask = seg == k
            rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
            ann = {"id": len(anns) + 1, "image_id": img_id, "category_id": cat, "iscrowd": 0,
                   "segmentation": {"size": [int(h), int(w)], "counts": rle["counts"].decode("ascii")},
                   "bbox": [float(x) for x in mask_utils.toBbox(rle)], "area": float(mask_utils.area(rle)),
                   "instance_id": k, "instance_name": info["name"]}
            if cat == 1:
                kp = _person_keypoints(bm, s, mask)
                ann["keypoints"] = [float(x) if j % 3 != 2 else int(x) for j, x in enumerate(kp.ravel())]
                ann["num_keypoints"] = int((kp[:, 2] > 0).sum())
            anns.append(ann)
    image_root = str(root.resolve() if image_dir is None else image_dir.resolve())
    coco = {"info": {"description": f"trumans-vision export of {root}", "version": "1.0", "image_root": image_root},
            "licenses": [], "images": images, "annotations": anns, "categories": cats}
    atomic_write_text(out, json.dumps(coco))
    return {"images": len(images), "annotations": len(anns), "categories": len(cats)}


def _person_keypoints(bm, sample: dict, person: np.ndarray) -> np.ndarray:
    body = {k: v[None] for k, v in sample["body"].items() if isinstance(v, torch.Tensor)}
    with torch.no_grad():
        o = bm(body)
    pts = coco18_points(o.vertices.numpy(), o.joints.numpy(), "smplx")[0][list(COCO17_FROM_OPENPOSE18)]
    depth = sample["depth"][0].numpy() if bool(sample["has_depth"]) else None
    return project_keypoints(pts, sample["K"].numpy(), person.shape, depth, person)


class CocoKeypoints:
    """Sample transform: ``keypoints2d`` (OpenPose COCO-18, the schema's order) from a COCO export.

    Looks the sample up by (segment, view, frame) in ``coco_json`` (written by :func:`export_coco`) and sets
    ``keypoints2d`` / ``has_keypoints2d``, so the label checker scores the exported keypoints against the body.
    Frames without a person annotation keep their keypoints.
    """

    def __init__(self, coco_json: str | Path):
        from trumans_vision._checks import DataError

        p = Path(coco_json)
        if not p.is_file():
            raise FileNotFoundError(f"{p}: COCO file not found")
        try:
            coco = json.loads(p.read_text())
            img = {im["id"]: (im["segment"], im["view"], int(im["frame"])) for im in coco["images"]}
            self.table = {img[a["image_id"]]: np.asarray(a["keypoints"], np.float64).reshape(17, 3)
                          for a in coco["annotations"] if a.get("keypoints")}
        except (json.JSONDecodeError, KeyError, ValueError) as e:
            raise DataError(f"{p}: not a trumans-vision COCO export ({e})") from None

    def __call__(self, sample: dict) -> dict:
        m = sample["meta"]
        kp = self.table.get((m["sequence"], m["view"], int(m["frame"])))
        if kp is None:
            return sample
        out = dict(sample)
        out["keypoints2d"] = torch.from_numpy(coco17_to_openpose18(kp))
        out["has_keypoints2d"] = torch.tensor(True)
        return out
