"""Sample transforms that keep every label consistent with the image (built on kornia).

Each operation takes one sample dict (as a loader returns it) or a collated batch (tensors with a
leading batch dimension, on any device) and returns a new dict; the classes only hold arguments and
randomness and call the functions::

    t = Compose([CropAroundBox((256, 256), scale=1.2, scale_jitter=0.2), ColorJitter(0.3, 0.3, 0.3),
                 RandomHorizontalFlip(0.5)])
    ds = PW3D(root, "train", transform=t)            # per sample, in DataLoader workers
    batch = t(batch_on_gpu)                          # or batched, on the GPU

Conventions: pixel centres at integer + 0.5 (``u = fx x / z + cx``); a horizontal flip maps
``u -> W - u``, which is the camera-frame mirror ``x -> -x``: ``K`` gets ``cx -> W - cx`` (skew negated),
``world_to_cam -> diag(-1, 1, 1, 1) @ world_to_cam`` (a reflection, det -1, so world points still
project onto the flipped image), the body's joints swap left/right (``joint_flip_map``) and each joint's
axis-angle is mirrored ``(x, y, z) -> (x, -y, -z)``, ``transl -> M (J0 + transl) - J0`` (J0 = rest pelvis,
so the posed pelvis is mirrored exactly), contact is permuted with the vertex ``flip_map``,
COCO-18 keypoints swap left/right, depth and segmentation are flipped.

Samples without a person box (``has_bbox`` False, e.g. the person is not visible in that view) keep
an all-zero ``bbox`` through every transform, and :class:`CropAroundBox` does not crop them: it
resizes the whole image (centred, padded to the output's aspect ratio) instead.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence

import numpy as np
import torch

from trumans_vision._checks import UsageError, check_choice

__all__ = [
    "COCO18_FLIP", "hflip", "flip_body", "crop_resize", "crop_resize_cv2", "crop_resize_batch", "crop_box",
    "color_jitter",
    "RandomHorizontalFlip", "CropAroundBox", "Resize", "ColorJitter", "Compose",
]

# OpenPose COCO-18: 0 nose, 1 neck, 2-4 right arm, 5-7 left arm, 8-10 right leg, 11-13 left leg,
# 14/15 right/left eye, 16/17 right/left ear.
COCO18_FLIP = (0, 1, 5, 6, 7, 2, 3, 4, 11, 12, 13, 8, 9, 10, 15, 14, 17, 16)
_MIRROR = (1.0, -1.0, -1.0)
_SPATIAL = ("image", "depth", "segmentation")


# ---------------------------------------------------------------------------------------------------
# batching helpers: every function works on a batch; a single sample is wrapped into a batch of one
# ---------------------------------------------------------------------------------------------------
def _add_batch(x):
    if isinstance(x, torch.Tensor):
        return x.unsqueeze(0)
    if isinstance(x, dict):
        return {k: _add_batch(v) for k, v in x.items()}
    return [x]


def _remove_batch(x):
    if isinstance(x, torch.Tensor):
        return x[0]
    if isinstance(x, dict):
        return {k: _remove_batch(v) for k, v in x.items()}
    return x[0]


def _batched(fn):
    @functools.wraps(fn)
    def wrapper(sample, *args, **kwargs):
        single = sample["image"].ndim == 3
        b = _add_batch(sample) if single else sample
        out = fn(b, *args, **kwargs)
        return _remove_batch(out) if single else out

    return wrapper


def _extra_masks(sample: dict) -> list[str]:
    """Keys of a batch's ``sample["extra"]`` holding per-pixel maps: (B, H, W) tensors named ``*_mask``."""
    extra = sample.get("extra")
    if not isinstance(extra, dict):
        return []
    return [k for k, v in extra.items() if k.endswith("_mask") and isinstance(v, torch.Tensor) and v.ndim == 3]


def _has_bbox(sample: dict) -> torch.Tensor:
    """(B,) bool: which samples have a person box (``has_bbox``; older dicts: a box of positive area)."""
    if "has_bbox" in sample:
        return torch.as_tensor(sample["has_bbox"], dtype=torch.bool, device=sample["bbox"].device).reshape(-1)
    bb = sample["bbox"].reshape(-1, 4)
    return (bb[:, 2] > bb[:, 0]) & (bb[:, 3] > bb[:, 1])


