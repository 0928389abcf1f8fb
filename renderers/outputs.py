"""Writers of the rendered dataset's files (format: ``renderers/job.py``'s docstring and ARCHITECTURE.md):
per-frame rgb / depth / seg / normal files of every view, ``<view>/instances.json``, and the segment's
per-frame arrays in format version 2 (:mod:`trumans_vision.io.segment_arrays`: contact labels and signed
distances, world-frame body parameters, world_to_cam per view, one ``.npy`` each). Every file goes
through :func:`trumans_vision.io.atomic_write` (temporary name, then rename)."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

from trumans_vision.contact.sdf import pack_labels

from .manifest import write_json

__all__ = ["MODALITIES", "JPEG_QUALITY", "frame_file", "save_npz", "write_view_files",
           "write_segment", "smpl_with_labels", "remove_stale_temporaries"]

MODALITIES = ("rgb", "depth", "seg", "normal")
_EXT = {"rgb": "jpg", "depth": "exr", "seg": "png", "normal": "exr"}
JPEG_QUALITY = 95


def frame_file(out: Path, segment: str, view: str, modality: str, frame_id: int) -> Path:
    """Path of one frame's file in the rendered dataset."""
    return Path(out) / segment / view / modality / f"{int(frame_id):06d}.{_EXT[modality]}"


def save_npz(path: Path, **arrays) -> Path:
    """Write an uncompressed ``.npz`` atomically and byte-deterministically (fixed zip timestamps)."""
    from trumans_vision.io import atomic_write

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            b = io.BytesIO()
            np.lib.format.write_array(b, np.asanyarray(arrays[name]), allow_pickle=False)
            zf.writestr(info, b.getvalue())
    with atomic_write(path) as tmp:
        tmp.write_bytes(buf.getvalue())
    return Path(path)


def write_view_files(seg_dir: Path, views: dict, frames, frame_ids, instances: dict) -> None:
    """``<seg>/<view>/instances.json`` for every view (the cameras go into the segment arrays)."""
    for name in views:
        vd = seg_dir / name
        vd.mkdir(parents=True, exist_ok=True)
        write_json(vd / "instances.json", {str(k): v for k, v in instances.items()})


def write_segment(seg_dir: Path, views: dict, params: dict, frames, frame_ids, *, signed: np.ndarray | None,
                  threshold: float, clamp: float, num_vertices: int, pelvis_rest: np.ndarray, gender: str,
                  smpl: dict | None = None) -> None:
    """The segment's per-frame arrays, format version 2 (``<seg>/arrays/``, ``meta.json`` last): world-frame
    SMPL-X parameters (T, n) float32, K + world_to_cam (T, 4, 4) + image size per view, and with ``signed``
    (T, V) float16 clamped distances the contact labels (signed < threshold) bit-packed; ``smpl``: the fitted
    SMPL rows (:meth:`~.smpl_fit.SegmentSmplFit.rows`), their contact labels thresholded the same way."""
    from trumans_vision.io.segment_arrays import write_segment_arrays

    labels = None if signed is None else pack_labels(signed.astype(np.float32) < threshold)
    smpl = smpl_with_labels(smpl, threshold)
    write_segment_arrays(seg_dir, frame_ids=frame_ids, frames=frames, body=params, pelvis_rest=pelvis_rest,
                         cameras={n: (c.K, c.world_to_cam, c.image_size) for n, c in views.items()},
                         gender=gender, labels=labels, signed=signed, num_vertices=num_vertices,
                         threshold=threshold, clamp=clamp, smpl=smpl)


def smpl_with_labels(smpl: dict | None, threshold: float) -> dict | None:
    """``smpl`` rows with bit-packed ``labels`` (signed < threshold) when they hold signed distances."""
    if smpl is None or smpl.get("signed") is None:
        return smpl
    return dict(smpl, labels=pack_labels(np.asarray(smpl["signed"]).astype(np.float32) < threshold))


def remove_stale_temporaries(seg_dir: Path) -> None:
    """Delete temporary files a killed run left behind (atomic_write names them ``.<name>.*.tmp<ext>``)."""
    if seg_dir.is_dir():
        for p in seg_dir.rglob(".*.tmp*"):
            if p.is_file():
                p.unlink()
