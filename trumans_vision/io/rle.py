"""COCO run-length encoded masks through pycocotools."""

from __future__ import annotations

import numpy as np

from trumans_vision._checks import UsageError

__all__ = ["encode_rle", "decode_rle", "rle_iou"]


def encode_rle(mask: np.ndarray) -> dict:
    """Encode a (H, W) bool/0-1 mask as a COCO RLE dict ``{"size": [H, W], "counts": str}`` (JSON-safe)."""
    from pycocotools import mask as mask_utils

    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise UsageError(f"mask: expected shape (H, W), got {mask.shape}")
    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": [int(rle["size"][0]), int(rle["size"][1])], "counts": rle["counts"].decode("ascii")}


def _as_coco(rle: dict) -> dict:
    counts = rle["counts"]
    return {"size": list(rle["size"]), "counts": counts.encode("ascii") if isinstance(counts, str) else counts}


def decode_rle(rle: dict) -> np.ndarray:
    """Decode a COCO RLE dict (compressed string counts) into a (H, W) bool mask."""
    from pycocotools import mask as mask_utils

    if not isinstance(rle, dict) or "size" not in rle or "counts" not in rle:
        raise UsageError("rle: expected a dict with 'size' and 'counts'")
    return mask_utils.decode(_as_coco(rle)).astype(bool)


def rle_iou(a: dict, b: dict) -> float:
    """Intersection over union of two RLE masks (0 when both are empty)."""
    from pycocotools import mask as mask_utils

    iou = mask_utils.iou([_as_coco(a)], [_as_coco(b)], [0])
    return float(iou[0, 0])