def _one(values, what: str) -> str:
    vals = set(values) if isinstance(values, (list, tuple)) else {values}
    if len(vals) != 1:
        raise UsageError(f"{what}: a batch must hold one body topology, got {sorted(vals)}")
    return vals.pop()


# ---------------------------------------------------------------------------------------------------
# flip
# ---------------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=8)
def _maps(kind: str, device: str):
    from trumans_vision.body import flip_map, joint_flip_map

    return (torch.as_tensor(flip_map(kind), dtype=torch.int64, device=device),
            torch.as_tensor(joint_flip_map(kind), dtype=torch.int64, device=device))


def flip_body(body: dict, *, model_path=None) -> dict:
    """Mirror a batched body dict (camera frame) across the camera's x = 0 plane.

    body: smplx-named tensors (B, n) plus ``body_model`` / ``gender`` (lists of str). Joints swap
    left/right through ``joint_flip_map``, every joint's axis-angle becomes ``(x, -y, -z)``,
    ``transl -> M (J0 + transl) - J0`` with ``M = diag(-1, 1, 1)`` and J0 the rest pelvis for the betas.
    Flipping twice returns the input (to float rounding).
    """
    kind = _one(body["body_model"], "body.body_model")
    go = body["global_orient"]
    b, dev = go.shape[0], go.device
    _, jmap = _maps(kind, str(dev))
    mirror = torch.tensor(_MIRROR, dtype=go.dtype, device=dev)
    if kind == "smpl":
        full = torch.cat([go, body["body_pose"]], -1).reshape(b, 24, 3)
    else:
        zeros = go.new_zeros(b, 6)
        full = torch.cat([go, body["body_pose"], body["jaw_pose"], zeros, body["left_hand_pose"],
                          body["right_hand_pose"]], -1).reshape(b, 55, 3)
    full = full[:, jmap] * mirror
    out = dict(body)
    out["global_orient"] = full[:, 0]
    if kind == "smpl":
        out["body_pose"] = full[:, 1:24].reshape(b, 69)
    else:
        out["body_pose"] = full[:, 1:22].reshape(b, 63)
        out["jaw_pose"] = full[:, 22]
        out["left_hand_pose"] = full[:, 25:40].reshape(b, 45)
        out["right_hand_pose"] = full[:, 40:55].reshape(b, 45)
    genders = body["gender"] if isinstance(body["gender"], (list, tuple)) else [body["gender"]] * b
    from trumans_vision.body import rest_pelvis

    j0 = rest_pelvis(kind, genders, body["betas"], model_path)
    out["transl"] = (j0 + body["transl"]) * torch.tensor((-1.0, 1.0, 1.0), dtype=go.dtype, device=dev) - j0
    return out


def _select(mask: torch.Tensor, a, b):
    """Per-sample choice between two batched structures: ``a`` where mask else ``b``."""
    if isinstance(a, torch.Tensor):
        m = mask.reshape(-1, *([1] * (a.ndim - 1)))
        return torch.where(m, a, b)
    if isinstance(a, dict):
        return {k: _select(mask, a[k], b[k]) for k in a}
    if isinstance(a, list) and len(a) == len(mask):
        return [x if bool(m) else y for x, y, m in zip(a, b, mask)]
    return a


def _flip_objectwise(values, vmap: torch.Tensor):
    """JSON object name -> vertex ids (a list of them in a batch), ids moved through the symmetry map."""
    import json

    vm = vmap.cpu().tolist()
    out = []
    for v in values:
        d = json.loads(v)
        out.append(json.dumps({k: [vm[i] for i in ids] for k, ids in d.items()}, sort_keys=True))
    return out


