"""Writers of the rendered dataset's files (the format is :mod:`trumans_vision.rendered_format`, which the
loaders read with): ``<view>/instances.json`` and the segment's per-frame arrays in format version 2
(contact labels and signed distances, world-frame body parameters, world_to_cam per view and the per-view
annotation rows, one ``.npy`` each). The frame files are written by :mod:`.frames` through the format's
encoders. Every file goes through :func:`trumans_vision.io.atomic_write` (temporary name, then rename)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from trumans_vision.contact.sdf import pack_labels
from trumans_vision.rendered_format import MODALITIES as _FORMAT_MODALITIES

from .manifest import write_json

__all__ = ["MODALITIES", "write_view_files",
           "write_segment", "smpl_with_labels", "remove_stale_temporaries"]

MODALITIES = tuple(_FORMAT_MODALITIES)  # ("rgb", "depth", "seg", "normal"): the names the job accepts


def write_view_files(seg_dir: Path, views: dict, frames, frame_ids, instances: dict) -> None:
    """``<seg>/<view>/instances.json`` for every view (the cameras go into the segment arrays)."""
    for name in views:
        vd = seg_dir / name
        vd.mkdir(parents=True, exist_ok=True)
        write_json(vd / "instances.json", {str(k): v for k, v in instances.items()})


def write_segment(seg_dir: Path, views: dict, params: dict, frames, frame_ids, *, signed: np.ndarray | None,
                  threshold: float, clamp: float, num_vertices: int, pelvis_rest: np.ndarray, gender: str,
                  smpl: dict | None = None, labels=None) -> None:
    """The segment's per-frame arrays, format version 2 (``<seg>/arrays/``, ``meta.json`` last): world-frame
    SMPL-X parameters (T, n) float32, K + world_to_cam (T, 4, 4) + image size per view, with ``signed``
    (T, V) float16 clamped distances the contact labels (signed < threshold) bit-packed; ``smpl``: the fitted
    SMPL rows (:meth:`~.smpl_fit.SegmentSmplFit.rows`), their contact labels thresholded the same way; with
    ``labels`` (a :class:`~.labels.SegmentLabels`) the ``ann.<view>.*`` rows and their ``annotations`` record."""
    from trumans_vision.rendered_format import write_segment_arrays

    from .labels import annotation_record

    bits = None if signed is None else pack_labels(signed.astype(np.float32) < threshold)
    smpl = smpl_with_labels(smpl, threshold)
    extra = {} if labels is None else {"rows": labels.arrays(),
                                       "meta_extra": {"annotations": annotation_record(labels.modalities)}}
    write_segment_arrays(seg_dir, frame_ids=frame_ids, frames=frames, body=params, pelvis_rest=pelvis_rest,
                         cameras={n: (c.K, c.world_to_cam, c.image_size) for n, c in views.items()},
                         gender=gender, labels=bits, signed=signed, num_vertices=num_vertices,
                         threshold=threshold, clamp=clamp, smpl=smpl, **extra)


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
