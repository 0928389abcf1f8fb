"""The one sample schema every loader emits, and its validator.

A sample is a plain ``dict`` that the default ``torch.utils.data.default_collate`` batches. Every key
below is always present so datasets that lack a label still batch with ones that have it: a missing
label is zeros of the right shape and its ``has_*`` flag is ``False`` (an absent ``depth`` /
``segmentation`` map is a read-only expanded view of one zero: a 1080 x 1920 sample without them
allocates nothing). Arrays must come in their exact shape (a (3, 18) keypoint array or a (9,) ``K`` is
refused, never reshaped).

Optional keys (:data:`OPTIONAL`: ``normal`` (3, H, W) float32 camera-frame unit normals from
TrumansFrames when asked for, ``extra`` (dict) from DAMON with ``extras=True``) are too large or too
dataset-specific to carry everywhere. Batch datasets that mix them with :func:`collate`: a key missing
from some samples is filled with zeros of the shape found in the others (empty strings for strings),
and the batch gets ``has_<key>`` (B,) bool saying which samples really had it.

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
bbox               (4,) float32 person box, xyxy pixels; zeros when there is none (``has_bbox``)
meta               dict: dataset (str), sequence (str), frame (int), view (str), instances (str,
                   JSON object id -> {"name", "class"}; "{}" when there is no segmentation)
has_depth, has_segmentation, has_contact, has_keypoints2d, has_body, has_bbox
                   () bool flags; ``has_bbox`` is False for ``bbox=None`` and for a box of zero
                   area (e.g. the person is not visible in the view)
=================  =========================================================================
"""

from __future__ import annotations

import json
from collections.abc import Mapping

import torch

from trumans_vision._checks import UsageError

__all__ = ["BODY_SHAPES", "NUM_VERTICES", "FLAGS", "OPTIONAL", "make_sample", "validate_sample", "zero_body",
           "collate"]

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

FLAGS = ("has_depth", "has_segmentation", "has_contact", "has_keypoints2d", "has_body", "has_bbox")
OPTIONAL = ("normal", "extra")
GENDERS = ("neutral", "male", "female")
_META = {"dataset": str, "sequence": str, "frame": int, "view": str, "instances": str}


def zero_body(body_model: str = "smplx", gender: str = "neutral") -> dict:
    """A body dict of zeros (rest pose at the origin) for ``body_model``."""
    if body_model not in BODY_SHAPES:
        raise UsageError(f"body_model: expected one of {', '.join(BODY_SHAPES)}; got {body_model!r}")
    body = {k: torch.zeros(s, dtype=torch.float32) for k, s in BODY_SHAPES[body_model].items()}
    body["body_model"] = body_model
    body["gender"] = gender
    return body


def _f32(x, shape=None, name: str = "value") -> torch.Tensor:
    """float32 tensor of ``x``, which must have exactly ``shape`` (no reshaping)."""
    t = torch.as_tensor(x, dtype=torch.float32)
    if shape is not None and tuple(t.shape) != tuple(shape):
        raise UsageError(f"sample[{name!r}]: expected shape {tuple(shape)}, got {tuple(t.shape)}")
    return t