@_batched
def hflip(sample: dict, which: torch.Tensor | None = None, *, model_path=None) -> dict:
    """Flip a sample (or a batch; ``which`` (B,) bool picks the samples to flip, default all).

    See the module docstring for what each key becomes.
    """
    img = sample["image"]
    b, w = img.shape[0], img.shape[-1]
    dev = img.device
    out = dict(sample)
    for k in _SPATIAL:
        out[k] = sample[k].flip(-1)
    if _extra_masks(sample):
        out["extra"] = dict(sample["extra"])
        for k in _extra_masks(sample):
            out["extra"][k] = sample["extra"][k].flip(-1)
    K = sample["K"].clone()
    K[:, 0, 2] = w - K[:, 0, 2]
    K[:, 0, 1] = -K[:, 0, 1]
    out["K"] = K
    M = torch.diag(torch.tensor((-1.0, 1.0, 1.0, 1.0), dtype=sample["world_to_cam"].dtype, device=dev))
    out["world_to_cam"] = M @ sample["world_to_cam"]
    kp = sample["keypoints2d"].clone()
    seen = kp[..., 2] > 0
    kp[..., 0] = torch.where(seen, w - kp[..., 0], kp[..., 0])
    out["keypoints2d"] = kp[:, list(COCO18_FLIP)]
    bb = sample["bbox"]
    flipped = torch.stack([w - bb[:, 2], bb[:, 1], w - bb[:, 0], bb[:, 3]], -1)
    out["bbox"] = torch.where(_has_bbox(sample)[:, None], flipped, torch.zeros_like(flipped))
    kind = _one(sample["body"]["body_model"], "body.body_model")
    vmap, _ = _maps(kind, str(dev))
    out["contact"] = sample["contact"][:, vmap]
    extra = sample.get("extra")
    if isinstance(extra, dict) and isinstance(extra.get("objectwise"), list):
        out["extra"] = dict(out.get("extra", extra))
        out["extra"]["objectwise"] = _flip_objectwise(extra["objectwise"], vmap)
    out["body"] = flip_body(sample["body"], model_path=model_path)
    if which is not None:
        which = torch.as_tensor(which, dtype=torch.bool, device=dev).reshape(b)
        out = {k: _select(which, out[k], sample[k]) if k != "meta" else sample[k] for k in out}
    return out


# ---------------------------------------------------------------------------------------------------
# crop and resize
# ---------------------------------------------------------------------------------------------------
def crop_box(bbox: torch.Tensor, size: tuple[int, int], scale: float = 1.2, scale_jitter: float = 0.0,
             shift_jitter: float = 0.0, generator: torch.Generator | None = None) -> torch.Tensor:
    """Crop boxes (..., 4) xyxy around person boxes (..., 4) with the output's aspect ratio.

    The box is centred on the person box (shifted by up to ``shift_jitter`` x its size), its shorter
    side is ``max(w, h) * scale * (1 + u * scale_jitter)`` with ``u`` uniform in [-1, 1].
    """
    out_h, out_w = size
    bb = bbox.to(torch.float32)
    c = (bb[..., :2] + bb[..., 2:]) / 2
    wh = (bb[..., 2:] - bb[..., :2]).clamp_min(1.0)
    side = wh.max(-1).values * scale
    if scale_jitter or shift_jitter:
        u = torch.rand(*bb.shape[:-1], 3, generator=generator).to(bb.device) * 2 - 1
        side = side * (1 + scale_jitter * u[..., 0])
        c = c + shift_jitter * wh * u[..., 1:]
    if out_w >= out_h:
        half = torch.stack([side * out_w / out_h, side], -1) / 2
    else:
        half = torch.stack([side, side * out_h / out_w], -1) / 2
    return torch.cat([c - half, c + half], -1)


def _crop_box_np(bb: np.ndarray, size: tuple[int, int], scale: float) -> np.ndarray:
    """:func:`crop_box` of one (4,) float32 box without jitter, in numpy (the same float32 operations)."""
    out_h, out_w = size
    c = (bb[:2] + bb[2:]) / np.float32(2)
    side = np.maximum(bb[2:] - bb[:2], np.float32(1)).max() * np.float32(scale)
    if out_w >= out_h:
        half = np.array([side * np.float32(out_w) / np.float32(out_h), side], np.float32) / np.float32(2)
    else:
        half = np.array([side, side * np.float32(out_h) / np.float32(out_w)], np.float32) / np.float32(2)
    return np.concatenate([c - half, c + half]).astype(np.float32)


def _whole_image_box(hw, size) -> torch.Tensor:
    """(4,) xyxy: the smallest box with the aspect of ``size`` (H, W) holding the whole image, centred."""
    h, w = float(hw[0]), float(hw[1])
    k = max(w / size[1], h / size[0])
    half_w, half_h = size[1] * k / 2, size[0] * k / 2
    return torch.tensor([w / 2 - half_w, h / 2 - half_h, w / 2 + half_w, h / 2 + half_h])


