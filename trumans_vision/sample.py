"""The one sample schema every loader emits, and its validator.

A sample is a plain ``dict`` that the default ``torch.utils.data.default_collate`` batches. Every key
is always present so datasets that lack a label still batch with ones that have it: a missing label
is zeros of the right shape and its ``has_*`` flag is ``False``.

=================  =========================================================================
key                value
=================  =========================================================================
image              (3, H, W) uint8, RGB
depth              (1, H, W) float32, metres along camera z, 0 = no surface
segmentation       (H, W) int32 instance ids, 0 = background
K                  (3, 3) float32 pixel intrinsics, pixel centres at integer + 0.5
world_to_cam       (4, 4) float32, OpenCV camera axes (x right, y down, z forward)
body               dict: smplx argument names (axis-angle, camera frame of the sample), float32
                   tensors of the shapes in :data:`BODY_SHAPES`, plus ``body_model`` (str) and
                   ``gender`` (str: "neutral", "male", "female")
contact            (V,) float32 0/1 per vertex of ``body["body_model"]`` (V = 10475 or 6890)
contact_valid      () bool: ``contact`` is a real label
keypoints2d        (18, 3) float32 OpenPose COCO-18 (x, y, confidence) in pixels
bbox               (4,) float32 person box, xyxy pixels
meta               dict: dataset (str), sequence (str), frame (int), view (str), instances (str,
                   JSON object id -> {"name", "class"}; "{}" when there is no segmentation)
has_depth, has_segmentation, has_contact, has_keypoints2d, has_body
                   () bool flags
=================  =========================================================================
"""

from __future__ import annotations

import json
from collections.abc import Mapping

import torch

__all__ = ["BODY_SHAPES", "NUM_VERTICES", "FLAGS", "make_sample", "validate_sample", "zero_body"]

NUM_VERTICES = {"smplx": 10475, "smpl": 6890}

BODY_SHAPES: dict[str, dict[str, tuple[int, ...]]] = {
    "smplx": {
        "global_orient": (3,),
        "body_pose": (63,),
        "left_hand_pose": (45,),
        "right_hand_pose": (45,),
        "jaw_pose": (3,),
        "expression": (10,),
        "betas": (10,),
        "transl": (3,),
    },
    "smpl": {"global_orient": (3,), "body_pose": (69,), "betas": (10,), "transl": (3,)},
}

FLAGS = ("has_depth", "has_segmentation", "has_contact", "has_keypoints2d", "has_body")
GENDERS = ("neutral", "male", "female")
_META = {"dataset": str, "sequence": str, "frame": int, "view": str, "instances": str}


def zero_body(body_model: str = "smplx", gender: str = "neutral") -> dict:
    """A body dict of zeros (rest pose at the origin) for ``body_model``."""
    if body_model not in BODY_SHAPES:
        raise ValueError(f"body_model: expected one of {', '.join(BODY_SHAPES)}; got {body_model!r}")
    body = {k: torch.zeros(s, dtype=torch.float32) for k, s in BODY_SHAPES[body_model].items()}
    body["body_model"] = body_model
    body["gender"] = gender
    return body


def _f32(x, shape=None, name: str = "value") -> torch.Tensor:
    t = torch.as_tensor(x, dtype=torch.float32)
    if shape is None:
        return t
    if t.numel() != int(torch.tensor(shape).prod()):
        raise ValueError(f"sample[{name!r}]: expected shape {tuple(shape)}, got {tuple(t.shape)}")
    return t.reshape(shape)