def make_sample(
    *,
    image,
    K,
    world_to_cam,
    body: Mapping | None,
    bbox=None,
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
    missing block is zero), plus optional ``gender``. ``body=None`` means no body label;
    ``bbox=None`` (or a zero-area box) means no person box (zeros, ``has_bbox`` False).
    """
    image = torch.as_tensor(image)
    h, w = int(image.shape[-2]), int(image.shape[-1])
    nv = NUM_VERTICES[body_model]
    gender = (body or {}).get("gender", "neutral") or "neutral"
    full_body = {}
    for k, shape in BODY_SHAPES[body_model].items():  # a missing block is zeros (zero_body's)
        v = None if body is None else body.get(k)
        full_body[k] = torch.zeros(shape, dtype=torch.float32) if v is None else _f32(v, shape, f"body.{k}")
    full_body["body_model"], full_body["gender"] = body_model, gender
    box = torch.zeros(4) if bbox is None else _f32(bbox, (4,), "bbox")
    b = box.tolist()
    has_box = b[2] > b[0] and b[3] > b[1]
    sample = {
        "image": image,
        # absent maps: zeros as an expanded view of one element (no H x W allocation per sample; read-only)
        "depth": torch.zeros(()).expand(1, h, w) if depth is None else _f32(depth, (1, h, w), "depth"),
        "segmentation": torch.zeros((), dtype=torch.int32).expand(h, w)
        if segmentation is None
        else torch.as_tensor(segmentation).to(torch.int32),
        "K": _f32(K, (3, 3), "K"),
        "world_to_cam": _f32(world_to_cam, (4, 4), "world_to_cam"),
        "body": full_body,
        "contact": torch.zeros(nv) if contact is None else _f32(contact, (nv,), "contact"),
        "contact_valid": torch.tensor(contact is not None),
        "keypoints2d": torch.zeros(18, 3) if keypoints2d is None else _f32(keypoints2d, (18, 3), "keypoints2d"),
        "bbox": box if has_box else torch.zeros(4),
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
        "has_bbox": torch.tensor(has_box),
    }
    validate_sample(sample)
    return sample


def _expect(cond: bool, key: str, want: str, got) -> None:
    if not cond:
        raise UsageError(f"sample[{key!r}]: expected {want}, got {got}")


def _tensor(sample: Mapping, key: str, shape: tuple, dtype: torch.dtype, where: str = "") -> torch.Tensor:
    name = where or key
    x = sample[key]
    if not isinstance(x, torch.Tensor):
        _expect(False, name, "a tensor", type(x).__name__)
    if x.dtype != dtype:
        _expect(False, name, f"dtype {str(dtype)[6:]}", str(x.dtype)[6:])
    got = x.shape
    if len(got) != len(shape) or not all(s is None or s == g for s, g in zip(shape, got)):  # message only then
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        _expect(False, name, f"shape {want}", tuple(got))
    return x


def validate_sample(sample: Mapping) -> None:
    """Raise ``UsageError`` with one line (key, expected, got) if ``sample`` breaks the schema."""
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
    if bool(sample["has_body"]):  # one finiteness test for all blocks; the block is named only on failure
        blocks = [body[k].reshape(-1) for k in BODY_SHAPES[model]]
        if not bool(torch.isfinite(torch.cat(blocks)).all()):
            bad = next(k for k in BODY_SHAPES[model] if not bool(torch.isfinite(body[k]).all()))
            _expect(False, f"body.{bad}", "finite values", "NaN or inf")
    _tensor(sample, "contact", (NUM_VERTICES[model],), torch.float32)
    meta = sample["meta"]
    _expect(isinstance(meta, Mapping), "meta", "a dict", type(meta).__name__)
    for k, typ in _META.items():
        _expect(isinstance(meta.get(k), typ), f"meta.{k}", typ.__name__, type(meta.get(k)).__name__)


def _fill_like(x):
    """Zeros (False, 0, "") with the structure of ``x``: the stand-in for a missing optional key."""
    if isinstance(x, torch.Tensor):
        return torch.zeros_like(x)
    if isinstance(x, Mapping):
        return {k: _fill_like(v) for k, v in x.items()}
    if isinstance(x, str):
        return ""
    if isinstance(x, (bool, int, float)):
        return type(x)(0)
    raise TypeError(f"collate: cannot fill a missing value like a {type(x).__name__}")


def collate(samples: list) -> dict:
    """``default_collate`` for samples from datasets with different optional keys (see the module docstring).

    Keys every sample has collate as usual. A key only some samples have is filled in the others with
    zeros of its shape in the first sample that has it (strings empty, nested dicts likewise), and
    ``has_<key>`` (B,) bool marks the samples that had it (unless the samples carry that flag
    themselves). Use it as ``DataLoader(..., collate_fn=collate)``.
    """
    from torch.utils.data import default_collate

    if not samples:
        raise UsageError("collate: expected at least one sample, got none")
    keys = list(dict.fromkeys(k for s in samples for k in s))
    partial = [k for k in keys if any(k not in s for s in samples)]
    if not partial:
        return default_collate(samples)
    filled = []
    for s in samples:
        s = dict(s)
        for k in partial:
            if k not in s:
                s[k] = _fill_like(next(x[k] for x in samples if k in x))
        filled.append(s)
    batch = default_collate(filled)
    for k in partial:
        if f"has_{k}" not in keys:
            batch[f"has_{k}"] = torch.tensor([k in s for s in samples])
    return batch
