"""The video camera's intrinsics as a file: what ``trumans-vision calibrate`` writes and ``render
--intrinsics`` reads (core: the renderers and the calibration both use it).

The TRUMANS release does not ship the follow (video) camera's intrinsics; without a file the toolkit uses
the 76-degree guess (:data:`trumans_vision.cameras.DEFAULT_K`). Accepted JSON files:

* a calibration (``{"format": "trumans-vision-intrinsics", "K": [[...]], "image_size": [H, W], ...}``,
  written by :func:`write_intrinsics`; its confidence fields ride along);
* ``{"K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]}`` or a bare 3 x 3 list;
* ``{"fx": ..., "fy": ..., "cx": ..., "cy": ...}`` (``fy`` defaults to ``fx``).

Pixels; pixel centres at integer + 0.5 (so the image centre of a W x H video is (W / 2, H / 2)).

Example::

    K, source = read_intrinsics("intrinsics.json", image_size=(484, 648))
    source   # {"kind": "calibrate", "file": "/abs/intrinsics.json", "sha256": "..."}
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from trumans_vision._checks import DataError

__all__ = ["FORMAT", "FORMAT_VERSION", "GUESS", "read_intrinsics", "write_intrinsics", "check_K", "describe_rendered"]

FORMAT = "trumans-vision-intrinsics"
FORMAT_VERSION = 1
GUESS = "the 76-degree guess (not shipped, not calibrated)"
"""How the default follow intrinsics are described (manifest readers, ``info``)."""


def check_K(K, what: str, image_size: tuple[int, int] | None = None) -> np.ndarray:
    """(3, 3) float64 pinhole K: finite, fx, fy > 0, no skew, last row (0, 0, 1) and, with ``image_size``
    (H, W), the principal point inside the image; else a one-line DataError naming ``what``."""
    try:
        K = np.asarray(K, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{what}: K must be numbers, a 3 x 3 list") from None
    if K.shape != (3, 3):
        raise DataError(f"{what}: K expected shape (3, 3), got {K.shape}")
    if not np.isfinite(K).all():
        raise DataError(f"{what}: K holds non-finite values")
    if not (K[0, 0] > 0 and K[1, 1] > 0) or K[0, 1] != 0 or K[1, 0] != 0 or not np.array_equal(K[2], [0, 0, 1]):
        raise DataError(f"{what}: K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, got {K.tolist()}")
    if image_size is not None:
        H, W = image_size
        if not (0 < K[0, 2] < W and 0 < K[1, 2] < H):
            raise DataError(f"{what}: principal point ({K[0, 2]:g}, {K[1, 2]:g}) lies outside the {W}x{H} image")
    return K


def read_intrinsics(path: str | Path, *, image_size: tuple[int, int] | None = None) -> tuple[np.ndarray, dict]:
    """Read an intrinsics file (see the module docstring) -> (K (3, 3) float64, source record).

    ``image_size`` (H, W): the videos the K is for; a calibration made for another size is refused, and
    the principal point must lie inside. The source record is ``{"kind": "calibrate" | "file", "file":
    absolute path, "sha256": of the bytes}`` (plus ``fov_x_deg`` / ``residual_px`` / ``spread`` of a
    calibration). Errors: FileNotFoundError, or a one-line DataError naming the file.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: intrinsics file not found")
    raw = p.read_bytes()
    try:
        d = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise DataError(f"{p}: not a JSON intrinsics file (a calibration, {{\"K\": 3x3}} or fx/fy/cx/cy)") from None
    source = {"kind": "file", "file": str(p.resolve()), "sha256": hashlib.sha256(raw).hexdigest()}
    if isinstance(d, dict) and d.get("format") == FORMAT:
        source["kind"] = "calibrate"
        for k in ("fov_x_deg", "residual_px", "spread", "frames_used", "source_release"):
            if k in d:
                source[k] = d[k]
        size = d.get("image_size")
        if image_size is not None and size is not None and [int(x) for x in size] != [int(x) for x in image_size]:
            raise DataError(f"{p}: calibrated for {size[1]}x{size[0]} videos, these are "
                            f"{image_size[1]}x{image_size[0]}")
    if isinstance(d, dict) and "K" in d:
        K = d["K"]
    elif isinstance(d, dict) and "fx" in d:
        try:
            fx = float(d["fx"])
            K = [[fx, 0.0, float(d["cx"])], [0.0, float(d.get("fy", fx)), float(d["cy"])], [0.0, 0.0, 1.0]]
        except (KeyError, TypeError, ValueError):
            raise DataError(f"{p}: fx/fy/cx/cy must all be numbers (fy may be left out)") from None
    elif isinstance(d, list):
        K = d
    else:
        raise DataError(f"{p}: expected a calibration, {{\"K\": 3x3}}, {{\"fx\", \"fy\", \"cx\", \"cy\"}} or a "
                        "3 x 3 list")
    return check_K(K, str(p), image_size), source


def write_intrinsics(path: str | Path, record: dict) -> Path:
    """Write a calibration record (its ``K`` checked) as JSON through an atomic rename; returns the path."""
    from trumans_vision.io import atomic_write_text

    check_K(record.get("K"), str(path), tuple(record["image_size"]) if "image_size" in record else None)
    out = dict(record)
    out.setdefault("format", FORMAT)
    out.setdefault("format_version", FORMAT_VERSION)
    atomic_write_text(Path(path), json.dumps(out, indent=1, sort_keys=True, allow_nan=True) + "\n")
    return Path(path)


def describe_rendered(manifest: dict) -> list[str]:
    """Lines saying which intrinsics a rendered dataset's views used (``manifest.json`` as a dict): per view
    fx, fy, cx, cy and the image size; for the follow view also where its K came from (the manifest's
    ``follow_intrinsics`` source, else :data:`GUESS`)."""
    out = []
    sizes = manifest.get("image_size", {})
    for view, K in sorted(manifest.get("intrinsics", {}).items()):
        K = np.asarray(K, np.float64)
        size = sizes.get(view)
        where = f" at {size[1]}x{size[0]}" if size else ""
        line = f"intrinsics {view}: fx {K[0, 0]:.3f} fy {K[1, 1]:.3f} cx {K[0, 2]:.3f} cy {K[1, 2]:.3f} px{where}"
        if view == "follow":
            fi = manifest.get("follow_intrinsics")
            if fi is None:
                line += f"; from {GUESS}"
            else:
                src = fi.get("source", {})
                kind = {"calibrate": "trumans-vision calibrate", "file": "a user file", "given": "a given K"}.get(
                    src.get("kind"), str(src.get("kind")))
                line += f"; from {kind}" + (f" ({src['file']})" if src.get("file") else "")
                if "residual_px" in src:
                    line += f", residual {float(src['residual_px']):.2f} px"
            if manifest.get("scale", 1.0) != 1.0:
                line += f" (scale {manifest['scale']:g} of the video)"
        out.append(line)
    return out