def crop_resize(sample: dict, box, size: tuple[int, int], *, antialias: bool = True,
                depth_mode: str = "nearest") -> dict:
    """Crop ``box`` xyxy (continuous pixels, may leave the image: zero padding) and resize to ``size`` =
    (H, W). Image bilinear (shrinking by more than 2x is anti-aliased first); depth nearest (or bilinear
    with ``depth_mode="linear"``), segmentation and ``extra`` masks nearest; ``K``, ``bbox`` and keypoints
    follow exactly (``u' = (u - x0) * W / (x1 - x0)``); 3D labels are unchanged.

    A single sample on the CPU (``image`` (3, H, W)) is cropped with OpenCV's ``warpAffine`` on the uint8
    image (:func:`crop_resize_cv2`, what a DataLoader worker should pay); a batch (B, 3, H, W), or a sample
    on another device, with kornia (:func:`crop_resize_batch`). The two agree to one grey level where
    they interpolate (OpenCV weighs in 1/32 steps) and exactly in K, boxes and keypoints (float32 rounding).
    """
    check_choice("depth_mode", depth_mode, ("nearest", "linear"))
    img = sample["image"]
    if img.ndim == 3 and img.device.type == "cpu":
        return crop_resize_cv2(sample, box, size, antialias=antialias, depth_mode=depth_mode)
    return crop_resize_batch(sample, box, size, antialias=antialias, depth_mode=depth_mode)


def _warp(a: np.ndarray, A: np.ndarray, size: tuple[int, int], flags: int) -> np.ndarray:
    import cv2

    return cv2.warpAffine(a, A, (int(size[1]), int(size[0])), flags=flags, borderMode=cv2.BORDER_CONSTANT,
                          borderValue=0)