def make_sample(
    *,
    image,
    K,
    world_to_cam,
    body: Mapping | None,
    bbox,
    dataset: str,
    sequence: str,
    frame: int,
    view: str = "",
    body_model: str = "smplx",
    depth=None,
    segmentation=None,
    instances: Mapping | None = None,
    contact=None,
    keypoints2d=None,
) -> dict:
    """Build a complete sample, filling absent labels with zeros and setting the ``has_*`` flags.

    ``image`` is (3, H, W) uint8 (tensor or array); ``body`` maps smplx argument names to arrays (a
    missing block is zero), plus optional ``gender``. ``body=None`` means no body label.
    """
    image = torch.as_tensor(image)
    h, w = int(image.shape[-2]), int(image.shape[-1])
    nv = NUM_VERTICES[body_model]
    gender = (body or {}).get("gender", "neutral") or "neutral"
    full_body = zero_body(body_model, gender)
    if body is not None:
        for k, shape in BODY_SHAPES[body_model].items():
            if k in body and body[k] is not None:
                full_body[k] = _f32(body[k], shape, f"body.{k}")
    sample = {
        "image": image,
        "depth": torch.zeros(1, h, w) if depth is None else _f32(depth, (1, h, w), "depth"),
        "segmentation": torch.zeros(h, w, dtype=torch.int32)
        if segmentation is None
        else torch.as_tensor(segmentation).to(torch.int32),
        "K": _f32(K, (3, 3), "K"),
        "world_to_cam": _f32(world_to_cam, (4, 4), "world_to_cam"),
        "body": full_body,
        "contact": torch.zeros(nv) if contact is None else _f32(contact, (nv,), "contact"),
        "contact_valid": torch.tensor(contact is not None),
        "keypoints2d": torch.zeros(18, 3) if keypoints2d is None else _f32(keypoints2d, (18, 3), "keypoints2d"),
        "bbox": _f32(bbox, (4,), "bbox"),
        "meta": {
            "dataset": dataset,
            "sequence": sequence,
            "frame": int(frame),
            "view": view,
            "instances": json.dumps({str(k): v for k, v in (instances or {}).items()}, sort_keys=True),
        },
        "has_depth": torch.tensor(depth is not None),
        "has_segmentation": torch.tensor(segmentation is not None),
        "has_contact": torch.tensor(contact is not None),
        "has_keypoints2d": torch.tensor(keypoints2d is not None),
        "has_body": torch.tensor(body is not None),
    }
    validate_sample(sample)
    return sample


def _expect(cond: bool, key: str, want: str, got) -> None:
    if not cond:
        raise ValueError(f"sample[{key!r}]: expected {want}, got {got}")


def _tensor(sample: Mapping, key: str, shape: tuple, dtype: torch.dtype, where: str = "") -> torch.Tensor:
    name = where or key
    x = sample[key] if not where else sample[key]
    _expect(isinstance(x, torch.Tensor), name, "a tensor", type(x).__name__)
    _expect(x.dtype == dtype, name, f"dtype {str(dtype)[6:]}", str(x.dtype)[6:])
    ok = len(x.shape) == len(shape) and all(s is None or s == g for s, g in zip(shape, x.shape))
    want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
    _expect(ok, name, f"shape {want}", tuple(x.shape))
    return x


def validate_sample(sample: Mapping) -> None:
    """Raise ``ValueError`` with one line (key, expected, got) if ``sample`` breaks the schema."""
    _expect(isinstance(sample, Mapping), "<sample>", "a dict", type(sample).__name__)
    required = ("image", "depth", "segmentation", "K", "world_to_cam", "body", "contact", "contact_valid",
                "keypoints2d", "bbox", "meta") + FLAGS
    for key in required:
        _expect(key in sample, key, "the key to be present", "nothing")
    img = _tensor(sample, "image", (3, None, None), torch.uint8)
    h, w = img.shape[1:]
    _tensor(sample, "depth", (1, h, w), torch.float32)
    _tensor(sample, "segmentation", (h, w), torch.int32)
    _tensor(sample, "K", (3, 3), torch.float32)
    _tensor(sample, "world_to_cam", (4, 4), torch.float32)
    _tensor(sample, "keypoints2d", (18, 3), torch.float32)
    _tensor(sample, "bbox", (4,), torch.float32)
    for key in FLAGS + ("contact_valid",):
        _tensor(sample, key, (), torch.bool)
    body = sample["body"]
    _expect(isinstance(body, Mapping), "body", "a dict", type(body).__name__)
    model = body.get("body_model")
    _expect(model in BODY_SHAPES, "body.body_model", "one of " + ", ".join(BODY_SHAPES), repr(model))
    _expect(body.get("gender") in GENDERS, "body.gender", "one of " + ", ".join(GENDERS), repr(body.get("gender")))
    for k, shape in BODY_SHAPES[model].items():
        _expect(k in body, f"body.{k}", "the key to be present", "nothing")
        _tensor(body, k, shape, torch.float32, where=f"body.{k}")
        _expect(bool(torch.isfinite(body[k]).all()) or not bool(sample["has_body"]), f"body.{k}",
                "finite values", "NaN or inf")
    _tensor(sample, "contact", (NUM_VERTICES[model],), torch.float32)
    meta = sample["meta"]
    _expect(isinstance(meta, Mapping), "meta", "a dict", type(meta).__name__)
    for k, typ in _META.items():
        _expect(isinstance(meta.get(k), typ), f"meta.{k}", typ.__name__, type(meta.get(k)).__name__)
