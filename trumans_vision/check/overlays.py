"""Pictures of one frame's labels: (H, W, 3) uint8 RGB numpy images, written as PNG by :func:`write_png`."""

from __future__ import annotations

import colorsys
from pathlib import Path

import numpy as np

from trumans_vision._checks import UsageError

__all__ = ["to_hwc", "body_overlay", "contact_overlay", "segmentation_overlay", "depth_panels", "instance_colour",
           "hstack", "thumbnail", "write_png", "colourize"]


def to_hwc(image) -> np.ndarray:
    """(3, H, W) uint8 tensor/array RGB -> contiguous (H, W, 3) uint8 numpy RGB."""
    a = image.numpy() if hasattr(image, "numpy") else np.asarray(image)
    return np.ascontiguousarray(np.transpose(a, (1, 2, 0))).astype(np.uint8)


def instance_colour(i: int) -> tuple[int, int, int]:
    """A stable, distinct RGB colour for instance id ``i`` (golden-ratio hues)."""
    h = (int(i) * 0.618033988749895) % 1.0
    r, g, b = colorsys.hsv_to_rgb(h, 0.85, 1.0)
    return int(r * 255), int(g * 255), int(b * 255)


def _dim(img: np.ndarray, f: float = 0.6) -> np.ndarray:
    return (img.astype(np.float32) * f).astype(np.uint8)