def _area_prefilter(img: np.ndarray, A: np.ndarray, box: np.ndarray, factor: int) -> tuple[np.ndarray, np.ndarray]:
    """Shrink the part of ``img`` (H, W[, C]) under ``box`` by the integer ``factor`` with ``cv2.INTER_AREA``
    (the mean of each factor x factor block, zero outside the image) and return it with the map ``A``
    (pixel-index coordinates, 2 x 3) rewritten for it."""
    import cv2

    h, w = img.shape[:2]
    f = int(factor)
    x0 = int(np.floor(box[0])) - f
    y0 = int(np.floor(box[1])) - f
    x1 = int(np.ceil(box[2])) + f
    y1 = int(np.ceil(box[3])) + f
    x1 += (-(x1 - x0)) % f  # whole blocks
    y1 += (-(y1 - y0)) % f
    cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if cx1 <= cx0 or cy1 <= cy0:
        return np.zeros((1, 1) + img.shape[2:], img.dtype), np.array([[0.0, 0.0, -1e6], [0.0, 0.0, -1e6]])
    roi = img[cy0:cy1, cx0:cx1]
    if (cx0, cy0, cx1, cy1) != (x0, y0, x1, y1):  # zeros outside the image, as the warp's border
        roi = cv2.copyMakeBorder(np.ascontiguousarray(roi), cy0 - y0, y1 - cy1, cx0 - x0, x1 - cx1,
                                 cv2.BORDER_CONSTANT, value=0)
    small = cv2.resize(np.ascontiguousarray(roi), ((x1 - x0) // f, (y1 - y0) // f), interpolation=cv2.INTER_AREA)
    # block d covers source pixels x0 + f d .. x0 + f d + f - 1: its centre is source index x0 + f d + (f - 1) / 2
    B = A.copy()
    B[:, :2] = A[:, :2] * f
    B[:, 2] = A[:, 2] + A[:, 0:2] @ np.array([x0 + (f - 1) / 2, y0 + (f - 1) / 2])
    return small, B


def crop_resize_cv2(sample: dict, box, size: tuple[int, int], *, antialias: bool = True,
                    depth_mode: str = "nearest") -> dict:
    """:func:`crop_resize` of one CPU sample with ``cv2.warpAffine``: the uint8 (H, W, 3) image bilinear,
    depth nearest / bilinear, segmentation (as float32: ids below 2**24 are exact) and ``*_mask`` extras
    nearest. Absent depth / segmentation (``has_*`` False) are not warped: zeros of the output size.
    Shrinking by more than 2x first averages blocks of ``floor(1 / scale)`` pixels (``cv2.INTER_AREA``),
    then warps what remains (scale in (0.5, 1]): a box pre-filter, where the batched path blurs."""
    import cv2

    out_h, out_w = int(size[0]), int(size[1])
    b = np.asarray(box.detach().cpu() if isinstance(box, torch.Tensor) else box, np.float32).reshape(4)
    sx = np.float32(out_w) / (b[2] - b[0])
    sy = np.float32(out_h) / (b[3] - b[1])
    A = np.array([[sx, 0.0, (np.float32(0.5) - b[0]) * sx - np.float32(0.5)],
                  [0.0, sy, (np.float32(0.5) - b[1]) * sy - np.float32(0.5)]], np.float64)
    img = sample["image"].permute(1, 2, 0).numpy()  # HWC; no copy when the loader kept OpenCV's layout
    if not img.flags.c_contiguous:
        img = np.ascontiguousarray(img)
    src, Ai = img, A
    shrink = float(min(sx, sy))
    if antialias and shrink < 0.5:
        src, Ai = _area_prefilter(img, A, b.astype(np.float64), int(np.floor(1.0 / shrink + 1e-4)))
    out = dict(sample)
    out["image"] = torch.from_numpy(_warp(src, Ai, (out_h, out_w), cv2.INTER_LINEAR)).permute(2, 0, 1)
    if bool(sample.get("has_depth", True)):
        d = np.ascontiguousarray(sample["depth"][0].numpy(), np.float32)
        flag = cv2.INTER_LINEAR if depth_mode == "linear" else cv2.INTER_NEAREST
        out["depth"] = torch.from_numpy(_warp(d, A, (out_h, out_w), flag))[None]
    else:  # absent: an expanded view of one zero, as make_sample gives it
        out["depth"] = torch.zeros(()).expand(1, out_h, out_w)
    if bool(sample.get("has_segmentation", True)):
        sg = sample["segmentation"].numpy().astype(np.float32)
        out["segmentation"] = torch.from_numpy(_warp(sg, A, (out_h, out_w), cv2.INTER_NEAREST).astype(np.int32))
    else:
        out["segmentation"] = torch.zeros((), dtype=torch.int32).expand(out_h, out_w)
    extra = sample.get("extra")
    masks = [k for k, v in extra.items() if k.endswith("_mask") and isinstance(v, torch.Tensor) and v.ndim == 2] \
        if isinstance(extra, dict) else []
    if masks:
        out["extra"] = dict(sample["extra"])
        for k in masks:
            m = sample["extra"][k]
            w = _warp(m.numpy().astype(np.float32), A, (out_h, out_w), cv2.INTER_NEAREST)
            out["extra"][k] = torch.from_numpy(np.rint(w)).to(m.dtype)
    K = sample["K"].numpy().astype(np.float32)
    S = np.array([[sx, 0.0, -b[0] * sx], [0.0, sy, -b[1] * sy], [0.0, 0.0, 1.0]], np.float32)
    out["K"] = torch.from_numpy(S @ K).to(sample["K"].dtype)
    kp = sample["keypoints2d"].numpy().copy()
    seen = kp[:, 2] > 0
    kp[seen, 0] = (kp[seen, 0] - b[0]) * sx
    kp[seen, 1] = (kp[seen, 1] - b[1]) * sy
    out["keypoints2d"] = torch.from_numpy(kp)
    bb = sample["bbox"].numpy().astype(np.float32)
    nb = np.array([(bb[0] - b[0]) * sx, (bb[1] - b[1]) * sy, (bb[2] - b[0]) * sx, (bb[3] - b[1]) * sy], np.float32)
    nb = np.minimum(np.maximum(nb, 0), np.array([out_w, out_h, out_w, out_h], np.float32))
    had = bool(sample["has_bbox"]) if "has_bbox" in sample else bool(bb[2] > bb[0] and bb[3] > bb[1])
    has = had and bool(nb[2] > nb[0]) and bool(nb[3] > nb[1])  # a box cropped away is no box
    out["bbox"] = torch.from_numpy(nb) if has else torch.zeros(4)
    if "has_bbox" in sample:
        out["has_bbox"] = torch.tensor(has)
    return out


@_batched
def crop_resize_batch(sample: dict, box: torch.Tensor, size: tuple[int, int], *, antialias: bool = True,
                      depth_mode: str = "nearest") -> dict:
    """:func:`crop_resize` of a batch (B, 3, H, W) on any device, with kornia ``warp_affine`` (a single
    sample is run as a batch of one). Shrinking by more than 2x pre-blurs the image with a Gaussian
    (sigma ``0.5 / scale - 0.5``)."""
    from kornia.filters import gaussian_blur2d
    from kornia.geometry.transform import warp_affine

    img = sample["image"]
    b, dev = img.shape[0], img.device
    box = torch.as_tensor(box, dtype=torch.float32, device=dev).reshape(b, 4)
    out_h, out_w = int(size[0]), int(size[1])
    sx = out_w / (box[:, 2] - box[:, 0])
    sy = out_h / (box[:, 3] - box[:, 1])
    # continuous map u' = (u - x0) sx; pixel-index map (centres at integers) for kornia
    A = torch.zeros(b, 2, 3, device=dev)
    A[:, 0, 0], A[:, 1, 1] = sx, sy
    A[:, 0, 2] = (0.5 - box[:, 0]) * sx - 0.5
    A[:, 1, 2] = (0.5 - box[:, 1]) * sy - 0.5
    x = img.float()
    shrink = torch.minimum(sx, sy)
    if antialias and bool((shrink < 0.5).any()):
        sigma = (0.5 / shrink.clamp(max=1.0) - 0.5).clamp_min(1e-3)
        ks = 2 * int(math.ceil(3 * float(sigma.max()))) + 1
        x = gaussian_blur2d(x, (ks, ks), torch.stack([sigma, sigma], -1))
    out = dict(sample)
    out["image"] = warp_affine(x, A, (out_h, out_w), mode="bilinear", padding_mode="zeros",
                               align_corners=True).round().clamp(0, 255).to(torch.uint8)
    out["depth"] = warp_affine(sample["depth"].float(), A, (out_h, out_w),
                               mode="bilinear" if depth_mode == "linear" else "nearest", align_corners=True)
    out["segmentation"] = warp_affine(sample["segmentation"].float().unsqueeze(1), A, (out_h, out_w),
                                      mode="nearest", align_corners=True)[:, 0].round().to(torch.int32)
    if _extra_masks(sample):
        out["extra"] = dict(sample["extra"])
        for k in _extra_masks(sample):
            m = sample["extra"][k]
            out["extra"][k] = warp_affine(m.float().unsqueeze(1), A, (out_h, out_w), mode="nearest",
                                          align_corners=True)[:, 0].round().to(m.dtype)
    S = torch.zeros(b, 3, 3, device=dev, dtype=sample["K"].dtype)
    S[:, 0, 0], S[:, 1, 1], S[:, 2, 2] = sx, sy, 1.0
    S[:, 0, 2], S[:, 1, 2] = -box[:, 0] * sx, -box[:, 1] * sy
    out["K"] = S @ sample["K"]
    kp = sample["keypoints2d"].clone()
    seen = kp[..., 2] > 0
    kp[..., 0] = torch.where(seen, (kp[..., 0] - box[:, None, 0]) * sx[:, None], kp[..., 0])
    kp[..., 1] = torch.where(seen, (kp[..., 1] - box[:, None, 1]) * sy[:, None], kp[..., 1])
    out["keypoints2d"] = kp
    bb = sample["bbox"]
    nb = torch.stack([(bb[:, 0] - box[:, 0]) * sx, (bb[:, 1] - box[:, 1]) * sy,
                      (bb[:, 2] - box[:, 0]) * sx, (bb[:, 3] - box[:, 1]) * sy], -1)
    lim = torch.tensor([out_w, out_h, out_w, out_h], dtype=nb.dtype, device=dev)
    nb = torch.minimum(nb.clamp_min(0), lim)
    has = _has_bbox(sample) & (nb[:, 2] > nb[:, 0]) & (nb[:, 3] > nb[:, 1])  # a box cropped away is no box
    out["bbox"] = torch.where(has[:, None], nb, torch.zeros_like(nb))
    if "has_bbox" in sample:
        out["has_bbox"] = has
    return out


# ---------------------------------------------------------------------------------------------------
# colour
# ---------------------------------------------------------------------------------------------------
@_batched
def color_jitter(sample: dict, brightness=0.0, contrast=0.0, saturation=0.0, hue=0.0) -> dict:
    """Random colour jitter of the image only (kornia ``ColorJitter``, per-sample parameters)."""
    from kornia.augmentation import ColorJitter as _KJ

    aug = _KJ(brightness, contrast, saturation, hue, p=1.0)
    x = sample["image"].float() / 255.0
    out = dict(sample)
    out["image"] = (aug(x) * 255.0).round().clamp(0, 255).to(torch.uint8)
    return out


# ---------------------------------------------------------------------------------------------------
# modules
# ---------------------------------------------------------------------------------------------------
class RandomHorizontalFlip:
    """Flip with probability ``p`` per sample (see :func:`hflip`)."""

    def __init__(self, p: float = 0.5, *, model_path=None):
        self.p, self.model_path = float(p), model_path

    def __call__(self, sample: dict) -> dict:
        single = sample["image"].ndim == 3
        b = 1 if single else sample["image"].shape[0]
        which = torch.rand(b) < self.p
        if single:
            return hflip(sample, model_path=self.model_path) if bool(which[0]) else sample
        if not bool(which.any()):
            return sample
        return hflip(sample, which.to(sample["image"].device), model_path=self.model_path)

    def __repr__(self) -> str:
        return f"RandomHorizontalFlip(p={self.p})"


class CropAroundBox:
    """Crop around the sample's ``bbox`` with scale/shift jitter, resized to ``size`` = (H, W).

    A sample without a box (``has_bbox`` False) is not cropped: the whole image is resized, centred
    and padded to the aspect ratio of ``size``.
    """

    def __init__(self, size: tuple[int, int], scale: float = 1.2, scale_jitter: float = 0.0,
                 shift_jitter: float = 0.0):
        self.size = (int(size[0]), int(size[1]))
        self.scale, self.scale_jitter, self.shift_jitter = scale, scale_jitter, shift_jitter

    def __call__(self, sample: dict) -> dict:
        img = sample["image"]
        if img.ndim == 3 and img.device.type == "cpu" and not (self.scale_jitter or self.shift_jitter):
            # one CPU sample (a DataLoader worker): the same box in numpy float32, no torch op per number
            bb = sample["bbox"].numpy().astype(np.float32)
            has = bool(sample["has_bbox"]) if "has_bbox" in sample else bool(bb[2] > bb[0] and bb[3] > bb[1])
            box = _crop_box_np(bb, self.size, self.scale) if has else _whole_image_box(img.shape[-2:], self.size)
            return crop_resize(sample, box, self.size)
        box = crop_box(sample["bbox"], self.size, self.scale, self.scale_jitter, self.shift_jitter)
        has = _has_bbox(sample)
        if not bool(has.all()):
            whole = _whole_image_box(sample["image"].shape[-2:], self.size).to(box.device)
            box = torch.where(has.reshape(*box.shape[:-1], 1), box, whole.expand_as(box))
        return crop_resize(sample, box, self.size)

    def __repr__(self) -> str:
        return (f"CropAroundBox(size={self.size}, scale={self.scale}, scale_jitter={self.scale_jitter}, "
                f"shift_jitter={self.shift_jitter})")


class Resize:
    """Resize the whole image to ``size`` = (H, W) (aspect not kept; K, boxes, keypoints follow)."""

    def __init__(self, size: tuple[int, int]):
        self.size = (int(size[0]), int(size[1]))

    def __call__(self, sample: dict) -> dict:
        h, w = sample["image"].shape[-2:]
        box = torch.tensor([0.0, 0.0, float(w), float(h)])
        if sample["image"].ndim == 4:
            box = box.expand(sample["image"].shape[0], 4)
        return crop_resize(sample, box.to(sample["image"].device), self.size)

    def __repr__(self) -> str:
        return f"Resize(size={self.size})"


class ColorJitter:
    """Random brightness/contrast/saturation/hue (see :func:`color_jitter`)."""

    def __init__(self, brightness=0.0, contrast=0.0, saturation=0.0, hue=0.0):
        self.args = (brightness, contrast, saturation, hue)

    def __call__(self, sample: dict) -> dict:
        return color_jitter(sample, *self.args)

    def __repr__(self) -> str:
        return "ColorJitter(brightness={}, contrast={}, saturation={}, hue={})".format(*self.args)


class Compose:
    """Apply transforms in order."""

    def __init__(self, transforms: Sequence[Callable[[dict], dict]]):
        self.transforms = list(transforms)

    def __call__(self, sample: dict) -> dict:
        for t in self.transforms:
            sample = t(sample)
        return sample

    def __repr__(self) -> str:
        return "Compose([" + ", ".join(map(repr, self.transforms)) + "])"