def body_overlay(image: np.ndarray, body_mask: np.ndarray | None, joints_uv: np.ndarray | None,
                 parents: np.ndarray | None, keypoints: np.ndarray | None = None) -> np.ndarray:
    """Image with the rendered body's outline (green), its projected joints and bones (yellow/red) and
    the sample's 2D keypoints (magenta crosses) when given.

    image (H, W, 3) uint8 RGB; body_mask (H, W) bool; joints_uv (J, 2) continuous pixels; parents (J,);
    keypoints (K, 3) pixels + confidence.
    """
    import cv2

    out = image.copy()
    if body_mask is not None and body_mask.any():
        contours, _ = cv2.findContours(body_mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(out, contours, -1, (40, 255, 40), 1, lineType=cv2.LINE_AA)
    h, w = out.shape[:2]
    if joints_uv is not None:
        n = min(len(joints_uv), 22)  # body joints; hands and face clutter the picture
        pts = [(float(u), float(v)) for u, v in joints_uv[:n]]

        def ok(p):
            return np.isfinite(p).all() and -w < p[0] < 2 * w and -h < p[1] < 2 * h

        for j in range(1, n):
            p = int(parents[j]) if parents is not None else -1
            if 0 <= p < n and ok(pts[j]) and ok(pts[p]):
                cv2.line(out, _ip(pts[j]), _ip(pts[p]), (255, 220, 0), 1, lineType=cv2.LINE_AA)
        for j in range(n):
            if ok(pts[j]):
                cv2.circle(out, _ip(pts[j]), 2, (255, 40, 40), -1, lineType=cv2.LINE_AA)
    if keypoints is not None:
        for x, y, c in np.asarray(keypoints):
            if c > 0 and np.isfinite([x, y]).all():
                cv2.drawMarker(out, _ip((x, y)), (255, 0, 255), cv2.MARKER_CROSS, 6, 1)
    return out


def _ip(p) -> tuple[int, int]:
    return int(np.floor(p[0])), int(np.floor(p[1]))


def contact_overlay(image: np.ndarray, contact_uv: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """Image (dimmed) with contact-labelled vertices: visible ones red, hidden ones small and orange.

    contact_uv (N, 2) continuous pixels; visible (N,) bool.
    """
    out = _dim(image, 0.7)
    h, w = out.shape[:2]
    order = np.argsort(visible)  # hidden first, visible on top
    for (u, v), vis in zip(contact_uv[order], visible[order]):
        if not (np.isfinite(u) and np.isfinite(v)) or not (0 <= u < w and 0 <= v < h):
            continue
        if vis:
            out[int(v), int(u)] = (255, 30, 30)
            if 0 < int(u) < w - 1 and 0 < int(v) < h - 1:
                out[int(v) - 1:int(v) + 2, int(u)] = (255, 30, 30)
                out[int(v), int(u) - 1:int(u) + 2] = (255, 30, 30)
        else:
            out[int(v), int(u)] = (255, 160, 0)
    return out


def segmentation_overlay(image: np.ndarray, segmentation: np.ndarray) -> np.ndarray:
    """Image (dimmed) with a light tint per instance and each instance's boundary in its colour."""
    import cv2

    seg = np.asarray(segmentation)
    out = _dim(image, 0.75).astype(np.float32)
    ids = [int(i) for i in np.unique(seg) if i != 0]
    for i in ids:
        m = seg == i
        col = np.array(instance_colour(i), np.float32)
        out[m] = 0.75 * out[m] + 0.25 * col
    out = out.astype(np.uint8)
    for i in ids:
        m = (seg == i).astype(np.uint8)
        contours, _ = cv2.findContours(m, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(out, contours, -1, instance_colour(i), 1)
    return out


def colourize(values: np.ndarray, valid: np.ndarray, vmin: float, vmax: float, cmap: str) -> np.ndarray:
    """(H, W) float -> (H, W, 3) uint8 RGB through a matplotlib colour map; invalid pixels black."""
    from matplotlib import colormaps

    t = np.clip((values - vmin) / max(vmax - vmin, 1e-9), 0, 1)
    rgb = (colormaps[cmap](t)[..., :3] * 255).astype(np.uint8)
    rgb[~valid] = 0
    return rgb


def depth_panels(observed: np.ndarray | None, body_depth: np.ndarray, max_residual: float = 0.10):
    """(observed depth colour map, residual map) as two (H, W, 3) uint8 RGB pictures.

    The depth map uses ``turbo`` over the observed range; the residual ``observed - rendered body`` on the
    rendered body uses ``RdBu`` over +-``max_residual`` m (red: observed nearer, blue: farther; white = 0),
    grey where the body has no observed depth. Without observed depth the rendered body depth is shown.
    """
    src = observed if observed is not None else body_depth
    valid = src > 0
    if valid.any():
        lo, hi = np.percentile(src[valid], [1, 99])
    else:
        lo, hi = 0.0, 1.0
    dmap = colourize(src, valid, float(lo), float(hi) + 1e-6, "turbo")
    on = body_depth > 0
    if observed is None:
        res = np.zeros_like(body_depth)
        rmask = np.zeros_like(on)
    else:
        rmask = on & (observed > 0)
        res = np.where(rmask, observed - body_depth, 0.0)
    rmap = colourize(-res, rmask, -max_residual, max_residual, "RdBu_r")
    rmap[on & ~rmask] = 128
    return dmap, rmap


def hstack(images: list[np.ndarray], height: int | None = None, gap: int = 4) -> np.ndarray:
    """Place RGB pictures side by side at a common height (resized keeping aspect), white gaps."""
    import cv2

    height = height or max(im.shape[0] for im in images)
    parts = []
    for k, im in enumerate(images):
        if im.shape[0] != height:
            w = max(1, round(im.shape[1] * height / im.shape[0]))
            im = cv2.resize(im, (w, height), interpolation=cv2.INTER_AREA)
        if k:
            parts.append(np.full((height, gap, 3), 255, np.uint8))
        parts.append(im)
    return np.concatenate(parts, 1)


def thumbnail(image: np.ndarray, width: int = 160) -> np.ndarray:
    import cv2

    h, w = image.shape[:2]
    return cv2.resize(image, (width, max(1, round(h * width / w))), interpolation=cv2.INTER_AREA)


def write_png(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 RGB picture as PNG, atomically."""
    import cv2

    from trumans_vision.io import atomic_write_bytes

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:  # pragma: no cover - OpenCV failure
        raise UsageError(f"{path}: could not encode PNG")
    return atomic_write_bytes(path, buf.tobytes())
